"""Objects of the scheme built from a validated scenario: path, obstacles, seeds, states."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from swarm_async.model import euler_step
from swarm_async.tick_math import rk4_step
from swarm_async.paths import VirtualPath
from swarm_async.scenario import Scenario, UavConfig
from swarm_async.vtg import GuidanceParams

# spawn keys separate the independent random streams drawn from the scenario seed
AGENT_STREAM = 1
WORLD_STREAM = 2
RADIO_STREAM = 3  # the world's shadowing ([network.radio])
WIND_STREAM = 4  # the world's turbulence ([world.wind])
SENSING_STREAM = 5  # the world's sensing noise ([world.sensing])


def nominal_path(scenario: Scenario) -> VirtualPath:
    """The virtual trajectory without obstacle detours."""
    pieces: list[tuple[str, float] | tuple[str, float, float]] = []
    for seg in scenario.vtg.segments:
        if seg.kind == "line":
            pieces.append(("line", seg.length_m))
        else:
            pieces.append(("arc", seg.radius_m, math.radians(seg.angle_deg)))
    return VirtualPath.from_pieces(
        scenario.vtg.start_m, math.radians(scenario.vtg.start_heading_deg), pieces
    )


def _state_at_start(u: UavConfig) -> NDArray[np.float64]:
    """``u``'s state [x, y, v, psi] at tick 0 (m, m, m/s, rad)."""
    return np.array([u.position_m[0], u.position_m[1], u.speed_mps, u.heading_rad])


def initial_states(scenario: Scenario) -> dict[int, NDArray[np.float64]]:
    """Every UAV's state at tick 0, by id."""
    return {u.id: _state_at_start(u) for u in scenario.uavs}


def initial_state(scenario: Scenario, uav: int) -> NDArray[np.float64]:
    """UAV ``uav``'s entry of :func:`initial_states` (KeyError if it is not in the scenario)."""
    for u in scenario.uavs:
        if u.id == uav:
            return _state_at_start(u)
    raise KeyError(uav)


def guidance_params(scenario: Scenario) -> GuidanceParams:
    lim = scenario.mpc.limits
    return GuidanceParams(
        scenario.vtg.t_h_line_s, scenario.vtg.t_h_arc_s, scenario.vtg.k_v, lim.v_min, lim.v_max
    )


def agent_rng(scenario: Scenario, uav: int) -> np.random.Generator:
    """The seeded generator of one UAV's optimiser."""
    return np.random.default_rng(
        np.random.SeedSequence(scenario.run.seed, spawn_key=(AGENT_STREAM, uav))
    )


def world_rng(scenario: Scenario, stream: int = WORLD_STREAM) -> np.random.Generator:
    """A seeded generator of the world: its dynamics noise (default) or ``stream``."""
    return np.random.default_rng(np.random.SeedSequence(scenario.run.seed, spawn_key=(stream,)))


def detection_range(scenario: Scenario, uav: int) -> float:
    for u in scenario.uavs:
        if u.id == uav and u.detection_range_m is not None:
            return u.detection_range_m
    return scenario.obstacles.detection_range_m


def advance_true_state(
    scenario: Scenario,
    state: NDArray[np.float64],
    control: NDArray[np.float64],
    rng: np.random.Generator,
    wind_mps: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """The world's integration of one tick: clamp the control, add the configured
    disturbance, integrate (RK4 by default), drift by the wind ``wind_mps`` (x, y, m/s,
    constant over the tick: ``+ wind Ts`` to the position), saturate the speed to
    [v_min, v_max]."""
    lim = scenario.mpc.limits
    wcfg = scenario.world
    # numpy.clip's arithmetic on the two numbers (NaN kept), without its arrays
    a, omega = np.asarray(control, dtype=np.float64).tolist()
    u = np.array([min(max(a, -lim.a_max), lim.a_max),
                  min(max(omega, -lim.omega_max), lim.omega_max)])
    if wcfg.accel_noise_std > 0 or wcfg.turn_noise_std > 0:
        u = u + rng.normal(0.0, [wcfg.accel_noise_std, wcfg.turn_noise_std])
    ts = scenario.run.ts_s
    if wcfg.integrator == "rk4":  # model.integrate_exact's RK4, compiled
        nxt = rk4_step(np.asarray(state, dtype=np.float64), np.asarray(u, dtype=np.float64), ts, 4)
    else:
        nxt = euler_step(state, u, ts)
    if wind_mps is not None:
        nxt[:2] += ts * np.asarray(wind_mps, dtype=float)
    nxt[2] = min(max(float(nxt[2]), lim.v_min), lim.v_max)  # numpy.clip's, on one number
    return nxt
