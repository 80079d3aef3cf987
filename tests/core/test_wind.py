"""Wind (swarm_async/wind.py) and sensing noise (swarm_async/sensing.py): the scales by
hand and the statistics of long seeded draws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_async.sensing import SensingNoise
from swarm_async.wind import WindField, dryden_low_altitude


def test_dryden_low_altitude_scales_at_100_m():
    # h = 328.084 ft; 0.177 + 0.000823 h = 0.447013; L = h / 0.447013^1.2 = 862.2 ft = 262.8 m;
    # sigma_w = 0.1 x 15.4 = 1.54 m/s; sigma_u = 1.54 / 0.447013^0.4 = 2.125 m/s
    s = dryden_low_altitude(100.0, 15.4)
    assert s.length_m == pytest.approx(262.8, abs=0.1)
    assert s.sigma_mps == pytest.approx(2.125, abs=0.001)


def test_dryden_altitude_is_clamped_to_the_low_altitude_band():
    assert dryden_low_altitude(1.0, 7.7) == dryden_low_altitude(10 * 0.3048, 7.7)
    assert dryden_low_altitude(5000.0, 7.7) == dryden_low_altitude(1000 * 0.3048, 7.7)


def test_steady_wind_points_where_it_blows():
    w = WindField(2, speed_mps=5.0, direction_deg=90.0, w20_mps=0.0, altitude_m=100.0,
                  dt_s=0.5, rng=np.random.default_rng(1))
    w.step([25.0, 25.0])
    assert w.current() == pytest.approx(np.array([[0.0, 5.0], [0.0, 5.0]]), abs=1e-12)


def test_turbulence_statistics_over_a_long_seeded_draw():
    # moderate (W20 = 15.4 m/s) at 100 m, V = 25 m/s, dt = 0.5 s: sigma 2.125 m/s on each
    # axis, lag-1 autocorrelation exp(-25 x 0.5 / 262.8) = 0.9535; mean = the steady wind
    w = WindField(4, speed_mps=6.0, direction_deg=30.0, w20_mps=15.4, altitude_m=100.0,
                  dt_s=0.5, rng=np.random.default_rng(11))
    samples = []
    for _ in range(30_000):
        samples.append(w.current())
        w.step(np.full(4, 25.0))
    s = np.array(samples)  # (steps, uav, 2)
    steady = 6.0 * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    # std of the mean over 4 x 30000 samples with correlation time ~21 steps: ~0.04 m/s
    assert s.reshape(-1, 2).mean(axis=0) == pytest.approx(steady, abs=0.15)
    gust = s - steady
    along = gust @ np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    assert along.std() == pytest.approx(2.125, rel=0.05)
    assert gust[..., 0].std() == pytest.approx(2.125, rel=0.05)
    lag1 = np.mean([np.corrcoef(along[:-1, u], along[1:, u])[0, 1] for u in range(4)])
    assert lag1 == pytest.approx(math.exp(-25 * 0.5 / 262.8), abs=0.01)
    # the UAVs' gusts are independent
    assert abs(np.corrcoef(along[:, 0], along[:, 1])[0, 1]) < 0.1


def test_no_turbulence_draws_nothing():
    rng = np.random.default_rng(5)
    w = WindField(3, speed_mps=2.0, direction_deg=0.0, w20_mps=0.0, altitude_m=50.0,
                  dt_s=0.5, rng=rng)
    w.step([20.0] * 3)
    assert rng.random() == np.random.default_rng(5).random()


def test_sensing_noise_has_the_given_stds_and_no_bias():
    noise = SensingNoise(2.0, 0.5, math.radians(1.0), np.random.default_rng(2))
    true = np.tile([100.0, -50.0, 25.0, 0.3], (5, 1))
    errors = np.array([noise.measure(true) - true for _ in range(20_000)]).reshape(-1, 4)
    assert errors.mean(axis=0) == pytest.approx([0, 0, 0, 0], abs=0.02)
    assert errors.std(axis=0) == pytest.approx([2.0, 2.0, 0.5, math.radians(1.0)], rel=0.03)


def test_zero_sensing_noise_measures_the_truth():
    noise = SensingNoise(0.0, 0.0, 0.0, np.random.default_rng(2))
    true = np.array([[1.0, 2.0, 3.0, 0.4]])
    assert np.array_equal(noise.measure(true), true)
