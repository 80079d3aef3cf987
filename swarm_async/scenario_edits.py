"""Typed overrides of a scenario: ``scenario.with_network(loss=0.3, delay_ticks=2)`` and its
siblings, each a re-validated copy (the scenario itself is frozen).

:class:`ScenarioEdits` is a mixin of :class:`swarm_async.scenario.Scenario`; every method
patches the scenario's JSON form and validates it again, so a bad value raises
:class:`~swarm_async.scenario.ScenarioError` naming the field, exactly as in a file.
Units as in the files: s, m, ticks, probabilities in [0, 1].
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm_async.scenario import Scenario

#: where an override's problem is reported (a ScenarioError names this as its file)
OVERRIDE_SOURCE = "<override>"


def _merge(into: dict[str, Any], patch: Mapping[str, Any]) -> None:
    """Deep-merge ``patch`` into ``into``: tables merged key by key, anything else replaced."""
    for key, value in patch.items():
        if isinstance(value, Mapping) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value)


class ScenarioEdits:
    """Typed ``with_*`` overrides (mixed into :class:`~swarm_async.scenario.Scenario`)."""

    def _as_scenario(self) -> Scenario:
        from swarm_async.scenario import Scenario

        assert isinstance(self, Scenario)
        return self

    def with_patch(self, patch: Mapping[str, Any]) -> Scenario:
        """A copy with ``patch`` (nested tables, file keys) merged in and re-validated, e.g.
        ``{"mpc": {"horizon": 12}}``; :class:`~swarm_async.scenario.ScenarioError` names
        the field of a bad value."""
        from swarm_async.scenario import parse_scenario

        data = self._as_scenario().model_dump(mode="json")
        _merge(data, patch)
        return parse_scenario(data, OVERRIDE_SOURCE)

    def with_seed(self, seed: int) -> Scenario:
        """A copy with ``run.seed`` = ``seed`` (every random choice of the run follows it)."""
        return self.with_patch({"run": {"seed": seed}})

    def with_duration(self, duration_s: float) -> Scenario:
        """A copy flying ``duration_s`` seconds of simulated time."""
        return self.with_patch({"run": {"duration_s": duration_s}})

    def with_name(self, name: str) -> Scenario:
        """A copy named ``name`` (``run.name``: results folders and run ids carry it)."""
        return self.with_patch({"run": {"name": name}})

    def with_network(
        self,
        *,
        loss: float | None = None,
        burst_length: float | None = None,
        delay_ticks: int | None = None,
        jitter_ticks: int | None = None,
        duplicate_probability: float | None = None,
        reorder_probability: float | None = None,
        publish: str | None = None,
    ) -> Scenario:
        """A copy whose every link (``network.default`` and each ``[[network.links]]``) has
        the given impairments; None keeps a value. ``loss``: mean loss rate, Bernoulli, or
        with ``burst_length`` (mean burst, messages) Gilbert-Elliott at that stationary
        rate; ``delay_ticks``/``jitter_ticks`` in ticks; ``publish``: ``every_tick`` or
        ``on_event``."""
        from swarm_async.scenario import bursty_loss

        if burst_length is not None and loss is None:
            from pathlib import Path

            from swarm_async.scenario import ScenarioError

            raise ScenarioError(Path(OVERRIDE_SOURCE),
                                ["with_network: burst_length needs loss (the mean loss rate)"])
        link: dict[str, Any] = {}
        if loss is not None:
            link["loss"] = bursty_loss(loss, burst_length)
        for key, value in (("delay_ticks", delay_ticks), ("jitter_ticks", jitter_ticks),
                           ("duplicate_probability", duplicate_probability),
                           ("reorder_probability", reorder_probability)):
            if value is not None:
                link[key] = value
        data = self._as_scenario().model_dump(mode="json")
        network = data["network"]
        for target in [network["default"], *network["links"]]:
            if "loss" in link:
                target.pop("loss", None)  # a loss table is replaced whole
            _merge(target, link)
        if publish is not None:
            network["publish"] = publish
        return self.with_patch({"network": network})

    def with_safety(self, mode: str | None = None, **fields: Any) -> Scenario:
        """A copy with ``safety.mode`` (``"hard"`` or ``"soft"``) and any other ``[safety]``
        key given by name (e.g. ``obstacle_margin_m=10.0``)."""
        patch: dict[str, Any] = dict(fields)
        if mode is not None:
            patch["mode"] = mode
        return self.with_patch({"safety": patch})

    def with_trigger(self, conditions: Sequence[str], **fields: Any) -> Scenario:
        """A copy with ``trigger.conditions`` (e.g. ``["E2", "E4", "E5"]``) and any other
        ``[trigger]`` key by name."""
        return self.with_patch({"trigger": {**fields, "conditions": list(conditions)}})

    def with_clock(self, mode: str | None = None, *, speed: float | None = None) -> Scenario:
        """A copy with ``clock.mode`` (``lockstep`` or ``realtime``) and ``clock.speed``."""
        patch: dict[str, Any] = {}
        if mode is not None:
            patch["mode"] = mode
        if speed is not None:
            patch["speed"] = speed
        return self.with_patch({"clock": patch})

    def with_radio(self, **fields: Any) -> Scenario:
        """A copy with a ``[network.radio]`` (its defaults if the scenario has none) and
        the keys given by name, e.g. ``range_m=300.0, capacity_bps=2500.0``."""
        return self.with_patch({"network": {"radio": dict(fields)}})

    def with_wind(self, **fields: Any) -> Scenario:
        """A copy with a ``[world.wind]`` (still air if the scenario has none) and the keys
        given by name, e.g. ``speed_mps=6.0, direction_deg=90.0``."""
        return self.with_patch({"world": {"wind": dict(fields)}})

    def with_sensing(self, **fields: Any) -> Scenario:
        """A copy with a ``[world.sensing]`` and the keys given by name, e.g.
        ``position_std_m=1.5``."""
        return self.with_patch({"world": {"sensing": dict(fields)}})

    def with_transport(self, kind: str) -> Scenario:
        """A copy with ``transport.kind`` (``memory`` or ``zenoh``)."""
        return self.with_patch({"transport": {"kind": kind}})
