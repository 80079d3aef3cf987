"""What one UAV knows of the others, and the loss-proof tracker handover (leases).

No I/O and no asyncio: the agent feeds it the messages it received and asks it, each tick,
whether this UAV is the tracker, which virtual target and path to use, and which lease
messages to piggyback on its next prediction.

Handover by lease (DESIGN.md section 2, issue "obstacle avoidance"; docs/architecture.md):
only the default tracker hands the role away, and only for an obstacle detour. It offers UAV
B a lease [start, end) with start a margin ahead; B acknowledges every tick until start. The
owner commits only if an ack sent at least ``margin`` ticks before start (tick + 1 <= start
- margin) reached it before it decides, at start - margin + 1: committed, it stops tracking
at start and sends confirms until start; otherwise it abandons the offer, keeps the role and
sends aborts until start. The holder takes the role at start unless the lease is aborted:
it does if it received a confirm, or sent an ack the owner could still commit on (sent by
start - margin - 1 and, delayed as much as the least delayed lease message of the owner,
there before the owner decides), and heard no abort (presumed commit). At end the role
returns to the owner with no message at all.

Why the holder presumes the commit (issue 18): no finite exchange over a lossy link makes
both sides sure of the decision (the two generals), so one side must act without knowing,
and the only choice is which loss it survives. Before, the holder took the role only with a
confirm, so a committed lease whose every confirm was lost in one burst left ticks with no
tracker (generated seeds 2 and 11, bursty 0.3). Now a lost burst of confirms changes
nothing; the holder is wrong only if the owner abandoned although the holder had acked in
time (every such ack lost) and every one of the ``margin - 1`` aborts was lost too: two
bursts on the two directions of the link. That leaves two trackers, never none, and only
until the holder hears an abort or a prediction of the owner that says "tracker" for a tick
inside the lease: the holder then stands down (the owner's decision stands). A holder that
never acked in time knows the owner cannot have committed and does not take the role.

The zero-tracker case left is a holder that lost the lease (a restart): the owner sees it,
since a prediction of the holder for a tick inside the lease that says "not tracker" (the
holder decides once, at start, so it will never take the role under this lease) revokes the
lease, and the owner tracks again from the next tick. The world logs every tick's tracker
count.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from agents.receipts import Without
from swarm_async.controller import NeighbourPrediction
from swarm_async.obstacles import (
    DetourHeading,
    ObstacleGeometryError,
    apply_detours,
    detour_headings,
    nearest_uav_to_line_of_travel,
)
from swarm_async.paths import VirtualPath
from swarm_async.build import guidance_params, initial_state, nominal_path
from swarm_async.scenario import Obstacle, Scenario, once_per_scenario
from swarm_async.vtg import GuidanceParams, VirtualTarget, anchored_target, initial_target
from transport.messages import LeaseInfo, ObstacleInfo, PredictionMsg, StateRows, TargetInfo


def _states_array(msg: PredictionMsg) -> np.ndarray:
    """A prediction's states as a float64 array (shape (Np+1, 4)): a decoded message's own
    read-only array (what numpy.asarray gives for it), without the array protocol's call."""
    states = msg.states
    if type(states) is StateRows:
        return states.array
    return np.asarray(states, dtype=float)


def obstacle_info(obstacle: Obstacle) -> ObstacleInfo:
    """The wire form of an obstacle (what the world senses and UAVs gossip)."""
    return ObstacleInfo(id=obstacle.id, center=obstacle.center_m, radius=obstacle.radius_m,
                        safe_distance=obstacle.safe_distance_m)


def obstacle_of(info: ObstacleInfo) -> Obstacle:
    """The scenario's obstacle from its wire form (validated by the same rules)."""
    return Obstacle(id=info.id, center_m=info.center, radius_m=info.radius,
                    safe_distance_m=info.safe_distance)


def first_free_ticks(start: int, end: int, taken: list[tuple[int, int]]) -> tuple[int, int]:
    """The first part of the ticks [start, end) that no interval [s, e) of ``taken`` covers
    (empty when start >= end)."""
    for s, e in sorted(taken):
        if e <= start or s >= end:
            continue
        if s > start:
            return start, s
        start = e
    return start, end


@dataclass
class Lease:
    info: LeaseInfo
    acked: bool = False  # owner: ack received in time / holder: ack sent
    confirmed: bool = False  # owner: committed / holder: confirm received before start
    messages: int = 0  # lease messages sent or received for it
    abandoned: bool = False  # owner: no ack in time, aborts go out until start
    revoked: bool = False  # owner: the holder was seen not tracking inside the lease
    acked_in_time: bool = False  # holder: sent an ack the owner could still commit on
    owner_delay: int | None = None  # holder: fewest ticks an owner's lease message was late
    aborted: bool = False  # holder: an abort heard, or the owner seen tracking inside the lease
    taken: bool | None = None  # holder: the decision at start (None before start)


@dataclass
class Coordination:
    """Neighbour table, virtual target knowledge, obstacles and leases of one UAV."""

    uav: int
    default_tracker: int
    ts: float
    margin: int
    lead_m: float
    guidance: GuidanceParams
    nominal_path: VirtualPath
    target: VirtualTarget
    target_owner: int
    target_epoch: int = 0
    neighbours: dict[int, NeighbourPrediction] = field(default_factory=dict)
    neighbour_seq: dict[int, int] = field(default_factory=dict)
    neighbour_incarnation: dict[int, int] = field(default_factory=dict)
    neighbour_tracker: dict[int, bool] = field(default_factory=dict)
    # the newest prediction of every other UAV that is no formation neighbour (hard safety:
    # collision coupling is geometry, not the formation graph), by (incarnation, seq): the
    # ``others`` and ``other_order`` properties (held, hold_others: made from tables shared by
    # the agents of a process only when read)
    _others: dict[int, NeighbourPrediction] = field(default_factory=dict, init=False, repr=False)
    _other_order: dict[int, tuple[int, int]] = field(default_factory=dict, init=False,
                                                      repr=False)
    _held_others: tuple[Mapping[int, NeighbourPrediction], Mapping[int, tuple[int, int]],
                        frozenset[int]] | None = field(
        default=None, init=False, repr=False, compare=False)
    obstacles: dict[int, Obstacle] = field(default_factory=dict)
    path: VirtualPath = field(init=False)
    detours: tuple[DetourHeading, ...] = ()  # each detour of ``path`` and the path it cut
    path_problems: list[str] = field(default_factory=list)
    owned_leases: dict[int, Lease] = field(default_factory=dict)  # lease_id -> lease (owner side)
    held_leases: dict[int, Lease] = field(default_factory=dict)  # holder side
    next_lease_id: int = 0
    was_tracker: bool | None = None
    last_tick: int = -1  # the tick of the last begin_tick: deliveries now are for last_tick + 1
    # target_info's last answer and what it was made of: (target, owner, epoch, info)
    _target_info: tuple[VirtualTarget, int, int, TargetInfo] | None = field(
        default=None, init=False, repr=False, compare=False)
    # obstacle_infos' last answer and the obstacle ids it was made of
    _obstacle_infos: tuple[tuple[int, ...], list[ObstacleInfo]] | None = field(
        default=None, init=False, repr=False, compare=False)


    @classmethod
    def of(cls, scenario: Scenario, uav: int) -> Coordination:
        """UAV ``uav``'s coordination at the start of a run: the nominal path, no obstacle
        known, the default tracker owning the target it starts from."""
        path = nominal_path(scenario)
        guidance = guidance_params(scenario)
        return cls(
            uav=uav, default_tracker=scenario.vtg.default_tracker, ts=scenario.run.ts_s,
            margin=scenario.obstacles.handover_margin_ticks,
            lead_m=scenario.obstacles.handover_lead_m, guidance=guidance, nominal_path=path,
            target=_start_target(scenario),
            target_owner=scenario.vtg.default_tracker,
        )

    def __post_init__(self) -> None:
        self.path = self.nominal_path

    # -- inputs ------------------------------------------------------------------------

    def learn_obstacles(self, infos: list[ObstacleInfo]) -> list[int]:
        """Add obstacles; returns the ids that were new (the path is re-planned)."""
        new = []
        for o in infos:
            if o.id not in self.obstacles:
                self.obstacles[o.id] = obstacle_of(o)
                new.append(o.id)
        if new:
            self._replan()
        return new

    def _replan(self) -> None:
        obstacles = sorted(self.obstacles.values(), key=lambda o: o.id)
        try:
            self.path, detours = apply_detours(self.nominal_path, obstacles)
        except ObstacleGeometryError as exc:
            # documented behaviour: unusable geometry keeps the previous path; the
            # obstacle penalty in every UAV's cost still applies
            self.path_problems.append(str(exc))
            return
        self.detours = detour_headings(self.nominal_path, detours)

    @property
    def detour_spans(self) -> dict[int, tuple[float, float]]:
        """Obstacle id -> where its detour arc lies on ``path`` (s_enter, s_arc_end), m."""
        return {span.detour.obstacle_id: (span.detour.s_enter, span.detour.s_arc_end)
                for span in self.detours}

    def receive_prediction(self, msg: PredictionMsg) -> bool:
        """Keep the newest prediction per neighbour by (incarnation, sequence number): a
        restarted neighbour (higher incarnation) supersedes every older sequence number;
        False if stale."""
        newest = self.neighbour_seq.get(msg.sender, -1)
        if msg.incarnation < self.neighbour_incarnation.get(msg.sender, 0):
            return False
        if msg.incarnation > self.neighbour_incarnation.get(msg.sender, 0):
            newest = -1  # a new incarnation counts its sequence numbers from 0 again
        if msg.seq <= newest:
            return False
        self.neighbour_incarnation[msg.sender] = msg.incarnation
        self.neighbour_seq[msg.sender] = msg.seq
        self.neighbours[msg.sender] = NeighbourPrediction(
            msg.sender, msg.tick, _states_array(msg)
        )
        self.neighbour_tracker[msg.sender] = msg.tracker
        if not msg.tracker:
            for lease in self.owned_leases.values():
                if (lease.confirmed and not lease.revoked and lease.info.holder == msg.sender
                        and lease.info.start <= msg.tick < lease.info.end):
                    lease.revoked = True
        else:
            # the owner tracks inside a lease this UAV holds: it did not commit (its aborts
            # were lost) or took the role back; its decision stands, the holder stands down
            for lease in self.held_leases.values():
                if lease.info.owner == msg.sender and lease.info.start <= msg.tick < lease.info.end:
                    lease.aborted = True
        if msg.target is not None:
            self._consider_target(msg.target)
        for info in msg.leases:
            self._receive_lease(info, msg.tick)
        return True

    def hold_others(self, predictions: Mapping[int, NeighbourPrediction],
                    orders: Mapping[int, tuple[int, int]], excluded: frozenset[int]) -> None:
        """From now on the others are ``predictions`` and ``orders`` less the ``excluded`` ids
        (tables shared by the agents of a process and never changed, agents.receipts.Board's):
        held, not copied, until something needs this UAV's own (:attr:`others`,
        :attr:`other_order`, :meth:`receive_other`)."""
        self._held_others = (predictions, orders, excluded)

    def _own_others(self) -> None:
        """This UAV's own tables of the others, made from the held ones if it holds them."""
        held = self._held_others
        if held is not None:
            predictions, orders, excluded = held
            self._others = {j: p for j, p in predictions.items() if j not in excluded}
            self._other_order = {j: o for j, o in orders.items() if j not in excluded}
            self._held_others = None

    @property
    def others(self) -> dict[int, NeighbourPrediction]:
        """Every other UAV's newest prediction, by id (this UAV's own table)."""
        self._own_others()
        return self._others

    @property
    def other_order(self) -> dict[int, tuple[int, int]]:
        """The ``(incarnation, seq)`` order of each of :attr:`others`."""
        self._own_others()
        return self._other_order

    def others_now(self) -> Mapping[int, NeighbourPrediction]:
        """:attr:`others` as they are now, for reading only: a view of the held tables when
        it holds them (nothing copied), else a copy of its own."""
        held = self._held_others
        if held is not None:
            return Without(held[0], held[2])
        return dict(self._others)

    def receive_other_prediction(self, msg: PredictionMsg) -> bool:
        """Keep the newest prediction of a UAV that is no neighbour, for separation only
        (its target, leases and obstacles are not taken: those are the neighbours'
        business); False if stale."""
        return self.receive_other(NeighbourPrediction(msg.sender, msg.tick, _states_array(msg)),
                                  (msg.incarnation, msg.seq))

    def receive_other(self, prediction: NeighbourPrediction, order: tuple[int, int]) -> bool:
        """:meth:`receive_other_prediction` of a message already made into ``prediction``
        (shared by every receiver of a process), its ``(incarnation, seq)`` ``order``."""
        if self._held_others is not None:
            self._own_others()
        sender = prediction.uav
        if order <= self._other_order.get(sender, (-1, -1)):
            return False
        self._other_order[sender] = order
        self._others[sender] = prediction
        return True

    def _consider_target(self, info: TargetInfo) -> None:
        """Adopt a fresher virtual target (newer epoch, then newer tick)."""
        if (info.epoch, info.tick) > (self.target_epoch, self.target.tick):
            self.target = VirtualTarget(info.s, info.speed, info.tick)
            self.target_owner = info.owner
            self.target_epoch = info.epoch

    def _receive_lease(self, info: LeaseInfo, tick: int) -> None:
        if info.phase == "ack" and info.owner == self.uav:
            lease = self.owned_leases.get(info.lease_id)
            if lease is not None and not lease.abandoned:
                lease.messages += 1
                if not lease.acked and tick + 1 <= lease.info.start - self.margin:
                    lease.acked = True
                    lease.confirmed = True  # committed: confirms go out until start
        elif info.holder == self.uav and info.phase in ("offer", "confirm", "abort"):
            lease = self.held_leases.setdefault(info.lease_id, Lease(info))
            lease.messages += 1
            # sent at ``tick``, usable at last_tick + 1: ``late`` ticks beyond the one it takes
            late = max(0, self.last_tick - tick)
            lease.owner_delay = late if lease.owner_delay is None else min(lease.owner_delay, late)
            if info.phase == "abort":
                lease.aborted = True  # before start: not taken; after: the holder stands down
                return
            # a confirm counts only if it is here before start (for use at a tick <= start):
            # the holder decides once, at start, and a late confirm must not make it take
            # the role after the owner's revocation may already have given it back
            if info.phase == "confirm" and self.last_tick < info.start:
                lease.confirmed = True
            if info.target is not None:
                self._consider_target(info.target)

    # -- role --------------------------------------------------------------------------

    def is_tracker(self, tick: int) -> bool:
        """The role at ``tick`` from the leases this UAV knows (see module docstring)."""
        for lease in self.held_leases.values():
            if lease.taken and not lease.aborted and lease.info.start <= tick < lease.info.end:
                return True
        if self.uav != self.default_tracker:
            return False
        for lease in self.owned_leases.values():
            if lease.confirmed and not lease.revoked and lease.info.start <= tick < lease.info.end:
                return False
        return True

    def begin_tick(self, tick: int, own_state: np.ndarray) -> tuple[bool, bool, list[dict]]:
        """Role at ``tick``; returns (is_tracker, role changed, handover notes to log)."""
        self.last_tick = tick
        self._decide_leases(tick)
        tracker = self.is_tracker(tick)
        notes: list[dict] = []
        changed = self.was_tracker is not None and tracker != self.was_tracker
        if changed and tracker:
            held = [l for l in self.held_leases.values()
                    if l.taken and l.info.start <= tick < l.info.end]
            if held:
                lease = held[0]
                notes.append(
                    dict(from_uav=lease.info.owner, to_uav=self.uav, obstacle=lease.info.obstacle,
                         phase="switch", messages=lease.messages)
                )
            else:
                back = [l for l in self.owned_leases.values() if l.confirmed and l.info.end == tick]
                resumed = [l for l in self.owned_leases.values()
                           if l.revoked and l.info.start <= tick < l.info.end]
                if resumed and not back:
                    lease = resumed[0]
                    notes.append(
                        dict(from_uav=lease.info.holder, to_uav=self.uav,
                             obstacle=lease.info.obstacle, phase="resume", messages=0)
                    )
                elif back:
                    lease = back[0]
                    notes.append(
                        dict(from_uav=lease.info.holder, to_uav=self.uav,
                             obstacle=lease.info.obstacle, phase="return", messages=0)
                    )
            # re-anchor the target S* ahead of the new tracker: the formation keeps flying
            # as it was instead of the new tracker racing to the old tracker's target
            propagated = self.current_target(tick)
            self.target = anchored_target(
                self.path, own_state[:2], float(own_state[2]), self.guidance, tick,
                s_hint=propagated.s,
            )
            self.target_epoch += 1
            self.target_owner = self.uav
        self.was_tracker = tracker
        if tracker and self.uav == self.default_tracker:
            self._plan_leases(tick, own_state)
        return tracker, changed, notes

    def _decide_leases(self, tick: int) -> None:
        """The decisions due at ``tick``: the owner abandons each offer not acknowledged in
        time (whatever its role now), the holder takes or leaves each lease starting now."""
        for lease in self.owned_leases.values():
            if not lease.confirmed and not lease.abandoned and tick > lease.info.start - self.margin:
                lease.abandoned = True
        for lease in self.held_leases.values():
            if lease.taken is None and tick >= lease.info.start:
                lease.taken = (lease.confirmed or lease.acked_in_time) and not lease.aborted

    def _plan_leases(self, tick: int, own_state: np.ndarray) -> None:
        """The owner offers a lease for each detour ahead it has not offered yet."""
        busy = {l.info.obstacle for l in self.owned_leases.values() if not l.abandoned}
        speed = max(self.target.speed, 1.0)
        now_s = self.current_target(tick).s
        for oid, (s_in, s_out) in sorted(self.detour_spans.items()):
            if oid in busy or s_out <= now_s:
                continue
            positions = {self.uav: own_state[:2]}
            headings = {self.uav: float(own_state[3])}
            for j, pred in self.neighbours.items():
                now = pred.states_at(np.array([tick]), self.ts)[0]
                positions[j], headings[j] = now[:2], float(now[3])
            holder = nearest_uav_to_line_of_travel(
                self.obstacles[oid].center_m, positions, headings
            )
            if holder == self.uav:
                continue
            # the holder's target will be anchored ahead of the holder, i.e. behind ours by
            # the holder's offset along the path: time the lease on that target
            tangent = self.path.tangent(now_s)
            behind = float(np.dot(positions[self.uav] - positions[holder], tangent))
            start = tick + max(
                self.margin + 6,
                math.ceil((s_in + behind - self.lead_m - now_s) / (speed * self.ts)),
            )
            end = tick + math.ceil((s_out + behind - now_s) / (speed * self.ts))
            # one tracker at a time: a lease to another holder that may still be taken
            # keeps its ticks (generated seed 114: two detours' leases overlapped and both
            # wings tracked for 27 ticks)
            start, end = first_free_ticks(start, end, [
                (l.info.start, l.info.end) for l in self.owned_leases.values()
                if l.info.holder != holder and not l.abandoned and not l.revoked])
            if end - start < 2:
                continue
            info = LeaseInfo(
                lease_id=self.next_lease_id, owner=self.uav, holder=holder, start=start,
                end=end, obstacle=oid, phase="offer",
            )
            self.next_lease_id += 1
            self.owned_leases[info.lease_id] = Lease(info)

    # -- outputs -----------------------------------------------------------------------

    def outgoing_leases(self, tick: int) -> list[LeaseInfo]:
        """Lease messages to piggyback on this tick's prediction."""
        out = []
        target = self.target_info()
        for lease in self.owned_leases.values():
            if tick >= lease.info.start:
                continue
            if lease.abandoned:
                out.append(lease.info.model_copy(update={"phase": "abort", "target": None}))
            else:
                phase = "confirm" if lease.confirmed else "offer"
                out.append(lease.info.model_copy(update={"phase": phase, "target": target}))
            lease.messages += 1
        for lease in self.held_leases.values():
            if tick < lease.info.start and not lease.aborted:
                out.append(lease.info.model_copy(update={"phase": "ack", "target": None}))
                lease.acked = True
                # the owner's rule for a commit: sent by start - margin - 1 and there before
                # it decides (usable at start - margin + 1), if the ack is as fast as the
                # fastest owner's lease message
                delay = lease.owner_delay or 0
                if tick + max(delay, 1) <= lease.info.start - self.margin:
                    lease.acked_in_time = True
                lease.messages += 1
        return out

    def current_target(self, tick: int) -> VirtualTarget:
        """The freshest known virtual target propagated to ``tick``."""
        return self.target.at(tick, self.ts)

    def own_target(self, target: VirtualTarget) -> None:
        """The tracker's new authoritative target state (after its decision)."""
        self.target = target
        self.target_owner = self.uav

    def target_info(self) -> TargetInfo:
        """The known target's wire form (made again only when the target, its owner or its
        epoch changed: it is asked for twice a tick)."""
        made = self._target_info
        if (made is None or made[0] is not self.target or made[1] != self.target_owner
                or made[2] != self.target_epoch):
            info = TargetInfo(
                s=self.target.s, speed=self.target.speed, tick=self.target.tick,
                owner=self.target_owner, epoch=self.target_epoch,
            )
            made = self._target_info = (self.target, self.target_owner, self.target_epoch, info)
        return made[3]

    def obstacle_infos(self) -> list[ObstacleInfo]:
        """The known obstacles' wire forms by id (made again only when an obstacle was
        learnt: an id, once known, keeps its obstacle)."""
        known = tuple(self.obstacles)
        made = self._obstacle_infos
        if made is None or made[0] != known:
            infos = [obstacle_info(o) for o in sorted(self.obstacles.values(), key=lambda o: o.id)]
            made = self._obstacle_infos = (known, infos)
        return list(made[1])


@once_per_scenario  # every agent of a process starts from it; the projection costs ~1 ms
def _start_target(scenario: Scenario) -> VirtualTarget:
    """The virtual target at tick 0: ahead of the default tracker's start on the nominal
    path (a VirtualTarget is frozen)."""
    start = initial_state(scenario, scenario.vtg.default_tracker)
    return initial_target(nominal_path(scenario), start[:2], float(start[2]),
                          guidance_params(scenario))
