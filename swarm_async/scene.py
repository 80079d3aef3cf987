"""The static picture of a scenario (path flown, obstacles, formation edges) and the
per-instant formation figures that the dashboard, the MCAP export and the live Foxglove
stream all draw from. Pure: numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_async.build import nominal_path
from swarm_async.obstacles import (
    DetourHeading,
    ObstacleGeometryError,
    apply_detours,
    detour_headings,
    nominal_headings,
)
from swarm_async.paths import VirtualPath
from swarm_async.scenario import Obstacle, Scenario


@dataclass(frozen=True)
class SceneEdge:
    """Formation edge a -> b: desired distance (m) and bearing from the reference heading (rad)."""

    a: int
    b: int
    distance: float
    angle: float

    @property
    def name(self) -> str:
        return f"{self.a}-{self.b}"


@dataclass(frozen=True)
class Scene:
    """What does not change during a run."""

    name: str
    uav_ids: tuple[int, ...]
    path_xy: NDArray[np.float64]  # (M, 2) the virtual trajectory as flown (detours applied), m
    obstacles: tuple[Obstacle, ...]  # the scenario's own obstacle objects
    edges: tuple[SceneEdge, ...]
    ts_s: float
    path: VirtualPath  # the same path, for positions and headings by arc length
    # the formation's reference heading on a detour arc is the replaced path's
    # (formation.heading_on_detour = "nominal"): each detour with the path it cut
    nominal_on_detours: tuple[DetourHeading, ...] = ()

    def reference_heading(self, s: float) -> float:
        """The formation's reference heading psi at arc length ``s`` of the path flown, rad
        (the path's own, or on a detour the replaced path's when the formation keeps it)."""
        if not self.nominal_on_detours:  # the path's own: one point, no arrays
            return self.path.at(s)[2]
        psi = self.path.heading(np.array([s], dtype=np.float64))
        if self.nominal_on_detours:
            psi = nominal_headings(psi, np.array([s], dtype=np.float64), self.nominal_on_detours)
        return float(psi[0])


def scene_of(scenario: Scenario, spacing_m: float = 5.0) -> Scene:
    """The scene of ``scenario``; the path is sampled every ``spacing_m`` (m)."""
    obs = scenario.obstacles.items
    path = nominal = nominal_path(scenario)
    spans: tuple[DetourHeading, ...] = ()
    try:
        path, detours = apply_detours(nominal, obs)
    except ObstacleGeometryError:
        pass  # the world flies the nominal path then, so do we
    else:
        if scenario.formation.heading_on_detour == "nominal":
            spans = detour_headings(nominal, detours)
    return Scene(
        name=scenario.run.name,
        uav_ids=tuple(scenario.uav_ids),
        path_xy=path.sample(spacing_m)[:, 1:3].copy(),
        obstacles=obs,
        edges=tuple(
            SceneEdge(e.a, e.b, float(e.distance_m), math.radians(e.angle_deg))
            for e in scenario.formation.edges
        ),
        ts_s=scenario.run.ts_s,
        path=path,
        nominal_on_detours=spans,
    )


def distance_errors(edges: Sequence[SceneEdge], xy: Mapping[int, Sequence[float]]) -> dict[str, float]:
    """|p_b - p_a| - d per edge, m."""
    out = {}
    for e in edges:
        out[e.name] = float(math.hypot(xy[e.b][0] - xy[e.a][0], xy[e.b][1] - xy[e.a][1]) - e.distance)
    return out


def shape_errors(
    edges: Sequence[SceneEdge], xy: Mapping[int, Sequence[float]], psi: float
) -> dict[str, float]:
    """|(p_b - p_a) - d [cos(psi + phi), sin(psi + phi)]| per edge, m; ``psi`` the reference
    heading at the virtual target (rad)."""
    out = {}
    for e in edges:
        dx = xy[e.b][0] - xy[e.a][0] - e.distance * math.cos(psi + e.angle)
        dy = xy[e.b][1] - xy[e.a][1] - e.distance * math.sin(psi + e.angle)
        out[e.name] = float(math.hypot(dx, dy))
    return out


def min_separation(xy: NDArray[np.float64]) -> float | None:
    """Smallest distance between two of the (N, 2) positions, m (None for N < 2)."""
    if len(xy) < 2:
        return None
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    d[np.diag_indices(len(xy))] = np.inf
    return float(d.min())


def min_clearance(xy: NDArray[np.float64], obstacles: Sequence[Obstacle]) -> float | None:
    """Smallest |p - O| - R over the (N, 2) positions and the obstacles, m (None without obstacles)."""
    if not obstacles or len(xy) == 0:
        return None
    centers = np.array([o.center_m for o in obstacles])
    radii = np.array([o.radius_m for o in obstacles])
    d = np.hypot(*(xy[:, None, :] - centers[None, :, :]).transpose(2, 0, 1)) - radii[None, :]
    return float(d.min())
