"""Benchmark of one FHOCP solve: the compiled kernel against the numpy PSO and pyswarms.

Setting: the tracker UAV 2 of Example I (scenarios/paper_example1.toml) in formation with
its two neighbours, horizon 10, PSO 40 particles x 40 iterations (the shipped values),
warm-started like the controller does. 200 problems: the formation placed at 200 points
along the virtual trajectory (lines and arcs), the tracker perturbed off its slot. On the
same problems and in the same run:

- ``compiled``: ``swarm_async.kernel.solve_fhocp`` (numba, the solver the agents use);
- ``numpy_reference``: ``swarm_async.pso.solve_pso`` over the vectorised numpy cost
  (the readable reference, and the solver before the kernel);
- ``pyswarms``: ``pyswarms.single.GlobalBestPSO`` over the same numpy cost, same swarm
  size, iterations and c1/c2, inertia 0.65 (the mean of our 0.9 -> 0.4 schedule), what a
  Python user would pick instead (bench-only extra: ``pip install -e '.[bench]'``);
- ``sqp``: ``swarm_async.sqp.solve_fhocp_sqp``, CasADi's IPOPT on the same problem from the
  same warm start (``[mpc] solver = "sqp"``; extra ``sqp``: ``pip install casadi``), its
  final cost by the same kernel evaluation.

Prints median / p95 solve time and the median final cost of each, their ratios, and --
on one problem -- the numpy ``stage_costs`` against a naive per-particle Python loop and the
compiled evaluation (largest differences). ``--json`` prints one JSON object instead.

Run: ``python bench/bench_solve.py [--problems 200] [--seed 1] [--json]``. Asserts nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from swarm_async.build import nominal_path
from swarm_async.controller import LocalController, NeighbourPrediction, Observation
from swarm_async.cost import LocalProblem, stage_costs
from swarm_async.kernel import evaluate_plans, kernel_problem, solve_fhocp
from swarm_async.pso import PsoProblem
from swarm_async.scenario import load_scenario
from swarm_async.vtg import VirtualTarget

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_example1.toml"


def build_problem(seed: int, s_tracker: float = 1600.0) -> tuple[LocalController, LocalProblem]:
    """The FHOCP of the tracker UAV 2 in formation at ``s_tracker`` (m along the path; the
    default is 100 m into the first, left arc), two neighbours; ``seed`` perturbs its state."""
    scenario = load_scenario(SCENARIO)
    path = nominal_path(scenario)
    ctrl = LocalController(2, scenario, np.random.default_rng(seed))
    ts, horizon = scenario.run.ts_s, scenario.mpc.horizon
    psi = float(path.heading(s_tracker))
    p2 = path.position(s_tracker)
    jitter = np.random.default_rng(seed + 1000)
    state = np.array([p2[0], p2[1], 25.0, psi]) + jitter.normal(0.0, [10.0, 10.0, 2.0, 0.1])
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


def solve_median_ms(problems: int = 100, seed: int = 1) -> float:
    """This machine's compiled-solve median right now, ms: the first measurement of
    :func:`main` (Example I's tracker, warm-started, one solve at a time) on ``problems``
    problems, for benches that print their figures beside it."""
    ctrl, _ = build_problem(seed)
    cfg = ctrl.scenario.pso
    path = nominal_path(ctrl.scenario)
    stations = np.linspace(300.0, path.length - 300.0, problems)
    compiled = [kernel_problem(build_problem(seed + k, float(s))[1]) for k, s in enumerate(stations)]
    rng = np.random.default_rng(seed)
    warms = []
    for kp in compiled:
        first = solve_fhocp(kp, cfg, rng).best
        warms.append(np.vstack([first[1:], first[-1:]]))
    times = []
    for kp, warm in zip(compiled, warms):
        started = time.perf_counter()
        solve_fhocp(kp, cfg, rng, warm)
        times.append(time.perf_counter() - started)
    return float(np.median(times) * 1e3)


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


def pyswarms_solve(problem: LocalProblem, cfg, seed: int, warm: np.ndarray) -> float:
    """One pyswarms GlobalBestPSO solve of the same problem; returns its final cost."""
    import pyswarms  # bench-only extra

    horizon = problem.horizon
    low, high = problem.control_bounds
    lower = np.broadcast_to(low, (horizon, 2)).reshape(-1)
    upper = np.broadcast_to(high, (horizon, 2)).reshape(-1)
    np.random.seed(seed)  # pyswarms draws from numpy's global generator
    init = lower + np.random.random((cfg.particles, lower.size)) * (upper - lower)
    init[0] = np.clip(warm.reshape(-1), lower, upper)
    optimiser = pyswarms.single.GlobalBestPSO(
        n_particles=cfg.particles, dimensions=lower.size,
        options={"c1": cfg.c1, "c2": cfg.c2, "w": 0.5 * (cfg.inertia_start + cfg.inertia_end)},
        bounds=(lower, upper), velocity_clamp=None, init_pos=init,
    )
    cost, _ = optimiser.optimize(
        lambda x: stage_costs(problem, x.reshape(-1, horizon, 2)).sum(-1),
        iters=cfg.iterations, verbose=False,
    )
    return float(cost)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    logging.getLogger("pyswarms").setLevel(logging.ERROR)

    ctrl, _ = build_problem(args.seed)
    cfg = ctrl.scenario.pso
    path = nominal_path(ctrl.scenario)
    stations = np.linspace(300.0, path.length - 300.0, args.problems)
    problems = [build_problem(args.seed + k, float(s))[1] for k, s in enumerate(stations)]
    horizon = problems[0].horizon
    low, high = problems[0].control_bounds
    lower = np.broadcast_to(low, (horizon, 2)).copy()
    upper = np.broadcast_to(high, (horizon, 2)).copy()

    # a warm start per problem (a first solve, shifted by one step, as the controller does)
    rng = np.random.default_rng(args.seed)
    compiled_problems = [kernel_problem(p) for p in problems]
    solve_fhocp(compiled_problems[0], cfg, rng)  # compile / load the cache before timing
    warms = []
    for kp in compiled_problems:
        first = solve_fhocp(kp, cfg, rng).best
        warms.append(np.vstack([first[1:], first[-1:]]))

    def timed(solve) -> tuple[np.ndarray, list[float]]:
        times, costs = [], []
        for k in range(len(problems)):
            started = time.perf_counter()
            costs.append(solve(k))
            times.append(time.perf_counter() - started)
        return np.array(times), costs

    compiled_rng = np.random.default_rng(args.seed + 1)
    t_compiled, c_compiled = timed(
        lambda k: solve_fhocp(compiled_problems[k], cfg, compiled_rng, warms[k]).cost
    )
    numpy_rng = np.random.default_rng(args.seed + 1)
    t_numpy, c_numpy = timed(
        lambda k: PsoProblem(lambda u: stage_costs(problems[k], u).sum(-1), lower, upper)
        .solve(cfg, numpy_rng, warms[k]).cost
    )
    try:
        # pyswarms' Reporter opens ./report.log for a file handler on the root logger at
        # each optimiser: in a scratch folder, not wherever the bench is run from
        with tempfile.TemporaryDirectory() as scratch, contextlib.chdir(scratch):
            t_pyswarms, c_pyswarms = timed(
                lambda k: pyswarms_solve(problems[k], cfg, args.seed + k, warms[k])
            )
    except ImportError:
        t_pyswarms, c_pyswarms = None, None
    from swarm_async.sqp import casadi_problem

    t_sqp: np.ndarray | None = None
    c_sqp: list[float] | None = None
    if casadi_problem() is None:
        from swarm_async.sqp import solve_fhocp_sqp

        solve_fhocp_sqp(compiled_problems[0], warms[0])  # build the NLP before timing
        t_sqp, c_sqp = timed(lambda k: solve_fhocp_sqp(compiled_problems[k], warms[k]).cost)

    # one problem: numpy vectorised vs naive loop vs compiled evaluation, same particles
    problem = problems[len(problems) // 2]
    particles = lower + np.random.default_rng(args.seed + 1).random((cfg.particles, horizon, 2)) * (
        upper - lower
    )
    vec = stage_costs(problem, particles)
    ref = naive_stage_costs(problem, particles)
    compiled_stages = evaluate_plans(compiled_problems[len(problems) // 2], particles)[0]
    scale = max(1.0, float(np.max(np.abs(ref))))
    diff = float(np.max(np.abs(vec - ref)) / scale)
    diff_compiled = float(np.max(np.abs(compiled_stages - ref)) / scale)
    t_vec = time_per_call(lambda: stage_costs(problem, particles), 200)
    t_naive = time_per_call(lambda: naive_stage_costs(problem, particles), 5)

    def ms(t: np.ndarray, q: float) -> float:
        return float(np.percentile(t, q) * 1e3)

    result = {
        "problems": len(problems),
        "particles": cfg.particles,
        "iterations": cfg.iterations,
        "horizon": horizon,
        "neighbours": int(problem.neighbour_positions.shape[0]),
        "median_ms": ms(t_compiled, 50),
        "p95_ms": ms(t_compiled, 95),
        "final_cost_median": statistics.median(c_compiled),
        "numpy_reference_median_ms": ms(t_numpy, 50),
        "numpy_reference_p95_ms": ms(t_numpy, 95),
        "numpy_reference_final_cost_median": statistics.median(c_numpy),
        "pyswarms_median_ms": None if t_pyswarms is None else ms(t_pyswarms, 50),
        "pyswarms_final_cost_median": None if c_pyswarms is None else statistics.median(c_pyswarms),
        "ratio_vs_pyswarms": None if t_pyswarms is None else ms(t_pyswarms, 50) / ms(t_compiled, 50),
        "ratio_vs_numpy_reference": ms(t_numpy, 50) / ms(t_compiled, 50),
        "sqp_median_ms": None if t_sqp is None else ms(t_sqp, 50),
        "sqp_p95_ms": None if t_sqp is None else ms(t_sqp, 95),
        "sqp_final_cost_median": None if c_sqp is None else statistics.median(c_sqp),
        "sqp_cost_below_pso_share": None if c_sqp is None else
            float(np.mean(np.array(c_sqp) < np.array(c_compiled))),
        "sqp_vs_pso_cost_ratio_median": None if c_sqp is None else
            float(np.median(np.array(c_sqp) / np.array(c_compiled))),
        "compiled_cost_not_worse_share": float(np.mean(np.array(c_compiled) <= np.array(c_numpy) * (1 + 1e-9))),
        "evaluations_per_s": cfg.particles * (cfg.iterations + 1) / float(np.median(t_compiled)),
        "stage_costs_vectorised_us": t_vec * 1e6,
        "stage_costs_naive_loop_us": t_naive * 1e6,
        "vectorised_vs_naive_ratio": t_naive / t_vec,
        "max_rel_difference_numpy_vs_naive": diff,
        "max_rel_difference_compiled_vs_naive": diff_compiled,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"FHOCP solve benchmark  ({platform.python_implementation()} {platform.python_version()}, "
          f"numpy {np.__version__}, {platform.machine()})")
    print(f"  {len(problems)} problems: UAV 2 (tracker) along the Example I path, horizon {horizon}, "
          f"{result['neighbours']} neighbours, PSO {cfg.particles} particles x {cfg.iterations} "
          "iterations, warm-started")
    rows = [("compiled kernel", t_compiled, c_compiled), ("numpy reference", t_numpy, c_numpy)]
    if t_pyswarms is not None:
        rows.append(("pyswarms GlobalBestPSO", t_pyswarms, c_pyswarms))
    if t_sqp is not None and c_sqp is not None:
        rows.append(("sqp (CasADi IPOPT)", t_sqp, c_sqp))
    for name, t, c in rows:
        print(f"  {name:24s} median {ms(t, 50):7.2f} ms  p95 {ms(t, 95):7.2f} ms  "
              f"final cost median {statistics.median(c):10.1f}")
    if t_pyswarms is not None:
        print(f"  compiled is {result['ratio_vs_pyswarms']:.1f}x faster than pyswarms, "
              f"{result['ratio_vs_numpy_reference']:.1f}x faster than the numpy reference")
    else:
        print("  pyswarms not installed (pip install -e '.[bench]'): no comparison with it")
    if c_sqp is not None:
        print(f"  sqp final cost below the compiled PSO's on "
              f"{100 * result['sqp_cost_below_pso_share']:.0f} % of the problems; median ratio "
              f"sqp/PSO {result['sqp_vs_pso_cost_ratio_median']:.3f}; sqp takes "
              f"{ms(t_sqp, 50) / ms(t_compiled, 50):.1f}x the PSO's median time")
    else:
        print("  casadi not installed (pip install casadi): no sqp column")
    print(f"  compiled final cost <= numpy reference's on {100 * result['compiled_cost_not_worse_share']:.0f} % "
          "of the problems (same random stream: equal up to rounding)")
    print(f"  stage_costs on {cfg.particles} particles: vectorised {t_vec * 1e6:.1f} us, "
          f"naive Python loop {t_naive * 1e6:.1f} us  ->  vectorised is {t_naive / t_vec:.1f}x faster")
    print(f"  largest relative difference to the naive loop: numpy {diff:.1e}, compiled {diff_compiled:.1e}")


if __name__ == "__main__":
    main()
