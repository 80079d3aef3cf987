"""Tests for swarm_async.model: Euler rollout, RK4 integration, extrapolation."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_async.model import (
    euler_step,
    extrapolate,
    integrate_exact,
    rollout,
    wrap_angle,
)

TS = 0.5


def _loop_rollout(state: np.ndarray, controls: np.ndarray, ts: float) -> np.ndarray:
    """The reference: one euler_step per horizon step, particle by particle."""
    out = np.zeros(controls.shape[:-1] + (4,))
    for p in range(controls.shape[0]):
        x = state[p] if state.ndim == 2 else state
        for k in range(controls.shape[1]):
            x = euler_step(x, controls[p, k], ts)
            out[p, k] = x
    return out


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def test_rollout_over_particles_and_horizon_equals_step_by_step_euler_loop(rng):
    state = np.array([10.0, -5.0, 24.0, 0.3])
    controls = np.stack(
        [rng.uniform(-2.0, 2.0, (40, 10)), rng.uniform(-0.25, 0.25, (40, 10))], axis=-1
    )
    got = rollout(state, controls, TS)
    assert got.shape == (40, 10, 4)
    np.testing.assert_allclose(got, _loop_rollout(state, controls, TS), rtol=0, atol=1e-9)


def test_rollout_with_one_initial_state_per_particle_equals_loop(rng):
    states = np.column_stack(
        [rng.normal(0, 100, 7), rng.normal(0, 100, 7), rng.uniform(15, 35, 7), rng.uniform(-3, 3, 7)]
    )
    controls = rng.uniform(-0.5, 0.5, (7, 6, 2))
    np.testing.assert_allclose(
        rollout(states, controls, TS), _loop_rollout(states, controls, TS), atol=1e-9
    )


def test_rollout_of_a_single_plan_without_batch_axis(rng):
    state = np.array([0.0, 0.0, 20.0, -1.0])
    controls = rng.uniform(-0.2, 0.2, (5, 2))
    got = rollout(state, controls, TS)
    assert got.shape == (5, 4)
    np.testing.assert_allclose(got, _loop_rollout(state, controls[None], TS)[0], atol=1e-9)


def test_rollout_first_step_uses_the_initial_speed_and_heading():
    state = np.array([1.0, 2.0, 20.0, np.pi / 2])
    controls = np.array([[[2.0, 0.2], [0.0, 0.0]]])
    first = rollout(state, controls, TS)[0, 0]
    # position moves with v0 along theta0; v and theta take the control
    np.testing.assert_allclose(first, [1.0, 2.0 + 10.0, 21.0, np.pi / 2 + 0.1], atol=1e-12)


def test_zero_control_rollout_is_a_straight_line_at_constant_speed():
    state = np.array([0.0, 0.0, 25.0, np.deg2rad(30.0)])
    got = rollout(state, np.zeros((10, 2)), TS)
    k = np.arange(1, 11)
    np.testing.assert_allclose(got[:, 0], 12.5 * k * np.cos(np.deg2rad(30.0)))
    np.testing.assert_allclose(got[:, 1], 12.5 * k * np.sin(np.deg2rad(30.0)))
    np.testing.assert_allclose(got[:, 2], 25.0)


def test_euler_step_broadcasts_over_leading_axes():
    states = np.array([[0.0, 0.0, 10.0, 0.0], [0.0, 0.0, 20.0, np.pi / 2]])
    got = euler_step(states, np.array([1.0, 0.1]), 1.0)
    np.testing.assert_allclose(got, [[10.0, 0.0, 11.0, 0.1], [0.0, 20.0, 21.0, np.pi / 2 + 0.1]], atol=1e-12)


@pytest.mark.parametrize("control", [[1.5, 0.2], [-2.0, -0.25], [0.0, 0.1]])
def test_euler_with_finer_steps_converges_to_rk4(control):
    """Euler over ts split into n steps approaches the RK4 solution, at first order."""
    state = np.array([0.0, 0.0, 25.0, 0.4])
    exact = integrate_exact(state, control, TS, substeps=64)
    errors = []
    for n in (1, 4, 16, 64, 256):
        x = state.copy()
        for _ in range(n):
            x = euler_step(x, control, TS / n)
        errors.append(np.linalg.norm(x[:2] - exact[:2]))
    assert all(b < a for a, b in zip(errors, errors[1:]))
    # first order: 256x the steps, about 1/256 of the error
    assert errors[-1] < errors[0] / 100.0
    assert errors[-1] < 5e-3


def test_rk4_converges_as_substeps_grow():
    state = np.array([3.0, -4.0, 18.0, -0.7])
    control = np.array([2.0, 0.25])
    reference = integrate_exact(state, control, 2.0, substeps=512)
    errors = [np.linalg.norm(integrate_exact(state, control, 2.0, s) - reference) for s in (1, 2, 4, 8)]
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 1e-6


def test_rk4_matches_the_closed_form_of_a_constant_turn():
    """Constant speed and turn rate: a circle of radius v / omega."""
    v, omega, t = 25.0, 0.2, 0.5
    got = integrate_exact([0.0, 0.0, v, 0.0], [0.0, omega], t, substeps=8)
    expected = [v / omega * np.sin(omega * t), v / omega * (1 - np.cos(omega * t)), v, omega * t]
    np.testing.assert_allclose(got, expected, atol=1e-8)


def test_euler_and_rk4_differ_by_a_small_model_error_over_one_sample():
    state = np.array([0.0, 0.0, 25.0, 0.0])
    control = np.array([0.0, 0.25])
    gap = np.linalg.norm(euler_step(state, control, TS)[:2] - integrate_exact(state, control, TS)[:2])
    assert 0.1 < gap < 1.0  # the prediction carries a model error, but a small one


def test_extrapolate_continues_at_constant_speed_and_heading():
    last = np.array([100.0, 50.0, 20.0, np.pi / 4])
    got = extrapolate(last, [1, 2, 5], TS)
    assert got.shape == (3, 4)
    step = 10.0 * np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])
    np.testing.assert_allclose(got[:, :2], last[:2] + np.outer([1, 2, 5], step))
    np.testing.assert_allclose(got[:, 2:], np.repeat(last[None, 2:], 3, axis=0))


def test_extrapolate_equals_a_zero_control_rollout():
    last = np.array([-30.0, 8.0, 31.0, 2.9])
    np.testing.assert_allclose(
        extrapolate(last, np.arange(1, 7), TS), rollout(last, np.zeros((6, 2)), TS), atol=1e-9
    )


def test_extrapolate_zero_steps_is_the_state_itself():
    last = np.array([1.0, 2.0, 3.0, 0.5])
    np.testing.assert_allclose(extrapolate(last, [0], TS), last[None])


@pytest.mark.parametrize(
    "angle, wrapped",
    [(0.0, 0.0), (np.pi, np.pi), (-np.pi, np.pi), (3 * np.pi / 2, -np.pi / 2), (-7.0, -7.0 + 2 * np.pi)],
)
def test_wrap_angle_to_half_open_interval(angle, wrapped):
    assert float(wrap_angle(angle)) == pytest.approx(wrapped)
