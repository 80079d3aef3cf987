"""ImpairedTransport over the memory transport: seeded delay, jitter, loss, duplication, reordering."""

from __future__ import annotations

import asyncio
from collections import Counter
from collections.abc import Sequence

import numpy as np
import pytest

from transport import (
    BernoulliLoss,
    Delivery,
    GilbertElliottLoss,
    ImpairedTransport,
    ImpairmentPolicy,
    LinkImpairment,
    MemoryBus,
    MemoryTransport,
    TransportClosedError,
    liveliness_key,
    prediction_key,
    sender_of,
    world_state_key,
)

RUN = "imp"
PRED_ALL = f"swarm/{RUN}/uav/*/prediction"

Log = list[tuple[int, int, int]]  # (release tick observed, sender, index sent)


async def drain() -> None:
    for _ in range(3):
        await asyncio.sleep(0)


async def run_links(
    policy: ImpairmentPolicy,
    n: int,
    *,
    senders: Sequence[int] = (1,),
    receiver: int = 0,
    tail: int = 20,
) -> tuple[Log, ImpairedTransport]:
    """Each sender publishes message ``t`` (sent_tick=t) at tick t for t < n; the receiver
    advances one tick at a time. Returns (tick delivered, sender, t) in delivery order."""
    bus = MemoryBus()
    rx = ImpairedTransport(MemoryTransport(bus), policy, receiver)
    txs = {s: MemoryTransport(bus) for s in senders}
    log: Log = []

    def cb(d: Delivery) -> None:
        s = sender_of(d.key)
        assert s is not None and rx.current_tick is not None
        log.append((rx.current_tick, s, int(d.payload)))

    await rx.subscribe(PRED_ALL, cb)
    for t in range(n + tail):
        rx.advance_to(t)
        if t < n:
            for s in senders:
                await txs[s].publish(prediction_key(RUN, s), str(t).encode(), sent_tick=t)
            await drain()
    for tx in txs.values():
        await tx.close()
    await rx.close()
    return log, rx


def delays(log: Log) -> list[int]:
    """Release delay in ticks of each delivered copy (delivery tick - sent tick)."""
    return [tick - t for tick, _, t in log]


# --------------------------------------------------------------------------- delay & jitter


async def test_zero_delay_means_next_tick() -> None:
    async with asyncio.timeout(5):
        log, rx = await run_links(ImpairmentPolicy(seed=1), 50)
        assert delays(log) == [1] * 50
        assert [t for _, _, t in log] == list(range(50))
        c = rx.counters[1]
        assert (c.arrived, c.lost, c.duplicated, c.delivered, c.late) == (50, 0, 0, 50, 0)


async def test_delay_releases_at_exactly_the_right_tick() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        rx = ImpairedTransport(
            MemoryTransport(bus), ImpairmentPolicy(seed=0, default=LinkImpairment(delay_ticks=3)), 0
        )
        tx = MemoryTransport(bus)
        got: list[tuple[int | None, Delivery]] = []
        await rx.subscribe(prediction_key(RUN, 2), lambda d: got.append((rx.current_tick, d)))
        rx.advance_to(10)
        await tx.publish(prediction_key(RUN, 2), b"hello", sent_tick=10)
        await drain()
        assert rx.pending == 1
        for t in (11, 12, 13):
            rx.advance_to(t)
            assert got == []
        rx.advance_to(14)  # 10 + 1 + 3
        assert got == [(14, Delivery(prediction_key(RUN, 2), b"hello", 10))]
        assert rx.pending == 0
        await rx.close()
        await tx.close()


async def test_jitter_is_bounded_and_covers_its_range() -> None:
    async with asyncio.timeout(10):
        imp = LinkImpairment(delay_ticks=2, jitter_ticks=4)
        log, _ = await run_links(ImpairmentPolicy(seed=7, default=imp), 3000)
        hist = Counter(delays(log))
        assert set(hist) == {3, 4, 5, 6, 7}  # 1 + 2 + U{0..4}
        for count in hist.values():  # roughly uniform: 600 expected each
            assert 480 < count < 720
        assert imp.max_release_delay == 7


async def test_missing_sent_tick_uses_receiver_tick() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        rx = ImpairedTransport(
            MemoryTransport(bus), ImpairmentPolicy(seed=0, default=LinkImpairment(delay_ticks=1)), 0
        )
        tx = MemoryTransport(bus)
        got: list[int | None] = []
        await rx.subscribe(PRED_ALL, lambda d: got.append(rx.current_tick))
        await tx.publish(prediction_key(RUN, 1), b"before any tick")
        await drain()  # arrives before the first advance_to: base 0 -> release 2
        rx.advance_to(1)
        assert got == []
        rx.advance_to(2)
        assert got == [2]
        rx.advance_to(5)
        await tx.publish(prediction_key(RUN, 1), b"no tick")
        await drain()  # arrives at tick 5: base 5 -> release 7
        rx.advance_to(6)
        assert got == [2]
        rx.advance_to(7)
        assert got == [2, 7]
        assert rx.counters[1].late == 0
        await rx.close()
        await tx.close()


async def test_late_arrival_is_delivered_at_once_and_counted() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        rx = ImpairedTransport(MemoryTransport(bus), ImpairmentPolicy(seed=0), 0)
        tx = MemoryTransport(bus)
        got: list[tuple[int | None, int | None]] = []
        await rx.subscribe(PRED_ALL, lambda d: got.append((rx.current_tick, d.sent_tick)))
        rx.advance_to(8)
        await tx.publish(prediction_key(RUN, 1), b"old", sent_tick=3)  # release 4 < 8
        await tx.publish(prediction_key(RUN, 1), b"edge", sent_tick=7)  # release 8 == now: gone by
        await tx.publish(prediction_key(RUN, 1), b"fresh", sent_tick=8)  # release 9: held
        await drain()
        assert got == [(8, 3), (8, 7)]
        rx.advance_to(9)
        assert got == [(8, 3), (8, 7), (9, 8)]
        c = rx.counters[1]
        assert (c.arrived, c.delivered, c.late) == (3, 3, 2)
        await rx.close()
        await tx.close()


# --------------------------------------------------------------------------- loss


async def test_bernoulli_loss_rate_within_tolerance() -> None:
    async with asyncio.timeout(10):
        n, p = 4000, 0.2
        log, rx = await run_links(
            ImpairmentPolicy(seed=11, default=LinkImpairment(loss=BernoulliLoss(p))), n
        )
        c = rx.counters[1]
        sigma = (n * p * (1 - p)) ** 0.5
        assert abs(c.lost - n * p) < 4 * sigma
        assert c.arrived == n and c.delivered == n - c.lost == len(log)
        assert delays(log) == [1] * len(log)  # survivors are not delayed


def loss_runs(delivered: set[int], n: int) -> list[int]:
    """Lengths of the runs of consecutive lost indices in 0..n-1."""
    runs: list[int] = []
    cur = 0
    for i in range(n):
        if i in delivered:
            if cur:
                runs.append(cur)
            cur = 0
        else:
            cur += 1
    if cur:
        runs.append(cur)
    return runs


async def test_gilbert_elliott_mean_burst_length() -> None:
    async with asyncio.timeout(10):
        n = 5000
        ge = GilbertElliottLoss(p_good_to_bad=0.05, p_bad_to_good=0.25)
        assert ge.mean_burst_length == pytest.approx(4.0)
        log, rx = await run_links(ImpairmentPolicy(seed=3, default=LinkImpairment(loss=ge)), n)
        runs = loss_runs({t for _, _, t in log}, n)
        assert len(runs) > 100
        assert np.mean(runs) == pytest.approx(ge.mean_burst_length, abs=1.0)
        assert rx.counters[1].lost / n == pytest.approx(ge.mean_loss_rate, abs=0.05)
        # bursty: many more long runs than Bernoulli at the same rate would give
        assert max(runs) >= 10


async def test_gilbert_elliott_starts_in_good() -> None:
    async with asyncio.timeout(5):
        # leave Good with certainty after the first message, never come back
        ge = GilbertElliottLoss(p_good_to_bad=1.0, p_bad_to_good=0.0)
        log, _ = await run_links(ImpairmentPolicy(seed=0, default=LinkImpairment(loss=ge)), 10)
        assert [t for _, _, t in log] == [0]


# --------------------------------------------------------------------------- duplication & reordering


async def test_duplication_adds_a_copy_one_tick_later() -> None:
    async with asyncio.timeout(10):
        n = 2000
        log, rx = await run_links(
            ImpairmentPolicy(seed=5, default=LinkImpairment(duplicate_probability=0.3)), n
        )
        copies = Counter(t for _, _, t in log)
        c = rx.counters[1]
        assert set(copies.values()) <= {1, 2}
        assert sum(v == 2 for v in copies.values()) == c.duplicated
        assert abs(c.duplicated - 0.3 * n) < 4 * (n * 0.3 * 0.7) ** 0.5
        assert c.delivered == n + c.duplicated == len(log)
        ticks: dict[int, list[int]] = {}
        for tick, _, t in log:
            ticks.setdefault(t, []).append(tick)
        for t, ts in ticks.items():
            assert ts[0] == t + 1
            if len(ts) == 2:
                assert ts[1] == t + 2


async def test_reordering_produces_out_of_order_release() -> None:
    async with asyncio.timeout(10):
        n = 1000
        imp = LinkImpairment(reorder_probability=0.2, reorder_extra_ticks=3)
        log, rx = await run_links(ImpairmentPolicy(seed=9, default=imp), n)
        order = [t for _, _, t in log]
        assert sorted(order) == list(range(n))  # nothing lost, nothing duplicated
        assert order != list(range(n))
        inversions = sum(1 for a, b in zip(order, order[1:]) if a > b)
        assert inversions > 50
        assert set(delays(log)) == {1, 4}
        reordered = sum(d == 4 for d in delays(log))
        assert abs(reordered - 0.2 * n) < 4 * (n * 0.2 * 0.8) ** 0.5
        assert rx.counters[1].delivered == n


async def test_release_order_is_release_tick_then_arrival() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        policy = ImpairmentPolicy(
            seed=0,
            default=LinkImpairment(),
            overrides={(2, 0): LinkImpairment(delay_ticks=1)},
        )
        rx = ImpairedTransport(MemoryTransport(bus), policy, 0)
        tx = MemoryTransport(bus)
        got: list[bytes] = []
        await rx.subscribe(PRED_ALL, lambda d: got.append(d.payload))
        await tx.publish(prediction_key(RUN, 2), b"2@0", sent_tick=0)  # release 2
        await tx.publish(prediction_key(RUN, 1), b"1@1", sent_tick=1)  # release 2
        await tx.publish(prediction_key(RUN, 1), b"1@0", sent_tick=0)  # release 1
        await tx.publish(prediction_key(RUN, 3), b"3@1", sent_tick=1)  # release 2
        await drain()
        rx.advance_to(5)
        assert got == [b"1@0", b"2@0", b"1@1", b"3@1"]
        with pytest.raises(ValueError, match="backwards"):
            rx.advance_to(4)
        await rx.close()
        await tx.close()


# --------------------------------------------------------------------------- determinism

FULL = LinkImpairment(
    delay_ticks=1,
    jitter_ticks=2,
    loss=GilbertElliottLoss(0.1, 0.3, loss_in_good=0.02, loss_in_bad=0.8),
    duplicate_probability=0.1,
    reorder_probability=0.1,
    reorder_extra_ticks=2,
)


async def test_same_seed_same_delivery_sequence() -> None:
    async with asyncio.timeout(10):
        a, rx_a = await run_links(ImpairmentPolicy(seed=42, default=FULL), 500, senders=(1, 2, 3))
        b, rx_b = await run_links(ImpairmentPolicy(seed=42, default=FULL), 500, senders=(1, 2, 3))
        assert a == b
        assert rx_a.counters == rx_b.counters
        c, _ = await run_links(ImpairmentPolicy(seed=43, default=FULL), 500, senders=(1, 2, 3))
        assert c != a


async def test_links_draw_independently() -> None:
    async with asyncio.timeout(10):
        policy = ImpairmentPolicy(seed=4, default=LinkImpairment(loss=BernoulliLoss(0.5)))
        log, rx = await run_links(policy, 400, senders=(1, 2), receiver=0)
        kept = {s: {t for _, snd, t in log if snd == s} for s in (1, 2)}
        assert kept[1] != kept[2]
        assert 100 < len(kept[1]) < 300 and 100 < len(kept[2]) < 300
        # the (1 -> 0) decisions don't depend on whether sender 2 exists
        alone, _ = await run_links(policy, 400, senders=(1,), receiver=0)
        assert {t for _, _, t in alone} == kept[1]
        # streams are per directed link
        draws = {
            link: policy.rng(*link).random(8).tolist() for link in [(1, 0), (2, 0), (0, 1), (0, 2)]
        }
        assert len({tuple(v) for v in draws.values()}) == 4
        assert policy.rng(1, 0).random(8).tolist() == draws[(1, 0)]


async def test_draws_per_message_are_constant() -> None:
    """Adding duplication/jitter does not change which messages a given seed loses."""
    async with asyncio.timeout(10):
        loss = BernoulliLoss(0.3)
        plain, _ = await run_links(ImpairmentPolicy(seed=8, default=LinkImpairment(loss=loss)), 500)
        busy, _ = await run_links(
            ImpairmentPolicy(
                seed=8,
                default=LinkImpairment(loss=loss, jitter_ticks=3, duplicate_probability=0.5),
            ),
            500,
        )
        assert {t for _, _, t in plain} == {t for _, _, t in busy}


async def test_overrides_apply_per_directed_link() -> None:
    async with asyncio.timeout(5):
        policy = ImpairmentPolicy(
            seed=0,
            default=LinkImpairment(),
            overrides={(1, 0): LinkImpairment(loss=BernoulliLoss(1.0))},
        )
        assert policy.link(1, 0).loss == BernoulliLoss(1.0)
        assert policy.link(0, 1) is policy.default
        log, rx = await run_links(policy, 20, senders=(1, 2))
        assert {s for _, s, _ in log} == {2}
        assert rx.counters[1].lost == 20 and rx.counters[2].lost == 0


# --------------------------------------------------------------------------- pass-through & close


async def test_non_uav_keys_own_keys_and_liveliness_pass_straight_through() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        drop_all = ImpairmentPolicy(
            seed=0, default=LinkImpairment(delay_ticks=5, loss=BernoulliLoss(1.0))
        )
        rx = ImpairedTransport(MemoryTransport(bus), drop_all, receiver=0)
        tx = MemoryTransport(bus)
        got: list[str] = []
        alive: list[tuple[str, bool]] = []
        await rx.subscribe(f"swarm/{RUN}/**", lambda d: got.append(d.key))
        await rx.subscribe_liveliness(f"swarm/{RUN}/alive/*", lambda k, a: alive.append((k, a)))
        await tx.publish(world_state_key(RUN, 0), b"state", sent_tick=0)
        await tx.publish(prediction_key(RUN, 0), b"own", sent_tick=0)
        await tx.publish(prediction_key(RUN, 1), b"impaired", sent_tick=0)
        await tx.declare_liveliness(liveliness_key(RUN, "uav-1"))
        await drain()
        assert got == [world_state_key(RUN, 0), prediction_key(RUN, 0)]
        assert alive == [(liveliness_key(RUN, "uav-1"), True)]
        assert list(rx.counters) == [1] and rx.counters[1].lost == 1
        await rx.close()
        await tx.close()


async def test_close_drops_held_and_closes_inner() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        inner = MemoryTransport(bus)
        rx = ImpairedTransport(inner, ImpairmentPolicy(seed=0), 0)
        tx = MemoryTransport(bus)
        got: list[Delivery] = []
        sub = await rx.subscribe(PRED_ALL, got.append)
        await tx.publish(prediction_key(RUN, 1), b"x", sent_tick=0)
        await drain()
        sub.close()
        rx.advance_to(3)
        assert got == []  # held copy of a closed subscription is dropped
        async with rx:
            pass
        await rx.close()
        assert rx.closed and inner.closed
        with pytest.raises(TransportClosedError):
            await rx.publish(prediction_key(RUN, 0), b"x")
        keep = MemoryTransport(bus)
        rx2 = ImpairedTransport(keep, ImpairmentPolicy(seed=0), 0, close_inner=False)
        await rx2.close()
        assert not keep.closed
        await keep.close()
        await tx.close()


async def test_advance_to_delivers_all_then_reraises_callback_error() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        rx = ImpairedTransport(MemoryTransport(bus), ImpairmentPolicy(seed=0), 0)
        tx = MemoryTransport(bus)
        got: list[bytes] = []

        def cb(d: Delivery) -> None:
            got.append(d.payload)
            if d.payload == b"bad":
                raise RuntimeError("boom")

        await rx.subscribe(PRED_ALL, cb)
        for p in (b"bad", b"ok"):
            await tx.publish(prediction_key(RUN, 1), p, sent_tick=0)
        await drain()
        with pytest.raises(RuntimeError, match="boom"):
            rx.advance_to(1)
        assert got == [b"bad", b"ok"]
        await rx.close()
        await tx.close()


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: BernoulliLoss(1.5), "BernoulliLoss.probability"),
        (lambda: BernoulliLoss(-0.1), "BernoulliLoss.probability"),
        (lambda: BernoulliLoss(float("nan")), "BernoulliLoss.probability"),
        (lambda: GilbertElliottLoss(2.0, 0.5), "GilbertElliottLoss.p_good_to_bad"),
        (lambda: GilbertElliottLoss(0.1, -1), "GilbertElliottLoss.p_bad_to_good"),
        (lambda: GilbertElliottLoss(0.1, 0.5, loss_in_good=3), "GilbertElliottLoss.loss_in_good"),
        (lambda: GilbertElliottLoss(0.1, 0.5, loss_in_bad="x"), "GilbertElliottLoss.loss_in_bad"),  # type: ignore[arg-type]
        (lambda: LinkImpairment(delay_ticks=-1), "LinkImpairment.delay_ticks"),
        (lambda: LinkImpairment(delay_ticks=1.5), "LinkImpairment.delay_ticks"),  # type: ignore[arg-type]
        (lambda: LinkImpairment(jitter_ticks=-2), "LinkImpairment.jitter_ticks"),
        (lambda: LinkImpairment(reorder_extra_ticks=-1), "LinkImpairment.reorder_extra_ticks"),
        (lambda: LinkImpairment(duplicate_probability=1.01), "LinkImpairment.duplicate_probability"),
        (lambda: LinkImpairment(reorder_probability=-0.5), "LinkImpairment.reorder_probability"),
        (lambda: LinkImpairment(loss=0.1), "LinkImpairment.loss"),  # type: ignore[arg-type]
        (lambda: ImpairmentPolicy(seed=-1), "ImpairmentPolicy.seed"),
        (lambda: ImpairmentPolicy(seed=0, default=None), "ImpairmentPolicy.default"),  # type: ignore[arg-type]
        (
            lambda: ImpairmentPolicy(seed=0, overrides={(1,): LinkImpairment()}),  # type: ignore[dict-item]
            "ImpairmentPolicy.overrides",
        ),
        (
            lambda: ImpairmentPolicy(seed=0, overrides={(1, -2): LinkImpairment()}),
            "ImpairmentPolicy.overrides receiver",
        ),
        (
            lambda: ImpairmentPolicy(seed=0, overrides={(1, 0): 0.5}),  # type: ignore[dict-item]
            "ImpairmentPolicy.overrides",
        ),
        (lambda: ImpairedTransport(MemoryTransport(MemoryBus()), ImpairmentPolicy(0), -1), "receiver"),
    ],
)
def test_bad_parameters_raise_value_error_naming_the_field(make: object, field: str) -> None:
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        make()  # type: ignore[operator]


def test_policy_is_frozen_and_copies_overrides() -> None:
    overrides = {(1, 0): LinkImpairment(delay_ticks=2)}
    policy = ImpairmentPolicy(seed=1, overrides=overrides)
    overrides[(2, 0)] = LinkImpairment(delay_ticks=9)
    assert policy.link(2, 0) == LinkImpairment()
    with pytest.raises(Exception):
        policy.seed = 2  # type: ignore[misc]
    with pytest.raises(TypeError):
        policy.overrides[(3, 0)] = LinkImpairment()  # type: ignore[index]


async def test_arrival_watchers_hear_of_a_message_only_once_it_is_held_or_dropped() -> None:
    """What the lockstep wait relies on: when a watcher is told, advance_to releases it."""
    async with asyncio.timeout(5):
        bus = MemoryBus()
        policy = ImpairmentPolicy(seed=3, default=LinkImpairment(delay_ticks=1),
                                  overrides={(2, 0): LinkImpairment(loss=BernoulliLoss(1.0))})
        rx = ImpairedTransport(MemoryTransport(bus), policy, 0)
        delivered: list[tuple[int, int]] = []
        told: list[tuple[int, int | None, int]] = []  # (sender, sent tick, pending at that time)
        await rx.subscribe(PRED_ALL, lambda d: delivered.append((sender_of(d.key), int(d.payload))))
        rx.watch_arrivals(lambda s, t: told.append((s, t, rx.pending)))
        tx = MemoryTransport(bus)
        rx.advance_to(0)
        await tx.publish(prediction_key(RUN, 1), b"0", sent_tick=0)
        await tx.publish(prediction_key(RUN, 2), b"0", sent_tick=0)  # lost
        await tx.publish(world_state_key(RUN, 0), b"{}", sent_tick=0)  # not a UAV link: not told
        await drain()
        assert told == [(1, 0, 1), (2, 0, 1)]
        rx.advance_to(1)
        assert delivered == []  # delay 1: due at tick 2
        rx.advance_to(2)
        assert delivered == [(1, 0)]
        await rx.close()
        await tx.close()


async def test_lost_sent_before_counts_by_send_tick_not_arrival_time() -> None:
    async with asyncio.timeout(5):
        policy = ImpairmentPolicy(seed=1, default=LinkImpairment(loss=BernoulliLoss(1.0)))
        _, rx = await run_links(policy, 5, senders=(1, 2))
        assert sum(c.lost for c in rx.counters.values()) == 10
        assert [rx.lost_sent_before(t) for t in range(6)] == [0, 2, 4, 6, 8, 10]


def test_uniforms_drawn_in_blocks_give_the_same_fates_as_one_message_at_a_time() -> None:
    """The link draws its uniforms BLOCK messages at a time; fates must equal those of five
    uniforms per message from the same stream (bursty loss, jitter, reorder, duplicates)."""
    from transport.impairments import _Link

    imp = LinkImpairment(
        jitter_ticks=3, loss=GilbertElliottLoss(0.1, 0.3, 0.05, 0.9),
        duplicate_probability=0.2, reorder_probability=0.3, reorder_extra_ticks=2,
    )
    policy = ImpairmentPolicy(seed=11, default=imp)

    class OneAtATime(_Link):
        __slots__ = ()
        BLOCK = 1

    blocked, single = _Link(imp, policy.rng(3, 1)), OneAtATime(imp, policy.rng(3, 1))
    fates = [blocked.draw() for _ in range(1000)]
    assert fates == [single.draw() for _ in range(1000)]
    assert {f[0] for f in fates} == {True, False} and {f[2] for f in fates} == {True, False}
    assert {f[1] for f in fates} >= {0, 1, 2, 3, 4, 5}
