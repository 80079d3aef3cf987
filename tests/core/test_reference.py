"""The synchronous reference loop end to end on the paper's scenarios.

Each full run takes a few seconds (E1 on Example I about 8-12 s on a loaded 2-core
machine); the runs are shared through module-scoped fixtures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm_async.metrics import settle_time
from swarm_async.reference import ReferenceResult, run_reference
from swarm_async.scenario import Scenario, load_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
CASE_A_CONDITIONS = ["E2", "E4", "E5"]


def total_solves(result: ReferenceResult) -> int:
    return sum(result.solves.values())


def solve_ratio(result: ReferenceResult) -> float:
    return total_solves(result) / (len(result.times) * len(result.solves))


@pytest.fixture(scope="module")
def example1() -> Scenario:
    return load_scenario(SCENARIOS / "paper_example1.toml")


@pytest.fixture(scope="module")
def e1_run(example1) -> ReferenceResult:
    return run_reference(example1)


@pytest.fixture(scope="module")
def case_a_conditions_run(example1) -> ReferenceResult:
    return run_reference(with_overrides(example1, trigger=CASE_A_CONDITIONS))


@pytest.fixture(scope="module")
def example2_runs() -> dict[str, ReferenceResult]:
    return {
        case: run_reference(load_scenario(SCENARIOS / f"paper_example2_case_{case}.toml"))
        for case in "abcd"
    }


# Example I, time-triggered ---------------------------------------------------------------


def test_e1_distance_error_settles_under_20_m_within_30_s_and_stays_there(e1_run, example1):
    m = e1_run.metrics
    assert m.settle_time_s is not None and m.settle_time_s <= 30.0
    assert m.max_distance_error_after_settle_m < 20.0
    # the same from the raw arrays: below 20 m at every instant from the settle time on
    after = e1_run.times >= m.settle_time_s
    assert np.all(m.distance_errors[after] < 20.0)
    assert m.settle_time_s == settle_time(
        e1_run.times,
        m.distance_errors.max(axis=1),
        example1.formation.settle_threshold_m,
        example1.formation.settle_hold_s,
    )


def test_e1_starts_out_of_formation(e1_run):
    assert e1_run.metrics.distance_errors[0].max() > 20.0


def test_e1_shape_error_under_30_m_after_settling(e1_run):
    m = e1_run.metrics
    assert m.max_shape_error_after_settle_m < 30.0
    # a mirrored or rotated V would show here even with the right distances
    late = e1_run.times >= 40.0
    assert m.shape_errors[late].max() < 15.0


def test_e1_solves_at_every_instant_for_every_uav(e1_run, example1):
    assert len(e1_run.times) == example1.run.ticks == 410
    assert e1_run.solves == {1: 410, 2: 410, 3: 410}
    for uav, fired in e1_run.fired.items():
        assert all(f == ("E1",) for f in fired), uav


def test_e1_keeps_uavs_apart_and_controls_within_limits(e1_run, example1):
    lim = example1.mpc.limits
    assert e1_run.metrics.min_separation_m > example1.mpc.separation_m
    for uav in e1_run.controls:
        u = e1_run.controls[uav]
        assert np.all(np.abs(u[:, 0]) <= lim.a_max + 1e-12)
        assert np.all(np.abs(u[:, 1]) <= lim.omega_max + 1e-12)
        v = e1_run.states[uav][:, 2]
        assert np.all((v >= lim.v_min - 1e-9) & (v <= lim.v_max + 1e-9))


def test_e1_target_speed_follows_the_tracker(e1_run):
    """The VTG law on the closed loop: V_T stays near the tracker's speed once formed."""
    late = e1_run.times >= 40.0
    va = e1_run.states[2][late, 2]
    assert np.median(np.abs(e1_run.target_speed[late] - va)) < 1.0


# event triggering ------------------------------------------------------------------------


def test_case_a_conditions_solve_less_than_60_percent_as_often_as_e1(
    case_a_conditions_run, e1_run
):
    assert total_solves(case_a_conditions_run) < 0.6 * total_solves(e1_run)
    for uav, n in case_a_conditions_run.solves.items():
        assert 0 < n < 0.6 * e1_run.solves[uav]
    fired = {name for f in case_a_conditions_run.fired[1] for name in f}
    assert fired <= {"init", *CASE_A_CONDITIONS}
    assert case_a_conditions_run.fired[1][0] == ("init",)


def test_case_a_file_solves_less_than_60_percent_as_often_as_e1(example2_runs, e1_run):
    assert total_solves(example2_runs["a"]) < 0.6 * total_solves(e1_run)


@pytest.mark.parametrize("case", ["a", "b"])
def test_cases_a_and_b_keep_the_distance_error_under_20_m(example2_runs, case):
    m = example2_runs[case].metrics
    assert m.settle_time_s is not None and m.settle_time_s <= 30.0
    assert m.max_distance_error_after_settle_m < 20.0
    assert solve_ratio(example2_runs[case]) <= 0.55


@pytest.mark.parametrize("case, eps_p", [("c", 30.0), ("d", 50.0)])
def test_cases_c_and_d_keep_the_distance_error_within_eps_p(example2_runs, case, eps_p):
    m = example2_runs[case].metrics
    assert m.settle_time_s is not None and m.settle_time_s <= 30.0
    assert m.max_distance_error_after_settle_m < eps_p
    assert solve_ratio(example2_runs[case]) <= 0.30


def test_case_d_solves_fewer_times_than_case_c(example2_runs):
    assert total_solves(example2_runs["d"]) < total_solves(example2_runs["c"])


def test_case_b_formation_is_oriented_differently_from_case_a(example2_runs):
    """Same distances, other bearings: B's wings sit where A's are not."""
    a, b = example2_runs["a"], example2_runs["b"]
    late = a.times >= 40.0
    rel_a = a.states[1][late, :2] - a.states[2][late, :2]
    rel_b = b.states[1][late, :2] - b.states[2][late, :2]
    back_a = np.arctan2(rel_a[:, 1], rel_a[:, 0]) - a.reference_heading[late]
    back_b = np.arctan2(rel_b[:, 1], rel_b[:, 0]) - b.reference_heading[late]
    wrap = lambda x: np.angle(np.exp(1j * x))  # noqa: E731
    assert np.degrees(np.median(wrap(back_a))) == pytest.approx(135.0, abs=5.0)
    assert np.degrees(np.median(wrap(back_b))) == pytest.approx(120.0, abs=5.0)


# reproducibility -------------------------------------------------------------------------


def _short(scenario: Scenario, seed: int) -> ReferenceResult:
    return run_reference(with_overrides(scenario, seed=seed), ticks=60)


def _arrays(result: ReferenceResult) -> list[np.ndarray]:
    out = [result.times, result.target_s, result.target_speed]
    for uav in sorted(result.states):
        out += [result.states[uav], result.controls[uav], result.solved[uav]]
    return out


@pytest.mark.parametrize("trigger", [["E1"], CASE_A_CONDITIONS])
def test_same_seed_gives_identical_arrays(example1, trigger):
    scenario = with_overrides(example1, trigger=trigger)
    a, b = _short(scenario, 5), _short(scenario, 5)
    for x, y in zip(_arrays(a), _arrays(b), strict=True):
        np.testing.assert_array_equal(x, y)
    assert a.fired == b.fired


def test_different_seed_gives_different_arrays(example1):
    a, b = _short(example1, 5), _short(example1, 6)
    assert not np.array_equal(a.controls[1], b.controls[1])
    assert not np.array_equal(a.states[3], b.states[3])


def test_full_e1_run_is_reproducible_from_its_seed(example1, e1_run):
    again = run_reference(example1, ticks=40)
    for uav in e1_run.states:
        np.testing.assert_array_equal(again.states[uav], e1_run.states[uav][:40])
