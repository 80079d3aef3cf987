"""Virtual trajectories made of straight lines and circular arcs.

Units are SI throughout: metres for positions, lengths and radii, radians for angles.
Angles are measured counter-clockwise from east (the +x axis).

A :class:`VirtualPath` is parameterised by arc length ``s`` (m). Every evaluation method
is vectorised over arrays of ``s``: the only Python loop is over segments, never over
points. Beyond its ends the path is extrapolated straight along its first/last tangent,
so a virtual target that runs past the end keeps moving in a straight line.

The heading returned by :meth:`VirtualPath.heading` is *unwrapped*: it is continuous
along the path (a left turn of 90 deg followed by a right turn of 90 deg goes
0 -> pi/2 -> 0, never jumps by 2 pi), so differences of headings are meaningful.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Literal, TypeAlias

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LineSegment",
    "ArcSegment",
    "Segment",
    "VirtualPath",
]

TWO_PI = 2.0 * math.pi
#: Pieces shorter than this (m) are dropped when a path is split.
EPS_LENGTH = 1e-9


def _as_point(value: object, name: str) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a pair of numbers (x, y) in m, got {value!r}") from exc
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite pair of numbers (x, y) in m, got {value!r}")
    return (float(arr[0]), float(arr[1]))


def _as_finite(value: object, name: str) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


@dataclass(frozen=True)
class LineSegment:
    """Straight segment from ``start`` (m) along ``heading`` (rad) for ``length`` (m > 0)."""

    start: tuple[float, float]
    heading: float
    length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _as_point(self.start, "line start"))
        object.__setattr__(self, "heading", _as_finite(self.heading, "line heading"))
        length = _as_finite(self.length, "line length")
        if length <= 0.0:
            raise ValueError(f"line length must be > 0 m, got {length!r}")
        object.__setattr__(self, "length", length)

    @property
    def kind(self) -> Literal["line"]:
        return "line"

    @property
    def start_heading(self) -> float:
        """Tangent angle at the start (rad)."""
        return self.heading

    @property
    def end_heading(self) -> float:
        """Tangent angle at the end (rad)."""
        return self.heading

    @property
    def direction(self) -> NDArray[np.float64]:
        """Unit direction vector, shape (2,)."""
        return np.array([math.cos(self.heading), math.sin(self.heading)])

    @property
    def end(self) -> tuple[float, float]:
        """End point (x, y), m."""
        x, y = self.point_at(self.length)
        return (float(x), float(y))

    def point_at(self, u: ArrayLike) -> NDArray[np.float64]:
        """Point at local arc length ``u`` (m); shape ``u.shape + (2,)``. Extrapolates straight."""
        u = np.asarray(u, dtype=float)
        return np.asarray(self.start) + u[..., None] * self.direction

    def heading_at(self, u: ArrayLike) -> NDArray[np.float64]:
        """Tangent angle at local arc length ``u`` (rad), same shape as ``u``."""
        return np.full(np.shape(u), self.heading, dtype=float)

    def sub(self, u0: float, u1: float) -> LineSegment:
        """The part of this segment between local arc lengths ``u0 < u1`` (m)."""
        if u0 <= EPS_LENGTH and u1 >= self.length - EPS_LENGTH:
            return self
        x, y = self.point_at(u0)
        return LineSegment((float(x), float(y)), self.heading, u1 - u0)


@dataclass(frozen=True)
class ArcSegment:
    """Circular arc about ``center`` (m) of ``radius`` (m > 0).

    ``start_angle`` is the polar angle (rad) of the start point about the centre and
    ``sweep`` the signed swept angle (rad, non-zero): positive = counter-clockwise
    (left turn), negative = clockwise (right turn). Length = radius * |sweep|.
    """

    center: tuple[float, float]
    radius: float
    start_angle: float
    sweep: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _as_point(self.center, "arc center"))
        radius = _as_finite(self.radius, "arc radius")
        if radius <= 0.0:
            raise ValueError(f"arc radius must be > 0 m, got {radius!r}")
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "start_angle", _as_finite(self.start_angle, "arc start_angle"))
        sweep = _as_finite(self.sweep, "arc sweep")
        if sweep == 0.0:
            raise ValueError("arc sweep must be non-zero (rad; + = left/CCW, - = right/CW)")
        object.__setattr__(self, "sweep", sweep)

    @property
    def kind(self) -> Literal["arc"]:
        return "arc"

    @property
    def turn(self) -> float:
        """+1.0 for a left (CCW) turn, -1.0 for a right (CW) turn."""
        return 1.0 if self.sweep > 0 else -1.0

    @property
    def length(self) -> float:
        """Arc length, m."""
        return self.radius * abs(self.sweep)

    @property
    def start_heading(self) -> float:
        """Tangent angle at the start (rad)."""
        return self.start_angle + self.turn * (math.pi / 2.0)

    @property
    def end_heading(self) -> float:
        """Tangent angle at the end (rad) = start_heading + sweep."""
        return self.start_heading + self.sweep

    @property
    def start(self) -> tuple[float, float]:
        """Start point (x, y), m."""
        x, y = self.point_at(0.0)
        return (float(x), float(y))

    @property
    def end(self) -> tuple[float, float]:
        """End point (x, y), m."""
        x, y = self.point_at(self.length)
        return (float(x), float(y))

    def angle_at(self, u: ArrayLike) -> NDArray[np.float64]:
        """Polar angle about the centre (rad) at local arc length ``u`` (m)."""
        return self.start_angle + self.turn * np.asarray(u, dtype=float) / self.radius

    def point_at(self, u: ArrayLike) -> NDArray[np.float64]:
        """Point at local arc length ``u`` (m); shape ``u.shape + (2,)``. Continues on the circle."""
        ang = self.angle_at(u)
        return np.asarray(self.center) + self.radius * np.stack((np.cos(ang), np.sin(ang)), axis=-1)

    def heading_at(self, u: ArrayLike) -> NDArray[np.float64]:
        """Tangent angle at local arc length ``u`` (rad), same shape as ``u``."""
        return self.start_heading + self.turn * np.asarray(u, dtype=float) / self.radius

    def sub(self, u0: float, u1: float) -> ArcSegment:
        """The part of this arc between local arc lengths ``u0 < u1`` (m)."""
        if u0 <= EPS_LENGTH and u1 >= self.length - EPS_LENGTH:
            return self
        return ArcSegment(
            self.center,
            self.radius,
            self.start_angle + self.turn * u0 / self.radius,
            self.turn * (u1 - u0) / self.radius,
        )


Segment: TypeAlias = LineSegment | ArcSegment

#: columns of a path's segment table (:attr:`VirtualPath.table`), one row per segment
_KIND, _START_S, _X0, _Y0, _HEADING, _CX, _CY, _RADIUS, _ANGLE0, _TURN, _OFFSET = range(11)
_TABLE_COLUMNS = 11


@njit(cache=True, nogil=True, inline="always")
def _segment_of(starts: NDArray[np.float64], s: float) -> int:
    """Index of the segment holding ``s`` (the later one at a joint; clipped), as
    ``searchsorted(starts, s, "right") - 1`` does (NaN: the last segment)."""
    n: int = starts.shape[0]
    if s != s:
        return n - 1
    lo: int = 0
    hi: int = n  # first index with starts[index] > s
    while lo < hi:
        mid = (lo + hi) // 2
        if starts[mid] <= s:
            lo = mid + 1
        else:
            hi = mid
    return min(max(lo - 1, 0), n - 1)


@njit(cache=True)  # holds the GIL: microseconds, less than giving it away and waiting for it
def _evaluate_path(
    table: NDArray[np.float64], ends: NDArray[np.float64], s: NDArray[np.float64],
    positions: NDArray[np.float64], headings: NDArray[np.float64], on_arc: NDArray[np.bool_],
) -> None:
    """Positions (n, 2), unwrapped headings (n,) and on-arc flags (n,) at arc lengths ``s``:
    the arithmetic of the segments' ``point_at`` / ``heading_at``, operation for operation
    (so the numbers are those of the numpy form), straight beyond the ends.

    ``ends``: length, start x, y, start heading, end x, y, end heading.
    """
    starts = table[:, _START_S]
    length = ends[0]
    for i in range(s.shape[0]):
        x, y, heading, arc = _point_on_path(table, ends, starts, length, s[i])
        positions[i, 0] = x
        positions[i, 1] = y
        headings[i] = heading
        on_arc[i] = arc


@njit(cache=True)
def _evaluate_path_at(table: NDArray[np.float64], ends: NDArray[np.float64],
                      s: float) -> tuple[float, float, float, bool]:
    """:func:`_evaluate_path` at one arc length ``s`` (m): x, y (m), the unwrapped heading
    (rad) and the on-arc flag, the same numbers."""
    return _point_on_path(table, ends, table[:, _START_S], ends[0], s)


@njit(cache=True, inline="always")
def _point_on_path(table: NDArray[np.float64], ends: NDArray[np.float64],
                   starts: NDArray[np.float64], length: float,
                   si: float) -> tuple[float, float, float, bool]:
    """Position x, y (m), unwrapped heading (rad) and on-arc flag at arc length ``si``
    (m): the arithmetic of :func:`_evaluate_path` for one point."""
    k = _segment_of(starts, si)
    u = si - table[k, _START_S]
    arc = table[k, _KIND] == 1.0
    if si < 0.0:
        x = ends[1] + si * math.cos(ends[3])
        y = ends[2] + si * math.sin(ends[3])
    elif si > length:
        x = ends[4] + (si - length) * math.cos(ends[6])
        y = ends[5] + (si - length) * math.sin(ends[6])
    elif arc:
        angle = table[k, _ANGLE0] + table[k, _TURN] * u / table[k, _RADIUS]
        x = table[k, _CX] + table[k, _RADIUS] * math.cos(angle)
        y = table[k, _CY] + table[k, _RADIUS] * math.sin(angle)
    else:
        x = table[k, _X0] + u * math.cos(table[k, _HEADING])
        y = table[k, _Y0] + u * math.sin(table[k, _HEADING])
    on_arc = arc and 0.0 <= si <= length
    # the heading is constant beyond the ends: evaluated at s clipped to [0, length]
    sc = min(max(si, 0.0), length)
    kc = _segment_of(starts, sc)
    uc = sc - table[kc, _START_S]
    if table[kc, _KIND] == 1.0:
        heading = (table[kc, _HEADING] + table[kc, _TURN] * uc / table[kc, _RADIUS]
                   + table[kc, _OFFSET])
    else:
        heading = table[kc, _HEADING] + table[kc, _OFFSET]
    return x, y, heading, on_arc


@dataclass(frozen=True)
class VirtualPath:
    """A chain of line and arc segments, parameterised by arc length ``s`` (m).

    Segments are expected to join end to start (use :meth:`from_pieces` for a
    tangent-continuous chain); this is not enforced, so detours may introduce corners
    (see :meth:`joint_gaps`).
    """

    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        segs = tuple(self.segments)
        if not segs:
            raise ValueError("a VirtualPath needs at least one segment")
        for k, seg in enumerate(segs):
            if not isinstance(seg, (LineSegment, ArcSegment)):
                raise ValueError(f"segment {k} is {type(seg).__name__}, expected LineSegment or ArcSegment")
        object.__setattr__(self, "segments", segs)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_pieces(
        cls,
        start: tuple[float, float],
        heading: float,
        pieces: Sequence[tuple[str, float] | tuple[str, float, float]],
    ) -> VirtualPath:
        """Build a tangent-continuous path from ``start`` (m) with initial ``heading`` (rad).

        Pieces: ``("line", length_m)`` and ``("arc", radius_m, signed_sweep_rad)``
        (+ sweep = left/CCW). Each piece starts where the previous one ends, with the
        same heading.
        """
        pos = _as_point(start, "path start")
        psi = _as_finite(heading, "path heading")
        if len(pieces) == 0:
            raise ValueError("a VirtualPath needs at least one piece")
        segs: list[Segment] = []
        for k, piece in enumerate(pieces):
            if not isinstance(piece, (tuple, list)) or len(piece) == 0:
                raise ValueError(f"piece {k} must be ('line', length) or ('arc', radius, sweep), got {piece!r}")
            kind = piece[0]
            seg: Segment
            if kind == "line":
                if len(piece) != 2:
                    raise ValueError(f"piece {k}: a line piece is ('line', length_m), got {piece!r}")
                seg = LineSegment(pos, psi, piece[1])
            elif kind == "arc":
                if len(piece) != 3:
                    raise ValueError(f"piece {k}: an arc piece is ('arc', radius_m, sweep_rad), got {piece!r}")
                radius = _as_finite(piece[1], f"piece {k} arc radius")
                sweep = _as_finite(piece[2], f"piece {k} arc sweep")
                if radius <= 0.0:
                    raise ValueError(f"piece {k}: arc radius must be > 0 m, got {radius!r}")
                if sweep == 0.0:
                    raise ValueError(f"piece {k}: arc sweep must be non-zero (rad), got {sweep!r}")
                turn = 1.0 if sweep > 0 else -1.0
                # centre lies to the left of travel for a left turn, to the right for a right turn
                cx = pos[0] - turn * radius * math.sin(psi)
                cy = pos[1] + turn * radius * math.cos(psi)
                seg = ArcSegment((cx, cy), radius, psi - turn * math.pi / 2.0, sweep)
            else:
                raise ValueError(f"piece {k}: unknown piece kind {kind!r} (expected 'line' or 'arc')")
            segs.append(seg)
            pos = seg.end
            psi = seg.end_heading
        return cls(tuple(segs))

    # ------------------------------------------------------------------ cached tables
    @cached_property
    def _lengths(self) -> NDArray[np.float64]:
        return np.array([seg.length for seg in self.segments], dtype=float)

    @cached_property
    def segment_starts(self) -> NDArray[np.float64]:
        """Cumulative arc length (m) at the start of each segment, shape (n_segments,)."""
        starts = np.zeros(len(self.segments))
        starts[1:] = np.cumsum(self._lengths)[:-1]
        starts.flags.writeable = False
        return starts

    @cached_property
    def length(self) -> float:
        """Total arc length, m."""
        return float(np.sum(self._lengths))

    @cached_property
    def _heading_offsets(self) -> NDArray[np.float64]:
        """Per-segment multiples of 2 pi making the heading continuous along the path."""
        offsets = np.zeros(len(self.segments))
        prev_end = self.segments[0].start_heading
        for k, seg in enumerate(self.segments):
            off = TWO_PI * round((prev_end - seg.start_heading) / TWO_PI)
            offsets[k] = off
            prev_end = seg.end_heading + off
        return offsets

    @cached_property
    def _is_arc_table(self) -> NDArray[np.bool_]:
        return np.array([seg.kind == "arc" for seg in self.segments], dtype=bool)

    @property
    def start(self) -> tuple[float, float]:
        """Start point (x, y), m."""
        seg = self.segments[0]
        x, y = seg.point_at(0.0)
        return (float(x), float(y))

    @property
    def end(self) -> tuple[float, float]:
        """End point (x, y), m."""
        return self.segments[-1].end

    @property
    def start_heading(self) -> float:
        """Tangent angle at s = 0 (rad)."""
        return float(self.segments[0].start_heading + self._heading_offsets[0])

    @property
    def end_heading(self) -> float:
        """Tangent angle at s = length (rad), unwrapped along the path."""
        return float(self.segments[-1].end_heading + self._heading_offsets[-1])

    # ------------------------------------------------------------------ evaluation
    def segment_index(self, s: ArrayLike) -> NDArray[np.intp]:
        """Index of the segment containing ``s`` (m), clipped to valid segments.

        At a joint the later segment is returned.
        """
        s = np.asarray(s, dtype=float)
        idx = np.searchsorted(self.segment_starts, s, side="right") - 1
        return np.clip(idx, 0, len(self.segments) - 1)

    def _locate(self, s: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64]]:
        s_arr = np.asarray(s, dtype=float)
        idx = self.segment_index(s_arr)
        u = s_arr - self.segment_starts[idx]
        return s_arr, idx, u

    @cached_property
    def table(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The compiled evaluator's form of the path: one row per segment (kind 0 line /
        1 arc, start s, line start x y, heading (line; arc: its start heading), arc centre x
        y, radius, start angle, turn, heading offset) and the ends (length, start x y,
        start heading, end x y, end heading). Every value is the segment's own Python
        float, so the compiled arithmetic repeats the numpy form's exactly."""
        rows = np.zeros((len(self.segments), _TABLE_COLUMNS))
        for k, seg in enumerate(self.segments):
            row = rows[k]
            row[_START_S] = self.segment_starts[k]
            row[_OFFSET] = self._heading_offsets[k]
            if isinstance(seg, LineSegment):
                row[_X0], row[_Y0] = seg.start
                row[_HEADING] = seg.heading
            else:
                row[_KIND] = 1.0
                row[_HEADING] = seg.start_heading
                row[_CX], row[_CY] = seg.center
                row[_RADIUS], row[_ANGLE0], row[_TURN] = seg.radius, seg.start_angle, seg.turn
        start, end = self.start, self.end
        ends = np.array([self.length, start[0], start[1], self.start_heading,
                         end[0], end[1], self.end_heading])
        rows.flags.writeable = False
        ends.flags.writeable = False
        return rows, ends

    def evaluate(
        self, s: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Position (``s.shape + (2,)``, m), heading (``s.shape``, rad) and on-arc flag
        (``s.shape``) at arc lengths ``s`` (m), in one compiled pass."""
        s_arr = np.asarray(s, dtype=float)
        flat = np.ascontiguousarray(s_arr.reshape(-1))
        n = flat.shape[0]
        positions = np.empty((n, 2))
        headings = np.empty(n)
        on_arc = np.empty(n, dtype=np.bool_)
        table, ends = self.table
        _evaluate_path(table, ends, flat, positions, headings, on_arc)
        return (positions.reshape(s_arr.shape + (2,)), headings.reshape(s_arr.shape),
                on_arc.reshape(s_arr.shape))

    def at(self, s: float) -> tuple[float, float, float, bool]:
        """Position x, y (m), heading (rad, unwrapped) and on-arc flag at one arc length
        ``s`` (m), as Python values: :meth:`evaluate`'s numbers for a scalar, without its
        arrays (a few microseconds less a call on the tick path)."""
        table, ends = self.table
        return _evaluate_path_at(table, ends, float(s))

    def position(self, s: ArrayLike) -> NDArray[np.float64]:
        """Position (m) at arc length ``s``; shape ``s.shape + (2,)``.

        ``s < 0`` and ``s > length`` extrapolate straight along the first/last tangent.
        """
        return self.evaluate(s)[0]

    def heading(self, s: ArrayLike) -> NDArray[np.float64]:
        """Tangent angle psi(s) (rad, unwrapped along the path); constant beyond the ends."""
        return self.evaluate(s)[1]

    def tangent(self, s: ArrayLike) -> NDArray[np.float64]:
        """Unit tangent vector at ``s`` (m); shape ``s.shape + (2,)``."""
        psi = self.heading(s)
        return np.stack((np.cos(psi), np.sin(psi)), axis=-1)

    def is_arc(self, s: ArrayLike) -> NDArray[np.bool_]:
        """True where ``s`` (m) lies on an arc segment (False on the straight extrapolations)."""
        return self.evaluate(s)[2]

    def joint_gaps(self) -> NDArray[np.float64]:
        """Distance (m) between each segment's end and the next one's start, shape (n-1,)."""
        gaps = [
            math.dist(a.end, b.point_at(0.0).tolist()) for a, b in zip(self.segments[:-1], self.segments[1:])
        ]
        return np.array(gaps, dtype=float)

    # ------------------------------------------------------------------ projection
    def _critical_points(self, p: NDArray[np.float64]) -> list[float]:
        """Arc lengths where the distance to ``p`` is stationary (min or max) or non-smooth."""
        cands: list[float] = [float(x) for x in self.segment_starts] + [self.length]
        starts = self.segment_starts
        for k, seg in enumerate(self.segments):
            s0 = float(starts[k])
            if isinstance(seg, LineSegment):
                u = float(np.dot(p - np.asarray(seg.start), seg.direction))
                if 0.0 < u < seg.length:
                    cands.append(s0 + u)
            else:
                rel = p - np.asarray(seg.center)
                if float(np.hypot(rel[0], rel[1])) <= 1e-12 * max(1.0, seg.radius):
                    continue  # at the centre: every arc point is equally far
                phi = math.atan2(rel[1], rel[0])
                for alpha in (phi, phi + math.pi):  # nearest and farthest point on the circle
                    u = seg.radius * ((seg.turn * (alpha - seg.start_angle)) % TWO_PI)
                    while u < seg.length:
                        if u > 0.0:
                            cands.append(s0 + u)
                        u += TWO_PI * seg.radius
        # straight extrapolations beyond the ends
        t0 = self.tangent(0.0)
        u0 = float(np.dot(p - np.asarray(self.start), t0))
        if u0 < 0.0:
            cands.append(u0)
        t1 = self.tangent(self.length)
        u1 = float(np.dot(p - np.asarray(self.end), t1))
        if u1 > 0.0:
            cands.append(self.length + u1)
        return cands

    def project(
        self,
        point: ArrayLike,
        s_hint: float | None = None,
        *,
        extrapolate: bool = True,
    ) -> float:
        """Arc length (m) of the point of the path nearest to ``point`` (x, y in m).

        Without ``s_hint`` the global nearest point is returned (ties: smallest s).
        With ``s_hint`` the distance is descended from ``s_hint`` along the path and the
        local minimum of that basin is returned — on paths that come back near themselves
        this keeps a tracker on its own branch. With ``extrapolate`` (default) the straight
        continuations beyond the ends count, so the result may be < 0 or > length.
        """
        p = np.asarray(point, dtype=float)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"point must be a finite (x, y) pair in m, got {point!r}")
        cands = np.unique(np.array(self._critical_points(p)))
        if not extrapolate:
            cands = cands[(cands >= 0.0) & (cands <= self.length)]
        d = np.linalg.norm(self.position(cands) - p, axis=-1)
        if s_hint is None:
            return float(cands[int(np.argmin(d))])
        hint = float(np.clip(_as_finite(s_hint, "s_hint"), cands[0], cands[-1]))
        # d is monotone between consecutive candidates: start from the lower end of the
        # interval holding the hint and walk downhill through the candidates.
        k = int(np.searchsorted(cands, hint))
        if k == 0:
            j = 0
        elif k >= len(cands):
            j = len(cands) - 1
        else:
            j = k - 1 if d[k - 1] <= d[k] else k
        n = len(cands)
        while True:
            if j > 0 and d[j - 1] < d[j]:
                j -= 1
            elif j < n - 1 and d[j + 1] < d[j]:
                j += 1
            else:
                break
        return float(cands[j])

    # ------------------------------------------------------------------ editing
    def replace_between(self, s_a: float, s_b: float, replacement: Sequence[Segment]) -> VirtualPath:
        """Cut the part [s_a, s_b] (m) out and splice in ``replacement`` segments.

        Segments are split at ``s_a`` and ``s_b``; arc lengths before ``s_a`` are unchanged.
        The result is continuous at the splice only if ``replacement`` starts at
        position(s_a) and ends at position(s_b) (not checked).
        """
        s_a = _as_finite(s_a, "s_a")
        s_b = _as_finite(s_b, "s_b")
        L = self.length
        tol = 1e-9 * max(1.0, L)
        if not (-tol <= s_a <= s_b <= L + tol):
            raise ValueError(f"need 0 <= s_a <= s_b <= length ({L:.6g} m), got s_a={s_a!r}, s_b={s_b!r}")
        s_a = min(max(s_a, 0.0), L)
        s_b = min(max(s_b, s_a), L)
        for k, seg in enumerate(replacement):
            if not isinstance(seg, (LineSegment, ArcSegment)):
                raise ValueError(f"replacement {k} is {type(seg).__name__}, expected LineSegment or ArcSegment")
        starts = self.segment_starts
        ka = int(self.segment_index(s_a))
        kb = int(self.segment_index(s_b))
        out: list[Segment] = list(self.segments[:ka])
        ua = s_a - float(starts[ka])
        if ua > EPS_LENGTH:
            out.append(self.segments[ka].sub(0.0, ua))
        out.extend(replacement)
        seg_b = self.segments[kb]
        ub = s_b - float(starts[kb])
        if seg_b.length - ub > EPS_LENGTH:
            out.append(seg_b.sub(max(ub, 0.0), seg_b.length))
        out.extend(self.segments[kb + 1 :])
        if not out:
            raise ValueError("replace_between would leave an empty path")
        return VirtualPath(tuple(out))

    # ------------------------------------------------------------------ sampling
    def sample(self, spacing: float = 5.0) -> NDArray[np.float64]:
        """Rows (s, x, y) in m, evenly spaced at most ``spacing`` (m) apart, both ends included."""
        spacing = _as_finite(spacing, "spacing")
        if spacing <= 0.0:
            raise ValueError(f"spacing must be > 0 m, got {spacing!r}")
        n = max(int(math.ceil(self.length / spacing - 1e-9)), 1) + 1
        s = np.linspace(0.0, self.length, n)
        return np.column_stack((s, self.position(s)))
