"""The Python API: ``load`` a scenario, override it with typed calls, ``simulate`` it,
``sweep`` it (docs/api.md).

    import swarm_async as s
    run = s.simulate(s.load("scenarios/paper_example1.toml").with_network(loss=0.3))
    print(run.summary.formation.settle_time_s, run.trajectory[:5])

A front layer like the command line: it may import ``agents/`` and ``transport/``
(``swarm_async/__init__.py`` imports this module only when one of its names is used, so
``import swarm_async.<scheme module>`` never pulls in the agents).

Every simulation flies in a worker thread with an event loop of its own, so the same call
works from plain Python, from inside ``asyncio.run(...)`` or a notebook's running loop, and
from any thread; a KeyboardInterrupt (Ctrl-C, a notebook's interrupt) while it flies ends the
run at the tick it serves and returns what was flown (``run.interrupted``). In a coroutine
that must not block its loop, ``await simulate_async(...)`` flies in that loop instead.
"""

from __future__ import annotations

import asyncio
import csv
import importlib
import json
import tempfile
import threading
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from swarm_async import telemetry
from swarm_async.scenario import Scenario, load_scenario
from swarm_async.summary import RunSummary

if TYPE_CHECKING:
    from swarm_async.export.mcap_export import ExportResult
    from swarm_async.report import ReportResult

__all__ = ["Run", "SweepResult", "load", "simulate", "simulate_async", "sweep",
           "sweep_side_by_side"]

TransportName = Literal["memory", "zenoh"]
ClockName = Literal["lockstep", "realtime"]
T = TypeVar("T")


def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file (TOML, docs/scenario.md); raises
    :class:`~swarm_async.scenario.ScenarioError` naming every bad field."""
    return load_scenario(path)


# --------------------------------------------------------------------------- the run


def _pandas() -> Any | None:
    """The pandas module when it is installed, else None."""
    try:
        return importlib.import_module("pandas")  # optional: no stubs needed
    except ImportError:
        return None


def _trajectory_array(path: Path) -> NDArray[Any]:
    """``trajectory.csv`` as a numpy structured array, one record per UAV per tick: ``tick``
    and ``uav`` int, text columns str, every other column float (NaN where empty: a flag is
    1.0/0.0). A row cut short by an interrupted run is left out."""
    kinds = {c.name: c.kind for c in telemetry.columns()}
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, [])
        rows = [r for r in reader if len(r) == len(header)]
    integer = {"tick", "uav"}
    columns: list[tuple[str, Any]] = []
    for index, name in enumerate(header):
        if name in integer:
            columns.append((name, np.array([int(r[index]) for r in rows], dtype=np.int64)))
        elif kinds.get(name) == "text":
            columns.append((name, np.array([r[index] for r in rows], dtype=np.str_)))
        else:
            columns.append((name, np.array([telemetry.parse_cell(r[index]) for r in rows],
                                           dtype=np.float64)))
    dtype = [(name, values.dtype if values.dtype.kind != "U" else f"U{max(1, values.itemsize // 4)}")
             for name, values in columns]
    out = np.empty(len(rows), dtype=dtype)
    for name, values in columns:
        out[name] = values
    return out


def _events_array(path: Path) -> NDArray[Any]:
    """``events.jsonl`` as a numpy structured array: ``tick`` (-1 if none), ``t`` s (NaN if
    none), ``type``, ``uav`` (-1 if none) and ``data``, the event's other keys as JSON."""
    records: list[tuple[int, float, str, int, str]] = []
    if path.exists():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                event = json.loads(line)
            except ValueError:
                continue  # the last line of an interrupted run
            if not isinstance(event, dict):
                continue
            rest = {k: v for k, v in event.items() if k not in ("tick", "t", "type", "uav")}
            tick, t, uav = event.get("tick"), event.get("t"), event.get("uav")
            records.append((
                tick if isinstance(tick, int) and not isinstance(tick, bool) else -1,
                float(t) if isinstance(t, (int, float)) and not isinstance(t, bool) else np.nan,
                str(event.get("type", "")),
                uav if isinstance(uav, int) and not isinstance(uav, bool) else -1,
                json.dumps(rest, separators=(",", ":")),
            ))
    width = max([len(r[4]) for r in records] + [1])
    kind_width = max([len(r[2]) for r in records] + [1])
    dtype = [("tick", np.int64), ("t", np.float64), ("type", f"U{kind_width}"),
             ("uav", np.int64), ("data", f"U{width}")]
    return np.array(records, dtype=dtype)


@dataclass(frozen=True)
class Run:
    """One flown run: its typed summary, its results folder and the scenario it flew.

    ``trajectory`` and ``events`` are pandas DataFrames when pandas is installed, else numpy
    structured arrays (``trajectory_array``/``events_array`` are always arrays).
    """

    summary: RunSummary
    out_dir: Path
    scenario: Scenario
    interrupted: bool = False

    @cached_property
    def trajectory_array(self) -> NDArray[Any]:
        """``trajectory.csv``: one record per UAV per tick (columns: docs/results-format.md)."""
        return _trajectory_array(self.out_dir / "trajectory.csv")

    @cached_property
    def events_array(self) -> NDArray[Any]:
        """``events.jsonl``: tick, t, type, uav and the rest of each event as JSON ``data``."""
        return _events_array(self.out_dir / "events.jsonl")

    @property
    def trajectory(self) -> Any:
        """The trajectory as a DataFrame (pandas installed) or a structured array."""
        pandas = _pandas()
        return self.trajectory_array if pandas is None else pandas.DataFrame(self.trajectory_array)

    @property
    def events(self) -> Any:
        """The events as a DataFrame (pandas installed) or a structured array."""
        pandas = _pandas()
        return self.events_array if pandas is None else pandas.DataFrame(self.events_array)

    def positions(self) -> tuple[NDArray[np.float64], dict[int, NDArray[np.float64]]]:
        """Times (s, one per tick) and each UAV's positions (ticks, 2) in m (NaN where the
        UAV has no row)."""
        traj = self.trajectory_array
        ticks = np.unique(traj["tick"])
        t = np.full(ticks.shape, np.nan)
        index = np.searchsorted(ticks, traj["tick"])
        t[index] = traj["t"]
        out: dict[int, NDArray[np.float64]] = {}
        for uav in np.unique(traj["uav"]):
            rows = traj["uav"] == uav
            xy = np.full((ticks.shape[0], 2), np.nan)
            xy[index[rows], 0] = traj["px"][rows]
            xy[index[rows], 1] = traj["py"][rows]
            out[int(uav)] = xy
        return t, out

    def separation(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Times (s) and, per tick, the smallest distance between any two UAVs (m; NaN with
        fewer than two)."""
        t, xy = self.positions()
        ids = sorted(xy)
        gaps = [np.hypot(*(xy[b] - xy[a]).T) for n, a in enumerate(ids) for b in ids[n + 1:]]
        if not gaps:
            return t, np.full(t.shape, np.nan)
        return t, np.min(np.stack(gaps), axis=0)

    def report(self) -> ReportResult:
        """Figures and ``report.md`` into ``out_dir/report/`` (as ``swarm-async report``)."""
        from swarm_async.report import write_report

        return write_report(self.out_dir)

    def to_mcap(self, path: str | Path | None = None) -> ExportResult:
        """The run as one MCAP file for Foxglove (default ``out_dir/run.mcap``; needs the
        ``viz`` extra)."""
        from swarm_async.export.mcap_export import export_mcap

        return export_mcap(self.out_dir, Path(path) if path is not None else None)


# --------------------------------------------------------------------------- flying


def _flight_scenario(scenario: Scenario, transport: TransportName | None,
                     clock: ClockName | None) -> Scenario:
    patch: dict[str, Any] = {}
    if transport is not None:
        patch["transport"] = {"kind": transport}
    if clock is not None:
        patch["clock"] = {"mode": clock}
    return scenario.with_patch(patch) if patch else scenario


def _out_dir(scenario: Scenario, out: str | Path | None) -> Path:
    if out is not None:
        return Path(out)
    return Path(tempfile.mkdtemp(prefix=f"swarm-async-{scenario.run.name}-"))


async def simulate_async(
    scenario: Scenario,
    transport: TransportName | None = "memory",
    clock: ClockName | None = None,
    out: str | Path | None = None,
    *,
    stop: asyncio.Event | None = None,
    scenario_file: Path | None = None,
) -> Run:
    """:func:`simulate` in the running loop (the world and every agent as tasks of it);
    setting ``stop`` ends the run at the tick it serves (the summary says incomplete)."""
    from agents.runner import run_single_process
    from swarm_async.controllers import check_controller

    flown = _flight_scenario(scenario, transport, clock)
    check_controller(flown, scenario_file or "<scenario>")
    out_dir = _out_dir(flown, out)
    outcome = await run_single_process(flown, out_dir, scenario_file, stop=stop)
    return Run(outcome.summary, outcome.out_dir, flown, outcome.interrupted)


def _in_own_loop(make: Callable[[asyncio.Event], Awaitable[T]]) -> tuple[T, bool]:
    """Run ``make(stop)`` to completion in a worker thread with a loop of its own; a
    KeyboardInterrupt here sets ``stop`` there (and waits for the coroutine to wrap up).
    Returns its result and whether it was interrupted; its exception is raised here."""
    ready, done = threading.Event(), threading.Event()
    shared: dict[str, Any] = {}

    async def main() -> T:
        shared["loop"] = asyncio.get_running_loop()
        shared["stop"] = stop = asyncio.Event()
        ready.set()
        return await make(stop)

    def worker() -> None:
        try:
            shared["result"] = asyncio.run(main())
        except BaseException as exc:  # handed to the caller's thread
            shared["error"] = exc
        finally:
            ready.set()
            done.set()

    thread = threading.Thread(target=worker, name="swarm-async-flight", daemon=True)
    thread.start()
    interrupted = False
    # an Event, not Thread.join: a join interrupted by KeyboardInterrupt can leave the
    # thread reported dead while it still runs
    while not done.is_set():
        try:
            done.wait(0.1)
        except KeyboardInterrupt:
            interrupted = True
            ready.wait()
            loop = shared.get("loop")
            if loop is not None and not loop.is_closed():
                try:
                    loop.call_soon_threadsafe(shared["stop"].set)
                except RuntimeError:
                    pass  # the loop closed meanwhile: the run has ended anyway
    thread.join()
    if "error" in shared:
        raise shared["error"]
    return shared["result"], interrupted


def _in_thread(work: Callable[[], T]) -> T:
    """``work()`` in a worker thread (no event loop running there); its result or error."""
    shared: dict[str, Any] = {}

    def worker() -> None:
        try:
            shared["result"] = work()
        except BaseException as exc:  # handed to the caller's thread
            shared["error"] = exc

    thread = threading.Thread(target=worker, name="swarm-async-sweep", daemon=True)
    thread.start()
    thread.join()
    if "error" in shared:
        raise shared["error"]
    result: T = shared["result"]
    return result


def simulate(
    scenario: Scenario,
    transport: TransportName | None = "memory",
    clock: ClockName | None = None,
    out: str | Path | None = None,
    *,
    scenario_file: Path | None = None,
) -> Run:
    """Fly ``scenario`` with the world and every UAV agent in this process and return the
    :class:`Run`.

    ``transport``: ``memory`` (the in-process bus, the default) or ``zenoh`` (a Zenoh peer
    session per participant on 127.0.0.1); None keeps the scenario's ``transport.kind``.
    ``clock``: ``lockstep`` or ``realtime`` (None: the scenario's). ``out``: the results
    folder (default: a new temporary folder, ``run.out_dir``). Blocks until the run ends;
    safe inside a running event loop and in any thread (see the module docstring).
    """

    async def fly(stop: asyncio.Event) -> Run:
        return await simulate_async(scenario, transport, clock, out, stop=stop,
                                    scenario_file=scenario_file)

    run, _ = _in_own_loop(fly)
    return run


# --------------------------------------------------------------------------- sweeps


@dataclass(frozen=True)
class SweepResult:
    """A sweep's grid: one cell per (safety mode, loss, delay[, partition]) with its
    survival count and figures (the rows of ``sweep.json``), and the folder written."""

    out_dir: Path
    cells: list[dict[str, Any]]
    raw: dict[str, Any] = field(repr=False)

    def cell(self, loss: float, delay_ticks: int) -> dict[str, Any]:
        """The first cell of ``loss`` and ``delay_ticks`` (KeyError if none)."""
        for c in self.cells:
            if c["loss"] == loss and c["delay_ticks"] == delay_ticks:
                return c
        raise KeyError((loss, delay_ticks))


def sweep(
    scenario: Scenario,
    loss: Sequence[float] = (0.0, 0.1, 0.3),
    delay_ticks: Sequence[int] = (0, 2),
    seeds: Sequence[int] | int = 3,
    out: str | Path | None = None,
    *,
    burst_length: float | None = None,
    safety: Sequence[str] | None = None,
    jobs: int = 1,
    **options: Any,
) -> SweepResult:
    """Fly ``scenario`` over the grid ``loss`` x ``delay_ticks`` (every link), ``seeds``
    runs per cell (a count from seed 1, or the seeds themselves), in-memory and lockstep as
    ``swarm-async sweep`` does, and judge each run (survival: docs/results.md). ``safety``:
    modes side by side (e.g. ``["hard", "soft"]``); ``jobs``: worker processes; further
    ``options`` go to :func:`agents.sweep.sweep` (e.g. ``partitions_s``, ``faults``).
    Writes ``sweep.json``/``sweep.md`` to ``out`` (default: a new temporary folder)."""
    from agents import sweep as engine
    from swarm_async.controllers import check_controller

    check_controller(scenario)
    seed_list = list(range(1, seeds + 1)) if isinstance(seeds, int) else list(seeds)
    out_dir = Path(out) if out is not None else Path(
        tempfile.mkdtemp(prefix=f"swarm-async-sweep-{scenario.run.name}-"))
    for rate in loss:  # every grid value checked before the first run
        scenario.with_network(loss=rate, burst_length=burst_length)
    for delay in delay_ticks:
        scenario.with_network(delay_ticks=delay)

    def grid() -> dict[str, Any]:
        return engine.sweep(scenario, list(loss), list(delay_ticks), seed_list, out_dir,
                            None, burst_length, safety_modes=list(safety) if safety else None,
                            jobs=jobs, **options)

    try:
        asyncio.get_running_loop()
    except RuntimeError:
        result = grid()
    else:  # the engine runs a loop of its own: not in this thread, whose loop is running
        result = _in_thread(grid)
    return SweepResult(out_dir, list(result["cells"]), result)


def sweep_side_by_side(
    scenario: Scenario,
    *,
    solvers: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    out: str | Path | None = None,
    **grid: Any,
) -> dict[str, SweepResult]:
    """The same :func:`sweep` (``grid``: its arguments) for each solver (``[mpc] solver``)
    and/or controller (``[controller] kind``) on the same seeds, each in ``out/<label>``
    (labels: ``sqp``, ``consensus_pd``, ``consensus_pd-sqp``...); also writes
    ``out/side_by_side.md``/``.json``. Returns the results by label."""
    from agents.variants import side_by_side, variants, write_sweeps_markdown

    out_dir = Path(out) if out is not None else Path(
        tempfile.mkdtemp(prefix=f"swarm-async-sweep-{scenario.run.name}-"))
    flights = variants(scenario, solvers, controllers)
    for _, variant in flights:  # every variant checked before the first run
        check_controller_of(variant)
    results: dict[str, SweepResult] = {}

    def fly(variant: Scenario, where: Path) -> dict[str, Any]:
        result = sweep(variant, out=where, **grid)
        results[str(where.name)] = result
        return result.raw

    combined = side_by_side(scenario, out_dir, flights, fly)
    write_sweeps_markdown(combined, out_dir)
    return results


def check_controller_of(scenario: Scenario) -> None:
    """:func:`swarm_async.controllers.check_controller` (ScenarioError naming the field)."""
    from swarm_async.controllers import check_controller

    check_controller(scenario)
