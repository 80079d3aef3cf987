"""``swarm-async sweep``: does the scheme survive the network? One scenario over a grid of
loss rates and delays, several seeds per cell, with a verdict per run.

Runs are in-memory and lockstep, so every number is reproducible; a lockstep run writes the
same log over Zenoh and under ``launch`` (tests/agents/test_same_log_everywhere.py), so the
memory bus stands for the real transport here. A run *survives* when it completes, the
formation settles, no two UAVs come closer than ``mpc.separation_m``, no UAV enters an
obstacle's radius R and every tick has exactly one tracker.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import time
from pathlib import Path
from typing import Any

from agents.compare import traffic_per_uav
from agents.runner import run_single_process
from swarm_async.scenario import Scenario, load_scenario, with_overrides


def verdict(summary: dict[str, Any], scenario: Scenario) -> list[str]:
    """What went wrong in one run (empty list: it survived)."""
    problems = []
    if not summary["complete"]:
        problems.append("incomplete")
    if summary["formation"]["settle_time_s"] is None:
        problems.append("never settled")
    sep = summary["min_separation_m"]
    if sep is not None and sep < scenario.mpc.separation_m:
        problems.append(f"separation {sep:.1f} m")
    clearance = summary["min_obstacle_clearance_m"]
    if clearance is not None and clearance < 0.0:
        problems.append(f"obstacle incursion {clearance:.1f} m")
    if summary["ticks_without_single_tracker"]:
        problems.append(f"{summary['ticks_without_single_tracker']} ticks without one tracker")
    return problems


def _cell(summaries: list[dict[str, Any]], verdicts: list[list[str]]) -> dict[str, Any]:
    def values(get) -> list[float]:
        return [v for v in (get(s) for s in summaries) if v is not None]

    steady = values(lambda s: s["formation"]["max_distance_error_steady_m"])
    seps = values(lambda s: s["min_separation_m"])
    clear = values(lambda s: s["min_obstacle_clearance_m"])
    dropped = sum(u["messages"]["dropped"] for s in summaries for u in s["uavs"].values())
    received = sum(u["messages"]["received"] for s in summaries for u in s["uavs"].values())
    n_uavs = len(summaries[0]["uavs"])
    return {
        "runs": len(summaries),
        "survived": sum(1 for v in verdicts if not v),
        "problems": [v for v in verdicts if v],
        "settled": len(values(lambda s: s["formation"]["settle_time_s"])),
        "steady_max_distance_error_m": {
            "mean": statistics.fmean(steady) if steady else None,
            "worst": max(steady) if steady else None,
        },
        "min_separation_m": min(seps) if seps else None,
        "min_obstacle_clearance_m": min(clear) if clear else None,
        "ticks_without_single_tracker": sum(s["ticks_without_single_tracker"] for s in summaries),
        "solves_per_uav": statistics.fmean(s["solves_total"] / n_uavs for s in summaries),
        "dropped_share": dropped / (dropped + received) if dropped + received else 0.0,
        "messages_per_uav_per_s": statistics.fmean(
            traffic_per_uav(s)["messages_per_s"] for s in summaries),
        "bytes_per_uav_per_s": statistics.fmean(
            traffic_per_uav(s)["bytes_per_s"] for s in summaries),
    }


async def sweep(
    scenario: Scenario,
    losses: list[float],
    delays: list[int],
    seeds: list[int],
    out_dir: Path,
    scenario_file: Path | None = None,
    burst_length: float | None = None,
    publish: str | None = None,
) -> dict[str, Any]:
    """Run every (loss, delay, seed); returns (and writes sweep.json / sweep.md) the grid.
    ``publish`` overrides ``network.publish`` (default: the file's)."""
    if publish is not None:
        scenario = with_overrides(scenario, publish=publish)
    cells = []
    for loss in losses:
        for delay in delays:
            summaries, verdicts = [], []
            for seed in seeds:
                sc = with_overrides(scenario, seed=seed, loss=loss, delay_ticks=delay,
                                    burst_length=burst_length, transport="memory",
                                    clock="lockstep")
                run_dir = out_dir / f"loss{loss:g}-delay{delay}-seed{seed}"
                outcome = await run_single_process(sc, run_dir, scenario_file)
                summaries.append(outcome.summary)
                verdicts.append(verdict(outcome.summary, sc))
            cells.append({"loss": loss, "delay_ticks": delay, **_cell(summaries, verdicts)})
    result = {
        "scenario": scenario.run.name,
        "trigger": list(scenario.trigger.conditions),
        "publish": scenario.network.publish,
        "seeds": seeds,
        "loss_model": "bernoulli" if burst_length is None else
                      f"gilbert_elliott, mean burst {burst_length:g} messages",
        "separation_m": scenario.mpc.separation_m,
        "cells": cells,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "sweep.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    (out_dir / "sweep.md").write_text(render_markdown(result), encoding="utf-8")
    return result


def _num(value: float | None, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def render_markdown(result: dict[str, Any]) -> str:
    lines = [
        f"# {result['scenario']} under network stress: trigger "
        f"{{{', '.join(result['trigger'])}}}, publish {result.get('publish', 'every_tick')}, "
        f"loss {result['loss_model']}",
        "",
        f"Seeds {', '.join(map(str, result['seeds']))} per cell; a run survives when it "
        f"settles, keeps {result['separation_m']:g} m separation, enters no obstacle and has "
        "one tracker at every tick.",
        "",
        "| loss | delay ticks | survived | messages lost | solves per UAV "
        "| messages per UAV per s | steady max distance error m (mean / worst) "
        "| min separation m | min obstacle clearance m | ticks without one tracker |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in result["cells"]:
        e = c["steady_max_distance_error_m"]
        lines.append(
            f"| {c['loss']:g} | {c['delay_ticks']} | {c['survived']}/{c['runs']} | "
            f"{100 * c['dropped_share']:.0f} % | {c['solves_per_uav']:.0f} | "
            f"{c['messages_per_uav_per_s']:.2f} | {_num(e['mean'])} / {_num(e['worst'])} | {_num(c['min_separation_m'])} | "
            f"{_num(c['min_obstacle_clearance_m'])} | {c['ticks_without_single_tracker']} |"
        )
    failures = [(c["loss"], c["delay_ticks"], p) for c in result["cells"] for p in c["problems"]]
    if failures:
        lines += ["", "Runs that did not survive:", ""]
        lines += [f"- loss {loss:g}, delay {d}: {', '.join(p)}" for loss, d, p in failures]
    lines.append("")
    return "\n".join(lines)


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path)
    p.add_argument("--loss", type=_floats, default=[0.0, 0.1, 0.3, 0.5],
                   help="loss rates on every link, comma-separated (default 0,0.1,0.3,0.5)")
    p.add_argument("--delay-ticks", type=_ints, default=[0, 2, 4],
                   help="delays on every link in ticks, comma-separated (default 0,2,4)")
    p.add_argument("--burst-length", type=float, default=None,
                   help="Gilbert-Elliott bursts of this mean length (messages) instead of "
                        "independent loss")
    p.add_argument("--publish", choices=["every_tick", "on_event"], default=None,
                   help="override network.publish")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--duration", type=float, default=None, help="override run.duration_s, s")
    p.add_argument("--out", type=Path, default=None)


def sweep_command(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    scenario = with_overrides(scenario, duration_s=args.duration)
    for loss in args.loss:  # every grid value checked before the first run
        with_overrides(scenario, loss=loss, burst_length=args.burst_length)
    for delay in args.delay_ticks:
        with_overrides(scenario, delay_ticks=delay)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    out_dir = args.out or Path("runs") / f"sweep-{scenario.run.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    result = asyncio.run(sweep(scenario, args.loss, args.delay_ticks, seeds, out_dir,
                               args.scenario, args.burst_length, args.publish))
    print(render_markdown(result))
    print(f"written: {out_dir / 'sweep.json'}, {out_dir / 'sweep.md'}")
    return 0
