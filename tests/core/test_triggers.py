"""Tests for swarm_async.triggers: each condition E1..E7 and their composition."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_async.scenario import TRIGGER_NAMES, TriggerConfig
from swarm_async.triggers import (
    PREDICATES,
    TriggerContext,
    TriggerSet,
    state_error,
)

ALL = ["E1", "E2", "E3", "E4", "E5", "E6", "E7", "E8"]
N_MAX = 10
STATE = np.array([100.0, 50.0, 25.0, 0.2])
CFG = TriggerConfig(
    conditions=ALL,
    eps_x_m=8.0,
    state_error_speed_weight_s=1.0,
    state_error_heading_weight_m=25.0,
    eps_p_m=30.0,
    rho=1.2,
    cost_floor=50.0,
)


def quiet(**changes) -> TriggerContext:
    """A context in which no condition but E1 fires: mid-plan, on prediction, in formation,
    cost unchanged, no obstacle, no tracker change. Keyword arguments override fields."""
    fields = dict(
        tick=20,
        state=STATE.copy(),
        stored_plan_age=3,
        predicted_state=STATE.copy(),
        distance_errors=np.array([2.0, 5.0]),
        stored_plan_cost_now=1000.0,
        stored_plan_cost_then=1000.0,
        new_obstacle=False,
        tracker_changed=False,
    )
    fields.update(changes)
    return TriggerContext(**fields)


def fired(ctx: TriggerContext, conditions=ALL, n_max: int = N_MAX, **cfg) -> tuple[str, ...]:
    config = CFG.model_copy(update={"conditions": list(conditions), **cfg})
    return TriggerSet(config, n_max).evaluate(ctx)


def off_by(dx=0.0, dy=0.0, dv=0.0, dtheta=0.0) -> np.ndarray:
    return STATE + np.array([dx, dy, dv, dtheta])


def test_every_trigger_name_has_a_predicate():
    assert set(PREDICATES) == set(TRIGGER_NAMES) == set(ALL)


def test_in_the_quiet_situation_only_e1_fires():
    assert fired(quiet()) == ("E1",)
    assert fired(quiet(), conditions=ALL[1:]) == ()


# E1 -----------------------------------------------------------------------------------


@pytest.mark.parametrize("age", [0, 1, 5, 9])
def test_e1_fires_at_every_instant(age):
    assert fired(quiet(stored_plan_age=age), conditions=["E1"]) == ("E1",)


# E2: predictive state error -------------------------------------------------------------


@pytest.mark.parametrize(
    "predicted, expected",
    [
        (off_by(dx=8.1), True),  # 8.1 m off in position
        (off_by(dx=7.9), False),
        (off_by(dx=6.0, dy=-6.0), True),  # 8.49 m diagonally
        (off_by(dv=8.5), True),  # 8.5 m/s x 1 s
        (off_by(dv=-7.5), False),
        (off_by(dtheta=0.33), True),  # 0.33 rad x 25 m = 8.25 m
        (off_by(dtheta=0.3), False),  # 7.5 m
        (off_by(dx=5.0, dv=5.0, dtheta=0.2), True),  # sqrt(25 + 25 + 25) = 8.66 m
        (off_by(dx=4.0, dv=4.0, dtheta=0.16), False),  # 6.9 m
    ],
)
def test_e2_fires_when_the_weighted_state_error_exceeds_eps_x(predicted, expected):
    assert (fired(quiet(predicted_state=predicted), ["E2"]) == ("E2",)) is expected


def test_e2_heading_error_is_wrap_safe():
    near = off_by(dtheta=2 * math.pi - 0.01)  # a full turn minus 0.01 rad: 0.25 m
    assert fired(quiet(predicted_state=near), ["E2"]) == ()
    assert state_error(STATE, near, 1.0, 25.0) == pytest.approx(0.25, rel=1e-6)


def test_e2_weights_come_from_the_config():
    predicted = off_by(dv=3.0)
    assert fired(quiet(predicted_state=predicted), ["E2"]) == ()
    assert fired(quiet(predicted_state=predicted), ["E2"], state_error_speed_weight_s=3.0) == ("E2",)
    assert fired(quiet(predicted_state=predicted), ["E2"], eps_x_m=2.5) == ("E2",)


def test_e2_does_not_fire_without_a_prediction():
    assert fired(quiet(predicted_state=None), ["E2"]) == ()


def test_state_error_combines_position_speed_and_heading():
    predicted = off_by(dx=3.0, dy=4.0, dv=2.0, dtheta=0.1)
    # sqrt(5^2 + (2 * 2)^2 + (0.1 * 30)^2)
    assert state_error(STATE, predicted, 2.0, 30.0) == pytest.approx(math.sqrt(25 + 16 + 9))


# E3: distance error ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "errors, expected",
    [
        ([2.0, 30.5], True),
        ([31.0], True),
        ([29.9, 29.9], False),
        ([30.0], False),  # strictly above eps_p
        ([], False),  # no neighbour known yet
    ],
)
def test_e3_fires_when_a_distance_error_exceeds_eps_p(errors, expected):
    ctx = quiet(distance_errors=np.array(errors, dtype=float))
    assert (fired(ctx, ["E3"]) == ("E3",)) is expected


def test_e3_threshold_is_eps_p():
    ctx = quiet(distance_errors=np.array([40.0]))
    assert fired(ctx, ["E3"], eps_p_m=30.0) == ("E3",)
    assert fired(ctx, ["E3"], eps_p_m=50.0) == ()


# E4: cost growth ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "now, then, expected",
    [
        (1251.0, 1000.0, True),  # above 1.2 * 1000 + 50
        (1249.0, 1000.0, False),
        (1000.0, 1000.0, False),
        (500.0, 1000.0, False),  # cheaper than planned
        (60.0, 5.0, True),  # a small cost: the floor decides (1.2 * 5 + 50 = 56)
        (55.0, 5.0, False),
    ],
)
def test_e4_fires_when_the_stored_plan_now_costs_more_than_rho_times_then(now, then, expected):
    ctx = quiet(stored_plan_cost_now=now, stored_plan_cost_then=then)
    assert (fired(ctx, ["E4"]) == ("E4",)) is expected


def test_e4_uses_rho_and_cost_floor_from_the_config():
    ctx = quiet(stored_plan_cost_now=1150.0, stored_plan_cost_then=1000.0)
    assert fired(ctx, ["E4"]) == ()
    assert fired(ctx, ["E4"], rho=1.1, cost_floor=0.0) == ("E4",)


@pytest.mark.parametrize("now, then", [(None, 1000.0), (5000.0, None), (None, None)])
def test_e4_does_not_fire_without_both_costs(now, then):
    assert fired(quiet(stored_plan_cost_now=now, stored_plan_cost_then=then), ["E4"]) == ()


# E5: stored plan used up ----------------------------------------------------------------


@pytest.mark.parametrize("age, expected", [(0, False), (5, False), (9, False), (10, True), (12, True)])
def test_e5_fires_when_the_plan_age_reaches_n_max(age, expected):
    assert (fired(quiet(stored_plan_age=age), ["E5"]) == ("E5",)) is expected


def test_e5_uses_the_n_max_of_the_set():
    assert fired(quiet(stored_plan_age=4), ["E5"], n_max=4) == ("E5",)
    assert fired(quiet(stored_plan_age=3), ["E5"], n_max=4) == ()


# E6, E7 ---------------------------------------------------------------------------------


def test_e6_fires_only_on_a_new_obstacle():
    assert fired(quiet(new_obstacle=True), ["E6"]) == ("E6",)
    assert fired(quiet(new_obstacle=False), ["E6"]) == ()
    assert fired(quiet(tracker_changed=True), ["E6"]) == ()


def test_e7_fires_only_on_a_tracker_change():
    assert fired(quiet(tracker_changed=True), ["E7"]) == ("E7",)
    assert fired(quiet(tracker_changed=False), ["E7"]) == ()
    assert fired(quiet(new_obstacle=True), ["E7"]) == ()


# each situation fires its own condition and no other -------------------------------------

SITUATIONS = {
    "E2": dict(predicted_state=off_by(dx=20.0)),
    "E3": dict(distance_errors=np.array([3.0, 45.0])),
    "E4": dict(stored_plan_cost_now=5000.0),
    "E5": dict(stored_plan_age=N_MAX),
    "E6": dict(new_obstacle=True),
    "E7": dict(tracker_changed=True),
    "E8": dict(stored_plan_violation=0.5),
}


@pytest.mark.parametrize("name", sorted(SITUATIONS))
def test_each_situation_fires_exactly_the_condition_it_names(name):
    assert fired(quiet(**SITUATIONS[name]), ALL[1:]) == (name,)


@pytest.mark.parametrize("name", sorted(SITUATIONS))
def test_a_condition_not_configured_does_not_fire(name):
    others = [n for n in ALL[1:] if n != name]
    assert fired(quiet(**SITUATIONS[name]), others) == ()


# composition -----------------------------------------------------------------------------


def test_trigger_set_reports_every_fired_condition_in_configured_order():
    changes: dict = {}
    for name in ("E2", "E3", "E6"):
        changes.update(SITUATIONS[name])
    assert fired(quiet(**changes), ["E6", "E2", "E4", "E3", "E5"]) == ("E6", "E2", "E3")
    everything: dict = {}
    for c in SITUATIONS.values():
        everything.update(c)
    assert fired(quiet(**everything)) == tuple(ALL)


def test_hard_mode_always_checks_the_stored_plan_for_safety():
    unsafe = quiet(stored_plan_violation=0.5)
    assert TriggerSet(CFG.model_copy(update={"conditions": ["E5"]}), N_MAX).evaluate(unsafe) == ()
    hard = TriggerSet(CFG.model_copy(update={"conditions": ["E5"]}), N_MAX, safety_check=True)
    assert hard.evaluate(unsafe) == ("E8",)
    assert hard.evaluate(quiet(stored_plan_violation=0.0)) == ()


def test_first_instant_reports_init_when_nothing_else_fires():
    first = quiet(stored_plan_age=None, predicted_state=None, stored_plan_cost_now=None,
                  stored_plan_cost_then=None, distance_errors=np.zeros(0), tick=0)
    assert fired(first, ["E2", "E4", "E5"]) == ("init",)
    assert fired(first, ["E2", "E3", "E5"]) == ("init",)


def test_first_instant_reports_the_conditions_that_do_fire_instead_of_init():
    first = quiet(stored_plan_age=None, predicted_state=None, stored_plan_cost_now=None,
                  stored_plan_cost_then=None, distance_errors=np.array([80.0]))
    assert fired(first, ["E2", "E3", "E5"]) == ("E3",)
    assert fired(first, ["E1"]) == ("E1",)


def test_init_only_before_the_first_solve():
    assert fired(quiet(), ["E2", "E4", "E5"]) == ()
    assert TriggerSet(CFG, N_MAX).names == tuple(ALL)
