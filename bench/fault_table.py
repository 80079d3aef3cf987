"""Each fault of the issue on paper Example III and the five-UAV wedge: does the formation
survive it, how long until it settles again, how close do two UAVs come.

    python bench/fault_table.py [--scenarios ex3,wedge5] [--seeds N] [--first-seed S]
                                [--transport memory|zenoh] [--jobs J] [--backend processes|ray]
                                [--out DIR] [--resume] [--json FILE]

Each run is lockstep (``memory`` by default: reproducible; ``zenoh``: real sessions in one
process). A run *survives* when the sweep's verdict is clean (complete, settled, separation
>= ``mpc.separation_m``, no obstacle incursion, one tracker at every tick) and the
formation settles again after the last fault (the scenario's settle rule, from the fault's
end). Prints a markdown table (one row per scenario and fault, over the seeds: survived,
re-settle time mean / worst, worst separation, worst edge distance error from the fault
on, and the exact one-sided 95 % upper bound on the failure rate) and, with ``--json``, the
per-run figures. Runs fly on the sweep's backends (``--jobs`` worker processes, or Ray tasks).
``--resume`` with the same ``--out``: a run whose folder already holds a complete summary of
the same scenario (its ``scenario.json``) is read, not flown again (a stopped table goes on).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from agents.batch import BatchRun
from agents.sweep import verdict
from agents.sweep_backends import BACKENDS, fly_each
from swarm_async.aggregate import stats
from swarm_async.bounds import clopper_pearson_upper
from swarm_async.faults import fault_outcome
from swarm_async.formatting import number
from swarm_async.report.loader import load_run
from swarm_async.scenario import Scenario, load_scenario, with_overrides
from swarm_async.summary import RunSummary

ROOT = Path(__file__).resolve().parents[1]

#: scenario -> fault name -> [[faults]] entries (the issue's examples, timed on each path)
SCENARIOS: dict[str, tuple[Path, dict[str, list[dict[str, Any]]]]] = {
    "ex3": (ROOT / "scenarios" / "paper_example3_obstacles.toml", {
        "none": [],
        "kill 3 at 20 s, restart at 35 s": [{"kind": "kill", "uav": 3, "at_s": 20.0},
                                            {"kind": "restart", "uav": 3, "at_s": 35.0}],
        "pause 2 at 50 s for 5 s": [{"kind": "pause", "uav": 2, "at_s": 50.0, "duration_s": 5.0}],
        "partition {1} at 30 s for 10 s": [{"kind": "partition", "uavs": [1], "at_s": 30.0,
                                            "duration_s": 10.0}],
        "stall 1 at 20 s for 3 s": [{"kind": "stall", "uav": 1, "at_s": 20.0, "duration_s": 3.0}],
    }),
    "wedge5": (ROOT / "scenarios" / "wedge5.toml", {
        "none": [],
        "kill 5 at 40 s, restart at 60 s": [{"kind": "kill", "uav": 5, "at_s": 40.0},
                                            {"kind": "restart", "uav": 5, "at_s": 60.0}],
        "pause 2 at 50 s for 5 s": [{"kind": "pause", "uav": 2, "at_s": 50.0, "duration_s": 5.0}],
        "partition {1, 2} at 30 s for 10 s": [{"kind": "partition", "uavs": [1, 2],
                                               "at_s": 30.0, "duration_s": 10.0}],
        "stall 4 at 20 s for 3 s": [{"kind": "stall", "uav": 4, "at_s": 20.0, "duration_s": 3.0}],
    }),
}


def percent(share: float) -> str:
    """A rate bound as a percentage: two significant digits under 10 %."""
    return f"{100 * share:.2g} %" if share < 0.1 else f"{100 * share:.0f} %"


def outcome_of(out: Path, sc: Scenario) -> dict[str, Any]:
    """The fault outcome of a results folder, read with the report's loader."""
    run = load_run(out)
    pos = {i: np.column_stack([run.uavs[i].px, run.uavs[i].py]) for i in sc.uav_ids}
    return fault_outcome(sc, run.t, pos)


def judged(sc: Scenario, out: Path, summary: Any) -> dict[str, Any]:
    """One run's figures: the sweep's verdict plus "not settled again" after the fault."""
    problems = verdict(summary, sc)
    o = outcome_of(out, sc)
    if o["resettle_s"] is None:
        problems.append("not settled again")
    return {"seed": sc.run.seed, "problems": problems, **o,
            "min_obstacle_clearance_m": summary.min_obstacle_clearance_m}


def finished_summary(run: BatchRun) -> RunSummary | None:
    """The complete summary already in ``run``'s folder, if it flew this very scenario."""
    summary_file, scenario_file = run.run_dir / "summary.json", run.run_dir / "scenario.json"
    if not (summary_file.exists() and scenario_file.exists()):
        return None
    if json.loads(scenario_file.read_text(encoding="utf-8")) != run.scenario.model_dump(mode="json"):
        return None
    summary = RunSummary.read(summary_file)
    return summary if summary.complete else None


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenarios", default="ex3,wedge5")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--transport", choices=["memory", "zenoh"], default="memory")
    p.add_argument("--jobs", type=int, default=1, help="worker processes / Ray CPUs")
    p.add_argument("--backend", choices=BACKENDS, default="processes")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--resume", action="store_true",
                   help="with --out: read the runs already finished there instead of flying them")
    args = p.parse_args()
    if args.resume and args.out is None:
        p.error("--resume needs --out (the folder of the runs to go on from)")
    out = args.out or Path(tempfile.mkdtemp(prefix="fault-table-"))
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    results = []
    print(f"seeds {seeds}, {args.transport}, lockstep")
    cases: list[tuple[str, str, list[dict[str, Any]], list[BatchRun]]] = []
    for name in args.scenarios.split(","):
        path, faults_of = SCENARIOS[name]
        base = load_scenario(path)
        for label, faults in faults_of.items():
            slug = "".join(c if c.isalnum() else "-" for c in label)
            batch = [BatchRun(with_overrides(base, seed=seed, transport=args.transport,
                                             clock="lockstep", faults=faults),
                              out / f"{name}-{slug}-seed{seed}") for seed in seeds]
            cases.append((name, label, faults, batch))
    flat = [run for *_, batch in cases for run in batch]
    summaries: dict[int, Any] = {}
    if args.resume:
        for n, run in enumerate(flat):
            if (done := finished_summary(run)) is not None:
                summaries[n] = done
        print(f"resumed: {len(summaries)} of {len(flat)} runs already finished in {out}")
    todo = [n for n in range(len(flat)) if n not in summaries]
    for k, summary in fly_each([flat[n] for n in todo], jobs=max(1, args.jobs),
                               backend=args.backend):
        summaries[todo[k]] = summary
    print("| scenario | fault | survived | failure rate 95 % bound | re-settle s (mean / worst) "
          "| worst separation m | worst edge distance error m | min obstacle clearance m |")
    print("|---|---|---|---|---|---|---|---|")
    position = 0
    for name, label, faults, batch in cases:
        runs = []
        for run in batch:
            runs.append(judged(run.scenario, run.run_dir, summaries[position]))
            position += 1
        resettle = stats(r["resettle_s"] for r in runs)  # never settled again: worst
        clear = stats(r["min_obstacle_clearance_m"] for r in runs)
        failed = sum(bool(r["problems"]) for r in runs)
        print(f"| {name} | {label} | {len(runs) - failed}/{len(runs)} | "
              f"{percent(clopper_pearson_upper(failed, len(runs)))} | "
              f"{number(resettle.mean, none='never')} / "
              f"{number(resettle.worst_if_all, none='never')} | "
              f"{min(r['worst_separation_m'] for r in runs):.1f} | "
              f"{max(r['worst_distance_error_m'] for r in runs):.1f} | "
              f"{number(clear.min)} |", flush=True)
        for r in runs:
            if r["problems"]:
                print(f"|   | seed {r['seed']}: {', '.join(r['problems'])} | | | | | | |")
        results.append({"scenario": name, "fault": label, "faults": faults, "runs": runs})
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2), encoding="utf-8")
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
