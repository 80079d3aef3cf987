"""``swarm-async compare``: the scenario's event trigger against time-triggered E1.

Both schemes run on the same seeds (in-memory transport, lockstep clock, so each run is
reproducible); the table mirrors the paper's Tables 10/11/15: solves per UAV and in total,
their ratio, settle time, distance error after settling, minimum separation and obstacle
clearance, and the messages and bytes each UAV sent (by kind: predictions, heartbeats,
requests; the lockstep markers apart), as mean and standard deviation over seeds. The
event-triggered scheme publishes as ``network.publish`` (or ``--publish``) says; the
time-triggered baseline always publishes every tick.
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
from swarm_async.summary import RunSummary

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


def _scheme_row(summaries: list[RunSummary]) -> dict[str, Any]:
    uav_ids = sorted(summaries[0].uavs, key=int)
    traffic = [s.mean_traffic_per_uav() for s in summaries]
    return {
        "solves_per_uav": {u: _stats([s.uavs[u].solves for s in summaries]) for u in uav_ids},
        "solves_total": _stats([s.solves_total for s in summaries]),
        "settle_time_s": _stats([s.formation.settle_time_s for s in summaries]),
        "max_distance_error_after_settle_m": _stats(
            [s.formation.max_distance_error_after_settle_m for s in summaries]
        ),
        "max_shape_error_after_settle_m": _stats(
            [s.formation.max_shape_error_after_settle_m for s in summaries]
        ),
        "max_distance_error_steady_m": _stats(
            [s.formation.max_distance_error_steady_m for s in summaries]
        ),
        "rms_distance_error_steady_m": _stats(
            [s.formation.rms_distance_error_steady_m for s in summaries]
        ),
        "min_separation_m": _stats([s.min_separation_m for s in summaries]),
        "min_obstacle_clearance_m": _stats([s.min_obstacle_clearance_m for s in summaries]),
        "never_settled": sum(1 for s in summaries if s.formation.settle_time_s is None),
        "traffic_per_uav": {k: _stats([t[k] for t in traffic]) for k in traffic[0]},
    }


async def compare(
    scenario: Scenario, seeds: list[int], out_dir: Path, scenario_file: Path | None = None,
    publish: str | None = None,
) -> dict[str, Any]:
    """Run both schemes on every seed; returns (and writes) the comparison. ``publish``
    overrides ``network.publish`` of the event-triggered scheme (default: the file's); the
    time-triggered one always publishes at every tick."""
    if publish is not None:
        scenario = with_overrides(scenario, publish=publish)
    event_trigger = list(scenario.trigger.conditions)
    per_seed = []
    runs: dict[str, list[RunSummary]] = {"event": [], "time": []}
    for seed in seeds:
        pair = {}
        for label, trigger in (("event", event_trigger), ("time", BASELINE)):
            # the time-triggered scheme publishes at every tick, as in the paper
            sc = with_overrides(scenario, seed=seed, trigger=trigger, transport="memory",
                                clock="lockstep",
                                publish=None if label == "event" else "every_tick")
            outcome = await run_single_process(sc, out_dir / f"{label}-seed{seed}", scenario_file)
            runs[label].append(outcome.summary)
            pair[label] = outcome.summary.solves_total
            pair[f"{label}_messages"] = outcome.summary.mean_traffic_per_uav()["messages_sent"]
        per_seed.append({"seed": seed, "event_solves": pair["event"], "time_solves": pair["time"],
                         "ratio": pair["event"] / pair["time"],
                         "event_messages_per_uav": pair["event_messages"],
                         "time_messages_per_uav": pair["time_messages"]})
    ratios = [p["ratio"] for p in per_seed]
    result = {
        "scenario": scenario.run.name,
        "seeds": seeds,
        "event_trigger": event_trigger,
        "baseline_trigger": BASELINE,
        "publish": scenario.network.publish,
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
        f"(publish {result.get('publish', 'every_tick')}) vs time-triggered E1 (every tick)",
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
        "Messages sent per UAV (one publish reaches every neighbour; markers: the lockstep "
        "clock's \"nothing new\", not counted in the total):",
        "",
        "| | predictions | heartbeats | requests | total | kB | markers |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, row in (("event-triggered", ev), ("time-triggered (E1)", tt)):
        t = row["traffic_per_uav"]
        kb = {"mean": t["bytes_sent"]["mean"] / 1e3, "std": t["bytes_sent"]["std"] / 1e3}
        lines.append(
            f"| {label} | {_fmt(t['predictions_sent'], 0)} | {_fmt(t['heartbeats_sent'], 0)} | "
            f"{_fmt(t['requests_sent'], 0)} | {_fmt(t['messages_sent'], 0)} | {_fmt(kb)} | "
            f"{_fmt(t['markers_sent'], 0)} |"
        )
    lines += [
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
    result = asyncio.run(compare(scenario, seeds, out_dir, args.scenario,
                                 getattr(args, "publish", None)))
    print(render_markdown(result))
    print(f"written: {out_dir / 'compare.json'}, {out_dir / 'compare.md'}")
    return 0
