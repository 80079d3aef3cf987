"""Applying the scenario's ``[[faults]]`` (swarm_async.faults.FaultSchedule) to a run.

- Partition and stall are network faults: :func:`fault_windows` turns them into the
  impairment layer's time-windowed link overrides, so every receiver applies them by
  simulated tick, in every deployment (``run``, ``launch``'s children, alike).
- In ``run`` (one process) a :class:`ScheduledFaultAgent` plays kill and pause itself (it
  stops, or answers no tick), and :class:`Restarter` starts a new incarnation of a killed
  agent from the world's current state (the world's ``before_tick`` hook).
- Under ``launch`` the launcher's :class:`ProcessFaultInjector` signals the child
  processes (SIGKILL, SIGSTOP / SIGCONT, and a restart callback that starts a new process)
  when the world asks: the world's :class:`ProcessFaultBarrier` holds before serving a tick
  with a process fault until the launcher confirms it applied it (authenticated messages
  on the run's keys, bounded wait), so a fault lands at its tick however loaded the machine.
- Over several hosts each ``uav`` process whose UAVs have process faults runs those UAVs
  as child processes and is their injector (:mod:`agents.host_faults`): several injectors,
  each confirming for its own UAVs on a key of its own; the world holds a tick until every
  UAV with a fault at it is confirmed.
- ``clock_skew``: :class:`SkewedTransport` stamps the UAV's predictions with its skewed
  clock (realtime runs); :func:`agents.wiring.agent_transport` picks it for a skewed UAV.

The world logs every fault as a ``fault`` event at its scheduled tick.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import signal
import subprocess
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from agents.uav import UavAgent
from swarm_async.faults import FaultSchedule
from transport.base import Delivery, Subscription, Transport
from transport.impairments import ImpairedTransport, ImpairmentPolicy, LinkWindow
from transport.keys import prediction_key, run_prefix, world_key
from transport.messages import (
    Envelope,
    MessageRejected,
    PredictionMsg,
    StateMsg,
    TargetInfo,
    decode,
    decode_frame,
    encode,
)

# -- network faults -------------------------------------------------------------------------


def fault_windows(schedule: FaultSchedule) -> tuple[LinkWindow, ...]:
    """Partitions as ``cut`` windows and stalls as ``hold`` windows of the impairment layer."""
    out = []
    for f in schedule.of_kind("partition", "stall"):
        assert f.end_tick is not None
        action = "cut" if f.kind == "partition" else "hold"
        out.append(LinkWindow(f.start_tick, f.end_tick, schedule.cut_links(f), action))
    return tuple(out)


class SkewedTransport(ImpairedTransport):
    """An ImpairedTransport whose UAV's clock is off by ``offset_ticks(tick)`` ticks: its
    published predictions carry the skewed tick (the time base neighbours align them by)."""

    def __init__(self, inner: Transport, policy: ImpairmentPolicy, receiver: int,
                 offset_ticks: Callable[[int], int], run_id: str, **kwargs: Any) -> None:
        super().__init__(inner, policy, receiver, **kwargs)
        self._offset_ticks = offset_ticks
        self._own_prediction = prediction_key(run_id, receiver)

    async def publish(self, key: str, payload: bytes, *, sent_tick: int | None = None) -> None:
        if key == self._own_prediction and sent_tick is not None:
            offset = self._offset_ticks(sent_tick)
            if offset:
                msg = decode_frame(payload, key)  # its own prediction, a frame
                payload = encode(msg.model_copy(update={"tick": max(0, msg.tick + offset)}))
        await super().publish(key, payload, sent_tick=sent_tick)


# -- process faults in one process ------------------------------------------------------------


class ScheduledFaultAgent(UavAgent):
    """A UavAgent that plays its own scheduled kill (it leaves: its liveliness goes) and
    pause (frozen: it answers no tick and advances no clock, so messages for it wait; on
    waking it takes the newest state). ``incarnation``: 0, +1 per restart (the world takes
    a newer incarnation's liveliness token as its rejoin)."""

    def __init__(self, *args: Any, schedule: FaultSchedule, incarnation: int = 0,
                 **kwargs: Any) -> None:
        super().__init__(*args, incarnation=incarnation, **kwargs)
        self.schedule = schedule
        self.killed_at: int | None = None
        self.paused_ticks = 0

    async def run(self) -> None:
        try:
            await super().run()
        except _Killed:
            return

    async def handle_tick(self, msg: StateMsg) -> None:
        if self.schedule.killed(self.uav, msg.tick):
            self.killed_at = msg.tick
            raise _Killed
        if self.schedule.paused(self.uav, msg.tick):
            self.paused_ticks += 1
            return
        await super().handle_tick(msg)


class _Killed(Exception):
    """Raised inside an agent's loop at its scheduled kill (ends its run)."""


class Restarter:
    """The world's ``before_tick`` hook in ``run``: at a scheduled restart, a new
    :class:`ScheduledFaultAgent` for that UAV (fresh controller, no stored plan, incarnation
    + 1, the freshest virtual target as a welcome would give it) on a new impaired view of
    the UAV's inner transport; it waits (bounded) until the agent is subscribed and the
    world has seen it alive, so lockstep runs stay deterministic.

    Merge point: the rejoin protocol of the multi-host work (incarnation numbers in the
    messages, an ``agent_rejoined`` event) should replace the incarnation kept here.
    """

    def __init__(self, world: Any, make_agent: Callable[[int, int, TargetInfo | None], UavAgent],
                 tasks: list[asyncio.Task], agents: dict[int, UavAgent]) -> None:
        self.world = world
        self.make_agent = make_agent
        self.tasks = tasks
        self.agents = agents
        self.restarts: dict[int, list[int]] = {
            f.start_tick: [] for f in world.faults.of_kind("restart")}
        for f in world.faults.of_kind("restart"):
            self.restarts[f.start_tick].append(f.uavs[0])

    async def __call__(self, tick: int) -> None:
        for uav in self.restarts.get(tick, []):
            incarnation = self.world.faults.incarnation(uav, tick)
            self.world.admit(uav, incarnation)
            # the virtual target a welcome would carry (agents.join): as under launch
            agent = self.make_agent(uav, incarnation, self.world.freshest_target())
            self.agents[uav] = agent
            self.tasks.append(asyncio.create_task(agent.run(), name=f"uav-{uav}-restart"))
            loop = asyncio.get_running_loop()
            deadline = loop.time() + 5.0
            await asyncio.wait_for(agent.ready.wait(), 5.0)
            while not self.world.records[uav].alive and loop.time() < deadline:
                await asyncio.sleep(0.005)


# -- process faults under launch --------------------------------------------------------------

#: how long the world holds a tick for the launcher's confirmation that it applied the
#: tick's process faults (a loaded machine takes milliseconds; a dead launcher never answers), s
FAULT_CONFIRM_TIMEOUT_S = 10.0
#: how often the world repeats its request while it holds (at most 5 within the timeout:
#: under the authenticating layer's per-tick rate), s
FAULT_REQUEST_RETRY_S = 2.0
#: after a kill confirmed, how long the world waits for the UAV's liveliness token to go, s
KILL_SEEN_TIMEOUT_S = 5.0
#: how long the launcher waits for a signalled process to be reaped (SIGKILL) or stopped
#: (SIGSTOP) before it confirms anyway, s
SIGNAL_LANDED_TIMEOUT_S = 2.0


class FaultDueMsg(Envelope):
    """World -> launcher: the world holds before serving ``tick``, whose process faults
    (and every earlier one) are to be applied now."""

    kind: Literal["fault_due"] = "fault_due"
    tick: int = Field(ge=0)


#: the most UAVs one confirmation names (~7 bytes each: under the wire's 64 kB default)
MAX_CONFIRMED_UAVS = 4096


class FaultAppliedMsg(Envelope):
    """Injector -> world: every process fault of ``uavs`` up to ``tick`` is applied (the
    signal landed: a killed process is reaped, a paused one stopped, a restarted one
    started). ``uavs``: the UAVs whose faults this injector applies (``launch``: all)."""

    kind: Literal["fault_applied"] = "fault_applied"
    tick: int = Field(ge=0)
    uavs: list[int] = Field(max_length=MAX_CONFIRMED_UAVS)


def fault_due_key(run_id: str) -> str:
    """``swarm/<run_id>/world/fault_due``."""
    return world_key(run_id, "fault_due")


_INJECTOR_RE = re.compile(r"[A-Za-z0-9_-]+")
#: the injector name of ``launch``'s launcher (the last chunk of its confirmation key)
LAUNCHER_INJECTOR = "launcher"


def fault_applied_key(run_id: str, injector: str = LAUNCHER_INJECTOR) -> str:
    """``swarm/<run_id>/launcher/fault_applied/<injector>`` (sender 0, as a world key): one
    concrete key per injector, so each has its own freshness sequence; ``*`` for the
    world's subscription to all of them."""
    if injector != "*" and not _INJECTOR_RE.fullmatch(injector):
        raise ValueError(f"invalid injector name {injector!r}: must be a non-empty string of "
                         f"letters, digits, '_' or '-'")
    return f"{run_prefix(run_id)}/launcher/fault_applied/{injector}"


#: one action on a UAV's process: kill, pause (SIGSTOP), resume (SIGCONT) or restart
ProcessAction = tuple[str, int]


def process_fault_actions(schedule: FaultSchedule) -> dict[int, list[ProcessAction]]:
    """``tick -> [(action, uav), ...]``: what ``launch`` does to the UAV processes before
    serving each tick (a pause's SIGCONT at its end tick), in schedule order."""
    actions: dict[int, list[ProcessAction]] = {}
    for f in schedule.of_kind("kill", "restart", "pause"):
        actions.setdefault(f.start_tick, []).append((f.kind, f.uavs[0]))
    for f in schedule.of_kind("pause"):
        assert f.end_tick is not None  # a pause always ends
        actions.setdefault(f.end_tick, []).append(("resume", f.uavs[0]))
    return dict(sorted(actions.items()))


class ProcessFaultBarrier:
    """The world's ``before_tick`` hook where other processes apply the process faults
    (``launch``'s launcher, or the ``uav`` processes of several hosts): before serving a
    tick with a process fault it asks (:class:`FaultDueMsg`) and holds until every UAV
    with a fault at that tick is confirmed (:class:`FaultAppliedMsg` naming it, from any
    injector), so the signal lands at its scheduled tick however loaded the machine; after
    a kill it also waits until the UAV's liveliness token has gone. Both waits are bounded
    (:data:`FAULT_CONFIRM_TIMEOUT_S`, :data:`KILL_SEEN_TIMEOUT_S`): past them the world logs
    a ``fault_unconfirmed`` event naming each fault not confirmed and serves the tick."""

    def __init__(self, world: Any, *, confirm_timeout_s: float = FAULT_CONFIRM_TIMEOUT_S,
                 kill_seen_timeout_s: float = KILL_SEEN_TIMEOUT_S) -> None:
        self.world = world
        self.actions = process_fault_actions(world.faults)
        self.confirm_timeout_s = confirm_timeout_s
        self.kill_seen_timeout_s = kill_seen_timeout_s
        self.confirmed: dict[int, int] = {}  # per UAV: the newest tick confirmed for it
        self._confirmed = asyncio.Event()
        self._sub: Subscription | None = None

    async def start(self) -> None:
        self._sub = await self.world.transport.subscribe(
            fault_applied_key(self.world.run_id, "*"), self._on_applied)

    def close(self) -> None:
        if self._sub is not None:
            self._sub.close()
            self._sub = None

    def _on_applied(self, delivery: Delivery) -> None:
        w = self.world
        try:
            msg = decode(FaultAppliedMsg, delivery.payload, key=delivery.key, run_id=w.run_id,
                         max_bytes=w.sc.network.max_message_bytes)
        except MessageRejected as exc:
            w.telemetry.message_rejected(w.tick, exc.reason, delivery.key)
            return
        changed = False
        for uav in msg.uavs:
            if msg.tick > self.confirmed.get(uav, -1):
                self.confirmed[uav] = msg.tick
                changed = True
        if changed:
            self._confirmed.set()

    def _unconfirmed(self, tick: int, actions: list[ProcessAction]) -> list[ProcessAction]:
        return [(kind, uav) for kind, uav in actions if self.confirmed.get(uav, -1) < tick]

    async def __call__(self, tick: int) -> None:
        actions = self.actions.get(tick)
        if not actions:
            return
        w = self.world
        request = encode(FaultDueMsg(run_id=w.run_id, tick=tick))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.confirm_timeout_s
        next_request = loop.time()
        while self._unconfirmed(tick, actions) and not w.stop_requested:
            now = loop.time()
            if now >= deadline:
                for kind, uav in self._unconfirmed(tick, actions):
                    w.telemetry.event(
                        "fault_unconfirmed", tick, kind=kind, uav=uav,
                        reason=f"not confirmed within {self.confirm_timeout_s:g} s (by launch's "
                               f"launcher, or the uav process of the UAV's host)")
                return
            if now >= next_request:
                await w.transport.publish(fault_due_key(w.run_id), request, sent_tick=tick)
                next_request = now + FAULT_REQUEST_RETRY_S
            self._confirmed.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._confirmed.wait(),
                                       min(0.1, deadline - now, max(0.0, next_request - now)))
        for kind, uav in actions:
            if kind == "kill":
                await self._await_lost(tick, uav)

    async def _await_lost(self, tick: int, uav: int) -> None:
        """Until the killed ``uav``'s liveliness token has gone (bounded), so the tick's
        row already shows it dead, as in one process."""
        w = self.world
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.kill_seen_timeout_s
        while w.records[uav].alive and not w.stop_requested:
            if loop.time() >= deadline:
                w.telemetry.event(
                    "fault_unconfirmed", tick, kind="kill", uav=uav,
                    reason=f"its agent still alive {self.kill_seen_timeout_s:g} s after the kill")
                return
            await asyncio.sleep(0.005)


def _process_stopped(pid: int) -> bool | None:
    """Whether process ``pid`` is stopped (Linux ``/proc``; None where it cannot be told)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[-1].split()[0] in ("T", "t")


class ProcessFaultInjector:
    """The side of :class:`ProcessFaultBarrier` that holds the UAV processes (``launch``'s
    launcher; over several hosts, each ``uav`` process for its own UAVs): on each
    :class:`FaultDueMsg` (on its session, subscribed by :meth:`start` before the world
    starts) it applies every process fault of ``uavs`` due up to that tick -- SIGKILL (then
    waits until the process is reaped), SIGSTOP (until it is stopped), SIGCONT, or
    ``restart(uav)`` (a new process) -- and answers :class:`FaultAppliedMsg` naming
    ``uavs`` on its own key (``name``). ``uavs`` None: every UAV with a process fault.
    :meth:`run` works until cancelled; on the way out every process it stopped gets
    SIGCONT (a stopped process would outlive the run). Requests that fail their checks are
    counted in ``rejected`` and dropped."""

    def __init__(self, schedule: FaultSchedule, run_id: str,
                 procs: Mapping[str, subprocess.Popen], restart: Callable[[int], None], *,
                 max_bytes: int, process_name: Callable[[int], str] = lambda uav: f"uav-{uav}",
                 landed_timeout_s: float = SIGNAL_LANDED_TIMEOUT_S,
                 uavs: Collection[int] | None = None, name: str = LAUNCHER_INJECTOR) -> None:
        actions = [(tick, action) for tick, todo in process_fault_actions(schedule).items()
                   for action in todo]
        self.uavs = sorted({uav for _, (_, uav) in actions} if uavs is None else set(uavs))
        self.todo = [(tick, action) for tick, action in actions if action[1] in self.uavs]
        self.key = fault_applied_key(run_id, name)
        self.run_id = run_id
        self.procs = procs
        self.restart = restart
        self.max_bytes = max_bytes
        self.process_name = process_name
        self.landed_timeout_s = landed_timeout_s
        self.rejected = 0
        self._stopped: set[str] = set()
        self._due: asyncio.Queue[int] = asyncio.Queue()
        self._transport: Transport | None = None
        self._sub: Subscription | None = None

    async def start(self, transport: Transport) -> None:
        self._transport = transport
        self._sub = await transport.subscribe(fault_due_key(self.run_id), self._on_due)

    def _on_due(self, delivery: Delivery) -> None:
        try:
            msg = decode(FaultDueMsg, delivery.payload, key=delivery.key, run_id=self.run_id,
                         max_bytes=self.max_bytes)
        except MessageRejected:
            self.rejected += 1
            return
        self._due.put_nowait(msg.tick)

    async def run(self) -> None:
        assert self._transport is not None, "start() first"
        try:
            while True:
                tick = await self._due.get()
                while self.todo and self.todo[0][0] <= tick:
                    _, (kind, uav) = self.todo.pop(0)
                    await self._apply(kind, uav)
                await self._transport.publish(
                    self.key, encode(FaultAppliedMsg(run_id=self.run_id, tick=tick,
                                                     uavs=self.uavs)), sent_tick=tick)
        finally:
            if self._sub is not None:
                self._sub.close()
            for name in self._stopped:
                proc = self.procs.get(name)
                if proc is not None and proc.poll() is None:
                    proc.send_signal(signal.SIGCONT)

    async def _apply(self, kind: str, uav: int) -> None:
        if kind == "restart":
            self.restart(uav)
            return
        name = self.process_name(uav)
        proc = self.procs.get(name)
        if proc is None or proc.poll() is not None:
            return
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.landed_timeout_s
        if kind == "kill":
            proc.kill()
            self._stopped.discard(name)
            while proc.poll() is None and loop.time() < deadline:
                await asyncio.sleep(0.002)
        elif kind == "pause":
            proc.send_signal(signal.SIGSTOP)
            self._stopped.add(name)
            while _process_stopped(proc.pid) is False and loop.time() < deadline:
                await asyncio.sleep(0.002)
        else:
            proc.send_signal(signal.SIGCONT)
            self._stopped.discard(name)
