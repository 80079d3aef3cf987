"""Tests for swarm_async.vtg: the virtual target guidance law and the predicted target."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from swarm_async.build import nominal_path
from swarm_async.paths import VirtualPath
from swarm_async.reference import run_reference
from swarm_async.scenario import parse_scenario
from swarm_async.vtg import (
    GuidanceParams,
    VirtualTarget,
    guidance_law,
    initial_target,
    predict_target,
    time_headway,
    tracking_points,
)

ROOT = Path(__file__).resolve().parents[2]
TS = 0.5
PARAMS = GuidanceParams(t_h_line=1.0, t_h_arc=2.0, k_v=0.5, v_min=15.0, v_max=35.0)
EXAMPLE_I = VirtualPath.from_pieces(
    (0.0, 0.0),
    0.0,
    [
        ("line", 1500.0),
        ("arc", 500.0, math.pi / 2),
        ("line", 1200.0),
        ("arc", 500.0, -math.pi / 2),
        ("line", 1500.0),
    ],
)
LINE = VirtualPath.from_pieces((0.0, 0.0), 0.3, [("line", 20000.0)])


# the law itself ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "gap, speed, expected",
    [
        (25.0, 25.0, 25.0),  # S = S* = 25 m: V_T = Va
        (45.0, 25.0, 15.0),  # target 20 m too far ahead: it waits (25 - 0.5 * 20)
        (15.0, 25.0, 30.0),  # tracker 10 m too close: the target runs ahead
        (200.0, 25.0, 15.0),  # clipped at v_min
        (0.0, 30.0, 35.0),  # clipped at v_max (30 + 0.5 * 30 = 45)
    ],
)
def test_target_speed_is_va_plus_kv_times_distance_error_clipped(gap, speed, expected):
    s_target = 100.0 + gap
    tracker = LINE.position(100.0)
    step = guidance_law(LINE, VirtualTarget(s_target, 20.0, 0), tracker, speed, PARAMS)
    assert step.distance == pytest.approx(gap)
    assert step.desired_distance == pytest.approx(speed * 1.0)
    assert step.target_speed == pytest.approx(expected)
    assert not step.on_arc


def test_on_an_arc_the_desired_distance_uses_the_arc_headway():
    s_arc = 1500.0 + 300.0  # on the first arc
    tracker = EXAMPLE_I.position(s_arc - 50.0)
    step = guidance_law(EXAMPLE_I, VirtualTarget(s_arc, 25.0, 0), tracker, 25.0, PARAMS)
    assert step.on_arc
    assert step.desired_distance == pytest.approx(50.0)  # Va x T_H(arc) = 25 x 2


@pytest.mark.parametrize(
    "s, expected",
    [
        (0.0, 1.0),
        (1499.0, 1.0),
        (1501.0, 2.0),  # first arc: 1500 .. 1500 + 785.4
        (2200.0, 2.0),
        (2300.0, 1.0),  # middle line
        (3500.0, 2.0),  # second arc starts at 3485.4
        (4300.0, 1.0),  # last line
        (-10.0, 1.0),  # straight extrapolation before the start
        (1e6, 1.0),  # and past the end
    ],
)
def test_headway_is_the_arc_value_on_arcs_and_the_line_value_elsewhere(s, expected):
    assert time_headway(EXAMPLE_I, s, PARAMS) == expected


def _follow(path: VirtualPath, params: GuidanceParams, speeds, gap0: float):
    """A tracker flying along the path at a prescribed speed per tick, the target moving by
    the VTG law. Returns per tick (S, S*, V_T, Va)."""
    s_tracker = 0.0
    target = VirtualTarget(gap0, speeds[0], 0)
    rows = []
    for k, va in enumerate(speeds):
        step = guidance_law(path, target, path.position(s_tracker), va, params)
        rows.append((step.distance, step.desired_distance, step.target_speed, va))
        target = VirtualTarget(target.s + step.target_speed * TS, step.target_speed, k + 1)
        s_tracker += va * TS
    return np.array(rows)


@pytest.mark.parametrize("gap0", [0.0, 5.0, 60.0, 150.0])
def test_vtg_drives_s_to_s_star_and_vt_to_va_for_a_constant_speed_tracker(gap0):
    rows = _follow(LINE, PARAMS, [25.0] * 120, gap0)
    distance, desired, vt, va = rows.T
    assert np.all(np.abs(distance[-20:] - desired[-20:]) < 0.01)
    assert np.all(np.abs(vt[-20:] - va[-20:]) < 0.01)
    # the error shrinks monotonically (no overshoot at k_v Ts = 0.25)
    err = np.abs(distance - desired)
    assert np.all(np.diff(err) <= 1e-9)


def test_vtg_follows_a_tracker_that_changes_speed():
    speeds = [20.0] * 60 + [30.0] * 100
    rows = _follow(LINE, PARAMS, speeds, 80.0)
    distance, desired, vt, va = rows.T
    assert desired[-1] == pytest.approx(30.0)
    assert abs(distance[59] - 20.0) < 0.1 and abs(distance[-1] - 30.0) < 0.01
    assert abs(vt[-1] - 30.0) < 0.01


def test_larger_gain_converges_faster():
    slow = _follow(LINE, GuidanceParams(1.0, 2.0, 0.1, 15.0, 35.0), [25.0] * 40, 100.0)
    fast = _follow(LINE, GuidanceParams(1.0, 2.0, 0.5, 15.0, 35.0), [25.0] * 40, 100.0)
    assert abs(fast[-1, 0] - fast[-1, 1]) < abs(slow[-1, 0] - slow[-1, 1])


# the target over a horizon --------------------------------------------------------------


@pytest.mark.parametrize("horizon", [1, 10, 25])
def test_predict_target_shapes_and_constant_speed(horizon):
    target = VirtualTarget(1400.0, 24.0, 7)
    s, positions, headings = predict_target(EXAMPLE_I, target, TS, horizon)
    assert s.shape == (horizon,) and positions.shape == (horizon, 2) and headings.shape == (horizon,)
    np.testing.assert_allclose(s, 1400.0 + 12.0 * np.arange(1, horizon + 1))
    np.testing.assert_allclose(positions, EXAMPLE_I.position(s))
    np.testing.assert_allclose(headings, EXAMPLE_I.heading(s))


def test_predicted_headings_turn_on_the_arc():
    s, _, headings = predict_target(EXAMPLE_I, VirtualTarget(1490.0, 25.0, 0), TS, 10)
    assert headings[0] == pytest.approx(2.5 / 500.0)  # s = 1502.5: 2.5 m into the arc
    assert np.all(np.diff(headings) > 0)  # left turn: psi grows
    np.testing.assert_allclose(np.diff(headings), 12.5 / 500.0)  # 12.5 m per step, r = 500


def test_tracking_points_lie_s_star_behind_the_target_along_the_tangent():
    s, positions, _ = predict_target(LINE, VirtualTarget(500.0, 25.0, 0), TS, 10)
    points = tracking_points(LINE, s, positions, 25.0)
    assert points.shape == (10, 2)
    np.testing.assert_allclose(points, LINE.position(s - 25.0), atol=1e-9)
    np.testing.assert_allclose(np.hypot(*(positions - points).T), 25.0)


def test_target_propagates_at_constant_speed():
    target = VirtualTarget(100.0, 20.0, 4)
    later = target.at(10, TS)
    assert later == VirtualTarget(160.0, 20.0, 10)


def test_initial_target_starts_s_star_ahead_of_the_trackers_projection():
    tracker = LINE.position(300.0) + np.array([-np.sin(0.3), np.cos(0.3)]) * 40.0  # 40 m off
    target = initial_target(LINE, tracker, 22.0, PARAMS, tick=3)
    assert target.s == pytest.approx(300.0 + 22.0)
    assert target.speed == 22.0 and target.tick == 3


# the closed loop: the reference loop on a straight line ------------------------------------


def _straight_scenario():
    with (ROOT / "scenarios" / "paper_example1.toml").open("rb") as fh:
        data = tomllib.load(fh)
    data = copy.deepcopy(data)
    data["run"].update(name="straight", duration_s=60.0)
    data["vtg"]["segments"] = [{"kind": "line", "length_m": 5000.0}]
    data["vtg"]["k_v"] = 0.5
    # two UAVs: the tracker 2 and a wing 1 (a formation needs an edge)
    data["uavs"] = [
        {"id": 1, "position_m": [-106.0, 106.0], "speed_mps": 25.0, "heading_deg": 0.0},
        {"id": 2, "position_m": [0.0, 0.0], "speed_mps": 20.0, "heading_deg": 0.0},
    ]
    data["formation"]["edges"] = data["formation"]["edges"][:1]
    return parse_scenario(data)


def test_reference_loop_on_a_straight_line_drives_s_to_s_star_and_vt_to_va():
    scenario = _straight_scenario()
    result = run_reference(scenario)
    path = nominal_path(scenario)
    tracker = result.states[2]
    s_gap = np.hypot(*(path.position(result.target_s) - tracker[:, :2]).T)
    s_star = tracker[:, 2] * scenario.vtg.t_h_line_s
    last = result.times >= 40.0
    assert np.max(np.abs(s_gap[last] - s_star[last])) < 2.0
    assert np.max(np.abs(result.target_speed[last] - tracker[last, 2])) < 1.0
    # the tracker settles near cruise speed, the target with it
    assert abs(tracker[-1, 2] - scenario.mpc.v_cruise_mps) < 2.0
