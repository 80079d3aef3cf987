"""The wiring of a run, written once: every deployment builds its pieces here.

``run`` (:mod:`agents.runner`, one process), ``launch``'s children (:mod:`agents.process`)
and the several-hosts commands (:mod:`agents.hosts`) all take from this module:

* :func:`impairment_policy` -- the scenario's network (loss, delay, duplicates, reordering,
  per-link overrides, partitions and stalls, the radio's link-loss input and the senders'
  capacity) as the impairment layer's policy;
* :func:`secured` -- a transport with authenticated messages (:mod:`transport.auth`) when
  the run has a signer (every Zenoh run by default);
* :func:`agent_transport` -- one UAV's impaired view of a transport (clock-skewed when the
  fault schedule skews it), and :func:`make_agent` -- its agent;
* :func:`world_of` -- the world with its recorder (the results folder) and its join desk,
  and, for agents in other processes, the snapshot key and the world's liveliness token;
* :func:`~agents.solver_pool.solver_pool_for` -- the one executor policy (re-exported);
* :func:`stop_on_signals` -- SIGINT/SIGTERM set an :class:`asyncio.Event`;
* :class:`View` -- what shows a run while it flies (given by the caller: the command line
  passes ``swarm_async.view.ViewOptions``; this layer imports no view), :data:`NO_VIEW`;
* :func:`run_world` -- fly the world, shown by a view, until it ends or ``stop`` is set,
  then request its stop, wait for it (bounded) and close the view.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import signal
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any, Protocol

from agents.fault_injector import ScheduledFaultAgent, SkewedTransport, fault_windows
from agents.join import JoinDesk, world_token_key
from agents.recorder import Recorder
from agents.solver_pool import solver_pool_for
from agents.uav import UavAgent
from agents.world import World
from swarm_async.deployment import DEFAULT_STARTUP_TIMEOUT_S
from swarm_async.faults import FaultSchedule
from swarm_async.scenario import LinkConfig, Scenario
from swarm_async.scene import Scene
from swarm_async.snapshot import WorldSnapshot
from swarm_async.summary import RunSummary
from transport.auth import AuthenticatedTransport, Signer
from transport.base import Transport
from transport.impairments import (
    BernoulliLoss,
    GilbertElliottLoss,
    ImpairedTransport,
    ImpairmentPolicy,
    LinkImpairment,
)
from transport.keys import world_key
from transport.messages import TargetInfo

__all__ = [
    "AGENT_GRACE_S",
    "DEFAULT_STARTUP_TIMEOUT_S",
    "PAUSE_SIGNAL",
    "RESUME_SIGNAL",
    "STOP_GRACE_S",
    "ZENOH_SETTLE_S",
    "NO_VIEW",
    "ShownView",
    "View",
    "agent_transport",
    "impairment_policy",
    "link_impairment",
    "make_agent",
    "pause_on_signals",
    "secured",
    "run_world",
    "solver_pool_for",
    "stop_on_signals",
    "world_of",
]

#: after every agent is alive, a world on Zenoh waits this long before tick 0 (subscriptions
#: propagate), s; on the memory bus it starts at once
ZENOH_SETTLE_S = 0.5
#: after ``stop``: how long the world may take to end its tick and write its summary, s
STOP_GRACE_S = 10.0
#: after the world's bye: how long each agent of this process may take to end, s
AGENT_GRACE_S = 2.0
#: ``launch``'s dashboard 'p': the launcher holds the world process with this signal ...
PAUSE_SIGNAL = signal.SIGUSR1
#: ... and lets it go on with this one
RESUME_SIGNAL = signal.SIGUSR2


# --------------------------------------------------------------------------- network


def link_impairment(cfg: LinkConfig) -> LinkImpairment:
    """One link's impairment (``network.default`` or a ``[[network.links]]`` entry)."""
    loss: BernoulliLoss | GilbertElliottLoss | None = None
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
    """The scenario's network as the policy every UAV's impairment layer applies
    (seeded by ``run.seed``; partitions and stalls as time windows)."""
    net = scenario.network
    radio = net.radio
    capacity = None if radio is None or radio.capacity_bps is None else radio.capacity_bps * scenario.run.ts_s
    return ImpairmentPolicy(
        seed=scenario.run.seed,
        default=link_impairment(net.default),
        overrides={(o.sender, o.receiver): link_impairment(o) for o in net.links},
        windows=fault_windows(FaultSchedule.of(scenario)),  # partitions and stalls
        # [network.radio]: the link-loss input the world tells each UAV, and the senders'
        # transmit capacity in bytes per tick
        link_quality=radio is not None,
        capacity_bytes_per_tick=capacity,
        queue_messages=8 if radio is None else radio.queue_messages,
    )


def agent_transport(inner: Transport, policy: ImpairmentPolicy, uav: int,
                    schedule: FaultSchedule, run_id: str, **kwargs: Any) -> ImpairedTransport:
    """The impaired transport of UAV ``uav`` over ``inner``: skewed if the schedule skews
    its clock. ``kwargs`` go to :class:`~transport.impairments.ImpairedTransport` (e.g.
    ``close_inner=False`` over a session shared by several agents)."""
    if any(uav in f.uavs for f in schedule.of_kind("clock_skew")):
        return SkewedTransport(inner, policy, uav,
                               lambda k: schedule.clock_offset_ticks(uav, k), run_id, **kwargs)
    return ImpairedTransport(inner, policy, uav, **kwargs)


def secured(transport: Transport, signer: Signer | None, scenario: Scenario, *,
            close_inner: bool = True) -> Transport:
    """``transport`` with authenticated messages when ``signer`` is given (every payload
    sealed, every delivery checked before use: :mod:`transport.auth`; payloads above
    ``network.max_message_bytes`` dropped before their tag is computed), else itself.
    ``close_inner=False`` over a session shared by several agents."""
    if signer is None:
        return transport
    return AuthenticatedTransport(transport, signer,
                                  max_payload_bytes=scenario.network.max_message_bytes,
                                  close_inner=close_inner)


# --------------------------------------------------------------------------- agents


def make_agent(
    scenario: Scenario,
    uav: int,
    transport: Transport,
    run_id: str,
    executor: concurrent.futures.Executor | None,
    *,
    plays_faults: FaultSchedule | None = None,
    incarnation: int = 0,
    join_target: TargetInfo | None = None,
) -> UavAgent:
    """The agent of UAV ``uav`` on ``transport`` (its impaired view), solving on
    ``executor``. ``plays_faults``: in one process the agent plays its own scheduled kill
    and pause (:class:`~agents.fault_injector.ScheduledFaultAgent`); in a process of its
    own (None) the launcher (or its host's ``uav`` process) signals the process instead,
    and the agent drops the states of its pause that the stopped process finds queued
    when woken (``UavAgent(frozen=...)``), as the agent of one process never sees them."""
    if plays_faults is not None:
        return ScheduledFaultAgent(scenario, uav, transport, run_id, executor,
                                   schedule=plays_faults, incarnation=incarnation,
                                   join_target=join_target)
    schedule = FaultSchedule.of(scenario)
    paused = any(uav in f.uavs for f in schedule.of_kind("pause"))
    return UavAgent(scenario, uav, transport, run_id, executor,
                    incarnation=incarnation, join_target=join_target,
                    frozen=(lambda k: schedule.paused(uav, k)) if paused else None)


# --------------------------------------------------------------------------- world


@contextlib.asynccontextmanager
async def world_of(
    scenario: Scenario,
    transport: Transport,
    out_dir: Path,
    *,
    run_id: str,
    scenario_file: Path | None,
    transport_name: str,
    deployment: str,
    startup_timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S,
    served: bool = False,
    allow_missing: bool = True,
    authenticated: bool = False,
) -> AsyncIterator[World]:
    """The world of ``scenario`` on ``transport``, writing the results folder ``out_dir``,
    with its join desk answering (agents started, or restarted, through
    :func:`agents.hosts.start_uav_incarnation` join there). ``served``: its agents live in
    other processes, so the world also publishes its snapshots (the launcher's dashboard)
    and holds its liveliness token (how ``uav`` processes find the run). On exit the desk
    stops answering and the token goes. ``allow_missing`` False: the world ends with
    :class:`~agents.world.AgentsMissing` if a UAV has not come when the startup timeout
    passes. ``authenticated``: ``transport`` checks every message (:func:`secured`), so the
    world also counts an agent's liveliness token only once admitted: by a join
    (``served``) or as one of the run's first agents."""
    recorder = Recorder(out_dir, scenario, scenario_file)
    settle_s = 0.0 if transport_name == "memory" else ZENOH_SETTLE_S
    world = World(scenario, transport, run_id, recorder, transport_name=transport_name,
                  deployment=deployment, settle_s=settle_s, startup_timeout_s=startup_timeout_s,
                  allow_missing=allow_missing)
    if served:
        world.snapshot_key = world_key(run_id, "snapshot")
    if authenticated:
        world.admitted = set() if served else {(i, 0) for i in world.ids}
    desk = JoinDesk(world)
    await desk.start()
    token = await transport.declare_liveliness(world_token_key(run_id)) if served else None
    try:
        yield world
    finally:
        if token is not None:
            token.close()
        desk.close()


def stop_on_signals(stop: asyncio.Event | None = None) -> asyncio.Event:
    """``stop`` (a new event by default), set by SIGINT or SIGTERM on the running loop:
    the one way every command turns Ctrl-C into a clean end (where the loop cannot take
    signal handlers, e.g. off the main thread, the event is only set by its owner)."""
    stop = stop if stop is not None else asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(sig, stop.set)
    return stop


def pause_on_signals(world: World) -> None:
    """:data:`PAUSE_SIGNAL` holds ``world`` at its next tick, :data:`RESUME_SIGNAL` lets it
    go on (how ``launch``'s dashboard pauses the world process)."""
    loop = asyncio.get_running_loop()
    with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
        loop.add_signal_handler(PAUSE_SIGNAL, world.set_paused, True)
        loop.add_signal_handler(RESUME_SIGNAL, world.set_paused, False)


#: what a view reads: the world's latest snapshot (None before the first tick)
Snapshot = WorldSnapshot | None


class ShownView(Protocol):
    """A view being shown; closed once the run is over."""

    async def close(self) -> None: ...


class View(Protocol):
    """What shows a run while it flies. :meth:`show` is called inside the running loop
    with the snapshot source, the scene, ``stop`` (set it to end the run, e.g. on 'q') and
    ``on_pause`` (None when the run cannot be paused)."""

    def show(self, snapshot: Callable[[], Snapshot], scene: Scene, *, stop: asyncio.Event,
             on_pause: Callable[[bool], None] | None) -> ShownView: ...


class _NotShown:
    async def close(self) -> None:
        return None


class _NoView:
    """Shows nothing (tests, benches, batch runs)."""

    def show(self, snapshot: Callable[[], Snapshot], scene: Scene, *, stop: asyncio.Event,
             on_pause: Callable[[bool], None] | None) -> ShownView:
        return _NotShown()


#: the view of a run nobody watches
NO_VIEW: View = _NoView()


async def run_world(
    world: World, stop: asyncio.Event, view: View = NO_VIEW, *,
    grace_s: float = STOP_GRACE_S,
) -> RunSummary:
    """Fly ``world``, shown by ``view``, until it ends or ``stop`` is set; then request its stop
    (it ends the tick it serves and writes its summary), wait for it at most ``grace_s``
    (then cancel it) and close the view. Returns the summary (``complete`` false when
    stopped); an error of the world is raised."""
    task = asyncio.create_task(world.run(), name="world")
    shown = view.show(world.snapshot, world.scene, stop=stop, on_pause=world.set_paused)
    stopper = asyncio.create_task(stop.wait())
    try:
        await asyncio.wait({task, stopper}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        stopper.cancel()
        if not task.done():
            world.request_stop()
            try:
                await asyncio.wait_for(asyncio.shield(task), grace_s)
            except BaseException:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
        await shown.close()
    if task.cancelled():
        summary: RunSummary = world.final_summary
        return summary
    return task.result()
