"""A batch of single-process runs (``compare``'s arms and seeds, ``sweep``'s grid, the
bench tables): flown inline, one after the other, or in ``jobs`` worker processes.

Every run is seeded on its own (and lockstep runs do not depend on timing), so a batch
gives the same summaries, in the order of its runs, whatever ``jobs`` is.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import gc
import multiprocessing
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from agents.runner import run_single_process
from swarm_async.scenario import Scenario
from swarm_async.summary import RunSummary

__all__ = ["BatchRun", "fly", "fly_batch", "fly_batch_sync"]


@dataclass(frozen=True)
class BatchRun:
    """One run of a batch: what to fly and where to write its results folder."""

    scenario: Scenario
    run_dir: Path
    scenario_file: Path | None = None


#: objects allocated (net) between two young-generation collections during a run (Python's
#: default is 700: a tick's messages, arrays and models trip it tens of times a second)
RUN_GC_THRESHOLD = 10_000


@contextlib.contextmanager
def run_collector() -> Iterator[None]:
    """The cyclic garbage collector for one run of a batch: the young generation collected
    every :data:`RUN_GC_THRESHOLD` allocations during the run, and after it the run's own
    garbage (its loop, agents and world refer to each other) collected. What the process held
    before its first run (imported modules, compiled kernels: never garbage) is frozen once,
    so neither scans it again. Changes no result: only when unreachable cycles are freed (no
    run reads object identities)."""
    global _frozen
    if not _frozen:
        gc.freeze()
        _frozen = True
    threshold = gc.get_threshold()
    gc.set_threshold(RUN_GC_THRESHOLD, *threshold[1:])
    try:
        yield
    finally:
        gc.set_threshold(*threshold)
        gc.collect()


_frozen = False  # run_collector froze this process's objects


def fly(run: BatchRun) -> RunSummary:
    """Fly one run in a loop of its own (what a worker process does); its summary."""
    with run_collector():
        return asyncio.run(run_single_process(run.scenario, run.run_dir,
                                              run.scenario_file)).summary


async def fly_batch(runs: Sequence[BatchRun], jobs: int = 1) -> list[RunSummary]:
    """Fly ``runs``; their summaries in the same order. ``jobs`` 1: one after the other in
    this loop; more: in that many worker processes (spawned: no fork of a process that
    holds Zenoh sessions or threads)."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an int >= 1, got {jobs!r}")
    from swarm_async.kernel import warm_up

    # compile (or load) the solver kernel before the first run: its lockstep deadline is
    # wall time, and a first tick that pays for the compile misses it (no tracker at tick 0)
    warm_up()
    if jobs == 1 or len(runs) <= 1:
        summaries = []
        for r in runs:
            with run_collector():
                summaries.append(
                    (await run_single_process(r.scenario, r.run_dir, r.scenario_file)).summary)
        return summaries
    loop = asyncio.get_running_loop()
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(min(jobs, len(runs)), mp_context=context) as pool:
        return list(await asyncio.gather(*(loop.run_in_executor(pool, fly, r) for r in runs)))


def fly_batch_sync(runs: Sequence[BatchRun], jobs: int = 1) -> list[RunSummary]:
    """:func:`fly_batch` from synchronous code (a loop of its own)."""
    return asyncio.run(fly_batch(runs, jobs))
