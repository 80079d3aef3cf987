"""The transport interface: publish/subscribe bytes and liveliness tokens on key expressions.

The transport moves opaque bytes; it knows nothing about MPC or message schemas. Keys follow
Zenoh key-expression semantics (see :mod:`transport.keys`).

Threading contract: every callback handed to :meth:`Transport.subscribe` or
:meth:`Transport.subscribe_liveliness` runs on the asyncio event-loop thread that called it,
never on a library thread; callbacks must not block (they run on the loop).
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol, Self, runtime_checkable

__all__ = [
    "Delivery",
    "Subscription",
    "Transport",
    "TransportClosedError",
    "DeliveryCallback",
    "LivelinessCallback",
    "loop_dispatcher",
    "validate_sent_tick",
]


@dataclass(frozen=True, slots=True)
class Delivery:
    """One received message.

    Attributes:
        key: the concrete key it was published on.
        payload: the bytes as published.
        sent_tick: simulated tick at which the sender published (carried by the transport;
            None if the sender did not give one).
    """

    key: str
    payload: bytes
    sent_tick: int | None


DeliveryCallback = Callable[[Delivery], None]
"""Called once per received message, on the subscribing loop's thread."""

LivelinessCallback = Callable[[str, bool], None]
"""Called with ``(token_key, alive)`` on the subscribing loop's thread."""


@runtime_checkable
class Subscription(Protocol):
    """Handle of a subscription or liveliness token; ``close()`` is idempotent."""

    def close(self) -> None:
        """Stop receiving (subscription) or withdraw the token (liveliness)."""
        ...


class TransportClosedError(RuntimeError):
    """Raised when a closed transport is used (publish, subscribe, declare...)."""


class Transport(ABC):
    """Abstract pub/sub transport. Use as ``async with`` to close it on exit."""

    @abstractmethod
    async def publish(self, key: str, payload: bytes, *, sent_tick: int | None = None) -> None:
        """Publish ``payload`` on the concrete ``key`` (no wildcards).

        ``sent_tick`` is the simulated tick of the sender, delivered as ``Delivery.sent_tick``.
        Raises TransportClosedError after :meth:`close`.
        """

    @abstractmethod
    async def subscribe(self, key_expr: str, callback: DeliveryCallback) -> Subscription:
        """Call ``callback(delivery)`` for every message whose key intersects ``key_expr``.

        The callback always runs on the asyncio loop thread that called ``subscribe``.
        """

    @abstractmethod
    async def declare_liveliness(self, key: str) -> Subscription:
        """Declare a liveliness token on ``key``; ``close()`` on the result withdraws it."""

    @abstractmethod
    async def subscribe_liveliness(
        self, key_expr: str, callback: LivelinessCallback
    ) -> Subscription:
        """Call ``callback(key, alive)`` when tokens matching ``key_expr`` appear or vanish.

        Tokens that already exist at subscribe time are reported as ``alive=True`` (history).
        """

    @abstractmethod
    async def close(self) -> None:
        """Close every subscription and token, release resources. Idempotent."""

    @property
    @abstractmethod
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.close()


def validate_sent_tick(sent_tick: int | None) -> int | None:
    """Return ``sent_tick`` if None or an int fitting in a signed 64-bit integer; else ValueError."""
    if sent_tick is None:
        return None
    if isinstance(sent_tick, bool) or not isinstance(sent_tick, int):
        raise ValueError(f"sent_tick must be an int or None, got {sent_tick!r}")
    if not -(2**63) <= sent_tick < 2**63:
        raise ValueError(f"sent_tick {sent_tick} does not fit in a signed 64-bit integer")
    return sent_tick


def loop_dispatcher(loop: asyncio.AbstractEventLoop) -> Callable[..., None]:
    """Return ``schedule(fn, *args)`` that runs ``fn(*args)`` on ``loop``'s thread, FIFO.

    Uses ``call_soon`` when called from the loop's own thread and ``call_soon_threadsafe``
    otherwise; silently drops the call if the loop is already closed.
    """

    def schedule(fn: Callable[..., object], *args: object) -> None:
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        try:
            if running is loop:
                loop.call_soon(fn, *args)
            else:
                loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:
            # Loop closed (or closing): nobody is left to receive this.
            pass

    return schedule
