"""The shared FHOCP pool: one thread per CPU the process may use."""

from __future__ import annotations

import os
import threading

import pytest

from agents.solver_pool import solver_pool, solver_threads


def test_pool_is_sized_to_the_usable_cpus() -> None:
    expected = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert solver_threads() == expected
    pool = solver_pool()
    try:
        assert pool._max_workers == expected
    finally:
        pool.shutdown()


def test_pool_runs_that_many_tasks_at_once() -> None:
    """With 3 workers, 3 tasks that wait for each other all finish (they run concurrently)."""
    pool = solver_pool(3)
    barrier = threading.Barrier(3, timeout=10)
    try:
        names = list(pool.map(lambda _: (barrier.wait(), threading.current_thread().name)[1], range(3)))
    finally:
        pool.shutdown()
    assert len(set(names)) == 3 and all(n.startswith("fhocp") for n in names)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_bad_worker_count_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="workers"):
        solver_pool(bad)  # type: ignore[arg-type]
