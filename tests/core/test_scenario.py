"""Tests for swarm_async.scenario: the strict schema, its cross-checks and overrides."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

import pytest

from swarm_async.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario,
    with_overrides,
)

from ._toml import dump, dumps

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
GOOD = ROOT / "scenarios" / "paper_example1.toml"


def good_data() -> dict[str, Any]:
    with GOOD.open("rb") as fh:
        return tomllib.load(fh)


def problems_of(data: dict[str, Any]) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "case.toml")
    return info.value.problems


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.name for p in SCENARIOS])
def test_every_shipped_scenario_loads(path):
    scenario = load_scenario(path)
    assert isinstance(scenario, Scenario)
    assert scenario.vtg.default_tracker in scenario.uav_ids


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.name for p in SCENARIOS])
def test_a_dumped_scenario_validates_back_to_the_same_scenario(path, tmp_path):
    scenario = load_scenario(path)
    again = load_scenario(dump(scenario.model_dump(mode="json"), tmp_path / "again.toml"))
    assert again == scenario


def test_example1_accessors_convert_units():
    sc = load_scenario(GOOD)
    assert sc.run.ticks == 410
    assert sc.uav_ids == [1, 2, 3]
    assert sc.neighbours(2) == [1, 3]
    assert sc.neighbours(1) == [2]
    assert sc.formation.edges[0].angle_rad == pytest.approx(math.radians(135.0))
    assert sc.uavs[0].heading_rad == pytest.approx(math.radians(10.0))
    assert sc.n_max == sc.mpc.horizon == 10  # n_max defaults to the horizon


def test_ids_and_neighbours_are_each_scenarios_own_and_callers_may_change_the_lists():
    sc = load_scenario(GOOD)
    data = sc.model_dump(mode="json")
    data["uavs"] = data["uavs"][:2]
    data["formation"]["edges"] = [e for e in data["formation"]["edges"]
                                  if {e["a"], e["b"]} <= {1, 2}]
    fewer = parse_scenario(data, "two")
    assert (fewer.uav_ids, fewer.neighbours(2), fewer.neighbours(1)) == ([1, 2], [1], [2])
    assert (sc.uav_ids, sc.neighbours(2)) == ([1, 2, 3], [1, 3])  # the first one's unchanged
    ids, joined = sc.uav_ids, sc.neighbours(2)
    ids.append(99)
    joined.clear()
    assert (sc.uav_ids, sc.neighbours(2), sc.neighbours(7)) == ([1, 2, 3], [1, 3], [])


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.name for p in SCENARIOS])
def test_ids_neighbours_and_edges_of_each_uav_are_read_off_the_formation(path):
    sc = load_scenario(path)
    edges = sc.formation.edges
    assert sc.uav_ids == sorted(u.id for u in sc.uavs)
    for uav in [*sc.uav_ids, max(sc.uav_ids) + 1]:
        assert sc.edges_of(uav) == [e for e in edges if uav in (e.a, e.b)]
        assert sc.neighbours(uav) == sorted({e.b for e in edges if e.a == uav}
                                            | {e.a for e in edges if e.b == uav})


def test_example2_cases_are_example1_with_other_triggers_and_states():
    cases = {c: load_scenario(ROOT / "scenarios" / f"paper_example2_case_{c}.toml") for c in "abcd"}
    ex1 = load_scenario(GOOD)
    for sc in cases.values():
        assert sc.vtg.segments == ex1.vtg.segments
        assert sc.mpc == ex1.mpc and sc.pso == ex1.pso
        assert sc.run.ticks == ex1.run.ticks
    assert cases["a"].trigger.conditions == cases["b"].trigger.conditions == ["E2", "E4", "E5"]
    assert cases["c"].trigger.conditions == cases["d"].trigger.conditions == ["E2", "E3", "E5"]
    assert cases["c"].trigger.eps_p_m == 30.0 and cases["d"].trigger.eps_p_m == 50.0
    assert cases["a"].trigger.eps_x_m == 8.0
    # B differs from A by its angle constraints only (the orientation of the formation)
    assert [e.angle_deg for e in cases["a"].formation.edges] != [
        e.angle_deg for e in cases["b"].formation.edges
    ]
    assert cases["a"].trigger == cases["b"].trigger
    assert cases["a"].uavs == cases["b"].uavs == cases["c"].uavs == cases["d"].uavs
    assert cases["c"].trigger.model_copy(update={"eps_p_m": 50.0}) == cases["d"].trigger


def test_unknown_keys_are_errors_at_every_level():
    for path in (("colour",), ("run", "colour"), ("mpc", "limits", "colour")):
        data = good_data()
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = 1
        assert any(".".join(path) in p for p in problems_of(data))


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_numbers_are_errors(value):
    data = good_data()
    data["mpc"]["v_cruise_mps"] = value
    assert any(p.startswith("mpc.v_cruise_mps") for p in problems_of(data))


def test_problem_paths_name_the_field():
    data = good_data()
    data["run"]["ts_s"] = -1.0
    data["uavs"][1]["speed_mps"] = "fast"
    data["pso"]["particles"] = 1
    problems = problems_of(data)
    assert len(problems) == 3
    assert {p.split(":")[0] for p in problems} == {"run.ts_s", "uavs.1.speed_mps", "pso.particles"}


def test_scenario_error_render_names_the_file_on_every_line():
    data = good_data()
    data["run"]["ts_s"] = 0.0
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "some/dir/my_case.toml")
    text = info.value.render()
    assert text.splitlines()[0].endswith("1 problem(s)")
    assert all("my_case.toml" in line for line in text.splitlines())


@pytest.mark.parametrize(
    "change, expected",
    [
        (lambda d: d["mpc"]["limits"].update(v_min=35.0), "mpc.limits: v_min"),
        (lambda d: d["mpc"].update(v_cruise_mps=40.0), "v_cruise_mps must lie within"),
        (lambda d: d["uavs"][2].update(id=2), "uavs: duplicate UAV ids [2]"),
        (lambda d: d["formation"]["edges"][0].update(a=9), "formation.edges.0.a: UAV 9"),
        (lambda d: d["formation"]["edges"][0].update(b=2), "joins UAV 2 to itself"),
        (
            lambda d: d["formation"]["edges"].append(dict(d["formation"]["edges"][0])),
            "same pair of UAVs appears twice",
        ),
        (lambda d: d["vtg"].update(default_tracker=4), "vtg.default_tracker: UAV 4"),
        (lambda d: d["trigger"].update(conditions=["E1", "E1"]), "listed twice"),
        (lambda d: d["trigger"].update(conditions=["E9"]), "unknown trigger condition"),
        (lambda d: d["trigger"].update(conditions=[]), "trigger.conditions"),
        (lambda d: d["trigger"].update(n_max=11), "trigger.n_max: 11 must not exceed"),
        (lambda d: d["trigger"].update(rho=1.0), "trigger.rho"),
        (lambda d: d["vtg"]["segments"].append({"kind": "arc", "radius_m": 100.0, "angle_deg": 0.0}), "non-zero"),
        (lambda d: d["vtg"]["segments"].append({"kind": "spiral"}), "vtg.segments.5"),
        (
            lambda d: d.update(network={"links": [{"sender": 1, "receiver": 5}]}),
            "network.links.0.receiver: UAV 5",
        ),
        (
            lambda d: d.update(
                network={"default": {"loss": {"model": "gilbert_elliott", "p_good_to_bad": 2.0, "p_bad_to_good": 0.1}}}
            ),
            "network.default.loss",
        ),
        (lambda d: d["run"].update(name="has space"), "run.name"),
    ],
)
def test_cross_checks_and_bounds(change, expected):
    data = copy.deepcopy(good_data())
    change(data)
    problems = problems_of(data)
    assert any(expected in p for p in problems), problems


def test_every_cross_check_problem_is_reported_not_only_the_first():
    data = copy.deepcopy(good_data())
    data["formation"]["edges"][0]["a"] = 7
    data["vtg"]["default_tracker"] = 9
    data["trigger"]["n_max"] = 11
    problems = problems_of(data)
    assert problems == [
        "formation.edges.0.a: UAV 7 is not in uavs",
        "vtg.default_tracker: UAV 9 is not in uavs",
        "trigger.n_max: 11 must not exceed mpc.horizon",
    ]


def test_base_port_range_must_fit_below_65536():
    data = copy.deepcopy(good_data())
    data["transport"] = {"base_port": 65000}
    data["uavs"] = [dict(data["uavs"][0], id=k) for k in range(1, 600)]
    data["formation"]["edges"] = [{"a": 1, "b": 2, "distance_m": 150.0, "angle_deg": 135.0}]
    data["vtg"]["default_tracker"] = 1
    problems = problems_of(data)
    assert any(p.startswith("transport.base_port: 65000") for p in problems), problems


def test_load_missing_and_invalid_files(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read file"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[run\n")
    with pytest.raises(ScenarioError, match="not valid TOML") as info:
        load_scenario(bad)
    assert info.value.file == bad


def test_with_overrides_applies_and_revalidates():
    sc = load_scenario(GOOD)
    over = with_overrides(sc, seed=7, trigger=["E2", "E4", "E5"], loss=0.25, delay_ticks=2, duration_s=10.0)
    assert over.run.seed == 7 and over.run.ticks == 20
    assert over.trigger.conditions == ["E2", "E4", "E5"]
    assert over.network.default.loss.probability == 0.25
    assert over.network.default.delay_ticks == 2
    assert sc.run.seed == 1  # the original is untouched
    with pytest.raises(ScenarioError, match="probability"):
        with_overrides(sc, loss=1.5)
    with pytest.raises(ScenarioError, match="unknown trigger"):
        with_overrides(sc, trigger=["E0"])


def test_the_toml_writer_leaves_out_none_and_quotes_odd_keys():
    text = dumps({"t": {"a": None, "b": 1, "odd key": "x"}})
    assert "a =" not in text
    assert tomllib.loads(text) == {"t": {"b": 1, "odd key": "x"}}
