"""``swarm-async run``: the world and every UAV agent as asyncio tasks in one process.

With ``memory`` all share one in-process bus; with ``zenoh`` each participant opens its
own Zenoh peer session on 127.0.0.1 (a full mesh of explicit endpoints, multicast
scouting off), exactly as the multi-process ``launch`` does, only in one process. Over
Zenoh every message is authenticated (:mod:`transport.auth`) with a run key made here
(or given), which never leaves the process.
"""

from __future__ import annotations

import argparse
import asyncio
import secrets
import sys
import time
from contextlib import AsyncExitStack
from dataclasses import dataclass
from pathlib import Path

from agents.collector import run_collector
from agents.fault_injector import Restarter
from agents.solver_pool import solver_pool_for
from agents.uav import UavAgent
from agents.wiring import (
    AGENT_GRACE_S,
    NO_VIEW,
    View,
    agent_transport,
    impairment_policy,
    link_impairment,
    make_agent,
    run_world,
    secured,
    stop_on_signals,
    world_of,
)
from swarm_async.export.mcap_export import export_after_run
from swarm_async.faults import FaultSchedule
from swarm_async.formatting import with_unit
from swarm_async.kernel import warm_up
from swarm_async.scenario import Scenario
from swarm_async.summary import RunSummary
from transport.auth import RunKey, Signer
from transport.base import Transport
from transport.memory import MemoryBus, MemoryTransport
from transport.messages import TargetInfo
from transport.receipt_hub import ReceiptHub

__all__ = [
    "RunOutcome",
    "EXIT_INTERRUPTED",
    "default_out_dir",
    "finish_command",
    "impairment_policy",  # agents.wiring's, importable from here as before
    "link_impairment",
    "new_run_id",
    "print_result",
    "run_command",
    "run_single_process",
    "session_ports",
]


def session_ports(scenario: Scenario, count: int) -> list[int]:
    """Loopback ports of the run's ``count`` Zenoh sessions: consecutive from
    ``transport.base_port`` when it is set, else free ones. Raises ``PortsInUseError``
    naming the field when a fixed port is busy."""
    from transport.zenoh_transport import PortsInUseError, consecutive_ports

    try:
        return consecutive_ports(scenario.transport.base_port, count)
    except PortsInUseError as exc:
        raise PortsInUseError(f"transport.base_port: {exc}") from None


def default_out_dir(scenario: Scenario) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{scenario.run.name}-{stamp}"


def new_run_id(scenario: Scenario) -> str:
    return f"{scenario.run.name}-{secrets.token_hex(4)}"


#: exit code of a run stopped before its last tick (Ctrl-C, SIGTERM, the dashboard's 'q')
EXIT_INTERRUPTED = 130


@dataclass
class RunOutcome:
    summary: RunSummary
    out_dir: Path
    interrupted: bool


async def run_single_process(
    scenario: Scenario,
    out_dir: Path,
    scenario_file: Path | None = None,
    *,
    run_id: str | None = None,
    stop: asyncio.Event | None = None,
    bus: MemoryBus | None = None,
    view: View = NO_VIEW,
    authenticate: bool | None = None,
    run_key: RunKey | None = None,
    zenoh_config: str | None = None,
) -> RunOutcome:
    """Run ``scenario`` with the world and all agents in this event loop, shown by ``view``
    (by default not at all).

    ``bus``: with the memory transport, use this bus (so a test can attach its own
    :class:`MemoryTransport` to it, e.g. to inject messages); a fresh one by default.
    ``authenticate``: seal and check every message with ``run_key`` (a new one by
    default); None (the default): over Zenoh only (the memory bus lives inside this
    process); True also on the memory bus (what its cost is measured with).
    ``zenoh_config``: the Zenoh JSON5 configuration (``--zenoh-config``) every session
    starts from (with a TLS listen certificate its endpoints are ``tls/``).
    """
    # compile (or load from the on-disk cache) the whole tick path before the first tick:
    # the lockstep deadline is wall time, and a tick that pays for a compile misses it
    # (its UAVs are then not heard in time: a tick without a single tracker)
    warm_up()
    run_id = run_id or new_run_id(scenario)
    kind = scenario.transport.kind
    ids = scenario.uav_ids
    policy = impairment_policy(scenario)
    schedule = FaultSchedule.of(scenario)
    # before anything is written: a busy fixed port range leaves no results folder.
    # World on ports[0] (base_port when fixed), then the UAVs in id order.
    ports = session_ports(scenario, len(ids) + 1) if kind == "zenoh" else []
    executor = solver_pool_for(len(ids))  # one pool for every agent of this process
    signer = None
    if authenticate or (authenticate is None and kind == "zenoh"):
        signer = Signer(run_key or RunKey.generate())
    async with AsyncExitStack() as stack:
        stack.enter_context(run_collector())  # the collector of a run (agents/collector.py)
        if kind == "memory" and bus is None:
            bus = MemoryBus()
        world_t, agent_inner = await _open_sessions(scenario, ports, bus, stack, signer,
                                                    zenoh_config)
        hub = None
        if kind == "memory" and ReceiptHub.serves(policy):
            # no link impaired: each message is taken in once for every agent of the bus
            assert bus is not None
            hub_inner = MemoryTransport(bus)
            stack.push_async_callback(hub_inner.close)
            hub = ReceiptHub(hub_inner, policy, checked=None if signer is None else (
                lambda t: secured(t, signer, scenario, close_inner=False)))
            stack.push_async_callback(hub.close)
        transports = {i: agent_transport(agent_inner[i], policy, i, schedule, run_id, hub=hub)
                      for i in ids}
        for t in transports.values():
            stack.push_async_callback(t.close)
        world = await stack.enter_async_context(world_of(
            scenario, world_t, out_dir, run_id=run_id, scenario_file=scenario_file,
            transport_name=kind, deployment="single-process", authenticated=signer is not None))
        if view is NO_VIEW:
            world.watched = False  # the world is this function's own: nothing else asks
        agents = [make_agent(scenario, i, transports[i], run_id, executor, plays_faults=schedule)
                  for i in ids]
        agent_tasks = [asyncio.create_task(a.run(), name=f"uav-{a.uav}") for a in agents]
        if schedule.of_kind("restart"):

            def reincarnate(i: int, incarnation: int, target: TargetInfo | None) -> UavAgent:
                t = agent_transport(agent_inner[i], policy, i, schedule, run_id,
                                    close_inner=False, hub=hub)
                stack.push_async_callback(t.close)
                return make_agent(scenario, i, t, run_id, executor, plays_faults=schedule,
                                  incarnation=incarnation, join_target=target)

            world.before_tick = Restarter(world, reincarnate, agent_tasks,
                                          {a.uav: a for a in agents})
        try:
            summary = await run_world(world, stop or asyncio.Event(), view)
        finally:
            await _finish_agents(agent_tasks)
            executor.shutdown(wait=True, cancel_futures=True)
        for task in agent_tasks:
            if not task.cancelled() and task.exception() is not None:
                raise task.exception()  # type: ignore[misc]
    return RunOutcome(summary, out_dir, not summary.complete)


async def _open_sessions(
    scenario: Scenario, ports: list[int], bus: MemoryBus | None, stack: AsyncExitStack,
    signer: Signer | None = None, zenoh_config: str | None = None,
) -> tuple[Transport, dict[int, Transport]]:
    """The world's transport and each UAV's inner one: on ``bus`` (a new one by default)
    with ``memory``; with ``zenoh`` a router on ``ports[0]`` for the world (an outside
    client connected there gets every message) and a peer session per UAV, a full mesh,
    each authenticated with ``signer`` when given."""
    ids = scenario.uav_ids
    if scenario.transport.kind == "memory":
        bus = bus if bus is not None else MemoryBus()
        world_t: Transport = secured(MemoryTransport(bus), signer, scenario)
        stack.push_async_callback(world_t.close)
        return world_t, {i: secured(MemoryTransport(bus), signer, scenario) for i in ids}
    from transport.zenoh_transport import ZenohTransport, link_protocol, mesh_endpoints

    protocol = link_protocol(zenoh_config)
    listen, connect = mesh_endpoints(ports, 0, protocol)
    world_t = secured(await ZenohTransport.open(listen=listen, connect=connect, mode="router",
                                                base_config=zenoh_config), signer, scenario)
    stack.push_async_callback(world_t.close)
    inner: dict[int, Transport] = {}
    for n, i in enumerate(ids, start=1):
        listen, connect = mesh_endpoints(ports, n, protocol)
        inner[i] = secured(await ZenohTransport.open(listen=listen, connect=connect,
                                                     base_config=zenoh_config), signer, scenario)
    return world_t, inner


async def _finish_agents(tasks: list[asyncio.Task[None]]) -> None:
    """After the world's bye: each agent task may take :data:`AGENT_GRACE_S` to end, then
    it is cancelled."""
    for task in tasks:
        if not task.done():
            try:
                await asyncio.wait_for(task, AGENT_GRACE_S)
            except BaseException:
                task.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


def print_result(outcome: RunOutcome) -> None:
    s = outcome.summary
    f = s.formation
    per_uav = ", ".join(f"UAV {k}: {v.solves}" for k, v in s.uavs.items())
    state = "complete" if s.complete else "INTERRUPTED (partial results kept)"
    print(
        f"{s.scenario}: {state}: {s.ticks} ticks, {s.sim_time_s:.1f} s simulated in "
        f"{s.wall_time_s:.1f} s; solves {s.solves_total} "
        f"({per_uav}); "
        f"settle {with_unit(f.settle_time_s, 's')}; max distance error after settle "
        f"{with_unit(f.max_distance_error_after_settle_m, 'm')} "
        f"(steady state {with_unit(f.max_distance_error_steady_m, 'm')}); "
        f"results in {outcome.out_dir}"
    )


def run_command(scenario: Scenario, args: argparse.Namespace, view: View = NO_VIEW) -> int:
    """``swarm-async run`` (its parsed options ``args``), shown by ``view``."""
    out_dir = args.out or default_out_dir(scenario)
    zenoh = scenario.transport.kind == "zenoh"
    from agents.security import SettingError, run_key_of, zenoh_config_of

    try:  # over Zenoh only (the memory bus lives in this process)
        config = zenoh_config_of(args) if zenoh else None
        key = run_key_of(args, "run") if zenoh else None
    except SettingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    async def main() -> RunOutcome:
        return await run_single_process(scenario, out_dir, args.scenario, stop=stop_on_signals(),
                                        view=view,
                                        authenticate=key is not None if zenoh else None,
                                        run_key=key, zenoh_config=config)

    from transport.zenoh_transport import PortsInUseError

    try:
        outcome = asyncio.run(main())
    except PortsInUseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return finish_command(outcome, args)


def finish_command(outcome: RunOutcome, args: argparse.Namespace) -> int:
    """The end of ``run``, ``launch`` and ``world``: the result line, the MCAP export
    when ``--mcap`` asks for it, and the exit code (130 when interrupted, else 0)."""
    print_result(outcome)
    export_after_run(outcome.out_dir, getattr(args, "mcap", None))
    return EXIT_INTERRUPTED if outcome.interrupted else 0
