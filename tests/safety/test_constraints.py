"""The hard safety layer on hand-built geometries: each constraint, the terminal loiter
check, the escape fallback and the staleness radius."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from swarm_async.build import nominal_path
from swarm_async.controller import LocalController, NeighbourPrediction, Observation
from swarm_async.cost import LocalProblem
from swarm_async.kernel import (
    OBSTACLE_PRIORITY,
    evaluate_plans,
    kernel_problem,
    loiter_violation,
    pso_kernel,
    solve_fhocp,
    within_reach,
)
from swarm_async.model import rollout
from swarm_async.pso_stream import solve_key
from swarm_async.safety import (
    ESCAPE_NAMES,
    FALLBACK_NAMES,
    escape_manoeuvres,
    fallback_choice,
    keepout_radii,
    keepout_radius,
    prediction_staleness_s,
    staleness_radius,
    step_floors,
)
from swarm_async.scenario import (
    LimitsConfig,
    Obstacle,
    PsoConfig,
    SafetyConfig,
    WeightsConfig,
    load_scenario,
)
from swarm_async.vtg import VirtualTarget

ROOT = Path(__file__).resolve().parents[2]
LIMITS = LimitsConfig()  # a_max 2, omega_max 0.25, v 15..35
NP, TS = 10, 0.5
ZERO = {name: 0.0 for name in WeightsConfig.model_fields}


def straight_problem(**kw) -> LocalProblem:
    """A UAV at the origin flying east at 25 m/s, pulled east by a heavy tracking term."""
    track = np.column_stack([25.0 * TS * np.arange(1, NP + 1), np.zeros(NP)])
    base = dict(
        state=np.array([0.0, 0.0, 25.0, 0.0]), ts=TS, limits=LIMITS,
        weights=WeightsConfig(**(ZERO | {"tracking": 50.0, "effort": 1.0})),
        v_cruise=25.0, separation=60.0,
        neighbour_positions=np.zeros((0, NP, 2)), desired_distances=np.zeros(0),
        desired_bearings=np.zeros(0), reference_headings=np.zeros(NP), tracking_points=track,
        obstacle_centers=np.zeros((0, 2)), obstacle_radii=np.zeros(0),
    )
    base.update(kw)
    return LocalProblem(**base)


def clearance(problem: LocalProblem, controls: np.ndarray, center, radius: float) -> float:
    states = rollout(problem.state, controls, problem.ts)
    return float(np.min(np.hypot(*(states[:, :2] - np.asarray(center)).T)) - radius)


# obstacle constraint ----------------------------------------------------------------------

OBSTACLE = dict(obstacle_centers=np.array([[90.0, 0.0]]), obstacle_radii=np.array([60.0]))
#: 60 m ahead of a UAV at the origin; its keep-out disc (R 80 m + margin) already holds it
TRAPPING_OBSTACLE = Obstacle(id=9, center_m=(60.0, 0.0), radius_m=80.0, safe_distance_m=50.0)


def test_a_plan_that_would_clip_an_obstacle_is_rejected():
    hard = straight_problem(**OBSTACLE, obstacle_keepout_radii=np.array([40.0]))
    straight = np.zeros((1, NP, 2))
    turn_away = np.tile([0.0, LIMITS.omega_max], (1, NP, 1))
    _, _, violation = evaluate_plans(kernel_problem(hard), np.concatenate([straight, turn_away]))
    assert violation[0] > 0  # straight on passes through the centre
    # points x = 12.5 k m; inside the 40 m disc round x = 90: 62.5 .. 125 m
    inside = [40.0 - abs(12.5 * k - 90.0) for k in range(1, NP + 1) if abs(12.5 * k - 90.0) < 40.0]
    assert violation[0] == pytest.approx(OBSTACLE_PRIORITY * sum(inside), rel=1e-12)
    assert violation[1] < violation[0]


def test_the_formation_terms_cannot_buy_an_intrusion():
    """Heavy tracking straight through a small obstacle: the soft problem (obstacle weight
    1000) flies through it, the hard one keeps the keep-out radius."""
    center, radius = np.array([[120.0, 0.0]]), 30.0
    weights = WeightsConfig(**(ZERO | {"tracking": 500.0, "obstacle": 1.0, "effort": 1.0}))
    soft = straight_problem(weights=weights, obstacle_centers=center,
                            obstacle_radii=np.array([radius]))
    hard = replace(soft, obstacle_keepout_radii=np.array([radius]))
    config = PsoConfig(particles=60, iterations=60)
    soft_plan = solve_fhocp(kernel_problem(soft), config, np.random.default_rng(1)).best
    result = solve_fhocp(kernel_problem(hard), config, np.random.default_rng(1))
    assert clearance(soft, soft_plan, center[0], radius) < 0
    assert result.feasible
    assert clearance(hard, result.best, center[0], radius) >= 0


# separation constraint -------------------------------------------------------------------


def test_separation_is_kept_from_another_uavs_prediction():
    # another UAV flies west straight at us along the same line
    other = np.column_stack([300.0 - 25.0 * TS * np.arange(1, NP + 1), np.zeros(NP)])[None]
    hard = straight_problem(keepout_positions=other, keepout_radii=np.array([65.0]))
    result = solve_fhocp(kernel_problem(hard), PsoConfig(particles=60, iterations=60),
                         np.random.default_rng(2))
    states = rollout(hard.state, result.best, TS)
    gaps = np.hypot(*(states[:, :2] - other[0]).T)
    assert result.feasible
    assert gaps.min() >= 65.0
    straight = evaluate_plans(kernel_problem(hard), np.zeros((1, NP, 2)))[2][0]
    assert straight > 0  # flying on would have come within 65 m


def test_tightening_raises_each_keepouts_floor_by_beta_per_second_of_lookahead():
    """``separation_tightening_mps`` = beta: at step k no keep-out radius is below the floor
    (separation_m + separation_margin_m = 65 m) + beta (k + 1) Ts (safety.step_floors); a
    radius already above it (a stale prediction's inflation) stays as it is. The kernel's
    violation is that, by hand."""
    beta = 4.0
    floors = step_floors(60.0, SafetyConfig(separation_tightening_mps=beta), NP, TS)
    assert np.allclose(floors, 65.0 + beta * TS * np.arange(1, NP + 1))
    assert not step_floors(60.0, SafetyConfig(), NP, TS).any()  # off by default
    # two UAVs holding station 80 m north and 80 m south of our straight line: one kept at
    # the floor (a fresh prediction), one at 90 m (an inflated stale one)
    others = np.stack([np.tile([[110.0, 80.0]], (NP, 1)), np.tile([[110.0, -80.0]], (NP, 1))])
    plain = straight_problem(keepout_positions=others, keepout_radii=np.array([65.0, 90.0]))
    tight = replace(plain, keepout_step_floors=floors)
    plan = np.zeros((1, NP, 2))
    gaps = np.hypot(*(rollout(plain.state, plan[0], TS)[:, :2] - others[0]).T)  # same both
    fresh = np.maximum(0.0, floors - gaps).sum()  # 65 m raised to 67 ... 85 m
    stale = np.maximum(0.0, 90.0 - gaps).sum()  # above every floor: not raised
    assert fresh > 0.0 and stale > 0.0 and np.maximum(0.0, 65.0 - gaps).sum() == 0.0
    assert np.all(floors < 90.0)
    assert evaluate_plans(kernel_problem(tight), plan)[2][0] == pytest.approx(fresh + stale,
                                                                               rel=1e-12)
    assert evaluate_plans(kernel_problem(plain), plan)[2][0] == pytest.approx(stale, rel=1e-12)
    with pytest.raises(ValueError, match="keepout_step_floors"):  # one per step, or none
        kernel_problem(replace(plain, keepout_step_floors=floors[:-1]))


def test_keepouts_out_of_reach_leave_the_search_and_change_no_number():
    """The search leaves out the keep-out rows that no plan in the box can come near
    (``within_reach``): on random geometries, near and far rows mixed, every plan of the box
    (its corners included) gets the same violation and cost to the bit, and the PSO the same
    plan, as with every row; a row just inside reach stays."""
    rng = np.random.default_rng(18)
    dropped = 0
    config = PsoConfig(particles=20, iterations=15)
    for trial in range(30):
        speed = float(rng.uniform(15.0, 40.0))  # above v_max too: the bound takes the larger
        rows = int(rng.integers(1, 12))
        start = rng.uniform(-600, 600, (rows, 1, 2))
        drift = rng.uniform(-40, 40, (rows, 1, 2)) * TS * np.arange(1, NP + 1)[None, :, None]
        hard = straight_problem(state=np.array([0.0, 0.0, speed, float(rng.uniform(-3, 3))]),
                                keepout_positions=start + drift,
                                keepout_radii=rng.uniform(60.0, 120.0, rows),
                                keepout_step_floors=65.0 + rng.uniform(0.0, 8.0) * TS
                                * np.arange(1, NP + 1) if trial % 3 else None,
                                speed_saturation=bool(trial % 2))
        full = kernel_problem(hard)
        kept = within_reach(full)
        dropped += rows - kept.keepout_radii.shape[0]
        corners = np.array([[[a, w]] * NP for a in (-LIMITS.a_max, LIMITS.a_max)
                            for w in (-LIMITS.omega_max, 0.0, LIMITS.omega_max)])
        plans = np.concatenate([corners, rng.uniform(-1, 1, (40, NP, 2))
                                * [LIMITS.a_max, LIMITS.omega_max]])
        for a, b in zip(evaluate_plans(full, plans), evaluate_plans(kept, plans)):
            assert np.array_equal(a, b)
        history = np.empty(config.iterations + 1)
        every_row = pso_kernel(full, solve_key(np.random.default_rng(trial)), config.particles,
                               config.iterations, np.zeros((0, 2)), 0,
                               config.warm_start_spread, config.velocity_fraction,
                               config.inertia_start, config.inertia_end, config.c1, config.c2,
                               history)
        # solve_fhocp draws the same key, then searches with within_reach's rows
        pruned = solve_fhocp(full, config, np.random.default_rng(trial))
        assert np.array_equal(every_row[0], pruned.best)
        assert (every_row[1], every_row[2]) == (pruned.cost, pruned.violation)
    assert dropped > 0  # the far rows were there to drop
    # a row that a plan at full speed reaches at the last step stays
    reach = float(np.sum(TS * (LIMITS.v_max + LIMITS.a_max * TS * np.arange(NP))))
    edge = straight_problem(keepout_positions=np.full((1, NP, 2), [reach + 64.0, 0.0]),
                            keepout_radii=np.array([65.0]))
    assert within_reach(kernel_problem(edge)).keepout_radii.shape[0] == 1
    # and one that only the last step's tightened floor brings within reach
    floors = 65.0 + 2.0 * TS * np.arange(1, NP + 1)
    tightened = straight_problem(
        keepout_positions=np.full((1, NP, 2), [reach + floors[-1] - 1.0, 0.0]),
        keepout_radii=np.array([65.0]), keepout_step_floors=floors)
    assert within_reach(kernel_problem(tightened)).keepout_radii.shape[0] == 1
    assert within_reach(kernel_problem(replace(tightened, keepout_step_floors=None))
                        ).keepout_radii.shape[0] == 0


# terminal loiter --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("center", "radius", "expected"),
    [
        ((300.0, 0.0), 80.0, 0.0),  # far ahead: both circles clear
        ((0.0, 150.0), 50.0, 0.0),  # on the left: the right-hand circle is clear
        ((120.0, 0.0), 80.0, 180.0 - math.hypot(120.0, 100.0)),  # ahead and close: both short
    ],
)
def test_terminal_loiter_check_on_hand_computed_circles(center, radius, expected):
    # at 25 m/s and omega_max 0.25 rad/s the loiter radius is 100 m, centres (0, +-100)
    got = loiter_violation(0.0, 0.0, 25.0, 0.0, 0.25, np.array([center]), np.array([radius]))
    assert got == pytest.approx(expected, abs=1e-9)


def test_a_plan_ending_headed_into_an_obstacle_breaks_the_terminal_condition():
    # a straight plan ends at x = 125 m, 105 m short of the centre: no point inside the 60 m
    # disc, but both 100 m loiter circles (centres (125, +-100)) reach into it
    obstacle = dict(obstacle_centers=np.array([[230.0, 0.0]]), obstacle_radii=np.array([0.0]))
    with_loiter = straight_problem(**obstacle, obstacle_keepout_radii=np.array([60.0]),
                                   terminal_loiter=True)
    without = replace(with_loiter, terminal_loiter=False)
    straight = np.zeros((1, NP, 2))
    assert evaluate_plans(kernel_problem(without), straight)[2][0] == 0.0  # no point inside
    assert evaluate_plans(kernel_problem(with_loiter), straight)[2][0] > 0.0
    result = solve_fhocp(kernel_problem(with_loiter), PsoConfig(particles=60, iterations=60),
                         np.random.default_rng(4))
    assert result.feasible  # a plan that turns early enough exists and is found


def test_loiter_continuation_of_a_safe_plan_is_safe_next_tick():
    """Recursive feasibility: the rest of a feasible plan plus one loiter step is feasible
    from the state the first control leads to (static obstacle, Euler plant)."""
    obstacle = dict(obstacle_centers=np.array([[260.0, 40.0]]), obstacle_radii=np.array([0.0]))
    hard = straight_problem(**obstacle, obstacle_keepout_radii=np.array([60.0]),
                            terminal_loiter=True)
    plan = solve_fhocp(kernel_problem(hard), PsoConfig(particles=60, iterations=60),
                       np.random.default_rng(5))
    assert plan.feasible
    next_state = rollout(hard.state, plan.best[:1], TS)[0]
    names, escapes = escape_manoeuvres(NP, LIMITS, plan.best[1:])
    next_problem = replace(hard, state=next_state)
    violations = evaluate_plans(kernel_problem(next_problem), escapes)[2]
    continued = [violations[names.index(n)] for n in ESCAPE_NAMES[:2]]
    assert min(continued) == 0.0


# fallback ---------------------------------------------------------------------------------


def test_escape_set_holds_the_stored_plan_then_loiter_and_the_hard_manoeuvres():
    tail = np.full((4, 2), 0.1)
    names, plans = escape_manoeuvres(NP, LIMITS, tail)
    assert names == ESCAPE_NAMES
    assert plans.shape == (len(ESCAPE_NAMES), NP, 2)
    assert np.all(plans[0, :4] == 0.1) and np.all(plans[0, 4:] == [0.0, LIMITS.omega_max])
    assert np.all(plans[1, 4:] == [0.0, -LIMITS.omega_max])
    assert np.all(plans[names.index("hard_right_slow")] == [-LIMITS.a_max, -LIMITS.omega_max])
    names_without, _ = escape_manoeuvres(NP, LIMITS, None)
    assert names_without == ESCAPE_NAMES[2:]


def example3_controller() -> tuple[LocalController, Observation]:
    scenario = load_scenario(ROOT / "scenarios" / "paper_example3_obstacles.toml")
    ctrl = LocalController(2, scenario, np.random.default_rng(1))
    path = nominal_path(scenario)
    target = VirtualTarget(50.0, 25.0, 0)
    obs = Observation(0, np.array([0.0, 0.0, 25.0, 0.0]), {}, path, target, is_tracker=True)
    return ctrl, obs


def test_no_feasible_plan_flies_the_least_violating_escape_and_says_so():
    # an obstacle 60 m ahead whose keep-out disc (R 80 + 5 m) already holds the UAV:
    # every plan starts inside it; the controller flies the least violating of the PSO's
    # best and the escape set (no backup yet: this is its first tick), and names what it
    # flies, always. Over 12 seeds of the PSO: which wins depends on the swarm's draw
    flown = []
    for seed in range(12):
        ctrl, obs = example3_controller()
        ctrl.rng = np.random.default_rng(seed)
        trapped = replace(obs, obstacles=(TRAPPING_OBSTACLE,))
        decision = ctrl.decide(trapped)
        assert decision.solved
        assert decision.violation_m > 0
        assert decision.fallback in FALLBACK_NAMES
        problem, _ = ctrl.build_problem(trapped)
        names, plans = escape_manoeuvres(ctrl.horizon, ctrl.scenario.mpc.limits, None)
        violations = evaluate_plans(kernel_problem(problem), plans)[2]
        assert decision.violation_m <= violations.min() + 1e-9
        if decision.fallback in ESCAPE_NAMES:
            assert decision.violation_m == pytest.approx(violations[names.index(decision.fallback)])
            flown.append(decision.fallback)
    assert flown, "no seed flew an escape: the trap no longer traps"


# staleness --------------------------------------------------------------------------------


def test_staleness_radius_is_the_admissible_divergence():
    growth = LIMITS.a_max + LIMITS.v_max * LIMITS.omega_max  # 10.75 m/s^2
    assert staleness_radius(0.0, LIMITS) == 0.0
    assert staleness_radius(1.0, LIMITS) == pytest.approx(growth)
    assert staleness_radius(2.0, LIMITS) == pytest.approx(4 * growth)
    assert staleness_radius(10.0, LIMITS) == pytest.approx(2 * LIMITS.v_max * 10.0)  # 2 v_max tau
    assert staleness_radius(10.0, LIMITS, cap_m=100.0) == 100.0
    assert prediction_staleness_s(1, TS) == 0.0  # the usual one-tick delay adds nothing
    assert prediction_staleness_s(5, TS) == 2.0


def test_a_stale_neighbour_widens_the_kept_distance_by_the_documented_radius():
    ctrl, obs = example3_controller()
    sc = ctrl.scenario
    states = np.tile([-100.0, 100.0, 25.0, 0.0], (NP + 1, 1))
    # UAV 3 has the higher id: UAV 2 does not yield to it (the capped, gap-limited radius)
    fresh = replace(obs, tick=10, neighbours={3: NeighbourPrediction(3, 9, states)})
    stale = replace(obs, tick=10, neighbours={3: NeighbourPrediction(3, 5, states)})
    fresh_radius = ctrl.build_problem(fresh)[0].keepout_radii[0]
    stale_radius = ctrl.build_problem(stale)[0].keepout_radii[0]
    base = sc.mpc.separation_m + sc.safety.separation_margin_m
    assert fresh_radius == pytest.approx(base)
    assert stale_radius - fresh_radius == pytest.approx(staleness_radius(2.0, sc.mpc.limits))
    assert keepout_radius(60.0, SafetyConfig(stale_uncertainty=False), LIMITS, 2.0) == 65.0


def test_of_two_uavs_on_stale_plans_the_higher_id_yields_the_full_radius():
    ctrl, obs = example3_controller()  # UAV 2, neighbours 1 and 3
    sc = ctrl.scenario.model_copy(
        update={"safety": ctrl.scenario.safety.model_copy(update={"stale_yield": True})}
    )
    ctrl = LocalController(2, sc, np.random.default_rng(1))
    states = np.tile([-100.0, 100.0, 25.0, 0.0], (NP + 1, 1))  # 141 m away
    both = {1: NeighbourPrediction(1, 2, states), 3: NeighbourPrediction(3, 2, states)}
    radii = ctrl.build_problem(replace(obs, tick=10, neighbours=both))[0].keepout_radii
    base = sc.mpc.separation_m + sc.safety.separation_margin_m
    tau = prediction_staleness_s(8, TS)  # 3.5 s beyond the usual tick
    # from UAV 1 (lower id): where it can be by the next tick, uncapped, beyond the gap
    assert radii[0] == pytest.approx(base + staleness_radius(tau + TS, sc.mpc.limits))
    assert radii[0] > 141.0
    # from UAV 3 (higher id): capped at 50 m and never beyond the gap now
    assert radii[1] == pytest.approx(min(base + 50.0, 141.42), abs=0.01)
    # a fresh prediction asks nothing of either; stale_yield off (the default) is the capped rule
    assert keepout_radius(60.0, SafetyConfig(stale_yield=True), LIMITS, 0.0, yields=True, ts=TS) == 65.0
    capped = keepout_radius(60.0, SafetyConfig(stale_yield=False), LIMITS, 3.5, yields=True, ts=TS)
    assert capped == 115.0


@pytest.mark.parametrize("config", [
    SafetyConfig(), SafetyConfig(stale_yield=True), SafetyConfig(stale_uncertainty=False),
    SafetyConfig(stale_yield=True, uncertainty_max_m=5.0),
])
def test_keepout_radii_are_keepout_radius_of_each_uav_bit_for_bit(config):
    rng = np.random.default_rng(7)
    ages = rng.integers(0, 12, size=200)
    gaps = rng.uniform(0.0, 400.0, size=200)
    gaps[:20] = 65.0  # on the floor itself
    yields = rng.random(200) < 0.5
    radii = keepout_radii(60.0, config, LIMITS, ages.tolist(), gaps, yields, TS)
    one_by_one = [keepout_radius(60.0, config, LIMITS, prediction_staleness_s(int(a), TS),
                                 float(g), yields=bool(y), ts=TS)
                  for a, g, y in zip(ages, gaps, yields)]
    assert radii.tolist() == one_by_one


def test_a_stale_neighbour_is_also_kept_apart_at_its_measured_state():
    ctrl, obs = example3_controller()  # UAV 2, neighbour 3
    states = np.tile([-100.0, 100.0, 25.0, 0.0], (NP + 1, 1))
    measured = np.array([-80.0, 60.0, 25.0, 0.0])
    for age, rows in ((1, 1), (4, 2)):  # fresh: its prediction only; stale: also measured
        seen = replace(obs, tick=10, neighbours={3: NeighbourPrediction(3, 10 - age, states)},
                       traffic={3: measured})
        problem = ctrl.build_problem(seen)[0]
        assert problem.keepout_positions.shape[0] == rows
    assert np.allclose(problem.keepout_positions[1, 0], measured[:2] + [25.0 * TS, 0.0])
    assert problem.keepout_radii[1] == pytest.approx(65.0)


def test_staleness_is_capped_and_never_demands_an_escape():
    config = SafetyConfig()  # margin 5 m, cap 50 m
    assert keepout_radius(60.0, config, LIMITS, 10.0) == 60.0 + 5.0 + 50.0
    # a stale neighbour 80 m away: keep 80 m (do not close in), not 115 m
    assert keepout_radius(60.0, config, LIMITS, 10.0, gap_now_m=80.0) == 80.0
    # the floor holds even when closer than it already
    assert keepout_radius(60.0, config, LIMITS, 10.0, gap_now_m=40.0) == 65.0


def test_an_obstacle_metre_outweighs_a_separation_metre_among_infeasible_plans():
    obstacle = dict(obstacle_centers=np.array([[100.0, 0.0]]), obstacle_radii=np.array([0.0]),
                    obstacle_keepout_radii=np.array([50.0]))
    other = np.tile([0.0, 80.0], (1, NP, 1))  # another UAV hovering 80 m to the left
    hard = straight_problem(**obstacle, keepout_positions=other, keepout_radii=np.array([100.0]))
    straight = np.zeros((1, NP, 2))  # through the obstacle, away from the UAV on the left
    left = np.tile([0.0, LIMITS.omega_max], (1, NP, 1))  # towards the UAV, clear of the obstacle
    _, _, violation = evaluate_plans(kernel_problem(hard), np.concatenate([straight, left]))
    assert violation[1] < violation[0]


def test_soft_mode_has_no_constraints():
    ctrl, obs = example3_controller()
    soft = ctrl.scenario.model_copy(update={"safety": SafetyConfig(mode="soft")})
    soft_ctrl = LocalController(2, soft, np.random.default_rng(1))
    problem, _ = soft_ctrl.build_problem(
        replace(obs, obstacles=(TRAPPING_OBSTACLE,))
    )
    assert problem.keepout_positions is None and problem.obstacle_keepout_radii is None
    assert "E8" not in soft_ctrl.triggers.names and "E8" in ctrl.triggers.names


# intent of UAVs that are not neighbours (issue 18) ---------------------------------------


def uav1_of_example3() -> tuple[LocalController, Observation]:
    """UAV 1 of Example III (its only neighbour is UAV 2; UAV 3 is no neighbour)."""
    scenario = load_scenario(ROOT / "scenarios" / "paper_example3_obstacles.toml")
    ctrl = LocalController(1, scenario, np.random.default_rng(1))
    obs = Observation(5, np.array([0.0, 0.0, 25.0, 0.0]), {}, nominal_path(scenario),
                      VirtualTarget(50.0, 25.0, 5), is_tracker=False)
    return ctrl, obs


def turning_across(tick: int) -> NeighbourPrediction:
    """A UAV 200 m to the left, flying east, whose plan turns right across our line:
    extrapolated at constant heading (what sensing alone gives) it never comes near."""
    controls = np.tile([0.0, -LIMITS.omega_max], (NP, 1))
    states = np.vstack([[0.0, 0.0, 25.0, 0.0], rollout(np.array([0.0, 0.0, 25.0, 0.0]), controls, TS)])
    states[:, :2] += [40.0, 160.0]
    return NeighbourPrediction(3, tick, states)


def test_a_non_neighbours_prediction_is_kept_at_the_separation_distance():
    ctrl, obs = uav1_of_example3()
    other = turning_across(obs.tick - 1)
    heard = replace(obs, others={3: other}, traffic={3: other.states[1]})
    problem, _ = ctrl.build_problem(heard)
    ticks = obs.tick + np.arange(1, NP + 1)
    predicted = other.states_at(ticks, TS)[:, :2]
    rows = [k for k in range(problem.keepout_positions.shape[0])
            if np.allclose(problem.keepout_positions[k], predicted)]
    assert rows and problem.keepout_radii[rows[0]] == pytest.approx(65.0)
    decision = ctrl.decide(heard)
    flown = rollout(obs.state, decision.plan.controls, TS)[:, :2]
    assert decision.violation_m == 0.0
    assert np.hypot(*(flown - predicted).T).min() >= 65.0


def test_a_non_neighbour_out_of_reach_within_the_horizon_adds_no_constraint():
    ctrl, obs = uav1_of_example3()
    far = turning_across(obs.tick - 1)
    far = NeighbourPrediction(3, far.tick, far.states + [0.0, 2000.0, 0.0, 0.0])
    base, _ = ctrl.build_problem(obs)
    problem, _ = ctrl.build_problem(replace(obs, others={3: far}))
    assert problem.keepout_positions.shape[0] == base.keepout_positions.shape[0]


def test_a_non_neighbours_prediction_past_its_horizon_adds_no_constraint():
    """A plan whose last state is older than this tick (the radio lost every message of that
    UAV since) predicts nothing: its constant-heading tail runs across our line (the turn it
    planned, continued straight), yet it is no keep-out; the tick it still reaches, it is."""
    ctrl, obs = uav1_of_example3()
    base, _ = ctrl.build_problem(obs)
    def planned(at_tick: int) -> NeighbourPrediction:  # its tail crosses our line ahead
        other = turning_across(at_tick)
        return NeighbourPrediction(3, other.tick, other.states - [80.0, 0.0, 0.0, 0.0])

    last, expired = planned(obs.tick - NP), planned(obs.tick - NP - 1)  # last: for this tick
    kept, _ = ctrl.build_problem(replace(obs, others={3: last}))
    dropped, _ = ctrl.build_problem(replace(obs, others={3: expired}))
    assert kept.keepout_positions.shape[0] == base.keepout_positions.shape[0] + 1
    assert dropped.keepout_positions.shape[0] == base.keepout_positions.shape[0]
    steps = np.arange(1, NP + 1)
    ghost = expired.states_at(obs.tick + steps, TS)[:, :2]
    ours = np.column_stack([25.0 * TS * steps, np.zeros(NP)])  # straight on, east
    assert np.hypot(*(ghost - ours).T).min() < 65.0  # had it been kept, it would be in the way


# the committed backup ---------------------------------------------------------------------


def test_with_no_feasible_plan_the_committed_backup_is_flown_not_nothing():
    """A plan found feasible at tick 0 is the backup; at tick 2 a UAV appears whose keep-out
    no plan can leave (it sits on us): the UAV flies the backup continued by a loiter, and
    says so, instead of the least-violating plan of the moment."""
    ctrl, obs = uav1_of_example3()
    first = ctrl.decide(obs)
    assert first.fallback is None and ctrl.backup is not None
    state = np.vstack([obs.state, rollout(obs.state, first.plan.controls, TS)])[2]
    here = NeighbourPrediction(3, obs.tick + 1, np.vstack([state] * (NP + 1)))
    crowded = replace(obs, tick=obs.tick + 2, state=state, others={3: here},
                      target=VirtualTarget(50.0 + 2 * 25.0 * TS, 25.0, obs.tick + 2))
    decision = ctrl.decide(crowded)
    assert decision.fallback in FALLBACK_NAMES
    assert decision.fallback is not None
    assert decision.violation_m > 0


def test_the_backup_continues_its_plan_then_loiters():
    from swarm_async.controller import StoredPlan
    from swarm_async.safety import backup_continuation

    controls = np.full((NP, 2), 0.5)
    backup = StoredPlan(10, controls, np.zeros((0, 4)), np.zeros(0), 0.0)
    plan = backup_continuation(backup, 13, LIMITS, -1.0)
    assert np.all(plan[: NP - 3] == 0.5)
    assert np.all(plan[NP - 3 :] == [0.0, -LIMITS.omega_max])
    assert np.all(backup_continuation(backup, 10 + NP + 4, LIMITS, 1.0) == [0.0, LIMITS.omega_max])


# the plan's model is the plant's: the speed saturates (issue 18, generated seed 64) -------

#: UAV 6 of ``gen64-ring7`` (``swarm-async generate --seed 64 --n-min 3 --n-max 10``) at
#: tick 208 of its flight at bursty loss 0.3 (mean burst 5), a 2-tick delay, hard mode, and
#: the plan it committed there (rounded to 1e-6): north of obstacle 1 at 17.7 m/s, squeezed
#: between it and UAV 5's stale keep-out, the plan brakes to 10.3 m/s, below v_min = 15
GEN64_UAV6_STATE = np.array([2200.5551264564924, -30.870201620765712, 17.663571350796133,
                             -0.06199552559429433])
GEN64_UAV6_PLAN = np.array([
    [-2.0, 0.20949], [-2.0, 0.206948], [-1.998221, -0.220238], [-2.0, 0.235958],
    [-2.0, 0.224034], [-0.727443, -0.005459], [-1.986662, 0.25], [-2.0, 0.248541],
    [2.0, 0.22258], [1.185453, 0.25]])


def test_a_plan_that_brakes_below_v_min_is_judged_as_the_plant_flies_it():
    """The world holds the speed in [v_min, v_max]; before, the plans' Euler model did not,
    so this plan, which brakes to 10.3 m/s and ends on a loiter circle of 47.6 m instead of
    60 m, was feasible, was committed as the backup, and could not be flown: at v_min it
    passes 1.4 m inside obstacle 1's keep-out and ends on a circle 1.4 m short of clear.
    Now the rollout saturates the speed as the plant does, in hard mode."""
    scenario = load_scenario(ROOT / "tests" / "safety" / "generated" / "gen64-ring7.toml")
    assert scenario.run.name == "gen64-ring7"
    ctrl = LocalController(6, scenario, np.random.default_rng(1))
    obs = Observation(208, GEN64_UAV6_STATE, {}, nominal_path(scenario),
                      VirtualTarget(2300.0, 25.0, 208), is_tracker=False,
                      obstacles=tuple(scenario.obstacles.items))
    problem, _ = ctrl.build_problem(obs)
    assert problem.speed_saturation
    compiled = kernel_problem(problem)
    assert evaluate_plans(compiled, GEN64_UAV6_PLAN[None])[2][0] > 0.0
    unsaturated = kernel_problem(replace(problem, speed_saturation=False))
    assert evaluate_plans(unsaturated, GEN64_UAV6_PLAN[None])[2][0] == 0.0  # the old verdict
    band = (LIMITS.v_min, LIMITS.v_max)
    speeds = rollout(GEN64_UAV6_STATE, GEN64_UAV6_PLAN, TS, band)[:, 2]
    assert speeds.min() == LIMITS.v_min and speeds[2:8].tolist() == [LIMITS.v_min] * 6
    # the published prediction is the plant's too
    decision = ctrl.decide(obs)
    assert decision.predicted_states[:, 2].min() >= LIMITS.v_min


def test_the_saturated_rollout_restarts_at_the_bound_and_is_the_plain_one_inside():
    controls = np.column_stack([np.r_[-2.0 * np.ones(6), 2.0 * np.ones(4)], np.zeros(NP)])
    state = np.array([0.0, 0.0, 18.0, 0.0])
    plain = rollout(state, controls, TS)
    saturated = rollout(state, controls, TS, (LIMITS.v_min, LIMITS.v_max))
    assert plain[:, 2].tolist() == [17, 16, 15, 14, 13, 12, 13, 14, 15, 16]
    assert saturated[:, 2].tolist() == [17, 16, 15, 15, 15, 15, 16, 17, 18, 19]
    assert saturated[:3].tobytes() == plain[:3].tobytes()
    assert saturated[-1, 0] > plain[-1, 0]  # flies further at v_min than the plain model says
    wide = rollout(state, controls, TS, (0.0, 100.0))
    assert wide.tobytes() == plain.tobytes()


def test_a_plan_inside_the_speed_band_is_the_plain_models_plan_bit_for_bit():
    """Hard mode searches with the plain model first and re-solves saturated only when the
    best plan leaves the band: a UAV at cruise, whose plan stays inside, flies the plan the
    plain search finds (the same numbers, the same random draws)."""
    ctrl, obs = uav1_of_example3()
    twin, _ = uav1_of_example3()
    decision = ctrl.decide(obs)
    prepared = twin.prepare(obs)
    assert prepared.compiled.speed_saturation
    plain = solve_fhocp(prepared.compiled._replace(speed_saturation=False), twin.scenario.pso,
                        twin.rng, None)
    speeds = rollout(obs.state, plain.best, TS)[:, 2]
    assert LIMITS.v_min <= speeds.min() and speeds.max() <= LIMITS.v_max
    assert decision.plan.controls.tobytes() == plain.best.tobytes()


def test_a_fallback_ranks_the_floor_of_the_keepouts_before_their_staleness_inflation():
    """Among infeasible candidates: obstacle violation first, then the violation of other
    UAVs' keep-outs at the floor radius (what their plans and measured states bound), then
    the whole separation violation with the staleness inflation; the committed backup
    (the first ``n_backup``) wins ties within BACKUP_TIE_M at both separation levels."""
    # candidate 0: the backup, 48.6 m inside a stale prediction's inflated disc, clear of
    # every floor; 1: 38.4 m of separation violation, 10 m of it inside a floor
    assert fallback_choice(np.array([0.0, 0.0]), np.array([0.0, 10.0]), np.array([48.6, 38.4]),
                           1) == 0
    # the same candidates ranked by the whole violation alone would fly 1: with equal
    # floors the whole violation decides, as before
    assert fallback_choice(np.array([0.0, 0.0]), np.array([0.0, 0.0]), np.array([48.6, 38.4]),
                           1) == 1
    # an obstacle metre still outweighs everything
    assert fallback_choice(np.array([5.0, 0.0]), np.array([0.0, 10.0]), np.array([0.0, 38.4]),
                           1) == 1
    # floors within BACKUP_TIE_M of the backup's are a tie: the whole violation decides,
    # and the backup keeps a tie within BACKUP_TIE_M there too
    assert fallback_choice(np.array([0.0, 0.0]), np.array([0.8, 0.0]), np.array([2.5, 2.0]),
                           1) == 0
    assert fallback_choice(np.array([0.0, 0.0]), np.array([0.8, 0.0]), np.array([9.0, 2.0]),
                           1) == 1
    # beyond the tie the lower floor wins, whatever the whole violation
    assert fallback_choice(np.array([0.0, 0.0]), np.array([1.5, 0.0]), np.array([2.0, 9.0]),
                           1) == 1
    # among candidates that are not the backup no tie is given
    assert fallback_choice(np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.5, 0.4]),
                           np.array([0.0, 3.0, 9.0]), 0) == 0


@pytest.mark.parametrize("safety", [dict(), dict(stale_yield=False), dict(stale_uncertainty=False),
                                    dict(uncertainty_max_m=15.0)])
def test_the_per_age_keepout_table_holds_keepout_radius_of_each_age(safety: dict) -> None:
    """The controller's per-age table (made once per run) holds, for every age, what the
    per-tick code computed: the reach limit, keepout_radius inflated and yielded, and
    whether that age yields; a partner's radius from it is keepout_radii's."""
    base = load_scenario(ROOT / "scenarios" / "paper_example3_obstacles.toml")
    sc = base.model_copy(update={"safety": base.safety.model_copy(update=safety)})
    ctrl = LocalController(2, sc, np.random.default_rng(1))
    config, limits, ts = sc.safety, sc.mpc.limits, sc.run.ts_s
    separation = sc.mpc.separation_m
    reach_limits, inflated, yielded, yields = ctrl._age_keepout_rows(40)
    assert len(reach_limits) > 40
    floor = separation + config.separation_margin_m
    reach = 2.0 * limits.v_max * sc.mpc.horizon * ts
    for age in range(41):
        staleness = prediction_staleness_s(age, ts)
        tube = max(config.uncertainty_max_m, staleness_radius(staleness + ts, limits))
        assert reach_limits[age] == reach + floor + tube
        assert inflated[age] == keepout_radius(separation, config, limits, staleness)
        assert yielded[age] == keepout_radius(separation, config, limits, staleness,
                                              yields=True, ts=ts)
        assert yields[age] == (config.stale_uncertainty and config.stale_yield
                               and staleness > 0.0)
    rng = np.random.default_rng(2)
    for _ in range(100):
        ages = rng.integers(-1, 12, 3).tolist()
        gaps = rng.uniform(0.0, 150.0, 3)
        lower = rng.random(3) < 0.5
        from_table = [yielded[max(a, 0)] if low and yields[max(a, 0)]
                      else max(floor, min(inflated[max(a, 0)], g))
                      for a, g, low in zip(ages, gaps.tolist(), lower.tolist())]
        assert from_table == keepout_radii(separation, config, limits, ages, gaps, lower,
                                           ts).tolist()
