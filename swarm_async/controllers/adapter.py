"""A controller plug-in flown by the UAV's event-triggered tick (:class:`PluginController`).

Everything but the plan step is the VTG-DMPC's tick (swarm_async.controller): the virtual
target guidance, the trigger evaluation (the plug-in's own conditions or the scenario's),
the stored plan flown between fired ticks, the published prediction and the hard-constraint
violation reported for the plan flown. Only :meth:`LocalController.solve` is replaced: the
plug-in's :meth:`~swarm_async.controllers.protocol.Controller.plan`. So every controller is
judged the same way (the world's separation, clearance and tracker figures, the survival
verdict) and the costs logged are the VTG-DMPC cost of the plug-in's plan.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swarm_async.controller import LocalController, Observation, StoredPlan
from swarm_async.controllers.protocol import (
    Array,
    ControlInput,
    Controller,
    NeighbourView,
    TargetView,
)
from swarm_async.kernel import KernelProblem
from swarm_async.triggers import TriggerSet
from swarm_async.vtg import VirtualTarget, guidance_law, predict_target, tracking_points


class PluginError(RuntimeError):
    """A plug-in returned something that is not a plan (the message names the plug-in)."""


@dataclass
class PluginController(LocalController):
    """:class:`LocalController` whose plan step is ``plugin.plan``."""

    plugin: Controller | None = None
    name: str = "plugin"
    _plugin: Controller = field(init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.plugin is None:
            raise ValueError("PluginController needs a plugin")
        self._plugin = self.plugin
        wanted = getattr(self._plugin, "triggers", None)
        if wanted is not None:
            config = self.scenario.trigger.model_copy(update={"conditions": list(wanted)})
            self.triggers = TriggerSet(type(config).model_validate(config.model_dump()),
                                       self.scenario.n_max, safety_check=self.hard)

    def solve(
        self,
        obs: Observation,
        compiled: KernelProblem,
        stored: StoredPlan | None,
        warm: Array | None,
        fired: tuple[str, ...],
    ) -> tuple[Array, str | None]:
        inp = self.control_input(obs, compiled, warm, fired)
        out = self._plugin.plan(inp)
        controls = np.asarray(getattr(out, "controls", None), dtype=float)
        if controls.shape != (self.horizon, 2) or not np.all(np.isfinite(controls)):
            raise PluginError(
                f"controller {self.name!r} of UAV {self.uav} returned controls of shape "
                f"{controls.shape} (finite values of shape ({self.horizon}, 2) expected)")
        high = np.array([compiled.a_max, compiled.omega_max])
        return np.clip(controls, -high, high), None

    def control_input(
        self, obs: Observation, compiled: KernelProblem, warm: Array | None,
        fired: tuple[str, ...],
    ) -> ControlInput:
        """The plug-in's view of ``obs`` (see :class:`ControlInput`)."""
        sc, horizon, ts = self.scenario, self.horizon, self.ts
        ticks = obs.tick + np.arange(horizon + 1)
        neighbours = {
            j: NeighbourView(j, obs.tick - obs.neighbours[j].tick,
                             obs.neighbours[j].states_at(ticks, ts), d, bearing)
            for j, (d, bearing) in sorted(self.edges.items()) if j in obs.neighbours
        }
        target = obs.target
        if obs.is_tracker:
            guidance = guidance_law(obs.path, obs.target, obs.state[:2], float(obs.state[2]),
                                    self.guidance_params)
            target = VirtualTarget(obs.target.s, guidance.target_speed, obs.tick)
        target_s, positions, headings = predict_target(obs.path, target, ts, horizon)
        tracking = None
        if obs.is_tracker:
            tracking = tracking_points(obs.path, target_s, positions, guidance.desired_distance)
        traffic = {j: np.asarray(x, dtype=float) for j, x in sorted(obs.traffic.items())
                   if j not in neighbours}
        return ControlInput(
            uav=self.uav, tick=obs.tick, ts_s=ts, horizon=horizon,
            state=np.asarray(obs.state, dtype=float), neighbours=neighbours,
            target=TargetView(target.s, target.speed, positions, headings, tracking,
                              obs.is_tracker),
            obstacles=tuple(obs.obstacles), traffic=traffic, limits=sc.mpc.limits,
            safety=sc.safety, separation_m=sc.mpc.separation_m, fired=fired,
            previous_plan=warm, rng=self.rng, problem=compiled,
        )
