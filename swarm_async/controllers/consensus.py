"""The baseline controller ``consensus_pd``: distance-based formation consensus with a PD
tracker, for the comparison floor (docs/results.md) and as the protocol's worked example.

Each UAV i steers towards the consensus of the places its neighbours ask it to be,
p_i* = mean_j (p_j - d_ij [cos(psi + phi_ij), sin(psi + phi_ij)]) (phi_ij the desired bearing
of p_j - p_i, psi the reference heading); the tracker steers towards the point S* behind the
virtual target instead. The PD law on the plane,

    v* = V_T [cos psi, sin psi] + k_p (p_i* - p_i) + k_d (mean_j v_j - v_i)
         + repulsion from UAVs closer than 1.5 separation_m and obstacles inside R + dR,

gives a desired velocity vector; its norm (clipped to [v_min, v_max]) and direction become
a = k_speed (|v*| - v), omega = k_heading wrap(angle(v*) - theta), clipped to the limits.
It is re-evaluated every tick (trigger E1) and rolled out over the horizon against the
neighbours' aligned predictions, so the plan published is what it will do. No optimiser, no
hard constraints: the survival verdict judges it like every controller.

Options (``[controller] options``): ``k_p`` (1/s, 0.1), ``k_d`` (–, 0.5), ``k_speed``
(1/s, 0.5), ``k_heading`` (1/s, 1.0), ``k_repulse`` (m/s per m, 0.5).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_async.controllers.protocol import (
    Array,
    ControlInput,
    ControlOutput,
    ControllerSetup,
)
from swarm_async.model import wrap_angle


def _gain(options: Mapping[str, Any], name: str, default: float) -> float:
    value = options.get(name, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0:
        raise ValueError(f"controller.options.{name}: a number >= 0 expected, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ConsensusPd:
    """Distance-based consensus with a PD tracker (see the module docstring)."""

    k_p: float = 0.1
    k_d: float = 0.5
    k_speed: float = 0.5
    k_heading: float = 1.0
    k_repulse: float = 0.5
    triggers: tuple[str, ...] | None = ("E1",)

    KNOWN_OPTIONS = ("k_p", "k_d", "k_speed", "k_heading", "k_repulse")

    @classmethod
    def factory(cls, setup: ControllerSetup) -> ConsensusPd:
        unknown = sorted(set(setup.options) - set(cls.KNOWN_OPTIONS))
        if unknown:
            raise ValueError(f"controller.options: unknown option(s) {unknown} of consensus_pd; "
                             f"known: {list(cls.KNOWN_OPTIONS)}")
        o = setup.options
        return cls(_gain(o, "k_p", cls.k_p), _gain(o, "k_d", cls.k_d),
                   _gain(o, "k_speed", cls.k_speed), _gain(o, "k_heading", cls.k_heading),
                   _gain(o, "k_repulse", cls.k_repulse))

    def plan(self, inp: ControlInput) -> ControlOutput:
        lim, ts = inp.limits, inp.ts_s
        state = inp.state.copy()
        controls = np.zeros((inp.horizon, 2))
        keep = 1.5 * inp.separation_m
        for k in range(inp.horizon):
            here, speed, heading = state[:2], float(state[2]), float(state[3])
            velocity = speed * np.array([math.cos(heading), math.sin(heading)])
            psi = float(inp.target.headings[k])
            along = np.array([math.cos(psi), math.sin(psi)])
            wish = inp.target.speed_mps * along
            others = [n.states[k] for n in inp.neighbours.values()]
            if inp.target.tracking_points is not None:
                # the point S* behind the target, now (the array holds it one step ahead)
                goal = inp.target.tracking_points[k] - inp.target.speed_mps * ts * along
                wish = wish + self.k_p * (goal - here)
            elif inp.neighbours:
                places = [n.states[k, :2] - n.distance_m * np.array(
                    [math.cos(psi + n.bearing_rad), math.sin(psi + n.bearing_rad)])
                    for n in inp.neighbours.values()]
                wish = wish + self.k_p * (np.mean(places, axis=0) - here)
            if others:
                mates = np.mean([s[2] * np.array([math.cos(s[3]), math.sin(s[3])])
                                 for s in others], axis=0)
                wish = wish + self.k_d * (mates - velocity)
            wish = wish + self._repulsion(inp, k, here, keep)
            norm = float(np.hypot(*wish))
            want_speed = min(max(norm, lim.v_min), lim.v_max)
            want_heading = math.atan2(wish[1], wish[0]) if norm > 1e-9 else heading
            accel = float(np.clip(self.k_speed * (want_speed - speed), -lim.a_max, lim.a_max))
            turn = float(np.clip(self.k_heading * float(wrap_angle(want_heading - heading)),
                                 -lim.omega_max, lim.omega_max))
            controls[k] = accel, turn
            # Euler, as the model: the position moves with the speed and heading of the step start
            state = np.array([here[0] + ts * velocity[0], here[1] + ts * velocity[1],
                              speed + ts * accel, heading + ts * turn])
        return ControlOutput(controls)

    def _repulsion(self, inp: ControlInput, k: int, here: Array, keep: float) -> Array:
        """Push away from UAVs closer than ``keep`` and obstacles inside R + dR, m/s."""
        push = np.zeros(2)
        points = [n.states[k, :2] for n in inp.neighbours.values()]
        points += [t[:2] + k * inp.ts_s * t[2] * np.array([math.cos(t[3]), math.sin(t[3])])
                   for t in inp.traffic.values()]
        discs = [(p, keep) for p in points]
        discs += [(np.asarray(o.center_m), o.radius_m + o.safe_distance_m) for o in inp.obstacles]
        for centre, radius in discs:
            away = here - centre
            dist = float(np.hypot(*away))
            if 1e-9 < dist < radius:
                push += self.k_repulse * (radius - dist) * away / dist
        return push
