"""swarm-async: distributed event-triggered MPC for UAV formations (Cai et al. 2020).

The Python API (docs/api.md) is importable from here: ``swarm_async.load``,
``swarm_async.simulate``, ``swarm_async.sweep`` (and ``simulate_async``, ``Run``,
``SweepResult``). They live in :mod:`swarm_async.api`, the front layer that imports the
agents and transports, and are looked up on first use (PEP 562), so importing the pure
scheme (``swarm_async.kernel``, ``swarm_async.scenario``...) never imports ``agents/``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm_async.api import (
        Run,
        SweepResult,
        load,
        simulate,
        simulate_async,
        sweep,
        sweep_side_by_side,
    )

__all__ = ["Run", "SweepResult", "load", "simulate", "simulate_async", "sweep",
           "sweep_side_by_side"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from swarm_async import api

        return getattr(api, name)
    raise AttributeError(f"module 'swarm_async' has no attribute {name!r}")
