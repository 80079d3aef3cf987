"""Runs spread over hosts: ``swarm-async router | world | uav``, and the pieces ``launch`` uses.

Topology: one Zenoh **router** (``swarm-async router``, default ``tcp/0.0.0.0:7447``); the
world and every ``uav`` process open a Zenoh **client** session connected to it (multicast
scouting off, explicit endpoints). Clients talk only through the router, so every message
of a run passes it, and any outside client connected to the router (a recorder, a viewer)
receives all of them under ``swarm/<run_id>/**``.

* :func:`serve_router` -- a router session until stopped;
* :func:`serve_world` -- the world, clock and recorder, with a :class:`~agents.join.JoinDesk`
  and the world's liveliness token (how ``uav`` processes find the run);
* :func:`serve_uavs` -- several UAV agents in one process (one asyncio task each), over
  one shared client session, each through its own impairment layer; for ``swarm-async
  uav``, a UAV the schedule kills, pauses or restarts in a child process that this
  process signals when the world asks (:mod:`agents.uav_processes`);
* :func:`start_uav_incarnation` -- join (or rejoin) one UAV and start its agent task: the
  entry point for restarting an agent (fault injection builds on it).
"""

from __future__ import annotations

import argparse
import asyncio
import concurrent.futures
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from agents.collector import run_collector
from agents.fault_injector import ProcessFaultBarrier
from agents.join import JoinError, find_run, request_join, world_token_key
from agents.runner import RunOutcome, default_out_dir, finish_command, new_run_id
from agents.security import Role, SettingError, run_key_of, zenoh_config_of
from agents.solver_pool import solver_pool_for
from agents.uav import UavAgent
from agents.uav_processes import FaultedUavProcesses, process_faulted
from agents.world import AgentsMissing
from agents.wiring import (
    DEFAULT_STARTUP_TIMEOUT_S,
    NO_VIEW,
    View,
    agent_transport,
    impairment_policy,
    make_agent,
    pause_on_signals,
    run_world,
    secured,
    stop_on_signals,
    world_of,
)
from swarm_async.deployment import DEFAULT_ROUTER_LISTEN, parse_ids
from swarm_async.faults import FaultSchedule
from swarm_async.kernel import warm_up
from swarm_async.scenario import Scenario
from swarm_async.summary import RunSummary
from transport.auth import Signer
from transport.base import Transport
from transport.impairments import ImpairedTransport
from transport.keys import validate_run_id
from transport.receipt_hub import ReceiptHub

__all__ = [
    "DEFAULT_ROUTER_LISTEN",
    "UavIncarnation",
    "parse_ids",
    "serve_router",
    "serve_uavs",
    "serve_world",
    "start_uav_incarnation",
]

#: after the world's token vanished, how long (beyond clock.deadline_s) agents may still
#: take to reach its bye before the process gives up on the world, s
WORLD_GONE_GRACE_S = 5.0
EXIT_BAD_INPUT = 2


class WorldGone(RuntimeError):
    """The world's liveliness token vanished before it said bye."""


class RouterUnreachable(RuntimeError):
    """No router answered on the ``--connect`` endpoints in time."""


async def open_client(connect: Sequence[str], timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S,
                      *, zenoh_config: str | None = None) -> Transport:
    """A Zenoh client session connected to ``connect`` (the router's endpoints); waits up to
    ``timeout_s`` for a router to be there (retrying every 0.1 s), else RouterUnreachable.
    ``zenoh_config``: the Zenoh JSON5 configuration to start from (``--zenoh-config``)."""
    import zenoh

    from transport.zenoh_transport import ZenohTransport

    try:
        return await ZenohTransport.open(
            connect=list(connect), mode="client",
            extra_config={"connect/timeout_ms": max(1, int(timeout_s * 1000))},
            base_config=zenoh_config,
        )
    except zenoh.ZError as exc:
        raise RouterUnreachable(
            f"--connect {' '.join(connect)}: no Zenoh router reachable within {timeout_s:g} s "
            f"({exc})"
        ) from None


# --------------------------------------------------------------------------- router


async def serve_router(listen: Sequence[str], stop: asyncio.Event, *, quiet: bool = False,
                       zenoh_config: str | None = None) -> None:
    """A Zenoh router listening on ``listen`` until ``stop`` is set, configured from
    ``zenoh_config`` (JSON5) when given (its TLS, authentication, access control)."""
    from transport.zenoh_transport import ZenohTransport

    router = await ZenohTransport.open(listen=list(listen), mode="router",
                                       base_config=zenoh_config)
    try:
        if not quiet:
            print(f"router: listening on {', '.join(listen)} (Ctrl-C to stop)", flush=True)
        await stop.wait()
    finally:
        await router.close()


# --------------------------------------------------------------------------- world


async def serve_world(
    scenario: Scenario,
    transport: Transport,
    out_dir: Path,
    *,
    run_id: str | None = None,
    scenario_file: Path | None = None,
    startup_timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S,
    deployment: str = "multi-host",
    stop: asyncio.Event | None = None,
    view: View = NO_VIEW,
    on_run_id: Callable[[str], None] | None = None,
    transport_name: str = "zenoh",
    allow_missing: bool = True,
    signer: Signer | None = None,
    launcher_faults: bool = False,
) -> RunSummary:
    """Run the world of ``scenario`` on ``transport`` (a client of the router): answer
    joins, wait (at most ``startup_timeout_s``) for every UAV, fly, write ``out_dir``.
    Returns the summary (``complete`` false when stopped). ``transport_name``: what the
    summary calls the transport (``memory`` when a test serves the world on a memory bus).
    ``allow_missing`` False: :class:`~agents.world.AgentsMissing` when a UAV has not joined
    within ``startup_timeout_s``. ``signer``: authenticate every message with its run key
    (:mod:`transport.auth`); only agents holding it can join. ``launcher_faults``: the
    scenario's process faults are applied by other processes (``launch``'s launcher, or
    over several hosts the ``uav`` process of each faulted UAV's host), so each tick that
    has one is held until they confirm it
    (:class:`~agents.fault_injector.ProcessFaultBarrier`)."""
    run_id = run_id or new_run_id(scenario)
    if on_run_id is not None:
        on_run_id(run_id)
    link = secured(transport, signer, scenario, close_inner=False)
    try:
        with run_collector():  # the collector of a run (agents/collector.py)
            async with world_of(scenario, link, out_dir, run_id=run_id,
                                scenario_file=scenario_file, transport_name=transport_name,
                                deployment=deployment, startup_timeout_s=startup_timeout_s,
                                served=True, allow_missing=allow_missing,
                                authenticated=signer is not None) as world:
                pause_on_signals(world)  # launch's dashboard 'p'
                barrier = ProcessFaultBarrier(world) if launcher_faults and world.faults else None
                if barrier is not None:
                    await barrier.start()
                    world.before_tick = barrier
                try:
                    return await run_world(world, stop or asyncio.Event(), view)
                finally:
                    if barrier is not None:
                        barrier.close()
    finally:
        if link is not transport:
            await link.close()


# --------------------------------------------------------------------------- UAVs


@dataclass
class UavIncarnation:
    """One running incarnation of a UAV agent: stop it with :meth:`stop` (a kill: no bye,
    its liveliness token vanishes, the world logs ``agent_lost``)."""

    uav: int
    incarnation: int
    joined_tick: int
    agent: UavAgent
    transport: ImpairedTransport  # closes its authenticating layer, never the session
    task: asyncio.Task[None]

    async def stop(self) -> None:
        self.task.cancel()
        await asyncio.gather(self.task, return_exceptions=True)
        await self.transport.close()


async def start_uav_incarnation(
    scenario: Scenario,
    uav: int,
    session: Transport,
    run_id: str,
    *,
    executor: concurrent.futures.Executor | None = None,
    startup_timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S,
    signer: Signer | None = None,
    hub: ReceiptHub | None = None,
) -> UavIncarnation:
    """Join UAV ``uav`` to the run (the world's :class:`~agents.join.JoinDesk` must be
    listening on ``session``'s network) and start its agent as a task.

    The first call for a UAV gets incarnation 0; a call after that UAV's previous
    incarnation was stopped (or killed with its process) gets the next one and rejoins at
    the world's current tick. ``session`` is shared, never closed here (each incarnation
    has its own impairment layer over it, and its own authenticating layer with ``signer``).
    ``hub``: this process's shared receipt of the UAVs' messages (:mod:`transport.receipt_hub`).
    Raises :class:`~agents.join.JoinError`."""
    link = secured(session, signer, scenario, close_inner=False)
    try:
        welcome = await request_join(link, scenario, uav, run_id, timeout_s=startup_timeout_s)
    except BaseException:
        if link is not session:
            await link.close()
        raise
    impaired = agent_transport(link, impairment_policy(scenario), uav,
                               FaultSchedule.of(scenario), run_id,
                               close_inner=link is not session, hub=hub)
    agent = make_agent(scenario, uav, impaired, run_id, executor,
                       incarnation=welcome.incarnation, join_target=welcome.target)
    task = asyncio.create_task(agent.run(), name=f"uav-{uav}-{welcome.incarnation}")
    return UavIncarnation(uav, welcome.incarnation, welcome.tick, agent, impaired, task)


@dataclass(frozen=True)
class ChildProcesses:
    """How a ``uav`` host starts the child processes of its UAVs with process faults
    (:mod:`agents.uav_processes`): the router endpoints and the Zenoh configuration file."""

    connect: Sequence[str]
    zenoh_config_file: Path | None = None


class UavProcessFailed(RuntimeError):
    """A child process of a UAV with process faults left with an error."""


async def serve_uavs(
    scenario: Scenario,
    ids: Sequence[int],
    session: Transport,
    *,
    run_id: str | None = None,
    startup_timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S,
    stop: asyncio.Event | None = None,
    signer: Signer | None = None,
    children: ChildProcesses | None = None,
) -> str:
    """Agents for ``ids`` in this process until the world says bye (or ``stop``); returns
    the run id. Without ``run_id`` the one run of this scenario on the network is joined.
    ``signer``: authenticate every message with its run key (the world's).
    ``children``: a UAV of ``ids`` that the schedule kills, pauses or restarts runs in a
    child process of its own, signalled by this process when the world asks
    (:class:`~agents.uav_processes.FaultedUavProcesses`); None (``launch``'s children,
    whose launcher signals them): every UAV here.
    Raises :class:`~agents.join.JoinError` (no run, several, refused, unanswered),
    :class:`WorldGone` (the world's liveliness token vanished before its bye) or
    :class:`UavProcessFailed`."""
    unknown = [i for i in ids if i not in scenario.uav_ids]
    if unknown:
        raise JoinError(f"--ids: UAV(s) {unknown} not in scenario {scenario.run.name!r} "
                        f"(ids {scenario.uav_ids})")
    if run_id is None:
        run_id = await find_run(session, scenario, timeout_s=startup_timeout_s)
    faulted = process_faulted(scenario, ids) if children is not None else []
    processes = None
    if faulted:
        assert children is not None
        processes = FaultedUavProcesses(scenario, faulted, run_id, children.connect,
                                        signer=signer,
                                        zenoh_config_file=children.zenoh_config_file,
                                        startup_timeout_s=startup_timeout_s)
    ids = [i for i in ids if i not in faulted]
    executor = solver_pool_for(max(1, len(ids)))
    policy = impairment_policy(scenario)
    hub = None
    if len(ids) > 1 and ReceiptHub.serves(policy):
        # no link impaired: each message taken in (and checked) once for this process's agents
        hub = ReceiptHub(session, policy, checked=None if signer is None else (
            lambda t: secured(t, signer, scenario, close_inner=False)))
    running: list[UavIncarnation] = []
    stopper = asyncio.create_task((stop or asyncio.Event()).wait())
    gone = asyncio.Event()

    def on_world(key: str, alive: bool) -> None:
        if not alive:  # the world's token vanished: normally just after its bye
            gone.set()

    with run_collector():  # the collector of a run (agents/collector.py)
        watch = await session.subscribe_liveliness(world_token_key(run_id), on_world)
        gone_task = asyncio.create_task(gone.wait())
        try:
            if processes is not None:
                await processes.start(session)
            joins = [start_uav_incarnation(scenario, i, session, run_id, executor=executor,
                                           startup_timeout_s=startup_timeout_s, signer=signer,
                                           hub=hub)
                     for i in ids]
            results = await asyncio.gather(*joins, return_exceptions=True)
            running += [r for r in results if isinstance(r, UavIncarnation)]
            for r in results:
                if isinstance(r, BaseException):
                    raise r  # every join of this process must succeed
            tasks = {r.task for r in running}
            grace = scenario.clock.deadline_s + WORLD_GONE_GRACE_S
            loop = asyncio.get_running_loop()
            gone_at: float | None = None
            while not stopper.done():  # until the world's bye has ended every agent
                for t in tasks:
                    if t.done() and not t.cancelled() and t.exception() is not None:
                        raise t.exception()  # type: ignore[misc]
                pending = {t for t in tasks if not t.done()}
                if not pending:
                    if processes is None or processes.done():
                        break
                    # the children leave at the bye too (or by their own grace when the world
                    # went without one); a child left stopped or a restart never due: bounded
                    if gone.is_set():
                        gone_at = loop.time() if gone_at is None else gone_at
                        if loop.time() - gone_at > grace:
                            break
                    await asyncio.wait({stopper}, timeout=0.1)
                    continue
                if gone.is_set():
                    # an agent busy with its tick takes the bye afterwards; a world that died
                    # (killed, host down) never sends one: do not wait forever
                    await asyncio.wait(pending | {stopper}, timeout=grace,
                                       return_when=asyncio.FIRST_COMPLETED)
                    if all(t.done() for t in tasks) or stopper.done():
                        continue
                    if not any(t.done() for t in pending):
                        raise WorldGone(f"the world of run {run_id!r} went away without saying bye")
                    continue
                await asyncio.wait(pending | {stopper, gone_task},
                                   return_when=asyncio.FIRST_COMPLETED)
            failed = processes.failures() if processes is not None else []
            if failed:
                raise UavProcessFailed(f"UAV process(es) {', '.join(failed)} of this host left "
                                       f"with an error (their output is above)")
            return run_id
        finally:
            watch.close()
            gone_task.cancel()
            stopper.cancel()
            for r in running:
                await r.stop()
            if hub is not None:
                await hub.close()  # its checking layers, never the shared session
            if processes is not None:
                await processes.close()
            executor.shutdown(wait=True, cancel_futures=True)


# --------------------------------------------------------------------------- commands


def router_command(args: argparse.Namespace) -> int:
    listen = args.listen or [DEFAULT_ROUTER_LISTEN]
    problem = _bad_endpoints("--listen", listen)
    if problem:
        print(problem, file=sys.stderr)
        return EXIT_BAD_INPUT

    try:
        config = zenoh_config_of(args)
    except SettingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT

    async def main() -> None:
        await serve_router(listen, stop_on_signals(), zenoh_config=config)

    try:
        asyncio.run(main())
    except Exception as exc:  # zenoh.ZError: a listen endpoint that cannot be bound
        print(f"error: --listen {' '.join(listen)}: {exc}", file=sys.stderr)
        return 1
    return 0


def _bad_endpoints(option: str, endpoints: Sequence[str]) -> str | None:
    from transport.zenoh_transport import _check_endpoints

    try:
        _check_endpoints(option, endpoints)
    except ValueError as exc:
        return f"error: {exc}"
    return None


@dataclass(frozen=True)
class HostSettings:
    """What a ``world`` or ``uav`` command takes from its options before it connects."""

    zenoh_config: str | None  # the text of --zenoh-config, or None
    signer: Signer | None  # under the run key; None with --no-auth


def _host_settings(args: argparse.Namespace, role: Role) -> HostSettings | str:
    """The checked ``--connect``, ``--run-id`` (uav), ``--zenoh-config`` and run key of a
    ``world`` or ``uav`` command, or the error line naming the option (exit 2)."""
    problem = _bad_endpoints("--connect", args.connect)
    if problem:
        return problem
    run_id = getattr(args, "run_id", None) if role == "uav" else None
    if run_id is not None:
        try:
            validate_run_id(run_id)
        except ValueError as exc:
            return f"error: --run-id: {exc}"
    try:
        config = zenoh_config_of(args)
        key = run_key_of(args, role)
    except SettingError as exc:
        return f"error: {exc}"
    return HostSettings(config, Signer(key) if key is not None else None)


def world_command(scenario: Scenario, args: argparse.Namespace, view: View = NO_VIEW) -> int:
    """``swarm-async world`` (its parsed options ``args``), shown by ``view``."""
    settings = _host_settings(args, "world")
    if isinstance(settings, str):
        print(settings, file=sys.stderr)
        return EXIT_BAD_INPUT
    out_dir = args.out or default_out_dir(scenario)
    warm_up()  # compiled before the first tick, so no lockstep deadline runs out on a compile

    async def main() -> RunSummary:
        stop = stop_on_signals()
        session = await open_client(args.connect, args.startup_timeout,
                                    zenoh_config=settings.zenoh_config)
        async with session:
            return await serve_world(
                scenario, session, out_dir, scenario_file=args.scenario,
                startup_timeout_s=args.startup_timeout, stop=stop, view=view,
                allow_missing=args.allow_missing,
                on_run_id=lambda r: print(f"run id: {r}", flush=True),
                signer=settings.signer,
                launcher_faults=True,  # the uav processes of the hosts signal their UAVs
            )

    try:
        summary = asyncio.run(main())
    except (RouterUnreachable, AgentsMissing) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return finish_command(RunOutcome(summary, out_dir, not summary.complete), args)


def uav_command(scenario: Scenario, args: argparse.Namespace) -> int:
    settings = _host_settings(args, "uav")
    if isinstance(settings, str):
        print(settings, file=sys.stderr)
        return EXIT_BAD_INPUT
    warm_up()  # compiled before joining, so the first ticks do not miss their deadline on it

    async def main() -> str:
        stop = stop_on_signals()
        session = await open_client(args.connect, args.startup_timeout,
                                    zenoh_config=settings.zenoh_config)
        async with session:
            return await serve_uavs(scenario, args.ids, session, run_id=args.run_id,
                                    startup_timeout_s=args.startup_timeout, stop=stop,
                                    signer=settings.signer,
                                    children=ChildProcesses(
                                        args.connect, getattr(args, "zenoh_config", None)))

    try:
        run_id = asyncio.run(main())
    except JoinError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (RouterUnreachable, WorldGone, UavProcessFailed) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"uav {','.join(map(str, args.ids))}: run {run_id} over", flush=True)
    return 0
