"""What a broadcast says, worked out once per process.

Every UAV hears every other UAV: the agents of one process are handed the same
:class:`~transport.base.Delivery` of each broadcast (one per message, whatever the
transport). Its decode, its checks and the prediction a receiver keeps of it depend on the
bytes, the key and the run's limits only, so they are worked out at the first receiver and
shared by the others (:func:`heard`); each receiver still counts and uses it as its own.
"""

from __future__ import annotations

from dataclasses import dataclass

from swarm_async.controller import NeighbourPrediction
from transport.base import Delivery
from transport.messages import MessageRejected, PredictionMsg, StateRows, Wire, decode_broadcast

__all__ = ["Heard", "heard"]


@dataclass(frozen=True, slots=True)
class Heard:
    """A broadcast decoded and checked: the message, or why it was rejected; for a
    prediction, its ``(incarnation, seq)`` order and the prediction kept of it."""

    message: Wire | None
    rejected: MessageRejected | None
    order: tuple[int, int] | None = None
    prediction: NeighbourPrediction | None = None


#: deliveries whose Heard is kept (the newest; emptied when full): a few ticks of a swarm
CACHE_SIZE = 16384

# id(delivery) -> (delivery, run id, max bytes, horizon, what it says). The delivery is held,
# so its id is not reused while it is here; an entry is used only for that very object
_cache: dict[int, tuple[Delivery, str, int, int | None, Heard]] = {}


def heard(delivery: Delivery, run_id: str, max_bytes: int, horizon: int | None) -> Heard:
    """What ``delivery`` says to a UAV of run ``run_id`` (the checks of
    :func:`~transport.messages.decode_broadcast`), once per delivery and limits."""
    entry = _cache.get(id(delivery))
    if (entry is not None and entry[0] is delivery and entry[1] == run_id
            and entry[2] == max_bytes and entry[3] == horizon):
        return entry[4]
    try:
        message = decode_broadcast(delivery.payload, key=delivery.key, run_id=run_id,
                                   max_bytes=max_bytes, horizon=horizon)
    except MessageRejected as exc:
        result = Heard(None, exc)
    else:
        if type(message) is PredictionMsg:
            states = message.states
            array = states.array if type(states) is StateRows else None
            if array is None:
                import numpy as np

                array = np.asarray(states, dtype=float)
            result = Heard(message, None, (message.incarnation, message.seq),
                           NeighbourPrediction(message.sender, message.tick, array))
        else:
            result = Heard(message, None)
    if len(_cache) >= CACHE_SIZE:
        _cache.clear()
    _cache[id(delivery)] = (delivery, run_id, max_bytes, horizon, result)
    return result
