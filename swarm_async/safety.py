"""The hard safety layer: what a plan must never do, and what to fly when no plan is safe.

Pure computation. In ``safety.mode = "hard"`` the local FHOCP of UAV i gets constraints that
the compiled PSO (``swarm_async.kernel``) ranks feasibility-first, so no formation term can
buy an intrusion:

- **obstacles**: no predicted point closer than R + ``obstacle_margin_m`` to a known
  obstacle's centre;
- **separation**: no predicted point closer than ``separation_m + separation_margin_m``
  to the predicted position of another UAV j at the same tick, for every neighbour (its
  newest prediction, aligned by age) and every sensed UAV (its measured state extrapolated
  at constant speed and heading); for a stale prediction the distance grows by the
  staleness radius r(tau_j) (:func:`staleness_radius`, capped), up to the distance the UAV
  is from that prediction now (:func:`keepout_radius`);
- **tightening** (``separation_tightening_mps`` = beta, off by default): the keep-out from
  another UAV at step k, (k + 1) Ts ahead, is at least the floor + beta (k + 1) Ts
  (:func:`step_floors`; a stale prediction's larger inflated radius stays as it is),
  constraint tightening as in Richards and How's robust distributed MPC. A plan feasible
  now then leaves the other UAVs room to change their plans before the next tick, and two
  UAVs that converge start to keep apart while a feasible way out still exists, instead of
  when neither has one (the squeeze of the generated seeds 76, 152, 44, 234 and 242);
- **terminal loiter**: the plan's end state must admit a loiter circle (a = 0, omega =
  +-omega_max, radius v_end / omega_max) on at least one side that keeps out of every known
  obstacle's keep-out disc. That circle is a trajectory of the same model, so if the plan
  found at tick k satisfies this, then at tick k+1 the rest of that plan followed by the
  first step of the loiter satisfies the obstacle constraints and again ends on a clear
  loiter circle: a safe plan stays continuable (recursive feasibility for static obstacles,
  up to the world's RK4-vs-Euler model error, which the margin absorbs). The controller
  always offers that continuation as an escape candidate (:func:`escape_manoeuvres`).
- **the plant's model**: every plan judged, committed or published is rolled out with the
  speed held in [v_min, v_max] after each step, as the world saturates it
  (``speed_saturation``), so it is the plan the UAV flies (a plan that braked below v_min
  looked feasible, with a loiter circle smaller than any the UAV can fly). The PSO searches
  with the plain model and solves again saturated when its best plan leaves the band.

When the PSO returns no feasible plan, the controller evaluates a small set of escape
manoeuvres and flies the best by the same ranking (least violation first), logging a
``safety_fallback`` event.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from collections.abc import Sequence
from typing import Protocol

from swarm_async.scenario import LimitsConfig, SafetyConfig

Array = NDArray[np.float64]


class StoredPlanLike(Protocol):
    """A committed plan: controls from tick ``tick`` (shape (Np, 2))."""

    @property
    def tick(self) -> int: ...

    @property
    def controls(self) -> Array: ...


def staleness_radius(tau_s: float, limits: LimitsConfig, cap_m: float = np.inf) -> float:
    """How far, m, another UAV can be from a prediction it made ``tau_s`` seconds ago.

    Two admissible trajectories from the same state differ after tau by at most
    a_max tau^2 along track (accelerations differ by up to 2 a_max) plus
    v_max omega_max tau^2 across it (headings part at up to 2 omega_max), and never by more
    than 2 v_max tau. ``tau_s`` counts the age beyond the one tick every distributed scheme
    has (a prediction sent at tick k is used at k + 1), so a fresh prediction adds nothing.
    """
    tau = max(0.0, float(tau_s))
    growth = (limits.a_max + limits.v_max * limits.omega_max) * tau * tau
    return float(min(cap_m, 2.0 * limits.v_max * tau, growth))


def keepout_floor(separation_m: float, config: SafetyConfig) -> float:
    """The least distance kept from another UAV's predicted position, m:
    ``separation_m + separation_margin_m`` (every keep-out radius is at least this)."""
    return separation_m + config.separation_margin_m


def step_floors(separation_m: float, config: SafetyConfig, horizon: int, ts: float) -> Array:
    """The tightened floor of every keep-out from another UAV at each horizon step, m, shape
    (horizon,): ``separation_m + separation_margin_m`` + beta (k + 1) Ts at step k (beta =
    ``separation_tightening_mps``); zeros when beta is 0 (no floor beyond each radius's own).
    A keep-out radius is the larger of its own (the staleness inflation included) and this
    floor: both hedge the same thing, the other UAV leaving the plan we hold of it, so the
    tightening a stale prediction's inflation already covers is not added on top."""
    if config.separation_tightening_mps == 0.0:
        return np.zeros(horizon)
    floor = keepout_floor(separation_m, config)
    return floor + config.separation_tightening_mps * ts * np.arange(1, horizon + 1,
                                                                      dtype=np.float64)


def prediction_staleness_s(age_ticks: int, ts: float) -> float:
    """Age of a prediction beyond the usual one-tick delay, s."""
    return max(0, age_ticks - 1) * ts


def keepout_radius(
    separation_m: float,
    config: SafetyConfig,
    limits: LimitsConfig,
    staleness_s: float,
    gap_now_m: float = np.inf,
    *,
    yields: bool = False,
    ts: float = 0.0,
) -> float:
    """Distance to keep from another UAV's predicted position, m.

    The floor ``separation_m + separation_margin_m`` always holds. A stale prediction adds
    r(tau) (capped at ``uncertainty_max_m``) on top, but never more than the distance the
    UAV is from that prediction now (``gap_now_m``): staleness forbids closing in on an
    uncertain neighbour, it does not demand an escape from one that is where it should be.

    ``yields`` (the other UAV has the lower id, and ``safety.stale_yield``): for a stale
    prediction (``staleness_s`` > 0) the full r(tau + ``ts``) — where the other can be by
    the next tick, whatever it did since — neither capped nor limited to the gap, so of two
    UAVs on stale plans the one with the higher id keeps them apart (and gets out of the
    way when it is already inside), the other does not swerve into the same gap.
    """
    floor = keepout_floor(separation_m, config)
    if not config.stale_uncertainty:
        return floor
    if yields and config.stale_yield and staleness_s > 0.0:
        return floor + staleness_radius(staleness_s + ts, limits)
    inflated = floor + staleness_radius(staleness_s, limits, config.uncertainty_max_m)
    return max(floor, min(inflated, gap_now_m))


def keepout_radii(
    separation_m: float,
    config: SafetyConfig,
    limits: LimitsConfig,
    age_ticks: Sequence[int],
    gaps_now_m: Array,
    yields: NDArray[np.bool_],
    ts: float,
) -> Array:
    """:func:`keepout_radius` of many other UAVs at once, m (one per ``age_ticks``): each of
    age ``age_ticks`` (its staleness :func:`prediction_staleness_s`), ``gaps_now_m`` away,
    ``yields`` to it or not; the same numbers as one call each (the radii that depend on the
    age alone computed once per age by :func:`keepout_radius` itself, the gap applied as it
    applies it; ``gaps_now_m`` finite)."""
    floor = keepout_floor(separation_m, config)
    if not config.stale_uncertainty:
        return np.full(len(age_ticks), floor)
    # one UAV at a time in Python floats (a few per tick: numpy's per-call work would
    # outweigh the arithmetic), each age's radii computed once
    by_age: dict[int, tuple[float, float, bool]] = {}
    radii: list[float] = []
    for age, gap, yielded_to in zip(age_ticks, np.asarray(gaps_now_m, dtype=np.float64).tolist(),
                                    np.asarray(yields, dtype=np.bool_).tolist()):
        of_age = by_age.get(age)
        if of_age is None:
            staleness = prediction_staleness_s(age, ts)
            # max(floor, min(inflated, gap)): the inflated radius is keepout_radius without a gap
            inflated = keepout_radius(separation_m, config, limits, staleness)
            yielded = (keepout_radius(separation_m, config, limits, staleness, yields=True,
                                      ts=ts) if config.stale_yield else inflated)
            of_age = by_age[age] = (inflated, yielded, staleness > 0.0)
        inflated, yielded, stale = of_age
        if config.stale_yield and stale and yielded_to:
            # a stale prediction of a UAV yielded to: its own radius, no gap
            radii.append(yielded)
        else:
            radii.append(max(floor, min(inflated, gap)))
    return np.array(radii, dtype=np.float64)


#: a fallback candidate must beat the committed backup's separation violation by this, m
BACKUP_TIE_M = 1.0


def fallback_choice(obstacle_m: Array, floor_m: Array, separation_m: Array, n_backup: int) -> int:
    """Which of the fallback candidates to fly when none is feasible: their violations of
    the obstacle keep-outs (``obstacle_m``), of every other UAV's keep-out at the floor radius
    (``floor_m``: ``separation_m + separation_margin_m`` around each prediction and sensed
    state, what the other UAV's own plan and its measured state bound) and of the keep-outs
    as inflated by staleness (``separation_m``, the floor included), m, each (C,); the first
    ``n_backup`` candidates are the committed backup's continuations.

    Ranked lexicographically: obstacle first, then the floor, then the whole separation
    violation, the backup winning ties within :data:`BACKUP_TIE_M` at both separation levels.
    The floor comes before the inflation because the inflation is a hedge on an old
    prediction, not a position: a candidate that trades a metre inside another UAV's floor
    for a metre less of some third UAV's inflated stale disc (generated seed 55: UAV 17
    between an obstacle, the real UAV 1 and UAV 16's 5-tick-old prediction grown to 108 m)
    walks into the UAV it can see to keep out of one it only guesses at."""
    chosen = 0
    for index in range(1, obstacle_m.shape[0]):
        tie = BACKUP_TIE_M if chosen < n_backup <= index else 0.0
        if obstacle_m[index] < obstacle_m[chosen] - 1e-9:
            chosen = index
        elif obstacle_m[index] <= obstacle_m[chosen] + 1e-9:
            if floor_m[index] < floor_m[chosen] - tie - 1e-9:
                chosen = index
            elif (abs(floor_m[index] - floor_m[chosen]) <= tie + 1e-9
                  and separation_m[index] < separation_m[chosen] - tie):
                chosen = index
    return chosen


def backup_continuation(backup: StoredPlanLike, tick: int, limits: LimitsConfig, side: float) -> Array:
    """The committed backup from ``tick`` on (shape (Np, 2)): the rest of its controls, then
    a loiter turn (a = 0, omega = ``side`` * omega_max) for the steps past its end."""
    horizon = backup.controls.shape[0]
    plan = np.tile(np.array([0.0, side * limits.omega_max]), (horizon, 1))
    age = tick - backup.tick
    if age < horizon:
        plan[: horizon - age] = backup.controls[age:]
    return plan


ESCAPE_NAMES = (
    "stored_plan_then_loiter_left",
    "stored_plan_then_loiter_right",
    "hard_left",
    "hard_right",
    "hard_left_slow",
    "hard_right_slow",
    "hard_left_fast",
    "hard_right_fast",
    "straight_slow",
    "straight_fast",
)

#: every name a ``safety_fallback`` event can carry: the committed backup either way, the
#: PSO's best (least violating), and the escape manoeuvres
FALLBACK_NAMES = (
    "backup_then_loiter_left", "backup_then_loiter_right", "pso_best", *ESCAPE_NAMES,
)


def escape_manoeuvres(
    horizon: int, limits: LimitsConfig, stored_tail: Array | None
) -> tuple[tuple[str, ...], Array]:
    """The fallback candidates: names and controls, shape (E, Np, 2).

    ``stored_tail`` is the rest of the stored plan from this tick (shape (n, 2), n <= Np),
    continued by a loiter turn either way; then hard turns at constant, minimum and maximum
    acceleration, and straight flight slowing down or speeding up.
    """
    a, w = limits.a_max, limits.omega_max
    names: list[str] = []
    plans: list[Array] = []
    if stored_tail is not None and stored_tail.shape[0] > 0:
        for side, name in ((1.0, ESCAPE_NAMES[0]), (-1.0, ESCAPE_NAMES[1])):
            plan = np.tile(np.array([0.0, side * w]), (horizon, 1))
            n = min(horizon, stored_tail.shape[0])
            plan[:n] = stored_tail[:n]
            names.append(name)
            plans.append(plan)
    fixed = {
        "hard_left": (0.0, w),
        "hard_right": (0.0, -w),
        "hard_left_slow": (-a, w),
        "hard_right_slow": (-a, -w),
        "hard_left_fast": (a, w),
        "hard_right_fast": (a, -w),
        "straight_slow": (-a, 0.0),
        "straight_fast": (a, 0.0),
    }
    for name, control in fixed.items():
        names.append(name)
        plans.append(np.tile(np.array(control), (horizon, 1)))
    return tuple(names), np.stack(plans)
