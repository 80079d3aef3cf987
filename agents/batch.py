"""A batch of single-process runs (``compare``'s arms and seeds, ``sweep``'s grid, the
bench tables): flown inline, one after the other, or in ``jobs`` worker processes.

Every run is seeded on its own (and lockstep runs do not depend on timing), so a batch
gives the same summaries, in the order of its runs, whatever ``jobs`` is.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import multiprocessing
from collections.abc import Sequence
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


def fly(run: BatchRun) -> RunSummary:
    """Fly one run in a loop of its own (what a worker process does); its summary (each run
    under :func:`agents.collector.run_collector`, as every run_single_process)."""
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
