"""The exact (Clopper-Pearson) upper bound on a failure rate: closed forms, the binomial
identity that defines it, and bad input."""

from __future__ import annotations

import math

import pytest

from swarm_async.bounds import clopper_pearson_upper, regularized_incomplete_beta


def binomial_cdf(k: int, n: int, p: float) -> float:
    """P(X <= k) for X ~ Binomial(n, p), summed term by term (independent of the beta)."""
    return sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k + 1))


@pytest.mark.parametrize("n", [1, 10, 84, 100, 1000])
def test_no_failures_gives_the_closed_form_about_three_over_n(n: int) -> None:
    upper = clopper_pearson_upper(0, n)
    assert upper == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-12)
    if n >= 100:
        assert 2.9 / n < upper < 3.0 / n  # the rule of three


def test_all_failed_and_no_runs_bound_nothing_and_one_short_of_all_has_its_closed_form() -> None:
    assert clopper_pearson_upper(7, 7) == 1.0
    assert clopper_pearson_upper(0, 0) == 1.0
    assert clopper_pearson_upper(99, 100) == pytest.approx(0.95 ** (1 / 100), abs=1e-12)


@pytest.mark.parametrize(("k", "n"), [(1, 100), (3, 84), (50, 100), (5, 10_000), (12, 40)])
def test_the_bound_is_the_rate_at_which_k_or_fewer_failures_have_five_percent(k: int, n: int) -> None:
    upper = clopper_pearson_upper(k, n)
    assert k / n < upper < 1
    assert binomial_cdf(k, n, upper) == pytest.approx(0.05, abs=1e-9)
    assert clopper_pearson_upper(k, n, 0.99) > upper  # more confidence, a wider bound
    assert clopper_pearson_upper(k + 1, n) > upper


def test_incomplete_beta_matches_its_binomial_identity_and_ends() -> None:
    # I_p(k+1, n-k) = P(X >= k+1) = 1 - P(X <= k)
    for k, n, p in [(0, 5, 0.3), (2, 9, 0.5), (4, 30, 0.05), (20, 25, 0.9)]:
        assert regularized_incomplete_beta(k + 1, n - k, p) == pytest.approx(
            1 - binomial_cdf(k, n, p), abs=1e-12)
    assert regularized_incomplete_beta(2.0, 3.0, 0.0) == 0.0
    assert regularized_incomplete_beta(2.0, 3.0, 1.0) == 1.0


@pytest.mark.parametrize(("k", "n", "c"), [(-1, 5, 0.95), (6, 5, 0.95), (1, 5, 1.0),
                                           (1, 5, 0.0), (True, 5, 0.95)])
def test_impossible_counts_or_confidence_are_refused(k: object, n: int, c: float) -> None:
    with pytest.raises(ValueError):
        clopper_pearson_upper(k, n, c)  # type: ignore[arg-type]
