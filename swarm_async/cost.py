"""The local finite-horizon optimal control problem (FHOCP) of one UAV and its cost.

The running function follows DESIGN.md section 2: distance keeping (F_i1), angle keeping
(F_i2, wrap-safe 2(1 - cos)), tracking of the point S* behind the virtual target (F_i3,
tracker only), speed regulation, heading alignment, control effort, speed-band penalty,
inter-UAV separation and obstacle penalties. Everything is evaluated for a whole swarm of
candidate control sequences at once: shapes (P, Np, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_async.model import THETA, V, rollout
from swarm_async.scenario import LimitsConfig, WeightsConfig

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LocalProblem:
    """Everything UAV i needs to score a candidate plan over its horizon.

    Times: index k = 0..Np-1 of every horizon array is time t + (k+1) Ts.
    """

    state: Array  # (4,) current state
    ts: float  # s
    limits: LimitsConfig
    weights: WeightsConfig
    v_cruise: float  # m/s
    separation: float  # d_safe, m
    neighbour_positions: Array  # (J, Np, 2) aligned predictions of the neighbours
    desired_distances: Array  # (J,) m
    desired_bearings: Array  # (J,) rad, bearing of p_j - p_i from psi, CCW
    reference_headings: Array  # (Np,) psi_k at the virtual target, rad
    tracking_points: Array | None  # (Np, 2) p_T,k - S* t_k for the tracker, else None
    obstacle_centers: Array  # (O, 2)
    obstacle_radii: Array  # (O,) radius below which the obstacle penalty acts, m
    traffic_positions: Array | None = None  # (K, Np, 2) sensed non-neighbour UAVs, separation only
    previous_control: Array | None = None  # (2,) control applied at the previous tick
    obstacle_lookahead_steps: int = 0  # steps of Ts the end state is coasted for the obstacle penalty
    # hard constraints of the safety layer (swarm_async.safety), read by the compiled kernel;
    # None / False in soft mode
    obstacle_keepout_radii: Array | None = None  # (O,) no plan point inside, m
    keepout_positions: Array | None = None  # (M, Np, 2) other UAVs, kept keepout_radii away
    keepout_radii: Array | None = None  # (M,) m
    keepout_step_floors: Array | None = None  # (Np,) no keepout radius below this at step k, m
    terminal_loiter: bool = False  # the plan must end where a loiter circle is clear
    # the rollout holds the speed in [v_min, v_max] after every step, as the world's plant
    # does (hard mode: a plan is what the UAV flies, so the backup and the loiter are real)
    speed_saturation: bool = False

    @property
    def horizon(self) -> int:
        return int(self.reference_headings.shape[0])

    @property
    def control_bounds(self) -> tuple[Array, Array]:
        high = np.array([self.limits.a_max, self.limits.omega_max])
        return -high, high


def stage_costs(problem: LocalProblem, controls: Array) -> Array:
    """Running cost per horizon step, shape (P, Np), for controls of shape (P, Np, 2)."""
    w = problem.weights
    lim = problem.limits
    band = (lim.v_min, lim.v_max) if problem.speed_saturation else None
    states = rollout(problem.state, controls, problem.ts, band)  # (P, Np, 4)
    pos = states[..., :2]
    speed = states[..., V]
    heading = states[..., THETA]
    psi = problem.reference_headings[None, :]
    cost = np.zeros(states.shape[:-1])

    if problem.neighbour_positions.shape[0]:
        rel = problem.neighbour_positions[None, :, :, :] - pos[:, None, :, :]  # (P, J, Np, 2)
        dist = np.hypot(rel[..., 0], rel[..., 1])  # (P, J, Np)
        d_ref = problem.desired_distances[None, :, None]
        cost += w.distance * np.sum((dist - d_ref) ** 2, axis=1)
        ref_angle = psi[:, None, :] + problem.desired_bearings[None, :, None]  # (1, J, Np)
        cos_err = (rel[..., 0] * np.cos(ref_angle) + rel[..., 1] * np.sin(ref_angle)) / (
            np.maximum(dist, 1e-6)
        )
        cost += w.angle * np.sum(2.0 * (1.0 - cos_err), axis=1)
        intrusion = np.maximum(0.0, problem.separation - dist)
        cost += w.separation * np.sum(intrusion**2, axis=1)

    if problem.traffic_positions is not None and problem.traffic_positions.shape[0]:
        rel_t = problem.traffic_positions[None, :, :, :] - pos[:, None, :, :]
        dist_t = np.hypot(rel_t[..., 0], rel_t[..., 1])
        intrusion_t = np.maximum(0.0, problem.separation - dist_t)
        cost += w.separation * np.sum(intrusion_t**2, axis=1)

    if problem.tracking_points is not None:
        err = pos - problem.tracking_points[None, :, :]
        cost += w.tracking * np.sum(err**2, axis=-1)

    cost += w.speed * (speed - problem.v_cruise) ** 2
    cost += w.heading * 2.0 * (1.0 - np.cos(heading - psi))
    cost += w.effort * (
        (controls[..., 0] / lim.a_max) ** 2 + (controls[..., 1] / lim.omega_max) ** 2
    )
    if w.smoothness:
        previous = (
            np.zeros(2) if problem.previous_control is None else problem.previous_control
        )
        earlier = np.concatenate(
            [np.broadcast_to(previous, controls.shape[:-2] + (1, 2)), controls[..., :-1, :]],
            axis=-2,
        )
        step = controls - earlier
        cost += w.smoothness * ((step[..., 0] / lim.a_max) ** 2 + (step[..., 1] / lim.omega_max) ** 2)
    outside = np.maximum(0.0, lim.v_min - speed) + np.maximum(0.0, speed - lim.v_max)
    cost += w.speed_band * outside**2

    if problem.obstacle_centers.shape[0]:
        cost += w.obstacle * obstacle_intrusion(problem, pos)
        if problem.obstacle_lookahead_steps:
            # beyond the horizon: coast the end state at constant speed and heading, so a plan
            # that ends headed into an obstacle, too late to turn away, pays for it now
            end = states[:, -1, :]  # (P, 4)
            tau = problem.ts * np.arange(1, problem.obstacle_lookahead_steps + 1)  # (K,) s
            direction = np.stack([np.cos(end[:, THETA]), np.sin(end[:, THETA])], axis=-1)
            coast = end[:, None, :2] + (end[:, V, None] * tau)[..., None] * direction[:, None, :]
            cost[:, -1] += w.obstacle * obstacle_intrusion(problem, coast).sum(axis=-1)
    return cost


def obstacle_intrusion(problem: LocalProblem, points: Array) -> Array:
    """Sum over obstacles of max(0, radius - |p - O|)^2 for points (P, K, 2); shape (P, K), m^2."""
    rel = points[:, None, :, :] - problem.obstacle_centers[None, :, None, :]
    dist = np.hypot(rel[..., 0], rel[..., 1])  # (P, O, K)
    intrusion = np.maximum(0.0, problem.obstacle_radii[None, :, None] - dist)
    total: Array = np.sum(intrusion**2, axis=1)
    return total


def plan_cost(problem: LocalProblem, controls: Array) -> Array:
    """Total FHOCP cost J for each candidate plan, shape (P,)."""
    total: Array = stage_costs(problem, controls).sum(axis=-1)
    return total
