"""The receipt hub: one receipt per process of what each receiver's impaired transport would
have taken in itself, and the same copies, notices and counts at every receiver."""

from __future__ import annotations

import asyncio
import random
from collections.abc import Sequence

import pytest

from transport import (
    BernoulliLoss,
    Delivery,
    ImpairedTransport,
    ImpairmentPolicy,
    LinkImpairment,
    MemoryBus,
    MemoryTransport,
    liveliness_key,
    prediction_key,
)
from transport.auth import AuthenticatedTransport, RunKey, Signer
from transport.base import Transport
from transport.impairments import LinkWindow
from transport.receipt_hub import ReceiptHub, ReleasedBatch

RUN = "hub"
UAVS = range(5)

Seen = list[tuple[str, object, int | None]]  # ("copy", (key, payload), tick) / ("arrival", ...)


async def drain() -> None:
    for _ in range(3):
        await asyncio.sleep(0)


class Receiver:
    """One UAV's impaired transport on the bus, with a log of what it was given."""

    def __init__(self, bus: MemoryBus, policy: ImpairmentPolicy, uav: int,
                 hub: ReceiptHub | None) -> None:
        self.uav = uav
        self.transport = ImpairedTransport(MemoryTransport(bus), policy, uav, hub=hub)
        self.seen: Seen = []
        self.batches: list[int] = []
        self.transport.watch_arrivals(
            lambda sender, tick: self.seen.append(("arrival", sender, tick)))

    async def subscribe(self) -> None:
        keys = [prediction_key(RUN, j) for j in UAVS if j != self.uav]
        self.sub = await self.transport.subscribe_batches(keys, self.on_batch)

    def on_batch(self, deliveries: Sequence[Delivery]) -> None:
        assert deliveries, "never an empty batch"
        self.batches.append(len(deliveries))
        now = self.transport.current_tick
        self.seen += [("copy", (d.key, d.payload), now) for d in deliveries]


def plain_policy(delay: int = 0, overrides: dict | None = None) -> ImpairmentPolicy:
    return ImpairmentPolicy(seed=7, default=LinkImpairment(delay_ticks=delay),
                            overrides=overrides or {})


async def fly(policy: ImpairmentPolicy, seed: int) -> tuple[list[Receiver], list[Receiver], int]:
    """A random schedule of publishes (some without a tick, some late), tick gates at
    different paces, a receiver subscribing late and one closing early, flown at once by
    receivers with the hub and receivers without it on one bus."""
    rng = random.Random(seed)
    bus = MemoryBus()
    hub = ReceiptHub(MemoryTransport(bus), policy)
    with_hub = [Receiver(bus, policy, i, hub) for i in UAVS]
    alone = [Receiver(bus, policy, i, None) for i in UAVS]
    for r in with_hub[:-1] + alone[:-1]:
        await r.subscribe()
    publishers = {j: MemoryTransport(bus) for j in UAVS}
    ticks = {i: -1 for i in UAVS}
    sent = 0
    for step in range(120):
        if step == 30:  # the last UAV subscribes late (nothing on its way: see the hub's
            await drain()  # docstring, and the restarts of a lockstep run)
            await with_hub[-1].subscribe()
            await alone[-1].subscribe()
        if step == 80:  # UAV 0 leaves
            with_hub[0].sub.close()
            alone[0].sub.close()
        action = rng.random()
        if action < 0.55:
            j = rng.choice(list(UAVS))
            tick = None if rng.random() < 0.05 else max(0, ticks[j] + rng.randint(-2, 1))
            await publishers[j].publish(prediction_key(RUN, j), f"m{sent}".encode(),
                                        sent_tick=tick)
            sent += 1
        elif action < 0.9:
            i = rng.choice(list(UAVS))
            ticks[i] += rng.choice((1, 1, 1, 2))
            await drain()
            with_hub[i].transport.advance_to(ticks[i])
            alone[i].transport.advance_to(ticks[i])
        else:
            await drain()
    await drain()
    return with_hub, alone, sent


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("policy", [plain_policy(), plain_policy(2),
                                    plain_policy(1, {(1, 2): LinkImpairment(delay_ticks=3)})],
                         ids=["no delay", "delay 2", "a link with its own delay"])
async def test_each_receiver_gets_from_the_hub_what_its_own_transport_gives_it(
        policy: ImpairmentPolicy, seed: int) -> None:
    async with asyncio.timeout(20):
        with_hub, alone, sent = await fly(policy, seed)
    assert sent > 30
    copies = 0
    for hubbed, own in zip(with_hub, alone):
        assert hubbed.seen == own.seen, f"UAV {own.uav}"
        assert hubbed.transport.link_counters() == own.transport.link_counters()
        assert hubbed.transport.late_count() == own.transport.late_count()
        assert hubbed.transport.pending == own.transport.pending
        copies += sum(1 for kind, *_ in own.seen if kind == "copy")
    assert copies > 50  # the schedule delivered something worth comparing


async def test_a_tick_gate_hands_over_its_copies_in_one_batch() -> None:
    async with asyncio.timeout(10):
        bus = MemoryBus()
        policy = plain_policy()
        hub = ReceiptHub(MemoryTransport(bus), policy)
        receiver = Receiver(bus, policy, 0, hub)
        await receiver.subscribe()
        for j in (1, 2, 3, 4):
            await MemoryTransport(bus).publish(prediction_key(RUN, j), b"x", sent_tick=0)
        await drain()
        receiver.transport.advance_to(0)
        receiver.transport.advance_to(1)
    assert receiver.batches == [4]


async def test_a_ticks_copies_for_everyone_come_as_one_release_shared_by_every_receiver(
) -> None:
    async with asyncio.timeout(10):
        bus = MemoryBus()
        policy = plain_policy()
        hub = ReceiptHub(MemoryTransport(bus), policy)
        got: dict[int, list[Sequence[Delivery]]] = {i: [] for i in (0, 1)}
        transports = {i: ImpairedTransport(MemoryTransport(bus), policy, i, hub=hub)
                      for i in (0, 1)}
        for i, t in transports.items():
            t.advance_to(0)
            await t.subscribe_batches([prediction_key(RUN, j) for j in UAVS if j != i],
                                      got[i].append)
        for j in UAVS:
            await MemoryTransport(bus).publish(prediction_key(RUN, j), bytes([j]), sent_tick=0)
        await drain()
        for t in transports.values():
            t.advance_to(1)
        # a copy due at a tick a receiver has passed: placed for each receiver alone
        transports[0].advance_to(3)
        await MemoryTransport(bus).publish(prediction_key(RUN, 4), b"late", sent_tick=1)
        await drain()
        transports[1].advance_to(3)
    first = {i: batches[0] for i, batches in got.items()}
    assert all(isinstance(b, ReleasedBatch) for b in first.values())
    shared = first[0].release  # type: ignore[attr-defined]
    assert first[1].release is shared  # type: ignore[attr-defined]
    assert [d.payload for d in shared.deliveries] == [bytes([j]) for j in UAVS]
    assert [d.payload for d in first[0]] == [bytes([j]) for j in UAVS if j != 0]
    assert [d.payload for d in first[1]] == [bytes([j]) for j in UAVS if j != 1]
    late = [b for batches in got.values() for b in batches[1:]]
    assert late and not any(isinstance(b, ReleasedBatch) for b in late)


@pytest.mark.parametrize("seed", range(6))
async def test_the_hubs_arrivals_view_holds_the_newest_each_receiver_was_told_of(
        seed: int) -> None:
    """A receiver reading the hub's view of the newest arrivals (instead of a notice per
    arrival) reads what its own transport's notices said; a nudge at each arrival; a
    receiver that came after arrivals on its keys gets no view."""
    rng = random.Random(seed)
    async with asyncio.timeout(10):
        bus = MemoryBus()
        policy = plain_policy(1, {(1, 0): LinkImpairment(delay_ticks=3)})
        hub = ReceiptHub(MemoryTransport(bus), policy)
        hubbed, own = Receiver(bus, policy, 0, hub), Receiver(bus, policy, 0, None)
        for r in (hubbed, own):
            await r.subscribe()
        view = hubbed.transport.shared_arrivals()
        assert view is not None and own.transport.shared_arrivals() is None
        nudges: list[int] = []
        hubbed.transport.nudge_on_arrival(lambda: nudges.append(1))
        ticked = 0
        for _ in range(60):
            j = rng.choice([1, 2, 3, 4])
            tick = None if rng.random() < 0.1 else rng.randint(0, 20)
            await MemoryTransport(bus).publish(prediction_key(RUN, j), b"x", sent_tick=tick)
            ticked += tick is not None
            if rng.random() < 0.3:
                await drain()
                now = hubbed.transport.current_tick
                for r in (hubbed, own):
                    r.transport.advance_to(0 if now is None else now + 1)
        await drain()
        late = Receiver(bus, policy, 4, hub)
        await late.subscribe()
    told: dict[str, int] = {}
    for kind, sender, tick in own.seen:
        if kind == "arrival" and tick is not None:
            key = prediction_key(RUN, sender)  # type: ignore[arg-type]
            told[key] = max(told.get(key, -1), tick)  # type: ignore[arg-type]
    assert told and dict(view) == told
    # and it counts its keys by newest tick: every window's count is the count of the table
    for first in range(-1, 22):
        for stop in (first, first + 1, first + 3, 40):
            assert view.count_newest_between(first, stop) == sum(
                1 for t in told.values() if first <= t < stop)
    assert not any(kind == "arrival" for kind, *_ in hubbed.seen)  # read, not told
    assert len(nudges) == ticked
    assert late.transport.shared_arrivals() is None


async def test_the_hub_takes_each_message_in_once_for_every_receiver() -> None:
    async with asyncio.timeout(10):
        bus = MemoryBus()
        policy = plain_policy()
        hub = ReceiptHub(MemoryTransport(bus), policy)
        receivers = [Receiver(bus, policy, i, hub) for i in UAVS]
        for r in receivers:
            await r.subscribe()
        # one subscription per key on the bus, not one per receiver and key
        assert len(bus._subs) == len(UAVS)
        for r in receivers:
            await r.transport.close()
        assert len(bus._subs) == 0


@pytest.mark.parametrize("policy", [
    ImpairmentPolicy(seed=1, default=LinkImpairment(loss=BernoulliLoss(0.1))),
    ImpairmentPolicy(seed=1, overrides={(0, 1): LinkImpairment(jitter_ticks=1)}),
    ImpairmentPolicy(seed=1, windows=(LinkWindow(0, 5, frozenset({(0, 1)})),)),
    ImpairmentPolicy(seed=1, link_quality=True),
    ImpairmentPolicy(seed=1, capacity_bytes_per_tick=1000.0),
], ids=["loss", "jitter on a link", "a window", "link quality", "capacity"])
def test_a_hub_refuses_a_policy_with_an_impaired_link(policy: ImpairmentPolicy) -> None:
    assert not ReceiptHub.serves(policy)
    with pytest.raises(ValueError, match="impaired"):
        ReceiptHub(MemoryTransport(MemoryBus()), policy)


async def test_what_the_hubs_checks_drop_is_counted_for_each_receiver_as_its_own() -> None:
    async with asyncio.timeout(10):
        bus = MemoryBus()
        policy = plain_policy()
        signer = Signer(RunKey.generate())

        def checked(t: Transport) -> Transport:
            return AuthenticatedTransport(t, signer, close_inner=False)

        hub = ReceiptHub(MemoryTransport(bus), policy, checked=checked)
        with_hub = ImpairedTransport(MemoryTransport(bus), policy, 0, hub=hub)
        alone = ImpairedTransport(AuthenticatedTransport(MemoryTransport(bus), signer),
                                  policy, 0)
        got: dict[str, list[bytes]] = {"hub": [], "alone": []}
        keys = [prediction_key(RUN, j) for j in (1, 2)]
        await with_hub.subscribe_batches(keys, lambda b: got["hub"].extend(d.payload for d in b))
        await alone.subscribe_batches(keys, lambda b: got["alone"].extend(d.payload for d in b))
        sealed = AuthenticatedTransport(MemoryTransport(bus), signer)
        forger = MemoryTransport(bus)
        for tick in range(3):
            await sealed.publish(keys[0], b"real %d" % tick, sent_tick=tick)
            await forger.publish(keys[1], b"forged", sent_tick=tick)  # no envelope
            await forger.publish(keys[1], b"\x02" + bytes(60), sent_tick=tick)  # a wrong tag
            await drain()
            with_hub.advance_to(tick + 1)
            alone.advance_to(tick + 1)
        late = ImpairedTransport(MemoryTransport(bus), policy, 3, hub=hub)
        await late.subscribe_batches(keys, lambda b: None)  # drops before it came are not its
        assert got["hub"] == got["alone"] == [b"real 0", b"real 1", b"real 2"]
        assert with_hub.rejected_counts() == alone.rejected_counts() == {"unauthenticated": 6}
        assert late.rejected_counts() == {}
        await forger.publish(keys[1], b"forged", sent_tick=5)
        await drain()
        assert late.rejected_counts() == {"unauthenticated": 1}
        assert with_hub.rejected_counts() == alone.rejected_counts() == {"unauthenticated": 7}


class _SlowSubscribe(MemoryTransport):
    """A memory transport whose subscribe yields to the loop first (the interface lets any
    transport do so; over Zenoh the chain to the hub does not, a helper found)."""

    async def subscribe(self, key_expr, callback):  # type: ignore[no-untyped-def, override]
        await asyncio.sleep(0)
        return await super().subscribe(key_expr, callback)


async def test_receivers_registering_at_once_share_one_subscription_per_key() -> None:
    async with asyncio.timeout(10):
        bus = MemoryBus()
        policy = plain_policy()
        hub = ReceiptHub(_SlowSubscribe(bus), policy)
        receivers = [Receiver(bus, policy, i, hub) for i in UAVS]
        await asyncio.gather(*(r.subscribe() for r in receivers))
        assert len(bus._subs) == len(UAVS)  # not one per receiver that raced for a key
        await MemoryTransport(bus).publish(prediction_key(RUN, 1), b"once", sent_tick=0)
        await drain()
        for r in receivers:
            r.transport.advance_to(1)
    assert [r.batches for r in receivers] == [[1], [], [1], [1], [1]]


@pytest.mark.zenoh
@pytest.mark.parametrize("together", [True, False], ids=["at once", "one by one"])
@pytest.mark.parametrize("order", [(1, 2), (2, 1)], ids=["1 first", "2 first"])
async def test_a_two_agent_hub_counts_a_remote_forgers_copies_as_a_lone_receiver_does(
        order: tuple[int, int], together: bool) -> None:
    """The lab network's forging-client test in one process, over real Zenoh: a router, the
    client session of a two-agent ``uav`` process (UAVs 1 and 2 through one hub, in either
    registration order), a lone receiver (UAV 3) on a client session of its own, and an
    intruder client answering each of UAV 1's messages with four copies on UAV 1's key (bare,
    sealed with another key, the genuine envelope on another payload, a replay). UAV 2 (whose
    hub layer on key 1 hears UAV 1 locally, the intruder through the router) counts every
    copy, as UAV 3 does; UAV 1 (not on key 1) none."""
    from transport.auth import ENVELOPE_BYTES
    from transport.keys import run_prefix
    from transport.zenoh_transport import ZenohTransport, free_tcp_port, loopback_endpoint

    async with asyncio.timeout(30):
        ep = loopback_endpoint(free_tcp_port())
        router = await ZenohTransport.open(listen=[ep], mode="router")
        host, lone, intruder = [await ZenohTransport.open(connect=[ep], mode="client")
                                for _ in range(3)]
        signer = Signer(RunKey.generate())
        policy = plain_policy()
        hub = ReceiptHub(host, policy, checked=lambda t: AuthenticatedTransport(
            t, signer, close_inner=False))
        agents = {i: ImpairedTransport(AuthenticatedTransport(host, signer, close_inner=False),
                                       policy, i, hub=hub) for i in (1, 2)}
        agents[3] = ImpairedTransport(AuthenticatedTransport(lone, Signer(signer.key)),
                                      policy, 3)
        keys = {j: prediction_key(RUN, j) for j in (1, 2, 3)}
        got = {i: 0 for i in agents}
        own: set[bytes] = set()  # the intruder hears itself
        sealer = Signer(RunKey.generate())
        sends: set[asyncio.Task[None]] = set()

        def forge(d: Delivery) -> None:
            if d.payload in own:
                return
            text = b"forged" * 20
            for copy in (text, sealer.seal(d.key, text, d.sent_tick),
                         d.payload[:ENVELOPE_BYTES] + text, d.payload):
                own.add(copy)
                task = asyncio.create_task(intruder.publish(d.key, copy, sent_tick=d.sent_tick))
                sends.add(task)
                task.add_done_callback(sends.discard)

        await intruder.subscribe(keys[1], forge)

        async def subscribe(i: int) -> None:
            def count(batch: Sequence[Delivery]) -> None:
                got[i] += len(batch)
            await agents[i].subscribe_batches([keys[j] for j in keys if j != i], count)

        if together:
            await asyncio.gather(*(subscribe(i) for i in order))
        else:
            for i in order:
                await subscribe(i)
        await subscribe(3)
        # ready when each session's token is seen through the router: a session's
        # subscriptions went before its token on its one link (no fixed sleep)
        for name, session in (("host", host), ("lone", lone), ("intruder", intruder)):
            await session.declare_liveliness(liveliness_key(RUN, name))
        for watcher, names in ((intruder, {"host", "lone"}), (host, {"intruder"})):
            seen: set[str] = set()
            await watcher.subscribe_liveliness(
                f"{run_prefix(RUN)}/alive/*",
                lambda key, alive, seen=seen: seen.add(key.rsplit("/", 1)[-1]))
            while not names <= seen:
                await asyncio.sleep(0.005)
        ticks = 4
        for tick in range(ticks):
            for j in (*order, 3):
                await agents[j].publish(keys[j], b"genuine %d %d" % (j, tick), sent_tick=tick)
            # this tick's copies reach both receivers (or, should one never count them, the
            # counts are compared below after 5 s)
            loop = asyncio.get_running_loop()
            until = loop.time() + 5
            while loop.time() < until and (sends or any(
                    sum(agents[i].rejected_counts().values()) < 4 * (tick + 1) for i in (2, 3))):
                await asyncio.sleep(0.005)
            for t in agents.values():
                t.advance_to(tick + 1)
        counts = {i: t.rejected_counts() for i, t in agents.items()}
        for t in agents.values():
            await t.close()
        await hub.close()
        for session in (intruder, lone, host, router):
            await session.close()
    assert got == {1: 2 * ticks, 2: 2 * ticks, 3: 2 * ticks}  # every genuine message, once
    assert counts[1] == {}
    assert counts[2] == counts[3] == {"unauthenticated": 3 * ticks, "replay": ticks}
