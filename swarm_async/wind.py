"""Wind on the world's dynamics: a steady wind plus seeded Dryden-style turbulence.

Units: m, s, m/s. The wind is a ground-frame velocity ``w`` (m/s, x east, y north) that
the world adds to each UAV's ground velocity: ``p' = v (cos theta, sin theta) + w`` (the
state's ``v`` and ``theta`` are airspeed and heading). The MPC's model does not know it.

``w = W (cos psi_w, sin psi_w) + R(psi_w) (u_g, v_g)``: ``W`` the steady speed toward the
direction ``psi_w`` (CCW from east), ``(u_g, v_g)`` the gusts along and across it, one
independent pair per UAV. Each gust component is the Dryden longitudinal form of
MIL-F-8785C, ``H(s) = sigma sqrt(2 L / (pi V)) / (1 + (L / V) s)`` (white noise through a
first-order filter), discretised exactly at the world's step ``dt``:

    g_{k+1} = a g_k + sigma sqrt(1 - a^2) e_k,   a = exp(-V dt / L),   e_k ~ N(0, 1),

so each component is stationary with std ``sigma`` and autocorrelation
``exp(-V |lag| / L)`` (the lateral component uses the same first-order form; the
specification's second-order lateral filter is not modelled). Low-altitude scales
(MIL-F-8785C, MIL-HDBK-1797; ``h`` in feet, 10 <= h <= 1000):

    L_u = L_v = h / (0.177 + 0.000823 h)^1.2 ft,
    sigma_w = 0.1 W20,   sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,

``W20`` the wind speed at 20 ft (6.1 m): 7.7 m/s (15 kt) light, 15.4 m/s (30 kt) moderate,
23.1 m/s (45 kt) severe. ``V`` is the UAV's airspeed (at least 1 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["DrydenScales", "WindField", "dryden_low_altitude"]

FEET = 0.3048  # m per ft


@dataclass(frozen=True)
class DrydenScales:
    """Turbulence scale lengths (m) and intensities (m/s) along and across the wind."""

    length_m: float
    sigma_mps: float


def dryden_low_altitude(altitude_m: float, w20_mps: float) -> DrydenScales:
    """MIL-F-8785C low-altitude scales of the horizontal gusts at ``altitude_m`` (clamped
    to 10..1000 ft) for the wind ``w20_mps`` at 20 ft."""
    h = min(max(altitude_m / FEET, 10.0), 1000.0)
    base = 0.177 + 0.000823 * h
    length_m = h / base**1.2 * FEET
    sigma = 0.1 * w20_mps / base**0.4
    return DrydenScales(length_m=length_m, sigma_mps=sigma)


class WindField:
    """The wind met by ``n`` UAVs, step by step (:meth:`step`), from ``rng``.

    Draws ``2 n`` standard normals per step (UAV order, along then across), none when the
    turbulence intensity is 0. Starts from the stationary law of the gusts."""

    def __init__(self, n: int, *, speed_mps: float, direction_deg: float, w20_mps: float,
                 altitude_m: float, dt_s: float, rng: np.random.Generator) -> None:
        if not (speed_mps >= 0 and w20_mps >= 0 and altitude_m > 0 and dt_s > 0):
            raise ValueError("WindField needs speed_mps >= 0, w20_mps >= 0, altitude_m > 0, dt_s > 0")
        psi = math.radians(direction_deg)
        self.n = n
        self.dt_s = float(dt_s)
        self.rng = rng
        self.axes = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
        self.steady = float(speed_mps) * self.axes[:, 0]
        self.scales = dryden_low_altitude(altitude_m, w20_mps)
        self.turbulent = self.scales.sigma_mps > 0
        self.gusts = (self.scales.sigma_mps * rng.standard_normal((n, 2))
                      if self.turbulent else np.zeros((n, 2)))

    def current(self) -> NDArray[np.float64]:
        """The wind at each UAV now, (n, 2) m/s in the ground frame."""
        return np.asarray(self.steady[None, :] + self.gusts @ self.axes.T, dtype=float)

    def step(self, airspeeds_mps: ArrayLike) -> None:
        """Advance the gusts one step; ``airspeeds_mps`` (n,) sets each filter's pole."""
        if not self.turbulent:
            return
        v = np.maximum(np.asarray(airspeeds_mps, dtype=float).reshape(self.n), 1.0)
        a = np.exp(-v * self.dt_s / self.scales.length_m)[:, None]
        e = self.rng.standard_normal((self.n, 2))
        self.gusts = a * self.gusts + self.scales.sigma_mps * np.sqrt(1.0 - a * a) * e
