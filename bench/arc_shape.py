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
import json
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agents.batch import BatchRun, fly
from swarm_async.metrics import formation_metrics
from swarm_async.report.loader import load_run
from swarm_async.scenario import Scenario, with_overrides
from swarm_async.scenario_gen import generate


def _weights(**scale: float) -> Callable[[Scenario], Scenario]:
    """The scenario with some ``[mpc.weights]`` multiplied by the given factors."""
    def change(sc: Scenario) -> Scenario:
        weights = sc.mpc.weights.model_copy(
            update={k: getattr(sc.mpc.weights, k) * f for k, f in scale.items()})
        return sc.model_copy(update={"mpc": sc.mpc.model_copy(update={"weights": weights})})
    return change


VARIANTS: dict[str, Callable[[Scenario], Scenario]] = {
    "as drawn": lambda sc: sc,
    "speed weight / 100": _weights(speed=0.01),
    "bearing weight / 10": _weights(angle=0.1),
    "E1 (every tick)": lambda sc: with_overrides(sc, trigger=["E1"]),
}
SETTLE_TICKS = 22  # the first 11 s at Ts = 0.5 s: the formation gathering, not holding


def edge_errors(run: Path, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The worst edge-length error (m) at each tick with the tracker on an arc, and at each
    tick on a line after :data:`SETTLE_TICKS` (``formation_metrics``' distance errors)."""
    data = load_run(run)
    positions = {i: np.column_stack([u.px, u.py]) for i, u in data.uavs.items()}
    worst = formation_metrics(data.t, positions, np.zeros(len(data.t)),
                              scenario.formation.edges).distance_errors.max(axis=1)
    tracker = np.column_stack([u.tracker == 1 for u in data.uavs.values()])
    on_arc = np.column_stack([u.on_arc == 1 for u in data.uavs.values()])
    has_tracker = tracker.any(axis=1)
    arc = (tracker & on_arc).any(axis=1)
    line = has_tracker & ~arc & (data.ticks > SETTLE_TICKS)
    return worst[arc], worst[line]


def fly_variants(seed: int, duration: float, work: Path) -> dict[str, dict[str, float | None]]:
    drawn = with_overrides(generate(seed, n_min=3, n_max=20), transport="memory",
                           clock="lockstep", loss=0.0, duration_s=duration)
    out: dict[str, dict[str, float | None]] = {}
    for k, (name, change) in enumerate(VARIANTS.items()):
        scenario = change(drawn)
        run = work / f"run{seed}-{k}"
        fly(BatchRun(scenario, run))
        arc, line = edge_errors(run, scenario)
        out[name] = {"arc_median_m": float(np.median(arc)) if len(arc) else None,
                     "arc_worst_m": float(arc.max()) if len(arc) else None,
                     "line_median_m": float(np.median(line)) if len(line) else None}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--seeds", default="35,9,128,187,212", help="comma-separated seeds")
    parser.add_argument("--duration", type=float, default=160.0, help="simulated s")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        results = {seed: fly_variants(seed, args.duration, Path(tmp)) for seed in seeds}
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
