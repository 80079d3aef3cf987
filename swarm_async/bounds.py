"""What a count of failures proves: the exact (Clopper-Pearson) upper confidence bound on a
failure rate. Pure: no I/O, no dependency beyond the standard library.

With ``k`` failures in ``n`` independent runs, the one-sided upper bound at confidence
``c`` is the largest rate ``p`` under which seeing at most ``k`` failures still has
probability ``1 - c``: ``P(X <= k | n, p) = 1 - c``, i.e. ``p`` is the ``c`` quantile of
Beta(k + 1, n - k). Closed forms at the ends: ``k = 0`` gives ``1 - (1 - c)^(1/n)``
(about 3/n at 95 %: the "rule of three"), ``k = n`` gives 1. Elsewhere the quantile is
found by bisection on the regularized incomplete beta function (continued fraction).
"""

from __future__ import annotations

import math

__all__ = ["clopper_pearson_upper", "regularized_incomplete_beta"]

_EPS = 1e-15
_TINY = 1e-300


def _beta_continued_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of I_x(a, b) (modified Lentz), converging for x < (a+1)/(a+b+2)."""
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > _TINY else _TINY)
    h = d
    for m in range(1, 10_000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > _TINY else _TINY)
        c = 1.0 + aa / c
        c = c if abs(c) > _TINY else _TINY
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > _TINY else _TINY)
        c = 1.0 + aa / c
        c = c if abs(c) > _TINY else _TINY
        step = d * c
        h *= step
        if abs(step - 1.0) < _EPS:
            break
    return h


def regularized_incomplete_beta(a: float, b: float, x: float) -> float:
    """I_x(a, b) for a, b > 0 and x in [0, 1] (the Beta(a, b) distribution function at x)."""
    if not (a > 0.0 and b > 0.0):
        raise ValueError(f"a and b must be > 0, got a={a!r}, b={b!r}")
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"x must be in [0, 1], got {x!r}")
    if x in (0.0, 1.0):
        return x
    log_front = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
                 + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_continued_fraction(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_continued_fraction(b, a, 1.0 - x) / b


def clopper_pearson_upper(failures: int, runs: int, confidence: float = 0.95) -> float:
    """The exact one-sided upper ``confidence`` bound on the failure rate after
    ``failures`` in ``runs`` (a share in [0, 1]; 1.0 for no runs)."""
    if isinstance(failures, bool) or isinstance(runs, bool):
        raise ValueError("failures and runs must be ints")
    if runs < 0 or not 0 <= failures <= max(runs, 0):
        raise ValueError(f"need 0 <= failures <= runs, got {failures!r} of {runs!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if runs == 0 or failures == runs:
        return 1.0
    if failures == 0:
        return float(1.0 - (1.0 - confidence) ** (1.0 / runs))
    a, b = failures + 1.0, float(runs - failures)
    lo, hi = 0.0, 1.0
    for _ in range(200):  # bisection on p: I_p(a, b) rises from 0 to 1
        mid = 0.5 * (lo + hi)
        if regularized_incomplete_beta(a, b, mid) < confidence:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-14:
            break
    return hi
