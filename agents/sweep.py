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
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.batch import BatchRun, fly_batch_sync
from swarm_async.aggregate import Stats, stats
from swarm_async.formatting import number
from swarm_async.obstacle_fields import ObstacleFieldError, with_random_obstacles
from swarm_async.scenario import Scenario, ScenarioError, load_scenario, with_overrides
from swarm_async.summary import RunSummary


def verdict(summary: RunSummary, scenario: Scenario) -> list[str]:
    """What went wrong in one run (empty list: it survived)."""
    problems = []
    if not summary.complete:
        problems.append("incomplete")
    if summary.formation.settle_time_s is None:
        problems.append("never settled")
    sep = summary.min_separation_m
    if sep is not None and sep < scenario.mpc.separation_m:
        problems.append(f"separation {sep:.1f} m")
    clearance = summary.min_obstacle_clearance_m
    if clearance is not None and clearance < 0.0:
        problems.append(f"obstacle incursion {clearance:.1f} m")
    if summary.ticks_without_single_tracker:
        problems.append(f"{summary.ticks_without_single_tracker} ticks without one tracker")
    return problems


def _cell(
    summaries: list[RunSummary], verdicts: list[list[str]], separation_m: float
) -> dict[str, Any]:
    def of(get: Callable[[RunSummary], float | int | None]) -> Stats:
        return stats(get(s) for s in summaries)

    seps = [v for v in (s.min_separation_m for s in summaries) if v is not None]
    clear_all = [s.min_obstacle_clearance_m for s in summaries]
    dropped = sum(u.messages.dropped for s in summaries for u in s.uavs.values())
    received = sum(u.messages.received for s in summaries for u in s.uavs.values())
    n_uavs = len(summaries[0].uavs)
    settle = of(lambda s: s.formation.settle_time_s)
    return {
        "runs": len(summaries),
        "survived": sum(1 for v in verdicts if not v),
        "problems": [v for v in verdicts if v],
        "settled": settle.n,
        "incursions": sum(1 for c in clear_all if c is not None and c < 0.0),
        "separation_breaches": sum(1 for v in seps if v < separation_m),
        "settle_time_s": settle.mean_worst(),
        "steady_max_shape_error_m": of(lambda s: s.formation.max_shape_error_steady_m).mean_worst(),
        "final_max_shape_error_m": of(lambda s: s.formation.max_shape_error_final_m).mean_worst(),
        "fallback_ticks": sum(s.safety.fallback_ticks for s in summaries),
        "steady_max_distance_error_m":
            of(lambda s: s.formation.max_distance_error_steady_m).mean_worst(),
        "min_separation_m": stats(seps).min,
        "min_obstacle_clearance_m": stats(clear_all).min,
        "ticks_without_single_tracker": sum(s.ticks_without_single_tracker for s in summaries),
        "solves_per_uav": of(lambda s: s.solves_total / n_uavs).mean,
        "dropped_share": dropped / (dropped + received) if dropped + received else 0.0,
        "messages_per_uav_per_s": of(lambda s: s.mean_traffic_per_uav()["messages_per_s"]).mean,
        "bytes_per_uav_per_s": of(lambda s: s.mean_traffic_per_uav()["bytes_per_s"]).mean,
    }


def run_scenario(
    base: Scenario,
    *,
    seed: int,
    loss: float,
    delay: int,
    burst_length: float | None,
    safety: str | None,
    random_obstacles: int | None,
    faults: list[dict[str, Any]] | None = None,
) -> Scenario:
    """The scenario of one grid run: memory, lockstep, with the cell's network, mode and
    faults."""
    sc = with_overrides(base, seed=seed, loss=loss, delay_ticks=delay, burst_length=burst_length,
                        transport="memory", clock="lockstep", safety_mode=safety,
                        faults=faults or None)
    if random_obstacles is not None:
        sc = with_random_obstacles(sc, random_obstacles)
    return sc


def sweep(
    scenario: Scenario,
    losses: list[float],
    delays: list[int],
    seeds: list[int],
    out_dir: Path,
    scenario_file: Path | None = None,
    burst_length: float | None = None,
    *,
    safety_modes: list[str] | None = None,
    random_obstacles: int | None = None,
    jobs: int = 1,
    partitions_s: list[float] | None = None,
    partition_uavs: list[int] | None = None,
    partition_at_s: float = 30.0,
    faults: list[dict[str, Any]] | None = None,
    publish: str | None = None,
    scenario_of: Callable[[int], Scenario] | None = None,
) -> dict[str, Any]:
    """Run every (safety mode, loss, delay, [partition length,] seed); returns (and writes
    sweep.json / sweep.md) the grid. ``publish`` overrides ``network.publish`` (default:
    the file's). ``jobs`` > 1 flies runs in that many worker processes;
    every run is seeded on its own, so the grid does not depend on ``jobs``.
    ``partitions_s``: a grid dimension of partition lengths, s (0: none) of
    ``partition_uavs`` (default: the lowest UAV id) from the rest at ``partition_at_s``;
    ``faults``: ``[[faults]]`` entries added to every run; ``scenario_of``: each seed flies
    its own scenario (``swarm-async sweep --random-scenario``: drawn by
    swarm_async.scenario_gen), ``scenario`` then only names the sweep."""
    if publish is not None:
        scenario = with_overrides(scenario, publish=publish)
    modes: list[str | None] = list(safety_modes) if safety_modes else [None]
    lengths: list[float | None] = list(partitions_s) if partitions_s else [None]
    Key = tuple[str | None, float, int, float | None]
    keys: list[Key] = [
        (mode, loss, delay, length)
        for mode in modes for loss in losses for delay in delays for length in lengths
    ]
    runs: list[tuple[Key, BatchRun]] = []
    for key in keys:
        mode, loss, delay, length = key
        cut = partition_fault(scenario, length, partition_uavs, partition_at_s)
        for seed in seeds:
            base = scenario if scenario_of is None else scenario_of(seed)
            if publish is not None and scenario_of is not None:
                base = with_overrides(base, publish=publish)
            sc = run_scenario(base, seed=seed, loss=loss, delay=delay,
                              burst_length=burst_length, safety=mode,
                              random_obstacles=random_obstacles,
                              faults=[*(faults or []), *cut])
            name = "" if mode is None else f"{mode}-"
            name += f"loss{loss:g}-delay{delay}"
            name += "" if length is None else f"-partition{length:g}"
            runs.append((key, BatchRun(sc, out_dir / f"{name}-seed{seed}", scenario_file)))
    summaries = fly_batch_sync([r for _, r in runs], jobs)
    by_cell: dict[Key, tuple[list[RunSummary], list[list[str]]]] = {k: ([], []) for k in keys}
    for (key, run), summary in zip(runs, summaries):
        by_cell[key][0].append(summary)
        by_cell[key][1].append(verdict(summary, run.scenario))
    cells = []
    for key in keys:
        mode, loss, delay, length = key
        cell: dict[str, Any] = {"loss": loss, "delay_ticks": delay}
        if mode is not None:
            cell["safety"] = mode
        if length is not None:
            cell["partition_s"] = length
        cells.append({**cell, **_cell(*by_cell[key], scenario.mpc.separation_m)})
    result = {
        "scenario": scenario.run.name,
        "trigger": list(scenario.trigger.conditions),
        "publish": scenario.network.publish,
        "seeds": seeds,
        "loss_model": "bernoulli" if burst_length is None else
                      f"gilbert_elliott, mean burst {burst_length:g} messages",
        "separation_m": scenario.mpc.separation_m,
        "obstacles": "scenario" if random_obstacles is None else
                     f"{random_obstacles} random per run (seeded)",
        "random_scenario": scenario_of is not None,
        "cells": cells,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "sweep.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    (out_dir / "sweep.md").write_text(render_markdown(result), encoding="utf-8")
    return result


def partition_fault(scenario: Scenario, length: float | None, uavs: list[int] | None,
                    at_s: float) -> list[dict[str, Any]]:
    """The ``[[faults]]`` entry of one partition length (none for None or 0)."""
    if not length:
        return []
    side = uavs or scenario.uav_ids[:1]
    return [{"kind": "partition", "uavs": list(side), "at_s": at_s, "duration_s": length}]


def render_markdown(result: dict[str, Any]) -> str:
    with_partition = any("partition_s" in c for c in result["cells"])
    lines = [
        f"# {result['scenario']} under network stress: trigger "
        f"{{{', '.join(result['trigger'])}}}, publish {result.get('publish', 'every_tick')}, "
        f"loss {result['loss_model']}",
        "",
        f"Seeds {_seed_range(result['seeds'])} per cell ({len(result['seeds'])} runs); "
        f"obstacles: {result.get('obstacles', 'scenario')}; a run survives when it "
        f"settles, keeps {result['separation_m']:g} m separation, enters no obstacle and has "
        "one tracker at every tick.",
        "",
        "| safety | loss | delay ticks | " + ("partition s | " if with_partition else "")
        + "survived | messages lost | solves per UAV | messages per UAV per s "
        "| steady max distance error m (mean / worst) | min separation m "
        "| min obstacle clearance m | ticks without one tracker |",
        "|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if with_partition else ""),
    ]
    for c in result["cells"]:
        e = c["steady_max_distance_error_m"]
        part = f"{c['partition_s']:g} | " if with_partition else ""
        lines.append(
            f"| {c.get('safety', 'scenario')} | "
            f"{c['loss']:g} | {c['delay_ticks']} | {part}{c['survived']}/{c['runs']} | "
            f"{100 * c['dropped_share']:.0f} % | {c['solves_per_uav']:.0f} | "
            f"{c['messages_per_uav_per_s']:.2f} | {number(e['mean'])} / {number(e['worst'])} | {number(c['min_separation_m'])} | "
            f"{number(c['min_obstacle_clearance_m'])} | {c['ticks_without_single_tracker']} |"
        )
    failures = [(c.get("safety", "scenario"), c["loss"], c["delay_ticks"], c.get("partition_s"), p)
                for c in result["cells"] for p in c["problems"]]
    if failures:
        lines += ["", "Runs that did not survive:", ""]
        lines += [f"- {mode}, loss {loss:g}, delay {d}"
                  + ("" if cut is None else f", partition {cut:g} s") + f": {', '.join(p)}"
                  for mode, loss, d, cut, p in failures]
    lines.append("")
    return "\n".join(lines)


def _seed_range(seeds: list[int]) -> str:
    if len(seeds) > 3 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}..{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _modes(text: str) -> list[str]:
    modes = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in modes if m not in ("hard", "soft")]
    if bad or not modes:
        raise argparse.ArgumentTypeError(f"--safety takes hard, soft or hard,soft; got {text!r}")
    return modes


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def _n_range(text: str) -> tuple[int, int]:
    low, _, high = text.partition("-")
    try:
        n_min, n_max = int(low), int(high or low)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--n-range takes MIN-MAX (UAVs), e.g. 3-20; got {text!r}") from None
    return n_min, n_max


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, nargs="?", default=None,
                   help="scenario TOML file (not with --random-scenario)")
    p.add_argument("--random-scenario", action="store_true",
                   help="each seed flies its own scenario drawn by `swarm-async generate --seed S` "
                        "(swarm_async/scenario_gen.py)")
    p.add_argument("--n-range", type=_n_range, default=(3, 20), metavar="MIN-MAX",
                   help="with --random-scenario: UAVs per drawn scenario (default 3-20)")
    p.add_argument("--formation", default=None,
                   help="with --random-scenario: only this formation kind (v, arrowhead, "
                        "line_abreast, column, block, ring, tree)")
    p.add_argument("--arcs", type=int, default=None,
                   help="with --random-scenario: arcs per path (default 1-3 drawn)")
    p.add_argument("--obstacles", type=int, default=None,
                   help="with --random-scenario: obstacles per scenario (default 0-3 drawn)")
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
    p.add_argument("--safety", type=_modes, default=None,
                   help="safety modes to fly side by side, e.g. hard,soft (default: the scenario's)")
    p.add_argument("--random-obstacles", type=int, default=None, metavar="K",
                   help="replace the scenario's obstacles, in each run, by K obstacles drawn "
                        "from that run's seed along the virtual trajectory")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: one per core)")
    p.add_argument("--partition-s", type=_floats, default=None,
                   help="a grid dimension: partition lengths, s, comma-separated (0: none), "
                        "of --partition-uavs from the rest at --partition-at-s")
    p.add_argument("--partition-uavs", type=_ints, default=None,
                   help="the cut-off side of --partition-s (default: the lowest UAV id)")
    p.add_argument("--partition-at-s", type=float, default=30.0,
                   help="when each --partition-s partition starts, s (default 30)")
    from swarm_async.cli import add_fault_option

    add_fault_option(p)


def _random_scenarios(
    args: argparse.Namespace, seeds: list[int]
) -> tuple[Scenario, Callable[[int], Scenario]]:
    """The first seed's drawn scenario (names the sweep) and the draw of every seed; each
    draw checked before the first run (a bad option: ScenarioError naming it)."""
    from swarm_async.scenario_gen import GeneratorError, generate

    n_min, n_max = args.n_range
    options = dict(n_min=n_min, n_max=n_max, formation=args.formation, arcs=args.arcs,
                   obstacles=args.obstacles)
    where = Path("<sweep --random-scenario>")
    drawn: dict[int, Scenario] = {}
    try:
        for seed in seeds:
            drawn[seed] = with_overrides(generate(seed, **options), duration_s=args.duration)
    except GeneratorError as exc:
        raise ScenarioError(where, [str(exc)]) from exc
    first = drawn[seeds[0]].model_dump(mode="json")
    first["run"]["name"] = f"random-n{n_min}-{n_max}" + (f"-{args.formation}" if args.formation else "")
    from swarm_async.scenario import parse_scenario

    return parse_scenario(first, str(where)), drawn.__getitem__


def sweep_command(args: argparse.Namespace) -> int:
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    scenario_of = None
    if args.random_scenario:
        if args.scenario is not None:
            raise ScenarioError(args.scenario, ["--random-scenario draws the scenarios: give no file"])
        scenario, scenario_of = _random_scenarios(args, seeds)
    elif args.scenario is None:
        raise ScenarioError(Path("<sweep>"), ["a scenario file or --random-scenario is required"])
    else:
        scenario = load_scenario(args.scenario)
    scenario = with_overrides(scenario, duration_s=args.duration)
    for loss in args.loss:  # every grid value checked before the first run
        with_overrides(scenario, loss=loss, burst_length=args.burst_length)
    for delay in args.delay_ticks:
        with_overrides(scenario, delay_ticks=delay)
    from swarm_async.cli import faults_of

    faults = faults_of(args)
    for length in args.partition_s or []:
        with_overrides(scenario, faults=[*faults, *partition_fault(
            scenario, length, args.partition_uavs, args.partition_at_s)])
    if args.random_obstacles is not None:
        try:  # every seed's field checked before the first run
            for seed in seeds:
                base = scenario if scenario_of is None else scenario_of(seed)
                with_random_obstacles(with_overrides(base, seed=seed), args.random_obstacles)
        except ObstacleFieldError as exc:
            raise ScenarioError(args.scenario or Path("<sweep --random-scenario>"),
                                [f"--random-obstacles: {exc}"]) from exc
    out_dir = args.out or Path("runs") / f"sweep-{scenario.run.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    started = time.monotonic()
    result = sweep(scenario, args.loss, args.delay_ticks, seeds, out_dir, args.scenario,
                   args.burst_length, safety_modes=args.safety,
                   random_obstacles=args.random_obstacles, jobs=max(1, args.jobs),
                   partitions_s=args.partition_s, partition_uavs=args.partition_uavs,
                   partition_at_s=args.partition_at_s, faults=faults, publish=args.publish,
                   scenario_of=scenario_of)
    elapsed = time.monotonic() - started
    print(render_markdown(result))
    n_runs = sum(c["runs"] for c in result["cells"])
    print(f"{n_runs} runs in {elapsed:.0f} s ({60 * n_runs / max(elapsed, 1e-9):.0f} runs/min, "
          f"{max(1, args.jobs)} jobs)")
    print(f"written: {out_dir / 'sweep.json'}, {out_dir / 'sweep.md'}")
    return 0
