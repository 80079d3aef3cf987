"""The transport interface: publish/subscribe bytes and liveliness tokens on key expressions.

The transport moves opaque bytes; it knows nothing about MPC or message schemas. Keys follow
Zenoh key-expression semantics (see :mod:`transport.keys`).

Threading contract: every callback handed to :meth:`Transport.subscribe`,
:meth:`Transport.subscribe_liveliness` or :meth:`Transport.watch_arrivals` runs on the asyncio
event-loop thread that called it, never on a library thread; callbacks must not block (they
run on the loop).

One interface for every agent. Besides publish/subscribe and liveliness, a :class:`Transport`
carries the three things a receiving agent needs from the network, with defaults that are
exact for a transport that delivers every message at once and loses none (memory, Zenoh):

* the tick gate :meth:`Transport.advance_to` -- the receiver enters a simulated tick; a
  transport that holds messages back (:class:`~transport.impairments.ImpairedTransport`)
  releases those due by then. Default: nothing is held, nothing to do;
* the arrival notice :meth:`Transport.watch_arrivals` -- ``callback(sender, sent_tick)`` for
  every message on a UAV's key that reached this endpoint, whether it was then lost, held
  or delivered (a lockstep agent waits on it for its neighbours). Default: told right after
  each delivery, since arrival is delivery;
* the network counters :meth:`Transport.link_counters` (per sending UAV),
  :meth:`Transport.lost_sent_before` and :meth:`Transport.sender_side_sent_before`.
  Default: no link counted, nothing lost;
* the link-quality input :meth:`Transport.set_link_loss` -- per tick, the chance that a
  message from each sender is lost (a radio model's output). Default: ignored.
* the drops of a checking layer, :meth:`Transport.rejected_counts` (by reason; see
  :mod:`transport.auth`). Default: none.
* batches, :meth:`Transport.subscribe_batches` -- several key expressions, one callback given
  the deliveries released together (a tick's neighbour messages) in one call. Default: one
  call per delivery.

An agent calls them on whatever transport it holds and never asks which one it is.
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol, Self, runtime_checkable

from transport.keys import sender_of

__all__ = [
    "ArrivalCallback",
    "ArrivalsView",
    "BatchCallback",
    "Delivery",
    "LinkCounters",
    "Subscription",
    "Transport",
    "TransportClosedError",
    "DeliveryCallback",
    "LivelinessCallback",
    "Prescreen",
    "Screen",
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

BatchCallback = Callable[[Sequence[Delivery]], None]
"""Called with deliveries in the order a :class:`DeliveryCallback` would have been given them,
several at a time (:meth:`Transport.subscribe_batches`); never with an empty sequence."""

LivelinessCallback = Callable[[str, bool], None]
"""Called with ``(token_key, alive)`` on the subscribing loop's thread."""

Screen = Callable[[str, bytes, "int | None"], bool]
"""``screen(key, payload, sent_tick)``: keep this delivery? (:meth:`Transport.subscribe_screened`)"""

Prescreen = Callable[[bytes], bool]
"""``prescreen(payload)``: worth looking at further? Checks of the bytes alone (size, a version
byte), run before the key, the sender tick or anything else of a message is read
(:meth:`Transport.subscribe_screened`)."""

ArrivalCallback = Callable[[int, int | None], None]
"""Called with ``(sender_uav, sent_tick)`` for every UAV message reaching a receiver."""


class ArrivalsView(Mapping[str, int]):
    """A live, read-only ``key -> newest sent tick`` table (:meth:`Transport.shared_arrivals`)
    that also counts its keys by their newest tick, kept by its owner as it changes."""

    __slots__ = ("_newest", "_by_tick", "get")

    def __init__(self, newest: dict[str, int], by_tick: dict[int, int]) -> None:
        self._newest, self._by_tick = newest, by_tick
        self.get = newest.get  # type: ignore[method-assign]  # the C lookup

    def __getitem__(self, key: str) -> int:
        return self._newest[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._newest)

    def __len__(self) -> int:
        return len(self._newest)

    def count_newest_between(self, first: int, stop: int) -> int:
        """How many keys have their newest sent tick in ``[first, stop)``."""
        by_tick = self._by_tick
        if stop - first <= len(by_tick):
            return sum(by_tick.get(t, 0) for t in range(first, stop))
        return sum(n for t, n in by_tick.items() if first <= t < stop)


@dataclass(slots=True)
class LinkCounters:
    """Per-link message counts at one receiver (see :meth:`Transport.link_counters`).

    arrived: messages that reached the impairment layer; lost: dropped by a loss draw;
    duplicated: extra copies created; delivered: copies handed to callbacks (duplicates
    included); late: copies delivered at once because their release tick had already gone by.
    With a link-quality input and a sender capacity (:class:`~transport.impairments.ImpairmentPolicy`):
    radio_lost: lost to the link-quality draw (also in ``lost``); queue_full: dropped because
    the sender's transmit queue was full (also in ``lost``); queued: messages the sender's
    queue delayed; max_queue_delay_ticks: the longest such delay.
    """

    arrived: int = 0
    lost: int = 0
    duplicated: int = 0
    delivered: int = 0
    late: int = 0
    radio_lost: int = 0
    queue_full: int = 0
    queued: int = 0
    max_queue_delay_ticks: int = 0


@runtime_checkable
class Subscription(Protocol):
    """Handle of a subscription or liveliness token; ``close()`` is idempotent."""

    def close(self) -> None:
        """Stop receiving (subscription) or withdraw the token (liveliness)."""
        ...


class _Subscriptions:
    """Several subscriptions closed as one (:meth:`Transport.subscribe_batches`)."""

    __slots__ = ("_subs",)

    def __init__(self, subs: list[Subscription]) -> None:
        self._subs = subs

    def close(self) -> None:
        for sub in self._subs:
            sub.close()


class TransportClosedError(RuntimeError):
    """Raised when a closed transport is used (publish, subscribe, declare...)."""


class Transport(ABC):
    """Abstract pub/sub transport. Use as ``async with`` to close it on exit.

    Subclasses implement the abstract methods and set ``self._closed = True`` in
    :meth:`close`; the agent-facing extension points have the defaults of the module
    docstring and are overridden by transports that hold or lose messages.
    """

    _closed: bool = False
    _arrival_watchers: tuple[ArrivalCallback, ...] = ()
    #: True if :meth:`subscribe_screened` runs its checks on a receive thread of its own
    #: (Zenoh); False if they run on the loop like the rest (the default)
    screens_off_loop: bool = False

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

    async def subscribe_screened(
        self, key_expr: str, callback: DeliveryCallback, screen: Screen,
        prescreen: Prescreen | None = None,
    ) -> Subscription:
        """:meth:`subscribe`, but only deliveries for which ``prescreen(payload)`` (when
        given) and then ``screen(key, payload, sent_tick)`` are true reach ``callback``. Both
        must be thread-safe and cheap: a transport with receive threads (Zenoh) runs them
        there, before handing anything to the loop, so what they drop costs the loop
        nothing; ``prescreen`` runs first, before the key or the sender tick of the message
        is even read, so a flood of junk costs a copy and a byte comparison. Default: on
        the loop."""

        def screened(delivery: Delivery) -> None:
            if prescreen is not None and not prescreen(delivery.payload):
                return
            if screen(delivery.key, delivery.payload, delivery.sent_tick):
                callback(delivery)

        return await self.subscribe(key_expr, screened)

    async def subscribe_batches(
        self, key_exprs: Sequence[str], callback: BatchCallback
    ) -> Subscription:
        """:meth:`subscribe` to every key expression of ``key_exprs`` with one callback that
        may be given several deliveries at once, in the order and on the thread one call per
        delivery would have had: a transport that releases messages together (the
        impairment layer's tick gate) hands them over in one call, which saves a call chain
        per message when a UAV hears hundreds. ``close()`` on the result closes every one.
        Default: one call per delivery."""

        def each(delivery: Delivery) -> None:
            callback((delivery,))

        return _Subscriptions([await self.subscribe(k, each) for k in key_exprs])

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
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._closed

    def _check_open(self, what: str) -> None:
        """Raise TransportClosedError (``cannot <what>``) once this transport is closed."""
        if self._closed:
            raise TransportClosedError(f"cannot {what}: this {type(self).__name__} is closed")

    # -- what an agent needs of the network (defaults: nothing held, nothing lost) ----

    def advance_to(self, tick: int) -> None:
        """Tick gate: the receiver enters simulated ``tick`` (call it at the start of each
        tick, on the loop thread); a transport that holds messages releases those due by
        ``tick``. Default: nothing is held, so nothing happens."""

    def watch_arrivals(self, callback: ArrivalCallback) -> None:
        """Call ``callback(sender, sent_tick)`` on the loop thread for every message on a
        UAV's key (``keys.sender_of``) that reaches this endpoint, once it has been lost,
        held or delivered. Default: right after each delivery (arrival is delivery)."""
        self._arrival_watchers = (*self._arrival_watchers, callback)

    def shared_arrivals(self) -> ArrivalsView | None:
        """Instead of :meth:`watch_arrivals` notices from now on: a live, read-only view of
        ``key -> newest sent tick`` of the messages that reached this endpoint on the UAV
        keys it subscribed (the newest its watchers would have been told of; it may hold
        other keys too), when the
        transport keeps one shared by several receivers; its watchers are then no longer
        called (:meth:`nudge_on_arrival` tells of new arrivals). None: it keeps none, the
        watchers go on being called. Default: None."""
        return None

    def nudge_on_arrival(self, callback: Callable[[], None] | None) -> None:
        """With :meth:`shared_arrivals`: call ``callback()`` at each arrival from now on
        (None: stop). Default: nothing (no view, so nothing to tell)."""

    def link_counters(self) -> dict[int, LinkCounters]:
        """Snapshot ``sender -> LinkCounters`` of the links this receiver counts. Default:
        none (a plain transport counts nothing per link)."""
        return {}

    def late_count(self) -> int:
        """Copies delivered late over every link (the sum of :meth:`link_counters`' ``late``),
        without a snapshot of each link."""
        return sum(c.late for c in self.link_counters().values())

    def lost_sent_before(self, tick: int) -> int:
        """Messages lost on the way to this receiver among those sent before ``tick``.
        Default: 0 (a plain transport loses nothing)."""
        return 0

    def sender_side_sent_before(self, tick: int) -> dict[str, int]:
        """Of the messages sent before ``tick``: those lost to the link-quality input and
        to full sender queues, delayed by sender queues, and the longest such delay (see
        :class:`~transport.impairments.ImpairedTransport`). Default: none."""
        return {}

    def set_link_loss(self, tick: int, loss: Mapping[int, float]) -> None:
        """The link-quality input: ``loss[sender]`` is the chance that a message from UAV
        ``sender`` to this receiver is lost, as known at ``tick`` (the receiver's world told
        it); it applies to the messages sent after ``tick``. Default: ignored (a plain
        transport models no radio)."""

    def rejected_counts(self) -> dict[str, int]:
        """Messages dropped on the way to this receiver by a checking layer (an
        :class:`~transport.auth.AuthenticatedTransport`), by reason, cumulative. Default:
        none."""
        return {}

    def watch_rejections(self, callback: Callable[[str], None]) -> None:
        """Call ``callback(reason)`` for every message a checking layer drops, as it counts
        it in :meth:`rejected_counts` -- on whatever thread checked it (a receive thread
        over Zenoh), so ``callback`` must be thread-safe. Default: this transport drops
        nothing, so it is never called."""

    def _tell_arrival(self, sender: int, sent_tick: int | None) -> None:
        """Tell every :meth:`watch_arrivals` callback of one arrival."""
        for watcher in self._arrival_watchers:
            watcher(sender, sent_tick)

    def _delivered(self, delivery: Delivery) -> None:
        """For transports that deliver at once: call after each delivery to a subscriber."""
        if self._arrival_watchers:
            sender = sender_of(delivery.key)
            if sender is not None:
                self._tell_arrival(sender, delivery.sent_tick)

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
