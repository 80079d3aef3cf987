"""Sensing noise: what a UAV measures of its own state (m, m/s, rad).

``measured = true + (e_x sigma_p, e_y sigma_p, e_v sigma_v, e_theta sigma_theta)`` with
independent standard normals ``e``, four per UAV per tick in (x, y, v, theta) order from
the world's sensing generator; the world integrates and logs the true state, the UAV
plans from the measured one.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["SensingNoise"]


class SensingNoise:
    """Seeded white measurement noise with the given standard deviations."""

    def __init__(self, position_std_m: float, speed_std_mps: float, heading_std_rad: float,
                 rng: np.random.Generator) -> None:
        std = np.array([position_std_m, position_std_m, speed_std_mps, heading_std_rad], dtype=float)
        if not np.all(np.isfinite(std) & (std >= 0)):
            raise ValueError(f"SensingNoise standard deviations must be finite and >= 0, got {std}")
        self.std = std
        self.rng = rng

    def measure(self, states: NDArray[np.float64]) -> NDArray[np.float64]:
        """Noisy copies of ``states`` (n, 4): one draw of (n, 4) normals per call."""
        x = np.asarray(states, dtype=float)
        return np.asarray(x + self.std * self.rng.standard_normal(x.shape), dtype=float)
