"""Strict types in scenario files and starts outside obstacles: a boolean is not a number,
a string is not a list, a UAV does not start inside an obstacle's R; each is exit 2 from
``swarm-async validate`` (and ``run``) naming the field, with nothing written."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from swarm_async.scenario import ScenarioError, parse_scenario

from ._toml import dump

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"
EXAMPLE3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"


def _data(path: Path) -> dict[str, Any]:
    return tomllib.loads(path.read_text(encoding="utf-8"))


def _problems(data: dict[str, Any]) -> list[str]:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "case.toml")
    return err.value.problems


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "swarm_async.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(("table", "key", "value", "field"), [
    ("run", "duration_s", True, "run.duration_s"),  # a boolean is not a number
    ("run", "seed", False, "run.seed"),
    ("mpc", "horizon", True, "mpc.horizon"),
    ("trigger", "conditions", "E1", "trigger.conditions"),  # a string is not a list
    ("run", "name", 7, "run.name"),  # a number is not a string
])
def test_a_value_of_the_wrong_type_is_an_error_naming_its_field(
        table: str, key: str, value: Any, field: str) -> None:
    data = _data(EXAMPLE1)
    data.setdefault(table, {})[key] = value
    problems = _problems(data)
    assert any(p.startswith(f"{field}:") for p in problems), problems


def test_a_position_given_as_a_string_is_an_error() -> None:
    data = _data(EXAMPLE1)
    data["uavs"][1]["position_m"] = "0, 0"
    assert any(p.startswith("uavs.1.position_m:") for p in _problems(data))


def test_whole_numbers_still_are_numbers() -> None:
    data = _data(EXAMPLE1)
    data["run"]["duration_s"] = 60  # an int where a float is declared
    assert parse_scenario(data).run.duration_s == 60.0


def test_duration_true_is_exit_2_from_validate_and_run_writes_nothing(tmp_path: Path) -> None:
    data = _data(EXAMPLE1)
    data["run"]["duration_s"] = True
    bad = tmp_path / "bool_duration.toml"
    dump(data, bad)
    result = _cli("validate", str(bad))
    assert result.returncode == 2, result.stdout + result.stderr
    assert "run.duration_s" in result.stderr
    out = tmp_path / "out"
    result = _cli("run", str(bad), "--out", str(out), "--no-dashboard")
    assert result.returncode == 2 and "run.duration_s" in result.stderr
    assert not out.exists()


def test_a_start_inside_an_obstacle_is_exit_2_naming_the_uav_and_the_obstacle(tmp_path: Path) -> None:
    data = _data(EXAMPLE3)
    obstacle = data["obstacles"]["items"][0]
    data["uavs"][2]["position_m"] = [obstacle["center_m"][0] + 1.0, obstacle["center_m"][1]]
    uav, oid = data["uavs"][2]["id"], obstacle["id"]
    problems = _problems(data)
    assert any(p.startswith("uavs.2.position_m:") and f"UAV {uav} " in p
               and f"obstacle {oid} " in p for p in problems), problems
    bad = tmp_path / "start_in_obstacle.toml"
    dump(data, bad)
    result = _cli("validate", str(bad))
    assert result.returncode == 2
    assert f"UAV {uav} starts inside obstacle {oid}" in result.stderr


def test_a_start_outside_r_but_inside_the_safe_distance_is_allowed() -> None:
    data = _data(EXAMPLE3)
    obstacle = data["obstacles"]["items"][0]
    r = obstacle["radius_m"] + 0.5 * obstacle["safe_distance_m"]
    data["uavs"][2]["position_m"] = [obstacle["center_m"][0] - r, obstacle["center_m"][1]]
    parse_scenario(data)
