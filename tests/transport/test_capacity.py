"""A sender's transmit queue (transport/capacity.py): delay and drops at a given rate."""

from __future__ import annotations

import pytest

from transport.capacity import SenderQueue


def test_a_sender_within_its_capacity_is_not_delayed():
    q = SenderQueue(bytes_per_tick=1000.0, limit=4)
    assert [q.offer(k, 500) for k in range(20)] == [0] * 20
    assert [q.offer(k, 1000) for k in range(20, 40)] == [0] * 20  # exactly the capacity


def test_delay_grows_and_the_full_queue_drops_when_the_sender_exceeds_its_capacity():
    # 1500 B every tick at 1000 B/tick: finishes at 1.5, 3.0, 4.5, 6.0 ticks after tick 0,
    # i.e. extra delays ceil(finish - k) - 1 = 1, 1, 2, 2; at tick 4 two are still queued
    # (finishing 4.5 and 6.0): with room for 2, it is dropped; at tick 5, one left: 7.5 -> 2
    q = SenderQueue(bytes_per_tick=1000.0, limit=2)
    assert [q.offer(k, 1500) for k in range(6)] == [1, 1, 2, 2, None, 2]


def test_an_unbounded_backlog_grows_half_a_tick_per_message():
    q = SenderQueue(bytes_per_tick=1000.0, limit=10_000)
    delays = [q.offer(k, 1500) for k in range(100)]
    # message k finishes at 1.5 (k + 1): extra = ceil(0.5 k + 1.5) - 1
    assert delays == [-(-(k + 3) // 2) - 1 for k in range(100)]


def test_an_idle_transmitter_starts_afresh():
    q = SenderQueue(bytes_per_tick=1000.0, limit=3)
    assert q.offer(0, 2500) == 2  # finishes at 2.5
    assert q.offer(10, 800) == 0 and q.backlog == 1


@pytest.mark.parametrize("kwargs", [dict(bytes_per_tick=0.0, limit=1),
                                    dict(bytes_per_tick=float("nan"), limit=1),
                                    dict(bytes_per_tick=10.0, limit=0)])
def test_bad_queue_parameters_are_refused(kwargs):
    with pytest.raises(ValueError):
        SenderQueue(**kwargs)
