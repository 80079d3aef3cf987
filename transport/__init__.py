"""Transport layer: moves bytes between the world and UAV agents; knows nothing of MPC.

* :mod:`transport.base` -- the :class:`Transport` interface (with the tick gate, arrival
  notices and link counters an agent needs) and :class:`Delivery`;
* :mod:`transport.memory` -- deterministic in-process :class:`MemoryTransport`;
* :mod:`transport.zenoh_transport` -- :class:`ZenohTransport` (peer sessions on loopback);
* :mod:`transport.impairments` -- seeded per-link delay/loss/duplication/reordering;
* :mod:`transport.keys` -- ``swarm/<run_id>/...`` key builders, parsers and matcher.

This package re-exports the public names (``__all__``) of those modules; the Zenoh ones
(``ZenohTransport``, ``free_tcp_port``, ``loopback_endpoint``, ``mesh_endpoints``) are
imported lazily so that importing :mod:`transport` does not load Zenoh.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from transport import base, impairments, keys, memory
from transport.base import *  # noqa: F403
from transport.impairments import *  # noqa: F403
from transport.keys import *  # noqa: F403
from transport.memory import *  # noqa: F403

if TYPE_CHECKING:
    from transport.zenoh_transport import (
        ZenohTransport,
        free_tcp_port,
        loopback_endpoint,
        mesh_endpoints,
    )

_LAZY = ("ZenohTransport", "free_tcp_port", "loopback_endpoint", "mesh_endpoints")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from transport import zenoh_transport

        return getattr(zenoh_transport, name)
    raise AttributeError(f"module 'transport' has no attribute {name!r}")


__all__ = [*base.__all__, *impairments.__all__, *keys.__all__, *memory.__all__, *_LAZY]
