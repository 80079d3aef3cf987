"""Print the table of docs/results.md from the compare.json files of bench/reproduce_paper.sh.

    python bench/results_table.py runs/paper
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

from swarm_async.formatting import mean_std

# the paper's figures, from its text (its tables did not survive extraction)
PAPER = {
    "paper_example1": ("~410 (E1)", "-", "distances converge after ~19.5 s"),
    "paper_example2_case_a": ("~410", "~200", "converge after ~20 s, errors within 20 m"),
    "paper_example2_case_b": ("~410", "~200", "converge after ~20 s, errors within 20 m"),
    "paper_example2_case_c": ("~400", "~100", "converge after ~21.5 s, errors within eps_p = 30 m"),
    "paper_example2_case_d": ("~400", "~100 (fewer than C)", "converge after ~21.5 s, within eps_p = 50 m"),
    "paper_example3_obstacles": ("~420", "~280", "converge after ~25 s, no incursion, tracker 2->1, 2->3"),
    # beyond the paper: five UAVs, chain of edges, case A's trigger
    "wedge5": ("(not in the paper)", "-", "-"),
}


def fmt(stat: dict | None, digits: int = 1) -> str:
    """mean ± std of a compare.json figure; "-" when it is not there (older files)."""
    return "-" if stat is None else mean_std(stat, digits, none="-")


def read_compare(f: Path) -> tuple[dict, dict, dict, Callable[[dict], dict]]:
    """compare.json: the whole, its event and time arms, and solves per UAV of an arm."""
    c = json.loads(f.read_text())
    ev, tt = c["event"], c["time"]
    n_uavs = len(ev["solves_per_uav"])

    def per_uav(row: dict) -> dict:
        return {k: (v / n_uavs if v is not None else None)
                for k, v in row["solves_total"].items() if k != "n"}

    return c, ev, tt, per_uav


def main(root: Path) -> None:
    print("| scenario | paper: solves per UAV, E1 / event | ours: solves per UAV, E1 | ours: event "
          "| ours: ratio | paper: formation | ours: settle s | ours: max distance error after "
          "settle m (event / E1) | ours: steady-state max distance error m (event / E1) "
          "| ours: min obstacle clearance m (event / E1) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, (p_e1, p_ev, p_form) in PAPER.items():
        f = root / f"compare-{name}" / "compare.json"
        if not f.exists():
            print(f"| {name} | {p_e1} / {p_ev} | (not run) ||||||||")
            continue
        c, ev, tt, per_uav = read_compare(f)
        print(
            f"| {name} | {p_e1} / {p_ev} | {fmt(per_uav(tt), 0)} | {fmt(per_uav(ev), 0)} "
            f"| {c['ratio']:.2f} ± {c['ratio_std']:.2f} | {p_form} | {fmt(ev['settle_time_s'])} "
            f"| {fmt(ev['max_distance_error_after_settle_m'])} / {fmt(tt['max_distance_error_after_settle_m'])} "
            f"| {fmt(ev.get('max_distance_error_steady_m'))} / {fmt(tt.get('max_distance_error_steady_m'))} "
            f"| {fmt(ev['min_obstacle_clearance_m'])} / {fmt(tt['min_obstacle_clearance_m'])} |"
        )


def safety_cost(root: Path) -> None:
    """Hard (the shipped default) against soft (the paper's penalties) on the same seeds."""
    print()
    print("| scenario | safety | solves per UAV, event | solves per UAV, E1 | steady-state max "
          "distance error m (event / E1) | min separation m (event / E1) "
          "| min obstacle clearance m (event / E1) |")
    print("|---|---|---|---|---|---|---|")
    for name in PAPER:
        for mode, suffix in (("hard", ""), ("soft", "-soft")):
            f = root / f"compare-{name}{suffix}" / "compare.json"
            if not f.exists():
                continue
            _, ev, tt, per_uav = read_compare(f)
            print(
                f"| {name} | {mode} | {fmt(per_uav(ev), 0)} | {fmt(per_uav(tt), 0)} "
                f"| {fmt(ev.get('max_distance_error_steady_m'))} / {fmt(tt.get('max_distance_error_steady_m'))} "
                f"| {fmt(ev['min_separation_m'])} / {fmt(tt['min_separation_m'])} "
                f"| {fmt(ev['min_obstacle_clearance_m'])} / {fmt(tt['min_obstacle_clearance_m'])} |"
            )


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/paper"))
    safety_cost(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/paper"))
