"""The local FHOCP cost: each term is zero where it should be and grows where it should."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from swarm_async.cost import LocalProblem, plan_cost, stage_costs
from swarm_async.model import rollout
from swarm_async.scenario import LimitsConfig, WeightsConfig

TS, NP = 0.5, 10
ONLY = {name: 0.0 for name in WeightsConfig.model_fields}


def weights(**on: float) -> WeightsConfig:
    return WeightsConfig(**{**ONLY, **on})


def problem(**kw) -> LocalProblem:
    base = dict(
        state=np.array([0.0, 0.0, 25.0, 0.0]),
        ts=TS,
        limits=LimitsConfig(),
        weights=weights(),
        v_cruise=25.0,
        separation=60.0,
        neighbour_positions=np.zeros((0, NP, 2)),
        desired_distances=np.zeros(0),
        desired_bearings=np.zeros(0),
        reference_headings=np.zeros(NP),
        tracking_points=None,
        obstacle_centers=np.zeros((0, 2)),
        obstacle_radii=np.zeros(0),
    )
    base.update(kw)
    return LocalProblem(**base)


STRAIGHT = np.zeros((1, NP, 2))  # constant speed and heading
OWN_PATH = rollout(np.array([0.0, 0.0, 25.0, 0.0]), STRAIGHT[0], TS)[:, :2]


def neighbour_at(offset: tuple[float, float]) -> np.ndarray:
    return (OWN_PATH + np.asarray(offset))[None]


def test_distance_and_angle_terms_vanish_on_the_desired_relative_position():
    bearing = math.radians(135.0)
    offset = 150.0 * np.array([math.cos(bearing), math.sin(bearing)])
    p = problem(weights=weights(distance=1.0, angle=30000.0), neighbour_positions=neighbour_at(offset),
                desired_distances=np.array([150.0]), desired_bearings=np.array([bearing]))
    assert plan_cost(p, STRAIGHT)[0] == pytest.approx(0.0, abs=1e-6)


def test_angle_term_rejects_the_mirrored_formation_that_distances_accept():
    bearing = math.radians(135.0)
    mirrored = 150.0 * np.array([math.cos(-bearing), math.sin(-bearing)])
    common = dict(neighbour_positions=neighbour_at(mirrored), desired_distances=np.array([150.0]),
                  desired_bearings=np.array([bearing]))
    assert plan_cost(problem(weights=weights(distance=1.0), **common), STRAIGHT)[0] == pytest.approx(0.0, abs=1e-6)
    assert plan_cost(problem(weights=weights(angle=1.0), **common), STRAIGHT)[0] > 1.0


def test_tracking_term_only_when_tracking_points_are_given():
    far = OWN_PATH + np.array([0.0, 30.0])
    tracker = problem(weights=weights(tracking=5.0), tracking_points=far)
    assert stage_costs(tracker, STRAIGHT)[0] == pytest.approx(np.full(NP, 5.0 * 900.0))
    assert plan_cost(problem(weights=weights(tracking=5.0)), STRAIGHT)[0] == 0.0


def test_separation_penalty_acts_only_inside_the_separation_distance():
    close = problem(weights=weights(separation=100.0), neighbour_positions=neighbour_at((0.0, 40.0)),
                    desired_distances=np.array([150.0]), desired_bearings=np.array([0.0]))
    assert plan_cost(close, STRAIGHT)[0] == pytest.approx(NP * 100.0 * 20.0**2)
    apart = replace(close, neighbour_positions=neighbour_at((0.0, 61.0)))
    assert plan_cost(apart, STRAIGHT)[0] == 0.0


def test_sensed_traffic_is_kept_apart_like_a_neighbour():
    p = problem(weights=weights(separation=100.0), traffic_positions=neighbour_at((0.0, 40.0)))
    assert plan_cost(p, STRAIGHT)[0] == pytest.approx(NP * 100.0 * 20.0**2)


def test_obstacle_penalty_grows_with_the_intrusion():
    def cost(radius: float) -> float:
        p = problem(weights=weights(obstacle=1000.0), obstacle_centers=np.array([[60.0, 20.0]]),
                    obstacle_radii=np.array([radius]))
        return float(plan_cost(p, STRAIGHT)[0])

    assert cost(10.0) == 0.0
    assert 0.0 < cost(40.0) < cost(80.0)


def test_speed_band_penalises_leaving_v_min_v_max():
    accelerate = np.zeros((1, NP, 2))
    accelerate[..., 0] = 2.0  # 25 -> 35 m/s over the horizon, then beyond
    p = problem(weights=weights(speed_band=1000.0), state=np.array([0.0, 0.0, 34.0, 0.0]))
    assert plan_cost(p, accelerate)[0] > 0.0
    assert plan_cost(p, -accelerate)[0] == 0.0


def test_smoothness_penalises_control_steps_from_the_previous_control():
    held = np.full((1, NP, 2), [1.0, 0.1])
    p = problem(weights=weights(smoothness=20.0), previous_control=np.array([1.0, 0.1]))
    assert plan_cost(p, held)[0] == pytest.approx(0.0)
    zigzag = held.copy()
    zigzag[0, ::2, 0] = -1.0
    assert plan_cost(p, zigzag)[0] > plan_cost(p, held)[0]


def test_whole_swarm_evaluation_equals_one_by_one():
    rng = np.random.default_rng(0)
    controls = rng.uniform(-0.2, 0.2, (7, NP, 2))
    p = problem(weights=WeightsConfig(smoothness=20.0), neighbour_positions=neighbour_at((-100.0, 100.0)),
                desired_distances=np.array([150.0]), desired_bearings=np.array([math.radians(135)]),
                tracking_points=OWN_PATH + 5.0, obstacle_centers=np.array([[100.0, -50.0]]),
                obstacle_radii=np.array([120.0]), previous_control=np.array([0.1, 0.0]))
    together = plan_cost(p, controls)
    alone = [plan_cost(p, controls[k : k + 1])[0] for k in range(len(controls))]
    assert together == pytest.approx(alone)


def test_obstacle_lookahead_charges_a_plan_that_ends_headed_into_an_obstacle():
    # straight east at 25 m/s: the horizon ends at x = 125 m; an obstacle zone of radius 30 m
    # centred at x = 200 m lies beyond it, on the line of travel
    centre, radius = np.array([[200.0, 0.0]]), np.array([30.0])
    base = problem(weights=weights(obstacle=1000.0), obstacle_centers=centre, obstacle_radii=radius)
    assert plan_cost(base, STRAIGHT)[0] == 0.0  # no step of the horizon is inside
    ahead = replace(base, obstacle_lookahead_steps=10)  # coast 5 s more: reaches x = 250 m
    charged = stage_costs(ahead, STRAIGHT)[0]
    assert charged[-1] > 0.0 and np.all(charged[:-1] == 0.0)  # on the last stage only
    # the coasted points at x = 175..225 m pass through the zone: sum of (30 - |x - 200|)^2
    xs = 125.0 + 12.5 * np.arange(1, 11)
    expected = 1000.0 * np.sum(np.maximum(0.0, 30.0 - np.abs(xs - 200.0)) ** 2)
    assert charged[-1] == pytest.approx(expected)
    # turning left early, so the plan ends headed past the zone, costs less
    turn_north = np.zeros((1, NP, 2))
    turn_north[0, :7, 1] = 0.25  # 1.75 s at 0.25 rad/s: ~0.44 rad, then straight
    cheaper = stage_costs(ahead, turn_north)[0][-1]
    assert cheaper < charged[-1]
