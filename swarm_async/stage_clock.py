"""Per-stage CPU and wall accumulators of the tick path, for ``bench/bench_tick.py``.

Off by default: :func:`stage` then returns one shared do-nothing context (a function call and
a flag test, well under a microsecond), so the instrumented code costs nothing measurable in
an ordinary run. :func:`enable` switches every thread's accounting on.

Times are **exclusive**: a stage entered inside another (a message received while another
agent publishes on the in-memory bus, the solve inside the decision) is charged to itself
only, and its parent's own time excludes it, so the stages of one thread add up to at most
that thread's CPU. CPU is ``time.thread_time`` (the calling thread's CPU, s), wall is
``time.perf_counter`` (s). Each thread keeps its own totals (no lock on the hot path);
:func:`totals` merges them. :func:`count` adds to a named counter (messages, bytes).
"""

from __future__ import annotations

import threading
import time
from types import TracebackType

__all__ = ["enable", "disable", "enabled", "reset", "stage", "count", "totals", "counts",
           "entries", "StageTotals"]

_enabled = False
_local = threading.local()
_registry: list[_ThreadBook] = []
_registry_lock = threading.Lock()


class StageTotals:
    """One stage's totals: exclusive CPU s, exclusive wall s, entries."""

    __slots__ = ("cpu_s", "wall_s", "calls")

    def __init__(self) -> None:
        self.cpu_s = 0.0
        self.wall_s = 0.0
        self.calls = 0


class _ThreadBook:
    """One thread's stage totals, counters and the stack of stages it is inside."""

    __slots__ = ("thread", "stages", "counters", "stack")

    def __init__(self) -> None:
        self.thread = threading.current_thread().name
        self.stages: dict[str, StageTotals] = {}
        self.counters: dict[str, int] = {}
        # [name, cpu at entry, wall at entry, children's cpu, children's wall]
        self.stack: list[list[object]] = []


def _book() -> _ThreadBook:
    book: _ThreadBook | None = getattr(_local, "book", None)
    if book is None:
        book = _local.book = _ThreadBook()
        with _registry_lock:
            _registry.append(book)
    return book


class _Stage:
    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def __enter__(self) -> None:
        _book().stack.append([self.name, time.thread_time(), time.perf_counter(), 0.0, 0.0])

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        cpu_now, wall_now = time.thread_time(), time.perf_counter()
        book = _book()
        name, cpu0, wall0, child_cpu, child_wall = book.stack.pop()
        cpu = cpu_now - cpu0  # type: ignore[operator]
        wall = wall_now - wall0  # type: ignore[operator]
        entry = book.stages.get(name)  # type: ignore[call-overload]
        if entry is None:
            entry = book.stages[name] = StageTotals()  # type: ignore[index]
        entry.cpu_s += cpu - child_cpu  # type: ignore[operator]
        entry.wall_s += wall - child_wall  # type: ignore[operator]
        entry.calls += 1
        if book.stack:
            parent = book.stack[-1]
            parent[3] += cpu  # type: ignore[operator]
            parent[4] += wall  # type: ignore[operator]


class _Off:
    __slots__ = ()

    def __enter__(self) -> None:
        return None

    def __exit__(self, *_: object) -> None:
        return None


_OFF = _Off()


def stage(name: str) -> _Stage | _Off:
    """``with stage("problem_build"): ...`` charges the block's exclusive time to ``name``
    (nothing at all while the clock is off). Inside a stage of the same name (a delivery
    made within ``receive_decode``'s release of held messages) it is no new entry: the time
    is that stage's already, and the clock's own cost is not paid once per message."""
    if not _enabled:
        return _OFF
    stack = _book().stack
    if stack and stack[-1][0] == name:
        return _OFF
    return _Stage(name)


def count(name: str, amount: int = 1) -> None:
    """Add ``amount`` to counter ``name`` (nothing while the clock is off)."""
    if _enabled:
        counters = _book().counters
        counters[name] = counters.get(name, 0) + amount


def enabled() -> bool:
    return _enabled


def reset() -> None:
    """Forget every total (threads keep their books, emptied)."""
    with _registry_lock:
        for book in _registry:
            book.stages.clear()
            book.counters.clear()


def enable() -> None:
    """Start accounting (totals reset)."""
    global _enabled
    reset()
    _enabled = True


def disable() -> None:
    global _enabled
    _enabled = False


def totals(thread: str | None = None) -> dict[str, StageTotals]:
    """Every stage's totals, summed over the threads (only those of the thread named
    ``thread``, e.g. ``"MainThread"``, when given)."""
    out: dict[str, StageTotals] = {}
    with _registry_lock:
        for book in _registry:
            if thread is not None and book.thread != thread:
                continue
            for name, entry in list(book.stages.items()):
                merged = out.setdefault(name, StageTotals())
                merged.cpu_s += entry.cpu_s
                merged.wall_s += entry.wall_s
                merged.calls += entry.calls
    return dict(sorted(out.items()))


def counts() -> dict[str, int]:
    """Every counter, summed over the threads."""
    out: dict[str, int] = {}
    with _registry_lock:
        for book in _registry:
            for name, value in list(book.counters.items()):
                out[name] = out.get(name, 0) + value
    return dict(sorted(out.items()))


def entries() -> int:
    """Stage entries counted so far (to charge the clock's own cost)."""
    return sum(t.calls for t in totals().values())
