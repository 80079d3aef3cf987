"""ZenohTransport with real peer sessions on loopback (free port per test, no multicast)."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import AsyncIterator, Callable

import pytest
import zenoh

from transport import (
    Delivery,
    ImpairedTransport,
    ImpairmentPolicy,
    LinkImpairment,
    TransportClosedError,
    liveliness_key,
    prediction_key,
    world_state_key,
)
from transport.zenoh_transport import (
    ZenohTransport,
    build_config,
    decode_tick,
    encode_tick,
    free_tcp_port,
    loopback_endpoint,
    mesh_endpoints,
)

pytestmark = pytest.mark.zenoh

RUN = "zt"


PROBE = b"probe"


async def wait_live(
    pub: ZenohTransport, sub: ZenohTransport, key: str, timeout_s: float = 5.0
) -> float:
    """Publish ``PROBE`` on ``key`` every 2 ms until ``sub`` receives one; return seconds waited.

    Probes still in flight may reach other subscribers afterwards: collectors ignore PROBE.
    """
    got = asyncio.Event()
    s = await sub.subscribe(key, lambda d: got.set())
    t0 = time.perf_counter()
    try:
        async with asyncio.timeout(timeout_s):
            while not got.is_set():
                await pub.publish(key, PROBE)
                try:
                    await asyncio.wait_for(got.wait(), 0.002)
                except TimeoutError:
                    pass
    finally:
        s.close()
    return time.perf_counter() - t0


async def open_pair(**kw: object) -> tuple[ZenohTransport, ZenohTransport]:
    """Listener ``a`` on a free loopback port, ``b`` connected to it."""
    ep = loopback_endpoint(free_tcp_port())
    a = await ZenohTransport.open(listen=[ep], **kw)  # type: ignore[arg-type]
    b = await ZenohTransport.open(connect=[ep], **kw)  # type: ignore[arg-type]
    return a, b


@pytest.fixture
async def pair() -> AsyncIterator[tuple[ZenohTransport, ZenohTransport]]:
    a, b = await open_pair()
    try:
        yield a, b
    finally:
        await asyncio.gather(a.close(), b.close())


async def collect_until(pred: Callable[[], bool], timeout_s: float = 5.0) -> None:
    """Poll ``pred`` every 2 ms until true (TimeoutError after ``timeout_s``)."""
    async with asyncio.timeout(timeout_s):
        while not pred():
            await asyncio.sleep(0.002)


# --------------------------------------------------------------------------- config


def test_config_is_explicit() -> None:
    cfg = build_config(listen=[loopback_endpoint(7447)], connect=["tcp/127.0.0.1:7448"])
    get = lambda k: json.loads(cfg.get_json(k))  # noqa: E731
    assert get("mode") == "peer"
    assert get("scouting/multicast/enabled") is False
    assert get("scouting/gossip/enabled") is False
    assert get("listen/endpoints") == ["tcp/127.0.0.1:7447"]
    assert get("connect/endpoints") == ["tcp/127.0.0.1:7448"]
    assert get("transport/shared_memory/enabled") is False
    # empty listen replaces zenoh's default 'tcp/[::]:0' on every interface
    assert json.loads(build_config().get_json("listen/endpoints")) == []
    with pytest.raises(ValueError, match="listen"):
        build_config(listen="tcp/127.0.0.1:1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="mode"):
        build_config(mode="server")  # type: ignore[arg-type]


def test_helpers() -> None:
    p = free_tcp_port()
    assert 0 < p < 65536
    assert loopback_endpoint(p) == f"tcp/127.0.0.1:{p}"
    with pytest.raises(ValueError):
        loopback_endpoint(0)
    assert mesh_endpoints([1, 2, 3], 2) == (
        ["tcp/127.0.0.1:3"],
        ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"],
    )
    for t in (0, 1, -1, 2**63 - 1, -(2**63)):
        assert decode_tick(encode_tick(t)) == t
    assert encode_tick(1) == b"\x01" + b"\x00" * 7
    assert decode_tick(b"abc") is None and decode_tick(None) is None


# --------------------------------------------------------------------------- pub/sub


async def test_pubsub_with_sent_tick(pair: tuple[ZenohTransport, ZenohTransport]) -> None:
    a, b = pair
    async with asyncio.timeout(10):
        key = prediction_key(RUN, 3)
        await wait_live(b, a, key)
        got: list[Delivery] = []
        threads: set[int] = set()

        def cb(d: Delivery) -> None:
            threads.add(threading.get_ident())
            if d.payload != PROBE:
                got.append(d)

        await a.subscribe(key, cb)
        await wait_live(b, a, key)  # declared after cb's subscription: cb's is live too
        ticks: list[int | None] = [0, 1, -5, 2**40, None, 7]
        for i, t in enumerate(ticks):
            await b.publish(key, f"msg{i}".encode(), sent_tick=t)
        big = bytes(range(256)) * 800  # 200 kB, fragmented by zenoh
        await b.publish(key, big, sent_tick=99)
        await collect_until(lambda: len(got) >= len(ticks) + 1)
        assert [d.payload for d in got[:-1]] == [f"msg{i}".encode() for i in range(len(ticks))]
        assert [d.sent_tick for d in got[:-1]] == ticks
        assert got[-1] == Delivery(key, big, 99)
        assert all(d.key == key for d in got)
        assert threads == {threading.get_ident()}  # callbacks on the loop thread


async def test_subscriptions_to_one_key_share_one_subscriber_and_one_thread(
    pair: tuple[ZenohTransport, ZenohTransport],
) -> None:
    """A process of many agents subscribes to every other UAV's key once per agent: each
    subscription used to be a Zenoh subscriber of its own, with a Python thread of its own
    (a 1,000-UAV launch ran out of threads); now a thread per key, not per subscription."""
    a, b = pair
    async with asyncio.timeout(20):
        keys = [prediction_key(RUN, j) for j in range(1, 41)]
        threads_before = threading.active_count()
        got: dict[int, list[bytes]] = {n: [] for n in range(3)}
        subs = []
        for key in keys:  # three agents, each on all 40 keys: 120 subscriptions
            for n in range(3):
                subs.append(await a.subscribe(
                    key, lambda d, n=n: got[n].append(d.payload) if d.payload != PROBE else None))
        started = threading.active_count() - threads_before
        assert len(keys) <= started < len(keys) + 5, f"{started} threads for {len(keys)} keys"
        assert len(a._shared) == len(keys)  # one Zenoh subscriber per key, not per subscription
        await wait_live(b, a, keys[-1])
        await b.publish(keys[0], b"first")
        await collect_until(lambda: all(got[n] == [b"first"] for n in range(3)))
        subs[1].close()  # agent 1's subscription to keys[0]: the others keep theirs
        await b.publish(keys[0], b"second")
        await collect_until(lambda: got[0] == got[2] == [b"first", b"second"])
        await asyncio.sleep(0.05)
        assert got[1] == [b"first"]
        for sub in subs:
            sub.close()
        assert a._shared == {}  # each undeclared with its last subscription
        await asyncio.sleep(0.05)
        await b.publish(keys[0], b"third")
        await asyncio.sleep(0.1)
        assert got[0] == [b"first", b"second"]


async def test_each_key_is_screened_on_a_thread_of_its_own_not_the_links(
    pair: tuple[ZenohTransport, ZenohTransport],
) -> None:
    """The screens of two keys heard over one link run on two threads, neither the loop's
    nor the one that reads the link: a screen waiting for the interpreter lock there held up
    every other key behind a flood on one (missed realtime deadlines; docs/security.md)."""
    a, b = pair
    async with asyncio.timeout(10):
        keys = [prediction_key(RUN, 7), prediction_key(RUN, 8)]
        screened: dict[str, set[int]] = {key: set() for key in keys}
        heard: list[str] = []

        def screen(key: str, payload: bytes, sent_tick: int | None) -> bool:
            screened[key].add(threading.get_ident())
            return True

        for key in keys:
            await a.subscribe_screened(key, lambda d: d.payload != PROBE and heard.append(d.key),
                                       screen)
            await wait_live(b, a, key)
        for _ in range(5):
            for key in keys:
                await b.publish(key, b"x")
        await collect_until(lambda: len(heard) >= 10)
        first, second = (screened[key] for key in keys)
        assert len(first) == len(second) == 1, screened  # one thread per key
        assert first != second
        assert threading.get_ident() not in first | second  # not on the loop


async def test_wildcard_subscription_and_publisher_cache(
    pair: tuple[ZenohTransport, ZenohTransport],
) -> None:
    a, b = pair
    async with asyncio.timeout(10):
        got: list[str] = []
        await a.subscribe(f"swarm/{RUN}/uav/*/prediction", lambda d: d.payload != PROBE and got.append(d.key))
        await wait_live(b, a, prediction_key(RUN, 0))
        for i in range(4):
            await b.publish(prediction_key(RUN, i), b"x")
        await b.publish(world_state_key(RUN, 1), b"not matching")
        for i in range(4):
            await b.publish(prediction_key(RUN, i), b"y")
        await collect_until(lambda: len(got) >= 8)
        assert got == [prediction_key(RUN, i) for i in range(4)] * 2
        assert len(b._publishers) == 5  # one publisher per key, cached


async def test_two_runs_on_one_mesh_do_not_mix(
    pair: tuple[ZenohTransport, ZenohTransport],
) -> None:
    a, b = pair
    async with asyncio.timeout(10):
        got_r1: list[bytes] = []
        got_r2: list[bytes] = []
        await a.subscribe("swarm/r1/**", lambda d: d.payload != PROBE and got_r1.append(d.payload))
        await a.subscribe("swarm/r2/**", lambda d: d.payload != PROBE and got_r2.append(d.payload))
        await wait_live(b, a, prediction_key("r1", 0))
        await wait_live(b, a, prediction_key("r2", 0))
        for i in range(20):
            await b.publish(prediction_key("r1", i % 3), b"r1-%d" % i)
            await b.publish(prediction_key("r2", i % 3), b"r2-%d" % i)
        await collect_until(lambda: len(got_r1) >= 20 and len(got_r2) >= 20)
        assert got_r1 == [b"r1-%d" % i for i in range(20)]
        assert got_r2 == [b"r2-%d" % i for i in range(20)]


async def test_independent_pairs_never_see_each_other() -> None:
    """Two meshes on different ports, same run id and keys: no cross-talk, no discovery."""
    async with asyncio.timeout(15):
        (a1, b1), (a2, b2) = await asyncio.gather(open_pair(), open_pair())
        try:
            key = prediction_key(RUN, 1)
            got1: list[bytes] = []
            got2: list[bytes] = []
            await a1.subscribe(key, lambda d: got1.append(d.payload))
            await a2.subscribe(key, lambda d: got2.append(d.payload))
            await asyncio.gather(wait_live(b1, a1, key), wait_live(b2, a2, key))
            for i in range(20):
                await b1.publish(key, b"one-%d" % i)
                await b2.publish(key, b"two-%d" % i)
            await collect_until(
                lambda: b"one-19" in got1 and b"two-19" in got2
            )
            assert not any(p.startswith(b"two") for p in got1)
            assert not any(p.startswith(b"one") for p in got2)
            assert [t.peer_count() for t in (a1, b1, a2, b2)] == [1, 1, 1, 1]
        finally:
            await asyncio.gather(*(t.close() for t in (a1, b1, a2, b2)))


async def test_full_mesh_of_three_without_gossip() -> None:
    async with asyncio.timeout(15):
        ports = [free_tcp_port() for _ in range(3)]
        ts = []
        for i in range(3):
            listen, connect = mesh_endpoints(ports, i)
            ts.append(await ZenohTransport.open(listen=listen, connect=connect))
        try:
            for i in range(3):
                for j in range(3):
                    if i != j:
                        await wait_live(ts[i], ts[j], f"swarm/{RUN}/uav/{i}/to{j}")
            assert [t.peer_count() for t in ts] == [2, 2, 2]
        finally:
            await asyncio.gather(*(t.close() for t in ts))


async def test_star_with_gossip_becomes_mesh() -> None:
    """gossip=True: leaves that listen learn each other through the hub and connect."""
    async with asyncio.timeout(15):
        hub_ep = loopback_endpoint(free_tcp_port())
        hub = await ZenohTransport.open(listen=[hub_ep], gossip=True)
        leaves = [
            await ZenohTransport.open(
                listen=[loopback_endpoint(free_tcp_port())], connect=[hub_ep], gossip=True
            )
            for _ in range(2)
        ]
        try:
            await wait_live(leaves[0], leaves[1], f"swarm/{RUN}/uav/0/x")
            assert leaves[0].peer_count() == 2
        finally:
            await asyncio.gather(hub.close(), *(t.close() for t in leaves))


async def test_connector_started_before_listener() -> None:
    async with asyncio.timeout(10):
        ep = loopback_endpoint(free_tcp_port())
        b = await ZenohTransport.open(connect=[ep])  # nothing listens yet: retries in background
        a = await ZenohTransport.open(listen=[ep])
        try:
            waited = await wait_live(b, a, prediction_key(RUN, 0), timeout_s=5.0)
            assert waited < 5.0
        finally:
            await asyncio.gather(a.close(), b.close())


async def test_listen_port_in_use_fails_loudly() -> None:
    async with asyncio.timeout(10):
        ep = loopback_endpoint(free_tcp_port())
        a = await ZenohTransport.open(listen=[ep])
        try:
            with pytest.raises(zenoh.ZError):
                await ZenohTransport.open(listen=[ep])
        finally:
            await a.close()


# --------------------------------------------------------------------------- liveliness


async def test_liveliness_appear_disappear_and_history(
    pair: tuple[ZenohTransport, ZenohTransport],
) -> None:
    a, b = pair
    async with asyncio.timeout(10):
        events: list[tuple[str, bool]] = []
        k_world = liveliness_key(RUN, "world")
        k1 = liveliness_key(RUN, "uav-1")
        await a.declare_liveliness(k_world)  # own token: reported too
        tok = await b.declare_liveliness(k1)
        # subscribe after the remote token exists -> history reports it
        sub = await a.subscribe_liveliness(
            f"swarm/{RUN}/alive/*", lambda k, alive: events.append((k, alive))
        )
        await collect_until(lambda: {(k_world, True), (k1, True)} <= set(events))
        tok.close()
        tok.close()  # idempotent
        await collect_until(lambda: (k1, False) in events)
        k2 = liveliness_key(RUN, "uav-2")
        await b.declare_liveliness(k2)
        await collect_until(lambda: (k2, True) in events)
        await b.close()  # closing the session withdraws its tokens
        await collect_until(lambda: (k2, False) in events)
        assert (k_world, False) not in events
        sub.close()
        sub.close()


async def test_liveliness_is_a_readiness_signal() -> None:
    """Subscriber declared before the token => once the token is seen, a single put is heard."""
    async with asyncio.timeout(15):
        for _ in range(5):
            a, b = await open_pair()
            try:
                seen = asyncio.Event()
                got = asyncio.Event()
                await a.subscribe_liveliness(
                    liveliness_key(RUN, "uav-1"), lambda k, alive: alive and seen.set()
                )
                await b.subscribe(prediction_key(RUN, 0), lambda d: got.set())
                await b.declare_liveliness(liveliness_key(RUN, "uav-1"))
                await seen.wait()
                await a.publish(prediction_key(RUN, 0), b"once", sent_tick=0)
                async with asyncio.timeout(2):
                    await got.wait()
            finally:
                await asyncio.gather(a.close(), b.close())


# --------------------------------------------------------------------------- close


async def test_close_is_clean_and_idempotent() -> None:
    async with asyncio.timeout(10):
        a, b = await open_pair()
        key = prediction_key(RUN, 0)
        got: list[Delivery] = []
        sub = await a.subscribe(key, got.append)
        await wait_live(b, a, key)
        tok = await b.declare_liveliness(liveliness_key(RUN, "b"))
        await asyncio.gather(b.close(), b.close())  # concurrent closes share one close
        await b.close()
        assert b.closed and b.session.is_closed()
        tok.close()  # closing handles after the transport is a no-op
        with pytest.raises(TransportClosedError, match="closed"):
            await b.publish(key, b"x")
        with pytest.raises(TransportClosedError):
            await b.subscribe(key, got.append)
        with pytest.raises(TransportClosedError):
            await b.declare_liveliness(liveliness_key(RUN, "c"))
        async with a:  # async context manager closes
            pass
        assert a.closed
        sub.close()
        await a.close()


async def test_context_manager() -> None:
    async with asyncio.timeout(10):
        ep = loopback_endpoint(free_tcp_port())
        async with await ZenohTransport.open(listen=[ep]) as a:
            async with await ZenohTransport.open(connect=[ep]) as b:
                await wait_live(b, a, prediction_key(RUN, 1))
            assert b.closed
        assert a.closed


# --------------------------------------------------------------------------- impairments


async def test_impaired_transport_over_zenoh() -> None:
    """The impairment layer is transport-agnostic: delay in ticks over real Zenoh peers."""
    async with asyncio.timeout(10):
        a, b = await open_pair()
        policy = ImpairmentPolicy(seed=0, default=LinkImpairment(delay_ticks=2))
        rx = ImpairedTransport(a, policy, receiver=0)
        try:
            key = prediction_key(RUN, 1)
            got: list[tuple[int | None, int | None]] = []
            await rx.subscribe(key, lambda d: got.append((rx.current_tick, d.sent_tick)))
            rx.advance_to(0)
            # probe on a world key (never impaired); the subscription on `key` was declared
            # earlier on the same session, so it is live once the probe is heard
            await wait_live(b, a, world_state_key(RUN, 0))
            await b.publish(key, b"p", sent_tick=0)  # release 0 + 1 + 2 = 3
            await collect_until(lambda: 1 in rx.counters and rx.counters[1].arrived == 1)
            rx.advance_to(2)
            assert got == []
            rx.advance_to(3)
            assert got == [(3, 0)]
        finally:
            await rx.close()
            await b.close()
        assert a.closed
