"""The safety evidence shipped in docs/evidence/safety (bench/safety_evidence.sh's sweeps,
packed with ``sweep-merge --partial``): each folder is that script's sweep of the scenario
as shipped (so ``--resume`` on a copy goes on flying it), its sweep.json is its rows' own
table, and docs/results.md shows the tables bench/safety_table.py prints from it. The same
for docs/evidence/harshest-hard-1000, the harshest hard cell at 1,000 seeds."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.sweep import result_of
from agents.sweep_store import RowStore, read_plan
from swarm_async.scenario import load_scenario
from swarm_async.sweep_grid import SweepGrid, grid_runs, plan_digest

ROOT = Path(__file__).resolve().parents[2]
EVIDENCE = ROOT / "docs" / "evidence" / "safety"
SCENARIO = ROOT / "scenarios" / "paper_example3_obstacles.toml"
SWEEPS = ("scenario-bernoulli", "scenario-bursty", "random3-bernoulli", "random3-bursty")
FOLDERS = sorted(p for p in EVIDENCE.iterdir() if p.is_dir()) if EVIDENCE.is_dir() else []
HARSHEST = ROOT / "docs" / "evidence" / "harshest-hard-1000"


def test_evidence_is_shipped() -> None:
    assert FOLDERS, f"no sweep folder under {EVIDENCE}"
    assert {p.name for p in FOLDERS} <= set(SWEEPS)


def shipped_sweep(folder: Path) -> tuple[SweepGrid, list[dict]]:
    """``folder``'s grid and rows, after checking that it is a sweep of the scenario as
    shipped, that no run missed a deadline (so each row is its seed's run) and that its
    sweep.json is its rows' own table (marked incomplete when runs are missing)."""
    plan = read_plan(folder)
    grid = SweepGrid.model_validate(plan["grid"])
    assert plan["digest"] == plan_digest([load_scenario(SCENARIO)], grid), (
        f"{folder} was flown on another {SCENARIO.name} (or Scenario model): re-fly it, or, "
        "if bench/same_logs.sh shows the runs unchanged, re-pack it")
    rows = RowStore.read_folder(folder)
    planned = [r.name for r in grid_runs(grid)]
    assert rows and {r["run"] for r in rows} <= set(planned)
    assert all(r["missed_ticks"] == 0 for r in rows)  # no deadline missed: each run its seed's
    result = json.loads((folder / "sweep.json").read_text())
    expected = result_of(plan["header"], grid, rows)
    if len(rows) < len(planned):
        expected["incomplete"] = {"runs_recorded": len(rows), "runs_planned": len(planned)}
    assert result == expected
    return grid, rows


def assert_results_md_shows_tables_of(folder: Path, least_lines: int) -> None:
    """docs/results.md has every table line ``bench/safety_table.py folder`` prints (more
    than ``least_lines`` of them)."""
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "safety_table.py"), str(folder)],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    table_lines = [line for line in out.stdout.splitlines() if line.startswith("| ")]
    assert len(table_lines) > least_lines
    results = (ROOT / "docs" / "results.md").read_text().splitlines()
    missing = [line for line in table_lines if line not in results]
    assert not missing, f"docs/results.md lacks {len(missing)} lines, e.g. {missing[0]!r}"


@pytest.mark.parametrize("folder", FOLDERS, ids=[p.name for p in FOLDERS])
def test_folder_is_the_scripts_sweep_and_its_table_is_its_rows(folder: Path) -> None:
    grid, _ = shipped_sweep(folder)
    assert (grid.random_obstacles == 3) == folder.name.startswith("random3")
    assert (grid.burst_length is not None) == folder.name.endswith("bursty")
    assert grid.seeds == list(range(1, 101)) and grid.safety_modes == ["hard", "soft"]


def test_results_md_shows_the_shipped_tables() -> None:
    assert_results_md_shows_tables_of(EVIDENCE, 10)


def test_harshest_cell_is_its_sweep_at_1000_seeds_and_results_md_shows_it() -> None:
    grid, rows = shipped_sweep(HARSHEST)
    assert (grid.random_obstacles, grid.burst_length, grid.losses, grid.delays) == (3, 5.0, [0.5], [4])
    assert grid.seeds == list(range(1, 1001)) and grid.safety_modes == ["hard"]
    assert len(rows) == 1000  # complete
    assert_results_md_shows_tables_of(HARSHEST, 3)
