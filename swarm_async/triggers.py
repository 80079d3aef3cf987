"""Event-trigger conditions E1-E8 as small pure predicates, composed from the scenario.

At each update instant UAV i re-solves only if a configured condition fires; otherwise it
applies the next control of its stored plan. :meth:`TriggerSet.evaluate` reports which
conditions fired (all of them are evaluated, so the log says every reason).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from swarm_async.model import PX, PY, THETA, V, wrap_angle
from swarm_async.scenario import TriggerConfig

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TriggerContext:
    """What the predicates look at, at tick ``tick``.

    ``stored_plan_age`` is k - k_last (None before the first solve, which always fires).
    ``predicted_state`` is x_hat_i(k | k_last) from the stored plan (None if used up).
    ``distance_errors`` are | |p_i - p_j| - d_ij | per neighbour, m (current aligned).
    ``stored_plan_cost_now`` re-evaluates the remaining stored plan with the newest
    neighbour predictions; ``stored_plan_cost_then`` is the same steps' cost at solve time.
    """

    tick: int
    state: Array
    stored_plan_age: int | None
    predicted_state: Array | None
    distance_errors: Array
    stored_plan_cost_now: float | None
    stored_plan_cost_then: float | None
    new_obstacle: bool = False
    tracker_changed: bool = False
    stored_plan_violation: float | None = None  # hard-constraint violation of the rest, m


def state_error(state: Array, predicted: Array, speed_weight: float, heading_weight: float) -> float:
    """Weighted predictive state error, m: sqrt(|dp|^2 + (w_v dv)^2 + (w_theta dtheta)^2)."""
    dp = np.hypot(state[PX] - predicted[PX], state[PY] - predicted[PY])
    dv = speed_weight * (state[V] - predicted[V])
    dth = heading_weight * float(wrap_angle(state[THETA] - predicted[THETA]))
    return math.sqrt(dp**2 + dv**2 + dth**2)  # numpy.sqrt's (IEEE sqrt), on one number


def e1_every_instant(ctx: TriggerContext, cfg: TriggerConfig, n_max: int) -> bool:
    return True


def e2_state_error(ctx: TriggerContext, cfg: TriggerConfig, n_max: int) -> bool:
    if ctx.predicted_state is None:
        return False
    err = state_error(
        ctx.state,
        ctx.predicted_state,
        cfg.state_error_speed_weight_s,
        cfg.state_error_heading_weight_m,
    )
    return err > cfg.eps_x_m


def e3_distance_error(ctx: TriggerContext, cfg: TriggerConfig, n_max: int) -> bool:
    # numpy.max's verdict on a few numbers in Python: a NaN among them makes the maximum NaN,
    # which exceeds nothing
    errors = ctx.distance_errors.tolist()
    return (bool(errors) and all(e == e for e in errors)
            and max(errors) > cfg.eps_p_m)


def e4_cost_growth(ctx: TriggerContext, cfg: TriggerConfig, n_max: int) -> bool:
    if ctx.stored_plan_cost_now is None or ctx.stored_plan_cost_then is None:
        return False
    return ctx.stored_plan_cost_now > cfg.rho * ctx.stored_plan_cost_then + cfg.cost_floor


def e5_plan_used_up(ctx: TriggerContext, cfg: TriggerConfig, n_max: int) -> bool:
    return ctx.stored_plan_age is not None and ctx.stored_plan_age >= n_max


def e6_new_obstacle(ctx: TriggerContext, cfg: TriggerConfig, n_max: int) -> bool:
    return ctx.new_obstacle


def e7_tracker_changed(ctx: TriggerContext, cfg: TriggerConfig, n_max: int) -> bool:
    return ctx.tracker_changed


def e8_stored_plan_unsafe(ctx: TriggerContext, cfg: TriggerConfig, n_max: int) -> bool:
    return ctx.stored_plan_violation is not None and ctx.stored_plan_violation > 0.0


PREDICATES = {
    "E1": e1_every_instant,
    "E2": e2_state_error,
    "E3": e3_distance_error,
    "E4": e4_cost_growth,
    "E5": e5_plan_used_up,
    "E6": e6_new_obstacle,
    "E7": e7_tracker_changed,
    "E8": e8_stored_plan_unsafe,
}


@dataclass(frozen=True)
class TriggerSet:
    """The configured conditions; ``evaluate`` returns the names of those that fired."""

    config: TriggerConfig
    n_max: int
    safety_check: bool = False  # hard safety mode: E8 is always evaluated

    @cached_property
    def names(self) -> tuple[str, ...]:
        names = tuple(self.config.conditions)
        if self.safety_check and "E8" not in names:
            names += ("E8",)
        return names

    @cached_property
    def _predicates(self) -> tuple[tuple[str, Callable[[TriggerContext, TriggerConfig, int], bool]], ...]:
        """(name, predicate) of every condition evaluated, in order (looked up once)."""
        return tuple((n, PREDICATES[n]) for n in self.names)

    def evaluate(self, ctx: TriggerContext) -> tuple[str, ...]:
        config, n_max = self.config, self.n_max
        fired = tuple([n for n, predicate in self._predicates if predicate(ctx, config, n_max)])
        if ctx.stored_plan_age is None and not fired:
            return ("init",)  # no plan yet: the first instant always solves
        return fired
