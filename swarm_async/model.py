"""Planar point-mass UAV model: state x = [px, py, v, theta], control u = [a, omega].

Units: m, m/s, rad, m/s^2, rad/s. The MPC predicts with forward Euler at the sample time
``ts``; the world integrates the same continuous dynamics more accurately (see
:func:`integrate_exact`), so the prediction carries a small model error like a real plant.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

STATE_DIM = 4
PX, PY, V, THETA = range(4)
ACCEL, TURN_RATE = range(2)


def euler_step(state: ArrayLike, control: ArrayLike, ts: float) -> NDArray[np.float64]:
    """One forward-Euler step of length ``ts`` (s). Broadcasts over leading axes."""
    x = np.asarray(state, dtype=float)
    u = np.asarray(control, dtype=float)
    nxt = np.empty(np.broadcast_shapes(x.shape, u.shape[:-1] + (STATE_DIM,)))
    v, theta = x[..., V], x[..., THETA]
    nxt[..., PX] = x[..., PX] + ts * v * np.cos(theta)
    nxt[..., PY] = x[..., PY] + ts * v * np.sin(theta)
    nxt[..., V] = v + ts * u[..., ACCEL]
    nxt[..., THETA] = theta + ts * u[..., TURN_RATE]
    return nxt


def rollout(
    state: ArrayLike, controls: ArrayLike, ts: float,
    speed_band: tuple[float, float] | None = None,
) -> NDArray[np.float64]:
    """Euler rollout of control sequences, vectorised over particles and horizon.

    ``state`` has shape (4,) (or (..., 4) broadcastable to the controls' batch), ``controls``
    shape (..., Np, 2). Returns the predicted states x_1..x_Np, shape (..., Np, 4). No loop
    over time: v and theta are cumulative sums of the controls, positions cumulative sums
    of the velocities at the previous step. ``speed_band`` (v_min, v_max), m/s: the speed is
    held in it after every step, as the world's plant saturates it (hard mode); the speed
    is then the cumulative sum restarted at the bound wherever it was clamped.
    """
    x0 = np.asarray(state, dtype=float)
    u = np.asarray(controls, dtype=float)
    batch = u.shape[:-2]
    v0 = x0[..., V][..., None]
    theta0 = x0[..., THETA][..., None]
    if speed_band is None:
        speeds = v0 + ts * np.cumsum(u[..., ACCEL], axis=-1)
    else:
        speeds = saturated_speeds(v0, np.cumsum(u[..., ACCEL], axis=-1), ts, *speed_band)
    headings = theta0 + ts * np.cumsum(u[..., TURN_RATE], axis=-1)
    # velocity used over step k is the one at the start of the step (k-1)
    prev_speeds = np.concatenate([np.broadcast_to(v0, batch + (1,)), speeds[..., :-1]], axis=-1)
    prev_headings = np.concatenate(
        [np.broadcast_to(theta0, batch + (1,)), headings[..., :-1]], axis=-1
    )
    px = x0[..., PX][..., None] + ts * np.cumsum(prev_speeds * np.cos(prev_headings), axis=-1)
    py = x0[..., PY][..., None] + ts * np.cumsum(prev_speeds * np.sin(prev_headings), axis=-1)
    return np.stack([px, py, speeds, headings], axis=-1)


def saturated_speeds(
    v0: NDArray[np.float64], sum_a: NDArray[np.float64], ts: float, v_min: float, v_max: float
) -> NDArray[np.float64]:
    """Speeds (..., Np), m/s, from ``v0`` (..., 1) and the cumulative accelerations
    ``sum_a`` (..., Np), held in [v_min, v_max] after every step: ``base + ts * sum_a`` with
    ``base`` = v0, moved wherever the speed is clamped so that it restarts at the bound
    (the unclamped speeds bit for bit where no clamp happened)."""
    base = np.broadcast_to(v0, sum_a.shape[:-1] + (1,))[..., 0].copy()
    speeds = np.empty(sum_a.shape)
    for k in range(sum_a.shape[-1]):
        speed = base + ts * sum_a[..., k]
        low, high = speed < v_min, speed > v_max
        speed = np.where(low, v_min, np.where(high, v_max, speed))
        base = np.where(low | high, speed - ts * sum_a[..., k], base)
        speeds[..., k] = speed
    return speeds


def _derivative(x: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([x[V] * np.cos(x[THETA]), x[V] * np.sin(x[THETA]), u[ACCEL], u[TURN_RATE]])


def integrate_exact(
    state: ArrayLike, control: ArrayLike, ts: float, substeps: int = 4
) -> NDArray[np.float64]:
    """Integrate the continuous dynamics over ``ts`` with RK4 (``substeps`` sub-steps)."""
    x = np.asarray(state, dtype=float).copy()
    u = np.asarray(control, dtype=float)
    h = ts / substeps
    for _ in range(substeps):
        k1 = _derivative(x, u)
        k2 = _derivative(x + 0.5 * h * k1, u)
        k3 = _derivative(x + 0.5 * h * k2, u)
        k4 = _derivative(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def extrapolate(last_state: ArrayLike, steps: ArrayLike, ts: float) -> NDArray[np.float64]:
    """Constant speed and heading extrapolation ``steps`` samples past ``last_state``.

    Returns shape (len(steps), 4). Used past the end of a neighbour's prediction.
    """
    x = np.asarray(last_state, dtype=float)
    n = np.asarray(steps, dtype=float)[:, None]
    out = np.repeat(x[None, :], n.shape[0], axis=0)
    out[:, PX] += n[:, 0] * ts * x[V] * np.cos(x[THETA])
    out[:, PY] += n[:, 0] * ts * x[V] * np.sin(x[THETA])
    return out


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap to (-pi, pi]."""
    a = np.asarray(angle, dtype=float)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)
