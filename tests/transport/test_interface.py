"""The agent-facing extension points of the Transport interface (transport/base.py): the tick
gate ``advance_to``, the arrival notice ``watch_arrivals`` and the network counters
``link_counters`` / ``lost_sent_before``.

A plain transport (memory, real Zenoh peers on loopback) has the defaults: nothing held,
every delivery on a UAV's key is an arrival, nothing counted or lost. The impairment layer
gates and counts. A UAV agent uses them on whatever transport it holds: over a transport
subclass of its own, a lockstep run calls its gate and its counters every tick.
"""

from __future__ import annotations

import ast
import asyncio
import concurrent.futures
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest

from agents.recorder import Recorder
from agents.uav import UavAgent
from agents.world import World
from tests.agents.conftest import example1
from tests.transport.test_zenoh import collect_until, open_pair, wait_live
from transport.base import LinkCounters, Transport
from transport.impairments import BernoulliLoss, ImpairedTransport, ImpairmentPolicy, LinkImpairment
from transport.keys import control_key, prediction_key, world_key, world_state_key
from transport.memory import MemoryBus, MemoryTransport
from transport.messages import ControlMsg, decode

RUN = "iface"
ROOT = Path(__file__).resolve().parents[2]


async def check_plain_defaults(
    rx: Transport, tx: Transport, settle: Callable[[], Awaitable[object]]
) -> None:
    """``rx`` and ``tx`` reach each other; ``rx`` must behave as a transport that holds and
    loses nothing. ``settle()`` returns once ``rx``'s subscriptions are heard by ``tx``."""
    arrivals: list[tuple[int, int | None]] = []
    got: list[tuple[int | None, int]] = []
    world: list[bytes] = []
    rx.watch_arrivals(lambda sender, tick: arrivals.append((sender, tick)))
    # len(arrivals) at delivery: the notice follows the delivery
    sub = await rx.subscribe(prediction_key(RUN, 4),
                             lambda d: got.append((d.sent_tick, len(arrivals))))
    world_sub = await rx.subscribe(world_key(RUN, "tick"), lambda d: world.append(d.payload))
    await settle()
    rx.advance_to(5)
    rx.advance_to(2)  # a plain transport holds nothing: no gate to go back on
    await tx.publish(prediction_key(RUN, 4), b"a", sent_tick=7)
    await tx.publish(world_key(RUN, "tick"), b"w", sent_tick=1)
    await tx.publish(prediction_key(RUN, 4), b"b")
    await collect_until(lambda: len(got) == 2 and len(world) == 1)
    assert got == [(7, 0), (None, 1)]
    assert arrivals == [(4, 7), (4, None)]  # a world key names no sending UAV: no notice
    assert rx.link_counters() == {}
    assert rx.lost_sent_before(10) == 0 and rx.lost_sent_before(3) == 0
    sub.close()
    world_sub.close()
    await tx.publish(prediction_key(RUN, 4), b"c", sent_tick=8)
    await asyncio.sleep(0.05)
    assert arrivals == [(4, 7), (4, None)]  # nothing delivered after close, nothing told


async def test_memory_transport_has_the_plain_defaults() -> None:
    async with asyncio.timeout(10):
        bus = MemoryBus()
        async with MemoryTransport(bus) as rx, MemoryTransport(bus) as tx:
            await check_plain_defaults(rx, tx, lambda: asyncio.sleep(0))


@pytest.mark.zenoh
async def test_zenoh_transport_has_the_plain_defaults() -> None:
    async with asyncio.timeout(20):
        rx, tx = await open_pair()
        try:
            # a probe subscription declared after rx's others on the same session: once the
            # probe is heard, so are they (declarations travel in order on one link)
            await check_plain_defaults(rx, tx, lambda: wait_live(tx, rx, world_state_key(RUN, 0)))
        finally:
            await asyncio.gather(rx.close(), tx.close())


async def test_impaired_transport_gates_notices_and_counts() -> None:
    """Through the interface only (the impaired transport typed as a Transport)."""
    async with asyncio.timeout(10):
        bus = MemoryBus()
        policy = ImpairmentPolicy(
            seed=3,
            default=LinkImpairment(delay_ticks=1),
            overrides={(2, 0): LinkImpairment(loss=BernoulliLoss(1.0))},
        )
        rx: Transport = ImpairedTransport(MemoryTransport(bus), policy, receiver=0)
        tx = MemoryTransport(bus)
        arrivals: list[tuple[int, int | None]] = []
        got: list[tuple[int, int | None]] = []
        rx.watch_arrivals(lambda sender, tick: arrivals.append((sender, tick)))
        for uav in (1, 2):
            await rx.subscribe(prediction_key(RUN, uav),
                               lambda d, uav=uav: got.append((uav, d.sent_tick)))
        rx.advance_to(0)
        for tick in (0, 1):
            await tx.publish(prediction_key(RUN, 1), b"p", sent_tick=tick)  # due tick + 2
            await tx.publish(prediction_key(RUN, 2), b"p", sent_tick=tick)  # always lost
        await collect_until(lambda: len(arrivals) == 4)
        assert sorted(arrivals) == [(1, 0), (1, 1), (2, 0), (2, 1)]  # lost ones arrive too
        assert got == []  # held by the gate
        rx.advance_to(1)
        assert got == []
        rx.advance_to(2)
        assert got == [(1, 0)]
        rx.advance_to(3)
        assert got == [(1, 0), (1, 1)]
        counters = rx.link_counters()
        assert counters == {1: LinkCounters(arrived=2, delivered=2),
                            2: LinkCounters(arrived=2, lost=2)}
        assert rx.lost_sent_before(1) == 1 and rx.lost_sent_before(2) == 2
        with pytest.raises(ValueError, match="backwards"):
            rx.advance_to(2)
        await rx.close()
        await tx.close()


# -- a UAV agent asks its transport, whatever it is -------------------------------------------


class GateLog(MemoryTransport):
    """A plain memory transport that logs the gate and counter calls of its agent and
    reports made-up counters (a transport the agent code has never heard of)."""

    LOST = 7
    LATE = 3

    def __init__(self, bus: MemoryBus) -> None:
        super().__init__(bus)
        self.gated: list[int] = []
        self.lost_asked: list[int] = []

    def advance_to(self, tick: int) -> None:
        self.gated.append(tick)

    def link_counters(self) -> dict[int, LinkCounters]:
        return {9: LinkCounters(arrived=1, late=self.LATE)}

    def lost_sent_before(self, tick: int) -> int:
        self.lost_asked.append(tick)
        return self.LOST


async def test_uav_agent_uses_any_transport_in_a_lockstep_run(tmp_path: Path) -> None:
    ticks = 4
    sc = example1(duration_s=ticks * 0.5)
    assert sc.clock.mode == "lockstep"
    async with asyncio.timeout(120):
        bus = MemoryBus()
        controls: list[ControlMsg] = []
        spy = MemoryTransport(bus)
        for i in sc.uav_ids:
            await spy.subscribe(control_key(RUN, i), lambda d: controls.append(decode(
                ControlMsg, d.payload, key=d.key, run_id=RUN, max_bytes=1 << 20)))
        world = World(sc, MemoryTransport(bus), RUN, Recorder(tmp_path, sc, None),
                      transport_name="memory", deployment="single-process")
        transports = {i: GateLog(bus) for i in sc.uav_ids}
        with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
            agents = [UavAgent(sc, i, transports[i], RUN, pool) for i in sc.uav_ids]
            tasks = [asyncio.create_task(a.run()) for a in agents]
            await world.run()
            await asyncio.gather(*tasks)
        await spy.close()
    for t in transports.values():
        assert t.gated == list(range(ticks))
        assert t.lost_asked == list(range(ticks))
    assert len(controls) == ticks * len(sc.uav_ids)
    for c in controls:
        assert c.counters.dropped == GateLog.LOST
        assert c.counters.late >= GateLog.LATE
    # the lockstep wait heard of its neighbours through the plain transport's arrival notice
    for agent in agents:
        assert agent.arrived and min(agent.arrived.values()) >= ticks - 2, agent.arrived


def test_uav_agent_never_asks_which_transport_it_holds() -> None:
    """Source check, besides the behaviour above: no isinstance/issubclass on a class named
    ``*Transport`` in agents/uav.py, and no import of a concrete transport."""
    source = (ROOT / "agents" / "uav.py").read_text(encoding="utf-8")
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) in ("isinstance",
                                                                             "issubclass"):
            names = {n.id for n in ast.walk(node.args[1]) if isinstance(n, ast.Name)}
            names |= {n.attr for n in ast.walk(node.args[1]) if isinstance(n, ast.Attribute)}
            assert not any(n.endswith("Transport") for n in names), ast.unparse(node)
        if isinstance(node, ast.ImportFrom):
            assert node.module not in ("transport.impairments", "transport.memory",
                                       "transport.zenoh_transport"), node.module
