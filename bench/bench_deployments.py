"""Benchmark of the three deployments of one lockstep run: in memory, over Zenoh in one
process, and as separate OS processes over Zenoh (``launch``).

For each scenario (default: paper Example I and the five-UAV wedge), runs each deployment
``--repeats`` times and prints the wall time of the run (median), simulated ticks per wall
second, the ratio to the in-memory run measured in the same session, the median solve time
the agents reported, and whether the three wrote the same trajectory.csv (they should: the
run is lockstep and seeded).

Run: ``python bench/bench_deployments.py [SCENARIO ...] [--duration S] [--repeats N]``.
Asserts nothing; machines here are noisy, so read the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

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


async def bench(files: list[Path], duration: float, repeats: int) -> None:
    print(f"python {platform.python_version()}, {os.cpu_count()} CPUs, "
          f"{duration:g} s simulated per run, {repeats} repeats (median)")
    print("| scenario | UAVs | deployment | wall s | ticks per wall s | wall / memory "
          "| solve ms median | same trajectory.csv as memory |")
    print("|---|---|---|---|---|---|---|---|")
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
                print(f"| {f.stem} | {n_uavs} | {kind} | {walls[kind]:.2f} | "
                      f"{ticks / walls[kind]:.0f} | {walls[kind] / walls['memory']:.2f} | "
                      f"{statistics.median(solve_ms):.1f} | {'yes' if same else 'NO'} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", type=Path, nargs="*", default=DEFAULT)
    parser.add_argument("--duration", type=float, default=100.0, help="simulated s per run")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    asyncio.run(bench(args.scenarios, args.duration, args.repeats))


if __name__ == "__main__":
    main()
