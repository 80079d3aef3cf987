"""One obstacle type from the scenario file to the controllers: the scenario's
``obstacles.items``, the scene, the detour geometry, what a UAV learns from a message and
what its local problem is built from are all :class:`swarm_async.scenario.Obstacle` with the
same values (the wire message ``ObstacleInfo`` aside)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from agents.coordination import Coordination
from swarm_async.build import nominal_path
from swarm_async.controller import LocalController, Observation
from swarm_async.obstacles import apply_detours
from swarm_async.scenario import Obstacle, Scenario, load_scenario, parse_scenario
from swarm_async.scene import scene_of
from swarm_async.vtg import VirtualTarget
from transport.messages import ObstacleInfo

ROOT = Path(__file__).resolve().parents[2]
EX3_FILE = ROOT / "scenarios" / "paper_example3_obstacles.toml"
EX3 = load_scenario(EX3_FILE)


def coordination(uav: int) -> Coordination:
    return Coordination.of(EX3, uav)


def test_the_scenario_holds_obstacles_and_the_scene_holds_the_same_objects():
    items = EX3.obstacles.items
    assert len(items) == 2 and all(type(o) is Obstacle for o in items)
    with EX3_FILE.open("rb") as fh:
        in_file = tomllib.load(fh)["obstacles"]["items"]
    assert [(o.id, o.center_m, o.radius_m, o.safe_distance_m) for o in items] == [
        (o["id"], tuple(o["center_m"]), o["radius_m"], o["safe_distance_m"]) for o in in_file
    ]
    scene = scene_of(EX3)
    assert len(scene.obstacles) == len(items)
    assert all(s is o for s, o in zip(scene.obstacles, items))


def test_the_geometry_and_a_uav_get_the_scenario_obstacles():
    items = EX3.obstacles.items
    _, detours = apply_detours(nominal_path(EX3), items)
    assert [d.obstacle_id for d in detours] == [o.id for o in items]
    # what the world sends and a UAV learns from it: the same type, equal values
    coord = coordination(2)
    assert coord.learn_obstacles([
        ObstacleInfo(id=o.id, center=o.center_m, radius=o.radius_m, safe_distance=o.safe_distance_m)
        for o in items
    ]) == [1, 2]
    learnt = tuple(coord.obstacles.values())
    assert all(type(o) is Obstacle for o in learnt) and learnt == items
    # and that is what the local problem is built from: penalty circle R + dR/2
    ctrl = LocalController(2, EX3, np.random.default_rng(1))
    obs = Observation(0, np.array([0.0, 0.0, 25.0, 0.0]), {}, nominal_path(EX3),
                      VirtualTarget(50.0, 25.0, 0), is_tracker=True, obstacles=learnt)
    problem, _ = ctrl.build_problem(obs)
    np.testing.assert_array_equal(problem.obstacle_centers, [o.center_m for o in items])
    np.testing.assert_array_equal(problem.obstacle_radii,
                                  [o.radius_m + 0.5 * o.safe_distance_m for o in items])


def test_the_file_names_of_the_fields_are_kept_in_scenario_json():
    dumped = json.loads(EX3.model_dump_json())["obstacles"]["items"]
    assert dumped[0] == {"id": 1, "center_m": [1300.0, 90.0], "radius_m": 80.0, "safe_distance_m": 50.0}
    assert parse_scenario(json.loads(EX3.model_dump_json()), "scenario.json") == EX3


@pytest.mark.parametrize(
    "item, field",
    [
        ({"radius_m": -5.0}, "obstacles.items.0.radius_m"),
        ({"safe_distance_m": 0.0}, "obstacles.items.0.safe_distance_m"),
        ({"center_m": [1300.0]}, "obstacles.items.0.center_m.1"),  # the missing y
        ({"center_m": [float("nan"), 90.0]}, "obstacles.items.0.center_m.0"),
        ({"id": 0}, "obstacles.items.0.id"),
        ({"colour": "red"}, "obstacles.items.0.colour"),
    ],
)
def test_bad_obstacle_input_is_a_pydantic_error_naming_the_field_path(item, field):
    """(``swarm-async validate`` prints these paths and exits 2: tests/core/test_cli_validate.py)"""
    data = json.loads(EX3.model_dump_json())
    data["obstacles"]["items"][0].update(item)
    with pytest.raises(ValidationError) as info:
        Scenario.model_validate(data)
    assert [".".join(map(str, e["loc"])) for e in info.value.errors()] == [field]
