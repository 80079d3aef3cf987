"""The world: true states, the clock, applying controls, integrating, recording.

Clock modes: ``lockstep`` advances when every live agent has answered the tick or a
wall-clock deadline passed (deterministic with the in-memory transport); ``realtime``
paces ticks at Ts / speed and applies a late agent's stored plan.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np

from agents.join import parse_agent_role
from agents.recorder import Recorder
from swarm_async.faults import FaultSchedule
from swarm_async.build import (
    advance_true_state,
    detection_range,
    initial_states,
    nominal_path,
    world_rng,
)
from swarm_async.metrics import (
    FORMATION_SUMMARY_KEYS,
    formation_metrics,
    obstacle_clearance,
    resettle_after_obstacles,
)
from swarm_async.obstacles import ObstacleGeometryError, apply_detours
from swarm_async.scenario import Scenario
from swarm_async.scene import min_clearance, min_separation, scene_of, shape_errors
from transport.base import Delivery, Transport
from transport.keys import run_prefix, world_key, world_state_key
from transport.messages import (
    ByeMsg,
    ControlMsg,
    MessageRejected,
    ObstacleInfo,
    StateMsg,
    TrafficCounters,
    TrafficInfo,
    decode,
    encode,
)


@dataclass
class UavRecord:
    """What the world keeps per UAV."""

    solves: int = 0
    fired: Counter = field(default_factory=Counter)
    last: ControlMsg | None = None
    plan_tick: int = -1
    plan: np.ndarray | None = None
    alive: bool = False
    ever_alive: bool = False
    tracker_claim: bool = False
    missed: int = 0
    solve_ms: list[float] = field(default_factory=list)
    safety_fallbacks: int = 0  # ticks on which it flew an escape or a violating plan
    alive_incarnation: int | None = None  # whose liveliness token makes it alive


#: shape error (m) under which the formation counts as re-formed after an obstacle
RESETTLE_SHAPE_ERROR_M = 30.0


class World:
    """Runs the simulation for one scenario over ``transport`` and writes ``recorder``."""

    def __init__(
        self,
        scenario: Scenario,
        transport: Transport,
        run_id: str,
        recorder: Recorder,
        *,
        transport_name: str,
        deployment: str,
        startup_timeout_s: float = 30.0,
        settle_s: float = 0.0,
    ) -> None:
        self.sc = scenario
        self.transport = transport
        self.run_id = run_id
        self.recorder = recorder
        self.transport_name = transport_name
        self.deployment = deployment
        self.startup_timeout_s = startup_timeout_s
        self.settle_s = settle_s
        self.ids = scenario.uav_ids
        self.neighbours = {i: set(scenario.neighbours(i)) for i in self.ids}
        self.records = {i: UavRecord() for i in self.ids}
        self.states = initial_states(scenario)
        self.rng = world_rng(scenario)
        self.obstacles = scenario.obstacles.items
        path = nominal_path(scenario)
        try:
            self.path, _ = apply_detours(path, self.obstacles)
        except ObstacleGeometryError:
            self.path = path
        self.recorder.write_path(path.sample(5.0))
        self._controls: dict[int, ControlMsg] = {}
        self._answered = asyncio.Event()
        self._alive_changed = asyncio.Event()
        self.tick = 0
        self.rejected = 0
        self.stop_requested = False
        self.ending = False  # set once the run is over and bye goes out
        self.started_wall = time.monotonic()
        self.history_pos: dict[int, list[np.ndarray]] = {i: [] for i in self.ids}
        self.history_psi: list[float] = []  # reference heading at the virtual target, rad
        self.history_target_s: list[float] = []  # tracker's virtual target arc length, m
        self.tracker_per_tick: list[list[int]] = []
        self.snapshot: dict[str, Any] = {}
        self.snapshot_key: str | None = None  # launch: also publish the snapshot here
        self.scene = scene_of(scenario)  # edges and obstacles of the snapshot's figures
        self._min_sep: float | None = None  # smallest separation seen in a snapshot, m
        self._min_clear: float | None = None  # smallest obstacle clearance seen, m
        self.paused = False  # the dashboard's 'p': hold before the next tick
        self._resumed = asyncio.Event()
        self.faults = FaultSchedule.of(scenario)
        # fault injection: awaited before tick k is served (e.g. to restart an agent)
        self.before_tick: Callable[[int], Awaitable[None]] | None = None
        # agent incarnations: 0 at the first start; agents.join.JoinDesk counts up at rejoins
        self.incarnation: dict[int, int] = dict.fromkeys(self.ids, 0)
        self.join_refused = 0  # join requests refused (agents.join.JoinDesk)
        self._state_payloads: dict[int, bytes] = {}  # this tick's state messages, per UAV
        self._serving_tick: int | None = None  # tick whose answers are awaited

    # -- receive -----------------------------------------------------------------------

    def _on_control(self, delivery: Delivery) -> None:
        try:
            msg = decode(
                ControlMsg, delivery.payload, key=delivery.key, run_id=self.run_id,
                max_bytes=self.sc.network.max_message_bytes, horizon=self.sc.mpc.horizon,
            )
        except MessageRejected as exc:
            self.rejected += 1
            self.recorder.event(
                {"t": self.tick * self.sc.run.ts_s, "tick": self.tick, "type": "rejected",
                 "uav": 0, "reason": exc.reason, "key": delivery.key}
            )
            return
        if msg.sender not in self.records or msg.tick != self.tick:
            return  # late answer for an earlier tick: its tick was already applied
        if msg.incarnation != self.incarnation[msg.sender]:
            return  # an agent superseded by a newer incarnation (or not yet admitted)
        self._controls[msg.sender] = msg
        if self._all_answered():
            self._answered.set()

    def _all_answered(self) -> bool:
        """Every live agent has sent its control for the current tick (one the fault
        schedule has down, killed or paused, is not waited for)."""
        return all(
            i in self._controls or not self.records[i].alive or self.faults.down(i, self.tick)
            for i in self.ids
        )

    def _on_liveliness(self, key: str, alive: bool) -> None:
        parsed = parse_agent_role(key.rsplit("/", 1)[-1])
        if parsed is None or parsed[0] not in self.records:
            return
        uav, incarnation = parsed
        if self.ending and not alive:
            return  # agents leave once told bye: that is the end of the run, not a loss
        rec = self.records[uav]
        if alive:
            if incarnation < self.incarnation[uav]:
                return  # a superseded incarnation (e.g. a paused process waking up)
            self.incarnation[uav] = incarnation
            if rec.alive and rec.alive_incarnation == incarnation:
                return
        elif not rec.alive or rec.alive_incarnation != incarnation:
            return  # the token of an older incarnation vanishing
        rec.alive = alive
        rec.alive_incarnation = incarnation if alive else None
        t = self.tick * self.sc.run.ts_s
        if alive:
            rejoin = rec.ever_alive
            rec.ever_alive = True
            if rejoin:
                self.recorder.event({"t": t, "tick": self.tick, "type": "agent_rejoined",
                                     "uav": uav, "incarnation": incarnation})
            else:
                self.recorder.event({"t": t, "tick": self.tick, "type": "agent_joined", "uav": uav})
            self._resend_state(uav)
        else:
            self.recorder.event({"t": t, "tick": self.tick, "type": "agent_lost", "uav": uav})
            if self._all_answered():
                self._answered.set()
        self._alive_changed.set()

    # -- run ---------------------------------------------------------------------------

    async def run(self) -> dict[str, Any]:
        """Simulate every tick (or until :meth:`request_stop`); returns the summary."""
        sc = self.sc
        subs = [
            await self.transport.subscribe(f"{run_prefix(self.run_id)}/uav/*/control", self._on_control),
            await self.transport.subscribe_liveliness(
                f"{run_prefix(self.run_id)}/alive/*", self._on_liveliness
            ),
        ]
        self.recorder.event(
            {"t": 0.0, "tick": 0, "type": "run_start", "scenario": sc.run.name,
             "seed": sc.run.seed, "transport": self.transport_name, "clock": sc.clock.mode,
             "deployment": self.deployment, "uavs": self.ids}
        )
        reason = "finished"
        try:
            await self._wait_for_agents()
            loop = asyncio.get_running_loop()
            t0 = loop.time()
            for k in range(sc.run.ticks):
                if self.stop_requested:
                    break
                if self.paused:
                    t0 += await self._hold_while_paused()
                self.tick = k
                if self.faults:
                    self._log_faults(k)
                    if self.before_tick is not None:
                        await self.before_tick(k)
                    await self._await_restarted(k)
                if not await self._serve_tick(k, t0):
                    break  # stopped while the agents were still answering tick k
            if len(self.history_psi) < sc.run.ticks:
                reason = "interrupted"
        except asyncio.CancelledError:
            reason = "interrupted"
            raise
        except Exception:
            reason = "error"  # recorded as incomplete, then re-raised
            raise
        finally:
            self.tick = len(self.history_psi)  # ticks simulated (and recorded)
            complete = reason == "finished"
            self.ending = True
            try:
                await asyncio.shield(self._say_bye(reason))
            except BaseException:
                pass
            for s in subs:
                s.close()
            summary = self.summary(complete)
            self.recorder.event(
                {"t": self.tick * sc.run.ts_s, "tick": self.tick, "type": "run_end",
                 "complete": complete, "reason": reason}
            )
            self.recorder.finish(summary)
            self.final_summary = summary
        return summary

    def _log_faults(self, k: int) -> None:
        """A ``fault`` event for every scheduled fault that starts or ends at tick ``k``."""
        for phase, f in self.faults.events_at(k):
            event = {"t": k * self.sc.run.ts_s, "tick": k, "type": "fault", "phase": phase,
                     **f.fields}
            if f.kind == "restart":
                event["incarnation"] = self.faults.incarnation(f.uavs[0], k)
            self.recorder.event(event)

    async def _await_restarted(self, k: int) -> None:
        """Lockstep: a UAV restarted at tick ``k`` is waited for (bounded by the startup
        timeout) before the tick is served, so a new process joins from this tick's state."""
        if self.sc.clock.mode != "lockstep":
            return
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.startup_timeout_s
        for f in self.faults.of_kind("restart"):
            while f.start_tick == k and not self.records[f.uavs[0]].alive:
                remaining = deadline - loop.time()
                if remaining <= 0 or self.stop_requested:
                    return
                self._alive_changed.clear()
                try:
                    await asyncio.wait_for(self._alive_changed.wait(), min(remaining, 0.1))
                except TimeoutError:
                    pass

    def request_stop(self) -> None:
        self.stop_requested = True
        self._answered.set()
        self._resumed.set()
        self._alive_changed.set()  # also ends a wait for the agents to join

    def set_paused(self, paused: bool) -> None:
        """Hold (True) or go on (False) at the next tick boundary; the realtime schedule
        is shifted by the pause, so no tick is rushed after it."""
        self.paused = paused
        if paused:
            self._resumed.clear()
        else:
            self._resumed.set()

    async def _hold_while_paused(self) -> float:
        """Wait until resumed or stopped; returns the wall seconds held."""
        loop = asyncio.get_running_loop()
        start = loop.time()
        if self.snapshot:
            self.snapshot = {**self.snapshot, "paused": True}
        while self.paused and not self.stop_requested:
            await self._resumed.wait()
        if self.snapshot:
            self.snapshot = {**self.snapshot, "paused": False}
        return loop.time() - start

    async def _say_bye(self, reason: str) -> None:
        await self.transport.publish(
            world_key(self.run_id, "bye"),
            encode(ByeMsg(run_id=self.run_id, tick=self.tick, reason=reason)),
            sent_tick=self.tick,
        )

    async def _wait_for_agents(self) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.startup_timeout_s
        while not all(r.alive for r in self.records.values()):
            if self.stop_requested:
                return
            remaining = deadline - loop.time()
            if remaining <= 0:
                missing = [i for i, r in self.records.items() if not r.alive]
                self.recorder.event({"t": 0.0, "tick": 0, "type": "agents_missing", "uavs": missing})
                break
            self._alive_changed.clear()
            try:
                await asyncio.wait_for(self._alive_changed.wait(), remaining)
            except TimeoutError:
                pass
        if self.settle_s:
            await asyncio.sleep(self.settle_s)

    def _resend_state(self, uav: int) -> None:
        """A UAV (re)joining while a tick's answers are awaited gets that tick's state now
        (it may have subscribed after it was published), so it answers this tick."""
        payload = self._state_payloads.get(uav)
        if self._serving_tick is None or payload is None or uav in self._controls:
            return
        asyncio.get_running_loop().create_task(
            self.transport.publish(world_state_key(self.run_id, uav), payload,
                                   sent_tick=self._serving_tick)
        )

    async def _serve_tick(self, k: int, t0: float) -> bool:
        """Serve and apply tick ``k``; False (nothing applied nor recorded) if a stop was
        requested before every live agent answered it."""
        sc = self.sc
        ts = sc.run.ts_s
        self._controls = {}
        self._answered.clear()
        sensed = self._sensed_traffic()
        for i in self.ids:
            state = self.states[i]
            seen = [
                ObstacleInfo(id=o.id, center=o.center, radius=o.radius, safe_distance=o.safe_distance)
                for o in self.obstacles
                if np.hypot(*(np.asarray(o.center) - state[:2])) - o.radius <= detection_range(sc, i)
            ]
            traffic = [
                TrafficInfo(uav=j, state=tuple(float(x) for x in self.states[j]))
                for j in sensed[i]
            ]
            msg = StateMsg(run_id=self.run_id, tick=k, t=k * ts, uav=i,
                           state=tuple(float(x) for x in state), obstacles=seen, traffic=traffic)
            payload = encode(msg)
            self._state_payloads[i] = payload
            await self.transport.publish(world_state_key(self.run_id, i), payload, sent_tick=k)
        self._serving_tick = k
        loop = asyncio.get_running_loop()
        if sc.clock.mode == "lockstep":
            timeout = sc.clock.deadline_s
        else:
            timeout = max(0.0, t0 + (k + 1) * ts / sc.clock.speed - loop.time())
        if not self._all_answered() or not any(r.alive for r in self.records.values()):
            try:
                await asyncio.wait_for(self._answered.wait(), timeout)
            except TimeoutError:
                pass
        self._serving_tick = None
        if self.stop_requested and not self._all_answered():
            return False  # interrupted mid-tick: not simulated, so no agent is "missed"
        if sc.clock.mode == "realtime":
            remaining = t0 + (k + 1) * ts / sc.clock.speed - loop.time()
            if remaining > 0:
                await asyncio.sleep(remaining)
        self._apply(k)
        return True

    def _sensed_traffic(self) -> dict[int, list[int]]:
        """``i -> ids j`` (sorted) of the other UAVs within ``mpc.traffic_range_m`` of UAV i,
        neighbours included (the hard safety layer keeps apart from a sensed neighbour it has
        no prediction of; the soft penalty takes non-neighbours only): one vectorised
        distance matrix per tick instead of N^2 scalar hypot calls."""
        pos = np.array([self.states[i][:2] for i in self.ids])
        d = np.hypot(pos[None, :, 0] - pos[:, None, 0], pos[None, :, 1] - pos[:, None, 1])
        near = d <= self.sc.mpc.traffic_range_m
        return {
            i: [self.ids[c] for c in np.flatnonzero(near[r])
                if self.ids[c] != i]
            for r, i in enumerate(self.ids)
        }

    def _apply(self, k: int) -> None:
        sc = self.sc
        ts = sc.run.ts_s
        rows = []
        trackers = []
        applied: dict[int, np.ndarray] = {}
        tracker_s = None
        for i in self.ids:
            rec = self.records[i]
            msg = self._controls.get(i)
            if msg is not None:
                rec.last = msg
                rec.plan_tick = k
                rec.plan = np.asarray(msg.plan, dtype=float)
                rec.tracker_claim = msg.tracker
                control = np.asarray(msg.control, dtype=float)
                if msg.solved:
                    rec.solves += 1
                    rec.fired.update(msg.fired)
                    if msg.solve_ms is not None:
                        rec.solve_ms.append(msg.solve_ms)
                    self.recorder.event(
                        {"t": k * ts, "tick": k, "type": "solve", "uav": i, "fired": msg.fired,
                         "cost": msg.cost, "solve_ms": msg.solve_ms}
                    )
                for note in msg.handovers:
                    self.recorder.event(
                        {"t": k * ts, "tick": k, "type": "handover", "from": note.from_uav,
                         "to": note.to_uav, "obstacle": note.obstacle, "phase": note.phase,
                         "messages": note.messages}
                    )
                if msg.fallback is not None or msg.violation_m > 0.0:
                    rec.safety_fallbacks += 1
                    self.recorder.event(
                        {"t": k * ts, "tick": k, "type": "safety_fallback", "uav": i,
                         "manoeuvre": msg.fallback, "violation_m": msg.violation_m}
                    )
                for oid in msg.detected:
                    self.recorder.event(
                        {"t": k * ts, "tick": k, "type": "obstacle_detected", "uav": i, "obstacle": oid}
                    )
                for reason in msg.rejections:
                    self.recorder.event(
                        {"t": k * ts, "tick": k, "type": "rejected", "uav": i, "reason": reason}
                    )
            else:
                rec.missed += 1
                age = k - rec.plan_tick
                if rec.plan is not None and age < len(rec.plan):
                    control = rec.plan[age]
                else:
                    control = np.zeros(2)
                self.recorder.event({"t": k * ts, "tick": k, "type": "agent_missed", "uav": i})
            applied[i] = control
            if rec.tracker_claim:
                trackers.append(i)
            last = rec.last
            target = last.target if last is not None else None
            state = self.states[i]
            if rec.tracker_claim and target is not None:
                tracker_s = target.s
            vt_xy = self.path.position(target.s) if target is not None else (None, None)
            counters = last.counters if last is not None else None
            rows.append({
                "tick": k, "t": k * ts, "uav": i,
                "px": state[0], "py": state[1], "v": state[2], "theta": state[3],
                "a": control[0], "omega": control[1],
                "tracker": rec.tracker_claim,
                "solved": msg is not None and msg.solved,
                "fired": "|".join(msg.fired) if msg is not None and msg.solved else "",
                "vt_s": None if target is None else target.s,
                "vt_x": vt_xy[0], "vt_y": vt_xy[1],
                "vt_speed": None if target is None else target.speed,
                "S": None if msg is None else msg.distance_to_target,
                "S_star": None if msg is None else msg.desired_distance,
                "on_arc": None if msg is None else msg.on_arc,
                "msg_sent": None if counters is None else counters.sent,
                "msg_received": None if counters is None else counters.received,
                "msg_dropped": None if counters is None else counters.dropped,
                "msg_late": None if counters is None else counters.late,
                "msg_rejected": None if counters is None else counters.rejected,
                "agent_alive": msg is not None,
            })
            self.history_pos[i].append(state[:2].copy())
        self.recorder.rows(rows)
        self.tracker_per_tick.append(trackers)
        if tracker_s is None:  # no single tracker known this tick: keep the last target
            tracker_s = self.history_target_s[-1] if self.history_target_s else 0.0
        self.history_target_s.append(tracker_s)
        self.history_psi.append(float(self.path.heading(tracker_s)))
        for i in self.ids:
            self.states[i] = advance_true_state(sc, self.states[i], applied[i], self.rng)
        if k % max(1, int(round(10.0 / ts))) == 0:
            for i in self.ids:
                last = self.records[i].last
                if last is not None:
                    c = last.counters
                    self.recorder.event(
                        {"t": k * ts, "tick": k, "type": "messages", "uav": i, "sent": c.sent,
                         "received": c.received, "dropped": c.dropped, "late": c.late,
                         "rejected": c.rejected}
                    )
        self._update_snapshot(k)
        if self.snapshot_key is not None:
            payload = json.dumps(self.snapshot).encode()
            asyncio.get_running_loop().create_task(
                self.transport.publish(self.snapshot_key, payload, sent_tick=k)
            )

    def _update_snapshot(self, k: int) -> None:
        sc = self.sc
        uavs = {}
        for i in self.ids:
            rec = self.records[i]
            last = rec.last
            st = self.states[i]
            uavs[i] = {
                "state": [float(x) for x in st],
                "tracker": rec.tracker_claim,
                "solves": rec.solves,
                "fired": dict(rec.fired),
                "solve_ms": rec.solve_ms[-1] if rec.solve_ms else None,
                "messages": last.counters.model_dump() if last is not None else {},
                "traffic": last.traffic.model_dump() if last is not None else {},
                "ages": dict(last.neighbour_age_ticks) if last is not None else {},
                "alive": rec.alive,
                "missed": rec.missed,
                "lost": self._lost_neighbours(last),
                "down": self.faults.down(i, k) if self.faults else False,
            }
        errors = {}
        for e in sc.formation.edges:
            d = float(np.hypot(*(self.states[e.b][:2] - self.states[e.a][:2])))
            errors[f"{e.a}-{e.b}"] = d - e.distance_m
        xy = np.array([self.states[i][:2] for i in self.ids])
        sep, clear = min_separation(xy), min_clearance(xy, self.scene.obstacles)
        if sep is not None:
            self._min_sep = sep if self._min_sep is None else min(self._min_sep, sep)
        if clear is not None:
            self._min_clear = clear if self._min_clear is None else min(self._min_clear, clear)
        target_s = self.history_target_s[-1]
        psi = self.history_psi[-1]
        self.snapshot = {
            "tick": k + 1, "ticks": sc.run.ticks, "t": (k + 1) * sc.run.ts_s,
            "scenario": sc.run.name, "uavs": uavs, "distance_errors": errors,
            "transport": self.transport_name, "clock": sc.clock.mode,
            "wall_s": time.monotonic() - self.started_wall,
            # for the map and the header (dashboard, live Foxglove)
            "vt": [float(x) for x in self.path.position(target_s)], "psi": psi,
            "shape_errors": shape_errors(self.scene.edges, {i: self.states[i][:2] for i in self.ids}, psi),
            "min_separation_m": self._min_sep, "min_clearance_m": self._min_clear,
            "paused": self.paused,
        }

    def _lost_neighbours(self, last: ControlMsg | None) -> list[int]:
        """Neighbours this UAV last reported silent longer than ``mpc.neighbour_lost_age_s``."""
        limit = self.sc.mpc.neighbour_lost_age_s
        if last is None or limit is None:
            return []
        ts = self.sc.run.ts_s
        return sorted(int(j) for j, age in last.neighbour_age_ticks.items() if age * ts > limit)

    # -- summary -----------------------------------------------------------------------

    def summary(self, complete: bool) -> dict[str, Any]:
        sc = self.sc
        ts = sc.run.ts_s
        n = len(self.history_psi)
        times = ts * np.arange(n)
        formation: dict[str, Any] = dict.fromkeys(FORMATION_SUMMARY_KEYS)
        min_sep = None
        clearance = safe_clearance = None
        resettle: dict[str, float | None] = {}
        if n:
            positions = {i: np.array(p) for i, p in self.history_pos.items()}
            m = formation_metrics(
                times, positions, np.array(self.history_psi), sc.formation.edges,
                sc.formation.settle_threshold_m, sc.formation.settle_hold_s,
            )
            formation = m.as_summary()
            min_sep = m.min_separation_m if len(self.ids) > 1 else None
            if self.obstacles:
                centers = np.array([o.center for o in self.obstacles])
                clearance = obstacle_clearance(positions, centers, np.array([o.radius for o in self.obstacles]))
                safe_clearance = obstacle_clearance(
                    positions, centers, np.array([o.avoid_radius for o in self.obstacles])
                )
                longest_edge = max(e.distance_m for e in sc.formation.edges)
                resettle = dict(zip(
                    (str(o.id) for o in self.obstacles),
                    resettle_after_obstacles(
                        times, positions, m.shape_errors, centers,
                        np.array([o.avoid_radius + longest_edge for o in self.obstacles]),
                        RESETTLE_SHAPE_ERROR_M, sc.formation.settle_hold_s,
                    ),
                ))
        switches = []
        prev = None
        for k, trackers in enumerate(self.tracker_per_tick):
            if len(trackers) == 1:
                if prev is not None and trackers[0] != prev:
                    switches.append({"t_s": k * ts, "from": prev, "to": trackers[0]})
                prev = trackers[0]
        all_ms = [x for r in self.records.values() for x in r.solve_ms]
        return {
            "schema": 1,
            "scenario": sc.run.name,
            "seed": sc.run.seed,
            "run_id": self.run_id,
            "transport": self.transport_name,
            "clock": sc.clock.mode,
            "deployment": self.deployment,
            "ticks": n,
            "sim_time_s": n * ts,
            "wall_time_s": time.monotonic() - self.started_wall,
            "complete": complete,
            "trigger": list(sc.trigger.conditions),
            "publish": sc.network.publish,
            "solves_total": sum(r.solves for r in self.records.values()),
            "uavs": {
                str(i): {
                    "solves": r.solves,
                    "fired": dict(sorted(r.fired.items())),
                    "messages": (
                        {k2: v for k2, v in r.last.counters.model_dump().items()}
                        if r.last is not None
                        else {"sent": 0, "received": 0, "dropped": 0, "late": 0, "rejected": 0}
                    ),
                    "traffic": (r.last.traffic if r.last is not None else TrafficCounters()).model_dump(),
                    "missed_ticks": r.missed,
                }
                for i, r in self.records.items()
            },
            "formation": formation,
            "min_separation_m": min_sep,
            "min_obstacle_clearance_m": clearance,
            "min_obstacle_safe_clearance_m": safe_clearance,
            "obstacle_resettle_s": resettle,
            "safety": {
                "mode": sc.safety.mode,
                "fallback_ticks": sum(r.safety_fallbacks for r in self.records.values()),
            },
            "tracker_switches": switches,
            "ticks_without_single_tracker": sum(1 for t in self.tracker_per_tick if len(t) != 1),
            "solve_time_ms": {
                "median": float(np.median(all_ms)) if all_ms else None,
                "p95": float(np.percentile(all_ms, 95)) if all_ms else None,
            },
            "world_rejected": self.rejected,
            "join_refused": self.join_refused,
        }
