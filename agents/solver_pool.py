"""The thread pool that solves the FHOCPs of every agent of one process, off the loop thread.

One pool per run, shared by all the agents of the process, sized to the CPUs this process may
use (``os.sched_getaffinity`` where the OS has it, else ``os.cpu_count()``): with a solver that
releases the GIL (the compiled kernel) the solves of different agents then run in parallel,
one per core; more threads than cores would only add switching, and more threads than
agents would stay idle: :func:`solver_pool_for` is the one sizing rule of every deployment.
"""

from __future__ import annotations

import concurrent.futures
import os

__all__ = ["solver_threads", "solver_pool", "solver_pool_for"]


def solver_threads() -> int:
    """Number of CPUs this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def solver_pool(workers: int | None = None) -> concurrent.futures.ThreadPoolExecutor:
    """A new pool of ``workers`` threads (default :func:`solver_threads`) named ``fhocp-*``;
    the caller shuts it down when its run ends."""
    n = solver_threads() if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    return concurrent.futures.ThreadPoolExecutor(max_workers=n, thread_name_prefix="fhocp")


def solver_pool_for(agents: int) -> concurrent.futures.ThreadPoolExecutor:
    """The pool of a process that runs ``agents`` UAV agents: ``min(agents,``
    :func:`solver_threads` ``)`` threads (at least 1)."""
    return solver_pool(max(1, min(agents, solver_threads())))
