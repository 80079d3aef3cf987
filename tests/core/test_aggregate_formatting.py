"""The batch statistics (swarm_async.aggregate) and the number formats
(swarm_async.formatting): pure functions, checked against hand-computed values."""

from __future__ import annotations

import math
import statistics

import pytest

from swarm_async.aggregate import stats
from swarm_async.formatting import MISSING, format_number, mean_std, number, with_unit
from swarm_async.telemetry import format_cell


def test_stats_ignore_missing_values_and_count_them() -> None:
    s = stats([3.0, None, 1.0, 2.0, None])
    assert (s.n, s.missing) == (3, 2)
    assert s.mean == 2.0
    assert s.std == pytest.approx(1.0)  # sample standard deviation of 1, 2, 3
    assert (s.min, s.max) == (1.0, 3.0)
    assert s.worst_if_all is None  # a missing value is worse than any
    assert s.mean_std_n() == {"mean": 2.0, "std": s.std, "n": 3}
    assert s.mean_worst() == {"mean": 2.0, "worst": 3.0}


def test_stats_of_one_value_have_no_spread_and_of_none_have_no_figures() -> None:
    one = stats([7])
    assert (one.n, one.mean, one.std, one.min, one.max, one.worst_if_all) == (1, 7.0, 0.0, 7, 7, 7)
    empty = stats([None, None])
    assert (empty.n, empty.missing) == (0, 2)
    assert empty.mean_std_n() == {"mean": None, "std": None, "n": 0}
    assert empty.mean_worst() == {"mean": None, "worst": None}
    assert stats([]).n == 0


def test_stats_match_the_statistics_module_bit_for_bit() -> None:
    """compare.json keeps its numbers: the same fmean and stdev as before."""
    values = [0.1 * k + 1e-9 * k * k for k in range(1, 12)]
    s = stats(values)
    assert s.mean == statistics.fmean(values)
    assert s.std == statistics.stdev(values)


def test_numbers_with_unit_or_placeholder() -> None:
    assert with_unit(12.345, "s") == "12.3 s"
    assert with_unit(None, "m") == "never"
    assert with_unit(2.0, "m", 2, none="-") == "2.00 m"
    assert number(None) == MISSING == "–"
    assert number(3.14159, 2) == "3.14"
    assert number(None, none="never") == "never"


def test_mean_std_of_a_stored_statistic() -> None:
    assert mean_std({"mean": 10.04, "std": 1.26, "n": 3}) == "10.0 ± 1.3"
    assert mean_std({"mean": 410.0, "std": 0.0, "n": 2}, 0) == "410 ± 0"
    assert mean_std({"mean": None, "std": None, "n": 0}) == "–"
    assert mean_std({"mean": None, "std": None, "n": 0}, none="-") == "-"
    assert mean_std({"mean": 1.5, "std": 0.0}) == "1.5 ± 0.0"  # no "n": a derived figure
    assert mean_std({"mean": 5.0, "std": 0.0, "n": 1}, 0, bare_single=True) == "5"
    assert mean_std({"mean": 5.0, "std": 1.0, "n": 2}, 0, bare_single=True) == "5 ± 1"


@pytest.mark.parametrize("value,text", [
    (1.0, "1"), (0.5, "0.5"), (-2.25, "-2.25"), (1.0000004, "1"), (123.4567891, "123.456789"),
    (0.0, "0"), (1.5e-4, "0.00015"), (-2.5e-7, "-2.5e-07"),
])
def test_csv_number_format(value: float, text: str) -> None:
    assert format_number(value) == text
    assert format_cell(value) == text  # the telemetry table writes cells with it


def test_csv_number_format_round_trips_to_six_decimals() -> None:
    for value in (math.pi, -math.e * 100, 1 / 3):
        assert abs(float(format_number(value)) - value) <= 5e-7
