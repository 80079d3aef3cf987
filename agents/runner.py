"""``swarm-async run``: the world and every UAV agent as asyncio tasks in one process.

With ``memory`` all share one in-process bus; with ``zenoh`` each participant opens its
own Zenoh peer session on 127.0.0.1 (a full mesh of explicit endpoints, multicast
scouting off), exactly as the multi-process ``launch`` does, only in one process.
"""

from __future__ import annotations

import argparse
import asyncio
import secrets
import signal
import sys
import time
from contextlib import AsyncExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.dashboard import Dashboard
from agents.foxglove_live import start_live, stop_live
from agents.join import JoinDesk
from agents.recorder import Recorder
from agents.solver_pool import solver_pool
from agents.uav import UavAgent
from agents.world import World
from swarm_async.export.mcap_export import export_after_run
from agents.fault_injector import Restarter, ScheduledFaultAgent, agent_transport, fault_windows
from agents.recorder import Recorder
from agents.uav import UavAgent
from agents.world import World
from swarm_async.faults import FaultSchedule
from swarm_async.scenario import Scenario
from swarm_async.summary import RunSummary
from transport.base import Transport
from transport.impairments import (
    BernoulliLoss,
    GilbertElliottLoss,
    ImpairedTransport,
    ImpairmentPolicy,
    LinkImpairment,
)
from transport.memory import MemoryBus, MemoryTransport


def link_impairment(cfg: Any) -> LinkImpairment:
    loss = None
    if cfg.loss is not None:
        if cfg.loss.model == "bernoulli":
            loss = BernoulliLoss(cfg.loss.probability)
        else:
            loss = GilbertElliottLoss(
                cfg.loss.p_good_to_bad, cfg.loss.p_bad_to_good, cfg.loss.loss_in_good,
                cfg.loss.loss_in_bad,
            )
    return LinkImpairment(
        delay_ticks=cfg.delay_ticks,
        jitter_ticks=cfg.jitter_ticks,
        loss=loss,
        duplicate_probability=cfg.duplicate_probability,
        reorder_probability=cfg.reorder_probability,
        reorder_extra_ticks=cfg.reorder_extra_ticks,
    )


def impairment_policy(scenario: Scenario) -> ImpairmentPolicy:
    net = scenario.network
    return ImpairmentPolicy(
        seed=scenario.run.seed,
        default=link_impairment(net.default),
        overrides={(o.sender, o.receiver): link_impairment(o) for o in net.links},
        windows=fault_windows(FaultSchedule.of(scenario)),  # partitions and stalls
    )


def network_impaired(scenario: Scenario) -> bool:
    net = scenario.network
    links = [net.default, *net.links]
    return any(
        (l.loss is not None and (getattr(l.loss, "probability", 1.0) > 0))
        or l.delay_ticks or l.jitter_ticks or l.duplicate_probability or l.reorder_probability
        for l in links
    )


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
    dashboard: bool = False,
    progress: bool = False,
    run_id: str | None = None,
    stop: asyncio.Event | None = None,
    bus: MemoryBus | None = None,
    foxglove_port: int | None = None,
) -> RunOutcome:
    """Run ``scenario`` with the world and all agents in this event loop.

    ``bus``: with the memory transport, use this bus (so a test can attach its own
    :class:`MemoryTransport` to it, e.g. to inject messages); a fresh one by default.
    ``foxglove_port``: also stream the run to a live Foxglove server on 127.0.0.1 (0: any port).
    """
    run_id = run_id or new_run_id(scenario)
    kind = scenario.transport.kind
    ids = scenario.uav_ids
    policy = impairment_policy(scenario)
    # before anything is written: a busy fixed port range leaves no results folder.
    # World on ports[0] (base_port when fixed), then the UAVs in id order.
    ports = session_ports(scenario, len(ids) + 1) if kind == "zenoh" else []
    recorder = Recorder(out_dir, scenario, scenario_file)
    executor = solver_pool()  # one pool for every agent of this process, a thread per core
    async with AsyncExitStack() as stack:
        if kind == "memory":
            bus = bus if bus is not None else MemoryBus()
            world_t: Transport = MemoryTransport(bus)
            agent_inner = {i: MemoryTransport(bus) for i in ids}
            settle = 0.0
        else:
            from transport.zenoh_transport import ZenohTransport, mesh_endpoints

            listen, connect = mesh_endpoints(ports, 0)
            # a router on base_port: an outside client connected there gets every message
            world_t = await ZenohTransport.open(listen=listen, connect=connect, mode="router")
            agent_inner = {}
            for n, i in enumerate(ids, start=1):
                listen, connect = mesh_endpoints(ports, n)
                agent_inner[i] = await ZenohTransport.open(listen=listen, connect=connect)
            settle = 0.5
        stack.push_async_callback(world_t.close)
        schedule = FaultSchedule.of(scenario)
        transports = {i: agent_transport(agent_inner[i], policy, i, schedule, run_id) for i in ids}
        for t in transports.values():
            stack.push_async_callback(t.close)
        world = World(
            scenario, world_t, run_id, recorder, transport_name=kind,
            deployment="single-process", settle_s=settle,
        )
        # answers join requests: agents.hosts.start_uav_incarnation restarts an agent here
        desk = JoinDesk(world)
        await desk.start()
        stack.callback(desk.close)
        agents = [ScheduledFaultAgent(scenario, i, transports[i], run_id, executor,
                                      schedule=schedule) for i in ids]
        agent_tasks = [asyncio.create_task(a.run(), name=f"uav-{a.uav}") for a in agents]
        if schedule.of_kind("restart"):

            def reincarnate(i: int, incarnation: int) -> ScheduledFaultAgent:
                t = agent_transport(agent_inner[i], policy, i, schedule, run_id, close_inner=False)
                stack.push_async_callback(t.close)
                return ScheduledFaultAgent(scenario, i, t, run_id, executor, schedule=schedule,
                                           incarnation=incarnation)

            world.before_tick = Restarter(world, reincarnate, agent_tasks,
                                          {a.uav: a for a in agents})
        world_task = asyncio.create_task(world.run(), name="world")
        stop = stop or asyncio.Event()
        view = Dashboard(lambda: world.snapshot, live=dashboard, progress=progress,
                         scene=world.scene, on_quit=stop.set, on_pause=world.set_paused)
        view_task = asyncio.create_task(view.run(), name="dashboard")
        live = start_live(world.scene, lambda: world.snapshot, foxglove_port)
        stop_task = asyncio.create_task(stop.wait())
        interrupted = False
        try:
            done, _ = await asyncio.wait(
                {world_task, stop_task}, return_when=asyncio.FIRST_COMPLETED
            )
            if stop_task in done:
                interrupted = True
                world.request_stop()
                await world_task
        finally:
            stop_task.cancel()
            if not world_task.done():
                world.request_stop()
                try:
                    await asyncio.wait_for(asyncio.shield(world_task), 10)
                except BaseException:
                    world_task.cancel()
            view.stop()
            await asyncio.gather(view_task, return_exceptions=True)
            await stop_live(live)
            for task in agent_tasks:
                if not task.done():
                    try:
                        await asyncio.wait_for(task, 2.0)
                    except BaseException:
                        task.cancel()
            await asyncio.gather(*agent_tasks, return_exceptions=True)
            executor.shutdown(wait=True, cancel_futures=True)
        summary = world_task.result() if world_task.done() and not world_task.cancelled() else world.final_summary
        for task in agent_tasks:
            if task.done() and not task.cancelled() and task.exception() is not None:
                raise task.exception()
    return RunOutcome(summary, out_dir, interrupted or not summary.complete)


def install_stop_handler(stop: asyncio.Event) -> None:
    loop = asyncio.get_running_loop()
    try:
        loop.add_signal_handler(signal.SIGINT, stop.set)
        loop.add_signal_handler(signal.SIGTERM, stop.set)
    except (NotImplementedError, RuntimeError):
        pass


def print_result(outcome: RunOutcome) -> None:
    s = outcome.summary
    f = s.formation
    per_uav = ", ".join(f"UAV {k}: {v.solves}" for k, v in s.uavs.items())
    state = "complete" if s.complete else "INTERRUPTED (partial results kept)"
    print(
        f"{s.scenario}: {state}: {s.ticks} ticks, {s.sim_time_s:.1f} s simulated in "
        f"{s.wall_time_s:.1f} s; solves {s.solves_total} "
        f"({per_uav}); "
        f"settle {fmt(f.settle_time_s, 's')}; max distance error after settle "
        f"{fmt(f.max_distance_error_after_settle_m, 'm')} "
        f"(steady state {fmt(f.max_distance_error_steady_m, 'm')}); "
        f"results in {outcome.out_dir}"
    )


def fmt(value: float | None, unit: str) -> str:
    """A summary number to one decimal with its unit, or 'never' for null."""
    return "never" if value is None else f"{value:.1f} {unit}"


def run_command(scenario: Scenario, args: argparse.Namespace) -> int:
    out_dir = args.out or default_out_dir(scenario)
    interactive = sys.stdout.isatty() and not args.no_dashboard

    async def main() -> RunOutcome:
        stop = asyncio.Event()
        install_stop_handler(stop)
        return await run_single_process(
            scenario, out_dir, args.scenario, dashboard=interactive, progress=not interactive,
            stop=stop, foxglove_port=getattr(args, "foxglove", None),
        )

    from transport.zenoh_transport import PortsInUseError

    try:
        outcome = asyncio.run(main())
    except PortsInUseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print_result(outcome)
    export_after_run(out_dir, getattr(args, "mcap", None))
    return 130 if outcome.interrupted else 0
