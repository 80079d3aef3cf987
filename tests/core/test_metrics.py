"""Formation metrics on synthetic trajectories whose errors are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_async.metrics import (
    min_pair_separation,
    formation_metrics,
    obstacle_clearance,
    settle_time,
)
from swarm_async.scenario import EdgeConfig

TS = 0.5
EDGE = EdgeConfig(a=1, b=2, distance_m=100.0, angle_deg=135.0)


def pair(distance_error: np.ndarray, psi: float = 0.0, mirrored: bool = False):
    """UAV 1 at the origin, UAV 2 at the desired bearing (or its mirror image) at
    100 m + ``distance_error``; returns (times, positions, psi)."""
    n = len(distance_error)
    angle = psi + (-1 if mirrored else 1) * EDGE.angle_rad
    r = 100.0 + distance_error
    p2 = np.stack([r * math.cos(angle), r * math.sin(angle)], axis=-1)
    return TS * np.arange(n), {1: np.zeros((n, 2)), 2: p2}, np.full(n, psi)


def test_settle_time_is_the_start_of_the_first_long_enough_stretch_below_threshold():
    times = TS * np.arange(100)
    error = np.full(100, 30.0)
    error[10:20] = 5.0  # 5 s below: too short for a 10 s hold
    error[30:] = 5.0  # from 15 s on, for good
    assert settle_time(times, error, 20.0, 10.0) == pytest.approx(15.0)
    assert settle_time(times, np.full(100, 30.0), 20.0, 10.0) is None


def test_errors_after_settle_and_in_steady_state():
    # 40 m falling linearly to 0 over the first 20 s, then a constant 3 m
    error = np.concatenate([np.linspace(40.0, 0.0, 41), np.full(160, 3.0)])
    m = formation_metrics(*pair(error), [EDGE], threshold=20.0, hold=10.0)
    # crosses below 20 m between samples 20 (exactly 20 m, not below) and 21
    assert m.settle_time_s == pytest.approx(21 * TS)
    assert m.max_distance_error_after_settle_m == pytest.approx(error[21])
    assert m.steady_from_s == pytest.approx(21 * TS + 10.0)
    assert m.max_distance_error_steady_m == pytest.approx(3.0)
    assert m.rms_distance_error_steady_m == pytest.approx(3.0)
    # right bearing: the shape error equals the distance error
    assert m.max_shape_error_steady_m == pytest.approx(3.0)
    summary = m.as_summary()  # summary.json's "formation": the same figures
    assert summary.settle_time_s == m.settle_time_s
    assert summary.max_distance_error_steady_m == m.max_distance_error_steady_m


def test_a_mirrored_formation_has_no_distance_error_but_a_large_shape_error():
    m = formation_metrics(*pair(np.zeros(100), psi=0.3, mirrored=True), [EDGE])
    assert m.max_distance_error_after_settle_m == pytest.approx(0.0)
    # the mirror of a 135 deg bearing is -135 deg: 270 deg apart, chord 2 * 100 * sin(45 deg)
    assert m.max_shape_error_steady_m == pytest.approx(200.0 * math.sin(math.radians(45.0)))


def test_a_formation_that_settled_and_then_lost_its_shape_for_good_is_seen_at_the_end():
    """Settled at t = 0 (in formation for the first 20 s), then the edge drifts 1 m a tick
    to 120 m long: the settle time says 0 s, the final figure the 100-120 m of the last
    10 s (what ``formation_held_at_end`` of a sweep row is judged on)."""
    error = np.concatenate([np.zeros(40), np.arange(1.0, 121.0)])
    m = formation_metrics(*pair(error), [EDGE], threshold=20.0, hold=10.0)
    assert m.settle_time_s == 0.0
    assert m.max_distance_error_final_m == pytest.approx(120.0)
    assert m.as_summary().max_distance_error_final_m == m.max_distance_error_final_m
    held = formation_metrics(*pair(np.concatenate([np.full(40, 30.0), np.full(40, 2.0)])),
                             [EDGE], threshold=20.0, hold=10.0)
    assert held.max_distance_error_final_m == pytest.approx(2.0)


def test_never_settled_or_too_short_leaves_the_after_settle_figures_null():
    never = formation_metrics(*pair(np.full(100, 50.0)), [EDGE])
    assert never.settle_time_s is None and never.max_distance_error_steady_m is None
    assert never.rms_distance_error_m == pytest.approx(50.0)
    # below the threshold throughout, but the run (4.5 s) is shorter than the 10 s hold
    short = formation_metrics(*pair(np.full(10, 1.0)), [EDGE], hold=10.0)
    assert short.settle_time_s is None and short.steady_from_s is None


def test_min_separation_and_obstacle_clearance():
    times, positions, psi = pair(np.full(5, -40.0))
    m = formation_metrics(times, positions, psi, [EDGE])
    assert m.min_separation_m == pytest.approx(60.0)
    centers = np.array([[0.0, -50.0]])  # UAV 1 (origin) is nearest: 50 m - 20 m
    assert obstacle_clearance(positions, centers, np.array([20.0])) == pytest.approx(30.0)
    assert obstacle_clearance(positions, np.empty((0, 2)), np.empty(0)) is None


@pytest.mark.parametrize("seed", range(20))
def test_the_least_separation_is_the_least_of_every_pairs_distances(seed: int) -> None:
    from itertools import combinations

    rng = np.random.default_rng(seed)
    n, ticks = int(rng.integers(2, 25)), int(rng.integers(1, 40))
    positions = {int(i): rng.normal(scale=80.0, size=(ticks, 2))
                 for i in rng.permutation(60)[:n]}
    pairwise = min(float(np.hypot(*(positions[a] - positions[b]).T).min())
                   for a, b in combinations(sorted(positions), 2))
    assert min_pair_separation(positions) == pairwise  # the same number, bit for bit
    assert min_pair_separation({1: positions[next(iter(positions))]}) == math.inf
