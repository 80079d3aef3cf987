"""Typed overrides of a scenario: ``scenario.with_network(loss=0.3, delay_ticks=2)`` and its
siblings, each a re-validated copy (the scenario itself is frozen).

:class:`ScenarioEdits` is a mixin of :class:`swarm_async.scenario.Scenario`; every method
patches the scenario's JSON form and validates it again, so a bad value raises
:class:`~swarm_async.scenario.ScenarioError` naming the field, exactly as in a file.
Units as in the files: s, m, ticks, probabilities in [0, 1].
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Self

from swarm_async.scenario_error import ScenarioError

#: where an override's problem is reported (a ScenarioError names this as its file)
OVERRIDE_SOURCE = "<override>"


def _merge(into: dict[str, Any], patch: Mapping[str, Any]) -> None:
    """Deep-merge ``patch`` into ``into``: tables merged key by key, anything else replaced."""
    for key, value in patch.items():
        if isinstance(value, Mapping) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value)


def bursty_loss(loss: float, burst_length: float | None) -> dict[str, Any]:
    """The loss table for a mean loss rate ``loss``: Bernoulli, or with ``burst_length``
    (mean burst, messages, >= 1) Gilbert–Elliott with loss 1 in Bad and 0 in Good, whose
    stationary loss rate is ``loss``. Raises :class:`ScenarioError` naming the option."""
    if burst_length is None or not 0.0 < loss < 1.0:
        # 0 and 1 need no bursts; outside [0, 1] the model's own check names the field
        return {"model": "bernoulli", "probability": loss}
    if not math.isfinite(burst_length) or burst_length < 1.0:
        raise ScenarioError(Path("<command line>"), [
            f"--burst-length: {burst_length} must be a number of messages >= 1"])
    p_bad_to_good = 1.0 / burst_length
    p_good_to_bad = loss / (1.0 - loss) * p_bad_to_good
    if p_good_to_bad > 1.0:
        most = burst_length / (burst_length + 1.0)
        raise ScenarioError(Path("<command line>"), [
            f"--burst-length: bursts of {burst_length:g} messages cannot make a loss rate of "
            f"{loss:g} (at most {most:.3g})"])
    return {"model": "gilbert_elliott", "p_good_to_bad": p_good_to_bad,
            "p_bad_to_good": p_bad_to_good, "loss_in_good": 0.0, "loss_in_bad": 1.0}


class ScenarioEdits:
    """Typed ``with_*`` overrides (mixed into :class:`~swarm_async.scenario.Scenario`)."""

    def _data(self) -> dict[str, Any]:
        """The scenario's JSON form (the scenario implements it)."""
        raise NotImplementedError

    def _revalidated(self, data: dict[str, Any], source: str) -> Self:
        """``data`` validated as a scenario of this class (the scenario implements it)."""
        raise NotImplementedError

    def with_patch(self, patch: Mapping[str, Any]) -> Self:
        """A copy with ``patch`` (nested tables, file keys) merged in and re-validated, e.g.
        ``{"mpc": {"horizon": 12}}``; :class:`~swarm_async.scenario.ScenarioError` names
        the field of a bad value."""
        data = self._data()
        _merge(data, patch)
        return self._revalidated(data, OVERRIDE_SOURCE)

    def with_seed(self, seed: int) -> Self:
        """A copy with ``run.seed`` = ``seed`` (every random choice of the run follows it)."""
        return self.with_patch({"run": {"seed": seed}})

    def with_duration(self, duration_s: float) -> Self:
        """A copy flying ``duration_s`` seconds of simulated time."""
        return self.with_patch({"run": {"duration_s": duration_s}})

    def with_name(self, name: str) -> Self:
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
    ) -> Self:
        """A copy whose every link (``network.default`` and each ``[[network.links]]``) has
        the given impairments; None keeps a value. ``loss``: mean loss rate, Bernoulli, or
        with ``burst_length`` (mean burst, messages) Gilbert-Elliott at that stationary
        rate; ``delay_ticks``/``jitter_ticks`` in ticks; ``publish``: ``every_tick`` or
        ``on_event``."""
        if burst_length is not None and loss is None:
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
        data = self._data()
        network = data["network"]
        for target in [network["default"], *network["links"]]:
            if "loss" in link:
                target.pop("loss", None)  # a loss table is replaced whole
            _merge(target, link)
        if publish is not None:
            network["publish"] = publish
        return self.with_patch({"network": network})

    def with_safety(self, mode: str | None = None, **fields: Any) -> Self:
        """A copy with ``safety.mode`` (``"hard"`` or ``"soft"``) and any other ``[safety]``
        key given by name (e.g. ``obstacle_margin_m=10.0``)."""
        patch: dict[str, Any] = dict(fields)
        if mode is not None:
            patch["mode"] = mode
        return self.with_patch({"safety": patch})

    def with_trigger(self, conditions: Sequence[str], **fields: Any) -> Self:
        """A copy with ``trigger.conditions`` (e.g. ``["E2", "E4", "E5"]``) and any other
        ``[trigger]`` key by name."""
        return self.with_patch({"trigger": {**fields, "conditions": list(conditions)}})

    def with_clock(self, mode: str | None = None, *, speed: float | None = None) -> Self:
        """A copy with ``clock.mode`` (``lockstep`` or ``realtime``) and ``clock.speed``."""
        patch: dict[str, Any] = {}
        if mode is not None:
            patch["mode"] = mode
        if speed is not None:
            patch["speed"] = speed
        return self.with_patch({"clock": patch})

    def with_radio(self, **fields: Any) -> Self:
        """A copy with a ``[network.radio]`` (its defaults if the scenario has none) and
        the keys given by name, e.g. ``range_m=300.0, capacity_bps=2500.0``."""
        return self.with_patch({"network": {"radio": dict(fields)}})

    def with_wind(self, **fields: Any) -> Self:
        """A copy with a ``[world.wind]`` (still air if the scenario has none) and the keys
        given by name, e.g. ``speed_mps=6.0, direction_deg=90.0``."""
        return self.with_patch({"world": {"wind": dict(fields)}})

    def with_sensing(self, **fields: Any) -> Self:
        """A copy with a ``[world.sensing]`` and the keys given by name, e.g.
        ``position_std_m=1.5``."""
        return self.with_patch({"world": {"sensing": dict(fields)}})

    def with_transport(self, kind: str) -> Self:
        """A copy with ``transport.kind`` (``memory`` or ``zenoh``)."""
        return self.with_patch({"transport": {"kind": kind}})
