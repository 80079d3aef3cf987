"""Formation metrics over a whole run: distance and shape errors, settle time, clearances.

Inputs are plain arrays (times in s, positions in m, reference heading psi in rad), so the
world, the reference loop and the report compute the same numbers the same way.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from numpy.typing import NDArray

from swarm_async.scenario import EdgeConfig
from swarm_async.summary import FormationSummary

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FormationMetrics:
    distance_errors: Array  # (T, E) | |p_b - p_a| - d |, m
    shape_errors: Array  # (T, E) |(p_b - p_a) - d [cos(psi + phi), sin(psi + phi)]|, m
    settle_time_s: float | None
    max_distance_error_after_settle_m: float | None
    max_shape_error_after_settle_m: float | None
    rms_distance_error_m: float
    min_separation_m: float
    # steady state: from settle_time_s + hold on, past the settling transient (whose first
    # instant sits just under the threshold and so bounds the *_after_settle maxima)
    steady_from_s: float | None = None
    max_distance_error_steady_m: float | None = None
    rms_distance_error_steady_m: float | None = None
    max_shape_error_steady_m: float | None = None
    max_shape_error_final_m: float | None = None  # over the last ``hold`` s of the run
    # over the last ``hold`` s of the run: is the formation's shape held at the end (edge
    # lengths, so a formation turned on an arc still counts), whenever it first settled
    max_distance_error_final_m: float | None = None

    def as_summary(self) -> FormationSummary:
        """The figures ``summary.json`` keeps (its ``formation`` object)."""
        return FormationSummary.model_validate(
            {key: getattr(self, key) for key in FormationSummary.model_fields}
        )


def settle_time(times: Array, worst_error: Array, threshold: float, hold: float) -> float | None:
    """First time the error falls below ``threshold`` and stays there for ``hold`` s.

    The error must stay below for the rest of the run too if the run is shorter than
    the hold window after that time; None if never.
    """
    below = worst_error < threshold
    n = len(times)
    # index of the first sample from which everything up to t + hold is below
    last_bad = -1
    for k in range(n):
        if not below[k]:
            last_bad = k
            continue
        start = last_bad + 1
        if times[k] - times[start] >= hold:
            return float(times[start])
    return None


def min_pair_separation(positions: Mapping[int, Array]) -> float:
    """The least distance (m) between any two UAVs at any tick, from their per-tick
    positions (T, 2) (inf for fewer than two): each UAV against every later one at once."""
    ids = sorted(positions)
    if len(ids) < 2:
        return float("inf")
    lengths = {positions[i].shape for i in ids}
    if len(lengths) != 1:  # tracks of different lengths: pair by pair, as numpy pairs them
        return float(min(np.hypot(*(positions[a] - positions[b]).T).min()
                         for a, b in combinations(ids, 2)))
    stacked = np.stack([positions[i] for i in ids])  # (N, T, 2)
    least = math.inf
    for k in range(len(ids) - 1):
        # hypot of (a - b) for b after a: the numbers of each pair's np.hypot, in a block
        rel = stacked[k] - stacked[k + 1:]
        least = min(least, float(np.hypot(rel[..., 0], rel[..., 1]).min()))
    return least


def formation_metrics(
    times: Array,
    positions: Mapping[int, Array],
    reference_heading: Array,
    edges: Sequence[EdgeConfig],
    threshold: float = 20.0,
    hold: float = 10.0,
) -> FormationMetrics:
    """Metrics of a run from its per-tick positions (T, 2) per UAV and psi (T,)."""
    dist_err = []
    shape_err = []
    for e in edges:
        rel = positions[e.b] - positions[e.a]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        dist_err.append(np.abs(dist - e.distance_m))
        ang = reference_heading + e.angle_rad
        desired = e.distance_m * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        shape_err.append(np.hypot(*(rel - desired).T))
    distance_errors = np.stack(dist_err, axis=1)
    shape_errors = np.stack(shape_err, axis=1)
    worst = distance_errors.max(axis=1)
    t_settle = settle_time(times, worst, threshold, hold)
    max_d = max_s = steady_from = steady_max_d = steady_rms_d = steady_max_s = None
    if t_settle is not None:
        after = times >= t_settle
        max_d = float(distance_errors[after].max())
        max_s = float(shape_errors[after].max())
        steady = times >= t_settle + hold - 1e-9
        if steady.any():
            steady_from = t_settle + hold
            steady_max_d = float(distance_errors[steady].max())
            steady_rms_d = float(np.sqrt(np.mean(distance_errors[steady] ** 2)))
            steady_max_s = float(shape_errors[steady].max())
    final = times >= times[-1] - hold + 1e-9 if len(times) else np.zeros(0, dtype=bool)
    final_max_s = float(shape_errors[final].max()) if final.any() else None
    final_max_d = float(distance_errors[final].max()) if final.any() else None
    min_sep = min_pair_separation(positions)
    return FormationMetrics(
        distance_errors=distance_errors,
        shape_errors=shape_errors,
        settle_time_s=t_settle,
        max_distance_error_after_settle_m=max_d,
        max_shape_error_after_settle_m=max_s,
        rms_distance_error_m=float(np.sqrt(np.mean(distance_errors**2))),
        min_separation_m=min_sep,
        steady_from_s=steady_from,
        max_distance_error_steady_m=steady_max_d,
        rms_distance_error_steady_m=steady_rms_d,
        max_shape_error_steady_m=steady_max_s,
        max_shape_error_final_m=final_max_s,
        max_distance_error_final_m=final_max_d,
    )


def resettle_after_obstacles(
    times: Array,
    positions: Mapping[int, Array],
    shape_errors: Array,
    centers: Array,
    reach_m: Array,
    threshold: float,
    hold: float,
) -> list[float | None]:
    """Per obstacle: seconds from the formation's passing to its re-settling (None: never).

    The formation has passed obstacle o at the last tick at which any UAV is within
    ``reach_m[o]`` of its centre (R + dR + the longest edge: farther out it cannot bend the
    formation); it has re-settled when the worst shape error then stays below ``threshold``
    for ``hold`` s (or to the end of the run, if shorter). An obstacle never approached
    counts as passed at t = 0.
    """
    worst = shape_errors.max(axis=1) if shape_errors.size else np.zeros(len(times))
    out: list[float | None] = []
    for center, reach in zip(centers, reach_m):
        near = np.zeros(len(times), dtype=bool)
        for pos in positions.values():
            near |= np.hypot(pos[:, 0] - center[0], pos[:, 1] - center[1]) <= reach
        start = int(np.nonzero(near)[0][-1]) + 1 if near.any() else 0
        if start >= len(times):
            out.append(None)
            continue
        settled = settle_time(times[start:], worst[start:], threshold, hold)
        if settled is None and np.all(worst[start:] < threshold):
            settled = float(times[start])  # below all the way to a short run's end
        out.append(None if settled is None else settled - float(times[start]))
    return out


def obstacle_clearance(
    positions: Mapping[int, Array], centers: Array, radii: Array
) -> float | None:
    """Smallest |p - O| - radius over all UAVs, ticks and obstacles; None without obstacles."""
    if len(centers) == 0:
        return None
    best = np.inf
    for pos in positions.values():
        d = np.hypot(pos[:, None, 0] - centers[None, :, 0], pos[:, None, 1] - centers[None, :, 1])
        best = min(best, float((d - radii[None, :]).min()))
    return best
