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
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from agents.batch import BatchRun, fly_batch
from swarm_async.aggregate import stats
from swarm_async.formatting import mean_std
from swarm_async.scenario import Scenario, load_scenario, with_overrides
from swarm_async.summary import RunSummary

BASELINE = ["E1"]
ARMS = ("event", "time")


def _stats(values: Iterable[float | int | None]) -> dict[str, float | int | None]:
    """A figure over seeds as compare.json stores it: ``{"mean", "std", "n"}``."""
    return stats(values).mean_std_n()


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
        "never_settled": stats(s.formation.settle_time_s for s in summaries).missing,
        "traffic_per_uav": {k: _stats([t[k] for t in traffic]) for k in traffic[0]},
    }


async def compare(
    scenario: Scenario, seeds: list[int], out_dir: Path, scenario_file: Path | None = None,
    publish: str | None = None, *, jobs: int = 1,
) -> dict[str, Any]:
    """Run both schemes on every seed; returns (and writes) the comparison. ``publish``
    overrides ``network.publish`` of the event-triggered scheme (default: the file's); the
    time-triggered one always publishes at every tick. ``jobs`` > 1 flies the runs in that
    many worker processes (the same result: every run is seeded on its own)."""
    if publish is not None:
        scenario = with_overrides(scenario, publish=publish)
    event_trigger = list(scenario.trigger.conditions)
    batch: list[BatchRun] = []
    for seed in seeds:
        for label, trigger in (("event", event_trigger), ("time", BASELINE)):
            # the time-triggered scheme publishes at every tick, as in the paper
            sc = with_overrides(scenario, seed=seed, trigger=trigger, transport="memory",
                                clock="lockstep",
                                publish=None if label == "event" else "every_tick")
            batch.append(BatchRun(sc, out_dir / f"{label}-seed{seed}", scenario_file))
    summaries = await fly_batch(batch, jobs)
    runs = {arm: summaries[n::len(ARMS)] for n, arm in enumerate(ARMS)}
    per_seed = [
        {"seed": seed, "event_solves": ev.solves_total, "time_solves": tt.solves_total,
         "ratio": ev.solves_total / tt.solves_total,
         "event_messages_per_uav": ev.mean_traffic_per_uav()["messages_sent"],
         "time_messages_per_uav": tt.mean_traffic_per_uav()["messages_sent"]}
        for seed, ev, tt in zip(seeds, runs["event"], runs["time"])
    ]
    ratio = stats(p["ratio"] for p in per_seed)
    result = {
        "scenario": scenario.run.name,
        "seeds": seeds,
        "event_trigger": event_trigger,
        "baseline_trigger": BASELINE,
        "publish": scenario.network.publish,
        "ratio": ratio.mean,
        "ratio_std": ratio.std,
        "per_seed": per_seed,
        "event": _scheme_row(runs["event"]),
        "time": _scheme_row(runs["time"]),
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "compare.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    (out_dir / "compare.md").write_text(render_markdown(result), encoding="utf-8")
    return result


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
            + " | ".join(mean_std(row["solves_per_uav"][u], 0) for u in uavs)
            + f" | {mean_std(row['solves_total'], 0)} | {mean_std(row['settle_time_s'])} | "
            f"{mean_std(row['max_distance_error_after_settle_m'])} | "
            f"{mean_std(row['max_shape_error_after_settle_m'])} | "
            f"{mean_std(row['max_distance_error_steady_m'])} / {mean_std(row['rms_distance_error_steady_m'])} | "
            f"{mean_std(row['min_separation_m'])} | "
            f"{mean_std(row['min_obstacle_clearance_m'])} |"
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
            f"| {label} | {mean_std(t['predictions_sent'], 0)} | {mean_std(t['heartbeats_sent'], 0)} | "
            f"{mean_std(t['requests_sent'], 0)} | {mean_std(t['messages_sent'], 0)} | {mean_std(kb)} | "
            f"{mean_std(t['markers_sent'], 0)} |"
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
    if getattr(args, "variant_patch", None):  # one variant of --solver/--controller
        scenario = scenario.with_patch(args.variant_patch)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    out_dir = args.out or Path("runs") / f"compare-{scenario.run.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    result = asyncio.run(compare(scenario, seeds, out_dir, args.scenario,
                                 getattr(args, "publish", None),
                                 jobs=max(1, getattr(args, "jobs", 1))))
    print(render_markdown(result))
    print(f"written: {out_dir / 'compare.json'}, {out_dir / 'compare.md'}")
    return 0
