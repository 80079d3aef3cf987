"""The world's snapshot: what a view (the terminal dashboard, the live Foxglove stream, the
launcher's dashboard over Zenoh) reads of a run while it flies. One typed, versioned model;
the world builds it only when a view asks (``World.snapshot()``), and a snapshot that
crosses Zenoh is validated on arrival (:meth:`WorldSnapshot.decode`, ``None`` for a bad one).

Units: m, m/s, rad, s; ticks are counts. ``tick`` is the tick whose state the snapshot
shows (the one after the last tick served); ``t = tick * Ts``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from swarm_async.summary import MessageCounts, TrafficCounts

__all__ = ["MAX_SNAPSHOT_BYTES", "SNAPSHOT_VERSION", "UavSnapshot", "WorldSnapshot"]

#: the version of the snapshot; a published snapshot of another version is dropped
SNAPSHOT_VERSION = 1
#: the largest published snapshot a view accepts, bytes (about 2 kB per UAV)
MAX_SNAPSHOT_BYTES = 8 * 1024 * 1024

Vec4 = tuple[float, float, float, float]


class _Snap(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class UavSnapshot(_Snap):
    """One UAV as the world sees it: true ``state`` (px m, py m, v m/s, theta rad), whether it
    claims the tracker role, its agent alive, down by the fault schedule; its newest control
    message's counters and neighbour ages (ticks); solves, trigger counts, newest solve time
    (ms), ticks it did not answer; neighbours it reports lost."""

    state: Vec4
    tracker: bool
    alive: bool
    down: bool = False
    messages: MessageCounts | None = None  # None before its first control message
    traffic: TrafficCounts | None = None
    ages: dict[str, int] = {}  # neighbour id -> age of its newest prediction, ticks
    lost: list[int] = []
    solves: int = Field(default=0, ge=0)
    fired: dict[str, int] = {}
    solve_ms: float | None = None
    missed: int = Field(default=0, ge=0)

    def message_count(self, name: str) -> int:
        """One of its message counters (``sent``, ``received``, ``dropped``, ``late``,
        ``rejected``); 0 before its first control message."""
        return 0 if self.messages is None else int(getattr(self.messages, name))

    @property
    def max_age(self) -> int | None:
        """The oldest neighbour prediction it holds, ticks (None without neighbours)."""
        return max(self.ages.values()) if self.ages else None


class WorldSnapshot(_Snap):
    """The run after ``tick`` ticks of ``ticks``: every UAV, each formation edge's distance
    error (``"a-b"`` -> m, signed) and shape error (m), the tracker's virtual target ``vt``
    (m) and reference heading ``psi`` (rad), the smallest separation and obstacle clearance
    seen so far (m; None: one UAV, no obstacle), the wall time since the run started (s);
    with ``[network.radio]`` each formation link's recent mean chance of loss (``"a>b"``),
    with ``[world.wind]`` the wind at each UAV (x, y, m/s)."""

    v: Literal[1] = 1  # SNAPSHOT_VERSION
    scenario: str
    tick: int = Field(ge=0)
    ticks: int = Field(ge=0)
    t: float
    transport: str
    clock: str
    wall_s: float = Field(ge=0.0)
    uavs: dict[int, UavSnapshot]
    distance_errors: dict[str, float] = {}
    shape_errors: dict[str, float] = {}
    vt: tuple[float, float] | None = None
    psi: float | None = None
    min_separation_m: float | None = None
    min_clearance_m: float | None = None
    paused: bool = False
    link_quality: dict[str, float] = {}
    wind_mps: dict[int, tuple[float, float]] = {}

    def by_id(self) -> list[tuple[int, UavSnapshot]]:
        """The UAVs sorted by id."""
        return sorted(self.uavs.items())

    @property
    def solves(self) -> int:
        """Solves of every UAV so far."""
        return sum(u.solves for u in self.uavs.values())

    def encode(self) -> bytes:
        """The snapshot as JSON bytes (what a served world publishes)."""
        return self.model_dump_json().encode("utf-8")

    @classmethod
    def decode(cls, payload: bytes, max_bytes: int) -> WorldSnapshot | None:
        """A published snapshot, validated; None when it is oversized, malformed, of
        another version (a view shows the last good one)."""
        if len(payload) > max_bytes:
            return None
        try:
            return cls.model_validate_json(payload)
        except ValidationError:
            return None
