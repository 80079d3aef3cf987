"""A broadcast worked out once per process: every receiver of one delivery shares its decode
and its prediction, and still gets every rejection to count as its own."""

from __future__ import annotations

import numpy as np
import pytest

from agents.receipts import Without, heard
from swarm_async.controller import NeighbourPrediction
from transport.base import Delivery
from transport.messages import HeartbeatMsg, PredictionMsg, StateRows, encode

KEY = "swarm/run-a/uav/2/prediction"
HORIZON = 10
STATES = np.random.default_rng(5).normal(size=(HORIZON + 1, 4))
MSG = PredictionMsg(run_id="run-a", sender=2, seq=3, tick=7, tracker=False,
                    states=StateRows(STATES), incarnation=1)


def delivery(payload: bytes, key: str = KEY) -> Delivery:
    return Delivery(key=key, payload=payload, sent_tick=7)


def test_every_receiver_of_a_delivery_shares_what_it_says() -> None:
    d = delivery(encode(MSG))
    first = heard(d, "run-a", 65536, HORIZON)
    assert first.message == MSG and first.rejected is None
    assert first.order == (1, 3)
    assert first.prediction is not None
    assert (first.prediction.uav, first.prediction.tick) == (2, 7)
    assert first.prediction.states.tobytes() == STATES.tobytes()
    assert heard(d, "run-a", 65536, HORIZON) is first  # the second receiver's: shared


def test_equal_bytes_in_another_delivery_are_decoded_for_it() -> None:
    payload = encode(MSG)
    a, b = delivery(payload), delivery(bytes(bytearray(payload)))
    assert heard(a, "run-a", 65536, HORIZON) is not heard(b, "run-a", 65536, HORIZON)
    assert heard(a, "run-a", 65536, HORIZON).message == heard(b, "run-a", 65536, HORIZON).message


def test_a_rejected_broadcast_is_rejected_for_every_receiver() -> None:
    d = delivery(encode(MSG))
    foreign = heard(d, "run-b", 65536, HORIZON)
    assert foreign.message is None and foreign.rejected is not None
    assert foreign.rejected.reason == "foreign-run"
    again = heard(d, "run-b", 65536, HORIZON)
    assert again.rejected is not None and again.rejected.reason == "foreign-run"
    # the same delivery under the run's own limits is not taken for the foreign one's
    assert heard(d, "run-a", 65536, HORIZON).message == MSG
    assert heard(d, "run-a", 100, HORIZON).rejected.reason == "oversized"  # type: ignore[union-attr]
    assert heard(d, "run-a", 65536, HORIZON + 1).rejected.reason == "bad-horizon"  # type: ignore[union-attr]


def test_a_broadcast_that_is_no_prediction_has_no_prediction_kept() -> None:
    beat = HeartbeatMsg(run_id="run-a", sender=2, tick=7, seq=3)
    said = heard(delivery(encode(beat)), "run-a", 65536, HORIZON)
    assert said.message == beat and said.prediction is None and said.order is None


def test_a_table_without_some_ids_reads_as_the_table_less_them() -> None:
    held = {j: NeighbourPrediction(j, 3, np.zeros((2, 4))) for j in (5, 1, 9, 4, 7)}
    view = Without(held, frozenset({9, 4, 12}))
    expected = {j: p for j, p in held.items() if j not in (9, 4)}
    assert list(view) == list(expected)  # the table's order
    assert dict(view) == expected and len(view) == 3
    assert 5 in view and 9 not in view and 12 not in view
    assert view.get(4) is None and view[1] is held[1]
    with pytest.raises(KeyError):
        view[9]
