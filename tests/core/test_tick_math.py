"""The compiled per-tick arithmetic equals its numpy form bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_async.controller import NeighbourPrediction
from swarm_async.model import extrapolate, integrate_exact, rollout
from swarm_async.safety import keepout_radius, prediction_staleness_s
from swarm_async.scenario import LimitsConfig, SafetyConfig
from swarm_async.tick_math import (
    align_neighbours,
    extrapolated_positions,
    reachable_keepouts,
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
    predictions = [NeighbourPrediction(j, int(rng.integers(20, 41)),
                                       rng.normal(0.0, 250.0, (count, 4)))
                   for j in range(1, 13) if j != me]
    here = rng.normal(0.0, 200.0, 2)
    ages = [tick - p.tick for p in predictions]
    base = min(ages)
    size = max(ages) - base + 1
    reach = rng.uniform(200.0, 600.0, size)  # any per-age limits
    inflated, yielded = rng.uniform(65.0, 200.0, size), rng.uniform(65.0, 300.0, size)
    yield_ages = rng.random(size) < 0.5
    ids = np.array([p.uav for p in predictions])
    positions, radii = reachable_keepouts(
        np.array([p.states for p in predictions]), np.array([p.tick for p in predictions]),
        ids < me, tick, count, ts, here, base, reach, inflated, yielded, yield_ages, 65.0)
    aligned = align_neighbours(predictions, tick, count, ts)
    offsets = aligned[:, 0] - here
    gaps = np.hypot(offsets[:, 0], offsets[:, 1])
    kept = [k for k in range(len(predictions)) if not gaps[k] > reach[ages[k] - base]]
    assert kept and len(kept) < len(predictions)  # some kept, some beyond reach
    assert positions.tobytes() == aligned[kept, 1:].tobytes()
    want = [yielded[ages[k] - base] if ids[k] < me and yield_ages[ages[k] - base]
            else max(65.0, min(inflated[ages[k] - base], float(gaps[k]))) for k in kept]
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
def test_keepouts_read_from_a_whole_table_equal_those_of_its_chosen_rows_copied(seed: int) -> None:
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
    # the rows chosen as the controller chose them before: not left out, still reaching
    ages = tick - first_ticks
    picked = np.flatnonzero((ages < rows) & ~np.isin(ids, left_out))
    assert (ages[picked] < 0).any() and (ages >= rows).any()  # later ticks; plans ended
    base = int(ages[picked].min())
    at = np.maximum(np.arange(base, int(ages[picked].max()) + 1), 0)  # from age base, as age 0
    copied = reachable_keepouts(states[picked], first_ticks[picked], ids[picked] < me, tick,
                                count, ts, here, min(base, 0), reach[at], inflated[at],
                                yielded[at], yield_ages[at], 65.0)
    in_place = reachable_keepouts_of_table(states, first_ticks, ids, left_out, me, tick, count, ts,
                                           here, reach, inflated, yielded, yield_ages, 65.0)
    assert 0 < copied[1].shape[0] < picked.shape[0]  # some kept, some beyond reach
    assert in_place[0].tobytes() == copied[0].tobytes()
    assert in_place[1].tobytes() == copied[1].tobytes()
