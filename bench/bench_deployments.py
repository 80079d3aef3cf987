"""Benchmark of the three deployments of one lockstep run: in memory, over Zenoh in one
process, and as separate OS processes over Zenoh (``launch``).

For each scenario (default: paper Example I and the five-UAV wedge), runs each deployment
``--repeats`` times and prints the wall time of the run (median), simulated ticks per wall
second, the ratio to the in-memory run measured in the same session, the median solve time
the agents reported, and whether the three wrote the same trajectory.csv (they should: the
run is lockstep and seeded).

Run: ``python bench/bench_deployments.py [SCENARIO ...] [--duration S] [--repeats N] [--json]``
(``--json``: one JSON object instead of the table, for docs/benchmarks.md).
Asserts nothing; machines here are noisy, so read the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from agents.launcher import launch
from agents.runner import run_single_process
from swarm_async.scenario import load_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = [ROOT / "scenarios" / "paper_example1.toml", ROOT / "scenarios" / "wedge5.toml"]


async def one(kind: str, scenario_file: Path, duration: float, out: Path) -> tuple[float, dict]:
    sc = load_scenario(scenario_file)
    sc = with_overrides(sc, duration_s=duration, clock="lockstep",
                        transport="memory" if kind == "memory" else "zenoh")
    start = time.perf_counter()
    if kind == "launch":
        outcome = await launch(sc, out, scenario_file)
    else:
        outcome = await run_single_process(sc, out, scenario_file)
    return time.perf_counter() - start, outcome.summary


async def bench(files: list[Path], duration: float, repeats: int,
                as_json: bool = False) -> dict[str, Any]:
    say = (lambda *x: None) if as_json else print
    rows: list[dict[str, Any]] = []
    say(f"python {platform.python_version()}, {os.cpu_count()} CPUs, "
        f"{duration:g} s simulated per run, {repeats} repeats (median)")
    say("| scenario | UAVs | deployment | wall s | ticks per wall s | wall / memory "
        "| solve ms median | same trajectory.csv as memory |")
    say("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for f in files:
            walls: dict[str, float] = {}
            digests: dict[str, set[str]] = {}
            for kind in ("memory", "zenoh", "launch"):
                times, solve_ms, digests[kind] = [], [], set()
                for r in range(repeats):
                    out = Path(tmp) / f"{f.stem}-{kind}-{r}"
                    wall, summary = await one(kind, f, duration, out)
                    times.append(wall)
                    solve_ms.append(summary.solve_time_ms.median or 0.0)
                    digests[kind].add(hashlib.sha256((out / "trajectory.csv").read_bytes()).hexdigest())
                    ticks = summary.ticks
                    n_uavs = len(summary.uavs)
                walls[kind] = statistics.median(times)
                same = digests[kind] == digests["memory"] and len(digests[kind]) == 1
                say(f"| {f.stem} | {n_uavs} | {kind} | {walls[kind]:.2f} | "
                    f"{ticks / walls[kind]:.0f} | {walls[kind] / walls['memory']:.2f} | "
                    f"{statistics.median(solve_ms):.1f} | {'yes' if same else 'NO'} |")
                rows.append({"scenario": f.stem, "uavs": n_uavs, "deployment": kind,
                             "wall_s": round(walls[kind], 3),
                             "ratio_to_memory": round(walls[kind] / walls["memory"], 3),
                             "solve_ms_median": round(statistics.median(solve_ms), 3),
                             "same_as_memory": same})
    return {"python": platform.python_version(), "cpus": os.cpu_count(), "duration_s": duration,
            "repeats": repeats, "load_average_1min": round(os.getloadavg()[0], 2), "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", type=Path, nargs="*", default=DEFAULT)
    parser.add_argument("--duration", type=float, default=100.0, help="simulated s per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    result = asyncio.run(bench(args.scenarios, args.duration, args.repeats, args.json))
    if args.json:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
