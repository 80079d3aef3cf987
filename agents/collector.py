"""The cyclic garbage collector while runs fly in this process.

A tick's messages, arrays and models are allocated and freed by the thousand, so Python's
default young-generation threshold (700 allocations) collects tens of times a second, and
each older-generation pass rescans every agent's long-lived objects (at N = 1,000 a 2 s
block flew 10-15 % slower for it). While at least one run flies, the young generation is
collected every :data:`RUN_GC_THRESHOLD` allocations; what the process held before its first
run (imported modules, compiled kernels: never garbage) is frozen once, so no pass scans it
again; after the last run the thresholds come back and the runs' own garbage (their loops,
agents and worlds refer to each other) is collected. This changes no result: only when
unreachable cycles are freed (no run reads object identities).
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator

__all__ = ["RUN_GC_THRESHOLD", "run_collector"]

#: objects allocated (net) between two young-generation collections while runs fly (at
#: N = 1,000 a tick keeps some 10^5 objects alive a while: a pass every 10^4 allocations
#: found most of them alive and moved them on, so the middle generation's passes rescanned
#: them; 10 s blocks, back to back: N = 1,000 flew 0.47-0.49x real time at 10^4 and
#: 0.51-0.53x at 10^5 or 2 x 10^5, with N = 100 and 300 unchanged within the noise)
RUN_GC_THRESHOLD = 100_000

_frozen = False  # run_collector froze this process's objects
_depth = 0  # runs flying now (several may share one loop: their thresholds are set once)
_saved: tuple[int, int, int] = gc.get_threshold()


@contextlib.contextmanager
def run_collector() -> Iterator[None]:
    """The collector for one run (see the module docstring); runs may nest or overlap."""
    global _frozen, _depth, _saved
    if not _frozen:
        gc.freeze()
        _frozen = True
    if _depth == 0:
        _saved = gc.get_threshold()
        gc.set_threshold(RUN_GC_THRESHOLD, *_saved[1:])
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0:
            gc.set_threshold(*_saved)
            gc.collect()
