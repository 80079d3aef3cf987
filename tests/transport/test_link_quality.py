"""The impairment layer's two extra inputs: a link-quality table told per tick
(ImpairedTransport.set_link_loss) and each sender's transmit capacity (a bounded queue)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import pytest

from transport import (
    BernoulliLoss,
    Delivery,
    ImpairedTransport,
    ImpairmentPolicy,
    LinkImpairment,
    MemoryBus,
    MemoryTransport,
    prediction_key,
)

RUN = "lq"


async def fly(policy: ImpairmentPolicy, n: int, *, size: int = 10,
              tell: Callable[[ImpairedTransport, int], None] | None = None,
              tail: int = 40) -> tuple[list[tuple[int, int]], ImpairedTransport]:
    """Sender 1 publishes message t (``size`` bytes, sent_tick t) at each tick t < n; the
    receiver 2 is told ``tell(rx, t)`` at the start of tick t. Returns (tick delivered, t)."""
    bus = MemoryBus()
    rx = ImpairedTransport(MemoryTransport(bus), policy, 2)
    tx = MemoryTransport(bus)
    log: list[tuple[int, int]] = []

    def got(d: Delivery) -> None:
        assert rx.current_tick is not None
        log.append((rx.current_tick, int(d.payload.split(b"|")[0])))

    await rx.subscribe(f"swarm/{RUN}/uav/*/prediction", got)
    for t in range(n + tail):
        rx.advance_to(t)
        if tell is not None:
            tell(rx, t)
        if t < n:
            payload = str(t).encode() + b"|"
            await tx.publish(prediction_key(RUN, 1), payload.ljust(size, b"."), sent_tick=t)
            for _ in range(3):
                await asyncio.sleep(0)
    await tx.close()
    await rx.close()
    return log, rx


async def test_a_message_meets_the_link_loss_told_before_its_send_tick() -> None:
    # told at tick t: loss 1 from tick 10 on (applies to messages sent at 11, 12, ...)
    def tell(rx: ImpairedTransport, t: int) -> None:
        rx.set_link_loss(t, {1: 1.0 if t >= 10 else 0.0})

    log, rx = await fly(ImpairmentPolicy(seed=1, link_quality=True), 30, tell=tell)
    assert [m for _, m in log] == list(range(11))
    c = rx.link_counters()[1]
    assert c.radio_lost == c.lost == 19 and c.arrived == 30


async def test_link_loss_draws_hit_the_told_rate_and_repeat_per_seed() -> None:
    def tell(rx: ImpairedTransport, t: int) -> None:
        rx.set_link_loss(t, {1: 0.3})

    policy = ImpairmentPolicy(seed=5, link_quality=True)
    log_a, rx = await fly(policy, 2000, tell=tell)
    log_b, _ = await fly(policy, 2000, tell=tell)
    assert log_a == log_b
    lost = rx.link_counters()[1].radio_lost
    assert 0.27 < lost / 2000 < 0.33  # binomial std 0.01
    other, _ = await fly(ImpairmentPolicy(seed=6, link_quality=True), 2000, tell=tell)
    assert other != log_a


async def test_link_quality_composes_with_bernoulli_loss_and_delay() -> None:
    def tell(rx: ImpairedTransport, t: int) -> None:
        rx.set_link_loss(t, {1: 0.5})

    policy = ImpairmentPolicy(seed=9, default=LinkImpairment(delay_ticks=2, loss=BernoulliLoss(0.5)),
                              link_quality=True)
    log, rx = await fly(policy, 4000, tell=tell)
    c = rx.link_counters()[1]
    assert 0.72 < c.lost / 4000 < 0.78  # 1 - 0.5 x 0.5
    assert 0.22 < c.radio_lost / 4000 < 0.28  # the radio only draws what Bernoulli let by
    assert all(tick - sent == 3 for tick, sent in log)


async def test_without_link_quality_the_input_is_ignored() -> None:
    def tell(rx: ImpairedTransport, t: int) -> None:
        rx.set_link_loss(t, {1: 1.0})

    log, rx = await fly(ImpairmentPolicy(seed=1), 20, tell=tell)
    assert len(log) == 20 and rx.link_counters()[1].radio_lost == 0


async def test_a_sender_over_its_capacity_is_delayed_then_dropped_queue_full() -> None:
    # 1500 B per tick through 1000 B per tick, room for 2: extra delays 1, 1, 2, 2, drop, 2,
    # drop, ... (transport/capacity.py; tests/transport/test_capacity.py)
    policy = ImpairmentPolicy(seed=1, capacity_bytes_per_tick=1000.0, queue_messages=2)
    log, rx = await fly(policy, 8, size=1500)
    assert log[:4] == [(2, 0), (3, 1), (5, 2), (6, 3)]
    assert 4 not in [m for _, m in log]
    c = rx.link_counters()[1]
    assert c.queue_full >= 1 and c.lost == c.queue_full
    assert c.queued == len(log) and c.max_queue_delay_ticks >= 2


async def test_a_sender_within_its_capacity_is_not_delayed() -> None:
    policy = ImpairmentPolicy(seed=1, capacity_bytes_per_tick=1000.0, queue_messages=2)
    log, rx = await fly(policy, 20, size=900)
    assert all(tick == sent + 1 for tick, sent in log) and len(log) == 20
    assert rx.link_counters()[1].queued == 0


@pytest.mark.parametrize("kwargs", [dict(capacity_bytes_per_tick=0.0), dict(queue_messages=0),
                                    dict(link_quality=1)])
def test_bad_policy_inputs_are_named(kwargs: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        ImpairmentPolicy(seed=1, **kwargs)


async def test_sender_side_counts_are_tallied_by_send_tick() -> None:
    policy = ImpairmentPolicy(seed=1, capacity_bytes_per_tick=1000.0, queue_messages=2)
    log, rx = await fly(policy, 8, size=1500)
    c = rx.link_counters()[1]
    assert rx.sender_side_sent_before(4) == {"radio_lost": 0, "queue_full": 0, "queued": 4,
                                             "max_queue_delay_ticks": 2}
    assert rx.sender_side_sent_before(100) == {"radio_lost": 0, "queue_full": c.queue_full,
                                               "queued": c.queued,
                                               "max_queue_delay_ticks": c.max_queue_delay_ticks}
    with pytest.raises(ValueError, match="backwards"):
        rx.sender_side_sent_before(5)
