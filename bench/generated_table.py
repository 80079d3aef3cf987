"""The issue-18 table from the folders of ``bench/generated_safety.sh`` (or of its chunks).

``python bench/generated_table.py DIR [DIR ...]``: every run folder under DIR (``*/<cell>/<run>/``
or ``<cell>/<run>/``) is judged by ``agents.sweep.verdict`` (a run its sweep was interrupted
in, not recorded, is left out and named); per cell (the cell's folder
name): runs, safety failures (separation breach, obstacle incursion) and liveness failures
(incomplete, never settled, ticks without one tracker), the exact 95 % upper bound on each
rate (Clopper-Pearson), worst separation and clearance, fallback ticks, and every failing
seed with its drawn scenario's name (a run with ticks without one tracker also says how
many trackers those ticks had, from its ``trajectory.csv``: two, or none); and how many
runs ended in formation (every edge within the settle threshold of its length over the last
settle-hold seconds, the summary's
``formation.max_distance_error_final_m``; for a run recorded before that figure existed it
is computed from the run's ``trajectory.csv`` by the same function) with the median and
worst of that final error: beside the verdict, which counts a run that settled once and
then lost its shape for good as settled.
"""

from __future__ import annotations

import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from agents.sweep import verdict
from swarm_async.bounds import clopper_pearson_upper
from swarm_async.metrics import formation_metrics
from swarm_async.report.loader import load_run
from swarm_async.scenario import Scenario, parse_scenario
from swarm_async.summary import RunSummary
from swarm_async.sweep_rows import held_formation

SAFETY = ("separation", "obstacle incursion")


def interrupted(run: Path) -> bool:
    """A run its sweep was stopped in (Ctrl-C, a kill): the sweep did not record it and its
    ``--resume`` flies it again, so its folder is no run of the cell."""
    events = run / "events.jsonl"
    if not events.exists():
        return False
    lines = events.read_bytes()[-1000:].splitlines()
    try:
        last = json.loads(lines[-1]) if lines else {}
    except ValueError:  # cut off mid-line by the kill
        return True
    return last.get("type") == "run_end" and last.get("reason") == "interrupted"


def trackers_on_gap_ticks(run: Path) -> list[int]:
    """How many UAVs flew as tracker on the ticks of ``run`` without exactly one (each count
    once, ascending), from its ``trajectory.csv``: the live UAVs' ``tracker`` flags."""
    per_tick: dict[int, int] = defaultdict(int)
    with (run / "trajectory.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            if row["agent_alive"] == "1":
                per_tick[int(row["tick"])] += int(row["tracker"])
    return sorted({n for n in per_tick.values() if n != 1})


def final_distance_error(run: Path, summary: RunSummary, scenario: Scenario) -> float | None:
    """The worst edge-length error over the run's last settle-hold seconds, m."""
    if summary.formation.max_distance_error_final_m is not None:
        return summary.formation.max_distance_error_final_m
    data = load_run(run)  # a run recorded before the summary kept this figure
    positions = {i: np.column_stack([u.px, u.py]) for i, u in data.uavs.items()}
    form = scenario.formation
    return formation_metrics(data.t, positions, np.zeros(len(data.t)), form.edges,
                             form.settle_threshold_m, form.settle_hold_s).max_distance_error_final_m


def main(argv: list[str]) -> int:
    cells: dict[str, list[tuple[int, str, RunSummary, list[str]]]] = defaultdict(list)
    finals: dict[str, list[tuple[float | None, bool]]] = defaultdict(list)  # error, held
    ranges: set[str] = set()
    for plan in (p for root in map(Path, argv) for p in root.glob("**/plan.json")):
        name = json.loads(plan.read_text())["header"]["scenario"]  # random-nA-B
        if name.startswith("random-n"):
            low, high = name.removeprefix("random-n").split("-")
            ranges.add(f"--n-min {low} --n-max {high}")
    left_out: list[str] = []
    for root in map(Path, argv):
        for summary_file in sorted(root.glob("**/summary.json")):
            run = summary_file.parent
            cell = run.parent.name
            if interrupted(run):
                left_out.append(f"{cell}/{run.name}")
                continue
            summary = RunSummary.read(summary_file)
            scenario = parse_scenario(json.loads((run / "scenario.json").read_text()), str(run))
            seed = int(run.name.rsplit("seed", 1)[1])
            problems = verdict(summary, scenario)
            if summary.ticks_without_single_tracker:
                counts = "/".join(map(str, trackers_on_gap_ticks(run)))
                problems = [f"{p} ({counts} trackers)" if "without one tracker" in p else p
                            for p in problems]
            cells[cell].append((seed, scenario.run.name, summary, problems))
            final = final_distance_error(run, summary, scenario)
            finals[cell].append((final, held_formation(final, scenario)))
    print("| cell | runs | UAVs | safety failures | 95 % bound | liveness failures | 95 % bound "
          "| worst separation m | worst clearance m | fallback ticks | ended in formation "
          "| final distance error m (median / worst) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    failing: list[str] = []
    for cell, runs in sorted(cells.items()):
        n = len(runs)
        safety = [r for r in runs if any(p.startswith(SAFETY) for p in r[3])]
        liveness = [r for r in runs if r[3] and r not in safety]
        seps = [r[2].min_separation_m for r in runs if r[2].min_separation_m is not None]
        clear = [r[2].min_obstacle_clearance_m for r in runs if r[2].min_obstacle_clearance_m is not None]
        sizes = [len(r[2].uavs) for r in runs]
        print(f"| {cell} | {n} | {min(sizes)}-{max(sizes)} | {len(safety)} | "
              f"{100 * clopper_pearson_upper(len(safety), n):.2g} % | {len(liveness)} | "
              f"{100 * clopper_pearson_upper(len(liveness), n):.2g} % | "
              f"{min(seps):.1f} | {min(clear):.1f} | "
              f"{sum(r[2].safety.fallback_ticks for r in runs)} | "
              f"{sum(1 for _, held in finals[cell] if held)}/{n} | "
              f"{_median_worst([e for e, _ in finals[cell] if e is not None])} |")
        failing += [f"- {cell}, seed {s} (`{name}`): {', '.join(p)}" for s, name, _, p in sorted(runs, key=lambda r: r[:2]) if p]
    if left_out:
        print(f"\n{len(left_out)} interrupted run(s) left out (their sweep's --resume flies them "
              f"again): {', '.join(left_out)}")
    if failing:
        drawn = " or ".join(f"`{r}`" for r in sorted(ranges)) or "the sweep's `--n-range`"
        print(f"\nFailing runs (replay: `swarm-async run SWEEP/RUN/scenario.json`, the run as "
              f"flown; or `swarm-async generate --seed S` with {drawn}, then `swarm-async run` "
              "with the cell's network):\n")
        print("\n".join(failing))
    return 0


def _median_worst(values: list[float]) -> str:
    return f"{float(np.median(values)):.0f} / {max(values):.0f}" if values else "-"


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
