"""The issue-18 table from the folders of ``bench/generated_safety.sh`` (or of its chunks).

``python bench/generated_table.py DIR [DIR ...]``: every run folder under DIR (``*/<cell>/<run>/``
or ``<cell>/<run>/``) is judged by ``agents.sweep.verdict``; per cell (the cell's folder
name): runs, safety failures (separation breach, obstacle incursion) and liveness failures
(incomplete, never settled, ticks without one tracker), the exact 95 % upper bound on each
rate (Clopper-Pearson), worst separation and clearance, fallback ticks, and every failing
seed with its drawn scenario's name.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

from agents.sweep import verdict
from swarm_async.bounds import clopper_pearson_upper
from swarm_async.scenario import parse_scenario
from swarm_async.summary import RunSummary

SAFETY = ("separation", "obstacle incursion")


def main(argv: list[str]) -> int:
    cells: dict[str, list[tuple[int, str, RunSummary, list[str]]]] = defaultdict(list)
    ranges: set[str] = set()
    for plan in (p for root in map(Path, argv) for p in root.glob("**/plan.json")):
        name = json.loads(plan.read_text())["header"]["scenario"]  # random-nA-B
        if name.startswith("random-n"):
            low, high = name.removeprefix("random-n").split("-")
            ranges.add(f"--n-min {low} --n-max {high}")
    for root in map(Path, argv):
        for summary_file in sorted(root.glob("**/summary.json")):
            run = summary_file.parent
            cell = run.parent.name
            summary = RunSummary.read(summary_file)
            scenario = parse_scenario(json.loads((run / "scenario.json").read_text()), str(run))
            seed = int(run.name.rsplit("seed", 1)[1])
            cells[cell].append((seed, scenario.run.name, summary, verdict(summary, scenario)))
    print("| cell | runs | UAVs | safety failures | 95 % bound | liveness failures | 95 % bound "
          "| worst separation m | worst clearance m | fallback ticks |")
    print("|---|---|---|---|---|---|---|---|---|---|")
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
              f"{sum(r[2].safety.fallback_ticks for r in runs)} |")
        failing += [f"- {cell}, seed {s} (`{name}`): {', '.join(p)}" for s, name, _, p in sorted(runs) if p]
    if failing:
        drawn = " or ".join(f"`{r}`" for r in sorted(ranges)) or "the sweep's `--n-range`"
        print(f"\nFailing runs (replay: `swarm-async run SWEEP/RUN/scenario.json`, the run as "
              f"flown; or `swarm-async generate --seed S` with {drawn}, then `swarm-async run` "
              "with the cell's network):\n")
        print("\n".join(failing))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
