"""``formation.heading_on_detour``: on a detour arc the formation's reference heading is the
arc's ("path", the paper's) or the heading of the path the arc replaced ("nominal"), in the
local problem every UAV builds and in the world's shape error alike; the tracker follows the
arc either way."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm_async.build import nominal_path
from swarm_async.controller import LocalController, Observation
from swarm_async.obstacles import apply_detours, detour_headings
from swarm_async.scenario import Scenario, load_scenario
from swarm_async.scene import scene_of
from swarm_async.vtg import VirtualTarget

ROOT = Path(__file__).resolve().parents[2]
EX3 = load_scenario(ROOT / "scenarios" / "paper_example3_obstacles.toml")


def with_heading(mode: str) -> Scenario:
    return EX3.model_copy(update={"formation": EX3.formation.model_copy(
        update={"heading_on_detour": mode})})


def test_the_paper_turns_the_formation_with_the_arc_by_default() -> None:
    assert EX3.formation.heading_on_detour == "path"


@pytest.mark.parametrize("mode", ["path", "nominal"])
def test_the_local_problem_takes_the_modes_heading_and_the_tracker_follows_the_arc(
        mode: str) -> None:
    """UAV 2, tracking, its target at the middle of the first detour arc (Example III's
    path is a straight line east, heading 0): the formation's reference heading over the
    horizon is the arc's in "path" mode and 0 in "nominal"; the tracking points lie on the
    arc in both."""
    scenario = with_heading(mode)
    path, detours = apply_detours(nominal_path(scenario), scenario.obstacles.items)
    first = detours[0]
    middle = 0.5 * (first.s_enter + first.s_arc_end)
    ctrl = LocalController(2, scenario, np.random.default_rng(1))
    position = path.position(middle - 100.0)
    obs = Observation(0, np.array([position[0], position[1], 25.0, 0.0]), {}, path,
                      VirtualTarget(middle, 25.0, 0), is_tracker=True,
                      obstacles=tuple(scenario.obstacles.items),
                      detours=detour_headings(nominal_path(scenario), detours))
    problem, guidance = ctrl.build_problem(obs)
    assert guidance is not None
    target_s = guidance.target_speed * scenario.run.ts_s * np.arange(1, scenario.mpc.horizon + 1)
    arc_headings = path.heading(middle + target_s)
    assert np.ptp(arc_headings) > 0.01  # the arc turns over the horizon
    expected = arc_headings if mode == "path" else np.zeros_like(arc_headings)
    np.testing.assert_allclose(problem.reference_headings, expected, atol=1e-12)
    assert problem.tracking_points is not None
    tangents = np.stack((np.cos(arc_headings), np.sin(arc_headings)), axis=-1)
    np.testing.assert_allclose(
        problem.tracking_points,
        path.position(middle + target_s) - guidance.desired_distance * tangents, atol=1e-9)


def test_the_worlds_shape_error_measures_against_the_same_heading() -> None:
    """The scene's reference heading (the world's shape error, the virtual path's record) is
    the path's own in "path" mode and, on a detour arc only, the replaced path's in
    "nominal"."""
    path_scene, nominal_scene = scene_of(with_heading("path")), scene_of(with_heading("nominal"))
    _, detours = apply_detours(nominal_path(EX3), EX3.obstacles.items)
    s_all = np.linspace(0.0, path_scene.path.length, 400)
    on_arc = np.any([det.on_arc(s_all) for det in detours], axis=0)
    path_psi = np.array([path_scene.reference_heading(float(s)) for s in s_all])
    nominal_psi = np.array([nominal_scene.reference_heading(float(s)) for s in s_all])
    np.testing.assert_allclose(path_psi, path_scene.path.heading(s_all), atol=1e-12)
    assert on_arc.any() and np.all(np.abs(path_psi[on_arc]) > 0.0)
    np.testing.assert_allclose(nominal_psi[on_arc], 0.0, atol=1e-12)
    np.testing.assert_array_equal(nominal_psi[~on_arc], path_psi[~on_arc])
