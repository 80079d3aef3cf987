"""MemoryTransport: ordering, wildcards, liveliness, close semantics."""

from __future__ import annotations

import asyncio
import threading

import pytest

from transport import (
    Delivery,
    MemoryBus,
    MemoryTransport,
    Subscription,
    TransportClosedError,
    liveliness_key,
    prediction_key,
    world_state_key,
)

RUN = "mem"


async def drain() -> None:
    """Let every already scheduled call_soon callback run (FIFO, so a few yields suffice)."""
    for _ in range(3):
        await asyncio.sleep(0)


async def test_pubsub_fifo_order_and_sent_tick() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        async with MemoryTransport(bus) as a, MemoryTransport(bus) as b:
            got: list[Delivery] = []
            await b.subscribe(prediction_key(RUN, 1), got.append)
            for i in range(100):
                await a.publish(prediction_key(RUN, 1), f"m{i}".encode(), sent_tick=i)
            await a.publish(prediction_key(RUN, 1), bytearray(b"raw"))  # no tick, bytes-like
            assert got == []  # delivered via call_soon, never synchronously
            await drain()
            assert [d.payload for d in got[:-1]] == [f"m{i}".encode() for i in range(100)]
            assert [d.sent_tick for d in got[:-1]] == list(range(100))
            assert got[-1] == Delivery(prediction_key(RUN, 1), b"raw", None)
            assert type(got[-1].payload) is bytes


async def test_wildcards_and_run_isolation() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        async with MemoryTransport(bus) as pub, MemoryTransport(bus) as sub:
            one: list[str] = []
            star: list[str] = []
            run_all: list[str] = []
            other_run: list[str] = []
            await sub.subscribe(prediction_key(RUN, 2), lambda d: one.append(d.key))
            await sub.subscribe(f"swarm/{RUN}/uav/*/prediction", lambda d: star.append(d.key))
            await sub.subscribe(f"swarm/{RUN}/**", lambda d: run_all.append(d.key))
            await sub.subscribe("swarm/other/**", lambda d: other_run.append(d.key))
            keys = [
                prediction_key(RUN, 1),
                prediction_key(RUN, 2),
                world_state_key(RUN, 1),
                f"swarm/{RUN}/uav/2/control",
            ]
            for k in keys:
                await pub.publish(k, b"x")
            await drain()
            assert one == [prediction_key(RUN, 2)]
            assert star == [prediction_key(RUN, 1), prediction_key(RUN, 2)]
            assert run_all == keys
            assert other_run == []


async def test_deliveries_interleave_in_deterministic_order() -> None:
    """Same program => same global order of callbacks across subscribers."""

    async def run_once() -> list[tuple[str, str, int | None]]:
        bus = MemoryBus()
        log: list[tuple[str, str, int | None]] = []
        ts = [MemoryTransport(bus) for _ in range(3)]
        for i, t in enumerate(ts):
            await t.subscribe(f"swarm/{RUN}/uav/*/prediction", lambda d, i=i: log.append((f"r{i}", d.key, d.sent_tick)))
        for tick in range(5):
            for i, t in enumerate(ts):
                await t.publish(prediction_key(RUN, i), b"p", sent_tick=tick)
        await drain()
        for t in ts:
            await t.close()
        return log

    async with asyncio.timeout(5):
        first = await run_once()
        assert len(first) == 5 * 3 * 3
        assert first == await run_once()
        # per publish, subscribers are served in subscription order
        assert [r for r, _, _ in first[:3]] == ["r0", "r1", "r2"]


async def test_subscription_close_stops_delivery_even_if_scheduled() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        async with MemoryTransport(bus) as t:
            got: list[Delivery] = []
            sub = await t.subscribe("swarm/**", got.append)
            assert isinstance(sub, Subscription)
            await t.publish(prediction_key(RUN, 0), b"1")
            sub.close()  # already scheduled, must not be delivered
            sub.close()  # idempotent
            await t.publish(prediction_key(RUN, 0), b"2")
            await drain()
            assert got == []


async def test_publish_after_close_raises_clear_error() -> None:
    async with asyncio.timeout(5):
        t = MemoryTransport(MemoryBus())
        await t.close()
        await t.close()  # idempotent
        assert t.closed
        with pytest.raises(TransportClosedError, match="closed"):
            await t.publish(prediction_key(RUN, 0), b"x")
        with pytest.raises(TransportClosedError):
            await t.subscribe("swarm/**", lambda d: None)
        with pytest.raises(TransportClosedError):
            await t.declare_liveliness(liveliness_key(RUN, "x"))


async def test_invalid_keys_rejected() -> None:
    async with asyncio.timeout(5):
        async with MemoryTransport(MemoryBus()) as t:
            with pytest.raises(ValueError):
                await t.publish("swarm/*/x", b"")
            with pytest.raises(ValueError):
                await t.subscribe("swarm//x", lambda d: None)
            with pytest.raises(ValueError):
                await t.publish(prediction_key(RUN, 0), b"", sent_tick=2**63)


async def test_liveliness_history_appear_disappear() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        world = MemoryTransport(bus)
        uav1 = MemoryTransport(bus)
        uav2 = MemoryTransport(bus)
        events: list[tuple[str, bool]] = []
        tok1 = await uav1.declare_liveliness(liveliness_key(RUN, "uav-1"))
        await world.subscribe_liveliness(
            f"swarm/{RUN}/alive/*", lambda k, a: events.append((k, a))
        )
        await drain()
        assert events == [(liveliness_key(RUN, "uav-1"), True)]  # history
        await uav2.declare_liveliness(liveliness_key(RUN, "uav-2"))
        await uav2.declare_liveliness("swarm/elsewhere/alive/x")  # not matching
        await drain()
        assert events[-1] == (liveliness_key(RUN, "uav-2"), True)
        tok1.close()
        tok1.close()
        await drain()
        assert events[-1] == (liveliness_key(RUN, "uav-1"), False)
        await uav2.close()  # closing a transport withdraws its tokens
        await drain()
        assert events == [
            (liveliness_key(RUN, "uav-1"), True),
            (liveliness_key(RUN, "uav-2"), True),
            (liveliness_key(RUN, "uav-1"), False),
            (liveliness_key(RUN, "uav-2"), False),
        ]
        assert bus.tokens == ()
        await uav1.close()
        await world.close()


async def test_liveliness_tokens_are_refcounted_per_key() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        async with MemoryTransport(bus) as a, MemoryTransport(bus) as b:
            events: list[tuple[str, bool]] = []
            await a.subscribe_liveliness("**", lambda k, al: events.append((k, al)))
            t1 = await a.declare_liveliness("k/x")
            t2 = await b.declare_liveliness("k/x")
            t1.close()
            await drain()
            assert events == [("k/x", True)]
            t2.close()
            await drain()
            assert events == [("k/x", True), ("k/x", False)]


async def test_callback_runs_on_subscribing_loop_thread() -> None:
    """A publisher on another thread/loop still delivers on the subscriber's loop thread."""
    async with asyncio.timeout(5):
        bus = MemoryBus()
        sub_t = MemoryTransport(bus)
        threads: list[int] = []
        done = asyncio.Event()

        def cb(d: Delivery) -> None:
            threads.append(threading.get_ident())
            done.set()

        await sub_t.subscribe("swarm/**", cb)

        def other_thread() -> None:
            async def go() -> None:
                async with MemoryTransport(bus) as pub_t:
                    await pub_t.publish(prediction_key(RUN, 0), b"x")

            asyncio.run(go())

        th = threading.Thread(target=other_thread)
        th.start()
        th.join()
        await done.wait()
        assert threads == [threading.get_ident()]
        await sub_t.close()


# ----------------------------------------------------------------------- routing cache


async def test_subscription_added_after_a_publish_to_the_same_key_is_served() -> None:
    """The route of a key is cached at its first publish; a later subscribe must still get
    the next publish (exact key and wildcard alike), in subscription order."""
    async with asyncio.timeout(5):
        bus = MemoryBus()
        async with MemoryTransport(bus) as pub, MemoryTransport(bus) as sub:
            log: list[tuple[str, bytes]] = []
            key = prediction_key(RUN, 4)
            await sub.subscribe(key, lambda d: log.append(("first", d.payload)))
            await pub.publish(key, b"1")
            await drain()
            await sub.subscribe(key, lambda d: log.append(("exact", d.payload)))
            await sub.subscribe(f"swarm/{RUN}/uav/*/prediction", lambda d: log.append(("star", d.payload)))
            await pub.publish(key, b"2")
            await drain()
            assert log == [("first", b"1"), ("first", b"2"), ("exact", b"2"), ("star", b"2")]


async def test_subscription_closed_after_a_publish_to_the_same_key_gets_nothing_more() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        async with MemoryTransport(bus) as pub:
            a = MemoryTransport(bus)
            b = MemoryTransport(bus)
            got_a: list[bytes] = []
            got_b: list[bytes] = []
            got_c: list[bytes] = []
            key = world_state_key(RUN, 2)
            sub_a = await a.subscribe(key, lambda d: got_a.append(d.payload))
            await b.subscribe("swarm/**", lambda d: got_b.append(d.payload))
            await b.subscribe(key, lambda d: got_c.append(d.payload))
            await pub.publish(key, b"1")
            await drain()
            sub_a.close()  # one subscription closed
            await pub.publish(key, b"2")
            await drain()
            await b.close()  # a whole transport closed
            await pub.publish(key, b"3")
            await drain()
            assert got_a == [b"1"]
            assert got_b == [b"1", b"2"]
            assert got_c == [b"1", b"2"]
            resub: list[bytes] = []
            await a.subscribe(key, lambda d: resub.append(d.payload))  # and one anew
            await pub.publish(key, b"4")
            await drain()
            assert resub == [b"4"] and got_a == [b"1"]
            await a.close()


async def test_invalid_key_still_rejected_after_routes_are_cached() -> None:
    async with asyncio.timeout(5):
        bus = MemoryBus()
        async with MemoryTransport(bus) as t:
            await t.subscribe("swarm/**", lambda d: None)
            await t.publish(prediction_key(RUN, 1), b"x")
            for bad in ("swarm/*/x", "swarm//x", "swarm/a#b"):
                with pytest.raises(ValueError):
                    await t.publish(bad, b"x")


async def _matcher_calls_while_publishing(
    monkeypatch: pytest.MonkeyPatch, unrelated: int, publishes: int
) -> tuple[int, int, int]:
    """(matcher calls during the first publish, during the rest, deliveries) on a bus with
    one matching subscription among ``unrelated`` others (other UAVs' keys, as in a run)."""
    import transport.memory as memory

    calls = 0
    real = memory.chunks_intersect

    def counting(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
        nonlocal calls
        calls += 1
        return real(a, b)

    monkeypatch.setattr(memory, "chunks_intersect", counting)
    bus = MemoryBus()
    got: list[Delivery] = []
    async with MemoryTransport(bus) as pub, MemoryTransport(bus) as sub:
        for j in range(unrelated):
            await sub.subscribe(prediction_key(RUN, 1000 + j), lambda d: None)
        await sub.subscribe(prediction_key(RUN, 7), got.append)
        calls = 0
        await pub.publish(prediction_key(RUN, 7), b"0")
        first = calls
        calls = 0
        for i in range(1, publishes):
            await pub.publish(prediction_key(RUN, 7), str(i).encode())
        rest = calls
        await drain()
    return first, rest, len(got)


async def test_routing_does_not_scan_unrelated_subscriptions(monkeypatch: pytest.MonkeyPatch) -> None:
    """Counted, not timed: a publish calls the matcher zero times, whether 10 or 1000
    unrelated subscriptions share the bus: subscriptions without a wildcard are found by
    their key, even when the route is first filled."""
    async with asyncio.timeout(10):
        for unrelated in (10, 1000):
            first, rest, delivered = await _matcher_calls_while_publishing(
                monkeypatch, unrelated, publishes=200
            )
            assert first == 0
            assert rest == 0
            assert delivered == 200


async def test_exact_and_wildcard_subscriptions_are_delivered_in_subscription_order() -> None:
    """The route merges the key's own subscriptions with the matching wildcard ones in the
    order they were made (the delivery order of one call_soon each), also after one closes."""
    async with asyncio.timeout(5):
        bus = MemoryBus()
        order: list[str] = []
        key = prediction_key(RUN, 7)
        async with MemoryTransport(bus) as pub, MemoryTransport(bus) as sub:
            await sub.subscribe(key, lambda d: order.append("a"))
            wild = await sub.subscribe(f"swarm/{RUN}/**", lambda d: order.append("b"))
            await sub.subscribe(key, lambda d: order.append("c"))
            await sub.subscribe(f"swarm/{RUN}/*/7/prediction", lambda d: order.append("d"))
            await sub.subscribe(key, lambda d: order.append("e"))
            await sub.subscribe(prediction_key(RUN, 8), lambda d: order.append("x"))
            await pub.publish(key, b"1")
            await drain()
            assert order == ["a", "b", "c", "d", "e"]
            wild.close()
            order.clear()
            await pub.publish(key, b"2")
            await drain()
            assert order == ["a", "c", "d", "e"]
