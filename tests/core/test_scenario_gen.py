"""The scenario generator: every draw from a seed is a valid, flyable scenario, the same
every time, and its TOML replays it exactly."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_async.cli import main
from swarm_async.scenario import load_scenario
from swarm_async.scenario_gen import (
    FORMATION_KINDS,
    GeneratorError,
    generate,
    generate_data,
    generated_toml,
    flyable_problems,
    slot_speed_ratio,
)

seeds = st.integers(min_value=0, max_value=2**32 - 1)


@settings(max_examples=60, deadline=None)
@given(seed=seeds, n_min=st.integers(3, 20), extra=st.integers(0, 30))
def test_every_draw_validates_and_is_flyable(seed: int, n_min: int, extra: int) -> None:
    n_max = n_min + extra
    sc = generate(seed, n_min=n_min, n_max=n_max)
    assert n_min <= len(sc.uavs) <= n_max
    assert flyable_problems(sc) == []
    assert len(sc.formation.edges) >= len(sc.uavs) - 1
    lim, v = sc.mpc.limits, sc.mpc.v_cruise_mps
    starts = np.array([u.position_m for u in sc.uavs])
    gaps = np.hypot(*(starts[:, None] - starts[None]).transpose(2, 0, 1))
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= sc.mpc.separation_m + sc.safety.separation_margin_m
    for o in sc.obstacles.items:
        assert np.hypot(*(starts - np.array(o.center_m)).T).min() > o.radius_m + o.safe_distance_m
    for seg in sc.vtg.segments:
        if seg.kind == "arc":
            assert v / seg.radius_m <= lim.omega_max / 2


def test_a_formation_turning_as_one_body_asks_its_deep_slots_for_more_speed() -> None:
    """Rigid rotation about the tracker at omega = v / r: a slot 600 m behind on a 600 m arc
    flies hypot(1, 1) v; one 150 m to the outside of the turn (1 + 1/4) v. A column of 12
    (liveness finding, generated seed 4 before this rule: 1.6 km deep, arcs of 733 and 918 m,
    the tail asked for 75 m/s against v_max 35, its formation never re-formed, soft mode
    too) is now drawn with arcs it can turn on, and the old arcs are named unflyable."""
    assert slot_speed_ratio(-600.0, 0.0, 600.0) == pytest.approx(math.sqrt(2.0))
    assert slot_speed_ratio(0.0, 150.0, 600.0) == pytest.approx(1.25)
    assert slot_speed_ratio(0.0, -150.0, 600.0) == pytest.approx(1.25)  # the other turn
    column = generate(4, n_min=12, n_max=12, formation="column")
    assert flyable_problems(column) == []
    v_max = column.mpc.limits.v_max
    tight = column.model_copy(update={"vtg": column.vtg.model_copy(update={"segments": [
        seg.model_copy(update={"radius_m": 733.0}) if seg.kind == "arc" else seg
        for seg in column.vtg.segments]})})
    problems = flyable_problems(tight)
    assert problems and all(f"(v_max {v_max:g})" in p for p in problems), problems


@settings(max_examples=25, deadline=None)
@given(seed=seeds)
def test_a_draw_is_the_same_every_time(seed: int) -> None:
    assert generate_data(seed, n_max=20) == generate_data(seed, n_max=20)


@settings(max_examples=20, deadline=None)
@given(seed=seeds, kind=st.sampled_from(FORMATION_KINDS))
def test_the_toml_replays_the_draw_exactly(seed: int, kind: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    path = tmp_path_factory.mktemp("gen") / "drawn.toml"
    options = dict(n_min=3, n_max=4, formation=kind)
    path.write_text(generated_toml(seed, **options), encoding="utf-8")
    assert load_scenario(path).model_dump() == generate(seed, **options).model_dump()


def test_every_kind_and_path_shape_is_drawn() -> None:
    kinds = {generate_data(s, n_max=12)["generated"]["kind"] for s in range(120)}
    assert kinds == set(FORMATION_KINDS)
    arcs = {sum(1 for g in generate(s, n_max=8).vtg.segments if g.kind == "arc") for s in range(40)}
    assert arcs == {1, 2, 3}
    turns = [g.angle_deg for s in range(40) for g in generate(s, n_max=8).vtg.segments if g.kind == "arc"]
    assert min(turns) < 0 < max(turns)
    assert any(len(generate(s, n_max=8).obstacles.items) == 0 for s in range(40))
    assert any(len(generate(s, n_max=8).obstacles.items) >= 2 for s in range(40))


def test_options_pin_the_formation_the_arcs_and_the_obstacles() -> None:
    sc = generate(11, n_min=7, n_max=7, formation="arrowhead", arcs=2, obstacles=2)
    assert len(sc.uavs) == 7 and len(sc.obstacles.items) == 2
    assert sum(1 for g in sc.vtg.segments if g.kind == "arc") == 2
    data = generate_data(11, n_min=7, n_max=7, formation="arrowhead", arcs=2, obstacles=2)
    assert data["generated"]["kind"] == "arrowhead"
    assert not math.isnan(sc.run.duration_s)


@pytest.mark.parametrize(
    ("options", "named"),
    [({"n_min": 1}, "n_min"), ({"n_min": 9, "n_max": 4}, "n_min"), ({"formation": "wedge"}, "formation"),
     ({"arcs": 9}, "arcs"), ({"obstacles": -1}, "obstacles"),
     ({"n_min": 30, "n_max": 30, "formation": "line_abreast"}, "formation")],
)
def test_bad_options_are_named(options: dict[str, object], named: str) -> None:
    with pytest.raises(GeneratorError, match=named):
        generate_data(1, **options)  # type: ignore[arg-type]


def test_generate_command_writes_the_file_and_rejects_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "g.toml"
    assert main(["generate", "--seed", "5", "--n-max", "9", "--out", str(out)]) == 0
    assert load_scenario(out).model_dump() == generate(5, n_max=9).model_dump()
    bad = tmp_path / "bad.toml"
    assert main(["generate", "--seed", "5", "--formation", "wedge", "--out", str(bad)]) == 2
    assert "formation" in capsys.readouterr().err and not bad.exists()
