"""Messages encoded in this process (encode_validated): a receiver handed those very bytes
takes the validated message instead of parsing it again, and it is the message decoding the
bytes gives; the size, run, sender and horizon checks are still made."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from transport import messages
from transport.messages import (
    ControlMsg,
    MessageCountsWire,
    MessageRejected,
    ObstacleInfo,
    StateMsg,
    TargetInfo,
    TrafficInfo,
    decode,
    encode,
    encode_validated,
)

HORIZON = 10
RNG = np.random.default_rng(7)
CONTROL = ControlMsg(
    run_id="run-a", sender=2, tick=40, control=tuple(RNG.normal(size=2).tolist()),
    plan=[tuple(r) for r in RNG.normal(size=(HORIZON, 2)).tolist()], solved=True,
    fired=["E2"], cost=float(RNG.uniform(1e3, 1e6)), solve_ms=1.7, tracker=False,
    target=TargetInfo(s=float(RNG.uniform(0, 3e3)), speed=24.1, tick=40, owner=1, epoch=2),
    distance_to_target=float(RNG.normal()), counters=MessageCountsWire(sent=4, received=8),
    neighbour_age_ticks={"1": 1, "3": 2}, violation_m=0.25,
)
STATE = StateMsg(
    run_id="run-a", tick=40, t=20.0, uav=2, state=tuple(RNG.normal(size=4).tolist()),
    obstacles=[ObstacleInfo(id=1, center=(10.0, -3.5), radius=30.0, safe_distance=20.0)],
    traffic=[TrafficInfo(uav=3, state=tuple(RNG.normal(size=4).tolist()))],
    link_loss={1: 0.125, 3: 0.5},
)
CONTROL_KEY = "swarm/run-a/uav/2/control"
STATE_KEY = "swarm/run-a/world/state/2"


def received(model, payload: bytes, key: str, run_id: str = "run-a", max_bytes: int = 65536):
    return decode(model, payload, key=key, run_id=run_id, max_bytes=max_bytes, horizon=HORIZON)


@pytest.mark.parametrize(("msg", "key"), [(CONTROL, CONTROL_KEY), (STATE, STATE_KEY)])
def test_the_same_bytes_give_the_sent_message_equal_to_what_decoding_them_gives(msg, key) -> None:
    payload = encode_validated(msg)
    assert payload == encode(msg)
    got = received(type(msg), payload, key)
    assert got is msg  # not parsed again
    parsed = received(type(msg), bytes(bytearray(payload)), key)  # a copy: parsed
    assert parsed is not msg
    assert parsed == msg and encode(parsed) == payload


def test_the_checks_after_parsing_are_still_made_on_a_kept_message() -> None:
    with pytest.raises(MessageRejected) as info:
        received(ControlMsg, encode_validated(CONTROL), CONTROL_KEY, run_id="run-b")
    assert info.value.reason == "foreign-run"
    with pytest.raises(MessageRejected) as info:
        received(ControlMsg, encode_validated(CONTROL), "swarm/run-a/uav/3/control")
    assert info.value.reason == "sender-mismatch"
    with pytest.raises(MessageRejected) as info:
        decode(ControlMsg, encode_validated(CONTROL), key=CONTROL_KEY, run_id="run-a",
               max_bytes=65536, horizon=HORIZON + 1)
    assert info.value.reason == "bad-horizon"
    payload = encode_validated(CONTROL)
    with pytest.raises(MessageRejected) as info:
        received(ControlMsg, payload, CONTROL_KEY, max_bytes=len(payload) - 1)
    assert info.value.reason == "oversized"
    assert received(ControlMsg, payload, CONTROL_KEY) is CONTROL  # the size cap keeps it


def test_a_kept_message_is_taken_once_then_its_bytes_are_parsed() -> None:
    payload = encode_validated(STATE)
    assert received(StateMsg, payload, STATE_KEY) is STATE
    again = received(StateMsg, payload, STATE_KEY)  # a second receiver of the same bytes
    assert again is not STATE and again == STATE


def test_a_kept_message_is_taken_only_as_its_own_kind() -> None:
    payload = encode_validated(STATE)
    with pytest.raises(MessageRejected) as info:
        received(ControlMsg, payload, CONTROL_KEY)
    assert info.value.reason == "malformed"


def test_the_kept_messages_are_bounded_and_the_oldest_parsed_again(monkeypatch) -> None:
    monkeypatch.setattr(messages, "LOCAL_MESSAGES_SIZE", 2)
    monkeypatch.setattr(messages, "_local_messages", collections.OrderedDict())
    first = encode_validated(STATE)
    kept = [encode_validated(CONTROL) for _ in range(2)]
    assert len(messages._local_messages) == 2 and all(p == kept[0] for p in kept)
    assert received(StateMsg, first, STATE_KEY) == STATE  # parsed: no longer kept
    assert received(StateMsg, first, STATE_KEY) is not STATE
    assert all(received(ControlMsg, p, CONTROL_KEY) is CONTROL for p in kept)
