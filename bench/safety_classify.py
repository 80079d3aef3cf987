"""Classify the failing runs of a sweep folder by the hard-safety failure class (issue 18).

``python bench/safety_classify.py SWEEP_DIR [SWEEP_DIR ...]``: for every run folder (one with
a summary.json) prints its verdict and, for a failing run, the class of each failure:

- ``separation-non-neighbours`` / ``separation-neighbours``: the closest pair, its tick and
  whether the two share a formation edge;
- ``incursion``: a UAV inside an obstacle's radius R;
- ``tracker-gap``: ticks without exactly one tracker, split from trajectory.csv into ticks with
  no tracker (``tracker_none_ticks``, the handover left the formation without a leader) and
  ticks with two or more (``tracker_double_ticks``, the residual of the presumed commit when
  acks and aborts were lost both ways), with the first and last such tick;
- ``never-settled``.

It also counts each run's fallback events (``safety_fallback``) and those that named no
manoeuvre (before issue 18's committed backup, ``manoeuvre: null``: the PSO's best).
"""

from __future__ import annotations

import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def _closest(run: Path) -> tuple[float, int, int, int]:
    by_tick: dict[int, dict[int, tuple[float, float]]] = defaultdict(dict)
    with (run / "trajectory.csv").open() as f:
        for row in csv.DictReader(f):
            by_tick[int(row["tick"])][int(row["uav"])] = (float(row["px"]), float(row["py"]))
    best = (np.inf, -1, -1, -1)
    for tick, pos in by_tick.items():
        ids = sorted(pos)
        xy = np.array([pos[i] for i in ids])
        d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        k = int(np.argmin(d))
        a, b = divmod(k, len(ids))
        if d[a, b] < best[0]:
            best = (float(d[a, b]), tick, ids[a], ids[b])
    return best


def _tracker_ticks(run: Path) -> tuple[list[int], list[int]]:
    """The ticks with no tracker and those with two or more, from trajectory.csv."""
    trackers: dict[int, int] = defaultdict(int)
    with (run / "trajectory.csv").open() as f:
        for row in csv.DictReader(f):
            trackers[int(row["tick"])] += row["tracker"] == "1"
    none = sorted(k for k, n in trackers.items() if n == 0)
    double = sorted(k for k, n in trackers.items() if n >= 2)
    return none, double


def classify(run: Path) -> dict[str, object]:
    summary = json.loads((run / "summary.json").read_text())
    scenario = json.loads((run / "scenario.json").read_text())
    separation = scenario["mpc"]["separation_m"]
    edges = {frozenset((e["a"], e["b"])) for e in scenario["formation"]["edges"]}
    events = [json.loads(line) for line in (run / "events.jsonl").open()]
    classes: list[str] = []
    detail: dict[str, object] = {"run": run.name, "n": len(scenario["uavs"])}
    sep = summary["min_separation_m"]
    if sep is not None and sep < separation:
        d, tick, a, b = _closest(run)
        kind = "neighbours" if frozenset((a, b)) in edges else "non-neighbours"
        classes.append(f"separation-{kind}")
        near = [e for e in events if e.get("type") == "safety_fallback"
                and e.get("uav") in (a, b) and abs(e["tick"] - tick) <= 10]
        detail["closest"] = f"{d:.1f} m, UAVs {a}-{b} at tick {tick}, {len(near)} fallbacks near"
        hand = [e for e in events if e.get("type") == "handover" and abs(e["tick"] - tick) <= 40]
        if hand:
            detail["handovers_near"] = [(e["tick"], e["from"], e["to"], e["phase"]) for e in hand]
    clearance = summary["min_obstacle_clearance_m"]
    if clearance is not None and clearance < 0:
        classes.append("incursion")
        detail["clearance_m"] = clearance
    nulls = [e for e in events if e.get("type") == "safety_fallback" and e.get("manoeuvre") is None]
    fallbacks = [e for e in events if e.get("type") == "safety_fallback"]
    detail["fallbacks"] = len(fallbacks)
    if nulls:
        detail["fallback_no_manoeuvre"] = len(nulls)
    if summary["ticks_without_single_tracker"]:
        classes.append("tracker-gap")
        detail["tracker_gap_ticks"] = summary["ticks_without_single_tracker"]
        none, double = _tracker_ticks(run)
        for key, ticks in (("tracker_none", none), ("tracker_double", double)):
            if ticks:
                detail[f"{key}_ticks"] = len(ticks)
                detail[f"{key}_span"] = [ticks[0], ticks[-1]]
    if summary["formation"]["settle_time_s"] is None:
        classes.append("never-settled")
    detail["classes"] = classes
    return detail


def main(argv: list[str]) -> int:
    runs = sorted(p.parent for d in argv for p in Path(d).glob("*/summary.json"))
    failing = 0
    for run in runs:
        c = classify(run)
        if c["classes"]:
            failing += 1
            print(json.dumps(c))
    print(f"{failing} of {len(runs)} runs failing")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
