"""Event-triggered communication: messages and bytes per UAV with ``network.publish`` =
``every_tick`` and ``on_event``, side by side with solves and steady-state errors
(docs/results.md, "Event-triggered communication").

    python bench/publish_table.py --seeds 2                  # the table (clean network)
    python bench/publish_table.py --loss-sweep --seeds 2     # on_event vs every_tick under loss
    python bench/publish_table.py --heartbeat-study 1,2,4,8 --loss 0.2 --seeds 2
    python bench/publish_table.py --seeds 5 --json out.json  # more seeds, machine-readable

Every run is in memory with the lockstep clock (reproducible; the same log as over Zenoh,
tests/agents/test_same_log_everywhere.py). Figures are means over seeds (± standard
deviation) and over the UAVs of a run. "messages" are predictions + heartbeats + requests
sent by one UAV (one publish reaches all its neighbours); the lockstep clock's "nothing new"
markers are a simulation device and are shown apart.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.batch import BatchRun, fly_batch  # noqa: E402
from swarm_async.scenario import load_scenario, parse_scenario, with_overrides  # noqa: E402
from swarm_async.aggregate import stats  # noqa: E402
from swarm_async.formatting import mean_std, number  # noqa: E402
from swarm_async.summary import RunSummary  # noqa: E402

SCENARIOS = [
    "paper_example1", "paper_example2_case_a", "paper_example2_case_b",
    "paper_example2_case_c", "paper_example2_case_d", "paper_example3_obstacles", "wedge5",
]
MODES = ("every_tick", "on_event")


def _stat(values: list[float | None]) -> dict[str, float | int | None]:
    return stats(values).mean_std_n()


def row_of(summaries: list[RunSummary]) -> dict[str, Any]:
    """One (scenario, mode[, network]) cell over seeds."""
    def per_run(s: RunSummary) -> dict[str, float | None]:
        t = s.mean_traffic_per_uav()
        n = len(s.uavs)
        uavs = [u.traffic for u in s.uavs.values()]
        return {
            "solves": s.solves_total / n,
            "predictions": t["predictions_sent"],
            "heartbeats": t["heartbeats_sent"],
            "requests": t["requests_sent"],
            "markers": t["markers_sent"],
            "messages": t["messages_sent"],
            "kB": t["bytes_sent"] / 1e3,
            "messages_per_s": t["messages_per_s"],
            "kB_per_s": t["bytes_per_s"] / 1e3,
            "recovery_requests": sum(u.recovery_requests for u in uavs) / n,
            "recovered": sum(u.recovered for u in uavs) / n,
            "settle_s": s.formation.settle_time_s,
            "steady_max_m": s.formation.max_distance_error_steady_m,
            "steady_rms_m": s.formation.rms_distance_error_steady_m,
            "min_separation_m": s.min_separation_m,
            "min_obstacle_clearance_m": s.min_obstacle_clearance_m,
            "ticks_without_single_tracker": s.ticks_without_single_tracker,
        }
    runs = [per_run(s) for s in summaries]
    out: dict[str, Any] = {k: _stat([r[k] for r in runs]) for k in runs[0]}
    out["never_settled"] = stats(s.formation.settle_time_s for s in summaries).missing
    out["worst_steady_max_m"] = stats(r["steady_max_m"] for r in runs).max
    return out


def with_heartbeat(scenario, heartbeat_ticks: int | None):
    """The scenario with ``network.heartbeat_ticks`` replaced (None: unchanged)."""
    if heartbeat_ticks is None:
        return scenario
    data = scenario.model_dump(mode="json")
    data["network"]["heartbeat_ticks"] = heartbeat_ticks
    return parse_scenario(data, "<--heartbeat-ticks>")


async def run_cell(name: str, seeds: list[int], out: Path, heartbeat_ticks: int | None = None,
                   **overrides: Any) -> dict[str, Any]:
    file = ROOT / "scenarios" / f"{name}.toml"
    base = with_heartbeat(load_scenario(file), heartbeat_ticks)
    overrides = {k: v for k, v in overrides.items() if v is not None}
    tag = "-".join(f"{k}{v}" for k, v in overrides.items()) + f"-hb{heartbeat_ticks}"
    batch = [BatchRun(with_overrides(base, seed=seed, transport="memory", clock="lockstep",
                                     **overrides), out / f"{name}-{tag}-seed{seed}", file)
             for seed in seeds]
    return row_of(await fly_batch(batch))


def fmt(stat: dict[str, float | int | None], digits: int = 0) -> str:
    """mean ± std over seeds (the mean alone for one seed)."""
    return mean_std(stat, digits, bare_single=True)


def table_markdown(result: dict[str, Any]) -> str:
    lines = [
        f"Seeds {', '.join(map(str, result['seeds']))}; per UAV, mean over the UAVs of a run, "
        "then mean ± std over seeds.",
        "",
        "| scenario | publish | solves | predictions | heartbeats | requests | messages "
        "| kB sent | (markers) | steady max / RMS distance error m | settle s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, modes in result["rows"].items():
        for mode, r in modes.items():
            lines.append(
                f"| {name} | {mode} | {fmt(r['solves'])} | {fmt(r['predictions'])} | "
                f"{fmt(r['heartbeats'])} | {fmt(r['requests'])} | {fmt(r['messages'])} | "
                f"{fmt(r['kB'])} | {fmt(r['markers'])} | "
                f"{fmt(r['steady_max_m'], 1)} / {fmt(r['steady_rms_m'], 1)} | "
                f"{fmt(r['settle_s'], 1)} |"
            )
    return "\n".join(lines) + "\n"


def sweep_markdown(result: dict[str, Any]) -> str:
    lines = [
        f"{result['scenario']}, seeds {', '.join(map(str, result['seeds']))} per cell "
        f"(loss on every link; bursty: Gilbert–Elliott, mean burst {result['burst_length']:g} "
        "messages, same mean loss rate).",
        "",
        "| loss | model | delay ticks | publish | messages per UAV per s | kB per UAV per s "
        "| asked / recovered per UAV | steady max distance error m (mean / worst) "
        "| steady RMS m | never settled |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in result["cells"]:
        r = c["row"]
        worst = r["worst_steady_max_m"]
        lines.append(
            f"| {c['loss']:g} | {c['model']} | {c['delay_ticks']} | {c['publish']} | "
            f"{fmt(r['messages_per_s'], 2)} | {fmt(r['kB_per_s'], 2)} | "
            f"{fmt(r['recovery_requests'])} / "
            f"{fmt(r['recovered'])} | {fmt(r['steady_max_m'], 1)} / "
            f"{number(worst)} | {fmt(r['steady_rms_m'], 1)} | "
            f"{r['never_settled']} |"
        )
    return "\n".join(lines) + "\n"


async def main_async(args: argparse.Namespace) -> dict[str, Any]:
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="publish-table-"))
    started = time.perf_counter()
    if not args.loss_sweep:
        rows: dict[str, dict[str, Any]] = {}
        for name in args.scenarios:
            rows[name] = {}
            for mode in MODES:
                rows[name][mode] = await run_cell(name, seeds, out, publish=mode,
                                                  duration_s=args.duration)
                print(f"  {name} {mode}: done ({time.perf_counter() - started:.0f} s)",
                      file=sys.stderr, flush=True)
        return {"kind": "table", "seeds": seeds, "rows": rows}
    cells = []
    if args.heartbeat_study:
        for hb in args.heartbeat_study:
            for loss in args.loss:
                row = await run_cell(args.sweep_scenario, seeds, out, heartbeat_ticks=hb,
                                     publish="on_event", loss=loss, duration_s=args.duration)
                cells.append({"loss": loss, "model": "bernoulli", "delay_ticks": 0,
                              "publish": f"on_event, heartbeat_ticks {hb}", "row": row})
                print(f"  heartbeat {hb} loss {loss:g}: done "
                      f"({time.perf_counter() - started:.0f} s)", file=sys.stderr, flush=True)
        return {"kind": "loss_sweep", "scenario": args.sweep_scenario, "seeds": seeds,
                "burst_length": args.burst_length, "cells": cells}
    for loss in args.loss:
        for model in ("bernoulli", "bursty"):
            for delay in args.delay_ticks:
                for mode in MODES:
                    row = await run_cell(
                        args.sweep_scenario, seeds, out, publish=mode, loss=loss,
                        delay_ticks=delay, duration_s=args.duration,
                        burst_length=args.burst_length if model == "bursty" else None,
                    )
                    cells.append({"loss": loss, "model": model, "delay_ticks": delay,
                                  "publish": mode, "row": row})
                    print(f"  loss {loss:g} {model} delay {delay} {mode}: done "
                          f"({time.perf_counter() - started:.0f} s)", file=sys.stderr, flush=True)
    return {"kind": "loss_sweep", "scenario": args.sweep_scenario, "seeds": seeds,
            "burst_length": args.burst_length, "cells": cells}


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--scenarios", type=lambda t: t.split(","), default=SCENARIOS)
    p.add_argument("--duration", type=float, default=None, help="override run.duration_s, s")
    p.add_argument("--loss-sweep", action="store_true",
                   help="on_event vs every_tick under Bernoulli and bursty loss with delay")
    p.add_argument("--heartbeat-study", type=_ints, default=None,
                   help="instead: on_event with these heartbeat_ticks (e.g. 1,2,4,8) at each "
                        "--loss (Bernoulli, no delay)")
    p.add_argument("--sweep-scenario", default="paper_example2_case_a")
    p.add_argument("--loss", type=_floats, default=[0.1, 0.3])
    p.add_argument("--delay-ticks", type=_ints, default=[0, 2])
    p.add_argument("--burst-length", type=float, default=3.0)
    p.add_argument("--out", default=None, help="keep the results folders here")
    p.add_argument("--json", default=None, help="also write the figures as JSON")
    p.add_argument("--render", default=None, help="only print the table of a --json file")
    args = p.parse_args()
    if args.render:
        result = json.loads(Path(args.render).read_text(encoding="utf-8"))
        print(table_markdown(result) if result["kind"] == "table" else sweep_markdown(result))
        return
    if args.heartbeat_study and not args.loss_sweep:
        args.loss_sweep = True
    result = asyncio.run(main_async(args))
    print(table_markdown(result) if result["kind"] == "table" else sweep_markdown(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
