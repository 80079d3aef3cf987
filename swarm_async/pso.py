"""Constrained particle swarm optimisation over a box, whole swarm evaluated per call.

Box constraints (the control limits) are enforced by clamping positions (and zeroing the
velocity of a clamped coordinate), velocities are clamped to a fraction of the box width;
state constraints are the caller's penalties.
Inertia decreases linearly over the iterations. Warm start: some particles are seeded
around a given guess (the previous plan shifted by its age), the guess itself is one of
them, the rest are uniform in the box. All randomness comes from the caller's Generator:
one key per solve, then the counter-based stream of :mod:`swarm_async.pso_stream` (the
numbers the compiled kernel draws for the same key).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_async.pso_stream import (
    iteration_offset,
    noise_offset,
    normal_block,
    solve_key,
    uniform_block,
    velocities_offset,
)
from swarm_async.scenario import PsoConfig

Array = NDArray[np.float64]
Objective = Callable[[Array], Array]


@dataclass(frozen=True)
class PsoResult:
    """Best point found and what it cost to find it."""

    best: Array  # shape of one particle
    cost: float
    iterations: int
    evaluations: int  # objective values computed (particles x calls)
    history: Array  # (iterations + 1,) best cost after initialisation and each iteration


@dataclass(frozen=True)
class PsoProblem:
    """Minimise ``objective`` over the box [lower, upper] (arrays of one particle's shape)."""

    objective: Objective
    lower: Array
    upper: Array

    def __post_init__(self) -> None:
        if self.lower.shape != self.upper.shape:
            raise ValueError("PSO bounds must have the same shape")
        if np.any(self.lower > self.upper):
            raise ValueError("PSO lower bound above upper bound")

    def solve(
        self, config: PsoConfig, rng: np.random.Generator, warm_start: Array | None = None
    ) -> PsoResult:
        return solve_pso(self, config, rng, warm_start)


def solve_pso(
    problem: PsoProblem,
    config: PsoConfig,
    rng: np.random.Generator,
    warm_start: Array | None = None,
) -> PsoResult:
    """Run the constrained PSO; see module docstring."""
    lower, upper = problem.lower, problem.upper
    width = upper - lower
    n = config.particles
    shape = (n,) + lower.shape
    nd = n * int(np.prod(lower.shape))
    key = solve_key(rng)
    positions = lower + uniform_block(key, 0, shape) * width
    if warm_start is not None:
        guess = np.clip(warm_start, lower, upper)
        n_seeded = max(1, int(round(config.warm_start_fraction * n)))
        normals = normal_block(key, noise_offset(nd), (n_seeded,) + lower.shape)
        noise = (config.warm_start_spread * normals) * width
        positions[:n_seeded] = np.clip(guess + noise, lower, upper)
        positions[0] = guess
    v_max = config.velocity_fraction * width
    velocities = (uniform_block(key, velocities_offset(nd), shape) * 2.0 - 1.0) * v_max

    costs = problem.objective(positions)
    evaluations = n
    personal_best = positions.copy()
    personal_cost = costs.copy()
    g = int(np.argmin(personal_cost))
    global_best = personal_best[g].copy()
    global_cost = float(personal_cost[g])
    history = [global_cost]

    iterations = config.iterations
    for it in range(iterations):
        frac = it / max(1, iterations - 1)
        inertia = config.inertia_start + (config.inertia_end - config.inertia_start) * frac
        r1 = uniform_block(key, iteration_offset(nd, it, 0), shape)
        r2 = uniform_block(key, iteration_offset(nd, it, 1), shape)
        velocities = (
            inertia * velocities
            + config.c1 * r1 * (personal_best - positions)
            + config.c2 * r2 * (global_best - positions)
        )
        np.clip(velocities, -v_max, v_max, out=velocities)
        positions = positions + velocities
        np.clip(positions, lower, upper, out=positions)
        # absorbing walls: a clamped coordinate stops there, else it stays pinned to the bound
        velocities[(positions <= lower) | (positions >= upper)] = 0.0
        costs = problem.objective(positions)
        evaluations += n
        improved = costs < personal_cost
        personal_best[improved] = positions[improved]
        personal_cost[improved] = costs[improved]
        g = int(np.argmin(personal_cost))
        if personal_cost[g] < global_cost:
            global_cost = float(personal_cost[g])
            global_best = personal_best[g].copy()
        history.append(global_cost)

    return PsoResult(
        best=global_best,
        cost=global_cost,
        iterations=iterations,
        evaluations=evaluations,
        history=np.asarray(history),
    )
