"""Whole runs in memory, lockstep: the wall time and real-time factor of each shipped
scenario flown end to end in one process (world, agents, recorder; no dashboard).

Run: ``python bench/bench_runs.py [SCENARIO ...] [--duration S] [--json]`` (default: Example I, E1, and
Example II case A, {E2, E4, E5}). Asserts nothing; one run each, so read the factors as
the order of magnitude on this machine.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

from agents.runner import run_single_process
from swarm_async.kernel import warm_up
from swarm_async.scenario import load_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = [ROOT / "scenarios" / "paper_example1.toml", ROOT / "scenarios" / "paper_example2_case_a.toml"]


def fly(scenario_file: Path, out: Path, duration_s: float | None = None) -> dict[str, Any]:
    """One memory / lockstep run of ``scenario_file`` (``duration_s``: shortened): its figures."""
    sc = with_overrides(load_scenario(scenario_file), transport="memory", clock="lockstep",
                        duration_s=duration_s)
    started = time.perf_counter()
    outcome = asyncio.run(run_single_process(sc, out, scenario_file))
    wall = time.perf_counter() - started
    s = outcome.summary
    return {"scenario": scenario_file.stem, "trigger": "{" + ", ".join(s.trigger) + "}",
            "uavs": len(s.uavs), "sim_s": s.sim_time_s, "wall_s": round(wall, 3),
            "rtf": round(s.sim_time_s / wall, 2), "solves": s.solves_total,
            "missed_ticks": sum(u.missed_ticks for u in s.uavs.values()), "complete": s.complete}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", type=Path, nargs="*", default=DEFAULT)
    p.add_argument("--duration", type=float, default=None, help="simulated s (default: the scenario's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    warm_up()  # the kernel compiled (or loaded) before the clock starts
    with tempfile.TemporaryDirectory() as tmp:
        rows = [fly(f, Path(tmp) / f.stem, a.duration) for f in a.scenarios]
    result = {"python": platform.python_version(), "cpus": os.cpu_count(),
              "load_average_1min": round(os.getloadavg()[0], 2), "rows": rows}
    if a.json:
        print(json.dumps(result))
    else:
        for r in rows:
            print(f"{r['scenario']} {r['trigger']}: {r['sim_s']:g} s simulated in {r['wall_s']:.1f} s, "
                  f"x{r['rtf']:.0f} real time, {r['solves']} solves, {r['missed_ticks']} missed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
