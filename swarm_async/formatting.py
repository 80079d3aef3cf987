"""How the project writes numbers: the results folder's CSV cells, and the figures of the
console lines and markdown tables (a number with its unit, a placeholder for null, mean ±
standard deviation of a statistic). Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["MISSING", "format_number", "mean_std", "number", "report_value", "with_unit"]

#: what a table shows for a figure that is not there (null, no value over the seeds)
MISSING = "–"


def format_number(value: float) -> str:
    """A float as written in the results folder: up to 6 decimals, trailing zeros cut;
    6 significant digits for magnitudes under 1e-3."""
    return f"{value:.6g}" if abs(value) < 1e-3 else f"{value:.6f}".rstrip("0").rstrip(".")


def number(value: float | None, digits: int = 1, *, none: str = MISSING) -> str:
    """``value`` to ``digits`` decimals, or ``none`` for null."""
    return none if value is None else f"{value:.{digits}f}"


def with_unit(value: float | None, unit: str, digits: int = 1, *, none: str = "never") -> str:
    """``value`` to ``digits`` decimals followed by ``unit`` (e.g. ``"12.3 s"``), or
    ``none`` for null (by default ``"never"``: a settle time that never came)."""
    return none if value is None else f"{value:.{digits}f} {unit}"


def mean_std(stat: Mapping[str, float | int | None], digits: int = 1, *,
             none: str = MISSING, bare_single: bool = False) -> str:
    """``"mean ± std"`` of a statistic stored as ``{"mean", "std"[, "n"]}`` (see
    :meth:`swarm_async.aggregate.Stats.mean_std_n`), or ``none`` when it has no mean.
    ``bare_single``: only the mean when ``n`` is at most 1 (no spread to show)."""
    mean = stat["mean"]
    if mean is None:
        return none
    if bare_single and not (stat.get("n") or 0) > 1:
        return f"{mean:.{digits}f}"
    std = stat["std"]
    return f"{mean:.{digits}f} ± {std if std is not None else 0.0:.{digits}f}"


def report_value(value: Any, unit: str = "") -> str:
    """A figure of the run report: at most two decimals, trailing zeros cut; ``yes``/``no``
    for a flag; :data:`MISSING` for null or NaN; then ``unit`` if given."""
    if value is None:
        return MISSING
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        text = str(int(value))
    elif isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            return MISSING
        text = f"{float(value):.2f}".rstrip("0").rstrip(".")
        if text in ("-0", ""):
            text = "0"
    else:
        text = str(value)
    return f"{text} {unit}".rstrip() if unit else text
