"""The radio link model (swarm_async/radio.py) against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_async.radio import (
    RadioParams,
    Shadowing,
    link_loss_matrix,
    loss_probability,
    path_loss_db,
    segment_crosses_circle,
)

NS3 = RadioParams()


def test_path_loss_is_the_ns3_log_distance_law_at_given_distances():
    # L0 = 46.6777 dB at 1 m, +30 dB per decade (exponent 3); L0 below the reference distance
    got = path_loss_db([0.5, 1.0, 10.0, 100.0, 221.0, 1000.0], NS3)
    want = [46.6777, 46.6777, 76.6777, 106.6777, 46.6777 + 30 * math.log10(221.0), 136.6777]
    assert got == pytest.approx(want, abs=1e-9)


def test_margin_is_zero_at_221_m_with_the_ns3_power_and_sensitivity():
    # 10^((16.0206 + 101 - 46.6777) / 30) = 10^2.344763 = 221.2 m
    assert NS3.zero_margin_distance_m == pytest.approx(221.2, abs=0.1)
    p = link_loss_matrix([[0.0, 0.0], [NS3.zero_margin_distance_m, 0.0]], NS3)
    assert p[0, 1] == pytest.approx(0.5, abs=1e-9) and p[1, 0] == pytest.approx(0.5, abs=1e-9)


def test_logistic_curve_at_given_margins():
    # 1 / (1 + e^(m / w)), w = 2 dB
    got = loss_probability([-4.0, 0.0, 4.0, 8.0, 1e6, -1e6], 2.0)
    assert got == pytest.approx([1 / (1 + math.exp(-2)), 0.5, 1 / (1 + math.exp(2)),
                                 1 / (1 + math.exp(4)), 0.0, 1.0], abs=1e-12)


def test_loss_at_100_m_is_one_in_177():
    # margin = 16.0206 - 106.6777 + 101 = 10.3429 dB; e^5.17145 = 176.17; p = 1 / 177.17 = 0.005644
    p = link_loss_matrix([[0.0, 0.0], [60.0, 80.0]], NS3)
    assert p[0, 1] == pytest.approx(0.005644, abs=1e-6)
    assert p[0, 0] == 0.0 and p[1, 1] == 0.0


def test_a_circle_between_two_uavs_occludes_the_segment():
    p, q = np.array([0.0, 0.0]), np.array([100.0, 0.0])
    assert segment_crosses_circle(p, q, (50.0, 10.0), 20.0)       # 10 m from the segment
    assert not segment_crosses_circle(p, q, (50.0, 30.0), 20.0)   # 30 m away
    assert not segment_crosses_circle(p, q, (130.0, 0.0), 20.0)   # beyond an end: 30 m
    assert segment_crosses_circle(p, q, (100.0, 5.0), 10.0)       # an end inside
    assert not segment_crosses_circle(p, q, (50.0, 20.0), 20.0)   # tangent: not inside


def test_an_obstacle_between_costs_its_loss_or_cuts_the_link():
    xy = [[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]]
    rock = [(50.0, 5.0, 15.0)]  # between UAV 0 and 1, not on 0-2 nor 1-2 (1-2: 31.8 m away)
    p = link_loss_matrix(xy, NS3, rock)
    # margin 10.3429 - 20 = -9.6571 dB: p = 1 / (1 + e^-4.82855) = 0.99207
    assert p[0, 1] == pytest.approx(0.99207, abs=2e-5) and p[1, 0] == p[0, 1]
    assert p[0, 2] == pytest.approx(0.005644, abs=1e-6)
    cut = link_loss_matrix(xy, RadioParams(obstacle_blocks=True), rock)
    assert cut[0, 1] == 1.0 and cut[0, 2] == pytest.approx(0.005644, abs=1e-6)


def test_nothing_arrives_beyond_the_hard_range():
    xy = [[0.0, 0.0], [100.0, 0.0], [150.0, 0.0]]
    p = link_loss_matrix(xy, RadioParams(range_m=120.0))
    assert p[0, 2] == 1.0 and p[2, 0] == 1.0
    assert p[0, 1] < 0.01 and p[1, 2] < 0.001


def test_shadowing_adds_its_db_to_the_path_loss():
    xy = [[0.0, 0.0], [100.0, 0.0]]
    x = np.array([[0.0, 10.3429], [10.3429, 0.0]])  # eats the whole margin
    assert link_loss_matrix(xy, NS3, shadowing_db=x)[0, 1] == pytest.approx(0.5, abs=1e-4)


def test_shadowing_has_its_std_and_correlation_over_a_long_seeded_draw():
    # sigma 4 dB, tau 5 s, dt 0.5 s: lag-1 autocorrelation e^-0.1 = 0.905
    sh = Shadowing(3, 4.0, 5.0, 0.5, np.random.default_rng(7))
    series = []
    for _ in range(40_000):
        series.append(sh.matrix()[0, 1])
        sh.step()
    s = np.array(series)
    m = sh.matrix()
    assert np.allclose(m, m.T) and np.all(np.diag(m) == 0)
    assert abs(s.mean()) < 0.3  # std of the mean ~ 4 sqrt(20/40000) = 0.09
    assert s.std() == pytest.approx(4.0, rel=0.05)
    lag1 = np.corrcoef(s[:-1], s[1:])[0, 1]
    assert lag1 == pytest.approx(math.exp(-0.1), abs=0.01)


def test_the_same_seed_draws_the_same_shadowing():
    a = Shadowing(4, 4.0, 5.0, 0.5, np.random.default_rng(3))
    b = Shadowing(4, 4.0, 5.0, 0.5, np.random.default_rng(3))
    for _ in range(5):
        a.step()
        b.step()
    assert np.array_equal(a.matrix(), b.matrix())


@pytest.mark.parametrize("field", ["path_loss_exponent", "reference_distance_m", "fade_width_db"])
def test_bad_radio_parameters_are_named(field):
    with pytest.raises(ValueError, match=field):
        RadioParams(**{field: 0.0})
