"""Decoding never crashes: any bytes either decode to a valid message or raise MessageRejected."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from transport.messages import (
    ControlMsg,
    MessageRejected,
    PredictionMsg,
    StateMsg,
    decode,
    encode,
    encode_json,
)

KEY = "swarm/run-a/uav/2/prediction"
HORIZON = 10

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=12) | st.dictionaries(st.text(max_size=10), inner, max_size=8),
    max_leaves=60,
)


def valid_prediction(**changes) -> dict:
    msg = PredictionMsg(run_id="run-a", sender=2, seq=3, tick=7,
                        states=[(1.0, 2.0, 25.0, 0.1)] * (HORIZON + 1), tracker=False)
    return {**json.loads(encode_json(msg)), **changes}


@pytest.mark.parametrize("model", [PredictionMsg, StateMsg, ControlMsg])
@given(payload=st.binary(max_size=300))
@settings(max_examples=200, deadline=None)
def test_random_bytes_are_rejected_not_raised(model, payload):
    try:
        decode(model, payload, key=KEY, run_id="run-a", max_bytes=4096, horizon=HORIZON)
    except MessageRejected as exc:
        assert exc.reason in {"oversized", "malformed", "version", "foreign-run",
                              "sender-mismatch", "bad-horizon"}


@given(value=json_values, field=st.sampled_from(["seq", "tick", "states", "tracker", "target",
                                                 "obstacles", "leases", "sender", "v", "extra"]))
@settings(max_examples=300, deadline=None)
def test_a_prediction_with_any_field_replaced_decodes_validly_or_is_rejected(value, field):
    payload = json.dumps(valid_prediction(**{field: value}), allow_nan=True).encode()
    try:
        msg = decode(PredictionMsg, payload, key=KEY, run_id="run-a", max_bytes=65536, horizon=HORIZON)
    except MessageRejected:
        return
    # whatever got through is a well-formed prediction of this run, sender and horizon
    assert msg.sender == 2 and msg.run_id == "run-a" and len(msg.states) == HORIZON + 1
    assert all(math.isfinite(x) for row in msg.states for x in row)


def test_nan_in_a_state_is_rejected():
    bad = valid_prediction()
    bad["states"][3] = [1.0, float("nan"), 25.0, 0.0]
    with pytest.raises(MessageRejected) as info:
        decode(PredictionMsg, json.dumps(bad).encode(), key=KEY, run_id="run-a",
               max_bytes=65536, horizon=HORIZON)
    assert info.value.reason == "malformed"
