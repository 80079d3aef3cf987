"""Print the hard-safety tables of docs/results.md from bench/safety_evidence.sh's sweeps.

    python bench/safety_table.py runs/safety          # the four sweeps under it
    python bench/safety_table.py DIR [DIR ...]        # any sweep folders (sweep.json in each)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from swarm_async.bounds import clopper_pearson_upper

SWEEPS = (
    ("scenario-bernoulli", "Example III obstacles", "Bernoulli"),
    ("scenario-bursty", "Example III obstacles", "bursty (mean burst 5)"),
    ("random3-bernoulli", "3 random obstacles per run", "Bernoulli"),
    ("random3-bursty", "3 random obstacles per run", "bursty (mean burst 5)"),
)


def num(value: float | None, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def worst(case: dict) -> str:
    """A worst value with the seed of its run: ``"21.3 (seed 17)"``."""
    return "–" if case["value"] is None else f"{case['value']:.1f} (seed {case['seed']})"


def pct(share: float) -> str:
    """A 95 % upper bound as a percentage (two significant digits)."""
    return f"{100 * share:.2g} %" if share < 0.1 else f"{100 * share:.0f} %"


def sweeps_of(paths: list[Path]) -> list[tuple[Path, str, str]]:
    """(sweep.json, obstacles label, loss label) of each folder given, or of
    bench/safety_evidence.sh's four sweeps under a root folder."""
    found = []
    for path in paths:
        if (path / "sweep.json").exists():
            result = json.loads((path / "sweep.json").read_text())
            found.append((path / "sweep.json", f"{path.name}: {result['obstacles']} obstacles",
                          result["loss_model"]))
        else:
            found += [(path / folder / "sweep.json", obstacles, loss)
                      for folder, obstacles, loss in SWEEPS if (path / folder / "sweep.json").exists()]
    return found


def main(paths: list[Path]) -> None:
    totals: dict[str, list[int]] = {}
    for f, obstacles, loss_model in sweeps_of(paths):
        result = json.loads(f.read_text())
        runs = sorted({c["runs"] for c in result["cells"]})
        print(f"\n**{obstacles}, {loss_model} loss** "
              f"({'/'.join(map(str, runs))} runs per cell)\n")
        if result.get("incomplete"):
            done, planned = result["incomplete"]["runs_recorded"], result["incomplete"]["runs_planned"]
            print(f"*Incomplete: {done} of the sweep's {planned} runs recorded; a cell not "
                  "listed is not flown yet (`--resume` goes on).*\n")
        print("| safety | loss | delay ticks | survived | safety failures (incursions / "
              "separation breaches) | safety 95 % bound | liveness failures "
              "| worst clearance m (seed) | worst separation m (seed) | settle s (mean / worst) "
              "| steady max distance error m (mean / worst) | final shape error m (worst) "
              "| solves per UAV | fallback ticks |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for c in result["cells"]:
            mode = c.get("safety", "scenario")
            t = totals.setdefault(mode, [0, 0, 0, 0, 0, 0])
            t[0] += c["runs"]
            t[1] += c["survived"]
            t[2] += c["incursions"]
            t[3] += c["separation_breaches"]
            t[4] += c["safety_failures"]
            t[5] += c["liveness_failures"]
            st, e, fin = c["settle_time_s"], c["steady_max_distance_error_m"], c["final_max_shape_error_m"]
            wc, ws = c["worst_clearance"], c["worst_separation"]
            print(
                f"| {mode} | {c['loss']:g} | {c['delay_ticks']} | {c['survived']}/{c['runs']} "
                f"| {c['safety_failures']} ({c['incursions']} / {c['separation_breaches']}) "
                f"| {pct(c['safety_failure_rate_upper_95'])} | {c['liveness_failures']} "
                f"| {worst(wc)} | {worst(ws)} "
                f"| {num(st['mean'])} / {num(st['worst'])} | {num(e['mean'])} / {num(e['worst'])} "
                f"| {num(fin['worst'])} | {c['solves_per_uav']:.0f} | {c['fallback_ticks']} |"
            )
            for f in c["failing_runs"]:
                print(f"|   | seed {f['seed']} ({f['kind']}): {', '.join(f['problems'])} "
                      "| | | | | | | | | | | | |")
    if totals:
        print("\n| safety | runs | survived | with an incursion | with a separation breach "
              "| safety 95 % bound | liveness failures |")
        print("|---|---|---|---|---|---|---|")
        for mode, (n, survived, incursions, breaches, safety, liveness) in totals.items():
            print(f"| {mode} | {n} | {survived} | {incursions} | {breaches} "
                  f"| {pct(clopper_pearson_upper(safety, n))} | {liveness} |")


if __name__ == "__main__":
    main([Path(a) for a in sys.argv[1:]] or [Path("runs/safety")])
