"""Statistics over the runs of a batch (seeds of a compare arm, a sweep cell, a bench row).

Every figure of a run summary may be null (a formation that never settled has no settle
time), so each statistic is over the values that are there; :class:`Stats` says how many
were (``n``) and how many were not (``missing``). Pure: no I/O, no asyncio.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ["Stats", "stats"]


@dataclass(frozen=True)
class Stats:
    """Statistics of the non-null values of a sample, in the values' own unit.

    ``std`` is the sample standard deviation (0.0 for one value); ``mean``, ``std``,
    ``min`` and ``max`` are None when no value was there (``n`` 0)."""

    n: int
    missing: int
    mean: float | None
    std: float | None
    min: float | None
    max: float | None

    def mean_std_n(self) -> dict[str, float | int | None]:
        """``{"mean", "std", "n"}``: how compare.json and the bench tables store a figure."""
        return {"mean": self.mean, "std": self.std, "n": self.n}

    def mean_worst(self) -> dict[str, float | None]:
        """``{"mean", "worst"}`` with the largest value as the worst: how sweep.json stores
        an error or a settle time."""
        return {"mean": self.mean, "worst": self.max}

    @property
    def worst_if_all(self) -> float | None:
        """The largest value, or None if any value was missing (a missing one is worse
        than any, e.g. a formation that never settled again)."""
        return None if self.missing else self.max


def stats(values: Iterable[float | int | None]) -> Stats:
    """:class:`Stats` of ``values``, ignoring the None ones."""
    items = list(values)
    clean = [v for v in items if v is not None]
    if not clean:
        return Stats(n=0, missing=len(items), mean=None, std=None, min=None, max=None)
    return Stats(
        n=len(clean),
        missing=len(items) - len(clean),
        mean=statistics.fmean(clean),
        std=statistics.stdev(clean) if len(clean) > 1 else 0.0,
        min=min(clean),
        max=max(clean),
    )
