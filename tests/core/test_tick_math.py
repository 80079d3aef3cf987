"""The compiled per-tick arithmetic equals its numpy form bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_async.controller import NeighbourPrediction
from swarm_async.model import extrapolate, integrate_exact, rollout
from swarm_async.tick_math import align_neighbours, extrapolated_positions, rk4_step, rollout_from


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
