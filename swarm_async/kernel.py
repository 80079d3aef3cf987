"""The compiled FHOCP solver: Euler rollout, every cost term, the safety constraints and the
PSO loop fused in one numba kernel.

``swarm_async.cost`` (numpy, whole swarm at once) stays the readable reference of the
cost; ``tests/core/test_kernel.py`` checks every term of this kernel against it on random
problems. The kernel is compiled with ``nogil=True`` (agents of one process solve in
parallel threads) and ``cache=True`` (compiled once per machine into ``__pycache__``, not
per process or per run).

Randomness: :func:`solve_fhocp` takes one 64-bit key per solve from the agent's seeded
``numpy.random.Generator``; the kernel draws every random number of the swarm from that key's
counter-based stream (:mod:`swarm_async.pso_stream`: initial positions, warm-start noise,
initial velocities, r1 and r2 per iteration), without the GIL and without an array of draws
made in Python. The numpy :func:`swarm_async.pso.solve_pso` takes the same numbers for the
same key, and a seed fixes a run bit for bit.

Ranking is feasibility first (Deb 2000): a candidate with zero constraint violation beats
any infeasible one, two infeasible ones compare by total violation, two feasible ones by
cost. With no hard constraints every violation is zero and this is the plain PSO.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from swarm_async.cost import LocalProblem
from swarm_async.pso_stream import (
    iteration_offset,
    noise_offset,
    normal_at,
    positions_offset,
    solve_key,
    uniform_at,
    velocities_offset,
)
from swarm_async.scenario import PsoConfig
from swarm_async.tick_math import rollout_from

Array = NDArray[np.float64]

#: an obstacle violation (m) counts this many times a separation violation (m) in the total
#: that ranks infeasible candidates: obstacles are static and known, the separation includes
#: the margins for other UAVs' uncertain futures, so a plan never buys distance from a
#: neighbour with an obstacle intrusion
OBSTACLE_PRIORITY = 100.0


class KernelProblem(NamedTuple):
    """The local FHOCP in the flat form the kernel reads (see ``cost.LocalProblem``).

    Units: m, s, rad. Index k = 0..Np-1 of every horizon array is time t + (k+1) Ts.
    """

    state: Array  # (4,) px, py, v, theta
    ts: float
    a_max: float
    omega_max: float
    v_min: float
    v_max: float
    v_cruise: float
    w_distance: float
    w_angle: float
    w_tracking: float
    w_speed: float
    w_heading: float
    w_effort: float
    w_smoothness: float
    w_speed_band: float
    w_separation: float
    w_obstacle: float
    separation_soft: float  # the separation penalty acts below this distance, m
    neighbour_positions: Array  # (J, Np, 2)
    desired_distances: Array  # (J,)
    reference_cos: Array  # (J, Np) cos(psi_k + phi_j)
    reference_sin: Array  # (J, Np) sin(psi_k + phi_j)
    reference_headings: Array  # (Np,) psi_k
    reference_heading_cos: Array  # (Np,) cos psi_k
    reference_heading_sin: Array  # (Np,) sin psi_k
    tracking_points: Array  # (Np, 2), or (0, 2) when this UAV is not the tracker
    obstacle_centers: Array  # (O, 2)
    obstacle_penalty_radii: Array  # (O,) penalty acts inside, m
    traffic_positions: Array  # (K, Np, 2) sensed non-neighbours
    previous_control: Array  # (2,)
    lookahead_steps: int  # the end state is coasted this many steps for the obstacle penalty
    # hard constraints (all empty / off in soft mode)
    obstacle_keepout_radii: Array  # (O,) a plan point inside is a violation, m (0: none)
    keepout_positions: Array  # (M, Np, 2) other UAVs' predicted positions
    keepout_radii: Array  # (M,) distance to keep from each at every step, m
    keepout_step_floors: Array  # (Np,) no keep-out radius below this at step k, m (0: off)
    terminal_loiter: bool  # the plan must end where a loiter circle clears every obstacle
    speed_saturation: bool  # the rollout holds the speed in [v_min, v_max], as the plant does


# ---------------------------------------------------------------------------------------
# cost terms: one step of one candidate, m^2 / rad-free units as in cost.py


@njit(cache=True, nogil=True)
def distance_term(dist: float, desired: float) -> float:
    """(|p - q| - d)^2 from the distance |p - q|, m^2."""
    gap = dist - desired
    return gap * gap


@njit(cache=True, nogil=True)
def angle_term(rx: float, ry: float, dist: float, ref_cos: float, ref_sin: float) -> float:
    """2 (1 - cos(bearing(r) - psi - phi)) for r = q - p, wrap-safe."""
    return 2.0 * (1.0 - (rx * ref_cos + ry * ref_sin) / max(dist, 1e-6))


@njit(cache=True, nogil=True)
def intrusion_term(dist: float, radius: float) -> float:
    """max(0, radius - dist)^2, m^2 (separation and obstacle penalties)."""
    inside = radius - dist
    return inside * inside if inside > 0.0 else 0.0


@njit(cache=True, nogil=True)
def distance_between(px: float, py: float, qx: float, qy: float) -> float:
    """|p - q|, m."""
    dx, dy = qx - px, qy - py
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, nogil=True)
def tracking_term(px: float, py: float, tx: float, ty: float) -> float:
    """|p - p_track|^2, m^2."""
    return (px - tx) ** 2 + (py - ty) ** 2


@njit(cache=True, nogil=True)
def speed_term(speed: float, v_cruise: float) -> float:
    """(v - v_cruise)^2, (m/s)^2."""
    return (speed - v_cruise) ** 2


@njit(cache=True, nogil=True)
def heading_term(cos_heading: float, sin_heading: float, cos_psi: float, sin_psi: float) -> float:
    """2 (1 - cos(theta - psi)) from the cosines and sines of theta and psi."""
    return 2.0 * (1.0 - (cos_heading * cos_psi + sin_heading * sin_psi))


@njit(cache=True, nogil=True)
def effort_term(accel: float, turn: float, a_max: float, omega_max: float) -> float:
    """(a / a_max)^2 + (omega / omega_max)^2; also the smoothness term on control steps."""
    return (accel / a_max) ** 2 + (turn / omega_max) ** 2


@njit(cache=True, nogil=True)
def speed_band_term(speed: float, v_min: float, v_max: float) -> float:
    """(distance outside [v_min, v_max])^2, (m/s)^2."""
    band = max(0.0, v_min - speed) + max(0.0, speed - v_max)
    return band * band


@njit(cache=True, nogil=True)
def keepout_violation(dist: float, radius: float) -> float:
    """max(0, radius - dist), m: how far a point is inside a disc it must keep out of."""
    return max(0.0, radius - dist)


@njit(cache=True, nogil=True)
def loiter_violation(
    px: float, py: float, speed: float, heading: float, omega_max: float,
    centers: Array, radii: Array,
) -> float:
    """Violation of the terminal condition, m (0: satisfied).

    From the end state a fixed-wing UAV can hold a loiter circle of radius v / omega_max
    (a = 0, omega = +-omega_max) on either side. The condition holds if, on at least one
    side, the whole circle keeps out of every obstacle's keep-out disc:
    |c - O| >= r_loiter + r_keepout for all obstacles. The violation is the smaller, over
    the two sides, of the largest shortfall.
    """
    if centers.shape[0] == 0:
        return 0.0
    r_loiter = max(speed, 0.0) / omega_max
    best = np.inf
    for side in (1.0, -1.0):
        cx = px - side * r_loiter * math.sin(heading)
        cy = py + side * r_loiter * math.cos(heading)
        worst = 0.0
        for o in range(centers.shape[0]):
            if radii[o] <= 0.0:
                continue
            short = r_loiter + radii[o] - distance_between(cx, cy, centers[o, 0], centers[o, 1])
            if short > worst:
                worst = short
        if worst < best:
            best = worst
    return best


# ---------------------------------------------------------------------------------------
# one candidate plan


@njit(cache=True, nogil=True)
def evaluate_plan(prob: KernelProblem, controls: Array, stage_out: Array) -> tuple[float, float]:
    """Roll out one plan (Np, 2); write its stage costs into ``stage_out`` (Np,).

    Returns (total cost, total constraint violation: m, obstacle parts x OBSTACLE_PRIORITY).
    """
    ts = prob.ts
    px, py, speed, heading = prob.state[0], prob.state[1], prob.state[2], prob.state[3]
    a_prev, om_prev = prob.previous_control[0], prob.previous_control[1]
    horizon = controls.shape[0]
    n_nbr = prob.neighbour_positions.shape[0]
    n_traffic = prob.traffic_positions.shape[0]
    n_obs = prob.obstacle_centers.shape[0]
    n_keep = prob.keepout_positions.shape[0]
    tracking = prob.tracking_points.shape[0] > 0
    total = 0.0
    violation = 0.0
    cos_h, sin_h = math.cos(heading), math.sin(heading)
    for k in range(horizon):
        accel, turn = controls[k, 0], controls[k, 1]
        # Euler: the position moves with the speed and heading at the start of the step
        px += ts * speed * cos_h
        py += ts * speed * sin_h
        speed += ts * accel
        if prob.speed_saturation:  # the world saturates the speed at the end of each tick
            speed = min(max(speed, prob.v_min), prob.v_max)
        heading += ts * turn
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        c = 0.0
        for j in range(n_nbr):
            rx = prob.neighbour_positions[j, k, 0] - px
            ry = prob.neighbour_positions[j, k, 1] - py
            dist = math.sqrt(rx * rx + ry * ry)
            c += prob.w_distance * distance_term(dist, prob.desired_distances[j])
            c += prob.w_angle * angle_term(
                rx, ry, dist, prob.reference_cos[j, k], prob.reference_sin[j, k]
            )
            c += prob.w_separation * intrusion_term(dist, prob.separation_soft)
        for j in range(n_traffic):
            dist = distance_between(
                px, py, prob.traffic_positions[j, k, 0], prob.traffic_positions[j, k, 1]
            )
            c += prob.w_separation * intrusion_term(dist, prob.separation_soft)
        if tracking:
            c += prob.w_tracking * tracking_term(
                px, py, prob.tracking_points[k, 0], prob.tracking_points[k, 1]
            )
        c += prob.w_speed * speed_term(speed, prob.v_cruise)
        c += prob.w_heading * heading_term(
            cos_h, sin_h, prob.reference_heading_cos[k], prob.reference_heading_sin[k]
        )
        c += prob.w_effort * effort_term(accel, turn, prob.a_max, prob.omega_max)
        if prob.w_smoothness != 0.0:
            c += prob.w_smoothness * effort_term(
                accel - a_prev, turn - om_prev, prob.a_max, prob.omega_max
            )
        a_prev, om_prev = accel, turn
        c += prob.w_speed_band * speed_band_term(speed, prob.v_min, prob.v_max)
        for o in range(n_obs):
            dist = distance_between(px, py, prob.obstacle_centers[o, 0], prob.obstacle_centers[o, 1])
            c += prob.w_obstacle * intrusion_term(dist, prob.obstacle_penalty_radii[o])
            violation += OBSTACLE_PRIORITY * keepout_violation(dist, prob.obstacle_keepout_radii[o])
        step_floor = prob.keepout_step_floors[k]
        for m in range(n_keep):
            dist = distance_between(
                px, py, prob.keepout_positions[m, k, 0], prob.keepout_positions[m, k, 1]
            )
            violation += keepout_violation(dist, max(prob.keepout_radii[m], step_floor))
        if k == horizon - 1 and n_obs > 0 and prob.lookahead_steps > 0:
            # beyond the horizon: coast the end state, charged the obstacle penalty
            for step in range(1, prob.lookahead_steps + 1):
                tau = ts * step
                cx, cy = px + speed * tau * cos_h, py + speed * tau * sin_h
                for o in range(n_obs):
                    dist = distance_between(
                        cx, cy, prob.obstacle_centers[o, 0], prob.obstacle_centers[o, 1]
                    )
                    c += prob.w_obstacle * intrusion_term(dist, prob.obstacle_penalty_radii[o])
        stage_out[k] = c
        total += c
    if prob.terminal_loiter:
        violation += OBSTACLE_PRIORITY * loiter_violation(
            px, py, speed, heading, prob.omega_max,
            prob.obstacle_centers, prob.obstacle_keepout_radii,
        )
    return total, violation


@njit(cache=True, nogil=True)
def evaluate_batch(prob: KernelProblem, controls: Array) -> tuple[Array, Array, Array]:
    """Stage costs (P, Np), total costs (P,) and violations (P,) of plans (P, Np, 2)."""
    n, horizon = controls.shape[0], controls.shape[1]
    stages = np.empty((n, horizon))
    costs = np.empty(n)
    violations = np.empty(n)
    for p in range(n):
        costs[p], violations[p] = evaluate_plan(prob, controls[p], stages[p])
    return stages, costs, violations


@njit(cache=True, nogil=True)
def ranks_before(cost_a: float, viol_a: float, cost_b: float, viol_b: float) -> bool:
    """Feasibility-first order: is candidate a strictly better than b?"""
    if viol_a > 0.0 or viol_b > 0.0:
        return viol_a < viol_b
    return cost_a < cost_b


# ---------------------------------------------------------------------------------------
# the PSO loop


@njit(cache=True, nogil=True)
def pso_kernel(
    prob: KernelProblem,
    key: np.uint64,  # the solve's key (swarm_async.pso_stream)
    n: int,  # particles
    iterations: int,
    warm: Array,  # (Np, 2) the warm start, or (0, 2) for none
    n_seeded: int,  # particles seeded around the warm start
    spread: float,  # warm-start noise, fraction of the box width
    velocity_fraction: float,  # velocity clamp, fraction of the box width
    inertia_start: float,
    inertia_end: float,
    c1: float,
    c2: float,
    history: Array,  # (iterations + 1,) best cost after init and each iteration
) -> tuple[Array, float, float]:
    """Constrained PSO (clamped box, absorbing walls, linear inertia); see pso.py. Every
    random number is drawn here from the solve's counter-based stream, in the layout of
    :mod:`swarm_async.pso_stream` (the numpy reference asks for the same numbers)."""
    horizon = prob.reference_headings.shape[0]
    nd = n * horizon * 2
    lower = np.empty((horizon, 2))
    upper = np.empty((horizon, 2))
    for k in range(horizon):
        lower[k, 0], upper[k, 0] = -prob.a_max, prob.a_max
        lower[k, 1], upper[k, 1] = -prob.omega_max, prob.omega_max
    width = upper - lower
    v_limit = velocity_fraction * width
    positions = np.empty((n, horizon, 2))
    velocities = np.empty((n, horizon, 2))
    for p in range(n):
        for k in range(horizon):
            for d in range(2):
                u = uniform_at(key, positions_offset(nd) + (p * horizon + k) * 2 + d)
                positions[p, k, d] = lower[k, d] + u * width[k, d]
    if warm.shape[0] > 0:
        noise_at = noise_offset(nd)
        for p in range(n_seeded):
            for k in range(horizon):
                for d in range(2):
                    guess = min(max(warm[k, d], lower[k, d]), upper[k, d])
                    if p == 0:
                        positions[p, k, d] = guess
                        continue
                    z = normal_at(key, noise_at, (p * horizon + k) * 2 + d)
                    x = guess + (spread * z) * width[k, d]
                    positions[p, k, d] = min(max(x, lower[k, d]), upper[k, d])
    for p in range(n):
        for k in range(horizon):
            for d in range(2):
                u = uniform_at(key, velocities_offset(nd) + (p * horizon + k) * 2 + d)
                velocities[p, k, d] = (u * 2.0 - 1.0) * v_limit[k, d]
    scratch = np.empty(horizon)
    personal = positions.copy()
    personal_cost = np.empty(n)
    personal_viol = np.empty(n)
    for p in range(n):
        personal_cost[p], personal_viol[p] = evaluate_plan(prob, positions[p], scratch)
    g = 0
    for p in range(1, n):
        if ranks_before(personal_cost[p], personal_viol[p], personal_cost[g], personal_viol[g]):
            g = p
    best = personal[g].copy()
    best_cost, best_viol = personal_cost[g], personal_viol[g]
    history[0] = best_cost
    for it in range(iterations):
        frac = it / max(1, iterations - 1)
        inertia = inertia_start + (inertia_end - inertia_start) * frac
        r1_at = iteration_offset(nd, it, 0)
        r2_at = iteration_offset(nd, it, 1)
        for p in range(n):
            for k in range(horizon):
                for d in range(2):
                    index = (p * horizon + k) * 2 + d
                    x = positions[p, k, d]
                    vel = (
                        inertia * velocities[p, k, d]
                        + c1 * uniform_at(key, r1_at + index) * (personal[p, k, d] - x)
                        + c2 * uniform_at(key, r2_at + index) * (best[k, d] - x)
                    )
                    vel = min(max(vel, -v_limit[k, d]), v_limit[k, d])
                    x = min(max(x + vel, lower[k, d]), upper[k, d])
                    if x <= lower[k, d] or x >= upper[k, d]:
                        vel = 0.0  # absorbing wall
                    positions[p, k, d] = x
                    velocities[p, k, d] = vel
            cost, viol = evaluate_plan(prob, positions[p], scratch)
            if ranks_before(cost, viol, personal_cost[p], personal_viol[p]):
                personal[p] = positions[p]
                personal_cost[p], personal_viol[p] = cost, viol
        g = 0
        for p in range(1, n):
            if ranks_before(personal_cost[p], personal_viol[p], personal_cost[g], personal_viol[g]):
                g = p
        if ranks_before(personal_cost[g], personal_viol[g], best_cost, best_viol):
            best = personal[g].copy()
            best_cost, best_viol = personal_cost[g], personal_viol[g]
        history[it + 1] = best_cost
    return best, best_cost, best_viol


# ---------------------------------------------------------------------------------------
# Python side: the problem in kernel form, and the seeded solve


def _or_zeros(value: Array | None, empty_shape: tuple[int, ...]) -> Array:
    """``value`` as a C-contiguous float64 array, or zeros of ``empty_shape`` when None."""
    if value is None:
        return np.zeros(empty_shape)
    return np.ascontiguousarray(value, dtype=np.float64)


#: the scalar fields of a KernelProblem that come from the (frozen) limits and weights
#: alone, by ``(id(limits), id(weights))``: (limits, weights, fields); the objects are kept
#: so an id is not reused while its entry lives
_CONFIG_FIELDS: dict[tuple[int, int], tuple[object, object, dict[str, float]]] = {}
#: at most this many (limits, weights) pairs kept (a sweep's scenarios), then started afresh
_CONFIG_FIELDS_SIZE = 64


def _config_fields(problem: LocalProblem) -> dict[str, float]:
    """The KernelProblem fields read from ``problem.limits`` and ``problem.weights`` (frozen
    configs), converted once per pair of configs instead of once per tick."""
    lim, w = problem.limits, problem.weights
    key = (id(lim), id(w))
    entry = _CONFIG_FIELDS.get(key)
    if entry is not None and entry[0] is lim and entry[1] is w:
        return entry[2]
    fields = {
        "a_max": float(lim.a_max), "omega_max": float(lim.omega_max),
        "v_min": float(lim.v_min), "v_max": float(lim.v_max),
        "w_distance": float(w.distance), "w_angle": float(w.angle),
        "w_tracking": float(w.tracking), "w_speed": float(w.speed),
        "w_heading": float(w.heading), "w_effort": float(w.effort),
        "w_smoothness": float(w.smoothness), "w_speed_band": float(w.speed_band),
        "w_separation": float(w.separation), "w_obstacle": float(w.obstacle),
    }
    if len(_CONFIG_FIELDS) >= _CONFIG_FIELDS_SIZE:
        _CONFIG_FIELDS.clear()
    _CONFIG_FIELDS[key] = (lim, w, fields)
    return fields


def _contiguous(value: Array) -> Array:
    """``value`` itself when it is already a C-contiguous float64 array, else a copy that is
    (``numpy.ascontiguousarray``'s result, without its call on the common case)."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.flags.c_contiguous:
        return value
    return np.ascontiguousarray(value, dtype=np.float64)


def kernel_problem(problem: LocalProblem) -> KernelProblem:
    """Flatten a :class:`~swarm_async.cost.LocalProblem` for the kernel."""
    horizon = problem.horizon
    psi = problem.reference_headings
    ref_angle = psi[None, :] + problem.desired_bearings[:, None]  # (J, Np)
    n_obs = problem.obstacle_centers.shape[0]
    step_floors = _or_zeros(problem.keepout_step_floors, (horizon,))
    if step_floors.shape != (horizon,):  # the kernel reads one per step, unchecked
        raise ValueError(
            f"keepout_step_floors must have shape ({horizon},), got {step_floors.shape}")

    def positions(value: Array | None) -> Array:
        if value is None or value.shape[0] == 0:
            return np.zeros((0, horizon, 2))
        return _contiguous(value)

    def or_zeros(value: Array | None, empty_shape: tuple[int, ...]) -> Array:
        return np.zeros(empty_shape) if value is None else _contiguous(value)

    return KernelProblem(
        state=_contiguous(problem.state),
        ts=float(problem.ts),
        v_cruise=float(problem.v_cruise),
        separation_soft=float(problem.separation),
        neighbour_positions=positions(problem.neighbour_positions),
        desired_distances=_contiguous(problem.desired_distances),
        reference_cos=np.ascontiguousarray(np.cos(ref_angle)),
        reference_sin=np.ascontiguousarray(np.sin(ref_angle)),
        reference_headings=_contiguous(psi),
        reference_heading_cos=np.cos(psi),
        reference_heading_sin=np.sin(psi),
        tracking_points=or_zeros(problem.tracking_points, (0, 2)),
        obstacle_centers=_contiguous(problem.obstacle_centers).reshape(n_obs, 2),
        obstacle_penalty_radii=_contiguous(problem.obstacle_radii),
        traffic_positions=positions(problem.traffic_positions),
        previous_control=or_zeros(problem.previous_control, (2,)),
        lookahead_steps=int(problem.obstacle_lookahead_steps),
        obstacle_keepout_radii=or_zeros(problem.obstacle_keepout_radii, (n_obs,)),
        keepout_positions=positions(problem.keepout_positions),
        keepout_radii=or_zeros(problem.keepout_radii, (0,)),
        keepout_step_floors=step_floors,
        terminal_loiter=bool(problem.terminal_loiter),
        speed_saturation=bool(problem.speed_saturation),
        **_config_fields(problem),
    )


@dataclass(frozen=True)
class FhocpResult:
    """Best plan found by the compiled PSO and what it cost to find it."""

    best: Array  # (Np, 2)
    cost: float
    violation: float  # total constraint violation of ``best``, m (0: feasible)
    iterations: int
    evaluations: int
    history: Array  # (iterations + 1,)

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0


_NO_WARM = np.zeros((0, 2))


#: a keep-out row is dropped only when every admissible plan stays this much farther than
#: its radius, m (far above the rounding of a distance)
_REACH_SLACK_M = 1e-3


#: step indices 0 .. n-1 as float64 by n (:func:`within_reach`), read-only
_STEP_INDICES: dict[int, Array] = {}


def within_reach(problem: KernelProblem) -> KernelProblem:
    """``problem`` without the keep-out rows no plan of the search can come near: those
    whose position at every step is farther from the UAV now than its radius (at least that
    step's tightened floor) plus the farthest the UAV can have flown by then. The speed
    after step i is at most max(v, v_max) + a_max * i * ts (controls in the box, either
    rollout), so such a row adds exactly 0 m of violation to every plan: the search, its
    numbers and its result are the same, with the work of the rows that cannot bind left
    out."""
    positions = problem.keepout_positions
    if positions.shape[0] == 0:
        return problem
    ts = problem.ts
    base = max(abs(float(problem.state[2])), problem.v_max)
    steps = _STEP_INDICES.get(positions.shape[1])
    if steps is None:  # the horizon's step indices 0 .. Np-1, made once per horizon
        steps = np.arange(positions.shape[1], dtype=np.float64)
        steps.flags.writeable = False
        _STEP_INDICES[positions.shape[1]] = steps
    flown = np.cumsum(ts * (base + problem.a_max * ts * steps))  # after step i, m
    gaps = np.hypot(positions[:, :, 0] - problem.state[0], positions[:, :, 1] - problem.state[1])
    # NaN compares False: such a row is kept, as the kernel would see it
    radii = np.maximum(problem.keepout_radii[:, None], problem.keepout_step_floors[None, :])
    far = np.all(gaps - flown[None, :] > radii + _REACH_SLACK_M, axis=1)
    if not far.any():
        return problem
    near = ~far
    return problem._replace(keepout_positions=np.ascontiguousarray(positions[near]),
                            keepout_radii=np.ascontiguousarray(problem.keepout_radii[near]))


def solve_fhocp(
    problem: KernelProblem,
    config: PsoConfig,
    rng: np.random.Generator,
    warm_start: Array | None = None,
) -> FhocpResult:
    """Solve the FHOCP with the compiled PSO: one key from ``rng`` (the solve's counter-based
    stream, :mod:`swarm_async.pso_stream`), every other random number drawn in the kernel."""
    n = config.particles
    warm = _NO_WARM
    n_seeded = 0
    if warm_start is not None:
        warm = np.ascontiguousarray(warm_start, dtype=np.float64)
        n_seeded = max(1, int(round(config.warm_start_fraction * n)))
    history = np.empty(config.iterations + 1)
    best, cost, violation = pso_kernel(
        within_reach(problem), solve_key(rng), n, config.iterations, warm, n_seeded,
        float(config.warm_start_spread), float(config.velocity_fraction),
        float(config.inertia_start), float(config.inertia_end), float(config.c1),
        float(config.c2), history,
    )
    return FhocpResult(
        best=best,
        cost=float(cost),
        violation=float(violation),
        iterations=config.iterations,
        evaluations=n * (config.iterations + 1),
        history=history,
    )


def solve_fhocp_in_speed_band(
    problem: KernelProblem,
    config: PsoConfig,
    rng: np.random.Generator,
    warm_start: Array | None,
    ts_s: float,
    v_min_mps: float,
    v_max_mps: float,
) -> FhocpResult:
    """The PSO as hard mode searches, where the plant holds the speed in [v_min, v_max]
    (``problem.speed_saturation``; without it this is :func:`solve_fhocp`).

    The swarm searches first with the plain Euler model (the speed-band penalty on): when
    its best plan stays inside the band the two models are the same plan, bit for bit. When
    it leaves the band (it brakes below v_min or speeds past v_max, which the plant does
    not), the problem is solved again with the rollout saturated as the plant saturates it,
    so the plan found, judged, committed and published is the one flown. One key from
    ``rng`` per search. The built-in controller searches so; a plug-in that solves the
    tick's ``problem`` with the PSO should call this too."""
    if not problem.speed_saturation:
        return solve_fhocp(problem, config, rng, warm_start)
    result = solve_fhocp(problem._replace(speed_saturation=False), config, rng, warm_start)
    # the unsaturated rollout with its band given (-inf, inf), not omitted: a call that omits
    # a compiled function's defaults misses numba's fast dispatch (~0.3 ms a call)
    speeds = rollout_from(problem.state, result.best, ts_s, -math.inf, math.inf)[1:, 2]
    if speeds.min() >= v_min_mps and speeds.max() <= v_max_mps:
        return result
    return solve_fhocp(problem, config, rng, warm_start)


@njit(cache=True)
def evaluate_few(prob: KernelProblem, controls: Array) -> tuple[Array, Array, Array]:
    """:func:`evaluate_batch` holding the GIL: a few plans take microseconds, less than
    handing the GIL to another thread and waiting to get it back."""
    return evaluate_batch(prob, controls)


#: up to this many plans are evaluated without releasing the GIL
FEW_PLANS = 16


def evaluate_plans(problem: KernelProblem, controls: Array) -> tuple[Array, Array, Array]:
    """Stage costs (P, Np), costs (P,) and violations (P,) of plans (P, Np, 2)."""
    plans = np.ascontiguousarray(controls, dtype=np.float64)
    if plans.shape[0] <= FEW_PLANS:
        return evaluate_few(problem, plans)
    return evaluate_batch(problem, plans)


def warm_up() -> None:
    """Compile the kernel (or load it from the on-disk cache) now: ``launch`` calls it once
    before it starts its child processes, so N processes on a fresh machine do not all
    compile it at once; they load the cache this call wrote."""
    horizon = 2
    zeros = np.zeros
    problem = KernelProblem(
        state=np.array([0.0, 0.0, 20.0, 0.0]), ts=0.5, a_max=1.0, omega_max=0.2, v_min=10.0,
        v_max=30.0, v_cruise=20.0, w_distance=1.0, w_angle=1.0, w_tracking=1.0, w_speed=1.0,
        w_heading=1.0, w_effort=1.0, w_smoothness=1.0, w_speed_band=1.0, w_separation=1.0,
        w_obstacle=1.0, separation_soft=10.0, neighbour_positions=zeros((0, horizon, 2)),
        desired_distances=zeros(0), reference_cos=zeros((0, horizon)),
        reference_sin=zeros((0, horizon)), reference_headings=zeros(horizon),
        reference_heading_cos=np.ones(horizon), reference_heading_sin=zeros(horizon),
        tracking_points=zeros((0, 2)), obstacle_centers=zeros((0, 2)),
        obstacle_penalty_radii=zeros(0), traffic_positions=zeros((0, horizon, 2)),
        previous_control=zeros(2), lookahead_steps=0, obstacle_keepout_radii=zeros(0),
        keepout_positions=zeros((0, horizon, 2)), keepout_radii=zeros(0),
        keepout_step_floors=zeros(horizon), terminal_loiter=True,
        speed_saturation=True,
    )
    solve_fhocp(problem, PsoConfig(particles=2, iterations=1), np.random.default_rng(0))
    solve_fhocp(problem, PsoConfig(particles=2, iterations=1), np.random.default_rng(0),
                zeros((horizon, 2)))
    evaluate_plans(problem, zeros((1, horizon, 2)))
    evaluate_plans(problem, zeros((FEW_PLANS + 1, horizon, 2)))
    _warm_up_tick_path()


def _warm_up_tick_path() -> None:
    """The tick path's other compiled helpers (tick_math, the path evaluation), so that no
    first call compiles inside a run's tick (a lockstep deadline could run out on it)."""
    from swarm_async.paths import VirtualPath
    from swarm_async.tick_math import (
        aligned_positions,
        extrapolated_positions,
        reachable_keepouts_of_table,
        rk4_step,
        rollout_from,
    )

    state = np.array([0.0, 0.0, 20.0, 0.0])
    aligned_positions(np.zeros((1, 3, 4)), np.zeros(1, dtype=np.int64), 0, 2, 0.5)
    extrapolated_positions(np.zeros((1, 4)), np.ones(2), 0.5)
    reachable_keepouts_of_table(np.zeros((1, 3, 4)), np.zeros(1, dtype=np.int64),
                                np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), 1, 0, 3,
                                0.5, np.zeros(2), np.ones(1), np.ones(1), np.ones(1),
                                np.zeros(1, dtype=np.bool_), 1.0)
    rollout_from(state, np.zeros((2, 2)), 0.5, 10.0, 30.0)
    rk4_step(state, np.zeros(2), 0.5, 4)
    path = VirtualPath.from_pieces((0.0, 0.0), 0.0, [("line", 10.0), ("arc", 5.0, 1.0)])
    path.evaluate(np.array([-1.0, 3.0, 12.0, 30.0]))
    path.at(12.0)
