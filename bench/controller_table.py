"""The side-by-side sweep of docs/results.md: the shipped baseline controller against the
paper's VTG-DMPC (or two solvers) under loss and delay, on the same seeds.

    python bench/controller_table.py SCENARIO [--controller vtg_dmpc,consensus_pd]
        [--solver pso,sqp] [--loss 0,0.3] [--delay-ticks 0,2] [--seeds 3] [--out DIR]

Runs swarm_async.sweep_side_by_side (each variant a whole in-memory lockstep sweep in
DIR/<variant>, one after the other, one job) and prints DIR/side_by_side.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import swarm_async as s


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", type=Path)
    parser.add_argument("--controller", type=_names, default=None)
    parser.add_argument("--solver", type=_names, default=None)
    parser.add_argument("--loss", type=lambda t: [float(x) for x in _names(t)], default=[0.0, 0.3])
    parser.add_argument("--delay-ticks", type=lambda t: [int(x) for x in _names(t)], default=[0, 2])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--out", type=Path, default=Path("runs") / "side-by-side")
    args = parser.parse_args()
    scenario = s.load(args.scenario)
    if args.duration is not None:
        scenario = scenario.with_duration(args.duration)
    started = time.monotonic()
    s.sweep_side_by_side(scenario, solvers=args.solver, controllers=args.controller,
                         out=args.out, loss=args.loss, delay_ticks=args.delay_ticks,
                         seeds=args.seeds)
    print((args.out / "side_by_side.md").read_text())
    print(f"{time.monotonic() - started:.0f} s wall; written: {args.out}")


if __name__ == "__main__":
    main()
