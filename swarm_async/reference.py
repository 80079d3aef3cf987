"""A plain synchronous reference loop: the scheme end to end without agents or a network.

Every UAV decides at tick k from its neighbours' predictions published at tick k-1 (the
one-step delay of a distributed scheme with simultaneous solves), the default tracker
keeps the virtual target, and the world integrates. Used to check the core before the
asyncio layer and as a baseline for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_async.build import (
    advance_true_state,
    agent_rng,
    guidance_params,
    initial_states,
    nominal_path,
    world_rng,
)
from swarm_async.controller import LocalController, NeighbourPrediction, Observation
from swarm_async.metrics import FormationMetrics, formation_metrics
from swarm_async.scenario import Scenario
from swarm_async.vtg import initial_target

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ReferenceResult:
    """Per-tick arrays of a reference run (T ticks) and its formation metrics."""

    times: Array  # (T,) s
    states: dict[int, Array]  # uav -> (T, 4)
    controls: dict[int, Array]  # uav -> (T, 2)
    solved: dict[int, Array]  # uav -> (T,) bool
    fired: dict[int, list[tuple[str, ...]]]
    target_s: Array  # (T,)
    target_speed: Array  # (T,)
    reference_heading: Array  # (T,) psi at the virtual target
    metrics: FormationMetrics

    @property
    def solves(self) -> dict[int, int]:
        return {i: int(v.sum()) for i, v in self.solved.items()}


def run_reference(scenario: Scenario, ticks: int | None = None) -> ReferenceResult:
    """Run ``scenario`` synchronously for ``ticks`` ticks (default: its duration)."""
    n_ticks = scenario.run.ticks if ticks is None else ticks
    ts = scenario.run.ts_s
    ids = scenario.uav_ids
    path = nominal_path(scenario)
    controllers = {i: LocalController(i, scenario, agent_rng(scenario, i)) for i in ids}
    neighbours = {i: scenario.neighbours(i) for i in ids}
    states = initial_states(scenario)
    tracker = scenario.vtg.default_tracker
    target = initial_target(
        path, states[tracker][:2], float(states[tracker][2]), guidance_params(scenario)
    )
    rng = world_rng(scenario)
    published: dict[int, NeighbourPrediction] = {}
    log_states = {i: np.zeros((n_ticks, 4)) for i in ids}
    log_controls = {i: np.zeros((n_ticks, 2)) for i in ids}
    log_solved = {i: np.zeros(n_ticks, dtype=bool) for i in ids}
    log_fired: dict[int, list[tuple[str, ...]]] = {i: [] for i in ids}
    target_s = np.zeros(n_ticks)
    target_speed = np.zeros(n_ticks)
    for k in range(n_ticks):
        decisions = {}
        for i in ids:
            obs = Observation(
                tick=k,
                state=states[i],
                neighbours={j: published[j] for j in neighbours[i] if j in published},
                path=path,
                target=target,
                is_tracker=i == tracker,
            )
            decisions[i] = controllers[i].decide(obs)
        target_s[k] = target.s
        target_speed[k] = decisions[tracker].next_target.speed
        for i, d in decisions.items():
            log_states[i][k] = states[i]
            log_controls[i][k] = d.control
            log_solved[i][k] = d.solved
            log_fired[i].append(d.fired)
            published[i] = NeighbourPrediction(i, k, d.predicted_states)
            states[i] = advance_true_state(scenario, states[i], d.control, rng)
        target = decisions[tracker].next_target
    times = np.asarray(ts * np.arange(n_ticks), dtype=np.float64)
    psi = path.heading(target_s)
    metrics = formation_metrics(
        times,
        {i: s[:, :2] for i, s in log_states.items()},
        psi,
        scenario.formation.edges,
        scenario.formation.settle_threshold_m,
        scenario.formation.settle_hold_s,
    )
    return ReferenceResult(
        times, log_states, log_controls, log_solved, log_fired, target_s, target_speed, psi, metrics
    )
