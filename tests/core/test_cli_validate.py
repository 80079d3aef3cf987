"""``swarm-async validate`` through the real console script (a subprocess per case)."""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from ._toml import dump

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
GOOD = ROOT / "scenarios" / "paper_example1.toml"


def _console_script() -> str:
    beside = Path(sys.executable).with_name("swarm-async")
    if beside.exists():
        return str(beside)
    found = shutil.which("swarm-async")
    if found is None:
        pytest.skip("the swarm-async console script is not installed")
    return found


def validate(path: Path | str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [_console_script(), "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )


def good_data() -> dict[str, Any]:
    with GOOD.open("rb") as fh:
        return tomllib.load(fh)


def test_there_are_scenario_files():
    names = {p.name for p in SCENARIOS}
    assert "paper_example1.toml" in names
    assert len(SCENARIOS) >= 1


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.name for p in SCENARIOS])
def test_validate_accepts_every_shipped_scenario(path):
    proc = validate(path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("OK: ")
    assert path.name in proc.stdout
    assert "Traceback" not in proc.stderr


def test_validate_summary_names_the_run_and_its_size():
    proc = validate(GOOD)
    assert proc.returncode == 0
    assert "paper_example1" in proc.stdout
    assert "3 UAVs" in proc.stdout and "410 ticks" in proc.stdout and "{E1}" in proc.stdout


def _set(data: dict[str, Any], path: str, value: Any) -> None:
    *parents, last = path.split(".")
    node: Any = data
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def edit(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    return lambda data: _set(data, path, value)


# (case id, edit of the good scenario, strings stderr must contain besides the file name)
BAD_CASES: list[tuple[str, Callable[[dict[str, Any]], None], list[str]]] = [
    ("unknown_key_top", edit("colour", "blue"), ["colour", "Extra inputs"]),
    ("unknown_key_nested", edit("mpc.horizonn", 12), ["mpc.horizonn"]),
    ("unknown_key_in_uav", edit("uavs.1.altitude_m", 100.0), ["uavs.1.altitude_m"]),
    ("wrong_type_number", edit("uavs.0.speed_mps", "fast"), ["uavs.0.speed_mps"]),
    ("wrong_type_table", edit("pso", 40), ["pso"]),
    ("wrong_type_int", edit("mpc.horizon", 10.5), ["mpc.horizon"]),
    ("ts_zero", edit("run.ts_s", 0.0), ["run.ts_s", "greater than 0"]),
    ("ts_negative", edit("run.ts_s", -0.5), ["run.ts_s"]),
    ("v_min_above_v_max", edit("mpc.limits.v_min", 40.0), ["mpc.limits", "v_min"]),
    ("v_min_equal_v_max", edit("mpc.limits.v_min", 35.0), ["mpc.limits", "v_min"]),
    ("duplicate_uav_ids", edit("uavs.2.id", 1), ["uavs", "duplicate UAV ids [1]"]),
    (
        "edge_unknown_uav",
        edit("formation.edges.1.b", 7),
        ["formation.edges.1.b", "UAV 7 is not in uavs"],
    ),
    (
        "unknown_trigger",
        edit("trigger.conditions", ["E2", "E9"]),
        ["trigger.conditions", "E9"],
    ),
    (
        "obstacle_radius_negative",
        edit("obstacles", {"items": [{"id": 1, "center_m": [900.0, 50.0], "radius_m": -5.0,
                                      "safe_distance_m": 20.0}]}),
        ["obstacles.items.0.radius_m", "greater than 0"],
    ),
    (
        "obstacle_safe_distance_zero",
        edit("obstacles", {"items": [{"id": 1, "center_m": [900.0, 50.0], "radius_m": 40.0,
                                      "safe_distance_m": 0.0}]}),
        ["obstacles.items.0.safe_distance_m", "greater than 0"],
    ),
    (
        "obstacle_center_one_number",
        edit("obstacles", {"items": [{"id": 1, "center_m": [900.0], "radius_m": 40.0,
                                      "safe_distance_m": 20.0}]}),
        ["obstacles.items.0.center_m"],
    ),
    (
        "obstacle_unknown_key",
        edit("obstacles", {"items": [{"id": 1, "center_m": [900.0, 50.0], "radius_m": 40.0,
                                      "safe_distance_m": 20.0, "height_m": 30.0}]}),
        ["obstacles.items.0.height_m", "Extra inputs"],
    ),
    (
        "loss_probability_above_one",
        edit("network", {"default": {"loss": {"model": "bernoulli", "probability": 1.5}}}),
        ["network.default.loss", "probability"],
    ),
    (
        "loss_probability_negative",
        edit("network", {"default": {"loss": {"model": "bernoulli", "probability": -0.1}}}),
        ["network.default.loss", "probability"],
    ),
]


@pytest.mark.parametrize("case, change, expected", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_validate_rejects_a_bad_scenario_naming_the_field_and_file(tmp_path, case, change, expected):
    data = copy.deepcopy(good_data())
    change(data)
    bad = dump(data, tmp_path / f"bad_{case}.toml")
    proc = validate(bad)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert bad.name in proc.stderr
    for text in expected:
        assert text in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not proc.stdout.startswith("OK")


def test_validate_lists_every_problem_of_a_file(tmp_path):
    data = good_data()
    _set(data, "run.ts_s", 0.0)
    _set(data, "mpc.limits.v_min", 50.0)
    _set(data, "uavs.0.colour", "red")
    proc = validate(dump(data, tmp_path / "three.toml"))
    assert proc.returncode == 2
    assert "3 problem(s)" in proc.stderr
    for field in ("run.ts_s", "mpc.limits", "uavs.0.colour"):
        assert field in proc.stderr


def test_validate_missing_file_exits_2_without_traceback(tmp_path):
    missing = tmp_path / "no_such_scenario.toml"
    proc = validate(missing)
    assert proc.returncode == 2
    assert "no_such_scenario.toml" in proc.stderr
    assert "cannot read file" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_validate_invalid_toml_exits_2_without_traceback(tmp_path):
    broken = tmp_path / "broken.toml"
    broken.write_text(GOOD.read_text(encoding="utf-8").replace("[run]", "[run", 1), encoding="utf-8")
    proc = validate(broken)
    assert proc.returncode == 2
    assert "broken.toml" in proc.stderr
    assert "not valid TOML" in proc.stderr
    assert "line 1" in proc.stderr or "line" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_validate_a_directory_exits_2_without_traceback(tmp_path):
    proc = validate(tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr


def test_the_toml_writer_round_trips_the_good_scenario(tmp_path):
    data = good_data()
    with dump(data, tmp_path / "copy.toml").open("rb") as fh:
        assert tomllib.load(fh) == data
    proc = validate(tmp_path / "copy.toml")
    assert proc.returncode == 0, proc.stderr


# -- files a new user might hand over (issue 11): exit 2, one line naming the file ------------


def _good_text() -> str:
    return GOOD.read_text(encoding="utf-8")


def _edited(change: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    def write(path: Path) -> None:
        data = copy.deepcopy(good_data())
        change(data)
        dump(data, path)
    return write


def _drop_edge_of_uav_3(data: dict[str, Any]) -> None:
    data["formation"]["edges"] = [e for e in data["formation"]["edges"] if 3 not in (e["a"], e["b"])]


# (case id, writer of the file, text the problem line must contain)
BAD_FILES: list[tuple[str, Callable[[Path], None], str]] = [
    ("random_bytes", lambda p: p.write_bytes(bytes(range(256)) * 4), "not a UTF-8 TOML file"),
    ("utf16", lambda p: p.write_text(_good_text(), encoding="utf-16"), "not a UTF-8 TOML file"),
    ("utf16_be_no_bom", lambda p: p.write_bytes(_good_text().encode("utf-16-be")),
     "not valid TOML"),
    ("nul_bytes", lambda p: p.write_bytes(b"\x00" * 64), "not valid TOML"),
    ("ts_above_duration", _edited(edit("run.ts_s", 500.0)), "at least one"),
    ("huge_duration", _edited(edit("run.duration_s", 1e300)), "10,000,000 ticks"),
    ("tiny_ts", _edited(edit("run.ts_s", 1e-9)), "10,000,000 ticks"),
    ("uav_in_no_edge", _edited(_drop_edge_of_uav_3), "uavs.2: UAV 3 is in no formation edge"),
    ("deep_nesting", lambda p: p.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n"),
     "TOML"),
    ("fault_unknown_uav", _edited(edit("faults", [{"kind": "kill", "uav": 9, "at_s": 1.0}])),
     "faults.0: UAV(s) [9] not in uavs"),
    ("fault_after_end", _edited(edit("faults", [{"kind": "kill", "uav": 1, "at_s": 900.0}])),
     "faults.0.at_s"),
    ("restart_without_kill",
     _edited(edit("faults", [{"kind": "restart", "uav": 1, "at_s": 10.0}])), "needs an earlier kill"),
    ("fault_unknown_kind", _edited(edit("faults", [{"kind": "zap", "uav": 1, "at_s": 1.0}])),
     "faults.0"),
    ("partition_of_everyone",
     _edited(edit("faults", [{"kind": "partition", "uavs": [1, 2, 3], "at_s": 1.0,
                              "duration_s": 2.0}])), "faults.0.uavs"),
    ("skew_in_lockstep",
     _edited(edit("faults", [{"kind": "clock_skew", "uav": 1, "offset_s": 0.5}])), "realtime"),
]


@pytest.mark.parametrize("case, write, expected", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_a_bad_file_exits_2_with_a_line_naming_the_file_and_problem(tmp_path, case, write, expected):
    bad = tmp_path / f"bad_{case}.toml"
    write(bad)
    proc = validate(bad)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    assert not proc.stdout.startswith("OK")
    lines = [line for line in proc.stderr.splitlines() if expected in line]
    assert lines, proc.stderr
    assert all(bad.name in line for line in lines), proc.stderr


def test_a_uav_that_flies_alone_on_purpose_is_accepted(tmp_path):
    data = copy.deepcopy(good_data())
    _drop_edge_of_uav_3(data)
    data["uavs"][2]["flies_alone"] = True
    proc = validate(dump(data, tmp_path / "alone.toml"))
    assert proc.returncode == 0, proc.stderr
    data["formation"]["edges"] = good_data()["formation"]["edges"]  # now it is in an edge
    proc = validate(dump(data, tmp_path / "not_alone.toml"))
    assert proc.returncode == 2 and "uavs.2.flies_alone" in proc.stderr


@pytest.mark.parametrize("spec, expected", [
    ("kind=kill,uav=x,at_s=4", "kill.uav"),
    ("uav=3,at_s=4", "no kind="),
    ("kind=kill,uav=3", "kill.at_s: Field required"),
    ("kind=zap,uav=1,at_s=1", "kind"),
    ("kind=kill,,uav=1", "is not key=value"),
    ("kind=pause,uav=1,at_s=1,duration_s=-1", "pause.duration_s"),
    ("kind=kill,uav=1,uav=2,at_s=1", "uav given twice"),
    ("kind=kill,uav=7,at_s=1", "UAV(s) [7] not in uavs"),
    ("kind=kill,uav=1,at_s=1e9", "faults.0.at_s"),
])
def test_a_malformed_fault_option_exits_2_naming_it(tmp_path, spec, expected):
    proc = subprocess.run(
        [_console_script(), "run", str(GOOD), "--transport", "memory", "--no-dashboard",
         "--out", str(tmp_path / "never"), "--fault", spec],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    assert "<command line>" in proc.stderr and expected in proc.stderr, proc.stderr
    assert not (tmp_path / "never").exists()


def test_a_json_scenario_is_validated_as_strictly_as_toml(tmp_path):
    """A results folder's ``scenario.json`` is a scenario file too: the same rules, the same
    field paths in the error, exit 2; broken JSON is named as such, never a traceback."""
    import json

    from swarm_async.scenario import ScenarioError, load_scenario

    good = tmp_path / "good.json"
    good.write_text(json.dumps(good_data()), encoding="utf-8")
    assert load_scenario(good) == load_scenario(GOOD)
    data = good_data()
    data["mpc"]["v_cruise_mps"] = 99.0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data), encoding="utf-8")
    proc = validate(bad)
    assert proc.returncode == 2
    assert "bad.json: mpc: v_cruise_mps must lie within [limits.v_min, limits.v_max]" in proc.stderr
    assert "Traceback" not in proc.stderr
    for text, expected in (('{"run": ', "not valid JSON"), ("[1, 2]", "must be an object"),
                           ("[" * 100000, "nested too deeply")):
        broken = tmp_path / "broken.json"
        broken.write_text(text, encoding="utf-8")
        with pytest.raises(ScenarioError, match=expected):
            load_scenario(broken)
