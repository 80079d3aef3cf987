"""The controller's per-tick arithmetic in compiled code: neighbour predictions aligned to a
tick window (extrapolated past their end) for all neighbours at once, and the Euler rollout.

Each function repeats the numpy form's operations in the same order
(:meth:`swarm_async.controller.NeighbourPrediction.states_at`,
:func:`swarm_async.model.extrapolate`, :func:`swarm_async.model.rollout`), so the numbers
are the same bit for bit (tests/core/test_tick_math.py). They hold the GIL: each takes
microseconds, less than handing the GIL to another thread and waiting to get it back.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numba import njit
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["aligned_positions", "align_neighbours", "extrapolated_positions",
           "reachable_keepouts_of_table", "rollout_from", "rk4_step"]


class _Prediction(Protocol):
    @property
    def tick(self) -> int: ...

    @property
    def states(self) -> Array: ...


@njit(cache=True)
def aligned_positions(states: Array, first_ticks: NDArray[np.int64], tick: int, count: int,
                      ts: float) -> Array:
    """Positions (J, count, 2) of predictions ``states`` (J, M, 4), prediction j starting at
    tick ``first_ticks[j]``, at ticks ``tick .. tick + count - 1``: the row of that age
    (clipped to the first), past the last row extrapolated at its constant speed and heading."""
    n, rows = states.shape[0], states.shape[1]
    last = rows - 1
    out = np.empty((n, count, 2))
    for j in range(n):
        v, theta = states[j, last, 2], states[j, last, 3]
        cos_t, sin_t = math.cos(theta), math.sin(theta)
        for c in range(count):
            index = tick + c - first_ticks[j]
            if index > last:
                steps = float(index - last)
                out[j, c, 0] = states[j, last, 0] + steps * ts * v * cos_t
                out[j, c, 1] = states[j, last, 1] + steps * ts * v * sin_t
            else:
                row = min(max(index, 0), last)
                out[j, c, 0] = states[j, row, 0]
                out[j, c, 1] = states[j, row, 1]
    return out


def align_neighbours(predictions: Sequence[_Prediction], tick: int, count: int,
                     ts: float) -> Array:
    """:func:`aligned_positions` of neighbour predictions (objects with ``tick`` and
    ``states``), in the given order; (0, count, 2) for none."""
    if not predictions:
        return np.zeros((0, count, 2))
    first = predictions[0].states.shape
    if all(p.states.shape == first for p in predictions):
        # one C-level copy into (J, M, 4) (numpy.stack's values, without its per-array work)
        stacked = np.array([p.states for p in predictions], dtype=np.float64)
        ticks = np.array([p.tick for p in predictions], dtype=np.int64)
        return aligned_positions(stacked, ticks, int(tick), int(count), float(ts))
    return np.concatenate([  # predictions of different lengths: one at a time
        aligned_positions(np.ascontiguousarray(p.states[None], dtype=np.float64),
                          np.array([p.tick], dtype=np.int64), int(tick), int(count), float(ts))
        for p in predictions
    ])


@njit(cache=True)
def rollout_from(state: Array, controls: Array, ts: float, v_min: float = -math.inf,
                 v_max: float = math.inf) -> Array:
    """States x_0 .. x_Np (Np + 1, 4): ``state`` then the Euler rollout of ``controls``
    (Np, 2), as ``numpy.vstack([state, model.rollout(state, controls, ts, (v_min, v_max))])``
    computes it (speeds and headings from cumulative sums of the controls, the speed held in
    [``v_min``, ``v_max``] as the plant holds it, positions from cumulative sums of the
    previous step's velocity). Give ``v_min`` and ``v_max`` on a hot path (``-inf, inf`` for
    no band): a call that omits them takes numba's slow dispatch, some 0.3 ms a call."""
    horizon = controls.shape[0]
    out = np.empty((horizon + 1, 4))
    out[0, :] = state
    v0, theta0 = state[2], state[3]
    sum_a = sum_w = 0.0
    sum_x = sum_y = 0.0
    prev_v, prev_theta = v0, theta0
    base = v0  # the speed is base + ts * sum_a; moved where the speed was clamped
    for k in range(horizon):
        sum_a += controls[k, 0]
        sum_w += controls[k, 1]
        sum_x += prev_v * math.cos(prev_theta)
        sum_y += prev_v * math.sin(prev_theta)
        speed = base + ts * sum_a
        if speed < v_min or speed > v_max:
            speed = v_min if speed < v_min else v_max
            base = speed - ts * sum_a
        heading = theta0 + ts * sum_w
        out[k + 1, 0] = state[0] + ts * sum_x
        out[k + 1, 1] = state[1] + ts * sum_y
        out[k + 1, 2] = speed
        out[k + 1, 3] = heading
        prev_v, prev_theta = speed, heading
    return out


@njit(cache=True)
def extrapolated_positions(states: Array, steps: Array, ts: float) -> Array:
    """Positions (K, S, 2) of states (K, 4) coasted ``steps`` (S,) samples at constant speed
    and heading, as :func:`swarm_async.model.extrapolate` computes them."""
    out = np.empty((states.shape[0], steps.shape[0], 2))
    for j in range(states.shape[0]):
        v, theta = states[j, 2], states[j, 3]
        cos_t, sin_t = math.cos(theta), math.sin(theta)
        for c in range(steps.shape[0]):
            out[j, c, 0] = states[j, 0] + steps[c] * ts * v * cos_t
            out[j, c, 1] = states[j, 1] + steps[c] * ts * v * sin_t
    return out


@njit(cache=True, inline="always")
def _derivative(x: Array, u: Array, out: Array) -> None:
    out[0] = x[2] * np.cos(x[3])
    out[1] = x[2] * np.sin(x[3])
    out[2] = u[0]
    out[3] = u[1]


@njit(cache=True)
def rk4_step(state: Array, control: Array, ts: float, substeps: int) -> Array:
    """:func:`swarm_async.model.integrate_exact`: the continuous dynamics over ``ts`` by RK4
    in ``substeps`` sub-steps, operation for operation."""
    x = state.copy()
    h = ts / substeps
    k1, k2, k3, k4 = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    tmp = np.empty(4)
    for _ in range(substeps):
        _derivative(x, control, k1)
        for i in range(4):
            tmp[i] = x[i] + 0.5 * h * k1[i]
        _derivative(tmp, control, k2)
        for i in range(4):
            tmp[i] = x[i] + 0.5 * h * k2[i]
        _derivative(tmp, control, k3)
        for i in range(4):
            tmp[i] = x[i] + h * k3[i]
        _derivative(tmp, control, k4)
        for i in range(4):
            x[i] = x[i] + (h / 6.0) * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
    return x


@njit(cache=True, inline="always")
def _kept_radius(gap: float, a: int, lower: bool, reach_limits: Array, inflated: Array,
                 yielded: Array, yield_ages: NDArray[np.bool_], floor: float) -> float:
    """The keep-out radius (m) of a prediction at row ``a`` of the per-age tables whose gap
    now is ``gap`` (m), from a lower id if ``lower``; -1.0 when it is beyond the reach limit
    of that age (a kept radius is never below ``floor`` > 0)."""
    if gap > reach_limits[a]:
        return -1.0
    if lower and yield_ages[a]:
        return float(yielded[a])
    return float(max(floor, min(inflated[a], gap)))


@njit(cache=True)
def reachable_keepouts_of_table(states: Array, first_ticks: NDArray[np.int64],
                                ids: NDArray[np.int64], left_out: NDArray[np.int64], uav: int,
                                tick: int, count: int, ts: float, here: Array,
                                reach_limits: Array, inflated: Array, yielded: Array,
                                yield_ages: NDArray[np.bool_],
                                floor: float) -> tuple[Array, Array]:
    """The keep-outs of the other UAVs' predictions in a table ``states`` (K, M, 4) of ids
    ``ids`` (ascending), prediction j starting at tick ``first_ticks[j]``: the rows not
    ``left_out`` (ascending) whose plan still reaches ``tick`` (an age below M), each
    dropped when its gap now to ``here`` (its row of that age, a prediction from a later
    tick at its first) is beyond the reach limit of its age, else kept at a radius: for an
    age where the UAV yields (``yield_ages``) to a lower id than ``uav``, the ``yielded``
    radius of that age, else the ``inflated`` radius of that age limited to the gap now,
    never below ``floor`` (the per-age tables indexed by the age, a later tick's as age 0;
    made by :func:`swarm_async.safety.keepout_radius`). Returns the kept UAVs' positions
    over ticks ``tick + 1 .. tick + count - 1`` (n, count - 1, 2; :func:`aligned_positions`'s
    numbers, aligned for the kept ones alone) and their radii (n,), in table order. The
    table is read in place."""
    last = states.shape[1] - 1
    n_all = states.shape[0]
    kept = np.empty(n_all, np.int64)
    radii = np.empty(n_all)
    n = 0
    skip = 0  # the next left-out id not yet passed
    for j in range(n_all):
        uav_j = ids[j]
        while skip < left_out.shape[0] and left_out[skip] < uav_j:
            skip += 1
        if skip < left_out.shape[0] and left_out[skip] == uav_j:
            continue
        index = tick - first_ticks[j]
        if index > last:  # the plan ended before this tick: it says nothing of now
            continue
        a = max(index, 0)  # its row now (a prediction from a later tick: its first)
        dx, dy = states[j, a, 0] - here[0], states[j, a, 1] - here[1]
        beyond = reach_limits[a] * (1.0 + 1e-9)  # hypot >= max(|dx|, |dy|) within an ulp
        if abs(dx) > beyond or abs(dy) > beyond:
            continue  # beyond reach on one axis: the test below would drop it too
        gap = np.hypot(dx, dy)
        radius = _kept_radius(gap, a, uav_j < uav, reach_limits, inflated, yielded, yield_ages,
                              floor)
        if radius < 0.0:
            continue
        radii[n] = radius
        kept[n] = j
        n += 1
    positions = np.empty((n, count - 1, 2))
    for m in range(n):
        j = kept[m]
        v, theta = states[j, last, 2], states[j, last, 3]
        cos_t, sin_t = math.cos(theta), math.sin(theta)
        for c in range(1, count):
            index = tick + c - first_ticks[j]
            if index > last:
                steps = float(index - last)
                positions[m, c - 1, 0] = states[j, last, 0] + steps * ts * v * cos_t
                positions[m, c - 1, 1] = states[j, last, 1] + steps * ts * v * sin_t
            else:
                row = min(max(index, 0), last)
                positions[m, c - 1, 0] = states[j, row, 0]
                positions[m, c - 1, 1] = states[j, row, 1]
    return positions, radii[:n].copy()
