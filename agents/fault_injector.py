"""Applying the scenario's ``[[faults]]`` (swarm_async.faults.FaultSchedule) to a run.

- Partition and stall are network faults: :func:`fault_windows` turns them into the
  impairment layer's time-windowed link overrides, so every receiver applies them by
  simulated tick, in every deployment (``run``, ``launch``'s children, alike).
- In ``run`` (one process) a :class:`ScheduledFaultAgent` plays kill and pause itself (it
  stops, or answers no tick), and :class:`Restarter` starts a new incarnation of a killed
  agent from the world's current state (the world's ``before_tick`` hook).
- Under ``launch`` :func:`inject_process_faults` watches the world's tick (its snapshots)
  and signals the child processes: SIGKILL, SIGSTOP / SIGCONT, and a restart callback that
  starts a new process.
- ``clock_skew``: :class:`SkewedTransport` stamps the UAV's predictions with its skewed
  clock (realtime runs); :func:`agents.wiring.agent_transport` picks it for a skewed UAV.

The world logs every fault as a ``fault`` event at its scheduled tick.
"""

from __future__ import annotations

import asyncio
import signal
import subprocess
from collections.abc import Callable, Mapping
from typing import Any

from agents.uav import UavAgent
from swarm_async.faults import FaultSchedule
from transport.base import Transport
from transport.impairments import ImpairedTransport, ImpairmentPolicy, LinkWindow
from transport.keys import prediction_key
from transport.messages import PredictionMsg, StateMsg, decode_frame, encode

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
    + 1) on a new impaired view of the UAV's inner transport; it waits (bounded) until the
    agent is subscribed and the world has seen it alive, so lockstep runs stay
    deterministic.

    Merge point: the rejoin protocol of the multi-host work (incarnation numbers in the
    messages, an ``agent_rejoined`` event) should replace the incarnation kept here.
    """

    def __init__(self, world: Any, make_agent: Callable[[int, int], UavAgent],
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
            agent = self.make_agent(uav, incarnation)
            self.agents[uav] = agent
            self.tasks.append(asyncio.create_task(agent.run(), name=f"uav-{uav}-restart"))
            loop = asyncio.get_running_loop()
            deadline = loop.time() + 5.0
            await asyncio.wait_for(agent.ready.wait(), 5.0)
            while not self.world.records[uav].alive and loop.time() < deadline:
                await asyncio.sleep(0.005)


# -- process faults under launch --------------------------------------------------------------


async def inject_process_faults(
    schedule: FaultSchedule,
    world_tick: Callable[[], int],
    procs: Mapping[str, subprocess.Popen],
    restart: Callable[[int], None],
    *,
    poll_s: float = 0.01,
    process_name: Callable[[int], str] = lambda uav: f"uav-{uav}",
) -> None:
    """Under ``launch``: when the world reaches a fault's tick (``world_tick()``: the next
    tick it serves, from its snapshots), SIGKILL / SIGSTOP / SIGCONT the UAV's process or
    ``restart(uav)`` it. Runs until cancelled; on the way out every process it stopped
    gets SIGCONT (a stopped process would outlive the run)."""
    todo = sorted(
        [(f.start_tick, f.kind, f.uavs[0]) for f in schedule.of_kind("kill", "restart", "pause")]
        + [(f.end_tick, "resume", f.uavs[0]) for f in schedule.of_kind("pause")
           if f.end_tick is not None],  # a pause always ends
        key=lambda item: item[0],
    )
    stopped: set[str] = set()
    try:
        while todo:
            now = world_tick()
            while todo and todo[0][0] <= now:
                _, kind, uav = todo.pop(0)
                name = process_name(uav)
                proc = procs.get(name)
                if kind == "restart":
                    restart(uav)
                    continue
                if proc is None or proc.poll() is not None:
                    continue
                if kind == "kill":
                    proc.kill()
                    stopped.discard(name)
                elif kind == "pause":
                    proc.send_signal(signal.SIGSTOP)
                    stopped.add(name)
                else:
                    proc.send_signal(signal.SIGCONT)
                    stopped.discard(name)
            await asyncio.sleep(poll_s)
        await asyncio.Event().wait()  # nothing left to do: wait to be cancelled
    finally:
        for name in stopped:
            proc = procs.get(name)
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGCONT)

