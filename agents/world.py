"""The world: true states, the clock, liveliness, applying controls and integrating.

What is recorded (rows, events, the snapshot, the summary) goes through its
:class:`~agents.telemetry.RunTelemetry`.

Clock modes: ``lockstep`` advances when every live agent has answered the tick or a
wall-clock deadline passed (deterministic with the in-memory transport); ``realtime``
paces ticks at Ts / speed and applies a late agent's stored plan.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.coordination import obstacle_info
from agents.roles import parse_agent_role
from agents.recorder import Recorder
from agents.telemetry import RunTelemetry, SnapshotSource, UavPart
from swarm_async.faults import FaultSchedule
from swarm_async.build import (
    advance_true_state,
    detection_range,
    initial_states,
    nominal_path,
    world_rng,
)
from swarm_async.environment import Environment
from swarm_async.scenario import Scenario
from swarm_async.scene import scene_of
from swarm_async.snapshot import WorldSnapshot
from swarm_async.stage_clock import count, stage
from swarm_async.summary import RunSummary
from transport.base import Delivery, Transport
from transport.keys import run_prefix, world_key, world_state_key
from transport.messages import (
    ByeMsg,
    ControlMsg,
    MessageRejected,
    ObstacleInfo,
    StateMsg,
    TargetInfo,
    TrafficInfo,
    decode,
    encode,
    encode_validated,
)


#: simulated seconds between two ``link_quality`` events (with radio or wind)
LINK_QUALITY_PERIOD_S = 1.0


def vec4(state: np.ndarray) -> tuple[float, float, float, float]:
    """A true state (px, py, v, theta) as the wire's four floats."""
    return (float(state[0]), float(state[1]), float(state[2]), float(state[3]))


@dataclass
class UavRecord:
    """What the world keeps per UAV to fly it: its newest control message and plan, and
    whether (and which incarnation of) its agent is alive."""

    last: ControlMsg | None = None
    plan_tick: int = -1
    #: its newest plan as the message holds it (rows (a, omega)), converted when flown
    plan: Sequence[tuple[float, float]] | None = None
    alive: bool = False
    ever_alive: bool = False  # joined once: a later join is a rejoin
    tracker_claim: bool = False
    alive_incarnation: int | None = None  # whose liveliness token makes it alive


class AgentsMissing(RuntimeError):
    """The startup timeout passed with UAVs whose agent never came (a world that may not fly
    without them: ``swarm-async world`` unless ``--allow-missing``)."""

    def __init__(self, missing: list[int], timeout_s: float, refusals: list[str]) -> None:
        self.missing = missing
        self.refusals = refusals
        seen = ("; joins refused: " + "; ".join(refusals)) if refusals else "; no join was refused"
        super().__init__(
            f"UAV{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))} did not join "
            f"within {timeout_s:g} s (--startup-timeout){seen} (--allow-missing flies without "
            f"them)")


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
        allow_missing: bool = True,
    ) -> None:
        self.sc = scenario
        self.transport = transport
        self.run_id = run_id
        self.transport_name = transport_name
        self.startup_timeout_s = startup_timeout_s
        #: False: the startup timeout passing with agents missing ends the run
        #: (:class:`AgentsMissing`, before tick 0); True: it flies without them
        self.allow_missing = allow_missing
        self.join_refusals: list[str] = []  # "UAV i: reason" of each refused join (JoinDesk)
        self.settle_s = settle_s
        self.ids = scenario.uav_ids
        self.neighbours = {i: set(scenario.neighbours(i)) for i in self.ids}
        self.records = {i: UavRecord() for i in self.ids}
        self.states = initial_states(scenario)
        self.rng = world_rng(scenario)
        self.env = Environment(scenario)  # radio links, wind, sensing noise (each maybe off)
        self.obstacles = scenario.obstacles.items
        # what the obstacle sensing of every tick reads: centres (M, 2) and radii (M,) m, the
        # wire form of each obstacle, each UAV's detection range m
        self._obstacle_centres = np.array([o.center_m for o in self.obstacles],
                                          dtype=float).reshape(len(self.obstacles), 2)
        self._obstacle_radii = np.array([o.radius_m for o in self.obstacles], dtype=float)
        self._obstacle_infos = [obstacle_info(o) for o in self.obstacles]
        self._detection_m = {i: detection_range(scenario, i) for i in self.ids}
        recorder.write_path(nominal_path(scenario).sample(5.0))
        # the path as flown (detours applied), edges and obstacles
        self.scene = scene_of(scenario)
        self.telemetry = RunTelemetry(scenario, recorder, self.scene, run_id=run_id,
                                      transport_name=transport_name, deployment=deployment)
        self._controls: dict[int, ControlMsg] = {}
        self._answered_upto = 0  # self.ids[:it] have answered this tick (_all_answered)
        self._answered_before: frozenset[int] = frozenset()  # those that answered tick k - 2
        self._back_now: list[int] = []  # answered tick k - 1, not k - 2 (StateMsg.resumed)
        self._answered = asyncio.Event()
        self._alive_changed = asyncio.Event()
        self.tick = 0
        self.stop_requested = False
        self.ending = False  # set once the run is over and bye goes out
        self._snapshot_source: SnapshotSource | None = None  # after the last tick served
        self._snapshot: WorldSnapshot | None = None  # built from it when a view asked
        self.snapshot_key: str | None = None  # launch: also publish the snapshot here
        #: a view may ask for snapshots (False: nothing in the process can, e.g. a batch
        #: run's world: no snapshot source is kept, and snapshot() stays None)
        self.watched = True
        self.paused = False  # the dashboard's 'p': hold before the next tick
        self._resumed = asyncio.Event()
        self.faults = FaultSchedule.of(scenario)
        # fault injection: awaited before tick k is served (e.g. to restart an agent)
        self.before_tick: Callable[[int], Awaitable[None]] | None = None
        # agent incarnations: 0 at the first start; agents.join.JoinDesk counts up at rejoins
        self.incarnation: dict[int, int] = dict.fromkeys(self.ids, 0)
        # with authenticated messages: the (uav, incarnation) whose liveliness tokens count
        # (a token carries no proof; a join does): the first agents of ``run``, those the
        # join desk admitted and those a scheduled restart starts. None: every token counts
        self.admitted: set[tuple[int, int]] | None = None
        self._transport_rejected: dict[str, int] = {}  # the transport's drops, counted so far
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
            self.telemetry.message_rejected(self.tick, exc.reason, delivery.key)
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
        # the ids before _answered_upto have sent theirs this tick (what stays true): not
        # asked again at each control (N of them a tick)
        ids, controls = self.ids, self._controls
        upto = self._answered_upto
        while upto < len(ids) and ids[upto] in controls:
            upto += 1
        self._answered_upto = upto
        # from upto by index (islice would step over the first upto ids at every control)
        records, faults, tick = self.records, self.faults, self.tick
        for position in range(upto, len(ids)):
            i = ids[position]
            if not (i in controls or not records[i].alive or faults.down(i, tick)):
                return False
        return True

    def _on_liveliness(self, key: str, alive: bool) -> None:
        parsed = parse_agent_role(key.rsplit("/", 1)[-1])
        if parsed is None or parsed[0] not in self.records:
            return
        uav, incarnation = parsed
        if self.ending and not alive:
            return  # agents leave once told bye: that is the end of the run, not a loss
        rec = self.records[uav]
        if alive and self.admitted is not None and (uav, incarnation) not in self.admitted:
            self.telemetry.message_rejected(self.tick, "unauthenticated", key)
            return  # a token nobody admitted (no authenticated join): it changes nothing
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
        if alive:
            if rec.ever_alive:
                self.telemetry.event("agent_rejoined", self.tick, uav=uav, incarnation=incarnation)
            else:
                self.telemetry.event("agent_joined", self.tick, uav=uav)
            rec.ever_alive = True
            self._resend_state(uav)
        else:
            self.telemetry.event("agent_lost", self.tick, uav=uav)
            if self._all_answered():
                self._answered.set()
        self._alive_changed.set()

    def freshest_target(self) -> TargetInfo | None:
        """The newest virtual target any UAV reported (highest epoch, then tick): what a
        joining or restarted agent starts from, in every deployment."""
        targets = [r.last.target for r in self.records.values()
                   if r.last is not None and r.last.target is not None]
        return max(targets, key=lambda x: (x.epoch, x.tick)) if targets else None

    def admit(self, uav: int, incarnation: int) -> None:
        """Let the liveliness token of ``uav``'s ``incarnation`` count (after an
        authenticated join, or a restart this process starts itself)."""
        if self.admitted is not None:
            self.admitted.add((uav, incarnation))

    def count_transport_rejections(self) -> None:
        """Add what the world's transport dropped since the last call (an authenticating
        layer's ``unauthenticated``, ``replay``, ``rate``...) to the world's rejected
        messages: one ``rejected`` event per reason with its ``count``."""
        counts = self.transport.rejected_counts()
        if counts == self._transport_rejected:
            return
        for reason, total in sorted(counts.items()):
            new = total - self._transport_rejected.get(reason, 0)
            if new > 0:
                self.telemetry.rejected += new
                self.telemetry.event("rejected", self.tick, uav=0, reason=reason, count=new)
        self._transport_rejected = dict(counts)

    # -- run ---------------------------------------------------------------------------

    async def run(self) -> RunSummary:
        """Simulate every tick (or until :meth:`request_stop`); returns the summary."""
        sc = self.sc
        subs = [
            await self.transport.subscribe(f"{run_prefix(self.run_id)}/uav/*/control", self._on_control),
            await self.transport.subscribe_liveliness(
                f"{run_prefix(self.run_id)}/alive/*", self._on_liveliness
            ),
        ]
        self.telemetry.event("run_start", 0, scenario=sc.run.name, seed=sc.run.seed,
                             transport=self.transport_name, clock=sc.clock.mode,
                             deployment=self.telemetry.deployment, uavs=self.ids)
        reason = "finished"
        try:
            await self._wait_for_agents()
            self.telemetry.flight_begins()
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
            if self.telemetry.ticks_recorded < sc.run.ticks:
                reason = "interrupted"
        except asyncio.CancelledError:
            reason = "interrupted"
            raise
        except Exception:
            reason = "error"  # recorded as incomplete, then re-raised
            raise
        finally:
            self.tick = self.telemetry.ticks_recorded  # ticks simulated (and recorded)
            complete = reason == "finished"
            self.ending = True
            try:
                await asyncio.shield(self._say_bye(reason))
            except BaseException:
                pass
            for s in subs:
                s.close()
            self.count_transport_rejections()
            summary = self.telemetry.summary(complete, self._last_messages())
            self.telemetry.event("run_end", self.tick, complete=complete, reason=reason)
            self.telemetry.recorder.finish(summary)
            self.final_summary = summary
        return summary

    def _log_faults(self, k: int) -> None:
        """A ``fault`` event for every scheduled fault that starts or ends at tick ``k``."""
        for phase, f in self.faults.events_at(k):
            extra = {"incarnation": self.faults.incarnation(f.uavs[0], k)} if f.kind == "restart" else {}
            self.telemetry.event("fault", k, phase=phase, **f.fields, **extra)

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
        self._snapshot = None  # a snapshot asked for now shows the pause
        while self.paused and not self.stop_requested:
            await self._resumed.wait()
        self._snapshot = None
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
                self.telemetry.event("agents_missing", 0, uavs=missing)
                if not self.allow_missing:
                    raise AgentsMissing(missing, self.startup_timeout_s, self.join_refusals)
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
        self.count_transport_rejections()
        answered = frozenset(self._controls)  # the agents that answered tick k - 1
        self._back_now = sorted(answered - self._answered_before) if k >= 2 else []
        self._answered_before = answered
        self._controls = {}
        self._answered_upto = 0
        self._answered.clear()
        with stage("world_serve"):
            await self._send_states(k)
        self._serving_tick = k
        loop = asyncio.get_running_loop()
        if sc.clock.mode == "lockstep":
            timeout = sc.clock.deadline_s
        else:
            timeout = max(0.0, t0 + (k + 1) * ts / sc.clock.speed - loop.time())
        # lockstep: a tick waits only for agents that are alive and not down (with none
        # alive it is served at once); realtime: a tick lasts its wall time either way
        nobody = sc.clock.mode == "realtime" and not any(r.alive for r in self.records.values())
        if not self._all_answered() or nobody:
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
        with stage("world_apply"):
            self._apply(k)
        return True

    async def _send_states(self, k: int) -> None:
        """Each UAV's state message of tick ``k``: its true state, the obstacles it detects
        and the UAVs it senses."""
        sc = self.sc
        ts = sc.run.ts_s
        sensed = self._sensed_traffic()
        self.env.link_loss(self.states)
        measured = self.env.measured(self.states)
        centres, radii, infos = self._obstacle_centres, self._obstacle_radii, self._obstacle_infos
        traffic_infos: dict[int, TrafficInfo] = {}

        def sensed_info(j: int) -> TrafficInfo:
            """UAV j's true state as sensed: made once a tick, shared by every UAV sensing it."""
            info = traffic_infos.get(j)
            if info is None:
                info = traffic_infos[j] = TrafficInfo(uav=j, state=vec4(self.states[j]))
            return info

        seen_by: dict[int, list[ObstacleInfo]] = {}
        if infos:
            # an obstacle is seen when its edge is within the UAV's detection range: every
            # UAV's gaps at once (the same numbers as one UAV at a time)
            here = np.array([self.states[i][:2] for i in self.ids])
            offset = centres[None, :, :] - here[:, None, :]
            detection = np.array([self._detection_m[i] for i in self.ids])
            within = np.hypot(offset[..., 0], offset[..., 1]) - radii <= detection[:, None]
            seen_by = {i: [] for i in self.ids}
            for row, m in zip(*(index.tolist() for index in np.nonzero(within))):
                seen_by[self.ids[row]].append(infos[m])
        for i in self.ids:
            seen = seen_by.get(i, [])
            traffic = [sensed_info(j) for j in sensed[i]]
            msg = StateMsg(run_id=self.run_id, tick=k, t=k * ts, uav=i,
                           state=vec4(measured[i]), obstacles=seen, traffic=traffic,
                           link_loss=self.env.loss_into(i, self._heard_by(i)),
                           resumed=self._back_now)
            payload = encode_validated(msg)  # every part made by validation
            self._state_payloads[i] = payload
            count("state_messages")
            count("state_bytes", len(payload))
            await self.transport.publish(world_state_key(self.run_id, i), payload, sent_tick=k)

    def _heard_by(self, i: int) -> Iterator[int]:
        """The UAVs whose predictions UAV ``i`` hears (every other one: its neighbours
        shape its formation, all keep it apart): the senders of its link-loss input, listed
        only when read (without radio nothing reads them: not N - 1 ids per UAV and tick)."""
        return (j for j in self.ids if j != i)

    def _sensed_traffic(self) -> dict[int, list[int]]:
        """``i -> ids j`` (sorted) of the other UAVs within ``mpc.traffic_range_m`` of UAV i,
        neighbours included (the hard safety layer keeps apart from a sensed neighbour it has
        no prediction of; the soft penalty takes non-neighbours only): one vectorised
        distance matrix per tick instead of N^2 scalar hypot calls."""
        pos = np.array([self.states[i][:2] for i in self.ids])
        d = np.hypot(pos[None, :, 0] - pos[:, None, 0], pos[None, :, 1] - pos[:, None, 1])
        near = d <= self.sc.mpc.traffic_range_m
        ids = self.ids
        sensed: dict[int, list[int]] = {i: [] for i in ids}
        for r, c in zip(*(index.tolist() for index in np.nonzero(near))):  # row-major order
            if r != c:
                sensed[ids[r]].append(ids[c])
        return sensed

    def _apply(self, k: int) -> None:
        """Apply the answers of tick ``k`` (a UAV that did not answer flies its stored
        plan), record the tick and integrate the true states over [t, t + Ts)."""
        sc = self.sc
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
                rec.plan = msg.plan
                rec.tracker_claim = msg.tracker
                control = np.asarray(msg.control, dtype=float)
                self.telemetry.answer(k, i, msg)
            else:
                age = k - rec.plan_tick
                if rec.plan is not None and age < len(rec.plan):
                    control = np.asarray(rec.plan[age], dtype=float)
                else:
                    control = np.zeros(2)
                self.telemetry.missed(k, i)
            applied[i] = control
            if rec.tracker_claim:
                trackers.append(i)
                if rec.last is not None and rec.last.target is not None:
                    tracker_s = rec.last.target.s
            with stage("recorder"):
                rows.append(self.telemetry.tick_row(k, i, self.states[i], control,
                                                    rec.tracker_claim, rec.last, msg))
        with stage("recorder"):
            self.telemetry.tick_done(k, rows, trackers, tracker_s, self._last_messages())
        wind = self.env.wind_now()
        self._log_environment(k, wind)
        for i in self.ids:
            self.states[i] = advance_true_state(sc, self.states[i], applied[i], self.rng,
                                                wind.get(i))
        self.env.wind_step(self.states)
        if not self.watched and self.snapshot_key is None:
            return  # nobody can ask for the snapshot of this tick
        with stage("snapshot"):
            self._snapshot_source = self.telemetry.snapshot_source(
                k, self.states, self._snapshot_uavs(k),
                link_quality=self.env.edge_quality() if self.env.radio is not None else {},
                wind_mps={i: (float(w[0]), float(w[1])) for i, w in wind.items()})
            self._snapshot = None
            if self.snapshot_key is not None:  # a view in another process asks every tick
                payload = self.snapshot_now().encode()
                asyncio.get_running_loop().create_task(
                    self.transport.publish(self.snapshot_key, payload, sent_tick=k)
                )

    def snapshot(self) -> WorldSnapshot | None:
        """The run as a view sees it after the last tick served (None before the first),
        built on the first call after each tick."""
        if self._snapshot is None and self._snapshot_source is not None:
            self._snapshot = self.telemetry.snapshot(self._snapshot_source, self.paused)
        return self._snapshot

    def snapshot_now(self) -> WorldSnapshot:
        """:meth:`snapshot`, after at least one tick."""
        snap = self.snapshot()
        assert snap is not None, "no tick served yet"
        return snap

    def _log_environment(self, k: int, wind: dict[int, np.ndarray]) -> None:
        """Every :data:`LINK_QUALITY_PERIOD_S` with radio or wind: a ``link_quality`` event
        (the formation links' mean chance of loss over the last seconds, the wind at each UAV)."""
        if self.env.radio is None and not wind:
            return
        if k % max(1, int(round(LINK_QUALITY_PERIOD_S / self.sc.run.ts_s))):
            return
        fields: dict[str, Any] = {}
        if self.env.radio is not None:
            fields["loss"] = self.env.edge_quality()
        if wind:
            fields["wind_mps"] = {str(i): [round(float(w[0]), 4), round(float(w[1]), 4)]
                                  for i, w in wind.items()}
        self.telemetry.event("link_quality", k, **fields)

    def _last_messages(self) -> dict[int, ControlMsg | None]:
        return {i: r.last for i, r in self.records.items()}

    def _snapshot_uavs(self, k: int) -> dict[int, UavPart]:
        """The world's part of each UAV's snapshot entry after tick ``k`` (the telemetry
        adds the state and its counts)."""
        return {
            i: UavPart(tracker=rec.tracker_claim, alive=rec.alive,
                       down=self.faults.down(i, k) if self.faults else False,
                       last=rec.last, lost=self._lost_neighbours(rec.last))
            for i, rec in self.records.items()
        }

    def _lost_neighbours(self, last: ControlMsg | None) -> list[int]:
        """Neighbours this UAV last reported silent longer than ``mpc.neighbour_lost_age_s``."""
        limit = self.sc.mpc.neighbour_lost_age_s
        if last is None or limit is None:
            return []
        ts = self.sc.run.ts_s
        return sorted(int(j) for j, age in last.neighbour_age_ticks.items() if age * ts > limit)
