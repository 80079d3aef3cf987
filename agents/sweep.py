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
import contextlib
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from agents.batch import BatchRun
from agents.sweep_backends import BACKENDS, BackendUnavailable, fly_each, require_backend
from agents.sweep_store import (
    RowStore,
    RowStoreError,
    read_plan,
    write_plan,
    write_rows,
)
from swarm_async.formatting import number
from swarm_async.obstacle_fields import ObstacleFieldError, with_random_obstacles
from swarm_async.scenario import Scenario, ScenarioError, load_scenario, with_overrides
from swarm_async.sweep_grid import (
    WHOLE,
    Shard,
    SweepGrid,
    active_dimensions,
    grid_cells,
    grid_runs,
    parse_shard,
    partition_fault,
    plan_digest,
    run_scenario,
)
from swarm_async.sweep_rows import cell_statistics, row_columns, row_of, rows_by_cell, verdict

#: exit codes of the command (swarm_async/cli's)
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

__all__ = ["SweepError", "SweepInterrupted", "merge", "partition_fault", "render_markdown",
           "sweep", "verdict"]


class SweepError(ValueError):
    """A sweep that cannot start or be merged as asked (the message says why); exit code 2."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C: the runs finished so far are recorded; ``--resume`` finishes the sweep."""

    def __init__(self, done: int, total: int, out_dir: Path) -> None:
        super().__init__(f"{done} of {total} runs recorded in {out_dir}")
        self.done, self.total, self.out_dir = done, total, out_dir


def _header(scenario: Scenario, grid: SweepGrid, *, random_scenario: bool) -> dict[str, Any]:
    """The fields of sweep.json above its cells."""
    return {
        "scenario": scenario.run.name,
        "trigger": list(scenario.trigger.conditions),
        "publish": scenario.network.publish,
        "seeds": list(grid.seeds),
        "loss_model": "bernoulli" if grid.burst_length is None else
                      f"gilbert_elliott, mean burst {grid.burst_length:g} messages",
        "separation_m": scenario.mpc.separation_m,
        "obstacles": "scenario" if grid.random_obstacles is None else
                     f"{grid.random_obstacles} random per run (seeded)",
        "random_scenario": random_scenario,
    }


def _columns(grid: SweepGrid) -> list[tuple[str, str]]:
    return row_columns([(d.key, d.column_type) for d in active_dimensions(grid)])


def result_of(header: dict[str, Any], grid: SweepGrid, rows: list[dict[str, Any]]
              ) -> dict[str, Any]:
    """sweep.json from the rows (cells in grid order; a cell with no row is left out)."""
    cells = []
    for cell, cell_rows in rows_by_cell(rows, grid_cells(grid)).items():
        if cell_rows:
            cells.append({**dict(cell), **cell_statistics(cell_rows)})
    return {**header, "cells": cells}


def _write_result(out_dir: Path, result: dict[str, Any]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "sweep.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    (out_dir / "sweep.md").write_text(render_markdown(result), encoding="utf-8")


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
    ranges_m: list[float] | None = None,
    winds_mps: list[float] | None = None,
    partition_uavs: list[int] | None = None,
    partition_at_s: float = 30.0,
    faults: list[dict[str, Any]] | None = None,
    publish: str | None = None,
    backend: str = "processes",
    ray_address: str | None = None,
    shard: Shard = WHOLE,
    resume: bool = False,
    rows_format: str | None = None,
    progress: bool = False,
    scenario_of: Callable[[int], Scenario] | None = None,
    transport: Literal["memory", "zenoh"] = "memory",
) -> dict[str, Any]:
    """Run every (safety mode, loss, delay, [partition length,] seed) of the grid (or of
    its ``shard``); returns (and writes sweep.json / sweep.md) the grid's cells, made from
    the rows that every finished run appends to ``out_dir`` (agents/sweep_store.py).

    ``publish`` overrides ``network.publish`` (default: the file's). ``jobs``: worker
    processes (``backend="processes"``) or the CPUs of a local Ray cluster
    (``backend="ray"``, or the cluster at ``ray_address``/``RAY_ADDRESS``); every run is
    seeded on its own, so the grid depends on neither. ``partitions_s``: a grid dimension
    of partition lengths, s (0: none) of ``partition_uavs`` (default: the lowest UAV id)
    from the rest at ``partition_at_s``; ``ranges_m`` / ``winds_mps``: grid dimensions of
    the radio's hard range (m) and the steady wind speed (m/s); ``faults``: ``[[faults]]`` entries added to every
    run; ``scenario_of``: each seed flies its own scenario (``swarm-async sweep
    --random-scenario``: drawn by swarm_async.scenario_gen), ``scenario`` then only names
    the sweep. ``transport``: ``"memory"`` (default) or ``"zenoh"`` (real sessions on
    loopback inside each run's process). ``resume``: continue the sweep recorded in ``out_dir`` (the same grid and shard),
    flying only the runs it has no row of; without it, ``out_dir`` must hold no rows.
    Ctrl-C raises :class:`SweepInterrupted` with every finished run recorded."""
    if publish is not None:
        scenario = with_overrides(scenario, publish=publish)
    if backend not in BACKENDS:
        raise SweepError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    require_backend(backend)
    grid = SweepGrid(seeds=list(seeds), losses=list(losses), delays=list(delays),
                     safety_modes=list(safety_modes) if safety_modes else None,
                     partitions_s=list(partitions_s) if partitions_s else None,
                     ranges_m=list(ranges_m) if ranges_m else None,
                     winds_mps=list(winds_mps) if winds_mps else None,
                     burst_length=burst_length, random_obstacles=random_obstacles,
                     partition_uavs=list(partition_uavs) if partition_uavs else None,
                     partition_at_s=partition_at_s, faults=list(faults or []),
                     transport=transport)
    runs = grid_runs(grid)
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise SweepError("the grid repeats a value: every loss, delay, mode, partition "
                         "length and seed must be given once")
    mine = shard.of(runs)
    header = _header(scenario, grid, random_scenario=scenario_of is not None)

    def base_of(seed: int) -> Scenario:
        if scenario_of is None:
            return scenario
        drawn = scenario_of(seed)
        return drawn if publish is None else with_overrides(drawn, publish=publish)

    bases = [scenario] if scenario_of is None else [base_of(seed) for seed in grid.seeds]
    plan = {"digest": plan_digest(bases, grid), "shard": str(shard), "runs": len(runs),
            "header": header, "grid": grid.model_dump(mode="json")}
    columns = _columns(grid)
    if RowStore.has_rows(out_dir):
        if not resume:
            raise SweepError(f"--out {out_dir} already holds a sweep's rows: add --resume to "
                             "finish it, or choose another folder")
        old = read_plan(out_dir)
        if old["digest"] != plan["digest"] or old["shard"] != plan["shard"]:
            raise SweepError(f"--resume: {out_dir} holds another sweep (its grid, scenario or "
                             "shard differ from this command's)")
        rows_format = old.get("rows_format", rows_format)
    store = RowStore(out_dir, columns, rows_format)
    write_plan(out_dir, {**plan, "rows_format": store.fmt})
    todo = [r for r in mine if r.name not in store.done()]
    batch = [BatchRun(run_scenario(base_of(r.seed), grid, r), out_dir / r.name, scenario_file)
             for r in todo]
    done_before = len(mine) - len(todo)
    bar = _Progress(len(mine), done_before,
                    sum(1 for r in store.read() if not r["survived"])) if progress else None
    flights = fly_each(batch, jobs=jobs, backend=backend, ray_address=ray_address)
    try:
        with contextlib.closing(flights):
            for n, summary in flights:
                run = todo[n]
                row = row_of(summary, batch[n].scenario, run=run.name, run_index=run.index,
                             cell=run.cell_dict, seed=run.seed)
                if store.append(row) and bar is not None:
                    bar.advance(failed=not row["survived"])
    except KeyboardInterrupt:
        if bar is not None:
            bar.stop()
            bar = None
        # the table of the runs recorded so far, marked incomplete (--resume replaces it);
        # counted from the store, not the loop: Ctrl-C can land between a row's write and
        # the count that follows it
        rows = store.read()
        recorded = len(rows)
        partial = result_of(header, grid, rows)
        partial["incomplete"] = {"runs_recorded": recorded, "runs_planned": len(mine)}
        if shard != WHOLE:
            partial["shard"] = str(shard)
        _write_result(out_dir, partial)
        raise SweepInterrupted(recorded, len(mine), out_dir) from None
    finally:
        if bar is not None:
            bar.stop()
    store.compact()
    result = result_of(header, grid, store.read())
    if shard != WHOLE:
        result["shard"] = str(shard)
    _write_result(out_dir, result)
    return result


class _Progress:
    """The progress bar of a sweep on a terminal: runs done, failures so far, ETA."""

    def __init__(self, total: int, done: int, failed: int) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.failed = failed
        self.progress = Progress(
            TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("runs"),
            TextColumn("[red]{task.fields[failed]} failed"), TimeElapsedColumn(),
            TextColumn("ETA"), TimeRemainingColumn(),
        )
        self.task = self.progress.add_task("sweep", total=total, completed=done, failed=failed)
        self.progress.start()

    def advance(self, *, failed: bool) -> None:
        self.failed += failed
        self.progress.update(self.task, advance=1, failed=self.failed)

    def stop(self) -> None:
        self.progress.stop()


def merge(folders: list[Path], out_dir: Path, *, partial: bool = False) -> dict[str, Any]:
    """Join the shard folders of one sweep (``--shard I/N`` for every I of one N) into
    ``out_dir``: the rows of every run once and the sweep.json / sweep.md that the
    unsharded sweep writes. :class:`SweepError` when the folders are not all the shards of
    one sweep or a run is missing.

    ``partial``: join what the folders hold so far (shards missing, or interrupted ones),
    the result marked incomplete; ``out_dir`` is then the whole sweep's folder with those
    rows, compacted, which ``sweep --resume`` finishes (one folder: a sweep interrupted
    with thousands of run files, packed into one Parquet file to keep or ship)."""
    if not folders:
        raise SweepError("sweep-merge needs at least one sweep folder")
    plans = []
    for f in folders:
        try:
            plans.append(read_plan(f))
        except RowStoreError as exc:
            raise SweepError(f"sweep-merge: {exc}") from None
    digests = {p["digest"] for p in plans}
    if len(digests) != 1:
        raise SweepError("sweep-merge: the folders hold different sweeps (their grids or "
                         "scenarios differ): " + ", ".join(map(str, folders)))
    shards = [parse_shard(p["shard"]) for p in plans]
    counts = {s.count for s in shards}
    if len(counts) != 1:
        raise SweepError("sweep-merge: the folders are slices of different shard counts: "
                         + ", ".join(str(s) for s in shards))
    count = counts.pop()
    have = sorted(s.index for s in shards)
    if have != list(range(1, count + 1)) and not (partial and len(set(have)) == len(have)):
        missing = sorted(set(range(1, count + 1)) - set(have))
        twice = sorted({i for i in have if have.count(i) > 1})
        raise SweepError("sweep-merge: " + "; ".join(
            ([f"shard(s) {', '.join(f'{i}/{count}' for i in missing)} missing"] if missing else [])
            + ([f"shard(s) {', '.join(f'{i}/{count}' for i in twice)} given twice"] if twice else [])))
    grid = SweepGrid.model_validate(plans[0]["grid"])
    header = plans[0]["header"]
    runs = grid_runs(grid)
    rows: dict[str, dict[str, Any]] = {}
    for f in folders:
        try:
            for r in RowStore.read_folder(f):
                rows.setdefault(r["run"], r)
        except RowStoreError as exc:
            raise SweepError(f"sweep-merge: {exc}") from None
    missing_runs = [r.name for r in runs if r.name not in rows]
    if missing_runs and not partial:
        raise SweepError(f"sweep-merge: {len(missing_runs)} of {len(runs)} runs have no row "
                         f"(e.g. {missing_runs[0]}): finish the shards with --resume first, "
                         "or join what they hold with --partial")
    merged = [rows[r.name] for r in runs if r.name in rows]
    fmt = "parquet" if all(p.get("rows_format") == "parquet" for p in plans) else "jsonl"
    store = RowStore(out_dir, _columns(grid), fmt)
    if RowStore.has_rows(out_dir):
        raise SweepError(f"sweep-merge: --out {out_dir} already holds rows")
    write_rows(out_dir, merged, store.columns, fmt)
    write_plan(out_dir, {**plans[0], "shard": str(WHOLE), "rows_format": fmt})
    result = result_of(header, grid, merged)
    if missing_runs:
        result["incomplete"] = {"runs_recorded": len(merged), "runs_planned": len(runs)}
    _write_result(out_dir, result)
    return result


def _percent(share: float) -> str:
    """A rate bound as a percentage with two significant digits (``"3.0 %"``, ``"0.30 %"``)."""
    pct = 100 * share
    return f"{pct:.2g} %" if pct < 10 else f"{pct:.0f} %"


def render_markdown(result: dict[str, Any]) -> str:
    cells = result["cells"]
    with_partition = any("partition_s" in c for c in cells)
    # the radio-range and wind-speed dimensions: a column each when the sweep varies them
    extra = [(key, head) for key, head in (("range_m", "range m"), ("wind_mps", "wind m/s"))
             if any(key in c for c in cells)]
    shard = f" (shard {result['shard']} of the grid)" if "shard" in result else ""
    incomplete = result.get("incomplete")
    lines = [
        f"# {result['scenario']} under network stress: trigger "
        f"{{{', '.join(result['trigger'])}}}, publish {result.get('publish', 'every_tick')}, "
        f"loss {result['loss_model']}",
        "",
        *([f"**Incomplete:** {incomplete['runs_recorded']} of {incomplete['runs_planned']} "
           "runs recorded (interrupted; the same command with --resume finishes it).", ""]
          if incomplete else []),
        f"Seeds {_seed_range(result['seeds'])} per cell ({len(result['seeds'])} runs){shard}; "
        f"obstacles: {result.get('obstacles', 'scenario')}; a run survives when it "
        f"settles, keeps {result['separation_m']:g} m separation, enters no obstacle and has "
        "one tracker at every tick. Failures split into safety (separation breach, obstacle "
        "incursion) and liveness (incomplete, never settled, ticks without one tracker); "
        "*ended in formation*: runs whose every edge is within the settle threshold of its "
        "length over the last settle-hold seconds (beside the verdict: a run that settled "
        "once and then lost its shape still counts as settled); "
        "*95 % bound*: the exact (Clopper-Pearson) one-sided upper bound on the cell's "
        "failure rate.",
        "",
        "| safety | loss | delay ticks | " + ("partition s | " if with_partition else "")
        + "".join(f"{head} | " for _, head in extra)
        + "survived | failures safety / liveness | 95 % bound any / safety "
        "| messages lost | solves per UAV | messages per UAV per s "
        "| steady max distance error m (mean / worst) | ended in formation "
        "| min separation m | min obstacle clearance m | ticks without one tracker |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if with_partition else "")
        + "---|" * len(extra),
    ]
    for c in cells:
        e = c["steady_max_distance_error_m"]
        part = f"{c['partition_s']:g} | " if with_partition else ""
        part += "".join(f"{c[key]:g} | " for key, _ in extra)
        lines.append(
            f"| {c.get('safety', 'scenario')} | "
            f"{c['loss']:g} | {c['delay_ticks']} | {part}{c['survived']}/{c['runs']} | "
            f"{c['safety_failures']} / {c['liveness_failures']} | "
            f"{_percent(c['failure_rate_upper_95'])} / "
            f"{_percent(c['safety_failure_rate_upper_95'])} | "
            f"{100 * c['dropped_share']:.0f} % | {c['solves_per_uav']:.0f} | "
            f"{c['messages_per_uav_per_s']:.2f} | {number(e['mean'])} / {number(e['worst'])} | "
            f"{c.get('ended_in_formation', '-')}/{c['runs']} | {number(c['min_separation_m'])} | "
            f"{number(c['min_obstacle_clearance_m'])} | {c['ticks_without_single_tracker']} |"
        )
    disturbed = sum(c.get("runs_with_missed_ticks", 0) for c in cells)
    if disturbed:
        lines += ["", f"**{disturbed} run(s) missed a lockstep deadline** (`missed_ticks` in "
                  "their rows: an overloaded machine applied stored plans): they are not the "
                  "reproducible runs of their seeds."]
    failures = [(c, f) for c in cells for f in c["failing_runs"]]
    if failures:
        lines += ["", "Runs that did not survive (seed and results folder):", ""]
        lines += [f"- {c.get('safety', 'scenario')}, loss {c['loss']:g}, delay {c['delay_ticks']}"
                  + ("" if c.get("partition_s") is None else f", partition {c['partition_s']:g} s")
                  + "".join(f", {head} {c[key]:g}" for key, head in extra)
                  + f", seed {f['seed']} (`{f['run']}`, {f['kind']}): {', '.join(f['problems'])}"
                  for c, f in failures]
    lines.append("")
    return "\n".join(lines)


def _seed_range(seeds: list[int]) -> str:
    if len(seeds) > 3 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}..{seeds[-1]}"
    return ", ".join(map(str, seeds))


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


def _check_dimension(option: str, values: list[float] | None,
                     apply: Callable[[float], Scenario]) -> None:
    """Every value of a grid dimension checked before the first run: a bad one is a
    :class:`ScenarioError` naming the option."""
    for value in values or []:
        try:
            apply(value)
        except ScenarioError as exc:
            raise ScenarioError(Path("<command line>"),
                                [f"{option} {value:g}: {p}" for p in exc.problems]) from None


def sweep_command(args: argparse.Namespace, faults: list[dict[str, Any]]) -> int:
    """``swarm-async sweep`` with its parsed options (``swarm_async.cli.options``) and its
    ``--fault`` entries."""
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
    if getattr(args, "variant_patch", None):  # one variant of --solver/--controller
        scenario = scenario.with_patch(args.variant_patch)
    for loss in args.loss:  # every grid value checked before the first run
        with_overrides(scenario, loss=loss, burst_length=args.burst_length)
    for delay in args.delay_ticks:
        with_overrides(scenario, delay_ticks=delay)
    for length in args.partition_s or []:
        with_overrides(scenario, faults=[*faults, *partition_fault(
            scenario, length, args.partition_uavs, args.partition_at_s)])
    _check_dimension("--range-m", args.range_m, lambda v: scenario.with_radio(range_m=v))
    _check_dimension("--wind-mps", args.wind_mps, lambda v: scenario.with_wind(speed_mps=v))
    if args.random_obstacles is not None:
        try:  # every seed's field checked before the first run
            for seed in seeds:
                base = scenario if scenario_of is None else scenario_of(seed)
                with_random_obstacles(with_overrides(base, seed=seed), args.random_obstacles)
        except ObstacleFieldError as exc:
            raise ScenarioError(args.scenario or Path("<sweep --random-scenario>"),
                                [f"--random-obstacles: {exc}"]) from exc
    if args.resume and args.out is None:
        print("error: --resume needs --out DIR (the folder of the sweep to finish)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    out_dir = args.out or Path("runs") / f"sweep-{scenario.run.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    jobs = max(1, args.jobs)
    started = time.monotonic()
    # SIGTERM (a scheduler's stop, kill PID) stops the sweep as Ctrl-C does: every finished
    # run recorded. (A sweep started in the background by a non-interactive shell inherits
    # an ignored SIGINT; SIGTERM still reaches it.)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = sweep(scenario, args.loss, args.delay_ticks, seeds, out_dir, args.scenario,
                       args.burst_length, safety_modes=args.safety,
                       random_obstacles=args.random_obstacles, jobs=jobs,
                       partitions_s=args.partition_s, partition_uavs=args.partition_uavs,
                       ranges_m=args.range_m, winds_mps=args.wind_mps,
                       partition_at_s=args.partition_at_s, faults=faults, publish=args.publish,
                       backend=args.backend, ray_address=args.ray_address, shard=args.shard,
                       resume=args.resume, progress=sys.stdout.isatty(),
                       scenario_of=scenario_of, transport=args.transport)
    except (SweepError, RowStoreError, BackendUnavailable) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SweepInterrupted as stop:
        print(f"interrupted: {stop.done} of {stop.total} runs recorded in {stop.out_dir}; "
              f"finish with the same command and --resume --out {stop.out_dir}", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)
    elapsed = time.monotonic() - started
    print(render_markdown(result))
    n_runs = sum(c["runs"] for c in result["cells"])
    print(f"{n_runs} runs in {elapsed:.0f} s wall ({args.backend}, {jobs} jobs"
          + (f", shard {args.shard}" if args.shard != WHOLE else "")
          + (", resumed" if args.resume else "") + ")")
    print(f"written: {out_dir / 'sweep.json'}, {out_dir / 'sweep.md'}, rows: "
          + _rows_note(out_dir))
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _rows_note(out_dir: Path) -> str:
    plan = read_plan(out_dir)
    if plan.get("rows_format") == "parquet":
        return f"{out_dir / 'rows'} (Parquet)"
    return (f"{out_dir / 'rows.jsonl'} (JSON lines: Parquet needs pyarrow, "
            "pip install 'swarm-async[parquet]')")


def merge_command(args: argparse.Namespace) -> int:
    try:
        result = merge(args.folders, args.out, partial=args.partial)
    except (SweepError, RowStoreError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(render_markdown(result))
    print(f"written: {args.out / 'sweep.json'}, {args.out / 'sweep.md'}, rows: "
          + _rows_note(args.out))
    return 0
