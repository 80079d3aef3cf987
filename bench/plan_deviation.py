"""How far does a UAV's new plan leave the one it last published? (issue 18, condition (a))

``python bench/plan_deviation.py SEED [--loss L --burst-length B --delay-ticks D
--duration S --n-min A --n-max B]`` flies the generated scenario of ``SEED`` (hard mode,
memory, lockstep), records every prediction each UAV publishes, and prints:

- per re-solved, feasible plan, the distance between its position at step m (m ticks after
  it was made) and the UAV's previously published prediction at the same tick, p99 / max
  by m;
- for every pair of UAVs that re-solved at the same tick (each checked its plan against
  the other's *previous* prediction), the least distance between their two new plans over
  the horizon, and each pair closer than the keep-out (separation_m + margin) with its
  step and the distance between the two at the time.

Condition (a) of docs/results.md ("Conditions for separation") asks that the second never
falls below the keep-out; the first says what a commitment bound would have to allow.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

import agents.uav as uav_module
from agents.runner import run_single_process
from swarm_async.scenario import with_overrides
from swarm_async.scenario_gen import generate

#: (uav, tick, predicted states (Np + 1, 4), re-solved and feasible)
Record = tuple[int, int, np.ndarray, bool]


def record_predictions(records: list[Record]) -> None:
    """Wrap the agent's publish step to note every prediction it sends."""
    publish = uav_module.UavAgent._publish

    async def noted(self: Any, tick: int, state: np.ndarray, decision: Any, is_tracker: bool) -> None:
        records.append((self.uav, tick, np.array(decision.predicted_states),
                        bool(decision.solved) and decision.fallback is None))
        await publish(self, tick, state, decision, is_tracker)

    uav_module.UavAgent._publish = noted  # type: ignore[method-assign]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seed", type=int)
    parser.add_argument("--loss", type=float, default=0.0)
    parser.add_argument("--burst-length", type=float, default=5.0)
    parser.add_argument("--delay-ticks", type=int, default=2)
    parser.add_argument("--duration", type=float, default=160.0)
    parser.add_argument("--n-min", type=int, default=3)
    parser.add_argument("--n-max", type=int, default=10)
    args = parser.parse_args(argv)
    scenario = with_overrides(
        generate(args.seed, n_min=args.n_min, n_max=args.n_max), transport="memory",
        clock="lockstep", loss=args.loss or None,
        burst_length=args.burst_length if args.loss else None, delay_ticks=args.delay_ticks,
        duration_s=args.duration)
    records: list[Record] = []
    record_predictions(records)
    with tempfile.TemporaryDirectory() as out:
        summary = asyncio.run(run_single_process(scenario, Path(out) / "run")).summary
    horizon = scenario.mpc.horizon
    by_step: dict[int, list[float]] = {m: [] for m in range(1, horizon + 1)}
    last: dict[int, tuple[int, np.ndarray]] = {}
    by_tick: dict[int, dict[int, tuple[np.ndarray, bool]]] = {}
    for uav, tick, states, solved in records:
        if uav in last and solved:
            made, previous = last[uav]
            for m in range(1, horizon + 1):
                if tick + m - made < len(previous):
                    by_step[m].append(float(np.hypot(*(states[m, :2] - previous[tick + m - made, :2]))))
        last[uav] = (tick, states)
        by_tick.setdefault(tick, {})[uav] = (states, solved)
    keep = scenario.mpc.separation_m + scenario.safety.separation_margin_m
    print(f"{scenario.run.name}: loss {args.loss}, delay {args.delay_ticks} ticks; "
          f"flown min separation {summary.min_separation_m:.1f} m")
    print("new plan vs previous published, by step m (p99 / max, m): " + ", ".join(
        f"{m}: {np.percentile(v, 99):.1f} / {max(v):.1f}" for m, v in by_step.items() if v))
    pairs, close = 0, []
    for tick, plans in sorted(by_tick.items()):
        ids = sorted(plans)
        for x, i in enumerate(ids):
            for j in ids[x + 1:]:
                (pi, si), (pj, sj) = plans[i], plans[j]
                if not (si and sj):
                    continue
                pairs += 1
                gaps = np.hypot(*(pi[1:, :2] - pj[1:, :2]).T)
                if gaps.min() < keep:
                    close.append(f"tick {tick}, UAVs {i}-{j}: {gaps.min():.1f} m at step "
                                 f"{int(gaps.argmin()) + 1}, {float(np.hypot(*(pi[0, :2] - pj[0, :2]))):.1f} m apart then")
    print(f"pairs re-solving at one tick: {pairs}; new plans closer than the {keep:.0f} m keep-out: {len(close)}")
    for line in close:
        print("  " + line)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
