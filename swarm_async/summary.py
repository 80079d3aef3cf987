"""The run summary (``summary.json``): one typed, versioned model that the world produces
and every consumer reads (the CLI's result line, ``compare``, ``sweep``, the report, the
launcher, the benchmarks and the tests).

Field order is the order of the keys in the file. The format is documented in
docs/results-format.md; tests/agents/test_results_format_doc.py checks that every field
declared here is documented there. Adding a summary key is adding a field here (with its
docstring in the docs); the writer (:meth:`RunSummary.to_json`) and every reader follow.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

#: the version of the results-folder format this model reads and writes
SUMMARY_SCHEMA = 1


class _Record(BaseModel):
    """A frozen, strict record: unknown keys are an error, NaN/inf are not numbers."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              populate_by_name=True)


class MessageCounts(_Record):
    """Cumulative message counters of one UAV (the wire carries them in every control
    message): predictions sent, received and used, lost by the network among the
    messages sent before this tick (received and lost over every UAV heard: every other UAV), late, rejected."""

    sent: int = 0
    received: int = 0
    dropped: int = 0
    late: int = 0
    rejected: int = 0


class TrafficCounts(_Record):
    """What one UAV put on and took off the UAV-UAV network, by kind of message, as
    messages and payload bytes; ``recovery_requests``/``recovered``: the neighbour
    predictions it asked for and got; ``reasons``: why its ``on_event`` predictions went out
    (swarm_async/publish.py)."""

    predictions_sent: int = 0
    prediction_bytes_sent: int = 0
    heartbeats_sent: int = 0
    heartbeat_bytes_sent: int = 0
    requests_sent: int = 0
    request_bytes_sent: int = 0
    markers_sent: int = 0
    marker_bytes_sent: int = 0
    predictions_received: int = 0
    prediction_bytes_received: int = 0
    heartbeats_received: int = 0
    heartbeat_bytes_received: int = 0
    requests_received: int = 0
    request_bytes_received: int = 0
    markers_received: int = 0
    marker_bytes_received: int = 0
    recovery_requests: int = 0
    recovered: int = 0
    reasons: dict[str, int] = {}


#: the kinds of message a UAV sends (``<kind>s_sent``, ``<kind>_bytes_sent`` in TrafficCounts)
TRAFFIC_KINDS = ("prediction", "heartbeat", "request", "marker")


class UavSummary(_Record):
    """One UAV over the run: FHOCP solves (by firing condition), its last reported message
    and traffic counters, and the ticks at which the world applied its stored plan."""

    solves: int
    fired: dict[str, int]
    messages: MessageCounts
    traffic: TrafficCounts
    missed_ticks: int


class NetworkUavSummary(_Record):
    """One UAV on the radio network ([network.radio] only): the payload bytes it put on the
    air (predictions, heartbeats, requests: ``bytes_sent``, and per simulated second), and
    what happened to the neighbour messages sent to it before its last tick: lost to the
    radio link, dropped because the sender's transmit queue was full, delayed by the
    sender's queue, and the longest such delay (ticks)."""

    bytes_sent: int = 0
    bytes_per_s: float = 0.0
    radio_lost: int = 0
    queue_full: int = 0
    queued: int = 0
    max_queue_delay_ticks: int = 0


class FormationSummary(_Record):
    """Formation figures (swarm_async/metrics.py), s and m; None where undefined (never
    settled, or no tick)."""

    settle_time_s: float | None = None
    max_distance_error_after_settle_m: float | None = None
    rms_distance_error_m: float | None = None
    max_shape_error_after_settle_m: float | None = None
    steady_from_s: float | None = None
    max_distance_error_steady_m: float | None = None
    rms_distance_error_steady_m: float | None = None
    max_shape_error_steady_m: float | None = None
    max_shape_error_final_m: float | None = None
    max_distance_error_final_m: float | None = None


class SafetySummary(_Record):
    """The safety mode flown and the ticks at which some UAV flew an escape or a plan that
    broke a hard constraint."""

    mode: str
    fallback_ticks: int = 0


class TrackerSwitch(_Record):
    """The tracker role passed ``from_uav`` -> ``to_uav`` at ``t_s`` (s)."""

    t_s: float
    from_uav: int = Field(alias="from")
    to_uav: int = Field(alias="to")


class SolveTimes(_Record):
    """Median and 95th percentile of the wall time of one FHOCP solve, ms."""

    median: float | None = None
    p95: float | None = None


class RunSummaryError(ValueError):
    """A ``summary.json`` this version cannot read (the message names the file)."""


class RunSummary(_Record):
    """``summary.json`` of one run (docs/results-format.md)."""

    schema_version: int = Field(default=SUMMARY_SCHEMA, alias="schema")
    scenario: str
    seed: int
    run_id: str
    transport: str
    clock: str
    deployment: str
    ticks: int
    sim_time_s: float
    wall_time_s: float
    # of wall_time_s, what the world spent waiting for every agent before its first tick (the
    # start-up of the agents: their processes, sessions and subscriptions); the flight
    # proper is wall_time_s - join_wait_s
    join_wait_s: float = 0.0
    complete: bool
    trigger: list[str]
    publish: str
    solves_total: int
    uavs: dict[str, UavSummary]
    formation: FormationSummary
    min_separation_m: float | None = None
    min_obstacle_clearance_m: float | None = None
    min_obstacle_safe_clearance_m: float | None = None
    obstacle_resettle_s: dict[str, float | None] = {}
    safety: SafetySummary
    tracker_switches: list[TrackerSwitch] = []
    ticks_without_single_tracker: int = 0
    solve_time_ms: SolveTimes = SolveTimes()
    world_rejected: int = 0
    join_refused: int = 0
    dead_processes: list[str] | None = Field(
        default=None, description="launch only: the child processes that exited before the end"
    )
    network: dict[str, NetworkUavSummary] | None = Field(
        default=None, description="[network.radio] only: bytes and radio/queue drops per UAV"
    )

    def as_file_object(self) -> dict[str, Any]:
        """The JSON object of the file: keys in field order, ``dead_processes`` and
        ``network`` only when known."""
        exclude = {k for k in ("dead_processes", "network") if getattr(self, k) is None}
        return self.model_dump(mode="json", by_alias=True, exclude=exclude)

    def to_json(self) -> str:
        """The file's text."""
        return json.dumps(self.as_file_object(), indent=2)

    def write(self, path: Path) -> None:
        path.write_text(self.to_json(), encoding="utf-8")

    @classmethod
    def read(cls, path: Path) -> RunSummary:
        """Parse ``path``; :class:`RunSummaryError` naming the file and the field if it is
        not a summary of :data:`SUMMARY_SCHEMA`."""
        try:
            raw = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise RunSummaryError(f"{path.name} in {path.parent} is not valid JSON: {exc}") from exc
        return cls.parse(raw, path)

    @classmethod
    def parse(cls, raw: object, path: Path) -> RunSummary:
        if not isinstance(raw, dict):
            raise RunSummaryError(f"{path.name} in {path.parent} is not a JSON object")
        if "schema" not in raw:
            raise RunSummaryError(f"{path.name} in {path.parent} has no 'schema' key")
        if raw["schema"] != SUMMARY_SCHEMA:
            raise RunSummaryError(
                f"{path.name} in {path.parent} has unknown schema {raw['schema']!r}"
                f" (this version reads schema {SUMMARY_SCHEMA})"
            )
        try:
            return cls.model_validate(raw)
        except ValidationError as exc:
            problems = "; ".join(
                f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors()
            )
            raise RunSummaryError(f"{path.name} in {path.parent}: {problems}") from None

    @property
    def settle_s(self) -> float | None:
        """When the formation settled, s (``formation.settle_time_s``; None: never)."""
        return self.formation.settle_time_s

    @property
    def uav_count(self) -> int:
        return len(self.uavs)

    def mean_traffic_per_uav(self) -> dict[str, float]:
        """Mean over the UAVs: messages and bytes sent by kind (``<kind>s_sent``,
        ``<kind>_bytes_sent``), ``messages_sent``/``bytes_sent`` (predictions, heartbeats and
        requests: the lockstep markers are a simulation device, apart) and the same per
        simulated second (``messages_per_s``, ``bytes_per_s``)."""
        n = max(1, len(self.uavs))
        traffic = [u.traffic for u in self.uavs.values()]
        out: dict[str, float] = {}
        for kind in TRAFFIC_KINDS:
            out[f"{kind}s_sent"] = sum(getattr(t, f"{kind}s_sent") for t in traffic) / n
            out[f"{kind}_bytes_sent"] = sum(getattr(t, f"{kind}_bytes_sent") for t in traffic) / n
        on_air = [k for k in TRAFFIC_KINDS if k != "marker"]
        out["messages_sent"] = sum(out[f"{k}s_sent"] for k in on_air)
        out["bytes_sent"] = sum(out[f"{k}_bytes_sent"] for k in on_air)
        seconds = self.sim_time_s or 1.0
        out["messages_per_s"] = out["messages_sent"] / seconds
        out["bytes_per_s"] = out["bytes_sent"] / seconds
        return out
