"""The collector while runs fly (agents/collector.py): the runs' threshold while any flies,
the process's own again after the last, whatever order overlapping runs end in."""

from __future__ import annotations

import asyncio
import contextlib
import gc
from pathlib import Path

from agents.collector import RUN_GC_THRESHOLD, run_collector
from agents.runner import run_single_process
from tests.agents.conftest import example1


def test_overlapping_runs_keep_the_runs_threshold_until_the_last_one_ends() -> None:
    before = gc.get_threshold()
    first, second = contextlib.ExitStack(), contextlib.ExitStack()
    first.enter_context(run_collector())
    assert gc.get_threshold() == (RUN_GC_THRESHOLD, *before[1:])
    second.enter_context(run_collector())
    first.close()  # the first run ends while the second still flies
    assert gc.get_threshold() == (RUN_GC_THRESHOLD, *before[1:])
    second.close()
    assert gc.get_threshold() == before


def test_a_run_flies_under_the_runs_threshold_and_gives_the_process_its_own_back(
        tmp_path: Path) -> None:
    before = gc.get_threshold()
    seen: list[tuple[int, int, int]] = []

    async def fly() -> None:
        run = asyncio.create_task(run_single_process(example1(duration_s=2.0), tmp_path / "r"))
        await asyncio.sleep(0)  # the run has started
        seen.append(gc.get_threshold())
        outcome = await run
        assert outcome.summary.complete

    asyncio.run(fly())
    assert seen == [(RUN_GC_THRESHOLD, *before[1:])]
    assert gc.get_threshold() == before
