"""The PSO's counter-based random stream (swarm_async.pso_stream)."""

from __future__ import annotations

import numpy as np

from swarm_async.pso_stream import normal_block, solve_key, uniform_at, uniform_block


def test_a_key_and_an_index_fix_the_number() -> None:
    key = np.uint64(12345)
    block = uniform_block(key, 100, (4, 5))
    assert block.shape == (4, 5)
    assert block.tobytes() == uniform_block(key, 100, (4, 5)).tobytes()
    assert block[0, 1] == uniform_at(key, 101)  # blocks are slices of one stream


def test_uniforms_lie_in_the_unit_interval_and_look_uniform() -> None:
    u = uniform_block(np.uint64(7), 0, (200_000,))
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.005
    counts, _ = np.histogram(u, bins=10, range=(0.0, 1.0))
    assert np.all(np.abs(counts - 20_000) < 800)  # ~5.7 sigma of a binomial count
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.01  # neighbours uncorrelated


def test_normals_have_zero_mean_and_unit_spread() -> None:
    z = normal_block(np.uint64(99), 0, (100_000,))
    assert abs(z.mean()) < 0.02
    assert abs(z.std() - 1.0) < 0.02


def test_different_keys_give_different_streams() -> None:
    a = uniform_block(np.uint64(1), 0, (1000,))
    b = uniform_block(np.uint64(2), 0, (1000,))
    assert not np.array_equal(a, b)
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.1


def test_a_solve_key_takes_one_draw_of_the_agent_generator() -> None:
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    first = solve_key(a)
    assert first == solve_key(b)
    assert solve_key(a) != first  # the next solve has its own key
    b.bit_generator.random_raw()  # one raw draw: b is where a is
    assert a.random() == b.random()
