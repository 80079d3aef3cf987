"""Example III (two obstacles) flown at two loss rates; the closest approach of any two UAVs
over time, one curve per loss rate, written to a PNG.

    python docs/examples/example3_loss.py [--out separation.png] [--duration S]

Uses only the Python API (docs/api.md): load, with_network, simulate, Run.separation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # a file, no window
import matplotlib.pyplot as plt

import swarm_async as s

LOSS_RATES = (0.0, 0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("example3_separation.png"))
    parser.add_argument("--duration", type=float, default=None, help="fly only this long, s")
    args = parser.parse_args()

    scenario = s.load("scenarios/paper_example3_obstacles.toml")
    if args.duration is not None:
        scenario = scenario.with_duration(args.duration)

    fig, ax = plt.subplots(figsize=(8, 4))
    for loss in LOSS_RATES:
        run = s.simulate(scenario.with_network(loss=loss), transport="memory")
        t, closest = run.separation()
        summary = run.summary
        ax.plot(t, closest, label=f"loss {loss:.0%}: min {summary.min_separation_m:.0f} m")
        print(f"loss {loss:.0%}: settled at {summary.settle_s} s, "
              f"min separation {summary.min_separation_m:.1f} m, "
              f"min obstacle clearance {summary.min_obstacle_clearance_m:.1f} m, "
              f"{summary.solves_total} solves")
    ax.axhline(scenario.mpc.separation_m, color="red", linestyle="--", label="d_safe")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("closest pair of UAVs (m)")
    ax.set_title("Example III: separation at two loss rates")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f"written: {args.out}")


if __name__ == "__main__":
    main()
