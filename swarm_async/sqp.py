"""The gradient-based FHOCP backend (``[mpc] solver = "sqp"``): the same local problem as the
PSO's kernel (swarm_async.kernel), solved by CasADi's IPOPT (optional extra ``sqp``:
``pip install casadi``).

The cost is the kernel's running cost written symbolically term for term (the Euler
rollout, distance, angle, tracking, speed, heading, effort, smoothness, speed band,
separation and obstacle penalties, the obstacle look-ahead); the control box is the
variables' bounds; the hard constraints of ``safety.mode = "hard"`` are inequality
constraints on the squared distances: every plan point outside each obstacle's keep-out
radius and each other UAV's keep-out disc, and the terminal loiter circle clear of every
obstacle on the side that clears at the initial guess (the kernel takes either side, a
disjunction a gradient method cannot; see docs/api.md#solvers). IPOPT starts from the warm
start (the stored plan shifted by its age; zero control at the first solve) and is
deterministic, so a seeded run stays reproducible.

The answer is judged by the kernel itself (:func:`swarm_async.kernel.evaluate_plans`):
IPOPT's plan is kept only if it ranks before the initial guess feasibility first, so the
result is never worse than the warm start by the kernel's measure; a plan that still breaks a
hard constraint is tried again from a full left and a full right turn. The NLP is built once
per problem shape and thread, with the problem's numbers as parameters.
"""

from __future__ import annotations

import importlib.util
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_async.kernel import (
    Array,
    FhocpResult,
    KernelProblem,
    evaluate_plans,
    ranks_before,
)

#: IPOPT's options: quiet, bounded work per solve
IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.max_iter": 60,
    "ipopt.tol": 1e-6,
    "ipopt.acceptable_tol": 1e-3,
    "ipopt.acceptable_iter": 5,
}


#: the constraints keep this much inside the kernel's (m): IPOPT may end a hair outside its
#: constraints, and the kernel counts any intrusion as infeasible
INNER_MARGIN_M = 0.01


def casadi_problem() -> str | None:
    """Why the ``sqp`` solver cannot run here (None: it can)."""
    if importlib.util.find_spec("casadi") is None:
        return "casadi (pip install casadi, the sqp extra), which is not installed"
    return None


@dataclass(frozen=True)
class _Shape:
    horizon: int
    neighbours: int
    traffic: int
    obstacles: int
    keepouts: int
    tracking: bool
    lookahead: int
    loiter: bool


@dataclass(frozen=True)
class _Nlp:
    solver: Any  # casadi.Function: the IPOPT solve
    cost: Any  # casadi.Function (u, p) -> the running cost (what IPOPT minimises)
    constraints: Any  # casadi.Function (u, p) -> g (>= 0 where the plan keeps them)


def _shape(prob: KernelProblem) -> _Shape:
    return _Shape(
        horizon=int(prob.reference_headings.shape[0]),
        neighbours=int(prob.neighbour_positions.shape[0]),
        traffic=int(prob.traffic_positions.shape[0]),
        obstacles=int(prob.obstacle_centers.shape[0]),
        keepouts=int(prob.keepout_positions.shape[0]),
        tracking=bool(prob.tracking_points.shape[0] > 0),
        lookahead=int(prob.lookahead_steps) if prob.obstacle_centers.shape[0] else 0,
        loiter=bool(prob.terminal_loiter) and bool(np.any(prob.obstacle_keepout_radii > 0.0)),
    )


_SCALARS = ("ts", "a_max", "omega_max", "v_min", "v_max", "v_cruise", "w_distance", "w_angle",
            "w_tracking", "w_speed", "w_heading", "w_effort", "w_smoothness", "w_speed_band",
            "w_separation", "w_obstacle", "separation_soft")


def _parameters(prob: KernelProblem, shape: _Shape, side: float) -> Array:
    """The problem's numbers, flat, in the order :func:`_build` reads them."""
    parts: list[Array] = [
        np.array([float(getattr(prob, name)) for name in _SCALARS]),
        np.asarray(prob.state, dtype=float), np.asarray(prob.previous_control, dtype=float),
        prob.neighbour_positions.reshape(-1), prob.desired_distances.reshape(-1),
        prob.reference_cos.reshape(-1), prob.reference_sin.reshape(-1),
        prob.reference_heading_cos.reshape(-1), prob.reference_heading_sin.reshape(-1),
        prob.tracking_points.reshape(-1) if shape.tracking else np.zeros(0),
        prob.traffic_positions.reshape(-1), prob.obstacle_centers.reshape(-1),
        prob.obstacle_penalty_radii.reshape(-1), prob.obstacle_keepout_radii.reshape(-1),
        prob.keepout_positions.reshape(-1), prob.keepout_radii.reshape(-1),
        prob.keepout_step_floors.reshape(-1), np.array([side]),
    ]
    return np.concatenate([np.asarray(p, dtype=float).reshape(-1) for p in parts])


def _build(shape: _Shape) -> _Nlp:
    """The parametric NLP of one problem shape (see the module docstring)."""
    import casadi as ca

    n, J, K, O, M = shape.horizon, shape.neighbours, shape.traffic, shape.obstacles, shape.keepouts
    sizes = [len(_SCALARS), 4, 2, J * n * 2, J, J * n, J * n, n, n,
             n * 2 if shape.tracking else 0, K * n * 2, O * 2, O, O, M * n * 2, M, n, 1]
    p = ca.SX.sym("p", sum(sizes))
    chunks, at = [], 0
    for size in sizes:
        chunks.append(p[at:at + size])
        at += size
    (scal, x0, u_prev, nbr, dist_ref, rcos, rsin, hcos, hsin, track, traffic, centres,
     pen_r, keep_r, keep_pos, keep_rad, keep_floor, side) = chunks
    s = {name: scal[i] for i, name in enumerate(_SCALARS)}
    u = ca.SX.sym("u", n * 2)  # a_0, omega_0, a_1, ...

    def hinge2(value: Any) -> Any:
        return ca.fmax(0.0, value) ** 2

    def at2(flat: Any, index: int) -> tuple[Any, Any]:
        return flat[2 * index], flat[2 * index + 1]

    px, py, v, th = x0[0], x0[1], x0[2], x0[3]
    a_prev, om_prev = u_prev[0], u_prev[1]
    cost: Any = 0
    g: list[Any] = []
    for k in range(n):
        a, om = u[2 * k], u[2 * k + 1]
        px = px + s["ts"] * v * ca.cos(th)
        py = py + s["ts"] * v * ca.sin(th)
        v = v + s["ts"] * a
        th = th + s["ts"] * om
        ch, sh = ca.cos(th), ca.sin(th)
        c: Any = 0
        for j in range(J):
            qx, qy = at2(nbr, j * n + k)
            rx, ry = qx - px, qy - py
            dist = ca.sqrt(rx * rx + ry * ry + 1e-12)
            c += s["w_distance"] * (dist - dist_ref[j]) ** 2
            c += s["w_angle"] * 2.0 * (1.0 - (rx * rcos[j * n + k] + ry * rsin[j * n + k])
                                       / ca.fmax(dist, 1e-6))
            c += s["w_separation"] * hinge2(s["separation_soft"] - dist)
        for j in range(K):
            qx, qy = at2(traffic, j * n + k)
            dist = ca.sqrt((qx - px) ** 2 + (qy - py) ** 2 + 1e-12)
            c += s["w_separation"] * hinge2(s["separation_soft"] - dist)
        if shape.tracking:
            tx, ty = at2(track, k)
            c += s["w_tracking"] * ((px - tx) ** 2 + (py - ty) ** 2)
        c += s["w_speed"] * (v - s["v_cruise"]) ** 2
        c += s["w_heading"] * 2.0 * (1.0 - (ch * hcos[k] + sh * hsin[k]))
        c += s["w_effort"] * ((a / s["a_max"]) ** 2 + (om / s["omega_max"]) ** 2)
        c += s["w_smoothness"] * (((a - a_prev) / s["a_max"]) ** 2
                                  + ((om - om_prev) / s["omega_max"]) ** 2)
        a_prev, om_prev = a, om
        band = ca.fmax(0.0, s["v_min"] - v) + ca.fmax(0.0, v - s["v_max"])
        c += s["w_speed_band"] * band * band
        for o in range(O):
            ox, oy = at2(centres, o)
            d2 = (px - ox) ** 2 + (py - oy) ** 2
            c += s["w_obstacle"] * hinge2(pen_r[o] - ca.sqrt(d2 + 1e-12))
            active = ca.if_else(keep_r[o] > 0.0, 1.0, 0.0)  # a radius 0 keeps nothing out
            g.append(active * (d2 - (keep_r[o] + INNER_MARGIN_M) ** 2))
        for m in range(M):
            qx, qy = at2(keep_pos, m * n + k)
            g.append((px - qx) ** 2 + (py - qy) ** 2
                     - (ca.fmax(keep_rad[m], keep_floor[k]) + INNER_MARGIN_M) ** 2)
        if k == n - 1:
            for step in range(1, shape.lookahead + 1):
                tau = s["ts"] * step
                cx, cy = px + v * tau * ch, py + v * tau * sh
                for o in range(O):
                    ox, oy = at2(centres, o)
                    dist = ca.sqrt((cx - ox) ** 2 + (cy - oy) ** 2 + 1e-12)
                    c += s["w_obstacle"] * hinge2(pen_r[o] - dist)
        cost += c
    if shape.loiter:
        r_loiter = ca.fmax(v, 0.0) / s["omega_max"]
        cx = px - side[0] * r_loiter * ca.sin(th)
        cy = py + side[0] * r_loiter * ca.cos(th)
        for o in range(O):
            ox, oy = at2(centres, o)
            active = ca.if_else(keep_r[o] > 0.0, 1.0, 0.0)
            g.append(active * ((cx - ox) ** 2 + (cy - oy) ** 2
                               - (r_loiter + keep_r[o] + INNER_MARGIN_M) ** 2))
    constraints = ca.vertcat(*g) if g else ca.SX.zeros(0)
    solver = ca.nlpsol("fhocp", "ipopt", {"x": u, "p": p, "f": cost, "g": constraints},
                       IPOPT_OPTIONS)
    return _Nlp(solver, ca.Function("cost", [u, p], [cost]),
                ca.Function("constraints", [u, p], [constraints]))


_cache = threading.local()


def _nlp(shape: _Shape) -> _Nlp:
    """The NLP of ``shape``, built once per thread (a CasADi solver is not shared)."""
    built: dict[_Shape, _Nlp] | None = getattr(_cache, "built", None)
    if built is None:
        built = _cache.built = {}
    if shape not in built:
        built[shape] = _build(shape)
    return built[shape]


def _loiter_side(prob: KernelProblem, guess: Array) -> float:
    """+1 (left) or -1 (right): the loiter side that clears more at the initial guess."""
    states = prob.state.copy()
    px, py, v, th = (float(x) for x in states)
    for a, om in guess:
        px += prob.ts * v * np.cos(th)
        py += prob.ts * v * np.sin(th)
        v += prob.ts * a
        th += prob.ts * om
    r = max(v, 0.0) / prob.omega_max
    best, chosen = -np.inf, 1.0
    for side in (1.0, -1.0):
        c = np.array([px - side * r * np.sin(th), py + side * r * np.cos(th)])
        margins = [np.hypot(*(c - o)) - r - rk
                   for o, rk in zip(prob.obstacle_centers, prob.obstacle_keepout_radii) if rk > 0]
        worst = min(margins) if margins else np.inf
        if worst > best:
            best, chosen = worst, side
    return chosen


def symbolic_cost(problem: KernelProblem, controls: Array) -> float:
    """The running cost IPOPT minimises, of a plan (Np, 2) (equal to the kernel's)."""
    shape = _shape(problem)
    nlp = _nlp(shape)
    return float(nlp.cost(np.asarray(controls, dtype=float).reshape(-1),
                          _parameters(problem, shape, 1.0)))


def symbolic_constraints(problem: KernelProblem, controls: Array) -> Array:
    """The constraint values IPOPT keeps >= 0, of a plan (Np, 2), with the loiter side +1
    (one per obstacle and keep-out at each step, m^2, then the loiter's)."""
    shape = _shape(problem)
    nlp = _nlp(shape)
    return np.asarray(nlp.constraints(np.asarray(controls, dtype=float).reshape(-1),
                                      _parameters(problem, shape, 1.0))).reshape(-1)


def _ipopt(nlp: _Nlp, problem: KernelProblem, shape: _Shape, guess: Array,
           high: Array) -> tuple[Array, int]:
    """One IPOPT solve from ``guess``: the plan (clipped to the box; the guess if IPOPT
    returned no numbers) and IPOPT's iteration count."""
    n = shape.horizon
    side = _loiter_side(problem, guess) if shape.loiter else 1.0
    bounds = np.tile(high, n)
    answer = nlp.solver(x0=guess.reshape(-1), p=_parameters(problem, shape, side),
                        lbx=-bounds, ubx=bounds, lbg=0.0, ubg=np.inf)
    found = np.clip(np.asarray(answer["x"], dtype=float).reshape(n, 2), -high, high)
    iterations = int(nlp.solver.stats().get("iter_count", 0))
    return (found if np.all(np.isfinite(found)) else guess), iterations


def solve_fhocp_sqp(problem: KernelProblem, warm_start: Array | None = None) -> FhocpResult:
    """Solve the FHOCP by IPOPT from ``warm_start`` (zero control when None). When that
    plan still breaks a hard constraint, IPOPT starts again from a full left and a full
    right turn (a constraint straight ahead has no sideways gradient to follow). The result
    is the best, feasibility first by the kernel's own evaluation, of these plans and the
    initial guess. ``iterations``: IPOPT's, summed; ``evaluations``: the plans judged."""
    shape = _shape(problem)
    n = shape.horizon
    high = np.array([problem.a_max, problem.omega_max])
    guess = np.zeros((n, 2)) if warm_start is None else np.clip(warm_start, -high, high)
    nlp = _nlp(shape)
    found, iterations = _ipopt(nlp, problem, shape, guess, high)
    plans = [guess, found]
    _, costs, violations = evaluate_plans(problem, np.stack(plans))
    if violations[1] > 0.0:
        for turn in (1.0, -1.0):
            start = np.tile([0.0, turn * problem.omega_max], (n, 1))
            again, more = _ipopt(nlp, problem, shape, start, high)
            plans += [start, again]
            iterations += more
        _, costs, violations = evaluate_plans(problem, np.stack(plans))
    chosen = 0
    for index in range(1, len(plans)):
        if ranks_before(costs[index], violations[index], costs[chosen], violations[chosen]):
            chosen = index
    return FhocpResult(best=plans[chosen].copy(), cost=float(costs[chosen]),
                       violation=float(violations[chosen]), iterations=iterations,
                       evaluations=len(plans), history=np.array([costs[0], costs[chosen]]))


__all__ = ["IPOPT_OPTIONS", "casadi_problem", "solve_fhocp_sqp", "symbolic_cost"]
