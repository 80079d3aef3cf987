"""The CasADi backend (swarm_async.sqp): the cost IPOPT minimises is the kernel's, term for
term; it keeps the hard constraints where the warm start breaks them; Example I settles
with it. Skipped where casadi is not installed (the optional extra ``sqp``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from swarm_async.sqp import casadi_problem

if casadi_problem() is not None:
    pytest.skip(f"sqp backend: {casadi_problem()}", allow_module_level=True)

from swarm_async.cost import LocalProblem
from swarm_async.kernel import evaluate_plans, kernel_problem
from swarm_async.scenario import LimitsConfig, WeightsConfig
from swarm_async.sqp import solve_fhocp_sqp, symbolic_constraints, symbolic_cost
from tests.core.test_kernel import random_problem


def test_the_symbolic_cost_is_the_kernels_on_random_problems() -> None:
    rng = np.random.default_rng(22)
    for _ in range(8):
        problem = kernel_problem(random_problem(rng))
        plans = rng.uniform(-1, 1, (4, problem.reference_headings.shape[0], 2)) * [2.0, 0.25]
        _, costs, _ = evaluate_plans(problem, plans)
        for plan, cost in zip(plans, costs):
            assert symbolic_cost(problem, plan) == pytest.approx(cost, rel=1e-9, abs=1e-6)


def _obstacle_ahead() -> LocalProblem:
    """Flying east at 25 m/s with an obstacle 100 m ahead: straight on enters its keep-out."""
    horizon = 10
    return LocalProblem(
        state=np.array([0.0, 0.0, 25.0, 0.0]), ts=0.5, limits=LimitsConfig(),
        weights=WeightsConfig(), v_cruise=25.0, separation=60.0,
        neighbour_positions=np.zeros((0, horizon, 2)), desired_distances=np.zeros(0),
        desired_bearings=np.zeros(0), reference_headings=np.zeros(horizon),
        tracking_points=None, obstacle_centers=np.array([[100.0, 0.0]]),
        obstacle_radii=np.array([20.0]), obstacle_keepout_radii=np.array([30.0]),
        keepout_positions=np.zeros((0, horizon, 2)), keepout_radii=np.zeros(0),
        terminal_loiter=False,
    )


def test_it_keeps_the_hard_constraints_the_warm_start_breaks() -> None:
    problem = kernel_problem(_obstacle_ahead())
    straight = np.zeros((10, 2))
    assert evaluate_plans(problem, straight[None])[2][0] > 0.0
    result = solve_fhocp_sqp(problem, straight)
    assert result.feasible and result.violation == 0.0
    assert np.all(np.abs(result.best) <= [2.0, 0.25])
    assert evaluate_plans(problem, result.best[None])[2][0] == 0.0


def test_it_keeps_the_tightened_keepouts() -> None:
    """A UAV holding station 80 m north of the straight line, kept 65 m away with the floor
    tightened by 4 m/s (67 m at the first step, 2 m more each step): flying straight breaks
    only the tightened floor; IPOPT's plan keeps it, as the kernel judges it."""
    horizon = 10
    floors = 65.0 + 4.0 * 0.5 * np.arange(1, horizon + 1)
    problem = kernel_problem(replace(
        _obstacle_ahead(), obstacle_centers=np.zeros((0, 2)), obstacle_radii=np.zeros(0),
        obstacle_keepout_radii=np.zeros(0),
        keepout_positions=np.tile([[120.0, 80.0]], (horizon, 1))[None],
        keepout_radii=np.array([65.0]), keepout_step_floors=floors))
    straight = np.zeros((horizon, 2))
    untightened = problem._replace(keepout_step_floors=np.zeros(horizon))
    assert evaluate_plans(problem, straight[None])[2][0] > 0.0
    assert evaluate_plans(untightened, straight[None])[2][0] == 0.0
    assert symbolic_constraints(problem, straight).min() < 0.0  # IPOPT sees the floors
    assert symbolic_constraints(untightened, straight).min() >= 0.0
    result = solve_fhocp_sqp(problem, straight)
    assert result.feasible
    assert evaluate_plans(problem, result.best[None])[2][0] == 0.0


def test_it_is_deterministic() -> None:
    problem = kernel_problem(_obstacle_ahead())
    one, two = solve_fhocp_sqp(problem), solve_fhocp_sqp(problem)
    assert np.array_equal(one.best, two.best)


def test_example1_settles_with_the_sqp_solver() -> None:
    import swarm_async as s

    scenario = (s.load("scenarios/paper_example1.toml").with_duration(25.0)
                .with_patch({"mpc": {"solver": "sqp"}}))
    run = s.simulate(scenario)
    assert run.summary.complete
    assert run.summary.settle_s is not None and run.summary.settle_s < 20.0
    assert run.summary.min_separation_m is not None and run.summary.min_separation_m > 60.0
