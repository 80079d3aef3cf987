"""The registered controllers: by name, in Python or through the ``swarm_async.controllers``
entry-point group; a scenario names one in ``[controller] kind`` (never a path).

Looked up in this order: :func:`register_controller` (this process), the built-ins
(``vtg_dmpc``, ``consensus_pd``), then the installed entry points (an entry point's object
is a :data:`~swarm_async.controllers.protocol.ControllerFactory`, loaded on first use).
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import numpy as np

from swarm_async.controller import LocalController
from swarm_async.controllers.protocol import ControllerFactory, ControllerSetup
from swarm_async.scenario import Scenario, ScenarioError

#: the entry-point group plug-in packages declare their factories in
ENTRY_POINT_GROUP = "swarm_async.controllers"
#: the paper's event-triggered distributed MPC (swarm_async.controller)
DEFAULT_CONTROLLER = "vtg_dmpc"

_registered: dict[str, ControllerFactory] = {}


class UnknownControllerError(LookupError):
    """No controller of that name is registered (the message lists those that are)."""


def _builtin() -> dict[str, ControllerFactory]:
    from swarm_async.controllers.consensus import ConsensusPd

    return {"consensus_pd": ConsensusPd.factory}


def register_controller(name: str, factory: ControllerFactory, *, replace: bool = False) -> None:
    """Register ``factory`` under ``name`` for this process (``[controller] kind = name``).
    A run in other processes (``launch``) finds only entry points."""
    if not name or not all(c.isalnum() or c in "_.-" for c in name):
        raise ValueError(f"controller name {name!r}: letters, digits, _ . - only")
    if name == DEFAULT_CONTROLLER or (not replace and name in _registered):
        raise ValueError(f"controller {name!r} is registered already")
    _registered[name] = factory


def unregister_controller(name: str) -> None:
    """Forget a controller :func:`register_controller` registered (no-op if none)."""
    _registered.pop(name, None)


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def controller_names() -> list[str]:
    """Every registered name, sorted: the default, the built-ins, this process's, the
    entry points'."""
    return sorted({DEFAULT_CONTROLLER, *_builtin(), *_registered, *_entry_points()})


def controller_factory(name: str) -> ControllerFactory | None:
    """The factory registered as ``name`` (None for the default VTG-DMPC)."""
    if name == DEFAULT_CONTROLLER:
        return None
    if name in _registered:
        return _registered[name]
    builtin = _builtin()
    if name in builtin:
        return builtin[name]
    entry = _entry_points().get(name)
    if entry is None:
        raise UnknownControllerError(
            f"unknown controller {name!r}; registered: {', '.join(controller_names())}")
    factory: ControllerFactory = entry.load()
    return factory


def controller_problems(scenario: Scenario) -> list[str]:
    """``[controller]`` and ``[mpc] solver`` problems that only this process can see (the
    name not registered here, the solver's package not installed), each ``field: message``."""
    problems = []
    kind = scenario.controller.kind
    if kind not in controller_names():
        problems.append(f"controller.kind: unknown controller {kind!r}; registered: "
                        f"{', '.join(controller_names())}")
    elif kind == DEFAULT_CONTROLLER and scenario.controller.options:
        problems.append(f"controller.options: {DEFAULT_CONTROLLER} takes no options (its "
                        "settings are [mpc], [pso], [trigger]); got "
                        f"{sorted(scenario.controller.options)}")
    if scenario.mpc.solver == "sqp":
        from swarm_async.sqp import casadi_problem

        reason = casadi_problem()
        if reason is not None:
            problems.append(f"mpc.solver: \"sqp\" needs {reason}")
    return problems


def check_controller(scenario: Scenario, file: Path | str = "<scenario>") -> None:
    """Raise :class:`~swarm_async.scenario.ScenarioError` for :func:`controller_problems`."""
    problems = controller_problems(scenario)
    if problems:
        raise ScenarioError(Path(file), problems)


def make_controller(uav: int, scenario: Scenario, rng: np.random.Generator) -> LocalController:
    """The controller UAV ``uav`` flies: the VTG-DMPC, or the registered plug-in of
    ``[controller] kind`` in its event-triggered tick (:class:`PluginController`)."""
    from swarm_async.controllers.adapter import PluginController

    factory = controller_factory(scenario.controller.kind)
    if factory is None:
        return LocalController(uav, scenario, rng)
    plugin = factory(ControllerSetup(uav, scenario, dict(scenario.controller.options)))
    return PluginController(uav, scenario, rng, plugin=plugin, name=scenario.controller.kind)
