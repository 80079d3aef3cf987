"""Print the hard-safety tables of docs/results.md from bench/safety_evidence.sh's sweeps.

    python bench/safety_table.py runs/safety
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

SWEEPS = (
    ("scenario-bernoulli", "Example III obstacles", "Bernoulli"),
    ("scenario-bursty", "Example III obstacles", "bursty (mean burst 5)"),
    ("random3-bernoulli", "3 random obstacles per run", "Bernoulli"),
    ("random3-bursty", "3 random obstacles per run", "bursty (mean burst 5)"),
)


def num(value: float | None, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def main(root: Path) -> None:
    totals: dict[str, list[int]] = {}
    for folder, obstacles, loss_model in SWEEPS:
        f = root / folder / "sweep.json"
        if not f.exists():
            continue
        result = json.loads(f.read_text())
        print(f"\n**{obstacles}, {loss_model} loss** ({len(result['seeds'])} runs per cell)\n")
        print("| safety | loss | delay ticks | survived | incursions | separation breaches "
              "| worst clearance m | worst separation m | settle s (mean / worst) "
              "| steady max distance error m (mean / worst) | final shape error m (worst) "
              "| solves per UAV | fallback ticks |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for c in result["cells"]:
            mode = c.get("safety", "scenario")
            t = totals.setdefault(mode, [0, 0, 0, 0])
            t[0] += c["runs"]
            t[1] += c["survived"]
            t[2] += c["incursions"]
            t[3] += c["separation_breaches"]
            st, e, fin = c["settle_time_s"], c["steady_max_distance_error_m"], c["final_max_shape_error_m"]
            print(
                f"| {mode} | {c['loss']:g} | {c['delay_ticks']} | {c['survived']}/{c['runs']} "
                f"| {c['incursions']} | {c['separation_breaches']} "
                f"| {num(c['min_obstacle_clearance_m'])} | {num(c['min_separation_m'])} "
                f"| {num(st['mean'])} / {num(st['worst'])} | {num(e['mean'])} / {num(e['worst'])} "
                f"| {num(fin['worst'])} | {c['solves_per_uav']:.0f} | {c['fallback_ticks']} |"
            )
    if totals:
        print("\n| safety | runs | survived | with an incursion | with a separation breach |")
        print("|---|---|---|---|---|")
        for mode, (runs, survived, incursions, breaches) in totals.items():
            print(f"| {mode} | {runs} | {survived} | {incursions} | {breaches} |")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/safety"))
