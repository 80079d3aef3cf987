"""bench/generated_table.py on a real random-scenario sweep: every recorded run counted in
its cell, a run its sweep was interrupted in left out and named, and a run with ticks
without one tracker listed with how many trackers those ticks had (from its trajectory)."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from swarm_async.cli import main

ROOT = Path(__file__).resolve().parents[2]


def table_of(*folders: Path) -> str:
    done = subprocess.run([sys.executable, "bench/generated_table.py", *map(str, folders)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert done.returncode == 0, done.stderr
    return done.stdout


def cell_row(table: str, cell: str) -> list[str]:
    row = next(line for line in table.splitlines() if line.startswith(f"| {cell} |"))
    return [c.strip() for c in row.strip("|").split("|")]


def test_generated_table_counts_runs_leaves_out_interrupted_ones_and_names_tracker_counts(
        tmp_path: Path) -> None:
    sweep = tmp_path / "chunk1" / "nominal-delay2"
    assert main(["sweep", "--random-scenario", "--n-range", "3-4", "--loss", "0",
                 "--delay-ticks", "2", "--seeds", "2", "--first-seed", "5", "--duration", "6",
                 "--safety", "hard", "--jobs", "1", "--out", str(sweep)]) == 0
    row = cell_row(table_of(tmp_path), "nominal-delay2")
    # runs, safety failures, liveness failures (6 s is too short to settle: both "never")
    assert row[1] == "2" and row[3] == "0" and row[5] == "2"

    # the same two runs as another cell: one cut off by a Ctrl-C, one with two trackers at
    # ticks 3 and 4 (its summary counting them, as a run's own summary does)
    other = tmp_path / "chunk1" / "twotrackers"
    first, second = sorted(p for p in sweep.iterdir() if (p / "summary.json").exists())
    for run in (first, second):
        shutil.copytree(run, other / run.name)
    with (other / first.name / "events.jsonl").open("a") as f:
        f.write(json.dumps({"type": "run_end", "reason": "interrupted", "tick": 5}) + "\n")
    gap = other / second.name
    with (gap / "trajectory.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    for tick in ("3", "4"):  # a second UAV flagged tracker on each
        next(r for r in rows if r["tick"] == tick and r["tracker"] == "0")["tracker"] = "1"
    with (gap / "trajectory.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = json.loads((gap / "summary.json").read_text())
    summary["ticks_without_single_tracker"] = 2
    (gap / "summary.json").write_text(json.dumps(summary))

    table = table_of(tmp_path)
    row = cell_row(table, "twotrackers")
    assert row[1] == "1" and row[3] == "0" and row[5] == "1"  # the interrupted run left out
    assert "1 interrupted run(s) left out" in table and f"twotrackers/{first.name}" in table
    seed = second.name.rsplit("seed", 1)[1]
    assert f"- twotrackers, seed {seed} (" in table
    assert "never settled, 2 ticks without one tracker (2 trackers)" in table
    assert cell_row(table, "nominal-delay2")[1] == "2"  # the original cell unchanged
