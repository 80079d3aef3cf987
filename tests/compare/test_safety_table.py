"""bench/safety_table.py prints a sweep's per-cell safety table from its sweep.json: every
cell flown with its runs, failures and 95 % bound, the totals per safety mode, and for a
sweep joined part-way (``sweep-merge --partial``) how much of it is recorded."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from agents.sweep import merge, sweep
from swarm_async.scenario import load_scenario, with_overrides
from swarm_async.sweep_grid import Shard

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"


def table_of(*folders: Path) -> list[str]:
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "safety_table.py"),
                        *map(str, folders)], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return r.stdout.splitlines()


def test_table_lists_each_cell_and_marks_a_partial_join(tmp_path: Path) -> None:
    scenario = with_overrides(load_scenario(CASE_A), duration_s=8.0)
    whole, half = tmp_path / "whole", tmp_path / "half"
    sweep(scenario, [0.0, 0.4], [1], [1], whole, CASE_A, safety_modes=["hard"])
    sweep(scenario, [0.0, 0.4], [1], [1], half, CASE_A, safety_modes=["hard"], shard=Shard(1, 2))
    merge([half], tmp_path / "packed", partial=True)

    lines = table_of(whole)
    cells = [line for line in lines if line.startswith("| hard | 0")]
    assert [line.split(" | ")[1:3] for line in cells] == [["0", "1"], ["0.4", "1"]]
    assert all(line.split(" | ")[3].endswith("/1") for line in cells)  # one run each
    # the totals: 2 hard runs, no incursion or breach (8 s is too short to settle, so the
    # liveness column is theirs), and 0 safety failures in 2 bound the rate below 78 %
    totals = [line for line in lines if line.startswith("| hard | 2 |")]
    assert len(totals) == 1 and totals[0].split(" | ")[3:6] == ["0", "0", "78 %"], totals
    assert not any(line.startswith("*Incomplete") for line in lines)

    packed = table_of(tmp_path / "packed")
    assert "*Incomplete: 1 of the sweep's 2 runs recorded; a cell not listed is not flown " \
           "yet (`--resume` goes on).*" in packed
    assert len([line for line in packed if line.startswith("| hard | 0")]) == 1
