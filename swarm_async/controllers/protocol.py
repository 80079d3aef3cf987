"""What a UAV's controller receives each tick and returns (docs/api.md#controller-plug-ins).

A controller plug-in is a :class:`Controller`: each tick on which one of its trigger
conditions fires it gets a :class:`ControlInput` (the UAV's measured state, its neighbours'
predictions aligned to this tick with their age, the virtual target over the horizon, the
obstacles it knows, the sensed traffic, the limits and safety settings) and returns a
:class:`ControlOutput`, the control sequence over the horizon: its first control is flown
now, the states it predicts (rolled out by the same Euler model) are published to the
neighbours, and the rest is flown on the ticks no condition fires. Pure numpy; units SI
(m, s, rad, m/s, m/s², rad/s).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from swarm_async.kernel import KernelProblem, evaluate_plans
from swarm_async.model import rollout
from swarm_async.scenario import LimitsConfig, Obstacle, SafetyConfig, Scenario

Array = NDArray[np.float64]


@dataclass(frozen=True)
class NeighbourView:
    """A formation neighbour as this UAV knows it: its newest received prediction, made
    ``age_ticks`` ticks ago, shifted to now."""

    uav: int
    age_ticks: int
    states: Array  # (Np + 1, 4) px, py, v, theta at ticks tick .. tick + Np (extrapolated past its horizon)
    distance_m: float  # desired distance d_ij
    bearing_rad: float  # desired bearing of p_j - p_i from the reference heading, CCW


@dataclass(frozen=True)
class TargetView:
    """The virtual target over the horizon (this UAV's view; the tracker's is authoritative)."""

    s_m: float  # arc length of the target now
    speed_mps: float  # V_T (the tracker's guidance law applied this tick)
    positions: Array  # (Np, 2) at ticks tick + 1 .. tick + Np
    headings: Array  # (Np,) the reference heading psi there, rad
    tracking_points: Array | None  # (Np, 2) the point S* behind the target (tracker only)
    is_tracker: bool


@dataclass(frozen=True)
class ControlInput:
    """Everything a controller may use at tick ``tick`` (see the module docstring)."""

    uav: int
    tick: int
    ts_s: float
    horizon: int
    state: Array  # (4,) measured px, py, v, theta
    neighbours: Mapping[int, NeighbourView]
    target: TargetView
    obstacles: tuple[Obstacle, ...]
    traffic: Mapping[int, Array]  # sensed UAVs that are no (live) neighbours: state (4,)
    limits: LimitsConfig
    safety: SafetyConfig
    separation_m: float
    fired: tuple[str, ...]  # the trigger conditions that fired ("init" on the first solve)
    previous_plan: Array | None  # (Np, 2) the stored plan shifted by its age, or None
    rng: np.random.Generator  # this UAV's seeded generator (the run's only randomness)
    problem: KernelProblem  # the VTG-DMPC FHOCP of this tick, hard constraints included

    def violation(self, controls: Array) -> float:
        """The hard constraints of ``safety.mode = "hard"`` on a plan (Np, 2), m (0: it
        keeps every one): obstacle keep-out (weighted x100), separation from every known
        UAV's predicted positions inflated by their staleness, the terminal loiter circle.
        In soft mode there are none and this is 0."""
        return float(evaluate_plans(self.problem, np.asarray(controls, dtype=float)[None])[2][0])

    def cost(self, controls: Array) -> float:
        """The VTG-DMPC running cost of a plan (Np, 2) (docs/scenario.md, the cost)."""
        return float(evaluate_plans(self.problem, np.asarray(controls, dtype=float)[None])[1][0])

    def rollout(self, controls: Array) -> Array:
        """The states (Np + 1, 4) a plan (Np, 2) leads to from :attr:`state` (Euler at Ts)."""
        return np.vstack([self.state, rollout(self.state, np.asarray(controls, dtype=float),
                                              self.ts_s)])


@dataclass(frozen=True)
class ControlOutput:
    """The plan: ``controls`` (Np, 2) = (a, omega) per tick from now; ``controls[0]`` is
    flown now. Values outside the control box are clipped to it."""

    controls: Array


class Controller(Protocol):
    """A UAV's controller. ``triggers``: the conditions (E1..E8, docs/scenario.md) on which
    it is asked for a new plan, None for the scenario's ``[trigger] conditions``; ``("E1",)``
    asks every tick."""

    @property
    def triggers(self) -> tuple[str, ...] | None: ...

    def plan(self, inp: ControlInput) -> ControlOutput: ...


@dataclass(frozen=True)
class ControllerSetup:
    """What a controller factory is given, once per UAV at start-up: the UAV, the whole
    scenario and ``[controller] options``."""

    uav: int
    scenario: Scenario
    options: Mapping[str, Any]


#: builds one UAV's controller
ControllerFactory = Callable[[ControllerSetup], Controller]
