"""Tests for swarm_async.obstacles (VTG detour geometry, paper Fig. 9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from swarm_async.obstacles import (
    Detour,
    ObstacleGeometryError,
    apply_detours,
    circle_cuts,
    detour_headings,
    nearest_uav_to_line_of_travel,
    nominal_headings,
    path_clearance,
    plan_detour,
)
from swarm_async.paths import LineSegment, Segment, VirtualPath
from swarm_async.scenario import Obstacle

DEG = math.pi / 180.0


def circle(ident: int, center: tuple[float, float], radius: float, safe_distance: float) -> Obstacle:
    """The obstacle ``ident``: centre (m), radius R (m), safe distance dR (m)."""
    return Obstacle(id=ident, center_m=center, radius_m=radius, safe_distance_m=safe_distance)


@pytest.fixture
def east_line() -> VirtualPath:
    return VirtualPath.from_pieces((0.0, 0.0), 0.0, [("line", 1000.0)])


@pytest.fixture
def example_i() -> VirtualPath:
    return VirtualPath.from_pieces(
        (0.0, 0.0),
        0.0,
        [("line", 1500.0), ("arc", 500.0, 90 * DEG), ("line", 1200.0), ("arc", 500.0, -90 * DEG), ("line", 1500.0)],
    )


def arc_points(det: Detour, n: int = 101) -> np.ndarray:
    return det.arc.point_at(np.linspace(0.0, det.arc.length, n))


def assert_detour_invariants(old: VirtualPath, det: Detour, obstacle: Obstacle) -> None:
    new = det.path
    rc = obstacle.avoid_radius
    O = np.asarray(obstacle.center_m)
    # cut points on the avoidance circle, and A before B
    assert det.s_enter < det.s_exit
    for s in (det.s_enter, det.s_exit):
        assert np.linalg.norm(old.position(s) - O) == pytest.approx(rc, abs=1e-6)
    # position continuity at A and B (no corner gaps anywhere)
    assert np.all(new.joint_gaps() < 1e-6)
    np.testing.assert_allclose(new.position(det.s_enter), old.position(det.s_enter), atol=1e-6)
    np.testing.assert_allclose(new.position(det.s_arc_end), old.position(det.s_exit), atol=1e-6)
    eps = 1e-6
    for s in (det.s_enter, det.s_arc_end):
        a, b = new.position([s - eps, s + eps])
        assert np.linalg.norm(b - a) < 1e-4
    # the arc lies on the avoidance circle, is a minor arc and the s bookkeeping adds up
    np.testing.assert_allclose(np.linalg.norm(arc_points(det) - O, axis=1), rc, rtol=1e-9)
    assert det.arc.radius == pytest.approx(rc) and det.arc.center == obstacle.center_m
    assert abs(det.arc.sweep) <= math.pi + 1e-9
    assert det.s_arc_end == pytest.approx(det.s_enter + det.arc.length)
    assert new.length == pytest.approx(old.length + det.arc.length - (det.s_exit - det.s_enter))
    # prefix unchanged, suffix shifted
    s_pre = np.linspace(0.0, det.s_enter, 50)
    np.testing.assert_allclose(new.position(s_pre), old.position(s_pre), atol=1e-6)
    s_post = np.linspace(det.s_exit, old.length, 50)
    np.testing.assert_allclose(new.position(s_post + det.s_shift), old.position(s_post), atol=1e-6)
    # the arc bulges away from O relative to chord AB (or O is on the chord's line)
    A, B = old.position([det.s_enter, det.s_exit])
    chord = B - A
    n_left = np.array([-chord[1], chord[0]]) / np.linalg.norm(chord)
    mid_side = float(np.dot(n_left, det.arc.point_at(det.arc.length / 2) - A))
    o_side = float(np.dot(n_left, O - A))
    if abs(o_side) > 1e-6:
        assert mid_side * o_side < 0


# ---------------------------------------------------------------------- circle cuts
def test_circle_cuts_on_a_line(east_line: VirtualPath) -> None:
    half = math.sqrt(130.0**2 - 90.0**2)
    np.testing.assert_allclose(circle_cuts(east_line, (500.0, -90.0), 130.0), [500 - half, 500 + half])
    np.testing.assert_allclose(circle_cuts(east_line, (500.0, -90.0), 130.0, s_from=500.0), [500 + half])
    assert circle_cuts(east_line, (500.0, -90.0), 80.0) == []
    # tangency counts once
    np.testing.assert_allclose(circle_cuts(east_line, (500.0, 130.0), 130.0), [500.0])
    # circle over the start: only the exit is on the path
    np.testing.assert_allclose(circle_cuts(east_line, (0.0, 0.0), 50.0), [50.0])


def test_circle_cuts_on_arcs(example_i: VirtualPath) -> None:
    # a circle about a point of the first arc cuts that arc twice, symmetrically
    s_mid = 1500.0 + 500.0 * math.pi / 4
    centre = example_i.position(s_mid)
    cuts = circle_cuts(example_i, centre, 100.0)
    assert len(cuts) == 2
    for s in cuts:
        assert np.linalg.norm(example_i.position(s) - centre) == pytest.approx(100.0)
        assert example_i.is_arc(s)
    assert (cuts[0] + cuts[1]) / 2 == pytest.approx(s_mid)
    # tangent from outside the first arc: one cut
    c1 = np.array([1500.0, 500.0])
    direction = np.array([math.cos(-45 * DEG), math.sin(-45 * DEG)])
    touching = c1 + 600.0 * direction
    np.testing.assert_allclose(circle_cuts(example_i, touching, 100.0), [s_mid])
    # intersections of the full circle that lie outside the arc's sweep are dropped
    assert circle_cuts(example_i, (1000.0, 500.0), 10.0) == []


def test_circle_cuts_through_a_joint_is_counted_once(example_i: VirtualPath) -> None:
    # circle touching both the line and the arc at their joint (1500, 0): one tangency
    np.testing.assert_allclose(circle_cuts(example_i, (1500.0, -100.0), 100.0), [1500.0], atol=1e-6)
    assert plan_detour(example_i, circle(1, (1500.0, -100.0), 90.0, 10.0)) is None
    # circle through the joint, entered there (reported by both segments) and left on the arc
    centre = (1560.0, -80.0)
    cuts = circle_cuts(example_i, centre, 100.0)
    assert len(cuts) == 2
    assert cuts[0] == pytest.approx(1500.0, abs=1e-6) and example_i.is_arc(cuts[1])
    det = plan_detour(example_i, circle(1, centre, 80.0, 20.0))
    assert det is not None and det.s_enter == pytest.approx(1500.0, abs=1e-6)
    assert_detour_invariants(example_i, det, circle(1, centre, 80.0, 20.0))


# ---------------------------------------------------------------------- plan_detour
def test_detour_on_a_line_bulges_away_from_centre(east_line: VirtualPath) -> None:
    ob = circle(1, (500.0, -90.0), 100.0, 30.0)
    assert ob.avoid_radius == 130.0
    det = plan_detour(east_line, ob)
    assert det is not None and det.obstacle_id == 1
    half = math.sqrt(130.0**2 - 90.0**2)
    assert det.s_enter == pytest.approx(500.0 - half)
    assert det.s_exit == pytest.approx(500.0 + half)
    assert abs(det.arc.sweep) == pytest.approx(2 * math.acos(90.0 / 130.0))  # minor arc
    assert det.arc.sweep < 0  # obstacle on the right: clockwise round it
    mid = det.path.position(det.s_enter + det.arc.length / 2)
    np.testing.assert_allclose(mid, (500.0, 40.0), atol=1e-9)  # 130 from O, 40 m beyond the line
    assert_detour_invariants(east_line, det, ob)
    # everything after the detour is shifted by arc length - chord length
    shift = det.arc.length - 2 * half
    assert det.s_shift == pytest.approx(shift)
    np.testing.assert_allclose(det.path.position(800.0 + shift), (800.0, 0.0), atol=1e-9)
    assert det.path.length == pytest.approx(1000.0 + shift)
    assert det.on_arc(500.0) and not det.on_arc(300.0)


def test_detour_obstacle_on_the_left_turns_counter_clockwise(east_line: VirtualPath) -> None:
    ob = circle(4, (500.0, 90.0), 100.0, 30.0)
    det = plan_detour(east_line, ob)
    assert det is not None and det.arc.sweep > 0
    np.testing.assert_allclose(det.path.position(det.s_enter + det.arc.length / 2), (500.0, -40.0), atol=1e-9)
    assert_detour_invariants(east_line, det, ob)


@pytest.mark.parametrize(
    ("side_hint", "expected_y"),
    [((300.0, -50.0), 130.0), ((300.0, 50.0), -130.0), (None, 130.0), ((100.0, 0.0), 130.0)],
)
def test_detour_centre_on_the_path_goes_away_from_side_hint(
    east_line: VirtualPath, side_hint: tuple[float, float] | None, expected_y: float
) -> None:
    ob = circle(2, (500.0, 0.0), 100.0, 30.0)
    det = plan_detour(east_line, ob, side_hint=side_hint)
    assert det is not None
    assert abs(det.arc.sweep) == pytest.approx(math.pi)
    np.testing.assert_allclose(det.path.position(det.s_enter + det.arc.length / 2), (500.0, expected_y), atol=1e-9)
    assert_detour_invariants(east_line, det, ob)


def test_detour_none_when_not_cutting(east_line: VirtualPath, example_i: VirtualPath) -> None:
    assert plan_detour(east_line, circle(1, (500.0, 200.0), 100.0, 30.0)) is None
    assert plan_detour(east_line, circle(1, (500.0, 130.0), 100.0, 30.0)) is None  # tangent only
    assert plan_detour(east_line, circle(1, (1500.0, 0.0), 100.0, 30.0)) is None  # beyond the end
    # the cut is behind s_from
    assert plan_detour(east_line, circle(1, (300.0, 50.0), 50.0, 20.0), s_from=600.0) is None
    assert plan_detour(example_i, circle(1, (3000.0, 0.0), 100.0, 30.0)) is None


def test_detour_on_an_arc_of_example_i(example_i: VirtualPath) -> None:
    ob = circle(5, (1900.0, 100.0), 50.0, 20.0)  # just outside the first arc
    det = plan_detour(example_i, ob)
    assert det is not None
    assert example_i.is_arc(det.s_enter) and example_i.is_arc(det.s_exit)
    c1 = np.asarray(example_i.segments[1].center)
    for p in det.arc.point_at([0.0, det.arc.length]):  # endpoints lie on both circles
        assert np.linalg.norm(p - c1) == pytest.approx(500.0)
        assert np.linalg.norm(p - np.asarray(ob.center_m)) == pytest.approx(70.0)
    assert_detour_invariants(example_i, det, ob)
    # O is outside the path's circle, so the detour goes inside it (towards the arc centre)
    mid = det.arc.point_at(det.arc.length / 2)
    assert np.linalg.norm(mid - c1) < 500.0
    # and one whose centre is inside the path's circle
    ob_in = circle(6, (1800.0, 150.0), 60.0, 20.0)
    det_in = plan_detour(example_i, ob_in)
    assert det_in is not None
    assert np.linalg.norm(det_in.arc.point_at(det_in.arc.length / 2) - c1) > 500.0
    assert_detour_invariants(example_i, det_in, ob_in)


def test_detour_from_s_from_uses_next_pass() -> None:
    # hairpin: the circle is cut by both branches; s_from after the first pass picks the second
    hairpin = VirtualPath.from_pieces((0, 0), 0.0, [("line", 1000.0), ("arc", 50.0, math.pi), ("line", 1000.0)])
    ob = circle(9, (500.0, 50.0), 60.0, 20.0)
    first = plan_detour(hairpin, ob)
    assert first is not None and first.s_exit < 1000.0
    second = plan_detour(hairpin, ob, s_from=first.s_exit + 1.0)
    assert second is not None and second.s_enter > 1000.0
    assert_detour_invariants(hairpin, second, ob)
    # both passes bulge away from O: below the outbound branch, above the return branch
    assert first.arc.point_at(first.arc.length / 2)[1] == pytest.approx(-30.0)
    assert second.arc.point_at(second.arc.length / 2)[1] == pytest.approx(130.0)
    # apply_detours handles every pass
    new, dets = apply_detours(hairpin, [ob])
    assert [d.obstacle_id for d in dets] == [9, 9]
    assert path_clearance(new, ob.center_m)[0] == pytest.approx(80.0)


def test_path_starting_or_ending_inside_raises(east_line: VirtualPath) -> None:
    with pytest.raises(ObstacleGeometryError, match="path starts inside obstacle 3's avoidance circle") as exc:
        plan_detour(east_line, circle(3, (20.0, 10.0), 40.0, 10.0))
    assert exc.value.obstacle_ids == (3,)
    assert isinstance(exc.value, ValueError)
    with pytest.raises(ObstacleGeometryError, match="starts inside obstacle 3"):
        plan_detour(east_line, circle(3, (500.0, 10.0), 40.0, 10.0), s_from=490.0)
    with pytest.raises(ObstacleGeometryError, match="path ends inside obstacle 8's avoidance circle"):
        plan_detour(east_line, circle(8, (990.0, 0.0), 40.0, 10.0))
    with pytest.raises(ObstacleGeometryError, match="starts inside obstacle 3"):
        apply_detours(east_line, [circle(3, (20.0, 10.0), 40.0, 10.0)])


@pytest.mark.parametrize(
    "center, radius, safe_distance, field",
    [
        ((0.0, 0.0), 0.0, 10.0, "radius_m"),
        ((0.0, 0.0), 10.0, 0.0, "safe_distance_m"),
        ((0.0, 0.0), 10.0, -1.0, "safe_distance_m"),
        ((0.0, float("nan")), 10.0, 1.0, "center_m.1"),
        ((float("inf"), 0.0), 10.0, 1.0, "center_m.0"),
    ],
)
def test_obstacle_validation_names_the_field(center, radius, safe_distance, field) -> None:
    with pytest.raises(ValidationError) as info:
        circle(1, center, radius, safe_distance)
    assert [".".join(map(str, e["loc"])) for e in info.value.errors()] == [field]


def test_an_obstacle_holds_floats_and_its_avoidance_radius() -> None:
    ob = circle(1, (3, -4), 10, 2.5)  # ints become floats, as from a TOML file
    assert ob.center_m == (3.0, -4.0) and type(ob.center_m[0]) is float
    assert (ob.radius_m, ob.safe_distance_m, ob.avoid_radius) == (10.0, 2.5, 12.5)
    with pytest.raises(ValidationError, match="frozen"):
        ob.radius_m = 1.0  # type: ignore[misc]


# ---------------------------------------------------------------------- apply_detours
def test_overlapping_obstacles_raise_naming_both(east_line: VirtualPath) -> None:
    a = circle(7, (500.0, -50.0), 80.0, 20.0)
    b = circle(3, (600.0, 50.0), 80.0, 20.0)
    for order in ([a, b], [b, a]):
        with pytest.raises(ObstacleGeometryError, match="obstacles 3 and 7 overlap") as exc:
            apply_detours(east_line, order)
        assert exc.value.obstacle_ids == (3, 7)


def test_detour_arc_intruding_into_another_circle_raises(east_line: VirtualPath) -> None:
    a = circle(1, (500.0, -100.0), 100.0, 20.0)  # detour bulges up to y = +20
    b = circle(2, (500.0, 130.0), 100.0, 25.0)  # does not cut the line, but reaches y = 5
    assert plan_detour(east_line, b) is None
    with pytest.raises(ObstacleGeometryError, match="obstacles 1 and 2 overlap") as exc:
        apply_detours(east_line, [b, a])
    assert exc.value.obstacle_ids == (1, 2)


def test_separate_obstacles_get_two_detours_in_any_order(east_line: VirtualPath) -> None:
    a = circle(2, (700.0, 40.0), 80.0, 20.0)
    b = circle(1, (300.0, -50.0), 60.0, 20.0)
    new_ab, dets_ab = apply_detours(east_line, [a, b])
    new_ba, dets_ba = apply_detours(east_line, [b, a])
    assert new_ab == new_ba and dets_ab == dets_ba
    assert [d.obstacle_id for d in dets_ab] == [1, 2]  # order of the first cut along the path
    first, second = dets_ab
    assert first.s_arc_end < second.s_enter
    assert second.path == new_ab
    # the first detour is the one plan_detour gives on the original path
    single = plan_detour(east_line, b)
    assert single is not None
    assert first.s_enter == pytest.approx(single.s_enter) and first.arc == single.arc
    # each detour's s range is valid on the final path
    for det, ob in ((first, b), (second, a)):
        s = np.linspace(det.s_enter, det.s_arc_end, 25)
        np.testing.assert_allclose(
            np.linalg.norm(new_ab.position(s) - np.asarray(ob.center_m), axis=1), ob.avoid_radius, rtol=1e-9
        )
        assert path_clearance(new_ab, ob.center_m)[0] == pytest.approx(ob.avoid_radius)
    assert np.all(new_ab.joint_gaps() < 1e-6)
    np.testing.assert_allclose(new_ab.end, east_line.end, atol=1e-9)
    # non-cutting obstacles are ignored; duplicate ids are refused
    far = circle(5, (500.0, 900.0), 50.0, 10.0)
    assert apply_detours(east_line, [far, a, b])[0] == new_ab
    assert apply_detours(east_line, [far]) == (east_line, ())
    with pytest.raises(ValueError, match="unique"):
        apply_detours(east_line, [a, circle(2, (0.0, 500.0), 1.0, 1.0)])


def test_apply_detours_side_hints_and_s_from(east_line: VirtualPath) -> None:
    on_path = circle(1, (300.0, 0.0), 50.0, 10.0)
    beside = circle(2, (700.0, 30.0), 50.0, 10.0)
    new, dets = apply_detours(east_line, [on_path, beside], side_hints={1: (200.0, 20.0)})
    assert dets[0].arc.point_at(dets[0].arc.length / 2)[1] == pytest.approx(-60.0)
    new2, dets2 = apply_detours(east_line, [on_path, beside], s_from=500.0)
    assert [d.obstacle_id for d in dets2] == [2]


# ---------------------------------------------------------------------- tracker choice
def test_nearest_uav_uses_line_of_travel_not_euclidean_distance() -> None:
    obstacle = (500.0, 70.0)
    positions = {1: (100.0, 0.0), 2: (0.0, 60.0), 3: (50.0, -60.0)}  # UAV 1 is ahead
    headings = {1: 0.0, 2: 0.0, 3: 0.0}
    euclid = min(positions, key=lambda i: math.dist(positions[i], obstacle))
    assert euclid == 1
    assert nearest_uav_to_line_of_travel(obstacle, positions, headings) == 2
    # heading matters: UAV 3 flying straight at the obstacle
    h3 = math.atan2(70.0 + 60.0, 500.0 - 50.0)
    assert nearest_uav_to_line_of_travel(obstacle, positions, {1: 0.0, 2: 0.0, 3: h3}) == 3
    # ties go to the smaller id
    assert nearest_uav_to_line_of_travel((500.0, 0.0), {4: (0.0, 10.0), 2: (0.0, -10.0)}, {4: 0.0, 2: 0.0}) == 2
    with pytest.raises(ValueError, match="empty"):
        nearest_uav_to_line_of_travel(obstacle, {}, {})
    with pytest.raises(ValueError, match="no heading"):
        nearest_uav_to_line_of_travel(obstacle, positions, {1: 0.0})


# ---------------------------------------------------------------------- properties
coord = st.floats(-400.0, 400.0, allow_nan=False)


@st.composite
def polylines(draw: st.DrawFn, with_arcs: bool = False) -> VirtualPath:
    """Line-only paths with corners; with_arcs also mixes in tangent-continuous arcs."""
    x, y = draw(coord), draw(coord)
    heading = draw(st.floats(-math.pi, math.pi))
    segs: list[Segment] = []
    for _ in range(draw(st.integers(1, 4))):
        if with_arcs and draw(st.booleans()):
            sweep = draw(st.floats(0.1, 3.0)) * draw(st.sampled_from([-1.0, 1.0]))
            piece = ("arc", draw(st.floats(30.0, 600.0)), sweep)
            seg = VirtualPath.from_pieces((x, y), heading, [piece]).segments[0]
            x, y = seg.end
            heading = seg.end_heading
        else:
            seg = LineSegment((x, y), heading, draw(st.floats(20.0, 800.0)))
            x, y = seg.end
            heading += draw(st.floats(-2.5, 2.5))
        segs.append(seg)
    return VirtualPath(tuple(segs))


@st.composite
def obstacles_near(draw: st.DrawFn, path: VirtualPath, ident: int = 1) -> Obstacle:
    """Obstacles mostly placed so that their avoidance circle reaches the path."""
    radius, safe = draw(st.floats(5.0, 250.0)), draw(st.floats(0.0, 60.0, exclude_min=True))
    if draw(st.booleans()):
        return circle(ident, (draw(coord), draw(coord)), radius, safe)
    margin = min(1.3 * (radius + safe), 0.5 * path.length)  # mostly keep the ends outside
    s = margin + draw(st.floats(0.0, 1.0)) * (path.length - 2 * margin)
    normal = np.array([-math.sin(float(path.heading(s))), math.cos(float(path.heading(s)))])
    centre = path.position(s) + draw(st.floats(-1.2, 1.2)) * (radius + safe) * normal
    return circle(ident, (float(centre[0]), float(centre[1])), radius, safe)


@st.composite
def path_and_obstacles(
    draw: st.DrawFn, n: int, with_arcs: bool = False
) -> tuple[VirtualPath, list[Obstacle]]:
    path = draw(polylines(with_arcs))
    return path, [draw(obstacles_near(path, i + 1)) for i in range(n)]


@settings(max_examples=300, deadline=None)
@given(case=path_and_obstacles(1), hint=st.none() | st.tuples(coord, coord))
def test_property_detour_is_continuous_and_on_circle(
    case: tuple[VirtualPath, list[Obstacle]], hint: tuple[float, float] | None
) -> None:
    path, (ob,) = case
    check_single_detour(path, ob, hint)


def check_single_detour(path: VirtualPath, ob: Obstacle, hint: tuple[float, float] | None) -> None:
    try:
        det = plan_detour(path, ob, side_hint=hint)
    except ObstacleGeometryError:
        return
    cuts = circle_cuts(path, ob.center_m, ob.avoid_radius)
    if det is None:
        # no crossing: the path never gets (materially) inside the circle
        assert path_clearance(path, ob.center_m)[0] >= ob.avoid_radius - 1e-6
        return
    assume(det.s_exit - det.s_enter > 1e-3)
    assert det.s_enter in cuts and det.s_exit in cuts
    assert_detour_invariants(path, det, ob)


@settings(max_examples=200, deadline=None)
@given(case=path_and_obstacles(1, with_arcs=True), hint=st.none() | st.tuples(coord, coord))
def test_property_detour_on_paths_with_arcs(
    case: tuple[VirtualPath, list[Obstacle]], hint: tuple[float, float] | None
) -> None:
    path, (ob,) = case
    check_single_detour(path, ob, hint)


@settings(max_examples=200, deadline=None)
@given(case=path_and_obstacles(2))
def test_property_apply_detours_clears_all_circles(case: tuple[VirtualPath, list[Obstacle]]) -> None:
    path, (a, b) = case
    try:
        new, dets = apply_detours(path, [a, b])
    except ObstacleGeometryError:
        return
    assert apply_detours(path, [b, a]) == (new, dets)
    assert np.all(new.joint_gaps() < 1e-6)
    for ob in (a, b):
        assert path_clearance(new, ob.center_m)[0] >= ob.avoid_radius - 1e-6
    np.testing.assert_allclose(new.end, path.end, atol=1e-6)


# ---------------------------------------------------------------------- headings on detours
def test_on_a_detour_the_nominal_heading_is_the_replaced_paths(east_line: VirtualPath,
                                                              example_i: VirtualPath) -> None:
    """Two detours on a straight line east: on either arc the heading is the line's (0),
    everywhere else the detoured path's own; on Example I's first arc the replaced path's
    heading grows along the cut part as the arc's does."""
    a, b = circle(2, (700.0, 40.0), 80.0, 20.0), circle(1, (300.0, -50.0), 60.0, 20.0)
    path, detours = apply_detours(east_line, [a, b])
    spans = detour_headings(east_line, detours)
    assert [span.replaced for span in spans] == [east_line, detours[0].path]
    s = np.linspace(0.0, path.length, 2001)
    headings = path.heading(s)
    nominal = nominal_headings(headings, s, spans)
    on_arc = np.any([det.on_arc(s) for det in detours], axis=0)
    assert on_arc.any() and np.all(np.abs(headings[on_arc]) > 0.0)  # the arcs turn
    np.testing.assert_allclose(nominal[on_arc], 0.0, atol=1e-12)
    np.testing.assert_array_equal(nominal[~on_arc], headings[~on_arc])
    assert nominal_headings(headings, s, ()) is headings  # no detour: the same array
    # on a nominal arc (Example I's first turn, 1500 m .. 1500 + 500 pi / 2 m)
    ob = circle(3, (1850.0, 150.0), 60.0, 20.0)  # on the arc, 45 deg into the turn
    turned, (det,) = apply_detours(example_i, [ob])
    span, = detour_headings(example_i, (det,))
    inside = np.linspace(det.s_enter, det.s_arc_end, 50)
    got = nominal_headings(turned.heading(inside), inside, (span,))
    cut = np.linspace(det.s_enter, det.s_exit, 50)
    np.testing.assert_allclose(got, example_i.heading(cut), atol=1e-12)
    assert np.all(np.diff(got) > 0.0)  # the left turn of the path it replaced
