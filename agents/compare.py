"""``swarm-async compare``: the scenario's event trigger against time-triggered E1.

Both schemes run on the same seeds (in-memory transport, lockstep clock, so each run is
reproducible); the table mirrors the paper's Tables 10/11/15: solves per UAV and in total,
their ratio, settle time, distance error after settling, minimum separation and obstacle
clearance, as mean and standard deviation over seeds.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import time
from pathlib import Path
from typing import Any

from agents.runner import run_single_process
from swarm_async.scenario import Scenario, load_scenario, with_overrides

BASELINE = ["E1"]


def _stats(values: list[float | None]) -> dict[str, float | None]:
    clean = [v for v in values if v is not None]
    if not clean:
        return {"mean": None, "std": None, "n": 0}
    return {
        "mean": statistics.fmean(clean),
        "std": statistics.stdev(clean) if len(clean) > 1 else 0.0,
        "n": len(clean),
    }


def _scheme_row(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    uav_ids = sorted(summaries[0]["uavs"], key=int)
    return {
        "solves_per_uav": {u: _stats([s["uavs"][u]["solves"] for s in summaries]) for u in uav_ids},
        "solves_total": _stats([s["solves_total"] for s in summaries]),
        "settle_time_s": _stats([s["formation"]["settle_time_s"] for s in summaries]),
        "max_distance_error_after_settle_m": _stats(
            [s["formation"]["max_distance_error_after_settle_m"] for s in summaries]
        ),
        "max_shape_error_after_settle_m": _stats(
            [s["formation"]["max_shape_error_after_settle_m"] for s in summaries]
        ),
        "max_distance_error_steady_m": _stats(
            [s["formation"]["max_distance_error_steady_m"] for s in summaries]
        ),
        "rms_distance_error_steady_m": _stats(
            [s["formation"]["rms_distance_error_steady_m"] for s in summaries]
        ),
        "min_separation_m": _stats([s["min_separation_m"] for s in summaries]),
        "min_obstacle_clearance_m": _stats([s["min_obstacle_clearance_m"] for s in summaries]),
        "never_settled": sum(1 for s in summaries if s["formation"]["settle_time_s"] is None),
    }


async def compare(
    scenario: Scenario, seeds: list[int], out_dir: Path, scenario_file: Path | None = None
) -> dict[str, Any]:
    """Run both schemes on every seed; returns (and writes) the comparison."""
    event_trigger = list(scenario.trigger.conditions)
    per_seed = []
    runs: dict[str, list[dict[str, Any]]] = {"event": [], "time": []}
    for seed in seeds:
        pair = {}
        for label, trigger in (("event", event_trigger), ("time", BASELINE)):
            sc = with_overrides(scenario, seed=seed, trigger=trigger, transport="memory",
                                clock="lockstep")
            outcome = await run_single_process(sc, out_dir / f"{label}-seed{seed}", scenario_file)
            runs[label].append(outcome.summary)
            pair[label] = outcome.summary["solves_total"]
        per_seed.append({"seed": seed, "event_solves": pair["event"], "time_solves": pair["time"],
                         "ratio": pair["event"] / pair["time"]})
    ratios = [p["ratio"] for p in per_seed]
    result = {
        "scenario": scenario.run.name,
        "seeds": seeds,
        "event_trigger": event_trigger,
        "baseline_trigger": BASELINE,
        "ratio": statistics.fmean(ratios),
        "ratio_std": statistics.stdev(ratios) if len(ratios) > 1 else 0.0,
        "per_seed": per_seed,
        "event": _scheme_row(runs["event"]),
        "time": _scheme_row(runs["time"]),
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "compare.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    (out_dir / "compare.md").write_text(render_markdown(result), encoding="utf-8")
    return result


def _fmt(stat: dict[str, float | None], digits: int = 1) -> str:
    if stat["mean"] is None:
        return "–"
    return f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"


def render_markdown(result: dict[str, Any]) -> str:
    ev, tt = result["event"], result["time"]
    uavs = sorted(ev["solves_per_uav"], key=int)
    lines = [
        f"# {result['scenario']}: event-triggered {{{', '.join(result['event_trigger'])}}} "
        f"vs time-triggered E1",
        "",
        f"Seeds: {', '.join(map(str, result['seeds']))} (mean ± standard deviation over seeds).",
        "",
        "| | " + " | ".join(f"UAV {u} solves" for u in uavs)
        + " | total solves | settle time s | max distance error after settle m "
        "| max shape error after settle m | steady max / RMS distance error m "
        "| min separation m | min obstacle clearance m |",
        "|---" * (len(uavs) + 8) + "|",
    ]
    for label, row in (("event-triggered", ev), ("time-triggered (E1)", tt)):
        lines.append(
            f"| {label} | "
            + " | ".join(_fmt(row["solves_per_uav"][u], 0) for u in uavs)
            + f" | {_fmt(row['solves_total'], 0)} | {_fmt(row['settle_time_s'])} | "
            f"{_fmt(row['max_distance_error_after_settle_m'])} | "
            f"{_fmt(row['max_shape_error_after_settle_m'])} | "
            f"{_fmt(row['max_distance_error_steady_m'])} / {_fmt(row['rms_distance_error_steady_m'])} | "
            f"{_fmt(row['min_separation_m'])} | "
            f"{_fmt(row['min_obstacle_clearance_m'])} |"
        )
    lines += [
        "",
        f"**Ratio** (event-triggered solves / time-triggered solves): "
        f"{result['ratio']:.3f} ± {result['ratio_std']:.3f}",
        "",
        "Settling: the largest edge distance error falls below 20 m and stays there for 10 s; "
        "*after settle* maxima count from that instant (so they start just under 20 m), "
        "*steady* figures from 10 s later.",
        "",
    ]
    return "\n".join(lines)


def compare_command(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.duration is not None or args.safety is not None:
        scenario = with_overrides(scenario, duration_s=args.duration, safety_mode=args.safety)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    out_dir = args.out or Path("runs") / f"compare-{scenario.run.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    result = asyncio.run(compare(scenario, seeds, out_dir, args.scenario))
    print(render_markdown(result))
    print(f"written: {out_dir / 'compare.json'}, {out_dir / 'compare.md'}")
    return 0
