"""Random obstacle fields drawn from a run's seed, for sweeps over geometries nobody chose.

:func:`random_obstacles` places K circular obstacles along the scenario's virtual
trajectory. Each obstacle is one of three kinds, drawn in turn so every kind appears:

- ``on_path``: its centre exactly on the trajectory (the detour goes to the defined side);
- ``at_arc``: its centre on an arc of the trajectory (when the path has arcs; otherwise an
  ``offset`` one);
- ``offset``: its centre off the trajectory by up to 0.9 (R + dR) to either side, so it
  still cuts the path and forces a detour.

Radii R are uniform in ``RADIUS_RANGE_M`` with dR = ``SAFE_DISTANCE_M``. Obstacles lie
between ``FIRST_S_M`` along the path and ``LAST_GAP_M`` before its end, at least
``SPACING_M`` apart along the path (so their avoidance circles never overlap and the
formation can re-form in between), and never cover a UAV's start (every start at least
R + dR + ``START_CLEARANCE_M`` from each centre). Pure: same scenario, same seed, same field.
"""

from __future__ import annotations

import numpy as np

from swarm_async.build import nominal_path
from swarm_async.scenario import Obstacle, Scenario, parse_scenario

RADIUS_RANGE_M = (40.0, 100.0)
SAFE_DISTANCE_M = 50.0
FIRST_S_M = 800.0  # the formation settles first (about 20 s at 25 m/s is 500 m)
LAST_GAP_M = 400.0
SPACING_M = 900.0
START_CLEARANCE_M = 100.0
KINDS = ("on_path", "at_arc", "offset")
#: spawn key of the obstacle-field stream (the agents use 1, the world 2)
OBSTACLE_STREAM = 3


class ObstacleFieldError(ValueError):
    """The path is too short for K obstacles at the documented spacing."""


def random_obstacles(scenario: Scenario, count: int) -> list[Obstacle]:
    """K obstacles (ids 1..K) drawn from the scenario's seed."""
    if count < 0:
        raise ObstacleFieldError(f"--random-obstacles must be >= 0, got {count}")
    if count == 0:
        return []
    rng = np.random.default_rng(
        np.random.SeedSequence(scenario.run.seed, spawn_key=(OBSTACLE_STREAM,))
    )
    path = nominal_path(scenario)
    length = float(path.length)
    usable = length - LAST_GAP_M - FIRST_S_M
    if usable < (count - 1) * SPACING_M:
        raise ObstacleFieldError(
            f"the virtual trajectory ({length:.0f} m) is too short for {count} obstacles "
            f"{SPACING_M:.0f} m apart between s = {FIRST_S_M:.0f} m and {LAST_GAP_M:.0f} m "
            "before its end"
        )
    arcs = [
        (float(start), float(start + seg.length))
        for start, seg in zip(path.segment_starts, path.segments)
        if seg.kind == "arc" and start + seg.length > FIRST_S_M and start < length - LAST_GAP_M
    ]
    starts = np.array([u.position_m for u in scenario.uavs], dtype=float)
    # stations: the free room beyond the minimum spacing is shared out at random
    slack = usable - (count - 1) * SPACING_M
    cuts = np.sort(rng.uniform(0.0, slack, count))
    stations = FIRST_S_M + cuts + SPACING_M * np.arange(count)
    items: list[Obstacle] = []
    for index, s_nominal in enumerate(stations):
        kind = KINDS[index % len(KINDS)]
        radius = float(rng.uniform(*RADIUS_RANGE_M))
        avoid = radius + SAFE_DISTANCE_M
        s = float(s_nominal)
        offset = 0.0
        if kind == "at_arc":
            inside = [(a, b) for a, b in arcs if a - SPACING_M / 2 <= s <= b + SPACING_M / 2]
            if inside:
                a, b = inside[0]
                s = float(np.clip(rng.uniform(a, b), FIRST_S_M, length - LAST_GAP_M))
            else:
                kind = "offset"
        if kind == "offset":
            offset = float(rng.uniform(-0.9, 0.9)) * avoid
        point = np.asarray(path.position(s), dtype=float)
        heading = float(path.heading(s))
        normal = np.array([-np.sin(heading), np.cos(heading)])
        center = point + offset * normal
        if np.min(np.hypot(*(starts - center).T)) < avoid + START_CLEARANCE_M:
            raise ObstacleFieldError(f"obstacle {index + 1} would cover a UAV's start")
        items.append(
            Obstacle(
                id=index + 1,
                center_m=(float(center[0]), float(center[1])),
                radius_m=radius,
                safe_distance_m=SAFE_DISTANCE_M,
            )
        )
    return items


def with_random_obstacles(scenario: Scenario, count: int) -> Scenario:
    """The scenario with its obstacles replaced by :func:`random_obstacles` (re-validated)."""
    data = scenario.model_dump(mode="json")
    data["obstacles"]["items"] = [o.model_dump(mode="json") for o in random_obstacles(scenario, count)]
    return parse_scenario(data, "<random obstacles>")
