"""The world's telemetry: trajectory rows, events, the dashboard snapshot and the summary.

:class:`agents.world.World` runs the tick loop (clock, liveliness, applying controls) and
hands this object what happened; everything written to the results folder goes through
here: rows by the column table of :mod:`swarm_async.telemetry`, events through
:meth:`RunTelemetry.event`, the :class:`~swarm_async.summary.RunSummary` at the end.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.recorder import Recorder
from swarm_async.metrics import formation_metrics, obstacle_clearance, resettle_after_obstacles
from swarm_async.scenario import Scenario
from swarm_async.scene import Scene, min_clearance, min_separation, shape_errors
from swarm_async.summary import (
    FormationSummary,
    MessageCounts,
    NetworkUavSummary,
    RunSummary,
    SafetySummary,
    SolveTimes,
    TrackerSwitch,
    TrafficCounts,
    UavSummary,
)
from swarm_async.snapshot import UavSnapshot, WorldSnapshot
from swarm_async.telemetry import EVENT_TYPES, UavTick
from transport.messages import ControlMsg

#: shape error (m) under which the formation counts as re-formed after an obstacle
RESETTLE_SHAPE_ERROR_M = 30.0
#: simulated seconds between two ``messages`` events per UAV
MESSAGE_EVENT_PERIOD_S = 10.0


def vec4(state: np.ndarray) -> tuple[float, float, float, float]:
    """A true state (px, py, v, theta) as four floats."""
    return (float(state[0]), float(state[1]), float(state[2]), float(state[3]))


@dataclass(frozen=True)
class UavPart:
    """The world's part of one UAV's snapshot entry at the end of a tick: the tracker
    claim, its agent alive, down by the fault schedule, its newest control message (frozen)
    and the neighbours it reports lost."""

    tracker: bool
    alive: bool
    down: bool
    last: ControlMsg | None
    lost: list[int]


@dataclass(frozen=True)
class SnapshotSource:
    """What the snapshot after ``tick`` is built from (:meth:`RunTelemetry.snapshot`):
    the true states after the tick, each UAV's part and counted figures (solves, trigger
    counts, newest solve time ms, missed ticks), the wall time (s) and the tracker's
    virtual target (arc length m, heading rad)."""

    tick: int
    states: dict[int, np.ndarray]
    uavs: dict[int, UavPart]
    stats: dict[int, tuple[int, dict[str, int], float | None, int]]
    wall_s: float
    target_s: float
    psi: float
    link_quality: dict[str, float] = field(default_factory=dict)
    wind_mps: dict[int, tuple[float, float]] = field(default_factory=dict)


def message_counts(msg: ControlMsg | None) -> MessageCounts:
    """The results file's record of a UAV's message counters, from the wire's (in its
    newest control message ``msg``; zeros without one)."""
    return MessageCounts() if msg is None else MessageCounts(**msg.counters.model_dump())


def traffic_counts(msg: ControlMsg | None) -> TrafficCounts:
    """The results file's record of a UAV's traffic, from the wire's."""
    return TrafficCounts() if msg is None else TrafficCounts(**msg.traffic.model_dump())


@dataclass
class UavStats:
    """What the run's figures count per UAV."""

    solves: int = 0
    fired: Counter[str] = field(default_factory=Counter)
    solve_ms: list[float] = field(default_factory=list)
    missed: int = 0
    safety_fallbacks: int = 0  # ticks on which it flew an escape or a violating plan


class RunTelemetry:
    """Writes one run's results folder (through ``recorder``) and keeps its statistics."""

    def __init__(self, scenario: Scenario, recorder: Recorder, scene: Scene, *, run_id: str,
                 transport_name: str, deployment: str) -> None:
        self.sc = scenario
        self.recorder = recorder
        self.scene = scene
        self.path = scene.path  # as flown (detours applied)
        self.run_id = run_id
        self.transport_name = transport_name
        self.deployment = deployment
        self.ids = scenario.uav_ids
        self.stats = {i: UavStats() for i in self.ids}
        self.history_pos: dict[int, list[np.ndarray]] = {i: [] for i in self.ids}
        self.history_psi: list[float] = []  # reference heading at the virtual target, rad
        self.history_target_s: list[float] = []  # tracker's virtual target arc length, m
        self.tracker_per_tick: list[list[int]] = []
        self.rejected = 0  # messages to the world rejected (controls, join requests)
        self.join_refused = 0
        self.started_wall = time.monotonic()
        self.flight_started_wall: float | None = None  # when tick 0 began (flight_begins)
        self._min_sep: float | None = None  # smallest separation seen by a snapshot, m
        self._min_clear: float | None = None  # smallest obstacle clearance seen, m
        self._minima_upto = 0  # ticks folded into those two

    def flight_begins(self) -> None:
        """Every agent is in: the first tick begins now (what came before is start-up)."""
        if self.flight_started_wall is None:
            self.flight_started_wall = time.monotonic()

    @property
    def ticks_recorded(self) -> int:
        return len(self.history_psi)

    # -- events ------------------------------------------------------------------------

    def event(self, kind: str, tick: int, /, **fields: Any) -> None:
        """One ``events.jsonl`` line: ``t`` (s), ``tick``, ``type`` and ``fields``."""
        if kind not in EVENT_TYPES:
            raise ValueError(f"event type {kind!r} is not declared in swarm_async.telemetry")
        self.recorder.event({"t": tick * self.sc.run.ts_s, "tick": tick, "type": kind, **fields})

    def message_rejected(self, tick: int, reason: str, key: str) -> None:
        """A message to the world was dropped (counted, logged with ``uav`` 0)."""
        self.rejected += 1
        self.event("rejected", tick, uav=0, reason=reason, key=key)

    def answer(self, tick: int, uav: int, msg: ControlMsg) -> None:
        """Log and count what UAV ``uav`` reported with its control for ``tick``."""
        stats = self.stats[uav]
        if msg.solved:
            stats.solves += 1
            stats.fired.update(msg.fired)
            if msg.solve_ms is not None:
                stats.solve_ms.append(msg.solve_ms)
            self.event("solve", tick, uav=uav, fired=msg.fired, cost=msg.cost,
                       solve_ms=msg.solve_ms)
        for note in msg.handovers:
            self.event("handover", tick, **{"from": note.from_uav, "to": note.to_uav},
                       obstacle=note.obstacle, phase=note.phase, messages=note.messages)
        if msg.fallback is not None or msg.violation_m > 0.0:
            stats.safety_fallbacks += 1
            self.event("safety_fallback", tick, uav=uav, manoeuvre=msg.fallback,
                       violation_m=msg.violation_m)
        for oid in msg.detected:
            self.event("obstacle_detected", tick, uav=uav, obstacle=oid)
        for reason in msg.rejections:
            self.event("rejected", tick, uav=uav, reason=reason)

    def missed(self, tick: int, uav: int) -> None:
        """The world applied UAV ``uav``'s stored plan at ``tick``."""
        self.stats[uav].missed += 1
        self.event("agent_missed", tick, uav=uav)

    # -- ticks -------------------------------------------------------------------------

    def tick_row(self, tick: int, uav: int, state: np.ndarray, control: np.ndarray,
                 tracker: bool, last: ControlMsg | None, answer: ControlMsg | None) -> UavTick:
        """The row of UAV ``uav`` at ``tick``: ``last`` its newest control message (maybe
        of an earlier tick), ``answer`` this tick's (None if it did not answer)."""
        target = last.target if last is not None else None
        counters = last.counters if last is not None else None
        solved = answer is not None and answer.solved
        # Python floats (numpy's float64 are written the same, slower)
        vt_xy = (self.path.at(target.s)[:2] if target is not None else (None, None))
        px, py, v, theta = state.tolist()
        a, omega = control.tolist()
        return UavTick(
            tick=tick, t=tick * self.sc.run.ts_s, uav=uav,
            state=(px, py, v, theta),
            control=(a, omega),
            tracker=tracker, answered=answer is not None, solved=solved,
            fired=tuple(answer.fired) if solved and answer is not None else (),
            target_s=None if target is None else target.s,
            target_xy=(vt_xy[0], vt_xy[1]),
            target_speed=None if target is None else target.speed,
            distance_to_target=None if answer is None else answer.distance_to_target,
            desired_distance=None if answer is None else answer.desired_distance,
            on_arc=None if answer is None else answer.on_arc,
            counters=None if counters is None else (
                counters.sent, counters.received, counters.dropped, counters.late,
                counters.rejected),
        )

    def tick_done(self, tick: int, rows: list[UavTick], trackers: list[int],
                  tracker_s: float | None, last: Mapping[int, ControlMsg | None]) -> None:
        """Write the rows of ``tick`` and extend the histories the summary is made of."""
        self.recorder.write_rows(rows)
        for row in rows:
            self.history_pos[row.uav].append(np.array(row.state[:2]))
        self.tracker_per_tick.append(trackers)
        if tracker_s is None:  # no single tracker known this tick: keep the last target
            tracker_s = self.history_target_s[-1] if self.history_target_s else 0.0
        self.history_target_s.append(tracker_s)
        self.history_psi.append(self.scene.reference_heading(tracker_s))
        ts = self.sc.run.ts_s
        if tick % max(1, int(round(MESSAGE_EVENT_PERIOD_S / ts))) == 0:
            for i in self.ids:
                msg = last.get(i)
                if msg is not None:
                    c = msg.counters
                    self.event("messages", tick, uav=i, sent=c.sent, received=c.received,
                               dropped=c.dropped, late=c.late, rejected=c.rejected)

    # -- the views' snapshot ---------------------------------------------------------------

    def snapshot_source(self, tick: int, states: Mapping[int, np.ndarray],
                        uavs: Mapping[int, UavPart], *,
                        link_quality: Mapping[str, float] | None = None,
                        wind_mps: Mapping[int, tuple[float, float]] | None = None,
                        ) -> SnapshotSource:
        """What the snapshot after ``tick`` is made of, kept cheaply at the end of the tick
        (copies of the states and the counted figures; the control messages are frozen):
        the snapshot itself is built only when a view asks (:meth:`snapshot`)."""
        stats = {i: (s.solves, dict(s.fired), s.solve_ms[-1] if s.solve_ms else None, s.missed)
                 for i, s in self.stats.items()}
        return SnapshotSource(
            tick=tick, states={i: np.array(states[i], dtype=float) for i in self.ids},
            uavs=dict(uavs), stats=stats, wall_s=time.monotonic() - self.started_wall,
            target_s=self.history_target_s[-1], psi=self.history_psi[-1],
            link_quality=dict(link_quality or {}), wind_mps=dict(wind_mps or {}))

    def snapshot(self, source: SnapshotSource, paused: bool) -> WorldSnapshot:
        """The :class:`~swarm_async.snapshot.WorldSnapshot` of ``source``: distance and shape
        errors, the virtual target, and the smallest separation and clearance of every tick
        recorded so far and of the snapshot's own states."""
        sc = self.sc
        states = source.states
        uavs = {}
        for i, part in source.uavs.items():
            solves, fired, solve_ms, missed = source.stats[i]
            last = part.last
            uavs[i] = UavSnapshot(
                state=vec4(states[i]), tracker=part.tracker, alive=part.alive, down=part.down,
                messages=None if last is None else message_counts(last),
                traffic=None if last is None else traffic_counts(last),
                ages=dict(last.neighbour_age_ticks) if last is not None else {},
                lost=part.lost, solves=solves, fired=fired, solve_ms=solve_ms, missed=missed)
        errors = {}
        for e in sc.formation.edges:
            d = float(np.hypot(*(states[e.b][:2] - states[e.a][:2])))
            errors[f"{e.a}-{e.b}"] = d - e.distance_m
        self._catch_up_minima(np.array([states[i][:2] for i in self.ids]))
        vt = self.path.position(source.target_s)
        return WorldSnapshot(
            tick=source.tick + 1, ticks=sc.run.ticks, t=(source.tick + 1) * sc.run.ts_s,
            scenario=sc.run.name, uavs=uavs, distance_errors=errors,
            transport=self.transport_name, clock=sc.clock.mode, wall_s=source.wall_s,
            vt=(float(vt[0]), float(vt[1])), psi=source.psi,
            shape_errors=shape_errors(
                self.scene.edges, {i: (float(states[i][0]), float(states[i][1])) for i in self.ids},
                source.psi),
            min_separation_m=self._min_sep, min_clearance_m=self._min_clear, paused=paused,
            link_quality=source.link_quality, wind_mps=source.wind_mps,
        )

    def _catch_up_minima(self, xy_now: np.ndarray) -> None:
        """Fold the ticks recorded since the last snapshot, and ``xy_now``, into the
        smallest separation and obstacle clearance seen."""
        n = min((len(p) for p in self.history_pos.values()), default=0)
        frames = [np.array([self.history_pos[i][k] for i in self.ids])
                  for k in range(self._minima_upto, n)]
        self._minima_upto = n
        for xy in [*frames, xy_now]:
            sep, clear = min_separation(xy), min_clearance(xy, self.scene.obstacles)
            if sep is not None:
                self._min_sep = sep if self._min_sep is None else min(self._min_sep, sep)
            if clear is not None:
                self._min_clear = clear if self._min_clear is None else min(self._min_clear, clear)

    # -- summary -----------------------------------------------------------------------

    def summary(self, complete: bool, last: Mapping[int, ControlMsg | None]) -> RunSummary:
        """The run's :class:`RunSummary` from what was recorded (``last``: each UAV's
        newest control message, for its counters)."""
        sc = self.sc
        ts = sc.run.ts_s
        n = len(self.history_psi)
        times = np.asarray(ts * np.arange(n), dtype=np.float64)
        formation = FormationSummary()
        min_sep = clearance = safe_clearance = None
        resettle: dict[str, float | None] = {}
        obstacles = self.scene.obstacles
        if n:
            positions = {i: np.array(p) for i, p in self.history_pos.items()}
            m = formation_metrics(
                times, positions, np.array(self.history_psi), sc.formation.edges,
                sc.formation.settle_threshold_m, sc.formation.settle_hold_s,
            )
            formation = m.as_summary()
            min_sep = m.min_separation_m if len(self.ids) > 1 else None
            if obstacles:
                centers = np.array([o.center_m for o in obstacles])
                clearance = obstacle_clearance(positions, centers, np.array([o.radius_m for o in obstacles]))
                safe_clearance = obstacle_clearance(
                    positions, centers, np.array([o.avoid_radius for o in obstacles])
                )
                longest_edge = max(e.distance_m for e in sc.formation.edges)
                resettle = dict(zip(
                    (str(o.id) for o in obstacles),
                    resettle_after_obstacles(
                        times, positions, m.shape_errors, centers,
                        np.array([o.avoid_radius + longest_edge for o in obstacles]),
                        RESETTLE_SHAPE_ERROR_M, sc.formation.settle_hold_s,
                    ),
                ))
        switches = []
        prev = None
        for k, trackers in enumerate(self.tracker_per_tick):
            if len(trackers) == 1:
                if prev is not None and trackers[0] != prev:
                    switches.append(TrackerSwitch(t_s=k * ts, from_uav=prev, to_uav=trackers[0]))
                prev = trackers[0]
        all_ms = [x for s in self.stats.values() for x in s.solve_ms]
        uavs = {}
        for i, s in self.stats.items():
            msg = last.get(i)
            uavs[str(i)] = UavSummary(
                solves=s.solves,
                fired=dict(sorted(s.fired.items())),
                messages=message_counts(msg),
                traffic=traffic_counts(msg),
                missed_ticks=s.missed,
            )
        ended = time.monotonic()
        return RunSummary(
            scenario=sc.run.name, seed=sc.run.seed, run_id=self.run_id,
            transport=self.transport_name, clock=sc.clock.mode, deployment=self.deployment,
            ticks=n, sim_time_s=n * ts, wall_time_s=ended - self.started_wall,
            join_wait_s=(ended if self.flight_started_wall is None
                         else self.flight_started_wall) - self.started_wall,
            complete=complete, trigger=list(sc.trigger.conditions), publish=sc.network.publish,
            solves_total=sum(s.solves for s in self.stats.values()),
            uavs=uavs, formation=formation,
            min_separation_m=min_sep, min_obstacle_clearance_m=clearance,
            min_obstacle_safe_clearance_m=safe_clearance, obstacle_resettle_s=resettle,
            safety=SafetySummary(mode=sc.safety.mode,
                                 fallback_ticks=sum(s.safety_fallbacks for s in self.stats.values())),
            tracker_switches=switches,
            ticks_without_single_tracker=sum(1 for t in self.tracker_per_tick if len(t) != 1),
            solve_time_ms=SolveTimes(
                median=float(np.median(all_ms)) if all_ms else None,
                p95=float(np.percentile(all_ms, 95)) if all_ms else None,
            ),
            world_rejected=self.rejected, join_refused=self.join_refused,
            network=self._network_summary(last, n * ts) if sc.network.radio is not None else None,
        )

    def _network_summary(self, last: Mapping[int, ControlMsg | None],
                         seconds: float) -> dict[str, NetworkUavSummary]:
        """Per UAV: its on-air bytes and its last reported link counts ([network.radio])."""
        out = {}
        for i in self.ids:
            msg = last.get(i)
            if msg is None:
                out[str(i)] = NetworkUavSummary()
                continue
            t = msg.traffic
            sent = t.prediction_bytes_sent + t.heartbeat_bytes_sent + t.request_bytes_sent
            c = msg.link_counts
            out[str(i)] = NetworkUavSummary(
                bytes_sent=sent, bytes_per_s=round(sent / seconds, 3) if seconds else 0.0,
                **({} if c is None else c.model_dump()))
        return out
