"""Tests for swarm_async.paths (virtual trajectories of lines and arcs)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_async.paths import ArcSegment, LineSegment, VirtualPath

DEG = math.pi / 180.0
EXAMPLE_I_PIECES = [
    ("line", 1500.0),
    ("arc", 500.0, 90 * DEG),
    ("line", 1200.0),
    ("arc", 500.0, -90 * DEG),
    ("line", 1500.0),
]


@pytest.fixture
def example_i() -> VirtualPath:
    return VirtualPath.from_pieces((0.0, 0.0), 0.0, EXAMPLE_I_PIECES)


@pytest.fixture
def wiggly() -> VirtualPath:
    """A path with a heading that wraps past +-pi and arcs of both signs."""
    return VirtualPath.from_pieces(
        (12.0, -7.0),
        2.5,
        [
            ("arc", 80.0, 200 * DEG),
            ("line", 50.0),
            ("arc", 30.0, -250 * DEG),
            ("arc", 120.0, 40 * DEG),
            ("line", 10.0),
        ],
    )


def test_example_i_end_point_and_heading(example_i: VirtualPath) -> None:
    # by hand: (1500,0) -> left quarter circle about (1500,500) -> (2000,500) heading north
    # -> (2000,1700) -> right quarter circle about (2500,1700) -> (2500,2200) heading east
    # -> (4000,2200)
    assert example_i.length == pytest.approx(1500 + 1200 + 1500 + 2 * 500 * math.pi / 2)
    np.testing.assert_allclose(example_i.end, (4000.0, 2200.0), atol=1e-9)
    assert example_i.end_heading == pytest.approx(0.0, abs=1e-12)
    seg_ends = [seg.end for seg in example_i.segments]
    np.testing.assert_allclose(
        seg_ends, [(1500, 0), (2000, 500), (2000, 1700), (2500, 2200), (4000, 2200)], atol=1e-9
    )
    assert example_i.segments[1].center == pytest.approx((1500.0, 500.0))
    assert example_i.segments[3].center == pytest.approx((2500.0, 1700.0))
    np.testing.assert_allclose(
        example_i.segment_starts, [0, 1500, 1500 + 250 * math.pi, 2700 + 250 * math.pi, 2700 + 500 * math.pi]
    )
    assert [seg.kind for seg in example_i.segments] == ["line", "arc", "line", "arc", "line"]


@pytest.mark.parametrize("path_name", ["example_i", "wiggly"])
def test_continuity_at_joints(path_name: str, request: pytest.FixtureRequest) -> None:
    path: VirtualPath = request.getfixturevalue(path_name)
    assert np.all(path.joint_gaps() < 1e-9)
    eps = 1e-7
    for s_j in path.segment_starts[1:]:
        before, after = path.position([s_j - eps, s_j + eps])
        assert np.linalg.norm(after - before) == pytest.approx(2 * eps, rel=1e-3, abs=1e-9)
        t_before, t_after = path.tangent([s_j - eps, s_j + eps])
        assert np.linalg.norm(t_after - t_before) < 1e-6
        h_before, h_after = path.heading([s_j - eps, s_j + eps])
        assert abs(h_after - h_before) < 1e-6  # unwrapped: no 2 pi jumps


@pytest.mark.parametrize("path_name", ["example_i", "wiggly"])
def test_arc_length_is_true_arc_length(path_name: str, request: pytest.FixtureRequest) -> None:
    path: VirtualPath = request.getfixturevalue(path_name)
    s = np.linspace(0.0, path.length, 200_001)
    chords = np.linalg.norm(np.diff(path.position(s), axis=0), axis=1)
    assert chords.sum() == pytest.approx(path.length, rel=1e-8)
    # and the parameter is arc length locally (unit speed)
    np.testing.assert_allclose(chords, s[1] - s[0], rtol=1e-6)


def test_tangent_is_derivative_of_position(wiggly: VirtualPath) -> None:
    s = np.linspace(0.5, wiggly.length - 0.5, 997)
    h = 1e-5
    numeric = (wiggly.position(s + h) - wiggly.position(s - h)) / (2 * h)
    np.testing.assert_allclose(numeric, wiggly.tangent(s), atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(wiggly.tangent(s), axis=-1), 1.0)


def test_left_arc_turns_left_right_arc_turns_right() -> None:
    left = VirtualPath.from_pieces((0, 0), 0.3, [("arc", 100.0, 60 * DEG)])
    right = VirtualPath.from_pieces((0, 0), 0.3, [("arc", 100.0, -60 * DEG)])
    assert left.end_heading == pytest.approx(0.3 + 60 * DEG)
    assert right.end_heading == pytest.approx(0.3 - 60 * DEG)
    t0 = np.array([math.cos(0.3), math.sin(0.3)])
    for path, sign in ((left, 1.0), (right, -1.0)):
        mid = path.position(path.length / 2)
        cross = t0[0] * mid[1] - t0[1] * mid[0]
        assert sign * cross > 0  # left of the initial direction for the left turn
        assert np.all(sign * np.diff(path.heading(np.linspace(0, path.length, 50))) > 0)
    # centre at distance r, to the left for a left turn
    c = np.array(left.segments[0].center)
    assert np.linalg.norm(c) == pytest.approx(100.0)
    assert t0[0] * c[1] - t0[1] * c[0] == pytest.approx(100.0)


def test_heading_unwrapped_beyond_pi(wiggly: VirtualPath) -> None:
    # 2.5 + 200 deg > pi: the heading is continuous, not wrapped
    assert wiggly.heading(wiggly.segment_starts[1]) == pytest.approx(2.5 + 200 * DEG)
    assert wiggly.end_heading == pytest.approx(2.5 + (200 - 250 + 40) * DEG)


def test_vectorised_shapes(example_i: VirtualPath) -> None:
    s = np.linspace(-100.0, example_i.length + 100.0, 400).reshape(40, 10)
    pos = example_i.position(s)
    assert pos.shape == (40, 10, 2)
    assert example_i.heading(s).shape == (40, 10)
    assert example_i.tangent(s).shape == (40, 10, 2)
    assert example_i.segment_index(s).shape == (40, 10)
    assert example_i.is_arc(s).dtype == np.bool_
    # element-wise equal to scalar evaluation
    for i, j in [(0, 0), (13, 7), (39, 9), (20, 3)]:
        np.testing.assert_allclose(pos[i, j], example_i.position(float(s[i, j])))
    assert example_i.position(10.0).shape == (2,)
    assert example_i.heading(10.0).shape == ()


def test_extrapolation_beyond_ends(example_i: VirtualPath) -> None:
    np.testing.assert_allclose(example_i.position(-250.0), (-250.0, 0.0), atol=1e-9)
    L = example_i.length
    np.testing.assert_allclose(example_i.position(L + 300.0), (4300.0, 2200.0), atol=1e-9)
    assert example_i.heading(-250.0) == pytest.approx(0.0)
    assert example_i.heading(L + 300.0) == pytest.approx(0.0, abs=1e-12)
    # a path ending on an arc extrapolates along the end tangent, not around the circle
    arc = VirtualPath.from_pieces((0, 0), 0.0, [("arc", 100.0, 90 * DEG)])
    np.testing.assert_allclose(arc.end, (100.0, 100.0), atol=1e-9)
    np.testing.assert_allclose(arc.position(arc.length + 50.0), (100.0, 150.0), atol=1e-9)
    np.testing.assert_allclose(arc.position(-50.0), (-50.0, 0.0), atol=1e-9)
    assert arc.heading(arc.length + 50.0) == pytest.approx(90 * DEG)
    assert not arc.is_arc(-1.0) and not arc.is_arc(arc.length + 1.0) and arc.is_arc(1.0)


def test_segment_index_and_is_arc(example_i: VirtualPath) -> None:
    starts = example_i.segment_starts
    s = np.array([-5.0, 0.0, 10.0, starts[1], starts[1] + 1, starts[2] + 1, starts[3] + 1, starts[4] + 1, 1e9])
    assert example_i.segment_index(s).tolist() == [0, 0, 0, 1, 1, 2, 3, 4, 4]
    assert example_i.is_arc(s).tolist() == [False, False, False, True, True, False, True, False, False]


@pytest.mark.parametrize("path_name", ["example_i", "wiggly"])
def test_project_inverts_position(path_name: str, request: pytest.FixtureRequest) -> None:
    path: VirtualPath = request.getfixturevalue(path_name)
    rng = np.random.default_rng(1234)
    for s in rng.uniform(0.0, path.length, 300):
        p = path.position(s)
        assert path.project(p) == pytest.approx(s, abs=1e-6)
        assert path.project(p, s_hint=s + rng.normal(0, 1.0)) == pytest.approx(s, abs=1e-6)


def test_project_offset_points_and_extrapolation(example_i: VirtualPath) -> None:
    # 30 m to the side of the first line
    assert example_i.project((700.0, 30.0)) == pytest.approx(700.0)
    # radially outside the first arc at 45 degrees
    ang = -math.pi / 2 + math.pi / 4
    q = np.array([1500.0, 500.0]) + 560.0 * np.array([math.cos(ang), math.sin(ang)])
    assert example_i.project(q) == pytest.approx(1500.0 + 500.0 * math.pi / 4)
    # behind the start / past the end
    assert example_i.project((-40.0, 5.0)) == pytest.approx(-40.0)
    assert example_i.project((-40.0, 5.0), extrapolate=False) == 0.0
    assert example_i.project((4100.0, 2190.0)) == pytest.approx(example_i.length + 100.0)


def test_project_hint_selects_branch_on_self_approaching_path() -> None:
    # hairpin: east 1000 m, U-turn of radius 50 m, west 1000 m; branches are 100 m apart
    path = VirtualPath.from_pieces((0, 0), 0.0, [("line", 1000.0), ("arc", 50.0, math.pi), ("line", 1000.0)])
    s_back = 1000.0 + 50.0 * math.pi
    p = (400.0, 60.0)  # nearer the return branch (y = 100) than the outbound one (y = 0)
    assert path.project(p) == pytest.approx(s_back + 600.0)
    assert path.project(p, s_hint=390.0) == pytest.approx(400.0)
    assert path.project(p, s_hint=s_back + 610.0) == pytest.approx(s_back + 600.0)


def test_replace_between_keeps_prefix_and_splices_continuously(example_i: VirtualPath) -> None:
    s_a, s_b = 1200.0, 1500.0 + 500.0 * math.pi / 4  # from the first line into the first arc
    a = example_i.position(s_a)
    b = example_i.position(s_b)
    chord = b - a
    repl = LineSegment(tuple(a), math.atan2(chord[1], chord[0]), float(np.linalg.norm(chord)))
    new = example_i.replace_between(s_a, s_b, [repl])
    s_pre = np.linspace(0.0, s_a, 101)
    np.testing.assert_allclose(new.position(s_pre), example_i.position(s_pre), atol=1e-9)
    assert np.all(new.joint_gaps() < 1e-9)
    shift = repl.length - (s_b - s_a)
    assert new.length == pytest.approx(example_i.length + shift)
    s_post = np.linspace(s_b, example_i.length, 101)
    np.testing.assert_allclose(new.position(s_post + shift), example_i.position(s_post), atol=1e-8)
    eps = 1e-7
    for s_j in (s_a, s_a + repl.length):
        before, after = new.position([s_j - eps, s_j + eps])
        assert np.linalg.norm(after - before) < 1e-5
    # the arc was split: its remaining part is an arc on the same circle
    tail = new.segments[2]
    assert isinstance(tail, ArcSegment) and tail.center == example_i.segments[1].center
    assert tail.length == pytest.approx(500.0 * math.pi / 4)


def test_replace_between_within_one_segment_and_at_joints(example_i: VirtualPath) -> None:
    a = example_i.position(100.0)
    new = example_i.replace_between(100.0, 300.0, [LineSegment(tuple(a), 0.0, 200.0)])
    np.testing.assert_allclose(new.position(np.linspace(0, new.length, 777)), example_i.position(np.linspace(0, example_i.length, 777)), atol=1e-8)
    # cut exactly at joints: no zero-length pieces
    j1, j2 = example_i.segment_starts[1], example_i.segment_starts[2]
    new2 = example_i.replace_between(j1, j2, [LineSegment((1500.0, 0.0), math.atan2(500, 500), math.hypot(500, 500))])
    assert len(new2.segments) == 5
    assert all(seg.length > 1e-6 for seg in new2.segments)
    assert np.all(new2.joint_gaps() < 1e-9)


def test_replace_between_bad_input(example_i: VirtualPath) -> None:
    with pytest.raises(ValueError, match="s_a <= s_b"):
        example_i.replace_between(500.0, 100.0, [])
    with pytest.raises(ValueError, match="s_a <= s_b"):
        example_i.replace_between(-10.0, 100.0, [])
    with pytest.raises(ValueError, match="expected LineSegment or ArcSegment"):
        example_i.replace_between(10.0, 100.0, [("line", 5.0)])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="empty path"):
        example_i.replace_between(0.0, example_i.length, [])


def test_sample_includes_both_ends(example_i: VirtualPath) -> None:
    rows = example_i.sample(5.0)
    assert rows.shape[1] == 3
    assert rows[0, 0] == 0.0 and rows[-1, 0] == pytest.approx(example_i.length)
    np.testing.assert_allclose(rows[0, 1:], (0.0, 0.0))
    np.testing.assert_allclose(rows[-1, 1:], (4000.0, 2200.0), atol=1e-9)
    assert np.all(np.diff(rows[:, 0]) <= 5.0 + 1e-9)
    np.testing.assert_allclose(rows[:, 1:], example_i.position(rows[:, 0]))
    short = VirtualPath.from_pieces((0, 0), 0, [("line", 2.0)]).sample(5.0)
    assert short.shape == (2, 3)
    with pytest.raises(ValueError, match="spacing"):
        example_i.sample(0.0)


@pytest.mark.parametrize(
    ("pieces", "match"),
    [
        ([("line", 0.0)], "line length must be > 0"),
        ([("line", -5.0)], "line length must be > 0"),
        ([("arc", 0.0, 1.0)], "arc radius must be > 0"),
        ([("arc", -3.0, 1.0)], "arc radius must be > 0"),
        ([("arc", 100.0, 0.0)], "sweep must be non-zero"),
        ([("spiral", 100.0)], "unknown piece kind 'spiral'"),
        ([("line", 10.0, 3.0)], "a line piece is"),
        ([("arc", 10.0)], "an arc piece is"),
        ([("line", float("nan"))], "finite"),
        ([], "at least one piece"),
    ],
)
def test_from_pieces_bad_input(pieces: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        VirtualPath.from_pieces((0.0, 0.0), 0.0, pieces)


def test_segment_constructors_validate() -> None:
    with pytest.raises(ValueError, match="line length must be > 0"):
        LineSegment((0, 0), 0.0, 0.0)
    with pytest.raises(ValueError, match="arc radius must be > 0"):
        ArcSegment((0, 0), 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="non-zero"):
        ArcSegment((0, 0), 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="pair"):
        LineSegment((0, 0, 0), 0.0, 1.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="at least one segment"):
        VirtualPath(())


def test_segment_geometry() -> None:
    arc = ArcSegment((10.0, 0.0), 10.0, math.pi, -math.pi / 2)  # from the origin, clockwise
    assert arc.length == pytest.approx(5 * math.pi)
    np.testing.assert_allclose(arc.start, (0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(arc.end, (10.0, 10.0), atol=1e-12)
    assert arc.start_heading == pytest.approx(math.pi / 2)
    assert arc.end_heading == pytest.approx(0.0)
    u = np.linspace(0, arc.length, 7)
    assert arc.point_at(u).shape == (7, 2) and arc.heading_at(u).shape == (7,)
    line = LineSegment((1.0, 2.0), math.pi / 2, 3.0)
    np.testing.assert_allclose(line.end, (1.0, 5.0), atol=1e-12)
    assert line.end_heading == line.heading
    # frozen, hashable, and equal by value
    assert hash(line) == hash(LineSegment((1.0, 2.0), math.pi / 2, 3.0))
    with pytest.raises(AttributeError):
        line.length = 4.0  # type: ignore[misc]
