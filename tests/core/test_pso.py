"""Tests for swarm_async.pso: the constrained, vectorised particle swarm optimiser."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_async.pso import PsoProblem, solve_pso
from swarm_async.scenario import PsoConfig

SEEDS = [0, 1, 2, 3, 4]


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x**2, axis=(-2, -1))


class Recorder:
    """Wraps an objective and keeps every batch of points it was asked to evaluate."""

    def __init__(self, objective):
        self.objective = objective
        self.batches: list[np.ndarray] = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        self.batches.append(np.array(x, copy=True))
        return self.objective(x)

    @property
    def points(self) -> np.ndarray:
        return np.concatenate(self.batches)


def box(shape, low, high):
    return np.full(shape, float(low)), np.full(shape, float(high))


@pytest.mark.parametrize("seed", SEEDS)
def test_finds_the_minimum_of_a_sphere_in_a_box(seed):
    lower, upper = box((3, 2), -5, 5)
    result = PsoProblem(sphere, lower, upper).solve(
        PsoConfig(particles=40, iterations=100), np.random.default_rng(seed)
    )
    assert result.best.shape == (3, 2)
    assert np.max(np.abs(result.best)) < 5e-3
    assert result.cost < 1e-4
    assert result.cost == pytest.approx(float(sphere(result.best[None])[0]))


@pytest.mark.parametrize("seed", SEEDS)
def test_finds_the_minimum_of_a_shifted_rosenbrock_valley(seed):
    centre = np.array([1.5, -2.0])

    def rosenbrock(x):
        y = x - centre + 1.0  # minimum 0 at x = centre
        return 100.0 * (y[..., 1] - y[..., 0] ** 2) ** 2 + (1.0 - y[..., 0]) ** 2

    lower, upper = box((2,), -5, 5)
    result = PsoProblem(rosenbrock, lower, upper).solve(
        PsoConfig(particles=40, iterations=300), np.random.default_rng(seed)
    )
    np.testing.assert_allclose(result.best, centre, atol=1e-2)
    assert result.cost < 1e-4


@pytest.mark.parametrize("seed", SEEDS)
def test_finds_a_shifted_quadratic_minimum_in_the_control_box(seed):
    """Box of the controls (a in [-2, 2], omega in [-0.25, 0.25]), cost scaled to the box."""
    centre = np.array([[0.7, -0.1], [-1.2, 0.05], [1.5, 0.2]])
    half = np.array([2.0, 0.25])

    def quadratic(x):
        return np.sum(((x - centre) / half) ** 2, axis=(-2, -1))

    lower = np.broadcast_to(-half, (3, 2)).copy()
    upper = -lower
    result = PsoProblem(quadratic, lower, upper).solve(
        PsoConfig(particles=40, iterations=100), np.random.default_rng(seed)
    )
    np.testing.assert_allclose((result.best - centre) / half, 0.0, atol=1e-2)


def test_swarm_does_not_stagnate_on_a_bound_when_the_optimum_is_inside():
    """With the shipped 40 x 40 setting, over 20 seeds: a clamped particle must not keep
    pressing outward (before the fix 8 of 20 seeds ended pinned on a bound)."""
    centre = np.array([[0.7, -0.1], [-1.2, 0.05], [1.5, 0.2]])
    half = np.array([2.0, 0.25])

    def quadratic(x):
        return np.sum(((x - centre) / half) ** 2, axis=(-2, -1))

    lower = np.broadcast_to(-half, (3, 2)).copy()
    upper = -lower
    worst = 0.0
    for seed in range(20):
        result = PsoProblem(quadratic, lower, upper).solve(
            PsoConfig(particles=40, iterations=40), np.random.default_rng(seed)
        )
        worst = max(worst, float(np.max(np.abs((result.best - centre) / half))))
    assert worst < 0.05


@pytest.mark.parametrize("seed", SEEDS)
def test_a_minimum_outside_the_box_ends_on_the_bound(seed):
    lower, upper = box((4,), -1, 1)
    target = np.array([3.0, -3.0, 0.5, 0.0])

    def far(x):
        return np.sum((x - target) ** 2, axis=-1)

    result = PsoProblem(far, lower, upper).solve(
        PsoConfig(particles=30, iterations=60), np.random.default_rng(seed)
    )
    np.testing.assert_allclose(result.best, [1.0, -1.0, 0.5, 0.0], atol=1e-3)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("warm", [False, True])
def test_every_evaluated_point_lies_inside_the_box(seed, warm):
    lower = np.broadcast_to([-2.0, -0.25], (10, 2)).copy()
    upper = np.broadcast_to([1.0, 0.5], (10, 2)).copy()
    # the optimum is far outside, so the swarm presses against the bounds
    recorder = Recorder(lambda x: np.sum((x - 10.0) ** 2, axis=(-2, -1)))
    guess = np.full((10, 2), 50.0) if warm else None  # a warm start outside the box too
    PsoProblem(recorder, lower, upper).solve(
        PsoConfig(particles=40, iterations=40), np.random.default_rng(seed), guess
    )
    points = recorder.points
    assert points.shape == (40 * 41, 10, 2)
    assert np.all(points >= lower) and np.all(points <= upper)


def test_the_whole_swarm_is_evaluated_in_one_call_per_iteration():
    lower, upper = box((10, 2), -1, 1)
    recorder = Recorder(sphere)
    cfg = PsoConfig(particles=40, iterations=40)
    result = PsoProblem(recorder, lower, upper).solve(cfg, np.random.default_rng(0))
    assert len(recorder.batches) == cfg.iterations + 1
    assert all(b.shape == (40, 10, 2) for b in recorder.batches)
    assert result.evaluations == sum(len(b) for b in recorder.batches)


@pytest.mark.parametrize("particles, iterations", [(40, 40), (7, 3), (2, 1)])
def test_result_counts_iterations_and_evaluations(particles, iterations):
    lower, upper = box((5, 2), -1, 1)
    cfg = PsoConfig(particles=particles, iterations=iterations)
    result = solve_pso(PsoProblem(sphere, lower, upper), cfg, np.random.default_rng(3))
    assert result.iterations == iterations
    assert result.evaluations == particles * (iterations + 1)
    assert result.history.shape == (iterations + 1,)
    assert result.history[-1] == result.cost


def test_history_of_the_best_cost_never_increases():
    lower, upper = box((10, 2), -3, 3)
    result = PsoProblem(sphere, lower, upper).solve(
        PsoConfig(particles=20, iterations=50), np.random.default_rng(11)
    )
    assert np.all(np.diff(result.history) <= 0)


@pytest.mark.parametrize("warm", [None, np.full((10, 2), 0.3)])
def test_same_seed_gives_identical_results(warm):
    lower, upper = box((10, 2), -1, 1)
    cfg = PsoConfig(particles=40, iterations=40)
    problem = PsoProblem(lambda x: np.sum((x - 0.2) ** 4, axis=(-2, -1)), lower, upper)
    a = problem.solve(cfg, np.random.default_rng(42), warm)
    b = problem.solve(cfg, np.random.default_rng(42), warm)
    np.testing.assert_array_equal(a.best, b.best)
    np.testing.assert_array_equal(a.history, b.history)
    assert a.cost == b.cost


def test_different_seeds_explore_differently():
    lower, upper = box((10, 2), -1, 1)
    cfg = PsoConfig(particles=40, iterations=10)
    problem = PsoProblem(sphere, lower, upper)
    a = problem.solve(cfg, np.random.default_rng(1))
    b = problem.solve(cfg, np.random.default_rng(2))
    assert not np.array_equal(a.best, b.best)


@pytest.mark.parametrize("seed", SEEDS)
def test_warm_start_at_the_optimum_is_never_worsened(seed):
    centre = np.linspace(-0.9, 0.9, 20).reshape(10, 2)

    def bumpy(x):  # many local minima, global minimum 0 at centre
        d = x - centre
        return np.sum(d**2 + 0.5 * (1.0 - np.cos(8.0 * d)), axis=(-2, -1))

    lower, upper = box((10, 2), -1, 1)
    recorder = Recorder(bumpy)
    result = PsoProblem(recorder, lower, upper).solve(
        PsoConfig(particles=40, iterations=40), np.random.default_rng(seed), centre
    )
    # the guess itself is one of the initial particles
    np.testing.assert_array_equal(recorder.batches[0][0], centre)
    assert result.cost <= float(bumpy(centre[None])[0])
    assert result.cost == pytest.approx(0.0, abs=1e-12)


def test_warm_start_is_no_worse_than_the_warm_start_cost_on_a_hard_problem():
    rng = np.random.default_rng(5)
    guess = rng.uniform(-1, 1, (10, 2))

    def objective(x):
        return np.sum(np.abs(x - guess) + 0.1 * np.sin(20 * x), axis=(-2, -1))

    lower, upper = box((10, 2), -1, 1)
    result = PsoProblem(objective, lower, upper).solve(
        PsoConfig(particles=10, iterations=2), np.random.default_rng(0), guess
    )
    assert result.cost <= float(objective(guess[None])[0])


def test_warm_start_seeds_a_fraction_of_the_particles_around_the_guess():
    lower, upper = box((10, 2), -1, 1)
    guess = np.full((10, 2), 0.5)
    recorder = Recorder(sphere)
    cfg = PsoConfig(particles=40, iterations=1, warm_start_fraction=0.25, warm_start_spread=0.01)
    PsoProblem(recorder, lower, upper).solve(cfg, np.random.default_rng(0), guess)
    first = recorder.batches[0]
    near = np.max(np.abs(first - guess), axis=(-2, -1)) < 0.2
    assert near[:10].all()
    assert near.sum() == 10  # the uniform rest is spread over the box


def test_bounds_must_match_and_be_ordered():
    with pytest.raises(ValueError):
        PsoProblem(sphere, np.zeros((2, 2)), np.ones((3, 2)))
    with pytest.raises(ValueError):
        PsoProblem(sphere, np.ones(2), np.zeros(2))
