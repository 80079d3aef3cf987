"""Transport layer: moves bytes between the world and UAV agents; knows nothing of MPC.

* :mod:`transport.base` -- the :class:`Transport` interface and :class:`Delivery`;
* :mod:`transport.memory` -- deterministic in-process :class:`MemoryTransport`;
* :mod:`transport.zenoh_transport` -- :class:`ZenohTransport` (peer sessions on loopback);
* :mod:`transport.impairments` -- seeded per-link delay/loss/duplication/reordering;
* :mod:`transport.keys` -- ``swarm/<run_id>/...`` key builders, parsers and matcher.

``ZenohTransport`` is imported lazily so that importing :mod:`transport` does not load Zenoh.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from transport.base import (
    Delivery,
    DeliveryCallback,
    LivelinessCallback,
    Subscription,
    Transport,
    TransportClosedError,
)
from transport.impairments import (
    BernoulliLoss,
    GilbertElliottLoss,
    ImpairedTransport,
    ImpairmentPolicy,
    LinkCounters,
    LinkImpairment,
    LossModel,
)
from transport.keys import (
    control_key,
    key_matches,
    liveliness_key,
    prediction_key,
    run_id_of,
    run_prefix,
    run_wildcard,
    sender_of,
    uav_key,
    validate_key,
    validate_key_expr,
    validate_run_id,
    world_key,
    world_state_key,
)
from transport.memory import MemoryBus, MemoryTransport

if TYPE_CHECKING:
    from transport.zenoh_transport import (
        ZenohTransport,
        free_tcp_port,
        loopback_endpoint,
        mesh_endpoints,
    )

_LAZY = {"ZenohTransport", "free_tcp_port", "loopback_endpoint", "mesh_endpoints"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from transport import zenoh_transport

        return getattr(zenoh_transport, name)
    raise AttributeError(f"module 'transport' has no attribute {name!r}")


__all__ = [
    "Delivery",
    "DeliveryCallback",
    "LivelinessCallback",
    "Subscription",
    "Transport",
    "TransportClosedError",
    "MemoryBus",
    "MemoryTransport",
    "ZenohTransport",
    "free_tcp_port",
    "loopback_endpoint",
    "mesh_endpoints",
    "BernoulliLoss",
    "GilbertElliottLoss",
    "LossModel",
    "LinkImpairment",
    "ImpairmentPolicy",
    "LinkCounters",
    "ImpairedTransport",
    "key_matches",
    "validate_key",
    "validate_key_expr",
    "validate_run_id",
    "uav_key",
    "prediction_key",
    "control_key",
    "world_key",
    "world_state_key",
    "liveliness_key",
    "run_prefix",
    "run_wildcard",
    "sender_of",
    "run_id_of",
]
