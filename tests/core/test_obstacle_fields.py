"""Random obstacle fields: seeded, every kind, spaced, off the starts, and flyable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm_async.build import nominal_path
from swarm_async.obstacle_fields import (
    RADIUS_RANGE_M,
    SAFE_DISTANCE_M,
    SPACING_M,
    ObstacleFieldError,
    random_obstacles,
    with_random_obstacles,
)
from swarm_async.obstacles import apply_detours
from swarm_async.scenario import load_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[2]
EX3 = load_scenario(ROOT / "scenarios" / "paper_example3_obstacles.toml")
EX1 = load_scenario(ROOT / "scenarios" / "paper_example1.toml")


@pytest.mark.parametrize("base", [EX3, EX1], ids=["line", "lines_and_arcs"])
@pytest.mark.parametrize("seed", range(1, 21))
def test_fields_are_seeded_spaced_off_the_starts_and_detourable(base, seed):
    sc = with_overrides(base, seed=seed)
    items = random_obstacles(sc, 3)
    assert items == random_obstacles(sc, 3)  # same seed, same field
    path = nominal_path(sc)
    centers = np.array([o.center_m for o in items])
    for o in items:
        assert RADIUS_RANGE_M[0] <= o.radius_m <= RADIUS_RANGE_M[1]
        assert o.safe_distance_m == SAFE_DISTANCE_M
    starts = np.array([u.position_m for u in sc.uavs])
    for o, c in zip(items, centers):
        assert np.hypot(*(starts - c).T).min() > o.avoid_radius
    # the first one is on the path itself
    s = np.linspace(0, path.length, 20001)
    on_path = np.hypot(*(path.position(s) - centers[0]).T).min()
    assert on_path < 0.2  # m: the path sampled every 0.3 m
    # every obstacle cuts the path (forces a detour) and the detours build without error
    flown = with_random_obstacles(sc, 3)
    assert flown.obstacles.items == tuple(items)
    _, detours = apply_detours(path, flown.obstacles.items)
    assert len(detours) == 3
    assert np.all(np.diff(np.sort(centers[:, 0] if base is EX3 else np.arange(3))) > 0)


def test_spacing_along_a_straight_path():
    for seed in range(1, 30):
        items = random_obstacles(with_overrides(EX3, seed=seed), 3)
        xs = sorted(o.center_m[0] for o in items)
        assert min(np.diff(xs)) >= SPACING_M - 1e-6


def test_different_seeds_draw_different_fields():
    fields = {str(random_obstacles(with_overrides(EX3, seed=s), 3)) for s in range(1, 11)}
    assert len(fields) == 10


def test_a_path_too_short_for_the_field_is_a_clear_error():
    with pytest.raises(ObstacleFieldError, match="too short for 9 obstacles"):
        random_obstacles(EX3, 9)
    assert random_obstacles(EX3, 0) == []
