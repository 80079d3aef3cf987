"""Versioned wire messages (JSON), strictly validated; bad ones are rejected with a reason.

Every message carries ``v`` (schema version), ``kind``, ``run_id`` and the sender. Decoding
checks, in order: size cap, JSON/schema (no extra fields, no NaN/inf, right types), run id,
sender id against the key, and for predictions the horizon length. A failure raises
:class:`MessageRejected` whose ``reason`` is one of :data:`REJECT_REASONS`; receivers count
it and drop the message.
"""

from __future__ import annotations

import json
from typing import Annotated, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from transport.keys import sender_of

REJECT_REASONS = (
    "oversized",
    "malformed",
    "version",
    "foreign-run",
    "sender-mismatch",
    "bad-horizon",
)

Vec2 = tuple[float, float]
Vec4 = tuple[float, float, float, float]


class Wire(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=False)


class Envelope(Wire):
    """The head of every message: schema version ``v``, ``kind`` (each message fixes it to
    its own literal) and ``run_id``, in this order on the wire."""

    v: Literal[1] = 1
    kind: str
    run_id: str


class FromUav(Envelope):
    """A message a UAV sends: the head, then its ``sender`` id (checked against the key)."""

    sender: int = Field(ge=1)


class FromUavAtTick(FromUav):
    """A UAV message whose sender's ``tick`` follows the sender on the wire."""

    tick: int = Field(ge=0)


class TargetInfo(Wire):
    """Virtual target state (arc length m, speed m/s) valid at ``tick``, owned by ``owner``."""

    s: float
    speed: float = Field(ge=0.0)
    tick: int = Field(ge=0)
    owner: int = Field(ge=1)
    epoch: int = Field(ge=0, description="increments at every tracker handover")


class ObstacleInfo(Wire):
    id: int = Field(ge=1)
    center: Vec2
    radius: float = Field(gt=0.0)
    safe_distance: float = Field(gt=0.0)


class LeaseInfo(Wire):
    """A tracker lease: ``holder`` tracks from tick ``start`` to ``end`` (exclusive).

    ``phase``: "offer" (owner -> holder), "ack" (holder -> owner), "confirm" (owner -> holder).
    """

    lease_id: int = Field(ge=0)
    owner: int = Field(ge=1)
    holder: int = Field(ge=1)
    start: int = Field(ge=0)
    end: int = Field(ge=0)
    obstacle: int | None = None
    phase: Literal["offer", "ack", "confirm"]
    target: TargetInfo | None = None


class RequestInfo(Wire):
    """"Send me your current prediction": UAV ``uav``'s heartbeat named prediction ``seq``,
    which the requester does not hold (``network.publish = "on_event"`` recovery)."""

    uav: int = Field(ge=1)
    seq: int = Field(ge=0)


class PredictionMsg(FromUav):
    """UAV -> neighbours: predicted states for ticks tick..tick+Np, plus coordination."""

    kind: Literal["prediction"] = "prediction"
    seq: int = Field(ge=0)
    tick: int = Field(ge=0)
    states: list[Vec4]
    tracker: bool
    target: TargetInfo | None = None
    obstacles: list[ObstacleInfo] = []
    leases: list[LeaseInfo] = []
    incarnation: int = Field(default=0, ge=0, description="the sender's agent incarnation "
                             "(0 = first start; a restart counts up); (incarnation, seq) orders")
    requests: list[RequestInfo] = []


class HeartbeatMsg(FromUavAtTick):
    """UAV -> neighbours (``on_event``): alive at ``tick``, and prediction ``seq`` still holds."""

    kind: Literal["heartbeat"] = "heartbeat"
    seq: int = Field(ge=0)
    requests: list[RequestInfo] = []


class RequestMsg(FromUavAtTick):
    """UAV -> neighbours (``on_event``): asks the named UAVs for their current prediction,
    sent when the requester has nothing else to send this tick."""

    kind: Literal["request"] = "request"
    requests: list[RequestInfo] = Field(min_length=1)


class IdleMsg(FromUavAtTick):
    """UAV -> neighbours (``on_event``, lockstep clock only): "nothing new at ``tick``", the
    marker that lets a lockstep neighbour stop waiting; it carries no information."""

    kind: Literal["idle"] = "idle"


#: every message a UAV publishes on its prediction key, by ``kind``
BROADCAST_KINDS: dict[str, type[Wire]] = {
    "prediction": PredictionMsg,
    "heartbeat": HeartbeatMsg,
    "request": RequestMsg,
    "idle": IdleMsg,
}


class TrafficInfo(Wire):
    """A sensed UAV that is not a neighbour (the world's simulated onboard sensor)."""

    uav: int = Field(ge=1)
    state: Vec4


class StateMsg(Envelope):
    """World -> UAV i: its true state at ``tick`` and the obstacles within its range."""

    kind: Literal["state"] = "state"
    tick: int = Field(ge=0)
    t: float
    uav: int = Field(ge=1)
    state: Vec4
    obstacles: list[ObstacleInfo] = []
    traffic: list[TrafficInfo] = []
    final: bool = False
    # [network.radio]: the chance that a message from each other UAV (sender id) to this UAV
    # is lost, from the true positions at ``tick``: the receiver's link-quality input
    link_loss: dict[int, Annotated[float, Field(ge=0.0, le=1.0)]] = {}


class HandoverNote(Wire):
    """A completed handover as seen by the new tracker (logged by the world)."""

    from_uav: int
    to_uav: int
    obstacle: int | None
    phase: Literal["switch", "return", "resume"]
    messages: int


class LinkCounts(Wire):
    """What this UAV's impairment layer did to the neighbour messages sent before the tick
    ([network.radio]): lost to the link quality, dropped by a full sender queue, delayed by
    a sender queue, and the longest such delay (ticks)."""

    radio_lost: int = Field(default=0, ge=0)
    queue_full: int = Field(default=0, ge=0)
    queued: int = Field(default=0, ge=0)
    max_queue_delay_ticks: int = Field(default=0, ge=0)
class MessageCountsWire(Wire):
    """The wire's record of one UAV's cumulative message counters (in every control
    message): predictions sent, received and used, lost by the network among the neighbour
    messages sent before this tick, late, rejected. The wire's own record (version ``v`` of
    the envelope); the results file has its own (``swarm_async.summary.MessageCounts``) and
    the world converts at the boundary."""

    sent: int = 0
    received: int = 0
    dropped: int = 0
    late: int = 0
    rejected: int = 0


class TrafficCountsWire(Wire):
    """The wire's record of what one UAV put on and took off the UAV-UAV network, by kind
    of message, as messages and payload bytes; ``recovery_requests``/``recovered``: the
    neighbour predictions it asked for and got; ``reasons``: why its ``on_event``
    predictions went out. The wire's own record, converted by the world to the results
    file's ``swarm_async.summary.TrafficCounts``."""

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


class ControlMsg(FromUavAtTick):
    """UAV -> world: the control for ``tick`` and the rest of the plan, plus telemetry."""

    kind: Literal["control"] = "control"
    control: Vec2
    plan: list[Vec2]  # u(tick) .. u(tick + Np - 1): the world applies it if later ticks go unanswered
    solved: bool
    fired: list[str] = []
    cost: float | None = None
    solve_ms: float | None = None
    tracker: bool
    target: TargetInfo | None = None
    on_arc: bool = False
    distance_to_target: float | None = None
    desired_distance: float | None = None
    counters: MessageCountsWire = MessageCountsWire()
    traffic: TrafficCountsWire = TrafficCountsWire()
    neighbour_age_ticks: dict[str, int] = {}
    handovers: list[HandoverNote] = []
    detected: list[int] = []
    rejections: list[str] = []
    violation_m: float = Field(default=0.0, ge=0.0)  # hard-constraint violation of the plan flown, m
    fallback: str | None = Field(default=None, max_length=64)  # escape manoeuvre flown, if any
    incarnation: int = Field(default=0, ge=0, description="the sender's agent incarnation")
    link_counts: LinkCounts | None = None  # with [network.radio] only


class ByeMsg(Envelope):
    """World -> everyone: the run is over."""

    kind: Literal["bye"] = "bye"
    tick: int = Field(ge=0)
    reason: str


Message = PredictionMsg | HeartbeatMsg | RequestMsg | IdleMsg | StateMsg | ControlMsg | ByeMsg


class MessageRejected(Exception):
    """A received message that is dropped; ``reason`` is one of REJECT_REASONS."""

    def __init__(self, reason: str, detail: str) -> None:
        assert reason in REJECT_REASONS
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}")


def encode(message: Wire) -> bytes:
    return message.model_dump_json().encode("utf-8")


WireT = TypeVar("WireT", bound=Wire)


def decode(
    model: type[WireT],
    payload: bytes,
    *,
    key: str,
    run_id: str,
    max_bytes: int,
    horizon: int | None = None,
) -> WireT:
    """Validate ``payload`` as ``model`` received on ``key``; raise MessageRejected."""
    if len(payload) > max_bytes:
        raise MessageRejected("oversized", f"{len(payload)} bytes > {max_bytes} on {key}")
    try:
        message = model.model_validate_json(payload)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        if where == "v":
            raise MessageRejected("version", f"unsupported version on {key}") from None
        raise MessageRejected("malformed", f"{where}: {first['msg']} on {key}") from None
    message_run_id = getattr(message, "run_id", None)  # every top-level message has one
    if message_run_id != run_id:
        raise MessageRejected("foreign-run", f"run {message_run_id!r} on {key}")
    key_sender = sender_of(key)
    sender = getattr(message, "sender", None)
    if sender is not None and key_sender is not None and key_sender != sender:
        raise MessageRejected("sender-mismatch", f"sender {sender} on {key}")
    if horizon is not None and isinstance(message, PredictionMsg):
        if len(message.states) != horizon + 1:
            raise MessageRejected(
                "bad-horizon", f"{len(message.states)} states, expected {horizon + 1} on {key}"
            )
    if horizon is not None and isinstance(message, ControlMsg) and len(message.plan) != horizon:
        raise MessageRejected("bad-horizon", f"{len(message.plan)} plan steps on {key}")
    return message


def decode_broadcast(
    payload: bytes, *, key: str, run_id: str, max_bytes: int, horizon: int | None = None
) -> Wire:
    """Decode any message a UAV publishes on its prediction key (:data:`BROADCAST_KINDS`),
    with the checks of :func:`decode`. The ``kind`` picks the model; a payload whose kind is
    missing or unknown is validated as a prediction, so it fails exactly as it always did."""
    if len(payload) > max_bytes:
        raise MessageRejected("oversized", f"{len(payload)} bytes > {max_bytes} on {key}")
    model: type[Wire] = PredictionMsg
    try:
        head = json.loads(payload)
    except (ValueError, RecursionError):  # not JSON: the prediction decode says why
        head = None
    if isinstance(head, dict) and isinstance(head.get("kind"), str):
        model = BROADCAST_KINDS.get(head["kind"], PredictionMsg)
    return decode(model, payload, key=key, run_id=run_id, max_bytes=max_bytes, horizon=horizon)
