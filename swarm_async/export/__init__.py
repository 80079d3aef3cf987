"""Exports of a run for other viewers: MCAP files and the Foxglove channels they carry.

The Foxglove SDK is an optional extra (``pip install 'swarm-async[viz]'``); nothing here
imports it until an export or a live stream is asked for, and :func:`require_foxglove`
says which extra to install when it is missing.
"""

from __future__ import annotations

VIZ_EXTRA_HINT = "pip install 'swarm-async[viz]'"


class VizUnavailable(RuntimeError):
    """The optional Foxglove SDK is not installed."""


def require_foxglove() -> None:
    """Raise :class:`VizUnavailable` (naming the extra to install) if foxglove-sdk is missing."""
    try:
        import foxglove  # noqa: F401
    except ImportError:
        raise VizUnavailable(
            f"MCAP export and the live Foxglove stream need the Foxglove SDK: {VIZ_EXTRA_HINT}"
        ) from None
