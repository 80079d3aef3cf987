"""Virtual-target-guidance obstacle detours (Cai et al. 2020, section 3.3, Fig. 9).

A circular obstacle (:class:`swarm_async.scenario.Obstacle`) has centre O, radius R and
safe distance dR (m). Where the circle of
radius R + dR about O cuts the virtual trajectory, the part between the enter point A and
the exit point B is replaced by the arc of that circle from A to B on the far side of the
chord AB from O — the minor arc. The detour meets the original path at A and B with a
corner (position-continuous, not tangent-continuous), exactly as in the paper's figure.

Units: metres and radians, angles counter-clockwise from east. Pure numpy, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_async.paths import ArcSegment, LineSegment, VirtualPath
from swarm_async.scenario import Obstacle

__all__ = [
    "Detour",
    "ObstacleGeometryError",
    "circle_cuts",
    "plan_detour",
    "apply_detours",
    "nearest_uav_to_line_of_travel",
    "path_clearance",
]

TWO_PI = 2.0 * math.pi
#: O counts as lying on the trajectory when it is within this distance (m) of chord AB's line.
ON_LINE_TOL = 1e-9


class ObstacleGeometryError(ValueError):
    """Obstacle geometry the detour construction cannot handle (message says why).

    ``obstacle_ids`` names the obstacles involved.
    """

    def __init__(self, message: str, obstacle_ids: Sequence[int] = ()) -> None:
        super().__init__(message)
        self.obstacle_ids: tuple[int, ...] = tuple(obstacle_ids)


@dataclass(frozen=True)
class Detour:
    """One detour around one obstacle.

    ``s_enter``/``s_exit`` (m) are the arc lengths of the cut points A and B on the path
    that was modified; ``path`` is the modified path (prefix up to A unchanged, ``arc``
    spliced in, the original after B); ``s_arc_end`` = s_enter + arc.length is where the
    arc ends on the new path. The virtual target is on the detour for
    s_enter <= s <= s_arc_end.
    """

    obstacle_id: int
    s_enter: float
    s_exit: float
    arc: ArcSegment
    path: VirtualPath
    s_arc_end: float

    @property
    def s_shift(self) -> float:
        """Change of arc length of everything after the detour (arc length - cut length), m."""
        return self.s_arc_end - self.s_exit

    def on_arc(self, s: ArrayLike) -> NDArray[np.bool_]:
        """True where new-path arc length ``s`` (m) lies on the detour arc."""
        s_arr = np.asarray(s, dtype=float)
        return (s_arr >= self.s_enter) & (s_arr <= self.s_arc_end)


# ---------------------------------------------------------------------- circle cuts
def _tol(*scales: float) -> float:
    return 1e-9 * max(1.0, *(abs(x) for x in scales))


def _crossings(
    path: VirtualPath, center: ArrayLike, radius: float, s_from: float = 0.0
) -> list[tuple[float, int]]:
    """Sorted (s, direction) where the path meets the circle, s >= s_from (m).

    direction: -1 entering, +1 leaving, 0 tangency (counted once). Only s in [0, length].
    """
    c = np.asarray(center, dtype=float)
    r = float(radius)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"center must be a finite (x, y) pair in m, got {center!r}")
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f"radius must be > 0 m, got {radius!r}")
    L = path.length
    tol = _tol(r)
    raw: list[tuple[float, int]] = []
    for k, seg in enumerate(path.segments):
        s0 = float(path.segment_starts[k])
        u_tol = _tol(seg.length)
        local: list[tuple[float, int]] = []
        if isinstance(seg, LineSegment):
            t = seg.direction
            w = np.asarray(seg.start) - c
            b = float(np.dot(t, w))
            h = math.sqrt(max(float(np.dot(w, w)) - b * b, 0.0))  # distance from O to the line
            if h > r + tol:
                continue
            if abs(h - r) <= tol:
                local.append((-b, 0))
            else:
                q = math.sqrt(r * r - h * h)
                local += [(-b - q, -1), (-b + q, +1)]
        else:
            c1 = np.asarray(seg.center)
            r1 = seg.radius
            dvec = c - c1
            d = float(np.hypot(dvec[0], dvec[1]))
            if d <= tol or d > r1 + r + tol or d < abs(r1 - r) - tol:
                continue  # concentric (runs along or never meets the circle) or apart
            base = math.atan2(dvec[1], dvec[0])
            a = (d * d + r1 * r1 - r * r) / (2.0 * d)
            half = math.acos(min(1.0, max(-1.0, a / r1)))
            tangent = abs(d - (r1 + r)) <= tol or abs(d - abs(r1 - r)) <= tol
            angles = [base + half] if tangent else [base - half, base + half]
            full = TWO_PI * r1
            for alpha in angles:
                u = r1 * ((seg.turn * (alpha - seg.start_angle)) % TWO_PI)
                if u > full - u_tol:
                    u -= full
                while u <= seg.length + u_tol:
                    if tangent:
                        direction = 0
                    else:
                        p = seg.point_at(u)
                        h = float(seg.heading_at(u))
                        tv = np.array([math.cos(h), math.sin(h)])
                        direction = -1 if float(np.dot(p - c, tv)) < 0.0 else +1
                    local.append((u, direction))
                    u += full
        for u, direction in local:
            if -u_tol <= u <= seg.length + u_tol:
                raw.append((s0 + min(max(u, 0.0), seg.length), direction))
    raw.sort()
    merged: list[tuple[float, int]] = []
    s_tol = 10.0 * _tol(L, r)
    for s, direction in raw:
        if merged and s - merged[-1][0] <= s_tol:
            if merged[-1][1] != direction:  # touches and turns back at a joint: a tangency
                merged[-1] = (merged[-1][0], 0)
            continue
        merged.append((s, direction))
    s_min = float(s_from) - s_tol
    return [(min(max(s, 0.0), L), d) for s, d in merged if s >= s_min]


def circle_cuts(path: VirtualPath, center: ArrayLike, radius: float, s_from: float = 0.0) -> list[float]:
    """Sorted arc lengths (m, >= s_from) where ``path`` meets the circle (centre m, radius m).

    Lines: roots of a quadratic; arcs: circle-circle intersections inside the arc's sweep.
    A tangency is listed once. Only the path itself (0 <= s <= length) is searched.
    """
    return [s for s, _ in _crossings(path, center, radius, s_from)]


# ---------------------------------------------------------------------- detours
def _passes(
    path: VirtualPath, obstacle: Obstacle, s_from: float, first_only: bool
) -> list[tuple[float, float]]:
    """(s_A, s_B) enter/exit pairs of the avoidance circle at or after s_from (m)."""
    rc = obstacle.avoid_radius
    O = np.asarray(obstacle.center_m)
    tol = _tol(rc)
    L = path.length
    if s_from <= L:
        s_check = max(float(s_from), 0.0)
        dist = float(np.linalg.norm(path.position(s_check) - O))
        if dist < rc - tol:
            raise ObstacleGeometryError(
                f"path starts inside obstacle {obstacle.id}'s avoidance circle: at s={s_check:.3f} m it is "
                f"{dist:.3f} m from the centre, R+dR={rc:.3f} m",
                (obstacle.id,),
            )
    passes: list[tuple[float, float]] = []
    inside = False
    s_a = 0.0
    for s, direction in _crossings(path, O, rc, s_from):
        if direction == 0:
            continue
        if not inside:
            if direction < 0:
                inside, s_a = True, s
            continue  # a leaving cut while outside: we start exactly on the circle
        if direction > 0:
            inside = False
            chord = float(np.linalg.norm(path.position(s) - path.position(s_a)))
            if chord <= tol:
                continue  # degenerate (grazing) pair: treat as a tangency
            passes.append((s_a, s))
            if first_only:
                return passes
    if inside:
        raise ObstacleGeometryError(
            f"path ends inside obstacle {obstacle.id}'s avoidance circle: it enters at s={s_a:.3f} m and "
            f"never leaves (path length {L:.3f} m)",
            (obstacle.id,),
        )
    return passes


def _make_detour(
    path: VirtualPath,
    obstacle: Obstacle,
    s_a: float,
    s_b: float,
    side_hint: ArrayLike | None,
) -> Detour:
    rc = obstacle.avoid_radius
    O = np.asarray(obstacle.center_m)
    A, B = path.position([s_a, s_b])
    chord = B - A
    n_left = np.array([-chord[1], chord[0]]) / float(np.linalg.norm(chord))
    o_side = float(np.dot(n_left, O - A))
    if abs(o_side) > ON_LINE_TOL:
        bulge = -1.0 if o_side > 0 else 1.0  # away from O
    else:
        bulge = 1.0  # O on the trajectory: away from side_hint, left of A->B without a hint
        if side_hint is not None:
            hint = np.asarray(side_hint, dtype=float)
            h_side = float(np.dot(n_left, hint - A))
            if abs(h_side) > ON_LINE_TOL:
                bulge = -1.0 if h_side > 0 else 1.0
    turn = -bulge  # bulging left of A->B means going clockwise about O
    alpha_a = math.atan2(A[1] - O[1], A[0] - O[0])
    alpha_b = math.atan2(B[1] - O[1], B[0] - O[0])
    sweep = turn * ((turn * (alpha_b - alpha_a)) % TWO_PI)
    if sweep == 0.0:  # pragma: no cover - excluded by the chord check in _passes
        raise ObstacleGeometryError(f"obstacle {obstacle.id}: degenerate detour", (obstacle.id,))
    assert abs(sweep) <= math.pi + 1e-6, "detour must be the minor arc"
    arc = ArcSegment(obstacle.center_m, rc, alpha_a, sweep)
    new_path = path.replace_between(s_a, s_b, [arc])
    return Detour(obstacle.id, float(s_a), float(s_b), arc, new_path, float(s_a) + arc.length)


def plan_detour(
    path: VirtualPath,
    obstacle: Obstacle,
    s_from: float = 0.0,
    side_hint: ArrayLike | None = None,
) -> Detour | None:
    """Detour around ``obstacle`` at its first pass at or after ``s_from`` (m), or None.

    A and B are the first enter and exit cuts of the circle of radius R + dR (tangencies
    ignored). The arc of centre O from A to B bulges away from O relative to chord AB (the
    minor arc). If O lies on chord AB's line (within 1e-9 m) the arc goes to the side of
    AB away from ``side_hint`` (a point, m — typically the detecting UAV), or to the left
    of A->B when ``side_hint`` is None or itself on that line.

    Returns None when the circle does not cut the path at or after s_from (misses it or
    only touches it). Raises ObstacleGeometryError when the path at s_from is inside the
    circle ("path starts inside") or enters it and never leaves ("path ends inside").
    """
    passes = _passes(path, obstacle, float(s_from), first_only=True)
    if not passes:
        return None
    s_a, s_b = passes[0]
    return _make_detour(path, obstacle, s_a, s_b, side_hint)


def path_clearance(path: VirtualPath, center: ArrayLike, s_from: float = 0.0) -> tuple[float, float]:
    """(distance m, s m) of the point of the path (s_from <= s <= length) nearest to ``center``."""
    p = np.asarray(center, dtype=float)
    L = path.length
    lo = min(max(float(s_from), 0.0), L)
    cands = np.array([lo] + [s for s in path._critical_points(p) if lo <= s <= L])
    d = np.linalg.norm(path.position(cands) - p, axis=-1)
    k = int(np.argmin(d))
    return float(d[k]), float(cands[k])


def apply_detours(
    path: VirtualPath,
    obstacles: Sequence[Obstacle],
    s_from: float = 0.0,
    *,
    side_hints: Mapping[int, ArrayLike] | None = None,
) -> tuple[VirtualPath, tuple[Detour, ...]]:
    """Detour around every obstacle cutting ``path`` at or after ``s_from`` (m).

    Every pass of the path through an avoidance circle gets a detour (a path that crosses
    one circle twice gets two). Detours are applied in order of their enter cut along the
    original path (ties: smaller id), so the same obstacle set gives the same path
    whatever the input order. Each returned Detour refers to the path it modified, i.e.
    with the earlier detours already applied, so its ``s_enter``..``s_arc_end`` range is
    also valid on the final path (later detours only change what comes after it).
    ``side_hints`` maps obstacle id -> side_hint of :func:`plan_detour`.

    Raises ObstacleGeometryError naming both ids when two obstacles overlap along the
    path (interleaved cut points, or one detour arc passing inside another avoidance
    circle), and as :func:`plan_detour` for a path starting or ending inside a circle.
    Obstacles that do not cut the path are ignored. Returns (new path, detours).
    """
    ids = [ob.id for ob in obstacles]
    if len(set(ids)) != len(ids):
        raise ValueError(f"obstacle ids must be unique, got {sorted(ids)}")
    hints = dict(side_hints or {})
    ordered = sorted(obstacles, key=lambda ob: ob.id)
    cuts: list[tuple[float, int, float, Obstacle]] = []
    for ob in ordered:
        for s_a, s_b in _passes(path, ob, float(s_from), first_only=False):
            cuts.append((s_a, ob.id, s_b, ob))
    cuts.sort(key=lambda c: (c[0], c[1]))
    tol = _tol(path.length)
    for (a1, id1, b1, _), (a2, id2, b2, _) in zip(cuts[:-1], cuts[1:]):
        if a2 <= b1 + tol:
            lo, hi = sorted((id1, id2))
            raise ObstacleGeometryError(
                f"obstacles {lo} and {hi} overlap along the path: obstacle {id1} is cut at "
                f"s={a1:.3f}..{b1:.3f} m and obstacle {id2} at s={a2:.3f}..{b2:.3f} m; "
                "their detours cannot be built separately",
                (lo, hi),
            )
    current = path
    shift = 0.0
    detours: list[Detour] = []
    for s_a, _, s_b, ob in cuts:
        det = _make_detour(current, ob, s_a + shift, s_b + shift, hints.get(ob.id))
        shift += det.s_shift
        current = det.path
        detours.append(det)
    # a detour arc may bulge into a neighbouring avoidance circle
    for ob in ordered:
        dist, s_near = path_clearance(current, ob.center_m, s_from)
        if dist < ob.avoid_radius - 1e-6 * max(1.0, ob.avoid_radius):
            culprit = next((d for d in detours if d.s_enter <= s_near <= d.s_arc_end), None)
            other = culprit.obstacle_id if culprit is not None else None
            lo, hi = sorted((ob.id, other)) if other is not None else (ob.id, ob.id)
            raise ObstacleGeometryError(
                f"obstacles {lo} and {hi} overlap: the detour arc around obstacle {other} passes "
                f"{ob.avoid_radius - dist:.3f} m inside obstacle {ob.id}'s avoidance circle at s={s_near:.3f} m",
                (lo, hi) if other is not None else (ob.id,),
            )
    return current, tuple(detours)


# ---------------------------------------------------------------------- tracker choice
def nearest_uav_to_line_of_travel(
    obstacle_center: ArrayLike,
    positions: Mapping[int, ArrayLike],
    headings: Mapping[int, float],
) -> int:
    """Id of the UAV whose line of travel passes nearest the obstacle centre.

    The line of travel goes through the UAV's position (m) along its heading (rad); the
    distance is the perpendicular distance from the centre to that line, so a formation
    flying past the obstacle picks its member on the obstacle's side, not whoever is
    ahead (which Euclidean distance would pick). Ties (within 1e-9 m): smaller id.
    """
    if not positions:
        raise ValueError("positions is empty: no UAV to choose")
    missing = sorted(set(positions) - set(headings))
    if missing:
        raise ValueError(f"no heading for UAV(s) {missing}")
    o = np.asarray(obstacle_center, dtype=float)
    ids = sorted(positions)
    pos = np.array([np.asarray(positions[i], dtype=float) for i in ids])
    psi = np.array([float(headings[i]) for i in ids])
    rel = o - pos
    dist = np.abs(np.cos(psi) * rel[:, 1] - np.sin(psi) * rel[:, 0])
    best = float(dist.min())
    return next(i for i, d in zip(ids, dist) if d <= best + 1e-9)


# ---------------------------------------------------------------------- headings on detours
@dataclass(frozen=True)
class DetourHeading:
    """A detour and the path it cut: its new-path arc lengths [s_enter, s_arc_end] (m) stand
    for [s_enter, s_exit] of ``replaced`` (the path before this detour)."""

    detour: Detour
    replaced: VirtualPath


def detour_headings(path: VirtualPath, detours: Sequence[Detour]) -> tuple[DetourHeading, ...]:
    """The detours of ``apply_detours(path, ...)``, each with the path it cut."""
    befores = (path, *(d.path for d in detours[:-1]))
    return tuple(DetourHeading(d, before) for d, before in zip(detours, befores))


def nominal_headings(headings: NDArray[np.float64], s: NDArray[np.float64],
                     spans: Sequence[DetourHeading]) -> NDArray[np.float64]:
    """``headings`` (rad, at new-path arc lengths ``s``, m) with every point on a detour arc
    given the heading of the path the detour replaced, at the point of the cut part that
    corresponds linearly to it."""
    out = headings
    for span in spans:
        d = span.detour
        inside = d.on_arc(s)
        if inside.any():
            if out is headings:
                out = headings.copy()
            scale = (d.s_exit - d.s_enter) / max(d.s_arc_end - d.s_enter, 1e-9)
            out[inside] = span.replaced.heading(d.s_enter + (s[inside] - d.s_enter) * scale)
    return out
