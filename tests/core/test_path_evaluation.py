"""The compiled path evaluation (VirtualPath.evaluate) repeats the segments' own numpy
arithmetic exactly: same positions and headings bit for bit, on every segment, at the joints
and on the straight extrapolations beyond the ends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_async.paths import ArcSegment, LineSegment, VirtualPath

PATHS = {
    "line-arc-line": VirtualPath.from_pieces(
        (10.0, -5.0), 0.3, [("line", 500.0), ("arc", 200.0, math.pi / 2), ("line", 300.0)]),
    "s-bend": VirtualPath.from_pieces(
        (0.0, 0.0), 0.0, [("arc", 150.0, -1.2), ("arc", 90.0, 2.5), ("line", 40.0)]),
    "full-turns": VirtualPath.from_pieces((0.0, 0.0), -2.0, [("arc", 50.0, 7.0), ("line", 10.0)]),
    # a detour-like chain with a corner (segments not tangent-continuous)
    "cornered": VirtualPath((LineSegment((0.0, 0.0), 0.0, 100.0),
                             ArcSegment((100.0, 60.0), 60.0, -math.pi / 2, 1.0),
                             LineSegment((140.0, 30.0), 2.0, 80.0))),
}


def by_segment(path: VirtualPath, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and headings from each segment's own point_at / heading_at."""
    starts, length = path.segment_starts, path.length
    positions, headings = np.empty(s.shape + (2,)), np.empty(s.shape)
    offsets = path._heading_offsets
    for i, si in enumerate(s):
        if si < 0.0:
            h = path.start_heading
            positions[i] = np.asarray(path.start) + si * np.array([math.cos(h), math.sin(h)])
        elif si > length:
            h = path.end_heading
            positions[i] = np.asarray(path.end) + (si - length) * np.array([math.cos(h), math.sin(h)])
        clipped = min(max(si, 0.0), length)
        for point, target in ((si, None), (clipped, "heading")):
            k = int(np.clip(np.searchsorted(starts, point, side="right") - 1, 0, len(starts) - 1))
            seg, u = path.segments[k], point - starts[k]
            if target is None and 0.0 <= si <= length:
                positions[i] = seg.point_at(np.array([u]))[0]
            elif target == "heading":
                headings[i] = seg.heading_at(np.array([u]))[0] + offsets[k]
    return positions, headings


@pytest.mark.parametrize("name", sorted(PATHS))
def test_compiled_evaluation_equals_the_segments_own_arithmetic(name: str) -> None:
    path = PATHS[name]
    rng = np.random.default_rng(len(name))
    s = np.concatenate([rng.uniform(-100.0, path.length + 100.0, 400), path.segment_starts,
                        [0.0, path.length, -1e-12, path.length + 1e-9]])
    positions, headings, on_arc = path.evaluate(s)
    want_positions, want_headings = by_segment(path, s)
    assert positions.tobytes() == want_positions.tobytes()
    assert headings.tobytes() == want_headings.tobytes()
    kinds = np.array([seg.kind == "arc" for seg in path.segments])
    index = np.clip(np.searchsorted(path.segment_starts, s, side="right") - 1, 0, len(kinds) - 1)
    assert on_arc.tolist() == (kinds[index] & (s >= 0.0) & (s <= path.length)).tolist()


def test_evaluate_keeps_the_shape_of_its_argument() -> None:
    path = PATHS["line-arc-line"]
    assert path.position(3.0).shape == (2,)
    assert path.heading(3.0).shape == ()
    assert path.position(np.zeros((3, 4))).shape == (3, 4, 2)
    assert path.is_arc(np.zeros((2, 5))).shape == (2, 5)
    assert path.position(np.zeros(0)).shape == (0, 2)
