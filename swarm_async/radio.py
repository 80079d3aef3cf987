"""A radio link model for the UAV-UAV network: numpy functions, no I/O.

Received power and the chance that one message is lost, per directed link, from the two
UAVs' positions (docs/scenario.md, ``[network.radio]``):

* log-distance path loss (ns-3 ``LogDistancePropagationLossModel``)
  ``L(d) = L0 + 10 n log10(d / d0)`` dB for ``d > d0`` (``L0`` below ``d0``), with the
  ns-3 defaults n = 3, d0 = 1 m, L0 = 46.6777 dB (free space at 5.15 GHz and 1 m);
* log-normal shadowing: ``X`` dB, normal with mean 0 and ``shadowing_std_db``, one value
  per pair of UAVs (the channel is reciprocal), a first-order Gauss-Markov process in time
  with correlation time ``shadowing_correlation_s`` (:class:`Shadowing`);
* an obstacle between the UAVs (the segment between them crosses an obstacle's circle of
  radius R) costs ``obstacle_loss_db`` more, or cuts the link (``obstacle_blocks``);
* received power ``Pr = Pt - L(d) - X - L_obstacle`` dBm; the margin over the receiver
  threshold ``m = Pr - P_threshold`` dB maps to the loss probability by a logistic curve
  ``p = 1 / (1 + exp(m / w))`` (``w`` = ``fade_width_db``): 1/2 at the threshold, 0.12 at
  ``m = 2w``, 0.018 at ``4w``;
* beyond the hard range ``range_m`` nothing arrives (p = 1).

With the ns-3 transmit power (16.0206 dBm) and receiver sensitivity (-101 dBm), the margin
is zero at d = 10^((16.0206 + 101 - 46.6777) / 30) = 221 m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "RadioParams",
    "Shadowing",
    "link_loss_matrix",
    "loss_probability",
    "path_loss_db",
    "segment_crosses_circle",
]


@dataclass(frozen=True)
class RadioParams:
    """The radio of every UAV (dB, dBm, m, s). Defaults: ns-3's LogDistance loss model and
    WifiPhy transmit power and receiver sensitivity."""

    path_loss_exponent: float = 3.0
    reference_distance_m: float = 1.0
    reference_loss_db: float = 46.6777
    tx_power_dbm: float = 16.0206
    rx_threshold_dbm: float = -101.0
    fade_width_db: float = 2.0
    range_m: float | None = None
    obstacle_loss_db: float = 20.0
    obstacle_blocks: bool = False

    def __post_init__(self) -> None:
        for name in ("path_loss_exponent", "reference_distance_m", "fade_width_db"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"RadioParams.{name} must be a finite number > 0, got {value!r}")
        if self.range_m is not None and not (math.isfinite(self.range_m) and self.range_m > 0):
            raise ValueError(f"RadioParams.range_m must be > 0 or None, got {self.range_m!r}")
        if not (math.isfinite(self.obstacle_loss_db) and self.obstacle_loss_db >= 0):
            raise ValueError(f"RadioParams.obstacle_loss_db must be >= 0, got {self.obstacle_loss_db!r}")

    @property
    def zero_margin_distance_m(self) -> float:
        """The distance at which the mean received power equals the threshold (p = 1/2
        without shadowing and obstacles), m."""
        budget = self.tx_power_dbm - self.rx_threshold_dbm - self.reference_loss_db
        return float(self.reference_distance_m * 10.0 ** (budget / (10.0 * self.path_loss_exponent)))


def path_loss_db(distance_m: ArrayLike, params: RadioParams = RadioParams()) -> NDArray[np.float64]:
    """Log-distance path loss ``L0 + 10 n log10(d / d0)``, dB (``L0`` for ``d <= d0``)."""
    d = np.maximum(np.asarray(distance_m, dtype=float), params.reference_distance_m)
    return np.asarray(params.reference_loss_db + 10.0 * params.path_loss_exponent * np.log10(
        d / params.reference_distance_m), dtype=float)


def loss_probability(margin_db: ArrayLike, fade_width_db: float) -> NDArray[np.float64]:
    """The logistic loss curve ``1 / (1 + exp(margin / w))`` (overflow-safe)."""
    z = np.clip(np.asarray(margin_db, dtype=float) / fade_width_db, -700.0, 700.0)
    return np.asarray(1.0 / (1.0 + np.exp(z)), dtype=float)


def segment_crosses_circle(p: ArrayLike, q: ArrayLike, center: ArrayLike,
                           radius: float) -> NDArray[np.bool_]:
    """Whether the segment p-q (shape (..., 2)) passes within ``radius`` of ``center``
    (closest point of the segment strictly inside the circle; an end inside counts)."""
    a = np.asarray(p, dtype=float)
    b = np.asarray(q, dtype=float)
    c = np.asarray(center, dtype=float)
    ab = b - a
    length2 = np.sum(ab * ab, axis=-1)
    t = np.where(length2 > 0, np.sum((c - a) * ab, axis=-1) / np.where(length2 > 0, length2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.asarray(np.hypot(*np.moveaxis(closest - c, -1, 0)) < radius)


def link_loss_matrix(
    positions: ArrayLike,
    params: RadioParams,
    obstacles: Sequence[tuple[float, float, float]] = (),
    shadowing_db: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """``P[s, r]``: the chance that one message from UAV row ``s`` to row ``r`` is lost.

    ``positions`` (n, 2), m; ``obstacles`` (cx, cy, R) circles, m; ``shadowing_db`` (n, n)
    the shadowing X (symmetric), dB, or None (0). The diagonal is 0.
    """
    xy = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = xy.shape[0]
    d = np.hypot(xy[None, :, 0] - xy[:, None, 0], xy[None, :, 1] - xy[:, None, 1])
    loss_db = path_loss_db(d, params)
    if shadowing_db is not None:
        loss_db = loss_db + np.asarray(shadowing_db, dtype=float)
    blocked = np.zeros((n, n), dtype=bool)
    if obstacles and n > 1:
        a = np.broadcast_to(xy[:, None, :], (n, n, 2))
        b = np.broadcast_to(xy[None, :, :], (n, n, 2))
        for cx, cy, radius in obstacles:
            blocked |= segment_crosses_circle(a, b, (cx, cy), radius)
        loss_db = loss_db + np.where(blocked, params.obstacle_loss_db, 0.0)
    margin = params.tx_power_dbm - loss_db - params.rx_threshold_dbm
    p = loss_probability(margin, params.fade_width_db)
    if params.obstacle_blocks:
        p = np.where(blocked, 1.0, p)
    if params.range_m is not None:
        p = np.where(d > params.range_m, 1.0, p)
    np.fill_diagonal(p, 0.0)
    return np.asarray(p, dtype=float)


class Shadowing:
    """Log-normal shadowing of every pair of ``n`` UAVs, dB: a first-order Gauss-Markov
    (AR(1)) process per pair, ``X_{k+1} = a X_k + sigma sqrt(1 - a^2) e_k`` with
    ``a = exp(-dt / tau)`` and ``e_k`` standard normal, started from its stationary law
    N(0, sigma^2); stationary std ``sigma`` and autocorrelation ``exp(-|lag| / tau)``.
    ``tau = 0`` draws each step afresh. One normal per pair per step, in the order of
    ``np.triu_indices(n, 1)``, from ``rng``."""

    def __init__(self, n: int, std_db: float, correlation_s: float, dt_s: float,
                 rng: np.random.Generator) -> None:
        if not (std_db >= 0 and correlation_s >= 0 and dt_s > 0):
            raise ValueError("Shadowing needs std_db >= 0, correlation_s >= 0, dt_s > 0")
        self.n = n
        self.std_db = float(std_db)
        self.a = math.exp(-dt_s / correlation_s) if correlation_s > 0 else 0.0
        self.rng = rng
        self._rows, self._cols = np.triu_indices(n, 1)
        self._x = self.std_db * rng.standard_normal(self._rows.size)

    def matrix(self) -> NDArray[np.float64]:
        """The current shadowing as a symmetric (n, n) matrix, dB (0 on the diagonal)."""
        out = np.zeros((self.n, self.n))
        out[self._rows, self._cols] = self._x
        out[self._cols, self._rows] = self._x
        return out

    def step(self) -> None:
        """Advance one step of ``dt_s``."""
        e = self.rng.standard_normal(self._rows.size)
        self._x = self.a * self._x + self.std_db * math.sqrt(1.0 - self.a * self.a) * e
