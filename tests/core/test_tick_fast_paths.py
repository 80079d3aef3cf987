"""The tick path's shortcuts give the numbers of the numpy forms they replace, bit for bit:
the one-point path evaluation (VirtualPath.at, compiled) against VirtualPath.evaluate, the
guidance law against its numpy form, keepout_radii against one keepout_radius call each, the
trajectory cells against format_cell, the world's integration step against numpy.clip, and the
E3 trigger against numpy.max. Seeded random inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_async.build import advance_true_state
from swarm_async.paths import ArcSegment, LineSegment, VirtualPath
from swarm_async.safety import keepout_radii, keepout_radius, prediction_staleness_s
from swarm_async.scenario import LimitsConfig, SafetyConfig, load_scenario
from swarm_async.telemetry import TRAJECTORY_COLUMNS, UavTick, format_cell, row_cells
from swarm_async.tick_math import rk4_step
from swarm_async.triggers import TriggerContext, e3_distance_error
from swarm_async.vtg import GuidanceParams, GuidanceStep, VirtualTarget, guidance_law
from swarm_async.scenario import TriggerConfig

PATHS = [
    VirtualPath.from_pieces(
        (10.0, -5.0), 0.3, [("line", 500.0), ("arc", 200.0, math.pi / 2), ("line", 300.0)]),
    VirtualPath.from_pieces((0.0, 0.0), 0.0, [("arc", 150.0, -1.2), ("arc", 90.0, 2.5),
                                              ("line", 40.0)]),
    VirtualPath((LineSegment((0.0, 0.0), 0.0, 100.0),
                 ArcSegment((100.0, 60.0), 60.0, -math.pi / 2, 1.0),
                 LineSegment((140.0, 30.0), 2.0, 80.0))),
]


@pytest.mark.parametrize("index", range(len(PATHS)))
def test_one_point_evaluation_is_the_array_evaluation(index: int) -> None:
    path = PATHS[index]
    rng = np.random.default_rng(index)
    s = np.concatenate([rng.uniform(-100.0, path.length + 100.0, 400), path.segment_starts,
                        [0.0, path.length, -0.0]])
    positions, headings, on_arc = path.evaluate(s)
    for i, si in enumerate(s.tolist()):
        x, y, heading, arc = path.at(si)
        assert (x, y, heading, arc) == (positions[i, 0], positions[i, 1], headings[i],
                                        bool(on_arc[i]))
        assert type(x) is float and type(arc) is bool


def numpy_guidance(path: VirtualPath, target: VirtualTarget, position: np.ndarray,
                   speed: float, params: GuidanceParams) -> GuidanceStep:
    """The guidance law as it was written with the path's array methods."""
    target_position = path.position(target.s)
    offset = target_position - position
    tangent = path.tangent(target.s)
    along = float(np.dot(offset, tangent))
    across = abs(float(offset[0] * tangent[1] - offset[1] * tangent[0]))
    distance = float(np.hypot(max(along, 0.0), across)) - max(-along, 0.0)
    t_h = params.t_h_arc if bool(path.is_arc(target.s)) else params.t_h_line
    desired = speed * t_h
    new_speed = float(np.clip(speed + params.k_v * (desired - distance), params.v_min,
                              params.v_max))
    return GuidanceStep(distance, desired, new_speed, bool(path.is_arc(target.s)))


@pytest.mark.parametrize("index", range(len(PATHS)))
def test_guidance_law_gives_the_numbers_of_its_numpy_form(index: int) -> None:
    path = PATHS[index]
    rng = np.random.default_rng(10 + index)
    params = GuidanceParams(1.5, 2.5, 0.3, 15.0, 35.0)
    for _ in range(300):
        target = VirtualTarget(float(rng.uniform(-50.0, path.length + 50.0)),
                               float(rng.uniform(15.0, 35.0)), 3)
        position = np.asarray(path.position(target.s)) + rng.normal(0.0, 80.0, 2)
        speed = float(rng.uniform(10.0, 40.0))
        assert guidance_law(path, target, position, speed, params) == numpy_guidance(
            path, target, position, speed, params)


def test_keepout_radii_are_one_keepout_radius_each() -> None:
    rng = np.random.default_rng(3)
    limits = LimitsConfig()
    for config in (SafetyConfig(), SafetyConfig(stale_yield=False),
                   SafetyConfig(stale_uncertainty=False), SafetyConfig(uncertainty_max_m=20.0)):
        for _ in range(50):
            n = int(rng.integers(0, 6))
            ages = rng.integers(0, 6, n).tolist()
            gaps = rng.uniform(0.0, 200.0, n)
            yields = rng.random(n) < 0.5
            radii = keepout_radii(60.0, config, limits, ages, gaps, yields, 0.5)
            expected = [keepout_radius(60.0, config, limits, prediction_staleness_s(age, 0.5),
                                       gap, yields=bool(y), ts=0.5) for age, gap, y in
                        zip(ages, gaps.tolist(), yields.tolist())]
            assert radii.dtype == np.float64 and radii.shape == (n,)
            assert radii.tolist() == expected


def test_trajectory_cells_are_format_cell_of_each_value() -> None:
    rng = np.random.default_rng(4)
    values = [0.0, -0.0, 1e-3, -1e-3, 9.99e-4, 1e-7, 123.456789012, -5.0, math.nan, math.inf,
              -math.inf, 1e12, None]
    for _ in range(200):
        pick = lambda: values[int(rng.integers(len(values)))] if rng.random() < 0.3 else float(
            rng.normal(0.0, 10.0 ** rng.integers(-6, 5)))
        row = UavTick(
            tick=int(rng.integers(0, 1000)), t=pick() or 0.0, uav=int(rng.integers(1, 9)),
            state=(pick() or 0.0, pick() or 0.0, pick() or 0.0, pick() or 0.0),
            control=(pick() or 0.0, np.float64(pick() or 0.0)),  # type: ignore[arg-type]
            tracker=bool(rng.random() < 0.5), answered=True, solved=bool(rng.random() < 0.5),
            fired=("E2", "E4")[: int(rng.integers(0, 3))], target_s=pick(),
            target_xy=(pick(), pick()), target_speed=pick(), distance_to_target=pick(),
            desired_distance=pick(), on_arc=(None, True, False)[int(rng.integers(3))],
            counters=None if rng.random() < 0.2 else (1, 2, 3, 4, 5))
        assert row_cells(row, TRAJECTORY_COLUMNS) == [
            format_cell(c.source(row)) for c in TRAJECTORY_COLUMNS]


def test_world_step_clamps_as_numpy_clip() -> None:
    sc = load_scenario("scenarios/paper_example1.toml")
    lim = sc.mpc.limits
    rng = np.random.default_rng(5)
    for _ in range(300):
        state = np.array([rng.normal(0, 100), rng.normal(0, 100), rng.uniform(0.0, 50.0),
                          rng.normal(0, 3)])
        control = rng.normal(0.0, 2.0, 2) * np.array([lim.a_max, lim.omega_max])
        u = np.clip(control, [-lim.a_max, -lim.omega_max], [lim.a_max, lim.omega_max])
        expected = rk4_step(state, u.astype(float), sc.run.ts_s, 4)
        expected[2] = np.clip(expected[2], lim.v_min, lim.v_max)
        got = advance_true_state(sc, state, control, np.random.default_rng(0))
        assert got.tolist() == expected.tolist()


def test_e3_is_numpy_max_over_the_errors() -> None:
    config = TriggerConfig(conditions=["E3"], eps_p_m=5.0)
    rng = np.random.default_rng(6)
    for _ in range(300):
        errors = rng.uniform(0.0, 10.0, int(rng.integers(0, 5)))
        if errors.size and rng.random() < 0.2:
            errors[int(rng.integers(errors.size))] = math.nan
        ctx = TriggerContext(0, np.zeros(4), 1, None, errors, None, None)
        expected = bool(errors.size) and float(np.max(errors)) > config.eps_p_m
        assert e3_distance_error(ctx, config, 5) == expected
