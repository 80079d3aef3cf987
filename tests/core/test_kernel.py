"""The compiled FHOCP kernel against the numpy reference cost, term by term, and its PSO
against the numpy PSO (same random stream, same optimum)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_async.cost import LocalProblem, stage_costs
from swarm_async.kernel import evaluate_plans, kernel_problem, solve_fhocp
from swarm_async.pso import PsoProblem
from swarm_async.scenario import LimitsConfig, PsoConfig, WeightsConfig

TERMS = list(WeightsConfig.model_fields)
LIMITS = LimitsConfig()


def random_problem(rng: np.random.Generator, **weights: float) -> LocalProblem:
    """A random local problem: neighbours, traffic, obstacles, tracking, all scattered."""
    horizon = int(rng.integers(3, 15))
    n_nbr, n_traffic, n_obs = (int(x) for x in rng.integers(0, 4, 3))
    state = np.array([*rng.uniform(-200, 200, 2), rng.uniform(15, 35), rng.uniform(-np.pi, np.pi)])
    return LocalProblem(
        state=state,
        ts=float(rng.choice([0.2, 0.5, 1.0])),
        limits=LIMITS,
        weights=WeightsConfig(**weights),
        v_cruise=25.0,
        separation=float(rng.uniform(40, 120)),
        neighbour_positions=rng.uniform(-300, 300, (n_nbr, horizon, 2)),
        desired_distances=rng.uniform(50, 200, n_nbr),
        desired_bearings=rng.uniform(-np.pi, np.pi, n_nbr),
        reference_headings=rng.uniform(-np.pi, np.pi, horizon),
        tracking_points=rng.uniform(-300, 300, (horizon, 2)) if rng.random() < 0.5 else None,
        obstacle_centers=rng.uniform(-300, 300, (n_obs, 2)),
        obstacle_radii=rng.uniform(50, 200, n_obs),
        traffic_positions=rng.uniform(-300, 300, (n_traffic, horizon, 2)) if n_traffic else None,
        previous_control=rng.uniform(-1, 1, 2) * [LIMITS.a_max, LIMITS.omega_max]
        if rng.random() < 0.5 else None,
        obstacle_lookahead_steps=int(rng.integers(0, 6)),
    )


def random_controls(rng: np.random.Generator, problem: LocalProblem, n: int = 16) -> np.ndarray:
    return rng.uniform(-1, 1, (n, problem.horizon, 2)) * [LIMITS.a_max, LIMITS.omega_max]


@pytest.mark.parametrize("term", TERMS)
def test_each_compiled_term_agrees_with_the_numpy_cost_on_random_problems(term):
    rng = np.random.default_rng(abs(hash(term)) % 2**32)
    only = {name: 0.0 for name in TERMS} | {term: 1.0}
    for _ in range(40):
        problem = random_problem(rng, **only)
        controls = random_controls(rng, problem)
        reference = stage_costs(problem, controls)
        compiled, totals, violations = evaluate_plans(kernel_problem(problem), controls)
        scale = max(1.0, float(np.abs(reference).max()))
        assert np.max(np.abs(compiled - reference)) / scale < 1e-9, term
        assert np.allclose(totals, reference.sum(-1), rtol=1e-9, atol=1e-9 * scale)
        assert not violations.any()  # soft problem: no hard constraint


def test_all_terms_together_agree_with_the_numpy_cost():
    rng = np.random.default_rng(7)
    for _ in range(100):
        weights = {name: float(rng.uniform(0, 100)) for name in TERMS}
        problem = random_problem(rng, **weights)
        controls = random_controls(rng, problem)
        reference = stage_costs(problem, controls)
        compiled = evaluate_plans(kernel_problem(problem), controls)[0]
        assert np.max(np.abs(compiled - reference)) / max(1.0, np.abs(reference).max()) < 1e-9


def test_compiled_pso_draws_the_numpy_stream_and_finds_the_same_optimum():
    """Same Generator state in, same solve key, same counter-based numbers used: the compiled
    PSO ends where the numpy PSO over the numpy cost ends (up to rounding), and leaves the
    Generator in the same place."""
    rng = np.random.default_rng(11)
    problem = random_problem(rng, distance=1.0, angle=3000.0, speed=2.0, heading=200.0,
                             effort=5.0, tracking=5.0, smoothness=20.0)
    config = PsoConfig(particles=20, iterations=15)
    low, high = problem.control_bounds
    lower = np.broadcast_to(low, (problem.horizon, 2)).copy()
    upper = np.broadcast_to(high, (problem.horizon, 2)).copy()
    warm = random_controls(rng, problem, 1)[0]
    numpy_rng, kernel_rng = np.random.default_rng(5), np.random.default_rng(5)
    reference = PsoProblem(lambda u: stage_costs(problem, u).sum(-1), lower, upper).solve(
        config, numpy_rng, warm
    )
    compiled = solve_fhocp(kernel_problem(problem), config, kernel_rng, warm)
    assert compiled.feasible
    assert compiled.cost == pytest.approx(reference.cost, rel=1e-9)
    assert np.allclose(compiled.best, reference.best, atol=1e-7)
    assert numpy_rng.random() == kernel_rng.random()


def test_a_seed_fixes_the_solve_bit_for_bit():
    rng = np.random.default_rng(3)
    problem = kernel_problem(random_problem(rng, distance=1.0, angle=3000.0, heading=200.0))
    config = PsoConfig()
    first = solve_fhocp(problem, config, np.random.default_rng(9))
    second = solve_fhocp(problem, config, np.random.default_rng(9))
    assert first.best.tobytes() == second.best.tobytes()
    assert first.cost == second.cost
    assert first.history.tobytes() == second.history.tobytes()
