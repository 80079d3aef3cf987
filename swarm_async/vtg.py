"""Virtual target guidance: the virtual target's speed law and its predicted motion.

The virtual target moves along the (possibly detoured) virtual path by arc length s at
speed V_T. With S = |p_T - p_tracker| while the target is ahead of the tracker (behind it, a
case a handover can create, S = |lateral offset| - |offset along the tangent|, continuous
and negative once the target is well behind), Va the tracker's speed and S* = Va T_H (T_H for
lines or arcs, by the segment the target is on): V_T = clip(Va + k_v (S* - S), v_min, v_max).
Over a horizon the target is predicted at constant V_T.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_async.paths import VirtualPath

Array = NDArray[np.float64]


@dataclass(frozen=True)
class VirtualTarget:
    """Virtual target state: arc length ``s`` (m) and speed ``speed`` (m/s) at ``tick``."""

    s: float
    speed: float
    tick: int

    def at(self, tick: int, ts: float) -> VirtualTarget:
        """Propagated at constant speed to ``tick`` (ticks of ``ts`` s)."""
        return VirtualTarget(self.s + self.speed * ts * (tick - self.tick), self.speed, tick)


@dataclass(frozen=True)
class GuidanceParams:
    t_h_line: float  # s
    t_h_arc: float  # s
    k_v: float  # 1/s
    v_min: float  # m/s
    v_max: float  # m/s


@dataclass(frozen=True)
class GuidanceStep:
    """One evaluation of the VTG law for the tracker."""

    distance: float  # S, m (negative when the target is behind the tracker)
    desired_distance: float  # S*, m
    target_speed: float  # V_T, m/s
    on_arc: bool


def time_headway(path: VirtualPath, s: float, params: GuidanceParams) -> float:
    """T_H at arc length s: the arc value on arcs (detours included), else the line value."""
    return params.t_h_arc if bool(path.is_arc(s)) else params.t_h_line


def guidance_law(
    path: VirtualPath,
    target: VirtualTarget,
    tracker_position: Array,
    tracker_speed: float,
    params: GuidanceParams,
) -> GuidanceStep:
    """Evaluate S, S* and the new V_T for the tracker."""
    # one evaluation of the path at the target: position, heading, on-arc flag (the numbers
    # of path.position, path.tangent and path.is_arc)
    x, y, psi, on_arc = path.at(target.s)
    # plain arithmetic on the numbers numpy.dot and the cross product take (numpy.dot
    # releases the GIL, and on a loop thread beside busy solver threads getting it back
    # cost ~1.6 ms a call)
    offset_x, offset_y = x - float(tracker_position[0]), y - float(tracker_position[1])
    tangent_x, tangent_y = float(np.cos(psi)), float(np.sin(psi))
    along = offset_x * tangent_x + offset_y * tangent_y
    across = abs(offset_x * tangent_y - offset_y * tangent_x)
    # the Euclidean distance while the target is ahead (the paper's S); behind the tracker
    # (a handover can leave it there) S decreases on through zero, continuously, so the law
    # moves the target ahead instead of slowing target and tracker down to v_min together
    distance = float(np.hypot(max(along, 0.0), across)) - max(-along, 0.0)
    t_h = params.t_h_arc if on_arc else params.t_h_line  # time_headway's
    desired = tracker_speed * t_h
    # numpy.clip's arithmetic on one number (NaN kept)
    speed = min(max(tracker_speed + params.k_v * (desired - distance), params.v_min),
                params.v_max)
    return GuidanceStep(distance, desired, float(speed), on_arc)


def anchored_target(
    path: VirtualPath,
    tracker_position: Array,
    tracker_speed: float,
    params: GuidanceParams,
    tick: int,
    s_hint: float | None = None,
) -> VirtualTarget:
    """The target S* = Va T_H ahead of the tracker's projection onto the path (m, m/s)."""
    s0 = path.project(tracker_position, s_hint=s_hint)
    s0 += tracker_speed * time_headway(path, s0, params)
    return VirtualTarget(float(s0), float(tracker_speed), tick)


def initial_target(
    path: VirtualPath,
    tracker_position: Array,
    tracker_speed: float,
    params: GuidanceParams,
    tick: int = 0,
) -> VirtualTarget:
    """Start the target S* ahead of the tracker's projection onto the path."""
    return anchored_target(path, tracker_position, tracker_speed, params, tick)


def predict_target(
    path: VirtualPath, target: VirtualTarget, ts: float, horizon: int
) -> tuple[Array, Array, Array]:
    """Target arc lengths, positions and headings psi at t + k Ts, k = 1..horizon.

    Returns (s (Np,), positions (Np, 2), headings (Np,)).
    """
    s = np.asarray(target.s + target.speed * ts * np.arange(1, horizon + 1), dtype=np.float64)
    return s, path.position(s), path.heading(s)


def tracking_points(
    path: VirtualPath, target_s: Array, target_positions: Array, desired_distance: float
) -> Array:
    """The points S* behind the target along its unit tangent, shape (Np, 2)."""
    return target_positions - desired_distance * path.tangent(target_s)
