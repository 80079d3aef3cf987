"""Benchmark of one FHOCP solve: constrained PSO over the vectorised stage costs.

Setting: the tracker UAV 2 of Example I (scenarios/paper_example1.toml) on the first arc
with its two neighbours, horizon 10, PSO 40 particles x 40 iterations (the shipped values),
warm-started like the controller does. Prints the time of one solve as median / p95 over
~200 solves, the cost evaluations per second, and -- measured in the same run on the same
particles -- the time of the vectorised ``stage_costs`` against a naive per-particle,
per-step Python loop computing the same cost (and the largest difference between the two).

Run: ``python bench/bench_solve.py [--solves 200] [--seed 1]``. Asserts nothing.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from swarm_async.build import nominal_path
from swarm_async.controller import LocalController, NeighbourPrediction, Observation
from swarm_async.cost import LocalProblem, stage_costs
from swarm_async.pso import PsoProblem
from swarm_async.scenario import load_scenario
from swarm_async.vtg import VirtualTarget

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_example1.toml"


def build_problem(seed: int) -> tuple[LocalController, LocalProblem]:
    """The FHOCP of the tracker UAV 2 in formation on the first arc, two neighbours."""
    scenario = load_scenario(SCENARIO)
    path = nominal_path(scenario)
    ctrl = LocalController(2, scenario, np.random.default_rng(seed))
    ts, horizon = scenario.run.ts_s, scenario.mpc.horizon
    s_tracker = 1600.0  # 100 m into the first (left) arc
    psi = float(path.heading(s_tracker))
    p2 = path.position(s_tracker)
    state = np.array([p2[0], p2[1], 25.0, psi])
    # the neighbours hold their places in the V around a point moving along the path at
    # 25 m/s, so their predictions turn with the formation
    s_k = s_tracker + 25.0 * ts * np.arange(horizon + 1)
    p_k, psi_k = path.position(s_k), path.heading(s_k)
    neighbours = {}
    for j, (d, bearing) in ctrl.edges.items():
        offset = d * np.column_stack([np.cos(psi_k + bearing), np.sin(psi_k + bearing)])
        states = np.column_stack([p_k + offset, np.full(horizon + 1, 25.0), psi_k])
        neighbours[j] = NeighbourPrediction(j, 0, states)
    target = VirtualTarget(s_tracker + 50.0, 25.0, 0)
    obs = Observation(0, state, neighbours, path, target, is_tracker=True)
    problem, _ = ctrl.build_problem(obs)
    return ctrl, problem


def naive_stage_costs(problem: LocalProblem, controls: np.ndarray) -> np.ndarray:
    """The same running cost as ``cost.stage_costs``, one particle and one step at a time."""
    w, lim = problem.weights, problem.limits
    ts = problem.ts
    n_particles, horizon = controls.shape[0], controls.shape[1]
    nbrs = problem.neighbour_positions.tolist()
    d_ref = problem.desired_distances.tolist()
    bearings = problem.desired_bearings.tolist()
    psis = problem.reference_headings.tolist()
    track = None if problem.tracking_points is None else problem.tracking_points.tolist()
    obstacles = list(zip(problem.obstacle_centers.tolist(), problem.obstacle_radii.tolist()))
    traffic = [] if problem.traffic_positions is None else problem.traffic_positions.tolist()
    previous = (0.0, 0.0) if problem.previous_control is None else tuple(problem.previous_control)
    x0, y0, v0, th0 = (float(c) for c in problem.state)
    out = np.zeros((n_particles, horizon))
    for p in range(n_particles):
        x, y, v, th = x0, y0, v0, th0
        a_prev, om_prev = previous
        for k in range(horizon):
            a, om = float(controls[p, k, 0]), float(controls[p, k, 1])
            x, y = x + ts * v * math.cos(th), y + ts * v * math.sin(th)
            v, th = v + ts * a, th + ts * om
            psi = psis[k]
            c = 0.0
            for j in range(len(nbrs)):
                rx, ry = nbrs[j][k][0] - x, nbrs[j][k][1] - y
                dist = math.hypot(rx, ry)
                c += w.distance * (dist - d_ref[j]) ** 2
                ang = psi + bearings[j]
                cos_err = (rx * math.cos(ang) + ry * math.sin(ang)) / max(dist, 1e-6)
                c += w.angle * 2.0 * (1.0 - cos_err)
                c += w.separation * max(0.0, problem.separation - dist) ** 2
            if track is not None:
                c += w.tracking * ((x - track[k][0]) ** 2 + (y - track[k][1]) ** 2)
            c += w.speed * (v - problem.v_cruise) ** 2
            c += w.heading * 2.0 * (1.0 - math.cos(th - psi))
            c += w.effort * ((a / lim.a_max) ** 2 + (om / lim.omega_max) ** 2)
            c += w.smoothness * (((a - a_prev) / lim.a_max) ** 2 + ((om - om_prev) / lim.omega_max) ** 2)
            a_prev, om_prev = a, om
            for other in traffic:
                dist_t = math.hypot(other[k][0] - x, other[k][1] - y)
                c += w.separation * max(0.0, problem.separation - dist_t) ** 2
            band = max(0.0, lim.v_min - v) + max(0.0, v - lim.v_max)
            c += w.speed_band * band**2
            for (ox, oy), r in obstacles:
                c += w.obstacle * max(0.0, r - math.hypot(x - ox, y - oy)) ** 2
            out[p, k] = c
    return out


def time_per_call(fn, repeats: int) -> float:
    """Best-of-5 mean time of one call, s."""
    best = math.inf
    for _ in range(5):
        started = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - started) / repeats)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solves", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    ctrl, problem = build_problem(args.seed)
    cfg = ctrl.scenario.pso
    horizon = problem.horizon
    low, high = problem.control_bounds
    lower = np.broadcast_to(low, (horizon, 2)).copy()
    upper = np.broadcast_to(high, (horizon, 2)).copy()
    pso = PsoProblem(lambda u: stage_costs(problem, u).sum(-1), lower, upper)
    rng = np.random.default_rng(args.seed)

    # warm up (imports, caches), then solve repeatedly, warm-started from the last plan
    # shifted by one step, as the controller does at consecutive instants
    warm = pso.solve(cfg, rng).best
    times, evaluations, costs = [], 0, []
    for _ in range(args.solves):
        guess = np.vstack([warm[1:], warm[-1:]])
        started = time.perf_counter()
        result = pso.solve(cfg, rng, guess)
        times.append(time.perf_counter() - started)
        evaluations += result.evaluations
        costs.append(result.cost)
        warm = result.best
    t = np.array(times)
    median, p95 = float(np.median(t)), float(np.percentile(t, 95))

    # vectorised stage costs vs the naive loop, same particles, same run
    particles = lower + np.random.default_rng(args.seed + 1).random((cfg.particles, horizon, 2)) * (
        upper - lower
    )
    vec = stage_costs(problem, particles)
    ref = naive_stage_costs(problem, particles)
    diff = float(np.max(np.abs(vec - ref)) / max(1.0, float(np.max(np.abs(ref)))))
    t_vec = time_per_call(lambda: stage_costs(problem, particles), 200)
    t_naive = time_per_call(lambda: naive_stage_costs(problem, particles), 5)

    print(f"FHOCP solve benchmark  ({platform.python_implementation()} {platform.python_version()}, "
          f"numpy {np.__version__}, {platform.machine()})")
    print(f"  problem: UAV 2 (tracker) on the first arc, horizon {horizon}, "
          f"{problem.neighbour_positions.shape[0]} neighbours, "
          f"PSO {cfg.particles} particles x {cfg.iterations} iterations, warm-started")
    print(f"  one solve over {args.solves} solves: median {median * 1e3:.2f} ms, "
          f"p95 {p95 * 1e3:.2f} ms (min {t.min() * 1e3:.2f}, max {t.max() * 1e3:.2f})")
    print(f"  evaluations: {evaluations // args.solves} per solve, "
          f"{evaluations / t.sum():,.0f} cost evaluations/s (one evaluation = one particle's "
          f"{horizon}-step plan)")
    print(f"  final cost: median {statistics.median(costs):.1f}")
    print(f"  stage_costs on {cfg.particles} particles: vectorised {t_vec * 1e6:.1f} us, "
          f"naive Python loop {t_naive * 1e6:.1f} us  ->  vectorised is {t_naive / t_vec:.1f}x faster")
    print(f"  vectorised vs naive, largest relative difference: {diff:.1e}")


if __name__ == "__main__":
    main()
