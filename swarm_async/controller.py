"""One UAV's local event-triggered MPC step: triggers, FHOCP via PSO, stored plan.

Pure computation: the caller (the synchronous reference loop or the asyncio agent) hands
in what the UAV knows at tick k — its measured state, its neighbours' latest received
predictions, the virtual target and path — and gets back the control to apply and the
prediction to publish.
"""

from __future__ import annotations

import time
from typing import Any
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
    solve_fhocp,
)
from swarm_async.model import extrapolate, rollout
from swarm_async.paths import VirtualPath
from swarm_async.safety import (
    escape_manoeuvres,
    keepout_radius,
    prediction_staleness_s,
)
from swarm_async.scenario import Obstacle, Scenario
from swarm_async.stage_clock import stage
from swarm_async.triggers import TriggerContext, TriggerSet
from swarm_async.vtg import (
    GuidanceParams,
    GuidanceStep,
    VirtualTarget,
    guidance_law,
    predict_target,
    tracking_points,
)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class NeighbourPrediction:
    """A neighbour's predicted states for ticks ``tick`` .. ``tick + Np`` (shape (Np+1, 4))."""

    uav: int
    tick: int
    states: Array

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
        out = np.zeros_like(self.controls)
        if age < horizon:
            out[: horizon - age] = self.controls[age:]
        return out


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
    new_obstacle: bool = False
    tracker_changed: bool = False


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


@dataclass
class LocalController:
    """Event-triggered local MPC of one UAV (stateful: it owns the stored plan)."""

    uav: int
    scenario: Scenario
    rng: np.random.Generator
    stored: StoredPlan | None = None
    last_control: Array | None = None
    triggers: TriggerSet = field(init=False)
    edges: dict[int, tuple[float, float]] = field(init=False)  # neighbour -> (d, bearing)
    guidance_params: GuidanceParams = field(init=False)
    hard: bool = field(init=False)  # safety.mode == "hard"

    def __post_init__(self) -> None:
        sc = self.scenario
        self.hard = sc.safety.mode == "hard"
        self.triggers = TriggerSet(sc.trigger, sc.n_max, safety_check=self.hard)
        self.edges = {}
        for e in sc.formation.edges:
            if e.a == self.uav:
                self.edges[e.b] = (e.distance_m, e.angle_rad)
            elif e.b == self.uav:
                self.edges[e.a] = (e.distance_m, e.angle_rad + np.pi)
        lim = sc.mpc.limits
        self.guidance_params = GuidanceParams(
            sc.vtg.t_h_line_s, sc.vtg.t_h_arc_s, sc.vtg.k_v, lim.v_min, lim.v_max
        )

    @property
    def horizon(self) -> int:
        return self.scenario.mpc.horizon

    @property
    def ts(self) -> float:
        return self.scenario.run.ts_s

    def build_problem(self, obs: Observation) -> tuple[LocalProblem, GuidanceStep | None]:
        """The FHOCP at ``obs.tick``; for the tracker also its VTG evaluation."""
        sc = self.scenario
        horizon, ts = self.horizon, self.ts
        ticks = obs.tick + np.arange(1, horizon + 1)
        ids = [j for j in sorted(self.edges) if j in obs.neighbours]
        with stage("neighbour_alignment"):
            if ids:
                neighbour_positions = np.stack(
                    [obs.neighbours[j].states_at(ticks, ts)[:, :2] for j in ids]
                )
            else:
                neighbour_positions = np.zeros((0, horizon, 2))
        guidance = None
        target = obs.target
        if obs.is_tracker:
            guidance = guidance_law(
                obs.path, obs.target, obs.state[:2], float(obs.state[2]), self.guidance_params
            )
            target = VirtualTarget(obs.target.s, guidance.target_speed, obs.tick)
        target_s, target_positions, headings = predict_target(obs.path, target, ts, horizon)
        tracking = None
        if guidance is not None:
            tracking = tracking_points(
                obs.path, target_s, target_positions, guidance.desired_distance
            )
        if obs.obstacles:
            # the fields themselves, not the geometry's property names: this runs per solve
            centers = np.array([o.center_m for o in obs.obstacles], dtype=float)
            radii = np.array([o.radius_m + 0.5 * o.safe_distance_m for o in obs.obstacles])
        else:
            centers, radii = np.zeros((0, 2)), np.zeros(0)
        steps = np.arange(1, horizon + 1)
        sensed = {
            j: extrapolate(obs.traffic[j], steps, ts)[:, :2] for j in sorted(obs.traffic)
        }
        # the separation penalty acts on sensed non-neighbours (neighbours: their predictions)
        others = [sensed[j] for j in sensed if j not in self.edges]
        traffic = np.stack(others) if others else None
        hard: dict[str, object] = {}
        if self.hard:
            hard = self._hard_constraints(obs, ids, neighbour_positions, sensed, centers)
        problem = LocalProblem(
            state=np.asarray(obs.state, dtype=float),
            ts=ts,
            limits=sc.mpc.limits,
            weights=sc.mpc.weights,
            v_cruise=sc.mpc.v_cruise_mps,
            separation=sc.mpc.separation_m * sc.mpc.separation_buffer,
            neighbour_positions=neighbour_positions,
            desired_distances=np.array([self.edges[j][0] for j in ids]),
            desired_bearings=np.array([self.edges[j][1] for j in ids]),
            reference_headings=headings,
            tracking_points=tracking,
            obstacle_centers=centers,
            obstacle_radii=radii,
            traffic_positions=traffic,
            previous_control=self.last_control,
            obstacle_lookahead_steps=int(round(sc.mpc.obstacle_lookahead_s / ts)),
            **hard,  # type: ignore[arg-type]
        )
        return problem, guidance

    def _hard_constraints(
        self,
        obs: Observation,
        ids: list[int],
        neighbour_positions: Array,
        sensed: Mapping[int, Array],
        centers: Array,
    ) -> dict[str, object]:
        """The hard constraints of ``safety.mode = "hard"`` (see swarm_async.safety)."""
        sc = self.scenario
        safety, limits = sc.safety, sc.mpc.limits
        keep_positions: list[Array] = []
        keep_radii: list[float] = []
        here = obs.state[:2]
        for index, j in enumerate(ids):
            prediction = obs.neighbours[j]
            staleness = prediction_staleness_s(obs.tick - prediction.tick, self.ts)
            gap_now = float(np.hypot(*(prediction.states_at(np.array([obs.tick]), self.ts)[0, :2] - here)))
            keep_positions.append(neighbour_positions[index])
            keep_radii.append(
                keepout_radius(sc.mpc.separation_m, safety, limits, staleness, gap_now)
            )
        for j, positions in sensed.items():
            if j not in ids:  # a sensed UAV with no prediction here: its measured state
                keep_positions.append(positions)
                keep_radii.append(keepout_radius(sc.mpc.separation_m, safety, limits, 0.0))
        horizon = self.horizon
        return {
            "obstacle_keepout_radii": np.array(
                [o.radius_m + safety.obstacle_margin_m for o in obs.obstacles]
            ).reshape(centers.shape[0]),
            "keepout_positions": (
                np.stack(keep_positions) if keep_positions else np.zeros((0, horizon, 2))
            ),
            "keepout_radii": np.array(keep_radii),
            "terminal_loiter": safety.terminal_loiter,
        }

    def distance_errors(self, obs: Observation) -> Array:
        """| |p_i - p_j| - d_ij | per known neighbour at this tick, m."""
        errors = []
        for j, (d, _) in self.edges.items():
            if j in obs.neighbours:
                pj = obs.neighbours[j].states_at(np.array([obs.tick]), self.ts)[0, :2]
                errors.append(abs(float(np.hypot(*(pj - obs.state[:2]))) - d))
        return np.array(errors)

    def decide(self, obs: Observation) -> Decision:
        """Evaluate the triggers, solve if one fired, and return the decision."""
        with stage("decision"):  # what the inner stages leave: the plan kept and rolled out
            return self._decide(obs)

    def _decide(self, obs: Observation) -> Decision:
        with stage("problem_build"):
            problem, guidance = self.build_problem(obs)
            compiled = kernel_problem(problem)
        stored = self.stored
        with stage("trigger_evaluation"):
            ctx = self._trigger_context(obs, problem, compiled, stored)
            fired = self.triggers.evaluate(ctx)
        solved = bool(fired)
        solve_ms = None
        fallback = None
        if solved or stored is None:
            warm = None
            if stored is not None:
                warm = self._shifted(stored, obs.tick)
            started = time.perf_counter()
            with stage("solve"):
                controls, fallback = self.solve(obs, compiled, stored, warm, fired or ("init",))
            solve_ms = (time.perf_counter() - started) * 1e3
            per_step = evaluate_plans(compiled, controls[None])[0][0]
            states = np.vstack([problem.state, rollout(problem.state, controls, self.ts)])
            stored = StoredPlan(obs.tick, controls, states, per_step, float(per_step.sum()))
            self.stored = stored
            solved = True
            if not fired:
                fired = ("init",)
        controls_now = stored.remaining_controls(obs.tick)
        violation = 0.0
        if self.hard:
            violation = float(evaluate_plans(compiled, controls_now[None])[2][0])
        self.last_control = controls_now[0].copy()
        predicted = np.vstack([problem.state, rollout(problem.state, controls_now, self.ts)])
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

    def solve(
        self,
        obs: Observation,
        compiled: KernelProblem,
        stored: StoredPlan | None,
        warm: Array | None,
        fired: tuple[str, ...],
    ) -> tuple[Array, str | None]:
        """The plan step of a fired tick: the FHOCP by the constrained PSO (or, with
        ``mpc.solver = "sqp"``, CasADi's IPOPT), warm-started from ``warm``; in hard mode, with no feasible plan, the least-violating escape. Returns the
        controls (Np, 2) and the escape's name (None: none). A controller plug-in
        (swarm_async.controllers) replaces this step and keeps the rest of the tick."""
        if self.scenario.mpc.solver == "sqp":
            from swarm_async.sqp import solve_fhocp_sqp  # the optional extra, imported on use

            result = solve_fhocp_sqp(compiled, warm)
        else:
            result = solve_fhocp(compiled, self.scenario.pso, self.rng, warm)
        controls = result.best
        fallback = None
        if self.hard and not result.feasible:
            controls, fallback = self._escape(compiled, controls, stored, obs.tick)
        return controls, fallback

    def _escape(
        self, compiled: KernelProblem, best: Array, stored: StoredPlan | None, tick: int
    ) -> tuple[Array, str | None]:
        """No feasible plan: the least-violating of the PSO's best and the escape set.

        Returns the controls and the name of the escape flown (None: the PSO's best was
        still the least violating).
        """
        tail = None
        if stored is not None and tick - stored.tick < self.horizon:
            tail = stored.controls[tick - stored.tick :]
        names, plans = escape_manoeuvres(self.horizon, self.scenario.mpc.limits, tail)
        candidates = np.concatenate([best[None], plans])
        _, costs, violations = evaluate_plans(compiled, candidates)
        chosen = 0
        for index in range(1, candidates.shape[0]):
            if ranks_before(costs[index], violations[index], costs[chosen], violations[chosen]):
                chosen = index
        name = None if chosen == 0 else names[chosen - 1]
        return candidates[chosen].copy(), name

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
    ) -> TriggerContext:
        if stored is None:
            return TriggerContext(
                obs.tick, problem.state, None, None, self.distance_errors(obs), None, None,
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
            obs.tick, problem.state, age, predicted, self.distance_errors(obs), cost_now,
            cost_then, obs.new_obstacle, obs.tracker_changed,
            stored_plan_violation=float(violation[0]) if self.hard else None,
        )
