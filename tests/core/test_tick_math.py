"""The compiled per-tick arithmetic equals its numpy form bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_async.controller import NeighbourPrediction
from swarm_async.model import extrapolate, integrate_exact, rollout
from swarm_async.safety import keepout_radius, prediction_staleness_s
from swarm_async.scenario import LimitsConfig, SafetyConfig
from swarm_async.tick_math import (
    aligned_positions,
    align_neighbours,
    extrapolated_positions,
    reachable_keepouts_of_table,
    rk4_step,
    rollout_from,
)


@pytest.mark.parametrize("seed", range(5))
def test_alignment_of_all_neighbours_equals_states_at_of_each(seed: int) -> None:
    rng = np.random.default_rng(seed)
    predictions = [
        NeighbourPrediction(j, int(rng.integers(0, 30)), rng.normal(0.0, 300.0, (11, 4)))
        for j in range(4)
    ]
    tick, count, ts = int(rng.integers(0, 40)), 11, 0.5
    got = align_neighbours(predictions, tick, count, ts)
    ticks = tick + np.arange(count)
    want = np.stack([p.states_at(ticks, ts)[:, :2] for p in predictions])
    assert got.tobytes() == want.tobytes()


def test_predictions_of_different_lengths_are_aligned_one_by_one() -> None:
    rng = np.random.default_rng(9)
    predictions = [NeighbourPrediction(1, 3, rng.normal(size=(5, 4))),
                   NeighbourPrediction(2, 0, rng.normal(size=(9, 4)))]
    got = align_neighbours(predictions, 4, 7, 0.2)
    want = np.stack([p.states_at(4 + np.arange(7), 0.2)[:, :2] for p in predictions])
    assert got.tobytes() == want.tobytes()
    assert align_neighbours([], 4, 7, 0.2).shape == (0, 7, 2)


@pytest.mark.parametrize("seed", range(5))
def test_compiled_rollout_equals_the_numpy_rollout(seed: int) -> None:
    rng = np.random.default_rng(seed)
    state = np.array([rng.normal(0, 500), rng.normal(0, 500), rng.uniform(10, 30), rng.normal()])
    controls = rng.normal(0.0, 1.0, (10, 2))
    want = np.vstack([state, rollout(state, controls, 0.5)])
    assert rollout_from(state, controls, 0.5).tobytes() == want.tobytes()


@pytest.mark.parametrize("seed", range(5))
def test_compiled_coasting_of_sensed_uavs_equals_extrapolate(seed: int) -> None:
    rng = np.random.default_rng(seed)
    states = np.column_stack([rng.normal(0, 900, 6), rng.normal(0, 900, 6), rng.uniform(10, 35, 6),
                              rng.normal(0, 3, 6)])
    steps = np.arange(1, 11)
    got = extrapolated_positions(states, steps.astype(np.float64), 0.5)
    want = np.stack([extrapolate(s, steps, 0.5)[:, :2] for s in states])
    assert got.tobytes() == want.tobytes()


@pytest.mark.parametrize("seed", range(5))
def test_compiled_rk4_equals_integrate_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    state = np.array([rng.normal(0, 500), rng.normal(0, 500), rng.uniform(10, 30), rng.normal()])
    control = rng.normal(0.0, 1.0, 2)
    assert rk4_step(state, control, 0.5, 4).tobytes() == integrate_exact(state, control, 0.5).tobytes()


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("safety", [SafetyConfig(), SafetyConfig(stale_yield=True),
                                    SafetyConfig(stale_uncertainty=False)])
def test_reachable_keepouts_are_the_numpy_reach_test_and_keepout_radius_of_each(
        seed: int, safety: SafetyConfig) -> None:
    rng = np.random.default_rng(seed)
    limits, ts, tick, me, count = LimitsConfig(), 0.5, 40, 5, 11
    predictions = [NeighbourPrediction(j, int(rng.integers(27, 41)),
                                       rng.normal(0.0, 250.0, (count, 4)))
                   for j in range(1, 20) if j != me]
    here = rng.normal(0.0, 200.0, 2)
    ages = [tick - p.tick for p in predictions]  # 0 .. 13: some plans (11 rows) ended
    size = max(ages) + 1
    reach = rng.uniform(200.0, 600.0, size)  # any per-age limits, indexed by the age
    inflated, yielded = rng.uniform(65.0, 200.0, size), rng.uniform(65.0, 300.0, size)
    yield_ages = rng.random(size) < 0.5
    ids = np.array([p.uav for p in predictions], dtype=np.int64)
    positions, radii = reachable_keepouts_of_table(
        np.array([p.states for p in predictions]), np.array([p.tick for p in predictions]),
        ids, np.zeros(0, dtype=np.int64), me, tick, count, ts, here, reach, inflated, yielded,
        yield_ages, 65.0)
    aligned = align_neighbours(predictions, tick, count, ts)
    offsets = aligned[:, 0] - here
    gaps = np.hypot(offsets[:, 0], offsets[:, 1])
    kept = [k for k in range(len(predictions))
            if ages[k] < count and not gaps[k] > reach[ages[k]]]
    assert any(a >= count for a in ages)  # some plans ended: skipped
    assert kept and len(kept) < len([a for a in ages if a < count])  # some beyond reach
    assert positions.tobytes() == aligned[kept, 1:].tobytes()
    want = [yielded[ages[k]] if ids[k] < me and yield_ages[ages[k]]
            else max(65.0, min(inflated[ages[k]], float(gaps[k]))) for k in kept]
    assert radii.tolist() == want
    # the per-age tables as the controller makes them: keepout_radius of each, bit for bit
    for k in kept:
        s = prediction_staleness_s(ages[k], ts)
        table = keepout_radius(60.0, safety, limits, s)
        yields_here = safety.stale_uncertainty and safety.stale_yield and s > 0.0
        one = keepout_radius(60.0, safety, limits, s, float(gaps[k]), yields=bool(ids[k] < me),
                             ts=ts)
        rule = (keepout_radius(60.0, safety, limits, s, yields=True, ts=ts)
                if ids[k] < me and yields_here else max(60.0 + safety.separation_margin_m,
                                                        min(table, float(gaps[k]))))
        assert rule == one


@pytest.mark.parametrize("seed", range(8))
def test_keepouts_from_a_table_skip_its_left_out_ids_and_ended_plans_and_read_later_ticks_as_age_0(
        seed: int) -> None:
    rng = np.random.default_rng(seed)
    ts, tick, me, count, rows = 0.5, 40, 17, 11, 11
    ids = np.sort(rng.choice(200, 60, replace=False)).astype(np.int64)
    first_ticks = rng.integers(25, 42, ids.shape[0]).astype(np.int64)  # some past their end
    states = rng.normal(0.0, 300.0, (ids.shape[0], rows, 4))
    left_out = np.sort(rng.choice(ids, 6, replace=False)).astype(np.int64)
    here = rng.normal(0.0, 200.0, 2)
    size = 2 * rows
    reach = rng.uniform(200.0, 600.0, size)  # per-age tables, indexed by the age
    inflated, yielded = rng.uniform(65.0, 200.0, size), rng.uniform(65.0, 300.0, size)
    yield_ages = rng.random(size) < 0.5
    ages = tick - first_ticks
    picked = np.flatnonzero((ages < rows) & ~np.isin(ids, left_out))  # not left out, reaching
    assert (ages[picked] < 0).any() and (ages >= rows).any()  # later ticks; plans ended
    aligned = aligned_positions(states[picked], first_ticks[picked], tick, count, ts)
    gaps = np.hypot(aligned[:, 0, 0] - here[0], aligned[:, 0, 1] - here[1])
    at = np.maximum(ages[picked], 0)  # a later tick's prediction as age 0
    kept = [k for k in range(picked.shape[0]) if not gaps[k] > reach[at[k]]]
    assert 0 < len(kept) < picked.shape[0]  # some kept, some beyond reach
    positions, radii = reachable_keepouts_of_table(states, first_ticks, ids, left_out, me, tick,
                                                   count, ts, here, reach, inflated, yielded,
                                                   yield_ages, 65.0)
    assert positions.tobytes() == aligned[kept, 1:].tobytes()
    want = [yielded[at[k]] if ids[picked[k]] < me and yield_ages[at[k]]
            else max(65.0, min(inflated[at[k]], float(gaps[k]))) for k in kept]
    assert radii.tolist() == want
