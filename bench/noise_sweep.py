"""How often the event trigger solves when the plant is noisy: a sweep of the world's process
noise on one scenario (default: paper case A), seeds 1..N, in-memory lockstep runs.

    python bench/noise_sweep.py [SCENARIO] [--seeds N] [--out DIR]

Prints, per noise level (acceleration std in m/s^2, turn-rate std in rad/s, applied per
tick), the solves per UAV (mean over UAVs and seeds), the share of E1's solves, how often
each condition fired, and the steady-state distance error.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
from collections import Counter
from pathlib import Path

from agents.runner import run_single_process
from swarm_async.scenario import load_scenario, with_overrides

LEVELS = [(0.0, 0.0), (0.2, 0.005), (0.4, 0.01), (0.8, 0.02)]


async def sweep(scenario_file: Path, seeds: int, out: Path) -> None:
    scenario = with_overrides(load_scenario(scenario_file), transport="memory", clock="lockstep")
    ticks = scenario.run.ticks
    print(f"{scenario.run.name}, trigger {list(scenario.trigger.conditions)}, seeds 1..{seeds}")
    print("| accel noise std m/s² | turn noise std rad/s | solves per UAV | share of E1 "
          "| fired per UAV | steady max distance error m |")
    print("|---|---|---|---|---|---|")
    for accel, turn in LEVELS:
        noisy = scenario.model_copy(update={"world": scenario.world.model_copy(
            update={"accel_noise_std": accel, "turn_noise_std": turn})})
        solves, steady, fired = [], [], Counter()
        for seed in range(1, seeds + 1):
            sc = with_overrides(noisy, seed=seed)
            s = (await run_single_process(sc, out / f"noise{accel}-seed{seed}")).summary
            n_uavs = len(s.uavs)
            solves.append(s.solves_total / n_uavs)
            steady.append(s.formation.max_distance_error_steady_m)
            for u in s.uavs.values():
                fired.update({k: v / (n_uavs * seeds) for k, v in u.fired.items()})
        fired_text = ", ".join(f"{k} {v:.0f}" if v >= 1 else f"{k} {v:.1f}"
                               for k, v in sorted(fired.items()))
        settled = [x for x in steady if x is not None]
        worst = f"{max(settled):.1f}" if len(settled) == len(steady) else "never settled (some seeds)"
        print(f"| {accel} | {turn} | {statistics.fmean(solves):.0f} | "
              f"{statistics.fmean(solves) / ticks:.2f} | {fired_text} | {worst} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", type=Path, nargs="?",
                        default=Path("scenarios/paper_example2_case_a.toml"))
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    if args.out is None:
        with tempfile.TemporaryDirectory() as tmp:
            asyncio.run(sweep(args.scenario, args.seeds, Path(tmp)))
    else:
        asyncio.run(sweep(args.scenario, args.seeds, args.out))


if __name__ == "__main__":
    main()
