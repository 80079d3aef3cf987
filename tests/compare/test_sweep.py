"""`sweep`: the loss x delay survival grid, its verdicts and its files, on short runs."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.sweep import sweep, verdict
from swarm_async.scenario import ScenarioError, bursty_loss, load_scenario, with_overrides
from swarm_async.summary import RunSummary

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"
CLI = Path(sys.executable).with_name("swarm-async")


def test_grid_cells_count_losses_and_judge_every_run(tmp_path):
    sc = with_overrides(load_scenario(CASE_A), duration_s=40.0)
    result = sweep(sc, [0.0, 0.5], [0, 3], [1, 2], tmp_path, CASE_A)
    cells = {(c["loss"], c["delay_ticks"]): c for c in result["cells"]}
    assert sorted(cells) == [(0.0, 0), (0.0, 3), (0.5, 0), (0.5, 3)]
    assert cells[(0.0, 0)]["dropped_share"] == 0.0
    assert 0.4 < cells[(0.5, 0)]["dropped_share"] < 0.6
    for (loss, delay), cell in cells.items():
        runs = [RunSummary.read(tmp_path / f"loss{loss:g}-delay{delay}-seed{seed}" / "summary.json")
                for seed in (1, 2)]
        assert cell["runs"] == 2
        assert cell["survived"] == sum(1 for s in runs if not verdict(s, sc))
        assert cell["min_separation_m"] == min(s.min_separation_m for s in runs)
        # the overrides reached the runs
        copy = json.loads((tmp_path / f"loss{loss:g}-delay{delay}-seed1" / "scenario.json")
                          .read_text())
        assert copy["network"]["default"]["delay_ticks"] == delay
    written = json.loads((tmp_path / "sweep.json").read_text())
    assert written["cells"] == json.loads(json.dumps(result["cells"]))
    table = (tmp_path / "sweep.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| scenario | 0")]
    assert len(rows) == 4


def test_parallel_workers_give_the_same_grid_and_modes_fly_side_by_side(tmp_path):
    sc = with_overrides(load_scenario(CASE_A), duration_s=20.0)
    serial = sweep(sc, [0.3], [1], [1, 2], tmp_path / "serial", CASE_A,
                   safety_modes=["hard", "soft"], jobs=1)
    parallel = sweep(sc, [0.3], [1], [1, 2], tmp_path / "parallel", CASE_A,
                     safety_modes=["hard", "soft"], jobs=2)
    assert [c["safety"] for c in serial["cells"]] == ["hard", "soft"]
    assert serial["cells"] == parallel["cells"]
    for mode in ("hard", "soft"):
        copy = json.loads((tmp_path / "serial" / f"{mode}-loss0.3-delay1-seed1" / "scenario.json")
                          .read_text())
        assert copy["safety"]["mode"] == mode
        a = (tmp_path / "serial" / f"{mode}-loss0.3-delay1-seed2" / "trajectory.csv").read_bytes()
        b = (tmp_path / "parallel" / f"{mode}-loss0.3-delay1-seed2" / "trajectory.csv").read_bytes()
        assert a == b


def test_random_obstacles_replace_the_scenarios_and_reach_every_run(tmp_path):
    ex3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"
    sc = with_overrides(load_scenario(ex3), duration_s=10.0)
    result = sweep(sc, [0.0], [0], [1, 2], tmp_path, ex3, random_obstacles=3)
    assert result["obstacles"] == "3 random per run (seeded)"
    fields = []
    for seed in (1, 2):
        copy = json.loads((tmp_path / f"loss0-delay0-seed{seed}" / "scenario.json").read_text())
        fields.append(copy["obstacles"]["items"])
        assert len(copy["obstacles"]["items"]) == 3
    assert fields[0] != fields[1]  # each run's seed draws its own field


def test_verdict_names_what_failed(tmp_path):
    from tests.report.conftest import write_synthetic_run

    sc = load_scenario(CASE_A)
    ok = RunSummary.read(write_synthetic_run(tmp_path / "run") / "summary.json").model_copy(
        update={"complete": True, "min_separation_m": 100.0, "min_obstacle_clearance_m": None,
                "ticks_without_single_tracker": 0})
    assert verdict(ok, sc) == []
    bad = ok.model_copy(update={
        "complete": False, "formation": ok.formation.model_copy(update={"settle_time_s": None}),
        "min_separation_m": 40.0, "min_obstacle_clearance_m": -3.0,
        "ticks_without_single_tracker": 2})
    assert verdict(bad, sc) == ["incomplete", "never settled", "separation 40.0 m",
                                "obstacle incursion -3.0 m", "2 ticks without one tracker"]


def test_bursty_loss_has_the_asked_mean_rate_and_burst():
    spec = bursty_loss(0.3, 5.0)
    p_gb, p_bg = spec["p_good_to_bad"], spec["p_bad_to_good"]
    assert p_bg == pytest.approx(0.2)  # mean burst 1 / p_bg = 5 messages
    assert p_gb / (p_gb + p_bg) == pytest.approx(0.3)  # stationary share of Bad = loss
    assert bursty_loss(0.3, None) == {"model": "bernoulli", "probability": 0.3}
    with pytest.raises(ScenarioError, match="--burst-length: bursts of 2 messages cannot"):
        bursty_loss(0.9, 2.0)
    with pytest.raises(ScenarioError, match="--burst-length"):
        bursty_loss(0.3, 0.5)


def test_sweep_command_rejects_a_bad_grid_before_running(tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([str(CLI), "sweep", str(CASE_A), "--loss", "0,1.5", "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "network.default.loss.bernoulli.probability" in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_random_scenario_sweep_flies_each_seeds_own_draw(tmp_path):
    from swarm_async.cli import main
    from swarm_async.scenario_gen import generate

    out = tmp_path / "random"
    code = main(["sweep", "--random-scenario", "--n-range", "3-4", "--loss", "0",
                 "--delay-ticks", "2", "--seeds", "2", "--first-seed", "5", "--duration", "6",
                 "--jobs", "1", "--out", str(out)])
    assert code == 0
    result = json.loads((out / "sweep.json").read_text())
    assert result["random_scenario"] is True and result["cells"][0]["runs"] == 2
    for seed in (5, 6):
        flown = json.loads((out / f"loss0-delay2-seed{seed}" / "scenario.json").read_text())
        drawn = generate(seed, n_min=3, n_max=4)
        assert flown["run"]["name"] == drawn.run.name
        assert len(flown["uavs"]) == len(drawn.uavs)
        assert flown["network"]["default"]["delay_ticks"] == 2
    assert main(["sweep", "--random-scenario", str(CASE_A), "--seeds", "1"]) == 2
    assert main(["sweep", "--random-scenario", "--n-range", "9-3", "--seeds", "1"]) == 2


def test_a_sweep_runs_scenario_json_replays_it_with_run_byte_for_byte(tmp_path):
    """A sweep run's results folder is its own replay: ``swarm-async run DIR/scenario.json``
    flies the run as swept (its seed, random obstacles, bursty loss, delay, safety mode), not
    the base file the sweep started from."""
    ex3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"
    swept = tmp_path / "swept"
    r = subprocess.run([str(CLI), "sweep", str(ex3), "--random-obstacles", "3", "--safety", "hard",
                        "--loss", "0.5", "--burst-length", "5", "--delay-ticks", "4",
                        "--seeds", "1", "--first-seed", "7", "--duration", "25", "--jobs", "1",
                        "--out", str(swept)], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    run_dir = swept / "hard-loss0.5-delay4-seed7"
    replay = tmp_path / "replay"
    r = subprocess.run([str(CLI), "run", str(run_dir / "scenario.json"), "--no-dashboard",
                        "--out", str(replay)], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert (replay / "trajectory.csv").read_bytes() == (run_dir / "trajectory.csv").read_bytes()
    # the base file flies another run: its own obstacles, no loss
    assert json.loads((replay / "scenario.json").read_text()) == json.loads(
        (run_dir / "scenario.json").read_text())
    assert load_scenario(ex3).obstacles != load_scenario(run_dir / "scenario.json").obstacles
