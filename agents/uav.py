"""The UAV agent: one asyncio task (or one OS process) per UAV.

Each tick it receives its true state from the world, releases the neighbour messages due
(its transport's tick gate, ``Transport.advance_to``), evaluates its triggers and solves off
the loop thread when one fires, then publishes its prediction (to its neighbours' subscriptions) and its control
(to the world). It subscribes only to its neighbours' predictions. The code is the same
whatever the transport: in-memory, or Zenoh in one process or many.
"""

from __future__ import annotations

import asyncio
import bisect
import concurrent.futures
import dataclasses
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from pydantic import ValidationError

from agents.coordination import Coordination
from agents.receipts import Board, ReleaseDigest, board_of, heard
from agents.roles import agent_role
from swarm_async.build import agent_rng
from swarm_async.controller import Decision, Observation, OthersTable
from swarm_async.controllers import make_controller
from swarm_async.publish import (
    LastPublished,
    PublishConfig,
    PublishInputs,
    Recovery,
    decide_publish,
)
from swarm_async.scenario import Scenario
from swarm_async.stage_clock import count, stage
from transport.base import ArrivalsView, Delivery, Transport
from transport.keys import (
    control_key,
    liveliness_key,
    prediction_key,
    prediction_keys,
    world_key,
    world_state_key,
)
from transport.messages import (
    ByeMsg,
    ControlMsg,
    HandoverNote,
    HeartbeatMsg,
    IdleMsg,
    LinkCounts,
    MessageCountsWire,
    MessageRejected,
    prediction_header,
    PredictionMsg,
    RequestInfo,
    RequestMsg,
    StateMsg,
    TargetInfo,
    TrafficCountsWire,
    Wire,
    decode,
    encode,
    encode_prediction,
    encode_validated,
)
from transport.receipt_hub import ReleasedBatch

#: TrafficCountsWire field prefix of each kind of message a UAV broadcasts
_TRAFFIC_NAME: dict[type, str] = {PredictionMsg: "prediction", HeartbeatMsg: "heartbeat", RequestMsg: "request",
                 IdleMsg: "marker"}
#: (kind of message, "sent" / "received") -> its two TrafficCountsWire fields (messages, bytes)
_TRAFFIC_KEYS: dict[tuple[type, str], tuple[str, str]] = {
    (kind, direction): (f"{name}s_{direction}", f"{name}_bytes_{direction}")
    for kind, name in _TRAFFIC_NAME.items() for direction in ("sent", "received")
}


@dataclass
class AgentCounters:
    sent: int = 0
    received: int = 0
    rejected: int = 0
    stale: int = 0
    aged: int = 0  # predictions older than this agent's tick by more than the horizon


#: an agent takes a release from the process's board when it hears at least this many
#: other UAVs (fewer: digesting and tabling a release costs more than it saves)
BOARD_MIN_OTHERS = 16


class UavAgent:
    """One UAV over any :class:`Transport` (in a run, the impaired transport of this receiver:
    its tick gate, arrival notices and link counters are those of the Transport interface)."""

    def __init__(
        self,
        scenario: Scenario,
        uav: int,
        transport: Transport,
        run_id: str,
        executor: concurrent.futures.Executor | None = None,
        *,
        incarnation: int = 0,
        join_target: TargetInfo | None = None,
        frozen: Callable[[int], bool] | None = None,
    ) -> None:
        """``incarnation``: 0 at the first start, counted up by the world at each rejoin
        (its messages then supersede the older incarnation's); ``join_target``: the freshest
        virtual target the world knows, for an agent joining a run already under way;
        ``frozen``: the ticks of this UAV's scheduled pause, whose states it never answers
        (its process, stopped by SIGSTOP, finds them queued when woken: dropped, as the
        agent of one process never handled them, so the run logs what memory does)."""
        self.frozen = frozen
        self.scenario = scenario
        self.incarnation = incarnation
        self.uav = uav
        self.transport = transport
        self.run_id = run_id
        self.executor = executor
        self.controller = make_controller(uav, scenario, agent_rng(scenario, uav))
        self.neighbour_ids = scenario.neighbours(uav)
        # every other UAV's predictions are heard (for separation); neighbours' also shape
        # the formation
        self.other_ids = [j for j in scenario.uav_ids if j != uav and j not in self.neighbour_ids]
        self._other_set = frozenset(self.other_ids)
        self._neighbour_set = frozenset(self.neighbour_ids)
        # the UAVs whose predictions are not this UAV's others: itself and its neighbours
        self._not_others = (self.uav, *self.neighbour_ids)
        self._not_other_set = frozenset(self._not_others)
        # the index of the next release of the process's board this agent takes (None: it
        # has taken something else, so the board's verdicts are not its own)
        self._board_next: int | None = 0 if len(self.other_ids) >= BOARD_MIN_OTHERS else None
        self._board: Board | None = None  # the board of the releases it takes
        self.coord = Coordination.of(scenario, uav)
        if join_target is not None:
            self.coord._consider_target(join_target)
        self.counters = AgentCounters()
        self.rejections: list[str] = []
        # newest tick whose prediction reached this host from each UAV (pre-impairment)
        self.arrived: dict[int, int] = {j: -1 for j in [*self.neighbour_ids, *self.other_ids]}
        self._heard_keys = prediction_keys(self.run_id, list(self.arrived))
        self._own_key = prediction_key(self.run_id, uav)
        self._arrivals_view: ArrivalsView | None = None  # the process's, when shared
        self._states: asyncio.Queue[StateMsg | ByeMsg] = asyncio.Queue()
        self._arrival = asyncio.Event()
        self._waiting = False  # in the lockstep wait: an arrival sets _arrival
        self._seq = 0
        self._last_tick = -1  # newest tick answered
        self._handled_tick = -1  # newest tick handled (a pause's ticks are not)
        self._pending_detections: list[int] = []
        self._detected_now: list[int] = []  # obstacles the world's state message showed
        self._pending_handovers: list[HandoverNote] = []
        self.max_bytes = scenario.network.max_message_bytes
        self._horizon = scenario.mpc.horizon
        self.ready = asyncio.Event()  # set once subscribed and alive (a restart waits on it)
        self.last_tick: int | None = None  # the last tick this agent answered
        net = scenario.network
        self.publish_cfg = PublishConfig(
            mode=net.publish,
            drift_m=net.publish_drift_m,
            heartbeat_ticks=net.heartbeat_ticks,
            speed_weight_s=scenario.trigger.state_error_speed_weight_s,
            heading_weight_m=scenario.trigger.state_error_heading_weight_m,
            sync_markers=scenario.clock.mode == "lockstep",
            ts=scenario.run.ts_s,
        )
        self.last_published: LastPublished | None = None
        self.recovery = Recovery()
        self._requested = False  # a neighbour asked for this UAV's current prediction
        self.traffic: dict[str, int] = dict.fromkeys(
            (k for k in TrafficCountsWire.model_fields
             if k not in ("reasons", "recovery_requests", "recovered")), 0
        )
        self.publish_reasons: dict[str, int] = {}
        self._transport_rejected: dict[str, int] = {}  # the transport's drops, noted so far

    # -- receive (loop thread, never blocks) -------------------------------------------

    def _reject(self, exc: MessageRejected) -> None:
        self.counters.rejected += 1
        self.rejections.append(f"{exc.reason}: {exc.detail}")

    def _on_state(self, delivery: Delivery) -> None:
        with stage("receive_decode"):
            self._receive_state(delivery)

    def _receive_state(self, delivery: Delivery) -> None:
        msg: StateMsg | ByeMsg
        try:
            if delivery.key.endswith("/bye"):
                msg = decode(ByeMsg, delivery.payload, key=delivery.key, run_id=self.run_id,
                             max_bytes=self.max_bytes)
            else:
                state = decode(StateMsg, delivery.payload, key=delivery.key, run_id=self.run_id,
                               max_bytes=self.max_bytes)
                if state.uav != self.uav:
                    raise MessageRejected("sender-mismatch", f"state for UAV {state.uav}")
                if state.link_loss:  # [network.radio]: the link-quality input of this tick
                    self.transport.set_link_loss(state.tick, state.link_loss)
                msg = state
        except MessageRejected as exc:
            self._reject(exc)
            return
        self._states.put_nowait(msg)

    def _on_neighbour_arrival(self, sender: int, sent_tick: int | None) -> None:
        """Notes every neighbour prediction that reached this host (lost, held or delivered
        by the impairment layer), for the lockstep wait."""
        newest = self.arrived.get(sender)
        if newest is not None and sent_tick is not None:
            if sent_tick > newest:
                self.arrived[sender] = sent_tick
            if self._waiting:  # else nobody waits (the wait clears the event first)
                self._arrival.set()

    def _count(
        self, msg: PredictionMsg | HeartbeatMsg | RequestMsg | IdleMsg, direction: str, size: int
    ) -> None:
        self._count_kind(type(msg), direction, size)

    def _count_kind(self, kind: type, direction: str, size: int) -> None:
        messages, payload_bytes = _TRAFFIC_KEYS[kind, direction]
        self.traffic[messages] += 1
        self.traffic[payload_bytes] += size

    def _on_predictions(self, deliveries: Sequence[Delivery]) -> None:
        """Everything the other UAVs broadcast: predictions, and with ``on_event`` also
        heartbeats, requests and lockstep markers (swarm_async/publish.py), a tick's worth
        at a time (the transport's batches), in the order they were released."""
        with stage("receive_decode"):
            digest = self._board_digest(deliveries)
            if digest is not None and digest.only_predictions:
                self._take_digest(deliveries, digest)
                return
            self._receive_each(deliveries)

    def _board_digest(self, deliveries: Sequence[Delivery]) -> ReleaseDigest | None:
        """The process's digest of ``deliveries`` when this agent holds what the board held
        before it (agents.receipts.Board; then the digest's verdicts are this agent's),
        None otherwise (and from then on)."""
        expected = self._board_next
        if expected is None:
            return None
        release = deliveries.release if isinstance(deliveries, ReleasedBatch) else None
        board = None if release is None else board_of(release, self.run_id, self.max_bytes,
                                                       self._horizon)
        digest = None if board is None or release is None else board.digest(release)
        if digest is None or board is None or release is None:
            self._board_next = None
            return None
        # this agent's batch is the release less the copies on its own key (it listens to
        # every other UAV), and it took the board's releases before, or only ones of its own
        if (len(deliveries) != len(release.deliveries) - digest.on_key.get(self.uav, 0)
                or (expected != digest.index
                    and not board.skipped_only(expected, digest.index, self.uav))):
            self._board_next = None
            return None
        self._board_next = digest.index + 1
        self._board = board
        return digest

    def _others_table(self) -> OthersTable | None:
        """The others as the board's table, when what this agent holds is what the board
        holds now (it took the board's last release), else None."""
        board = self._board
        if board is None or self._board_next is None or self._board_next != board.taken:
            return None
        return board.table(self._not_others)

    def _take_digest(self, deliveries: Sequence[Delivery], digest: ReleaseDigest) -> None:
        """:meth:`_receive_each` of a release of checked predictions only, from the board's
        digest: the other UAVs' newest predictions taken in at once, counted as each would
        have been; the neighbours' (and nothing of this UAV's own) one by one."""
        coord, counters, traffic = self.coord, self.counters, self.traffic
        by_sender = digest.by_sender
        count, newer, payload_bytes = digest.count, digest.newer, digest.payload_bytes
        limit = self._last_tick - self._horizon  # a tick below it: aged (_note_aged's)
        aged = digest.aged(limit)
        excluded = [j for j in self._not_others if j in by_sender]
        for j in excluded:
            items = by_sender[j]
            count -= items.count
            newer -= items.newer
            payload_bytes -= items.payload_bytes
            aged -= sum(1 for t in items.ticks if t < limit)
        # what it held was the board's before this release (it took each of them), so
        # what it holds now is the board's after it (less its neighbours and itself)
        coord.hold_others(digest.predictions_after, digest.orders_after, self._not_other_set)
        counters.aged += aged
        traffic["predictions_received"] += count
        traffic["prediction_bytes_received"] += payload_bytes
        counters.received += newer
        counters.stale += count - newer
        assert isinstance(deliveries, ReleasedBatch)
        release = deliveries.release
        run_id, max_bytes, horizon = self.run_id, self.max_bytes, self._horizon
        for j in excluded:
            if j == self.uav:
                continue
            for position in by_sender[j].positions:  # a neighbour's, as _receive_each would
                delivery = release.deliveries[position]
                said = heard(delivery, run_id, max_bytes, horizon)
                assert said.message is not None
                self._receive_broadcast(said.message, len(delivery.payload))

    def _receive_each(self, deliveries: Sequence[Delivery]) -> None:
        """:meth:`_on_predictions` one delivery at a time."""
        run_id, max_bytes, horizon = self.run_id, self.max_bytes, self._horizon
        others, counters, traffic = self._other_set, self.counters, self.traffic
        receive_other = self.coord.receive_other
        for delivery in deliveries:
            said = heard(delivery, run_id, max_bytes, horizon)
            msg = said.message
            if msg is None:
                assert said.rejected is not None
                self._reject(said.rejected)
                continue
            prediction = said.prediction
            if prediction is not None and prediction.uav in others:
                # the common case (N - 1 - neighbours of them per tick): another UAV's
                # prediction, what _receive_broadcast does for it, without its calls
                if self._last_tick - prediction.tick > horizon:
                    counters.aged += 1  # _note_aged's
                traffic["predictions_received"] += 1
                traffic["prediction_bytes_received"] += len(delivery.payload)
                if receive_other(prediction, said.order):  # type: ignore[arg-type]
                    counters.received += 1
                else:
                    counters.stale += 1
                continue
            self._receive_broadcast(msg, len(delivery.payload))

    def _receive_broadcast(self, msg: Wire, size: int) -> None:
        """One decoded broadcast of a neighbour (or another UAV's, not a prediction)."""
        assert isinstance(msg, (PredictionMsg, HeartbeatMsg, RequestMsg, IdleMsg))
        if isinstance(msg, PredictionMsg):
            self._note_aged(msg)
        if msg.sender in self._other_set:
            # not a neighbour: its prediction keeps the two apart, nothing else is used
            self._count(msg, "received", size)
            if isinstance(msg, PredictionMsg):
                # received and used (for separation), like a neighbour's: ``received`` and
                # ``dropped`` both count every UAV heard
                if self.coord.receive_other_prediction(msg):
                    self.counters.received += 1
                else:
                    self.counters.stale += 1
            return
        if msg.sender not in self._neighbour_set:
            self._reject(MessageRejected("sender-mismatch", f"UAV {msg.sender} is no neighbour"))
            return
        self._count(msg, "received", size)
        if not isinstance(msg, IdleMsg) and any(r.uav == self.uav for r in msg.requests):
            self._requested = True
        if isinstance(msg, HeartbeatMsg):
            self.recovery.on_heartbeat(msg.sender, msg.seq)
            return
        if not isinstance(msg, PredictionMsg):
            return
        self.recovery.on_prediction(msg.sender, msg.seq)
        if self.coord.receive_prediction(msg):
            self.counters.received += 1
            new = self.coord.learn_obstacles(msg.obstacles)
            self._pending_detections += new
        else:
            self.counters.stale += 1

    def _note_aged(self, msg: PredictionMsg) -> None:
        """Count (as ``late``) a prediction stamped more than the horizon before the newest
        tick this agent answered: every state in it lies in the past (a sender's clock far
        behind, or a message held that long), so it is only extrapolated. Still used."""
        if self._last_tick - msg.tick > self.scenario.mpc.horizon:
            self.counters.aged += 1

    # -- main loop ---------------------------------------------------------------------

    async def run(self) -> None:
        """Serve ticks until the world says bye."""
        t = self.transport
        subs = [await t.subscribe(world_state_key(self.run_id, self.uav), self._on_state)]
        subs.append(await t.subscribe(world_key(self.run_id, "bye"), self._on_state))
        t.watch_arrivals(self._on_neighbour_arrival)
        subs.append(await t.subscribe_batches(list(self._heard_keys), self._on_predictions))
        # the process's table of the newest arrivals, when it keeps one for this agent:
        # read at the lockstep wait instead of a notice per arrival here
        self._arrivals_view = t.shared_arrivals()
        role = agent_role(self.uav, self.incarnation)
        token = await t.declare_liveliness(liveliness_key(self.run_id, role))
        self.ready.set()
        try:
            while True:
                msg = await self._states.get()
                if isinstance(msg, ByeMsg) or msg.final:
                    return
                # a backlog means we fell behind (realtime): answer only the newest state
                while not self._states.empty():
                    nxt = self._states.get_nowait()
                    if isinstance(nxt, ByeMsg) or nxt.final:
                        return
                    msg = nxt
                if msg.tick <= self._last_tick:
                    continue  # a state sent again to a (re)joining agent: answered already
                self._last_tick = msg.tick
                if self.frozen is not None and self.frozen(msg.tick):
                    continue  # a tick of its pause: no answer, no clock advanced
                await self.handle_tick(msg)
        finally:
            token.close()
            for s in subs:
                s.close()

    async def _await_neighbours(self, tick: int, resumed: Sequence[int] = ()) -> None:
        """Lockstep: wait (bounded) until each neighbour's tick-1 prediction has arrived."""
        if self.scenario.clock.mode != "lockstep" or tick == 0:
            return
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.scenario.clock.deadline_s / 2
        # only wait for neighbours that kept pace up to the last tick this agent handled (a
        # dead one is not waited for). After a pause that is the tick before it: a process
        # woken by SIGCONT has not yet taken in the predictions queued while it was stopped,
        # which an agent paused in one process took in as they came
        since = tick - 1 if self._handled_tick < 0 else min(tick - 1, self._handled_tick)
        view = self._arrivals_view
        # newest sent tick arrived per heard UAV: the process's table (key -> newest), read
        # by key, or this agent's own (told of each arrival)
        newest: Callable[[Any, int], int]
        heard: list[Any]
        # and for the UAVs the world says are back this tick (they answered the last tick,
        # after a pause or a restart): their newest is older than since - 1
        back = [j for j in resumed if j != self.uav and j in self.arrived]
        late: list[Any]
        if view is not None:
            newest, heard = cast(Callable[[Any, int], int], view.get), self._heard_keys
            late = [prediction_key(self.run_id, j) for j in back]
            # nothing to wait for unless some heard key's newest lies in [since - 1,
            # tick - 1) (the common case at every tick). The view counts its keys by
            # newest tick: none there but this UAV's own key settles it at once (a heard key
            # not in the view, newest -1, lies below since - 1 >= 0); else the heard keys'
            # sorted newest ticks say (C loops)
            if since >= 1:
                own = newest(self._own_key, -1)
                maybe = view.count_newest_between(since - 1, tick - 1) - (
                    since - 1 <= own < tick - 1)
                settled = maybe == 0
            else:
                settled = False
            if not settled:
                values = sorted(map(newest, heard, itertools.repeat(-1)))
                first = bisect.bisect_left(values, since - 1)
                settled = first == len(values) or values[first] >= tick - 1
            if settled and all(newest(k, -1) >= tick - 1 for k in late):
                return
        else:
            newest, heard = cast(Callable[[Any, int], int], self.arrived.get), list(self.arrived)
            late = back
        expected = [k for k in heard if newest(k, -1) >= since - 1]
        if late:
            have = set(expected)
            expected += [k for k in late if k not in have]
        try:
            while any(newest(k, -1) < tick - 1 for k in expected):
                remaining = deadline - loop.time()
                if remaining <= 0:
                    return
                self._arrival.clear()
                self._waiting = True
                if view is not None:
                    self.transport.nudge_on_arrival(self._arrival.set)
                try:
                    await asyncio.wait_for(self._arrival.wait(), remaining)
                except TimeoutError:
                    return
                finally:
                    self._waiting = False
        finally:
            if view is not None:
                self.transport.nudge_on_arrival(None)

    async def handle_tick(self, msg: StateMsg) -> None:
        tick = msg.tick
        await self._await_neighbours(tick, msg.resumed)
        self._handled_tick = tick
        with stage("receive_decode"):  # held neighbour messages released now
            self.transport.advance_to(tick)
        with stage("tick_observe"):
            obs = self._observe(tick, msg)
        # the problem and the triggers here; only the solve (the compiled kernel, which
        # releases the GIL) goes to the solver threads: no hand-over of the GIL for the rest
        prepared = self.controller.prepare(obs)
        solution = None
        if prepared.solve_needed:
            loop = asyncio.get_running_loop()
            solution = await loop.run_in_executor(self.executor, self.controller.solve_prepared,
                                                  prepared)
        decision = self.controller.finish(prepared, solution)
        with stage("publish"):
            await self._answer(tick, obs, decision)

    def _observe(self, tick: int, msg: StateMsg) -> Observation:
        """What this UAV knows at ``tick`` (the tracker role and target decided now)."""
        state = np.asarray(msg.state, dtype=float)
        detected = self.coord.learn_obstacles(msg.obstacles)
        new_obstacles = detected + self._pending_detections
        self._pending_detections = []
        is_tracker, changed, notes = self.coord.begin_tick(tick, state)
        self._pending_handovers += [HandoverNote(**n) for n in notes]
        stored = self.controller.stored
        if (self.last_tick is not None and tick - self.last_tick > 1 and stored is not None
                and tick - stored.tick >= self.scenario.mpc.horizon):
            # woken after missed ticks (a pause) with a plan older than its horizon: never
            # replay it; solve afresh from the measured state
            self.controller.stored = None
        self.last_tick = tick
        partners, lost_traffic = self._partners(tick)
        obs = Observation(
            tick=tick,
            state=state,
            neighbours=partners,
            path=self.coord.path,
            target=self.coord.current_target(tick),
            is_tracker=is_tracker,
            obstacles=tuple(self.coord.obstacles.values()),
            others=self.coord.others_now(),
            others_table=self._others_table(),
            traffic={**{t.uav: np.asarray(t.state, dtype=float) for t in msg.traffic},
                     **lost_traffic},
            new_obstacle=bool(new_obstacles),
            tracker_changed=changed,
            detours=self.coord.detours,
        )
        self._detected_now = detected
        return obs

    async def _answer(self, tick: int, obs: Observation, decision: Decision) -> None:
        """Publish this tick's prediction (or marker) and the control to the world."""
        is_tracker, detected = obs.is_tracker, self._detected_now
        state = obs.state
        if is_tracker:
            self.coord.own_target(decision.next_target)
        # seq never below the tick: a restarted agent (a new incarnation, seq from 0) is not
        # taken for stale by neighbours that kept its predecessor's numbers
        self._seq = max(self._seq, tick)
        await self._publish(tick, state, decision, is_tracker)
        counters = self._network_counters(tick)
        guidance = decision.guidance
        shown_target = obs.target
        known = self.coord.target_info()
        try:  # validated, so the whole message is (encode_validated)
            target = TargetInfo(s=shown_target.s, speed=decision.next_target.speed, tick=tick,
                                owner=known.owner, epoch=known.epoch)
            validated = True
        except ValidationError:  # sent as it is, for the world to reject as it always did
            target = known.model_copy(
                update={"s": shown_target.s, "speed": decision.next_target.speed, "tick": tick})
            validated = False
        control = ControlMsg(
            run_id=self.run_id,
            sender=self.uav,
            tick=tick,
            control=tuple(decision.control.tolist()),
            plan=[tuple(r) for r in decision.plan.remaining_controls(tick).tolist()],
            solved=decision.solved,
            fired=list(decision.fired),
            cost=decision.cost,
            solve_ms=decision.solve_ms,
            tracker=is_tracker,
            target=target,
            on_arc=self.coord.path.at(shown_target.s)[3],
            distance_to_target=None if guidance is None else guidance.distance,
            desired_distance=None if guidance is None else guidance.desired_distance,
            counters=counters,
            link_counts=(None if self.scenario.network.radio is None else
                         LinkCounts(**self.transport.sender_side_sent_before(tick))),
            traffic=TrafficCountsWire(
                **self.traffic, recovery_requests=self.recovery.asked,
                recovered=self.recovery.answered, reasons=dict(sorted(self.publish_reasons.items())),
            ),
            neighbour_age_ticks={
                str(j): tick - p.tick for j, p in sorted(self.coord.neighbours.items())
            },
            handovers=self._pending_handovers,
            detected=detected,
            rejections=self.rejections[-5:],
            violation_m=decision.violation_m,
            fallback=decision.fallback,
            incarnation=self.incarnation,
        )
        self._pending_handovers = []
        self.rejections = []
        payload = encode_validated(control) if validated else encode(control)
        count("control_messages")
        count("control_bytes", len(payload))
        await self.transport.publish(control_key(self.run_id, self.uav), payload, sent_tick=tick)

    def _partners(self, tick: int) -> tuple[dict, dict[int, np.ndarray]]:
        """The neighbour predictions used as formation partners, and the lost neighbours
        (newest prediction older than ``mpc.neighbour_lost_age_s``) as traffic: their last
        prediction extrapolated to ``tick``, kept apart only."""
        neighbours = dict(self.coord.neighbours)
        limit = self.scenario.mpc.neighbour_lost_age_s
        if limit is None:
            return neighbours, {}
        ts = self.scenario.run.ts_s
        lost = {j: p for j, p in neighbours.items() if (tick - p.tick) * ts > limit}
        traffic = {j: p.states_at(np.array([tick]), ts)[0] for j, p in lost.items()}
        return {j: p for j, p in neighbours.items() if j not in lost}, traffic

    def _lease_state(self, tick: int) -> tuple:
        """What a neighbour may need to hear of this UAV's leases (changes => publish)."""
        own = sorted(
            (l.info.lease_id, l.acked, l.confirmed, l.abandoned, l.revoked,
             l.info.start <= tick < l.info.end)
            for l in self.coord.owned_leases.values()
        )
        held = sorted(
            (l.info.lease_id, l.acked, l.confirmed, l.aborted, l.info.start <= tick < l.info.end)
            for l in self.coord.held_leases.values()
        )
        return (tuple(own), tuple(held))

    async def _publish(
        self, tick: int, state: np.ndarray, decision: Decision, is_tracker: bool
    ) -> None:
        """Send this tick's message: what :func:`swarm_async.publish.decide_publish` says."""
        leases = self.coord.outgoing_leases(tick)
        target = self.coord.target_info()
        obstacles = frozenset(self.coord.obstacles)
        lease_state = self._lease_state(tick) if self.publish_cfg.mode == "on_event" else ()
        choice = decide_publish(
            PublishInputs(
                tick=tick, solved=decision.solved, state=state, tracker=is_tracker,
                obstacles=obstacles, lease_state=lease_state, lease_messages=bool(leases),
                target_s=target.s, target_tick=target.tick, requested=self._requested,
                has_requests=bool(self.recovery.wanted),
            ),
            self.last_published,
            self.publish_cfg,
        )
        if choice.kind == "none":
            return
        requests = []
        if choice.kind in ("prediction", "heartbeat", "request"):
            requests = [RequestInfo(uav=j, seq=q) for j, q in self.recovery.take_requests().items()]
        run_id, me = self.run_id, self.uav
        msg: PredictionMsg | HeartbeatMsg | RequestMsg | IdleMsg
        payload: bytes | None = None
        if choice.kind == "prediction":
            # the frame straight from the states array behind the validated header (the
            # bytes of encode(PredictionMsg(...)))
            # (its parts this agent's validated models: not validated again, prediction_header)
            payload = encode_prediction(prediction_header(
                run_id=run_id, sender=me, tick=tick, seq=self._seq,
                tracker=is_tracker, target=target, obstacles=self.coord.obstacle_infos(),
                leases=leases, requests=requests, incarnation=self.incarnation,
            ), decision.predicted_states)
            kind: type = PredictionMsg
            self.last_published = LastPublished(
                seq=self._seq, tick=tick, states=decision.predicted_states, tracker=is_tracker,
                obstacles=obstacles, lease_state=lease_state, target_s=target.s,
                target_speed=target.speed, target_tick=target.tick, last_message_tick=tick,
            )
            self._seq += 1
            self._requested = False
            self.counters.sent += 1
            if self.publish_cfg.mode == "on_event":
                for reason in choice.reasons:
                    self.publish_reasons[reason] = self.publish_reasons.get(reason, 0) + 1
        elif choice.kind == "heartbeat":
            assert self.last_published is not None
            msg = HeartbeatMsg(run_id=run_id, sender=me, tick=tick, seq=self.last_published.seq,
                               requests=requests)
            self.last_published = dataclasses.replace(self.last_published, last_message_tick=tick)
        elif choice.kind == "request":
            msg = RequestMsg(run_id=run_id, sender=me, tick=tick, requests=requests)
        else:
            msg = IdleMsg(run_id=run_id, sender=me, tick=tick)
        if payload is None:
            payload = encode(msg)
            kind = type(msg)
        self._count_kind(kind, "sent", len(payload))
        count("broadcast_messages")
        count("broadcast_bytes", len(payload))
        await self.transport.publish(prediction_key(self.run_id, self.uav), payload, sent_tick=tick)

    def _network_counters(self, tick: int) -> MessageCountsWire:
        """Message counters as of this tick, over every UAV heard (every other UAV, since
        0a6b1a7): ``received`` the predictions received and used, ``dropped`` the lost messages
        sent before ``tick`` (those sent at ``tick`` may or may not have arrived yet);
        ``rejected`` includes what the transport's checks dropped (transport.auth), each
        reason's new drops also noted in ``rejections``."""
        late = self.transport.late_count()
        dropped_by_checks = self.transport.rejected_counts()
        if dropped_by_checks != self._transport_rejected:
            for reason, total in sorted(dropped_by_checks.items()):
                new = total - self._transport_rejected.get(reason, 0)
                if new > 0:
                    self.rejections.append(f"{reason}: {new} messages dropped by the transport")
            self._transport_rejected = dict(dropped_by_checks)
        return MessageCountsWire(
            sent=self.counters.sent,
            received=self.counters.received,
            dropped=self.transport.lost_sent_before(tick),
            late=late + self.counters.stale + self.counters.aged,
            rejected=self.counters.rejected + sum(dropped_by_checks.values()),
        )
