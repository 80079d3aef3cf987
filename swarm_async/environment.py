"""The world's environment from a scenario: radio links, wind and sensing noise.

One object per run, stepped once per tick by the world in UAV id order, each with its own
seeded stream (swarm_async/build.py: RADIO_STREAM, WIND_STREAM, SENSING_STREAM), so each is
deterministic per seed and none moves another's draws. Each part is None when its table is
absent from the scenario (the default: nothing is drawn, nothing changes).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping

import numpy as np
from numpy.typing import NDArray

from swarm_async.build import RADIO_STREAM, SENSING_STREAM, WIND_STREAM, world_rng
from swarm_async.radio import RadioParams, Shadowing, link_loss_matrix
from swarm_async.scenario import RadioConfig, Scenario
from swarm_async.sensing import SensingNoise
from swarm_async.wind import WindField

__all__ = ["Environment", "LINK_QUALITY_WINDOW_S", "radio_params"]

#: the window of the per-edge link quality shown (mean chance of loss over it), s
LINK_QUALITY_WINDOW_S = 5.0


def radio_params(cfg: RadioConfig) -> RadioParams:
    """The radio model's parameters of ``[network.radio]``."""
    return RadioParams(
        path_loss_exponent=cfg.path_loss_exponent,
        reference_distance_m=cfg.reference_distance_m,
        reference_loss_db=cfg.reference_loss_db,
        tx_power_dbm=cfg.tx_power_dbm,
        rx_threshold_dbm=cfg.rx_threshold_dbm,
        fade_width_db=cfg.fade_width_db,
        range_m=cfg.range_m,
        obstacle_loss_db=cfg.obstacle_loss_db,
        obstacle_blocks=cfg.obstacle_blocks,
    )


class Environment:
    """Radio, wind and sensing of one run's UAVs (``ids``: sorted, the rows of every array)."""

    def __init__(self, scenario: Scenario) -> None:
        self.sc = scenario
        self.ids = scenario.uav_ids
        self.row = {i: r for r, i in enumerate(self.ids)}
        n, ts = len(self.ids), scenario.run.ts_s
        radio = scenario.network.radio
        self.radio = None if radio is None else radio_params(radio)
        self.shadowing = None if radio is None or radio.shadowing_std_db == 0 else Shadowing(
            n, radio.shadowing_std_db, radio.shadowing_correlation_s, ts,
            world_rng(scenario, RADIO_STREAM))
        self.occluders = tuple((o.center_m[0], o.center_m[1], o.radius_m)
                               for o in scenario.obstacles.items)
        wind = scenario.world.wind
        self.wind = None if wind is None else WindField(
            n, speed_mps=wind.speed_mps, direction_deg=wind.direction_deg,
            w20_mps=wind.turbulence_w20_mps, altitude_m=wind.altitude_m, dt_s=ts,
            rng=world_rng(scenario, WIND_STREAM))
        sensing = scenario.world.sensing
        self.sensing = None if sensing is None else SensingNoise(
            sensing.position_std_m, sensing.speed_std_mps, math.radians(sensing.heading_std_deg),
            world_rng(scenario, SENSING_STREAM))
        self.loss: NDArray[np.float64] | None = None  # the latest link-loss matrix [sender, receiver]
        window = max(1, int(round(LINK_QUALITY_WINDOW_S / ts)))
        self._recent: deque[NDArray[np.float64]] = deque(maxlen=window)

    def _matrix(self, states: Mapping[int, NDArray[np.float64]]) -> NDArray[np.float64]:
        return np.array([states[i] for i in self.ids], dtype=float).reshape(len(self.ids), 4)

    # -- radio ----------------------------------------------------------------------

    def link_loss(self, states: Mapping[int, NDArray[np.float64]]) -> NDArray[np.float64] | None:
        """The chance of loss of every directed link at the true ``states`` of this tick,
        [sender row, receiver row]; then the shadowing steps on. None without radio."""
        if self.radio is None:
            return None
        xy = self._matrix(states)[:, :2]
        shadow = None if self.shadowing is None else self.shadowing.matrix()
        self.loss = link_loss_matrix(xy, self.radio, self.occluders, shadow)
        self._recent.append(self.loss)
        if self.shadowing is not None:
            self.shadowing.step()
        return self.loss

    def loss_into(self, receiver: int, senders: Iterable[int]) -> dict[int, float]:
        """``sender -> chance of loss`` of the links from ``senders`` into ``receiver`` now
        (empty without radio, ``senders`` then not read)."""
        if self.loss is None:
            return {}
        r = self.row[receiver]
        return {j: float(self.loss[self.row[j], r]) for j in senders}

    def edge_quality(self) -> dict[str, float]:
        """``"a>b"`` -> mean chance of loss over the last :data:`LINK_QUALITY_WINDOW_S` of the
        links of the formation edges, both ways (empty without radio)."""
        if not self._recent:
            return {}
        mean = np.mean(np.stack(self._recent), axis=0)
        out: dict[str, float] = {}
        for e in self.sc.formation.edges:
            a, b = self.row[e.a], self.row[e.b]
            out[f"{e.a}>{e.b}"] = round(float(mean[a, b]), 6)
            out[f"{e.b}>{e.a}"] = round(float(mean[b, a]), 6)
        return out

    # -- wind -----------------------------------------------------------------------

    def wind_now(self) -> dict[int, NDArray[np.float64]]:
        """The wind at each UAV over this tick, m/s (x, y); empty without wind."""
        if self.wind is None:
            return {}
        w = self.wind.current()
        return {i: w[r] for i, r in self.row.items()}

    def wind_step(self, states: Mapping[int, NDArray[np.float64]]) -> None:
        """Advance the gusts one tick (the filters' poles at the UAVs' airspeeds)."""
        if self.wind is not None:
            self.wind.step(self._matrix(states)[:, 2])

    # -- sensing --------------------------------------------------------------------

    def measured(self, states: Mapping[int, NDArray[np.float64]]) -> dict[int, NDArray[np.float64]]:
        """What each UAV measures of its own state this tick (the true state without
        sensing noise); one draw for every UAV every tick."""
        if self.sensing is None:
            return dict(states)
        m = self.sensing.measure(self._matrix(states))
        return {i: m[r] for i, r in self.row.items()}
