"""The on_event messages on a UAV's prediction key (heartbeat, request, lockstep marker) are
validated as strictly as predictions, and decode_broadcast picks the model by ``kind``."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from transport.messages import (
    HeartbeatMsg,
    IdleMsg,
    MessageRejected,
    PredictionMsg,
    RequestInfo,
    RequestMsg,
    decode_broadcast,
    encode,
    encode_json,
)

KEY = "swarm/run-a/uav/2/prediction"
HORIZON = 10


def decode(payload: bytes, key: str = KEY):
    return decode_broadcast(payload, key=key, run_id="run-a", max_bytes=4096, horizon=HORIZON)


def rejected(payload: bytes, key: str = KEY) -> str:
    with pytest.raises(MessageRejected) as exc:
        decode(payload, key)
    return exc.value.reason


SAMPLES = [
    PredictionMsg(run_id="run-a", sender=2, seq=3, tick=7, tracker=False,
                  states=[(1.0, 2.0, 25.0, 0.1)] * (HORIZON + 1),
                  requests=[RequestInfo(uav=1, seq=4)]),
    HeartbeatMsg(run_id="run-a", sender=2, tick=9, seq=3),
    HeartbeatMsg(run_id="run-a", sender=2, tick=9, seq=3, requests=[RequestInfo(uav=3, seq=0)]),
    RequestMsg(run_id="run-a", sender=2, tick=9, requests=[RequestInfo(uav=1, seq=8)]),
    IdleMsg(run_id="run-a", sender=2, tick=9),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: m.kind)
def test_each_kind_round_trips(msg) -> None:
    assert decode(encode(msg)) == msg


def test_heartbeat_and_marker_are_small() -> None:
    assert len(encode(SAMPLES[1])) < 100
    assert len(encode(SAMPLES[4])) < 64
    assert len(encode(SAMPLES[0])) > 4 * len(encode(SAMPLES[1]))


@pytest.mark.parametrize("msg", SAMPLES[1:], ids=lambda m: m.kind)
def test_extra_fields_wrong_types_version_run_and_sender_are_rejected(msg) -> None:
    body = json.loads(encode_json(msg))
    assert rejected(json.dumps({**body, "extra": 1}).encode()) == "malformed"
    assert rejected(json.dumps({**body, "tick": -1}).encode()) == "malformed"
    assert rejected(json.dumps({**body, "tick": "soon"}).encode()) == "malformed"
    assert rejected(json.dumps({**body, "v": 2}).encode()) == "version"
    assert rejected(json.dumps({**body, "run_id": "other"}).encode()) == "foreign-run"
    assert rejected(encode(msg), "swarm/run-a/uav/3/prediction") == "sender-mismatch"
    del body["sender"]
    assert rejected(json.dumps(body).encode()) == "malformed"


def test_a_request_names_at_least_one_prediction() -> None:
    body = json.loads(encode_json(SAMPLES[3]))
    assert rejected(json.dumps({**body, "requests": []}).encode()) == "malformed"
    assert rejected(json.dumps({**body, "requests": [{"uav": 0, "seq": 1}]}).encode()) == "malformed"


def test_a_heartbeat_with_prediction_fields_is_rejected_not_taken_for_a_prediction() -> None:
    body = json.loads(encode_json(SAMPLES[0]))
    assert rejected(json.dumps({**body, "kind": "heartbeat"}).encode()) == "malformed"


def test_unknown_or_missing_kind_fails_as_a_prediction_always_did() -> None:
    body = json.loads(encode_json(SAMPLES[1]))
    assert rejected(json.dumps({**body, "kind": "gossip"}).encode()) == "malformed"
    pred = json.loads(encode_json(SAMPLES[0]))
    del pred["kind"]  # kind defaults to prediction
    assert isinstance(decode(json.dumps(pred).encode()), PredictionMsg)
    assert rejected(b"[" * 4000) == "malformed"  # deeper than json.loads goes
    assert rejected(b"x" * 5000) == "oversized"


@given(payload=st.binary(max_size=300))
@settings(max_examples=200, deadline=None)
def test_random_bytes_are_rejected_not_raised(payload: bytes) -> None:
    try:
        decode(payload)
    except MessageRejected as exc:
        assert exc.reason in {"oversized", "malformed", "version", "foreign-run",
                              "sender-mismatch", "bad-horizon"}


def test_every_reject_reason_is_raised_and_documented() -> None:
    """No reason in REJECT_REASONS is dead: each one is what decoding some payload says, and
    docs/results-format.md names them all."""
    from pathlib import Path

    from transport.messages import REJECT_REASONS

    good = json.loads(encode_json(SAMPLES[0]))
    seen = {
        rejected(b"x" * 5000),
        rejected(b"not json"),
        rejected(json.dumps({**good, "v": 2}).encode()),
        rejected(json.dumps({**good, "run_id": "run-b"}).encode()),
        rejected(encode(SAMPLES[0]), key="swarm/run-a/uav/3/prediction"),
        rejected(json.dumps({**good, "states": good["states"][:-1]}).encode()),
    }
    assert seen == set(REJECT_REASONS)
    doc = (Path(__file__).resolve().parents[2] / "docs" / "results-format.md").read_text()
    row = next(line for line in doc.splitlines() if line.startswith("| `msg_rejected`"))
    assert all(reason in row for reason in REJECT_REASONS), row
