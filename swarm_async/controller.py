"""One UAV's local event-triggered MPC step: triggers, FHOCP via PSO, stored plan.

Pure computation: the caller (the synchronous reference loop or the asyncio agent) hands
in what the UAV knows at tick k — its measured state, its neighbours' latest received
predictions, the virtual target and path — and gets back the control to apply and the
prediction to publish.
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from swarm_async.cost import LocalProblem
from swarm_async.kernel import (
    KernelProblem,
    evaluate_plans,
    kernel_problem,
    ranks_before,
    solve_fhocp_in_speed_band,
)
from swarm_async.model import extrapolate
from swarm_async.obstacles import DetourHeading, nominal_headings
from swarm_async.paths import VirtualPath
from swarm_async.safety import (
    backup_continuation,
    escape_manoeuvres,
    fallback_choice,
    keepout_floor,
    keepout_radii,
    keepout_radius,
    prediction_staleness_s,
    staleness_radius,
    step_floors,
)
from swarm_async.scenario import Obstacle, Scenario
from swarm_async.stage_clock import stage
from swarm_async.tick_math import (
    align_neighbours,
    extrapolated_positions,
    reachable_keepouts_of_table,
    rollout_from,
)
from swarm_async.triggers import TriggerContext, TriggerSet
from swarm_async.vtg import (
    GuidanceParams,
    GuidanceStep,
    VirtualTarget,
    guidance_law,
)

Array = NDArray[np.float64]

_NO_IDS: NDArray[np.int64] = np.zeros(0, dtype=np.int64)  # no id left out


@dataclass(frozen=True, init=False)
class NeighbourPrediction:
    """A neighbour's predicted states for ticks ``tick`` .. ``tick + Np`` (shape (Np+1, 4))."""

    uav: int
    tick: int
    states: Array

    def __init__(self, uav: int, tick: int, states: Array) -> None:
        # one made per prediction heard (N - 1 per UAV-tick): the fields written straight
        # into the instance dict, not through the frozen dataclass's object.__setattr__
        self.__dict__.update(uav=uav, tick=tick, states=states)

    def reaches(self, tick: int) -> bool:
        """Whether this plan still predicts tick ``tick`` (its last state is for ``tick`` or
        later): past that, every state of it is a constant-speed extrapolation of an old one."""
        return bool(tick - self.tick < self.states.shape[0])

    def states_at(self, ticks: NDArray[np.integer[Any]], ts: float) -> Array:
        """States at absolute ``ticks``, aligned by age; past the end extrapolated."""
        index = np.asarray(ticks) - self.tick
        last = self.states.shape[0] - 1
        inside = np.clip(index, 0, last)
        out: Array = self.states[inside].copy()
        beyond = index > last
        if np.any(beyond):
            out[beyond] = extrapolate(self.states[last], index[beyond] - last, ts)
        return out


@dataclass(frozen=True)
class StoredPlan:
    """The plan found at the last solve (tick ``tick``)."""

    tick: int
    controls: Array  # (Np, 2), u(k_last) .. u(k_last + Np - 1)
    states: Array  # (Np + 1, 4), x(k_last) .. x(k_last + Np) as predicted
    stage_costs: Array  # (Np,)
    cost: float

    def remaining_controls(self, tick: int) -> Array:
        """Controls from ``tick`` on, padded with zero control to a full horizon."""
        age = tick - self.tick
        horizon = self.controls.shape[0]
        out = np.zeros(self.controls.shape)
        if age < horizon:
            out[: horizon - age] = self.controls[age:]
        return out


@dataclass(frozen=True)
class OthersTable:
    """Every UAV's newest prediction as arrays: ``ids`` (K,) ascending, each prediction's
    tick ``ticks`` (K,) and its states ``states`` (K, M, 4), all of one length M; the UAV
    that reads it skips the ids in ``exclude`` (its own and its neighbours': what are not its
    others). Read only (shared by the UAVs of a process)."""

    ids: NDArray[np.int64]
    ticks: NDArray[np.int64]
    states: Array
    exclude: tuple[int, ...] = ()


@dataclass(frozen=True)
class Observation:
    """What UAV ``uav`` knows at tick ``tick``."""

    tick: int
    state: Array  # (4,)
    neighbours: Mapping[int, NeighbourPrediction]
    path: VirtualPath
    target: VirtualTarget  # at this tick
    is_tracker: bool
    obstacles: Sequence[Obstacle] = ()
    traffic: Mapping[int, Array] = field(default_factory=dict)  # sensed UAVs' states (any)
    # the newest predictions of UAVs that are no neighbours (hard mode keeps apart from them;
    # read only: it may be a view of a table the agents of a process share)
    others: Mapping[int, NeighbourPrediction] = field(default_factory=dict)
    new_obstacle: bool = False
    tracker_changed: bool = False
    # the detours of ``path``, each with the path it cut (formation.heading_on_detour)
    detours: Sequence[DetourHeading] = ()
    # ``others`` as arrays, when the receiving side has them: the same predictions (the
    # table's ids less its ``exclude``); None: read ``others``
    others_table: OthersTable | None = None


@dataclass(frozen=True)
class Decision:
    """What the UAV does at tick ``tick`` and what it tells its neighbours."""

    tick: int
    control: Array  # (2,)
    solved: bool
    fired: tuple[str, ...]
    cost: float | None
    solve_ms: float | None
    plan: StoredPlan
    predicted_states: Array  # (Np + 1, 4) from the measured state, published
    guidance: GuidanceStep | None  # the tracker's VTG evaluation, else None
    next_target: VirtualTarget  # the target advanced to tick + 1 (authoritative on the tracker)
    violation_m: float = 0.0  # hard-constraint violation of the plan flown (0: feasible)
    fallback: str | None = None  # the escape manoeuvre flown when no plan was feasible


@dataclass(frozen=True)
class PreparedTick:
    """What :meth:`LocalController.prepare` found at a tick: the problem, the triggers that
    fired and the warm start (``solve_needed``: a trigger fired or there is no plan yet)."""

    obs: Observation
    problem: LocalProblem
    compiled: KernelProblem
    guidance: GuidanceStep | None
    stored: StoredPlan | None
    fired: tuple[str, ...]
    warm: Array | None
    #: hard mode: the violation of the rest of ``stored`` from this tick, as the triggers
    #: evaluated it (None: no stored plan, or soft mode)
    stored_violation: float | None = None

    @property
    def solve_needed(self) -> bool:
        return bool(self.fired) or self.stored is None


class Solution(NamedTuple):
    """A solve's plan (Np, 2), the escape flown instead of the PSO's best (None: none) and
    the solve's wall time, ms."""

    controls: Array
    fallback: str | None
    solve_ms: float


@dataclass
class LocalController:
    """Event-triggered local MPC of one UAV (stateful: it owns the stored plan)."""

    uav: int
    scenario: Scenario
    rng: np.random.Generator
    stored: StoredPlan | None = None
    #: the last plan found feasible (hard mode): the committed backup flown, continued by a
    #: loiter turn, when no candidate is feasible (swarm_async.safety)
    backup: StoredPlan | None = None
    last_control: Array | None = None
    triggers: TriggerSet = field(init=False)
    edges: dict[int, tuple[float, float]] = field(init=False)  # neighbour -> (d, bearing)
    guidance_params: GuidanceParams = field(init=False)
    hard: bool = field(init=False)  # safety.mode == "hard"
    #: the speed band the plans' rollout holds the speed in (hard mode: the plant's
    #: [v_min, v_max]; soft: unbounded, the paper's model), m/s
    _speed_band: tuple[float, float] = field(init=False, repr=False)
    _steps: NDArray[np.int64] = field(init=False, repr=False)
    _float_steps: Array = field(init=False, repr=False)
    _step_floors: Array = field(init=False, repr=False)  # safety.step_floors, m (one run's)
    _ts: float = field(init=False, repr=False)  # run.ts_s, read many times a tick
    _horizon: int = field(init=False, repr=False)  # mpc.horizon
    _edge_ids: tuple[int, ...] = field(init=False, repr=False)  # sorted(edges)
    #: the partners' desired distances and bearings (m, rad) by the tuple of partners heard
    _edge_arrays: dict[tuple[int, ...], tuple[Array, Array]] = field(init=False, repr=False)
    #: the obstacles of the last tick and their arrays (centres (O, 2) m, penalty radii (O,)
    #: m, keep-out radii (O,) m): a tick with the very same obstacle objects reuses them
    _obstacle_arrays: tuple[tuple[Obstacle, ...], Array, Array, Array] | None = field(
        init=False, repr=False)
    _lookahead_steps: int = field(init=False, repr=False)  # mpc.obstacle_lookahead_s, in ticks
    #: :meth:`_age_keepout_rows`: (reach limit m, inflated m, yielded m, yields) by age
    _age_keepout_lists: tuple[list[float], list[float], list[float], list[bool]] = field(
        init=False, repr=False)
    _age_keepout_arrays: tuple[Array, Array, Array, NDArray[np.bool_]] = field(
        init=False, repr=False)

    def __post_init__(self) -> None:
        sc = self.scenario
        self.hard = sc.safety.mode == "hard"
        self.triggers = TriggerSet(sc.trigger, sc.n_max, safety_check=self.hard)
        self.edges = {}
        for e in sc.edges_of(self.uav):
            if e.a == self.uav:
                self.edges[e.b] = (e.distance_m, e.angle_rad)
            elif e.b == self.uav:
                self.edges[e.a] = (e.distance_m, e.angle_rad + np.pi)
        self._ts, self._horizon = sc.run.ts_s, sc.mpc.horizon
        self._steps = np.arange(1, sc.mpc.horizon + 1)  # horizon steps 1 .. Np
        self._float_steps = self._steps.astype(np.float64)
        self._nominal_on_detour = sc.formation.heading_on_detour == "nominal"
        self._step_floors = step_floors(sc.mpc.separation_m, sc.safety, sc.mpc.horizon,
                                        sc.run.ts_s)
        lim = sc.mpc.limits
        self._speed_band = (lim.v_min, lim.v_max) if self.hard else (-math.inf, math.inf)
        self.guidance_params = GuidanceParams(
            sc.vtg.t_h_line_s, sc.vtg.t_h_arc_s, sc.vtg.k_v, lim.v_min, lim.v_max
        )
        self._edge_ids = tuple(sorted(self.edges))
        self._left_out_ids: tuple[tuple[int, ...], NDArray[np.int64]] | None = None
        self._edge_arrays = {}
        self._obstacle_arrays = None
        self._age_keepout_lists = ([], [], [], [])
        self._age_keepout_rows(0)
        self._lookahead_steps = int(round(sc.mpc.obstacle_lookahead_s / sc.run.ts_s))

    @property
    def horizon(self) -> int:
        return self._horizon

    @property
    def ts(self) -> float:
        return self._ts

    def build_problem(self, obs: Observation) -> tuple[LocalProblem, GuidanceStep | None]:
        """The FHOCP at ``obs.tick``; for the tracker also its VTG evaluation."""
        problem, guidance, _ = self._build(obs)
        return problem, guidance

    def _build(
        self, obs: Observation
    ) -> tuple[LocalProblem, GuidanceStep | None, dict[int, Array]]:
        """:meth:`build_problem`, and each partner's position at ``obs.tick`` (what the
        triggers' distance errors read: aligned once, with the horizon)."""
        sc = self.scenario
        horizon, ts = self._horizon, self._ts
        neighbours = obs.neighbours
        ids = [j for j in self._edge_ids if j in neighbours]
        with stage("neighbour_alignment"):
            # ticks tick .. tick + Np of every partner at once: row 0 now, then the horizon
            aligned = align_neighbours([neighbours[j] for j in ids], obs.tick, horizon + 1, ts)
            neighbour_positions = np.ascontiguousarray(aligned[:, 1:])
            now = {j: aligned[index, 0] for index, j in enumerate(ids)}
        guidance = None
        target = obs.target
        if obs.is_tracker:
            guidance = guidance_law(
                obs.path, obs.target, obs.state[:2], float(obs.state[2]), self.guidance_params
            )
            target = VirtualTarget(obs.target.s, guidance.target_speed, obs.tick)
        target_s = target.s + target.speed * ts * self._steps  # predict_target's, at once
        target_positions, path_headings, _ = obs.path.evaluate(target_s)
        tracking = None
        if guidance is not None:
            # tracking_points' S* behind the target along the tangent of these headings
            # (target_positions - S* (cos psi, sin psi), column by column)
            tracking = np.empty_like(target_positions)
            tracking[:, 0] = target_positions[:, 0] - guidance.desired_distance * np.cos(
                path_headings)
            tracking[:, 1] = target_positions[:, 1] - guidance.desired_distance * np.sin(
                path_headings)
        headings = path_headings
        if self._nominal_on_detour and obs.detours:
            # the formation's reference: the heading of the path each detour replaced, so
            # the formation translates round the obstacle as one body (every slot at the
            # tracker's velocity) instead of turning on the arc's tight radius
            headings = nominal_headings(path_headings, np.asarray(target_s, dtype=np.float64),
                                        obs.detours)
        centers, radii, keepout_obstacle_radii = self._obstacle_fields(obs.obstacles)
        traffic_ids = sorted(obs.traffic)
        sensed: dict[int, Array] = {}
        if traffic_ids:  # every sensed UAV coasted over the horizon at once (model.extrapolate's)
            coasted = extrapolated_positions(
                np.array([obs.traffic[j] for j in traffic_ids], dtype=np.float64),
                self._float_steps, ts)
            sensed = {j: coasted[index] for index, j in enumerate(traffic_ids)}
        # the separation penalty acts on sensed non-neighbours (neighbours: their predictions)
        others = [sensed[j] for j in sensed if j not in self.edges]
        traffic = np.array(others) if others else None  # numpy.stack's array
        hard: dict[str, object] = {}
        if self.hard:
            hard = self._hard_constraints(obs, ids, neighbour_positions, sensed, centers, now,
                                          aligned[:, 0], keepout_obstacle_radii)
        desired_distances, desired_bearings = self._partner_arrays(ids)
        mpc = sc.mpc
        problem = LocalProblem(
            state=np.asarray(obs.state, dtype=float),
            ts=ts,
            limits=mpc.limits,
            weights=mpc.weights,
            v_cruise=mpc.v_cruise_mps,
            separation=mpc.separation_m * mpc.separation_buffer,
            neighbour_positions=neighbour_positions,
            desired_distances=desired_distances,
            desired_bearings=desired_bearings,
            reference_headings=headings,
            tracking_points=tracking,
            obstacle_centers=centers,
            obstacle_radii=radii,
            traffic_positions=traffic,
            previous_control=self.last_control,
            obstacle_lookahead_steps=self._lookahead_steps,
            **hard,  # type: ignore[arg-type]
        )
        return problem, guidance, now

    def _partner_arrays(self, ids: list[int]) -> tuple[Array, Array]:
        """The desired distances (m) and bearings (rad) of the partners ``ids``, in that
        order: made once per set of partners heard (shared, not to be written)."""
        key = tuple(ids)
        arrays = self._edge_arrays.get(key)
        if arrays is None:
            arrays = self._edge_arrays[key] = (np.array([self.edges[j][0] for j in ids]),
                                               np.array([self.edges[j][1] for j in ids]))
        return arrays

    def _obstacle_fields(self, obstacles: Sequence[Obstacle]) -> tuple[Array, Array, Array]:
        """The obstacles' centres (O, 2) m, penalty radii (radius + half the safe distance,
        (O,) m) and hard keep-out radii (radius + ``safety.obstacle_margin_m``, (O,) m):
        made again only when the obstacles are not the very objects of the last call
        (shared, not to be written)."""
        cached = self._obstacle_arrays
        if (cached is not None and len(cached[0]) == len(obstacles)
                and all(a is b for a, b in zip(cached[0], obstacles))):
            return cached[1], cached[2], cached[3]
        margin = self.scenario.safety.obstacle_margin_m
        if obstacles:
            # the fields themselves, not the geometry's property names
            centers = np.array([o.center_m for o in obstacles], dtype=float)
            radii = np.array([o.radius_m + 0.5 * o.safe_distance_m for o in obstacles])
        else:
            centers, radii = np.zeros((0, 2)), np.zeros(0)
        keepout = np.array([o.radius_m + margin for o in obstacles]).reshape(centers.shape[0])
        self._obstacle_arrays = (tuple(obstacles), centers, radii, keepout)
        return centers, radii, keepout

    def _hard_constraints(
        self,
        obs: Observation,
        ids: list[int],
        neighbour_positions: Array,
        sensed: Mapping[int, Array],
        centers: Array,
        partners_now: Mapping[int, Array] | None = None,
        partners_at_tick: Array | None = None,
        obstacle_keepout_radii: Array | None = None,
    ) -> dict[str, object]:
        """The hard constraints of ``safety.mode = "hard"`` (see swarm_async.safety);
        ``partners_now``: the partners' positions at this tick, when already aligned
        (``partners_at_tick``: the same as rows (J, 2) in the order of ``ids``);
        ``obstacle_keepout_radii``: the obstacles' keep-out radii, m, when already made."""
        sc = self.scenario
        safety, limits = sc.safety, sc.mpc.limits
        ts, horizon, separation = self._ts, self._horizon, sc.mpc.separation_m
        here = obs.state[:2]
        # the partners (their positions over the horizon: neighbour_positions) and every
        # other UAV that can reach this one within the horizon (its prediction, its intent),
        # each kept away by keepout_radius of its staleness and gap now (keepout_radii: the
        # same numbers at once); then the sensed UAVs without a fresh prediction here
        blocks: list[Array] = []
        radii: list[Array] = []
        if ids:
            ages = [obs.tick - obs.neighbours[j].tick for j in ids]
            if partners_at_tick is not None:
                at_tick = partners_at_tick
            elif partners_now is not None and all(j in partners_now for j in ids):
                at_tick = np.array([partners_now[j] for j in ids])
            else:
                at_tick = np.array([
                    partners_now[j] if partners_now is not None and j in partners_now
                    else obs.neighbours[j].states_at(np.array([obs.tick]), ts)[0, :2]
                    for j in ids])
            offsets = at_tick - here
            blocks.append(neighbour_positions)
            # keepout_radii's numbers, from the per-age table (a partner's radius is the
            # yielded one when this UAV yields to it at that age, else the inflated one
            # limited to the gap now, never below the floor)
            floor = keepout_floor(separation, safety)
            limits_by_age, inflated, yielded, yield_ages = self._age_keepout_rows(max(ages))
            partner_radii = []
            for age, gap, j in zip(ages, np.hypot(offsets[:, 0], offsets[:, 1]).tolist(), ids):
                row = max(age, 0)  # a prediction from a later tick: staleness 0, as age 0
                if j < self.uav and yield_ages[row]:
                    partner_radii.append(yielded[row])
                else:
                    partner_radii.append(max(floor, min(inflated[row], gap)))
            radii.append(np.array(partner_radii, dtype=np.float64))
        # an other UAV's prediction (its intent) only while that plan still reaches this
        # tick (expired: it says nothing of where the UAV is or means to go; its sensed
        # state, within traffic range, is kept below)
        # (N - 1 - partners of them per UAV-tick: NeighbourPrediction.reaches, the ages and
        # the shape test in one pass)
        tick, edges, heard = obs.tick, self.edges, obs.others
        others_table = obs.others_table
        if others_table is not None:
            # the same selection from the arrays: no edge, none excluded, still reaching
            # (compiled, in place; the per-age tables cover every age a reaching
            # prediction can have: below its rows)
            self._age_keepout_rows(others_table.states.shape[1] - 1)
            arrays = self._age_keepout_arrays
            positions, kept_radii = reachable_keepouts_of_table(
                others_table.states, others_table.ticks, others_table.ids,
                self._left_out(others_table.exclude), int(self.uav), int(obs.tick),
                horizon + 1, float(ts), np.ascontiguousarray(here, dtype=np.float64),
                arrays[0], arrays[1], arrays[2], arrays[3],
                float(keepout_floor(separation, safety)))
            if kept_radii.shape[0]:
                blocks.append(positions)
                radii.append(kept_radii)
            heard = {}  # taken from the table
        other_ids: list[int] = []
        predictions: list[NeighbourPrediction] = []
        ages_list: list[int] = []
        rows: tuple[int, ...] | None = None
        same_shape = True
        for j in sorted(heard):
            if j in edges:
                continue
            prediction = heard[j]
            shape = prediction.states.shape
            age = tick - prediction.tick
            if age < shape[0]:  # prediction.reaches(tick)
                other_ids.append(j)
                predictions.append(prediction)
                ages_list.append(age)
                if rows is None:
                    rows = shape
                elif shape != rows:
                    same_shape = False
        if other_ids:
            # every other UAV at this tick and over the horizon, aligned at once (states_at's
            # numbers); its gap now, and the reach test per age (staleness) of prediction
            floor = keepout_floor(separation, safety)
            # what depends on the age alone (the reach limit, the inflated and the yielded
            # radius, whether that age yields), indexed by the age itself
            self._age_keepout_rows(max(ages_list))
            if same_shape:
                # the alignment, gaps, reach test and keepout_radius of each at once, compiled
                # (as from the board's table: these reach this tick, none is left out)
                table = self._age_keepout_arrays
                positions, kept_radii = reachable_keepouts_of_table(
                    np.array([p.states for p in predictions], dtype=np.float64),
                    tick - np.array(ages_list, dtype=np.int64),  # each prediction's tick
                    np.array(other_ids, dtype=np.int64), _NO_IDS, int(self.uav), int(obs.tick),
                    horizon + 1, float(ts), np.ascontiguousarray(here, dtype=np.float64),
                    table[0], table[1], table[2], table[3], float(floor))
                if kept_radii.shape[0]:
                    blocks.append(positions)
                    radii.append(kept_radii)
            else:  # predictions of different lengths: the same steps in numpy
                others_aligned = align_neighbours(predictions, obs.tick, horizon + 1, ts)
                offsets = others_aligned[:, 0] - here
                gaps = np.hypot(offsets[:, 0], offsets[:, 1])
                beyond = gaps > self._age_keepout_arrays[0][np.maximum(np.array(ages_list), 0)]
                near = np.flatnonzero(~beyond)
                if near.shape[0]:
                    blocks.append(others_aligned[near, 1:])
                    radii.append(keepout_radii(
                        separation, safety, limits, [ages_list[index] for index in near.tolist()],
                        gaps[near], np.array(other_ids)[near] < self.uav, ts))
        stale = {j for j in ids if obs.tick - obs.neighbours[j].tick > 1}
        sensed_kept = [positions for j, positions in sensed.items() if j not in ids or j in stale]
        if sensed_kept:
            # a sensed UAV with no prediction here, or whose prediction is stale: its
            # measured state (exact now, whatever the network lost), extrapolated
            blocks.append(np.array(sensed_kept))
            radii.append(np.full(len(sensed_kept), keepout_floor(separation, safety)))
        if obstacle_keepout_radii is None:
            obstacle_keepout_radii = np.array(
                [o.radius_m + safety.obstacle_margin_m for o in obs.obstacles]
            ).reshape(centers.shape[0])
        return {
            "obstacle_keepout_radii": obstacle_keepout_radii,
            "keepout_positions": (
                np.concatenate(blocks) if blocks else np.zeros((0, horizon, 2))
            ),
            "keepout_radii": np.concatenate(radii) if radii else np.array([]),
            "keepout_step_floors": self._step_floors,
            "terminal_loiter": safety.terminal_loiter,
            "speed_saturation": True,
        }

    def _left_out(self, exclude: tuple[int, ...]) -> NDArray[np.int64]:
        """The ids a table's reader skips (``exclude``) and this UAV's partners, ascending
        (made once per ``exclude``)."""
        cached = self._left_out_ids
        if cached is None or cached[0] != exclude:
            cached = self._left_out_ids = (exclude, np.array(
                sorted({*exclude, *self._edge_ids}), dtype=np.int64))
        return cached[1]

    def _age_keepout_rows(self, oldest: int) -> tuple[list[float], list[float], list[float],
                                                       list[bool]]:
        """The per-age keep-out table of another UAV's prediction, for ages 0 ..
        at least ``oldest`` ticks (grown when a prediction is older than any before), as
        lists indexed by the age: the gap beyond which it cannot bind (the reach within the
        horizon, the keep-out floor and the uncertainty tube of its staleness, m), its
        inflated and its yielded :func:`~swarm_async.safety.keepout_radius` (m), and whether
        a UAV yields at that age. The run's constants only: made once per age, not per tick
        (:attr:`_age_keepout_arrays`: the same as arrays, for the compiled keep-out pass)."""
        rows = self._age_keepout_lists
        if oldest < len(rows[0]):
            return rows
        sc = self.scenario
        safety, limits, ts = sc.safety, sc.mpc.limits, self._ts
        separation = sc.mpc.separation_m
        reach = 2.0 * limits.v_max * self._horizon * ts
        floor = keepout_floor(separation, safety)
        for age in range(len(rows[0]), max(2 * oldest, 16) + 1):
            staleness = prediction_staleness_s(age, ts)
            tube = max(safety.uncertainty_max_m, staleness_radius(staleness + ts, limits))
            rows[0].append(reach + floor + tube)
            rows[1].append(keepout_radius(separation, safety, limits, staleness))
            rows[2].append(keepout_radius(separation, safety, limits, staleness, yields=True,
                                          ts=ts))
            rows[3].append(bool(safety.stale_uncertainty and safety.stale_yield
                                and staleness > 0.0))
        self._age_keepout_arrays = (np.array(rows[0], dtype=np.float64),
                                    np.array(rows[1], dtype=np.float64),
                                    np.array(rows[2], dtype=np.float64),
                                    np.array(rows[3], dtype=np.bool_))
        return rows

    def distance_errors(self, obs: Observation, now: Mapping[int, Array] | None = None) -> Array:
        """| |p_i - p_j| - d_ij | per known neighbour at this tick, m; ``now``: the
        neighbours' positions at this tick when already aligned (by the problem build)."""
        errors = []
        x, y = float(obs.state[0]), float(obs.state[1])
        for j, (d, _) in self.edges.items():
            if j in obs.neighbours:
                if now is not None and j in now:
                    pj = now[j]
                else:
                    pj = obs.neighbours[j].states_at(np.array([obs.tick]), self.ts)[0, :2]
                errors.append(abs(math.hypot(float(pj[0]) - x, float(pj[1]) - y) - d))
        return np.array(errors)

    def decide(self, obs: Observation) -> Decision:
        """Evaluate the triggers, solve if one fired, and return the decision:
        :meth:`prepare`, :meth:`solve_prepared` when it asks for one, :meth:`finish` (an agent runs
        the solve alone off its loop thread, the rest on it)."""
        prepared = self.prepare(obs)
        solution = self.solve_prepared(prepared) if prepared.solve_needed else None
        return self.finish(prepared, solution)

    def prepare(self, obs: Observation) -> PreparedTick:
        """The tick's problem and the triggers' verdict (no random number drawn)."""
        with stage("problem_build"):
            problem, guidance, now = self._build(obs)
            compiled = kernel_problem(problem)
        stored = self.stored
        with stage("trigger_evaluation"):
            ctx = self._trigger_context(obs, problem, compiled, stored, now)
            fired = self.triggers.evaluate(ctx)
        warm = None
        if fired and stored is not None:
            warm = self._shifted(stored, obs.tick)
        return PreparedTick(obs, problem, compiled, guidance, stored, fired, warm,
                            ctx.stored_plan_violation)

    def solve_prepared(self, prepared: PreparedTick) -> Solution:
        """:meth:`solve` for a prepared tick, timed (what an agent runs off its loop thread;
        draws this solve's key from the agent's generator)."""
        started = time.perf_counter()
        with stage("solve"):
            controls, fallback = self.solve(prepared.obs, prepared.compiled, prepared.stored,
                                            prepared.warm, prepared.fired or ("init",))
        return Solution(controls, fallback, (time.perf_counter() - started) * 1e3)

    def solve(
        self,
        obs: Observation,
        compiled: KernelProblem,
        stored: StoredPlan | None,
        warm: Array | None,
        fired: tuple[str, ...],
    ) -> tuple[Array, str | None]:
        """The plan step of a fired tick: the FHOCP by the constrained PSO (or, with
        ``mpc.solver = "sqp"``, CasADi's IPOPT), warm-started from ``warm``; in hard mode
        a feasible plan is committed as the backup, and with none feasible the backup or a
        safer candidate is flown (:meth:`_escape`). Returns the controls (Np, 2) and the
        escape's name (None: none). A controller plug-in (swarm_async.controllers) replaces
        this step and keeps the rest of the tick."""
        if self.scenario.mpc.solver == "sqp":
            from swarm_async.sqp import solve_fhocp_sqp  # the optional extra, imported on use

            result = solve_fhocp_sqp(compiled, warm)
        else:  # hard mode: the plain model first, saturated when the plan leaves the band
            lim = self.scenario.mpc.limits
            result = solve_fhocp_in_speed_band(compiled, self.scenario.pso, self.rng, warm,
                                               self.ts, lim.v_min, lim.v_max)
        controls = result.best
        fallback = None
        if self.hard and not result.feasible:
            controls, fallback = self._escape(compiled, controls, stored, obs.tick)
        elif self.hard:  # feasible: committed as the backup
            self.backup = StoredPlan(obs.tick, controls, np.zeros((0, 4)), np.zeros(0), 0.0)
        return controls, fallback

    def finish(self, prepared: PreparedTick, solution: Solution | None) -> Decision:
        """Keep the new plan (if solved), roll out what is flown, and the decision."""
        with stage("decision"):
            return self._finish(prepared, solution)

    def _finish(self, prepared: PreparedTick, solution: Solution | None) -> Decision:
        obs, problem, compiled, guidance = (
            prepared.obs, prepared.problem, prepared.compiled, prepared.guidance)
        stored, fired = prepared.stored, prepared.fired
        solved = bool(fired)
        solve_ms = None
        fallback = None
        # hard mode: the violation of the controls flown from this tick on (the rest of the
        # plan kept, as the triggers evaluated it, or the new plan, evaluated here)
        violation = prepared.stored_violation
        if solution is not None:
            controls, fallback, solve_ms = solution
            per_step_costs, _, violations = evaluate_plans(compiled, controls[None])
            per_step = per_step_costs[0]
            violation = float(violations[0])
            states = rollout_from(problem.state, controls, self.ts, *self._speed_band)
            stored = StoredPlan(obs.tick, controls, states, per_step, float(per_step.sum()))
            self.stored = stored
            solved = True
            if not fired:
                fired = ("init",)
        assert stored is not None, "a tick without a stored plan must be solved"
        controls_now = stored.remaining_controls(obs.tick)
        if not self.hard:
            violation = 0.0
        elif violation is None:  # not evaluated yet (never on the agent's path)
            violation = float(evaluate_plans(compiled, controls_now[None])[2][0])
        self.last_control = controls_now[0].copy()
        predicted = rollout_from(problem.state, controls_now, self.ts, *self._speed_band)
        speed = guidance.target_speed if guidance is not None else obs.target.speed
        next_target = VirtualTarget(obs.target.s + speed * self.ts, speed, obs.tick + 1)
        return Decision(
            tick=obs.tick,
            control=controls_now[0].copy(),
            solved=solved,
            fired=fired if solved else (),
            cost=stored.cost if solved else None,
            solve_ms=solve_ms,
            plan=stored,
            predicted_states=predicted,
            guidance=guidance,
            next_target=next_target,
            violation_m=violation,
            fallback=fallback,
        )

    def _escape(
        self, compiled: KernelProblem, best: Array, stored: StoredPlan | None, tick: int
    ) -> tuple[Array, str]:
        """No feasible plan: the committed backup unless a candidate is strictly safer.

        Candidates: the backup (the last plan found feasible) continued by a loiter turn
        either way, the PSO's best, the rest of the stored plan then a loiter, and the fixed
        escape manoeuvres. They are ranked by their obstacle violation first (the backup
        has none for the obstacles it was checked against: its plan kept out and ended on a
        clear loiter circle), then by their violation of the other UAVs' keep-outs at the
        floor radius, then by the whole separation violation (staleness inflation
        included), the backup winning ties within ``BACKUP_TIE_M``
        (:func:`swarm_async.safety.fallback_choice`). Returns the controls and the name of
        what is flown (never None).
        """
        names: list[str] = []
        blocks: list[Array] = []
        backup = self.backup
        if backup is not None:
            for side, name in ((1.0, "backup_then_loiter_left"), (-1.0, "backup_then_loiter_right")):
                names.append(name)
                blocks.append(backup_continuation(backup, tick, self.scenario.mpc.limits, side)[None])
        names.append("pso_best")
        blocks.append(best[None])
        tail = None
        if stored is not None and tick - stored.tick < self.horizon:
            tail = stored.controls[tick - stored.tick :]
        fixed_names, plans = escape_manoeuvres(self.horizon, self.scenario.mpc.limits, tail)
        names += fixed_names
        blocks.append(plans)
        candidates = np.concatenate(blocks)
        _, _, total = evaluate_plans(compiled, candidates)
        no_traffic = compiled._replace(
            keepout_positions=np.zeros((0, self.horizon, 2)), keepout_radii=np.zeros(0)
        )
        _, _, obstacle = evaluate_plans(no_traffic, candidates)
        separation = np.maximum(total - obstacle, 0.0)
        # the same keep-outs at the floor radius: what another UAV's plan and measured
        # state bound, apart from the staleness hedge
        floor_radius = keepout_floor(self.scenario.mpc.separation_m, self.scenario.safety)
        floor_only = compiled._replace(  # nor the tightened floors: a hedge, as the inflation is
            keepout_radii=np.minimum(compiled.keepout_radii, floor_radius),
            keepout_step_floors=np.zeros_like(compiled.keepout_step_floors))
        _, _, floor_total = evaluate_plans(floor_only, candidates)
        floor = np.maximum(floor_total - obstacle, 0.0)
        chosen = fallback_choice(obstacle, floor, separation, 2 if backup is not None else 0)
        return candidates[chosen].copy(), names[chosen]

    def _shifted(self, stored: StoredPlan, tick: int) -> Array:
        """The stored plan shifted by its age, padded by repeating its last control."""
        age = tick - stored.tick
        horizon = self.horizon
        if age >= horizon:
            return np.repeat(stored.controls[-1:], horizon, axis=0)
        tail = stored.controls[age:]
        pad = np.repeat(stored.controls[-1:], age, axis=0)
        return np.vstack([tail, pad])

    def _trigger_context(
        self,
        obs: Observation,
        problem: LocalProblem,
        compiled: KernelProblem,
        stored: StoredPlan | None,
        now: Mapping[int, Array] | None = None,
    ) -> TriggerContext:
        if stored is None:
            return TriggerContext(
                obs.tick, problem.state, None, None, self.distance_errors(obs, now), None, None,
                obs.new_obstacle, obs.tracker_changed,
            )
        age = obs.tick - stored.tick
        horizon = self.horizon
        predicted = stored.states[age] if age <= horizon else None
        cost_now = cost_then = None
        remaining = stored.remaining_controls(obs.tick)
        stage, _, violation = evaluate_plans(compiled, remaining[None])
        if age < horizon:
            cost_now = float(stage[0, : horizon - age].sum())
            cost_then = float(stored.stage_costs[age:].sum())
        return TriggerContext(
            obs.tick, problem.state, age, predicted, self.distance_errors(obs, now), cost_now,
            cost_then, obs.new_obstacle, obs.tracker_changed,
            stored_plan_violation=float(violation[0]) if self.hard else None,
        )
