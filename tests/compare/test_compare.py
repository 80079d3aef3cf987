"""`compare`: event-triggered against E1 on the paper's cases (fewer seeds than the 5 of the
results page; SWARM_COMPARE_SEEDS sets how many)."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agents.compare import compare
from swarm_async.scenario import load_scenario
from swarm_async.summary import RunSummary

ROOT = Path(__file__).resolve().parents[2]
SEEDS = list(range(1, int(os.environ.get("SWARM_COMPARE_SEEDS", "1")) + 1))

# (scenario, maximum solve ratio, bound on the distance error after settling)
CASES = [
    ("paper_example2_case_a.toml", 0.60, 20.0),
    ("paper_example2_case_b.toml", 0.60, 20.0),
    ("paper_example2_case_c.toml", 0.35, 30.0),
    ("paper_example2_case_d.toml", 0.35, 50.0),
]


@pytest.mark.slow
@pytest.mark.parametrize("name,max_ratio,error_bound", CASES, ids=[c[0][:-5] for c in CASES])
async def test_event_trigger_solves_less_and_keeps_the_formation(tmp_path, name, max_ratio, error_bound):
    scenario = load_scenario(ROOT / "scenarios" / name)
    async with asyncio.timeout(600):
        result = await compare(scenario, SEEDS, tmp_path, ROOT / "scenarios" / name)
    assert result["ratio"] <= max_ratio
    for seed_row in result["per_seed"]:
        assert seed_row["ratio"] == seed_row["event_solves"] / seed_row["time_solves"]
    assert result["event"]["never_settled"] == 0
    for seed in SEEDS:
        summary = RunSummary.read(tmp_path / f"event-seed{seed}" / "summary.json")
        # after settling the largest edge error never again reaches the bound
        assert summary.formation.max_distance_error_after_settle_m < error_bound
    written = json.loads((tmp_path / "compare.json").read_text())
    assert written["ratio"] == pytest.approx(result["ratio"])
    assert "Ratio" in (tmp_path / "compare.md").read_text()


@pytest.mark.slow
async def test_example3_event_trigger_solves_at_most_80_percent_without_incursion(tmp_path):
    name = "paper_example3_obstacles.toml"
    scenario = load_scenario(ROOT / "scenarios" / name)
    async with asyncio.timeout(600):
        result = await compare(scenario, SEEDS, tmp_path, ROOT / "scenarios" / name)
    assert result["ratio"] <= 0.80
    assert result["event"]["min_obstacle_clearance_m"]["mean"] > 0
    assert result["time"]["min_obstacle_clearance_m"]["mean"] > 0
    for run_dir in tmp_path.glob("*-seed*"):
        summary = RunSummary.read(run_dir / "summary.json")
        assert summary.min_obstacle_clearance_m > 0


def test_compare_command_prints_the_table_and_writes_json(tmp_path):
    """The console command on a short run (20 s) of Example I with case A's trigger."""
    scenario_file = ROOT / "scenarios" / "paper_example1.toml"
    out = tmp_path / "cmp"
    proc = subprocess.run(
        [sys.executable, "-m", "swarm_async.cli", "compare", str(scenario_file), "--seeds", "2",
         "--duration", "20", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "time-triggered (E1)" in proc.stdout and "Ratio" in proc.stdout
    data = json.loads((out / "compare.json").read_text())
    assert data["seeds"] == [1, 2]
    # Example I is itself time-triggered: both schemes are E1, so the ratio is exactly 1
    assert data["ratio"] == 1.0
    assert set(data["event"]["solves_per_uav"]) == {"1", "2", "3"}
