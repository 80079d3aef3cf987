"""Versioned wire messages, strictly validated; bad ones are rejected with a reason.

Every message carries ``v`` (schema version), ``kind``, ``run_id`` and the sender. Decoding
checks, in order: size cap, JSON/schema (no extra fields, no NaN/inf, right types), run id,
sender id against the key, and for predictions the horizon length. A failure raises
:class:`MessageRejected` whose ``reason`` is one of :data:`REJECT_REASONS`; receivers count
it and drop the message.

Predictions travel in the compact **frame** (:func:`encode` of a :class:`PredictionMsg`,
docs/results-format.md): a 12-byte head (:data:`FRAME_MAGIC`, the frame version
:data:`FRAME_VERSION`, the number of state rows, the header's length), the header as JSON
(every field but the states, validated by pydantic like any message) and the states as
little-endian float64, decoded straight into a read-only array (:class:`StateRows`). Every
other message, and a prediction in its JSON form (:func:`encode_json`; still accepted), is
JSON.
"""

from __future__ import annotations

import collections
import functools
import json
import struct
import threading
from collections.abc import Iterator
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, GetCoreSchemaHandler, ValidationError
from pydantic_core import core_schema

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

#: the first bytes of a prediction frame (no JSON text starts with them)
FRAME_MAGIC = b"\xa7SWP"
#: the frame layout's version (a frame of another version is rejected as "version")
FRAME_VERSION = 2
#: magic (4 bytes), frame version (u8), pad (u8), state rows (u16), header length (u32), LE
_FRAME_HEAD = struct.Struct("<4sBxHI")
#: at most this many state rows in a prediction (the horizon check is separate)
MAX_STATE_ROWS = 4096


class StateRows:
    """Predicted states, shape (rows, 4) float64, read-only and finite; a sequence of rows
    (``len``, indexing and iteration give 4-tuples), an array to numpy (``np.asarray``
    costs no copy), equal by value. Validated from rows of four numbers or an array."""

    __slots__ = ("array",)

    def __init__(self, values: Any) -> None:
        if isinstance(values, StateRows):
            array = values.array
        elif isinstance(values, np.ndarray):
            array = np.array(values, dtype=np.float64, copy=True)
        else:
            if not isinstance(values, (list, tuple)):
                raise ValueError("states must be a list of [px, py, v, theta] rows")
            for row in values:
                if (not isinstance(row, (list, tuple)) or len(row) != 4 or not all(
                        isinstance(x, (int, float)) and not isinstance(x, bool) for x in row)):
                    raise ValueError("every state row must be 4 numbers [px, py, v, theta]")
            try:
                array = np.array(values, dtype=np.float64).reshape(len(values), 4)
            except (OverflowError, ValueError, TypeError):
                raise ValueError("state values must be finite float64 numbers") from None
        if array.ndim != 2 or array.shape[1] != 4:
            raise ValueError(f"states must have shape (rows, 4), got {array.shape}")
        if array.shape[0] > MAX_STATE_ROWS:
            raise ValueError(f"at most {MAX_STATE_ROWS} state rows, got {array.shape[0]}")
        if not np.isfinite(array).all():
            raise ValueError("states must be finite (no NaN or infinity)")
        array.flags.writeable = False
        self.array: NDArray[np.float64] = array

    def __len__(self) -> int:
        return int(self.array.shape[0])

    def __getitem__(self, index: int) -> tuple[float, ...]:
        return tuple(self.array[index].tolist())

    def __iter__(self) -> Iterator[tuple[float, ...]]:
        return (tuple(row) for row in self.array.tolist())

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> NDArray[Any]:
        if dtype is None or dtype is float or np.dtype(dtype) == self.array.dtype:
            return self.array.copy() if copy else self.array
        return self.array.astype(dtype)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, StateRows):
            return bool(np.array_equal(self.array, other.array))
        if isinstance(other, (list, tuple)):
            return [tuple(r) for r in other] == list(self)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.array.tobytes())

    def __repr__(self) -> str:
        return f"StateRows({self.array.tolist()!r})"

    @classmethod
    def __get_pydantic_core_schema__(
        cls, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        return core_schema.no_info_plain_validator_function(
            cls,
            serialization=core_schema.plain_serializer_function_ser_schema(
                lambda rows: rows.array.tolist()),
        )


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

    ``phase``: "offer" (owner -> holder), "ack" (holder -> owner), "confirm" (owner -> holder:
    committed), "abort" (owner -> holder: abandoned, the owner keeps the role).
    """

    lease_id: int = Field(ge=0)
    owner: int = Field(ge=1)
    holder: int = Field(ge=1)
    start: int = Field(ge=0)
    end: int = Field(ge=0)
    obstacle: int | None = None
    phase: Literal["offer", "ack", "confirm", "abort"]
    target: TargetInfo | None = None


class RequestInfo(Wire):
    """"Send me your current prediction": UAV ``uav``'s heartbeat named prediction ``seq``,
    which the requester does not hold (``network.publish = "on_event"`` recovery)."""

    uav: int = Field(ge=1)
    seq: int = Field(ge=0)


class PredictionHeader(FromUav):
    """A prediction without its states: what a prediction frame carries as JSON."""

    kind: Literal["prediction"] = "prediction"
    seq: int = Field(ge=0)
    tick: int = Field(ge=0)
    tracker: bool
    target: TargetInfo | None = None
    obstacles: list[ObstacleInfo] = []
    leases: list[LeaseInfo] = []
    incarnation: int = Field(default=0, ge=0, description="the sender's agent incarnation "
                             "(0 = first start; a restart counts up); (incarnation, seq) orders")
    requests: list[RequestInfo] = []


class PredictionMsg(PredictionHeader):
    """UAV -> neighbours: predicted states for ticks tick..tick+Np (rows px, py, v, theta),
    plus coordination. On the wire as a frame (:func:`encode`)."""

    states: StateRows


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
    # lockstep: the UAVs that answered the tick before this one but not the one before that
    # (back from a pause or a restart): the lockstep wait also waits for their last message
    resumed: list[Annotated[int, Field(ge=1)]] = []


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
    message): predictions sent, received and used, lost by the network among the
    messages sent before this tick (received and lost over every UAV heard: every other UAV), late, rejected. The wire's own record (version ``v`` of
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
    """The wire bytes of ``message``: a frame for a prediction, JSON for the rest."""
    if isinstance(message, PredictionMsg):
        return encode_frame(message)
    return message.model_dump_json().encode("utf-8")


#: messages kept by :func:`encode_validated` and not yet received (more: the oldest
#: dropped, in O(1)). Bytes that never come back as the same object (an authenticating
#: layer wraps them, Zenoh copies them) fill it: so few that the messages held stay small
LOCAL_MESSAGES_SIZE = 512
# id(bytes) -> (those bytes, message), oldest first
_local_messages: collections.OrderedDict[int, tuple[bytes, Wire]] = collections.OrderedDict()
_local_lock = threading.Lock()


def encode_validated(message: Wire) -> bytes:
    """:func:`encode` of a message built by validation, all of it (no part of it made by
    ``model_construct`` or ``model_copy(update=...)``), kept with its bytes until received
    (at most :data:`LOCAL_MESSAGES_SIZE`): the first receiver in this process handed these
    very bytes (the in-memory bus passes the object on) takes the message as it is instead
    of parsing and validating it again (:func:`decode`; any later one parses them). The
    same message either way: a validated message validates again from its JSON to an equal
    one (floats written as their shortest round-trip form), and the size, run, sender and
    horizon checks are still made."""
    payload = encode(message)
    with _local_lock:
        _local_messages[id(payload)] = (payload, message)  # the entry keeps the id unique
        if len(_local_messages) > LOCAL_MESSAGES_SIZE:
            _local_messages.popitem(last=False)
    return payload


def encode_json(message: Wire) -> bytes:
    """The JSON form of any message (a prediction's states as rows of four numbers)."""
    return message.model_dump_json().encode("utf-8")


def encode_frame(message: PredictionMsg) -> bytes:
    """A prediction frame: head, header JSON, states as little-endian float64."""
    header = message.model_dump_json(exclude={"states"}).encode("utf-8")
    states = message.states.array
    return b"".join((
        _FRAME_HEAD.pack(FRAME_MAGIC, FRAME_VERSION, states.shape[0], len(header)),
        header, states.astype("<f8", copy=False).tobytes(),
    ))


def encode_prediction(header: PredictionHeader, states: NDArray[np.float64]) -> bytes:
    """The frame of the prediction ``header`` with ``states`` (rows, 4): the bytes
    :func:`encode` gives for the same :class:`PredictionMsg`, built straight from the array
    (no :class:`StateRows` copy, no second model); the states are checked as StateRows
    checks them (ValueError naming what is wrong)."""
    array = np.asarray(states, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 4:
        raise ValueError(f"states must have shape (rows, 4), got {array.shape}")
    if not 1 <= array.shape[0] <= MAX_STATE_ROWS:
        raise ValueError(f"1 to {MAX_STATE_ROWS} state rows, got {array.shape[0]}")
    if not np.isfinite(array).all():
        raise ValueError("states must be finite (no NaN or infinity)")
    text = header.model_dump_json().encode("utf-8")
    return b"".join((
        _FRAME_HEAD.pack(FRAME_MAGIC, FRAME_VERSION, array.shape[0], len(text)),
        text, array.astype("<f8", copy=False).tobytes(),
    ))


def _is_count(value: object, least: int) -> bool:
    """Whether ``value`` is an int (not a bool) of at least ``least``."""
    return type(value) is int and value >= least


def prediction_header(
    *,
    run_id: str,
    sender: int,
    tick: int,
    seq: int,
    tracker: bool,
    target: TargetInfo | None,
    obstacles: list[ObstacleInfo],
    leases: list[LeaseInfo],
    requests: list[RequestInfo],
    incarnation: int,
) -> PredictionHeader:
    """``PredictionHeader(...)`` of these fields, for a sender holding its parts validated
    (the target, obstacles, leases and requests as the models themselves): when every
    value is of the exact type and within the bounds validation would accept and return
    unchanged, the header is built without validating again (the instance state
    model_construct sets: the same fields, fields set and JSON); anything else is validated
    as always (ValidationError). Its receivers validate the frame's header as any."""
    if (type(run_id) is str and _is_count(sender, 1) and _is_count(tick, 0)
            and _is_count(seq, 0) and type(tracker) is bool and _is_count(incarnation, 0)
            and (target is None or type(target) is TargetInfo)
            and type(obstacles) is list and all(type(o) is ObstacleInfo for o in obstacles)
            and type(leases) is list and all(type(item) is LeaseInfo for item in leases)
            and type(requests) is list and all(type(r) is RequestInfo for r in requests)):
        header = PredictionHeader.__new__(PredictionHeader)
        _set_attribute(header, "__dict__", {
            "v": 1, "kind": "prediction", "run_id": run_id, "sender": sender, "seq": seq,
            "tick": tick, "tracker": tracker, "target": target, "obstacles": list(obstacles),
            "leases": list(leases), "incarnation": incarnation, "requests": list(requests)})
        _set_attribute(header, "__pydantic_fields_set__", set(_HEADER_FIELDS_GIVEN))
        _set_attribute(header, "__pydantic_extra__", None)
        _set_attribute(header, "__pydantic_private__", None)
        return header
    return PredictionHeader(run_id=run_id, sender=sender, tick=tick, seq=seq, tracker=tracker,
                            target=target, obstacles=obstacles, leases=leases,
                            requests=requests, incarnation=incarnation)


#: the fields :func:`prediction_header` is given (its header's fields set)
_HEADER_FIELDS_GIVEN = frozenset(("run_id", "sender", "tick", "seq", "tracker", "target",
                                  "obstacles", "leases", "requests", "incarnation"))
# the instance state prediction_header sets is all there is: every field, in order
assert list(PredictionHeader.model_fields) == [
    "v", "kind", "run_id", "sender", "seq", "tick", "tracker", "target", "obstacles", "leases",
    "incarnation", "requests"]
assert not PredictionHeader.__pydantic_post_init__ and not PredictionHeader.__private_attributes__


def is_frame(payload: bytes) -> bool:
    return payload[:4] == FRAME_MAGIC


def wire_text(payload: bytes) -> str:
    """Any payload as text: a valid prediction frame as the prediction's JSON form, anything
    else decoded as UTF-8 (invalid bytes replaced), for a watcher's log."""
    if is_frame(payload):
        try:
            return encode_json(decode_frame(payload, "?")).decode("utf-8")
        except MessageRejected as exc:
            return f"<rejected prediction frame: {exc}>"
    return payload.decode("utf-8", "replace")


def _invalid(exc: ValidationError, key: str) -> MessageRejected:
    """The rejection of a payload (or frame header) pydantic refused: ``version`` when the
    ``v`` field is what failed, else ``malformed`` naming the first failing field."""
    first = exc.errors()[0]
    where = ".".join(str(p) for p in first["loc"])
    if where == "v":
        return MessageRejected("version", f"unsupported version on {key}")
    return MessageRejected("malformed", f"{where}: {first['msg']} on {key}")


def decode_frame(payload: bytes, key: str) -> PredictionMsg:
    """A prediction frame's message (its run, sender and horizon not yet checked); raises
    MessageRejected ("version", "malformed")."""
    if len(payload) < _FRAME_HEAD.size:
        raise MessageRejected("malformed", f"a {len(payload)}-byte prediction frame on {key}")
    _, version, rows, header_len = _FRAME_HEAD.unpack_from(payload)
    if version != FRAME_VERSION:
        raise MessageRejected("version", f"prediction frame version {version} on {key}")
    body = _FRAME_HEAD.size + header_len
    if rows < 1 or rows > MAX_STATE_ROWS or len(payload) != body + rows * 32:
        raise MessageRejected("malformed", f"frame of {len(payload)} bytes does not hold "
                                           f"{rows} state rows on {key}")
    try:
        header = PredictionHeader.model_validate_json(payload[_FRAME_HEAD.size:body])
    except ValidationError as exc:
        raise _invalid(exc, key) from None
    try:  # straight from the bytes into the (copied, read-only) array, checked finite
        states = StateRows(np.frombuffer(payload, dtype="<f8", count=rows * 4,
                                         offset=body).reshape(rows, 4))
    except ValueError as exc:
        raise MessageRejected("malformed", f"states: {exc} on {key}") from None
    fields = dict(header.__dict__)  # every field of the header, validated above
    fields["states"] = states
    return _constructed_prediction(fields, header.model_fields_set | {"states"})


def _constructed_prediction(fields: dict[str, Any], fields_set: set[str]) -> PredictionMsg:
    """``PredictionMsg.model_construct(_fields_set=fields_set, **fields)`` for ``fields``
    naming every field (validated already): the instance state model_construct sets (no
    post-init, private attributes nor extras on this model), without its loop over the
    fields' aliases and defaults."""
    message = PredictionMsg.__new__(PredictionMsg)
    _set_attribute(message, "__dict__", fields)
    _set_attribute(message, "__pydantic_fields_set__", fields_set)
    _set_attribute(message, "__pydantic_extra__", None)
    _set_attribute(message, "__pydantic_private__", None)
    return message


_set_attribute = object.__setattr__
# what _constructed_prediction leaves out must not be there
assert not PredictionMsg.__pydantic_post_init__ and not PredictionMsg.__private_attributes__
assert PredictionMsg.model_config.get("extra") != "allow"


#: decoded prediction frames kept (:func:`decoded_frame`): a few ticks of a 1,000-UAV swarm
FRAME_CACHE_SIZE = 4096


@functools.lru_cache(maxsize=FRAME_CACHE_SIZE)
def decoded_frame(payload: bytes, key: str) -> PredictionMsg:
    """:func:`decode_frame`, once per distinct ``(payload, key)``: every UAV of a process
    hears every other UAV's prediction, so the same bytes arrive at each receiver; they are
    decoded once and the (frozen, read-only) message is shared. A rejected frame is not
    kept: it raises again at every receiver, and each counts it."""
    return decode_frame(payload, key)


@functools.lru_cache(maxsize=FRAME_CACHE_SIZE)
def _frame_facts(payload: bytes, key: str) -> tuple[PredictionMsg, bool, int]:
    """:func:`decoded_frame`, whether its sender is the UAV the key names (or the key names
    none), and its number of state rows: what :func:`_checked` reads that depends on the
    bytes and the key only."""
    message = decoded_frame(payload, key)
    key_sender = sender_of(key)
    return message, key_sender is None or key_sender == message.sender, len(message.states)


def _checked_frame(payload: bytes, key: str, run_id: str, horizon: int | None) -> PredictionMsg:
    """A prediction frame decoded (once per process) and checked as :func:`_checked` does,
    in the same order: run, sender, horizon."""
    message, sender_ok, rows = _frame_facts(payload, key)
    if message.run_id != run_id:
        raise MessageRejected("foreign-run", f"run {message.run_id!r} on {key}")
    if not sender_ok:
        raise MessageRejected("sender-mismatch", f"sender {message.sender} on {key}")
    if horizon is not None and rows != horizon + 1:
        raise MessageRejected("bad-horizon", f"{rows} states, expected {horizon + 1} on {key}")
    return message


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
    # taken out once received (the one receiver in this process: the world, or the UAV a
    # state is for), so only the messages on their way are held
    with _local_lock:  # the same lock as encode_validated's
        local = _local_messages.pop(id(payload), None)
    if local is not None and local[0] is payload and type(local[1]) is model:
        return _checked(local[1], key, run_id, horizon)
    if is_frame(payload):
        if model is not PredictionMsg:
            raise MessageRejected("malformed", f"a prediction frame where a {model.__name__} "
                                               f"was expected on {key}")
        if type(payload) is bytes:
            return _checked_frame(payload, key, run_id, horizon)  # type: ignore[return-value]
        return _checked(decode_frame(payload, key), key, run_id, horizon)  # type: ignore[return-value]
    try:
        message = model.model_validate_json(payload)
    except ValidationError as exc:
        raise _invalid(exc, key) from None
    return _checked(message, key, run_id, horizon)


def _checked(message: WireT, key: str, run_id: str, horizon: int | None) -> WireT:
    """``message`` after the run, sender and horizon checks of :func:`decode`."""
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
    if payload[:4] == FRAME_MAGIC:
        if type(payload) is bytes:
            return _checked_frame(payload, key, run_id, horizon)
        return decode(model, payload, key=key, run_id=run_id, max_bytes=max_bytes, horizon=horizon)
    try:
        head = json.loads(payload)
    except (ValueError, RecursionError):  # not JSON: the prediction decode says why
        head = None
    if isinstance(head, dict) and isinstance(head.get("kind"), str):
        model = BROADCAST_KINDS.get(head["kind"], PredictionMsg)
    return decode(model, payload, key=key, run_id=run_id, max_bytes=max_bytes, horizon=horizon)
