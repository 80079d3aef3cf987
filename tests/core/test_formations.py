"""Formation blocks for scaling runs (swarm_async.formations)."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from swarm_async.formations import block_data, block_layout, block_scenario, scenario_toml
from swarm_async.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]


def _tree_rooted_at(ids: list[int], edges: list[tuple[int, int]], root: int) -> bool:
    """Connected with len(ids) - 1 edges (so a tree), every node reachable from ``root``."""
    adj: dict[int, set[int]] = {i: set() for i in ids}
    for a, b in edges:
        adj[a].add(b)
        adj[b].add(a)
    seen, todo = {root}, [root]
    while todo:
        for j in adj[todo.pop()] - seen:
            seen.add(j)
            todo.append(j)
    return len(edges) == len(ids) - 1 and seen == set(ids)


@pytest.mark.parametrize("n", [*range(3, 31), 37, 49, 50, 51, 64, 99, 100])
@pytest.mark.parametrize("trigger", ["event", "E1"])
def test_block_validates_as_a_tree_with_separated_starts(n: int, trigger: str) -> None:
    sc = block_scenario(n, trigger=trigger)
    assert sc.uav_ids == list(range(1, n + 1))
    edges = [(e.a, e.b) for e in sc.formation.edges]
    assert len(edges) == n - 1
    assert _tree_rooted_at(sc.uav_ids, edges, sc.vtg.default_tracker)
    starts = [u.position_m for u in sc.uavs]
    closest = min(math.dist(p, q) for p, q in itertools.combinations(starts, 2))
    assert closest >= sc.mpc.separation_m
    assert sc.trigger.conditions == (["E2", "E4", "E5"] if trigger == "event" else ["E1"])
    # the apex starts on the path start, heading along it
    apex = next(u for u in sc.uavs if u.id == sc.vtg.default_tracker)
    assert tuple(apex.position_m) == tuple(sc.vtg.start_m)


@pytest.mark.parametrize("n", [3, 12, 50, 100])
def test_edges_place_every_uav_on_its_slot(n: int) -> None:
    """Each edge's distance and bearing (CCW from the heading, 0 deg at start) is where the
    start positions put b relative to a: the block starts in formation."""
    sc = block_scenario(n)
    pos = {u.id: u.position_m for u in sc.uavs}
    for e in sc.formation.edges:
        dx, dy = pos[e.b][0] - pos[e.a][0], pos[e.b][1] - pos[e.a][1]
        assert math.hypot(dx, dy) == pytest.approx(e.distance_m)
        assert math.degrees(math.atan2(dy, dx)) % 360 == pytest.approx(e.angle_deg % 360)


def test_block_shape_and_behind_the_apex() -> None:
    lay = block_layout(50)
    assert (lay.rows, lay.columns, lay.apex) == (10, 5, 3)
    xs = [x for x, _ in lay.slots.values()]
    assert max(xs) == 0.0 and min(xs) == -9 * 150.0
    ys = sorted({y for _, y in lay.slots.values()})
    assert ys == [-300.0, -150.0, 0.0, 150.0, 300.0]  # outer wings 300 m off the path
    partial = block_layout(12)  # 5 + 5 + 2: the last row takes the central columns
    assert sorted(y for x, y in partial.slots.values() if x == -300.0) == [0.0, 150.0]


@pytest.mark.parametrize("n", [3, 25, 100])
def test_toml_text_round_trips_to_the_same_scenario(n: int) -> None:
    data = block_data(n, trigger="E1", duration_s=30.0)
    text = scenario_toml(data, "a header\nof two lines")
    assert parse_scenario(tomllib.loads(text)) == parse_scenario(data)


@pytest.mark.parametrize(
    "kwargs, field",
    [({"n": 1}, "n"), ({"n": 5, "columns": 0}, "columns"), ({"n": 5, "spacing_m": -1.0}, "spacing_m"),
     ({"n": 5, "trigger": "E9"}, "trigger")],
)
def test_bad_block_arguments_name_the_argument(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        block_data(**kwargs)


def test_shipped_block50_is_the_generated_one() -> None:
    shipped = load_scenario(ROOT / "scenarios" / "block50.toml")
    assert shipped == block_scenario(50, name="block50")


def test_command_line_prints_a_valid_file_and_refuses_bad_input(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "swarm_async.formations", "7", "--trigger", "E1"],
        capture_output=True, text=True, check=True, cwd=ROOT,
    ).stdout
    (tmp_path / "b7.toml").write_text(out)
    assert load_scenario(tmp_path / "b7.toml") == block_scenario(7, trigger="E1")
    bad = subprocess.run(
        [sys.executable, "-m", "swarm_async.formations", "1"], capture_output=True, text=True, cwd=ROOT
    )
    assert bad.returncode == 2 and "n must be" in bad.stderr
