"""The compact prediction frame: the states as float64 bytes behind a validated JSON header,
decoded straight into an array, and rejected as strictly as the JSON form."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from transport.messages import (
    FRAME_MAGIC,
    REJECT_REASONS,
    LeaseInfo,
    MessageRejected,
    PredictionHeader,
    PredictionMsg,
    StateMsg,
    StateRows,
    TargetInfo,
    decode,
    decode_broadcast,
    decode_frame,
    encode,
    encode_json,
    encode_prediction,
)

KEY = "swarm/run-a/uav/2/prediction"
HORIZON = 10
STATES = np.random.default_rng(4).normal([800.0, -300.0, 25.0, 0.5], [400.0, 400.0, 3.0, 1.0],
                                          (HORIZON + 1, 4))  # full-precision floats, as flown
MSG = PredictionMsg(
    run_id="run-a", sender=2, seq=3, tick=7, tracker=True, states=StateRows(STATES),
    target=TargetInfo(s=120.5, speed=24.0, tick=7, owner=2, epoch=1),
    leases=[LeaseInfo(lease_id=1, owner=2, holder=3, start=10, end=20, phase="offer")],
)


def receive(payload: bytes, key: str = KEY, run_id: str = "run-a", max_bytes: int = 65536):
    return decode_broadcast(payload, key=key, run_id=run_id, max_bytes=max_bytes, horizon=HORIZON)


def reason(payload: bytes, **kwargs) -> str:
    with pytest.raises(MessageRejected) as info:
        receive(payload, **kwargs)
    return info.value.reason


def test_a_frame_decodes_to_the_same_message_with_its_states_as_an_array() -> None:
    frame = encode(MSG)
    assert frame.startswith(FRAME_MAGIC)
    got = receive(frame)
    assert isinstance(got, PredictionMsg)
    assert got == MSG
    array = np.asarray(got.states)
    assert array.dtype == np.float64 and array.shape == (HORIZON + 1, 4)
    assert array.tobytes() == STATES.tobytes()  # float64 on the wire: exact
    assert not array.flags.writeable


def test_the_frame_is_smaller_than_the_json_form() -> None:
    # 8 bytes a number instead of ~19 characters of a full-precision float in JSON
    assert len(encode(MSG)) < 0.75 * len(encode_json(MSG))


def test_the_json_form_of_a_prediction_is_still_accepted() -> None:
    assert receive(encode_json(MSG)) == MSG


def test_each_bad_frame_is_rejected_with_its_reason() -> None:
    frame = encode(MSG)
    head_len = 12
    rows_at = 6
    nan = bytearray(frame)
    nan[-8:] = struct.pack("<d", math.nan)
    assert reason(bytes(nan)) == "malformed"
    inf = bytearray(frame)
    inf[-16:-8] = struct.pack("<d", math.inf)
    assert reason(bytes(inf)) == "malformed"
    assert reason(frame[:-8]) == "malformed"  # truncated
    assert reason(frame + b"\0" * 8) == "malformed"  # trailing bytes
    assert reason(frame[:head_len - 1]) == "malformed"
    version = bytearray(frame)
    version[4] = 3
    assert reason(bytes(version)) == "version"
    assert reason(frame, max_bytes=len(frame) - 1) == "oversized"
    assert reason(frame, run_id="run-b") == "foreign-run"
    assert reason(frame, key="swarm/run-a/uav/3/prediction") == "sender-mismatch"
    short = MSG.model_copy(update={"states": StateRows(STATES[:-1])})
    assert reason(encode(short)) == "bad-horizon"
    lying_rows = bytearray(frame)
    struct.pack_into("<H", lying_rows, rows_at, HORIZON)  # says 10 rows, carries 11
    assert reason(bytes(lying_rows)) == "malformed"
    header_garbage = bytearray(frame)
    header_garbage[head_len] = ord("[")
    assert reason(bytes(header_garbage)) == "malformed"
    with pytest.raises(MessageRejected) as info:  # a frame is a prediction, nothing else
        decode(StateMsg, frame, key=KEY, run_id="run-a", max_bytes=65536)
    assert info.value.reason == "malformed"


@given(position=st.integers(min_value=0), value=st.integers(min_value=0, max_value=255))
@settings(max_examples=300, deadline=None)
def test_any_changed_byte_decodes_validly_or_is_rejected(position: int, value: int) -> None:
    frame = bytearray(encode(MSG))
    frame[position % len(frame)] = value
    try:
        got = receive(bytes(frame))
    except MessageRejected as exc:
        assert exc.reason in REJECT_REASONS
        return
    assert isinstance(got, PredictionMsg) and got.sender == 2 and got.run_id == "run-a"
    assert len(got.states) == HORIZON + 1
    assert np.all(np.isfinite(np.asarray(got.states)))


@given(payload=st.binary(max_size=200))
@settings(max_examples=200, deadline=None)
def test_random_bytes_behind_the_magic_are_rejected_not_raised(payload: bytes) -> None:
    try:
        receive(FRAME_MAGIC + payload)
    except MessageRejected as exc:
        assert exc.reason in REJECT_REASONS


@pytest.mark.parametrize("bad", [
    [[1.0, 2.0, 3.0]], [[1.0, 2.0, 3.0, float("nan")]], [[1.0, 2.0, 3.0, True]],
    [["1", 2.0, 3.0, 4.0]], "rows", [[1e400, 0.0, 0.0, 0.0]], [[10**400, 0, 0, 0]],
])
def test_state_rows_refuse_anything_but_finite_rows_of_four_numbers(bad: object) -> None:
    with pytest.raises(ValueError):
        StateRows(bad)


async def test_a_skewed_clock_restamps_its_own_prediction_frame() -> None:
    import asyncio

    from agents.fault_injector import SkewedTransport
    from transport.impairments import ImpairmentPolicy
    from transport.memory import MemoryBus, MemoryTransport

    bus = MemoryBus()
    got: list[PredictionMsg] = []
    async with asyncio.timeout(10):
        listener = MemoryTransport(bus)
        await listener.subscribe(KEY, lambda d: got.append(receive(d.payload)))
        skewed = SkewedTransport(MemoryTransport(bus), ImpairmentPolicy(seed=1), 2,
                                 lambda tick: 3, "run-a")
        await skewed.publish(KEY, encode(MSG), sent_tick=MSG.tick)
        while not got:
            await asyncio.sleep(0.01)
        await skewed.close()
        await listener.close()
    assert got[0].tick == MSG.tick + 3
    assert got[0].model_copy(update={"tick": MSG.tick}) == MSG


def test_the_same_frame_is_decoded_once_and_checked_at_every_receiver() -> None:
    """Every UAV hears every other UAV's prediction, so the same bytes reach each receiver
    of a process: the frame is decoded once and the message shared, but the receiver's
    own checks (run, sender against the key, horizon, size) still apply to each, and a
    rejected frame is rejected again at every receiver (each counts it)."""
    frame = encode(MSG.model_copy(update={"seq": 11}))
    first = receive(frame)
    assert receive(bytes(bytearray(frame))) is first  # equal bytes: the same message
    assert reason(frame, run_id="run-b") == "foreign-run"
    assert reason(frame, key="swarm/run-a/uav/5/prediction") == "sender-mismatch"
    assert reason(frame, max_bytes=len(frame) - 1) == "oversized"
    with pytest.raises(MessageRejected) as info:
        decode_broadcast(frame, key=KEY, run_id="run-a", max_bytes=65536, horizon=HORIZON + 1)
    assert info.value.reason == "bad-horizon"
    broken = frame[:-8] + struct.pack("<d", math.nan)
    assert reason(broken) == "malformed"
    assert reason(broken) == "malformed"


def test_a_frame_built_from_the_header_and_the_array_is_the_messages_frame() -> None:
    """encode_prediction (what an agent publishes) gives encode(PredictionMsg)'s bytes, and
    refuses states StateRows refuses."""
    header = PredictionHeader(**{k: getattr(MSG, k) for k in PredictionHeader.model_fields})
    assert encode_prediction(header, STATES) == encode(MSG)
    for bad in (STATES[:, :3], np.zeros((0, 4)), np.where(np.eye(HORIZON + 1, 4) > 0, np.nan, 1.0)):
        with pytest.raises(ValueError):
            encode_prediction(header, bad)


def test_a_decoded_frame_is_the_model_construct_of_its_header() -> None:
    """decode_frame builds the message as model_construct did (fields, fields set, no
    extras nor private attributes, the same JSON)."""
    header = PredictionHeader(run_id="r", sender=2, tick=3, seq=4, tracker=True,
                              target=TargetInfo(s=1.0, speed=2.0, tick=3, owner=2, epoch=0))
    states = np.random.default_rng(7).normal(size=(11, 4))
    message = decode_frame(encode_prediction(header, states), "k")
    parsed = PredictionHeader.model_validate_json(header.model_dump_json())
    reference = PredictionMsg.model_construct(
        _fields_set=parsed.model_fields_set | {"states"},
        **{name: getattr(parsed, name) for name in PredictionHeader.model_fields},
        states=message.states)
    assert message == reference
    assert message.model_fields_set == reference.model_fields_set
    assert message.__pydantic_extra__ is None and message.__pydantic_private__ is None
    assert message.model_dump_json() == reference.model_dump_json()


def test_a_header_of_validated_parts_is_the_validated_header() -> None:
    """prediction_header builds, from validated parts, the header validation builds (same
    fields, fields set and JSON), and validates anything else as always."""
    from pydantic import ValidationError

    from transport.messages import ObstacleInfo, RequestInfo, prediction_header

    rng = np.random.default_rng(8)
    for _ in range(200):
        fields = dict(
            run_id="run-" + str(int(rng.integers(100))), sender=int(rng.integers(1, 9)),
            tick=int(rng.integers(0, 500)), seq=int(rng.integers(0, 500)),
            tracker=bool(rng.random() < 0.5),
            target=None if rng.random() < 0.3 else TargetInfo(
                s=float(rng.normal(0, 1e3)), speed=float(rng.uniform(0, 40)),
                tick=int(rng.integers(0, 9)), owner=1, epoch=int(rng.integers(0, 3))),
            obstacles=[ObstacleInfo(id=i, center=(float(rng.normal()), 3.0), radius=10.0,
                                    safe_distance=5.0) for i in range(1, int(rng.integers(0, 4)) + 1)],
            leases=[LeaseInfo(lease_id=1, owner=1, holder=2, start=3, end=9, phase="offer")]
            if rng.random() < 0.3 else [],
            requests=[RequestInfo(uav=2, seq=int(rng.integers(0, 9)))] if rng.random() < 0.3 else [],
            incarnation=int(rng.integers(0, 3)))
        built, validated = prediction_header(**fields), PredictionHeader(**fields)
        assert built == validated and built.__dict__ == validated.__dict__
        assert list(built.__dict__) == list(validated.__dict__)
        assert built.model_fields_set == validated.model_fields_set
        assert built.model_dump_json() == validated.model_dump_json()
    # not of the exact types (a numpy bool, a negative seq): validated, as always
    odd = dict(run_id="r", sender=1, tick=0, seq=0, tracker=np.bool_(True), target=None,
               obstacles=[], leases=[], requests=[], incarnation=0)
    assert prediction_header(**odd) == PredictionHeader(**odd)
    with pytest.raises(ValidationError):
        prediction_header(**{**odd, "seq": -1})
