"""How well a generated formation keeps its shape on the path's arcs, and what that depends
on: each seed's draw flown as drawn, with the speed term's weight cut 100-fold, with the
bearing (angle) term's weight cut 10-fold, and with the time-triggered E1 (a solve every
tick), no loss, lockstep, in memory.

``python bench/arc_shape.py --seeds 35,9,128 [--duration 160] [--json]`` prints, per seed
and variant, the worst edge-length error (m) over the ticks the tracker is on an arc (median
and worst) and on a line after the first 11 s (median): from each run's ``trajectory.csv``
and the drawn scenario's edges. Asserts nothing.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import subprocess
import sys
import tempfile
import tomllib
from collections import defaultdict
from pathlib import Path

VARIANTS = {  # name -> (sed-like replacement in the TOML, extra run options)
    "as drawn": (None, []),
    "speed weight / 100": (("speed = 2.0\n", "speed = 0.02\n"), []),
    "bearing weight / 10": (("angle = 30000.0\n", "angle = 3000.0\n"), []),
    "E1 (every tick)": (None, ["--trigger", "E1"]),
}
SETTLE_TICKS = 22  # the first 11 s at Ts = 0.5 s: the formation gathering, not holding


def edge_errors(run: Path, edges: list[dict]) -> tuple[list[float], list[float]]:
    """The worst edge-length error (m) at each tick with the tracker on an arc, and at each
    tick on a line after :data:`SETTLE_TICKS`."""
    positions: dict[int, dict[int, tuple[float, float]]] = defaultdict(dict)
    on_arc: dict[int, bool] = {}
    with (run / "trajectory.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            tick = int(row["tick"])
            positions[tick][int(row["uav"])] = (float(row["px"]), float(row["py"]))
            if row["tracker"] == "1":
                on_arc[tick] = row["on_arc"] == "1"

    def worst(tick: int) -> float:
        p = positions[tick]
        return max(abs(math.dist(p[e["a"]], p[e["b"]]) - e["distance_m"]) for e in edges)

    arc = [worst(t) for t in positions if on_arc.get(t)]
    line = [worst(t) for t in positions if t > SETTLE_TICKS and on_arc.get(t) is False]
    return arc, line


def fly(seed: int, duration: float, work: Path) -> dict[str, dict[str, float | None]]:
    drawn = work / f"gen{seed}.toml"
    subprocess.run([sys.executable, "-m", "swarm_async.cli", "generate", "--seed", str(seed),
                    "--n-min", "3", "--n-max", "20", "--out", str(drawn)],
                   check=True, capture_output=True)
    text = drawn.read_text()
    edges = tomllib.loads(text)["formation"]["edges"]
    out: dict[str, dict[str, float | None]] = {}
    for k, (name, (replace, options)) in enumerate(VARIANTS.items()):
        scenario = work / f"gen{seed}-{k}.toml"
        if replace is not None:
            assert replace[0] in text, replace[0]
        scenario.write_text(text.replace(*replace) if replace else text)
        run = work / f"run{seed}-{k}"
        subprocess.run([sys.executable, "-m", "swarm_async.cli", "run", str(scenario),
                        "--transport", "memory", "--clock", "lockstep", "--no-dashboard",
                        "--loss", "0", "--duration", str(duration), *options, "--out", str(run)],
                       check=True, capture_output=True)
        arc, line = edge_errors(run, edges)
        out[name] = {"arc_median_m": statistics.median(arc) if arc else None,
                     "arc_worst_m": max(arc) if arc else None,
                     "line_median_m": statistics.median(line) if line else None}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="35,9,128,187,212", help="comma-separated seeds")
    parser.add_argument("--duration", type=float, default=160.0, help="simulated s")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        results = {seed: fly(seed, args.duration, Path(tmp)) for seed in seeds}
    if args.json:
        print(json.dumps({str(k): v for k, v in results.items()}))
        return 0

    def m(v: float | None) -> str:
        return "-" if v is None else f"{v:.0f}"

    print("| seed | variant | on arcs: median / worst edge error m | on lines: median m |")
    print("|---|---|---|---|")
    for seed, variants in results.items():
        for name, r in variants.items():
            print(f"| {seed} | {name} | {m(r['arc_median_m'])} / {m(r['arc_worst_m'])} "
                  f"| {m(r['line_median_m'])} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
