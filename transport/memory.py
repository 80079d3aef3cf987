"""In-process transport: a shared :class:`MemoryBus` and one :class:`MemoryTransport` per agent.

Deterministic: a publish schedules each matching subscriber's callback with
``loop.call_soon`` in subscription-creation order, so the same program yields the same order
of deliveries. Nothing is copied except that payloads are frozen to ``bytes``.

Routing does not scan unrelated subscriptions: the bus keeps, per concrete key, the tuple of
subscriptions that match it (computed on the first publish to that key, kept until the next
subscribe or close), and every key expression is validated and split once, when it is
subscribed. Subscriptions without a wildcard are indexed by their key, so computing a route
looks at that key's subscriptions and the wildcard ones only (N UAVs: N^2 subscriptions,
O(N) per route). A publish on a known key costs one dictionary lookup plus one ``call_soon``
for all its subscribers on the publishing loop (run one after the other, in subscription
order: the order of one ``call_soon`` each), one per subscriber on another loop.

Liveliness tokens are reference-counted per key: subscribers see ``(key, True)`` when the
first token on a key appears and ``(key, False)`` when the last one is withdrawn. (Zenoh
1.x differs when two sessions declare the *same* key: it reports the key dead as soon as
either token goes. Use one token key per role.)
"""

from __future__ import annotations

import asyncio
import itertools
import threading
from collections.abc import Callable
from typing import Self

from transport.base import Delivery, DeliveryCallback, LivelinessCallback, Subscription, Transport
from transport.base import loop_dispatcher, validate_sent_tick
from transport.keys import chunks_intersect, parse_key, parse_key_expr

__all__ = ["MemoryBus", "MemoryTransport"]


class _MemHandle:
    """A subscription or token of a :class:`MemoryTransport`: ``close()`` runs ``on_close``
    once (idempotent)."""

    __slots__ = ("closed", "_on_close")

    def __init__(self, on_close: Callable[[Self], None]) -> None:
        self.closed = False
        self._on_close = on_close

    def close(self: Self) -> None:
        if not self.closed:
            self.closed = True
            self._on_close(self)


class _MemToken(_MemHandle):
    """A liveliness token; close() withdraws it."""

    __slots__ = ("key",)

    def __init__(self, key: str, on_close: Callable[[Self], None]) -> None:
        super().__init__(on_close)
        self.key = key


class _MemMatcher(_MemHandle):
    """A subscription on the bus (``chunks``: its key expression, validated and split;
    ``schedule``: runs a call on the subscriber's loop)."""

    __slots__ = ("key_expr", "chunks", "schedule", "loop", "order")

    def __init__(
        self, key_expr: str, schedule: Callable[..., None], on_close: Callable[[Self], None],
        loop: asyncio.AbstractEventLoop | None = None,
    ) -> None:
        super().__init__(on_close)
        self.key_expr = key_expr
        self.chunks = parse_key_expr(key_expr)
        self.schedule = schedule
        self.loop = loop  # the subscriber's loop (None: unknown, always ``schedule``)
        self.order = 0  # creation order on the bus (set when added)


class _MemSubscription(_MemMatcher):
    """A data subscription of transport ``owner``, whose arrival watchers are told after each
    delivery (:meth:`Transport._delivered`)."""

    __slots__ = ("callback", "owner")

    def __init__(self, key_expr: str, callback: DeliveryCallback, owner: Transport,
                 schedule: Callable[..., None], on_close: Callable[[Self], None],
                 loop: asyncio.AbstractEventLoop | None = None) -> None:
        super().__init__(key_expr, schedule, on_close, loop)
        self.callback = callback
        self.owner = owner

    def deliver(self, delivery: Delivery) -> None:
        """Run on the subscriber's loop; drops deliveries that arrive after close()."""
        if not self.closed:
            self.callback(delivery)
            if self.owner._arrival_watchers:
                self.owner._delivered(delivery)


class _MemLivelinessSubscription(_MemMatcher):
    """A liveliness subscription."""

    __slots__ = ("callback",)

    def __init__(self, key_expr: str, callback: LivelinessCallback,
                 schedule: Callable[..., None], on_close: Callable[[Self], None]) -> None:
        super().__init__(key_expr, schedule, on_close)
        self.callback = callback

    def deliver(self, key: str, alive: bool) -> None:
        if not self.closed:
            self.callback(key, alive)


def _deliver_all(targets: tuple[_MemSubscription, ...], delivery: Delivery) -> None:
    """Every subscription of ``targets`` (all on the running loop) gets ``delivery``, in
    order; one that raises is reported to the loop's exception handler, as a ``call_soon``
    callback's would be, and the rest still get it."""
    for sub in targets:
        try:
            if not sub.closed:  # sub.deliver's, without its call (N - 1 per publish)
                sub.callback(delivery)
                if sub.owner._arrival_watchers:
                    sub.owner._delivered(delivery)
        except (SystemExit, KeyboardInterrupt):
            raise
        except BaseException as exc:
            asyncio.get_running_loop().call_exception_handler({
                "message": f"Exception in a delivery callback on {delivery.key!r}",
                "exception": exc,
            })


def _schedule_deliveries(targets: tuple[_MemSubscription, ...], delivery: Delivery) -> None:
    """Schedule ``delivery`` to every subscription of ``targets``: one ``call_soon`` for all
    when they are all on the calling thread's running loop (the same order as one each),
    else one scheduling per subscription."""
    if not targets:
        return
    try:
        running: asyncio.AbstractEventLoop | None = asyncio.get_running_loop()
    except RuntimeError:
        running = None
    if running is not None and all(sub.loop is running for sub in targets):
        running.call_soon(_deliver_all, targets, delivery)
        return
    for sub in targets:
        sub.schedule(sub.deliver, delivery)


class MemoryBus:
    """The shared medium of one process: subscriptions and liveliness tokens of all transports.

    Thread-safe for registration; deliveries are scheduled on each subscriber's own loop.
    """

    ROUTE_CACHE_MAX = 65536
    """Concrete keys whose matching subscriptions are kept; the cache is emptied when full."""

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._subs: dict[int, _MemSubscription] = {}  # creation order = delivery order
        self._exact: dict[str, dict[int, _MemSubscription]] = {}  # no wildcard: by key
        self._wild: dict[int, _MemSubscription] = {}  # with a wildcard, creation order
        self._order = itertools.count()
        self._routes: dict[str, tuple[_MemSubscription, ...]] = {}  # key -> matching subs
        self._live_subs: dict[int, _MemLivelinessSubscription] = {}
        self._tokens: dict[str, int] = {}  # key -> number of live tokens, insertion-ordered

    # -- data -------------------------------------------------------------------------

    def _route(self, key: str) -> tuple[_MemSubscription, ...]:
        """The subscriptions matching the concrete ``key``, in creation order (ValueError if
        ``key`` is not a valid concrete key). Matched once per key until the next change."""
        with self._lock:
            targets = self._routes.get(key)
            if targets is None:
                chunks = parse_key(key)
                exact = tuple(self._exact.get(key, {}).values())
                wild = [s for s in self._wild.values() if chunks_intersect(s.chunks, chunks)]
                targets = (tuple(sorted((*exact, *wild), key=lambda s: s.order)) if wild
                           else exact)
                if len(self._routes) >= self.ROUTE_CACHE_MAX:
                    self._routes.clear()
                self._routes[key] = targets
            return targets

    def _publish(self, delivery: Delivery) -> None:
        _schedule_deliveries(self._route(delivery.key), delivery)

    @staticmethod
    def _exact_key(sub: _MemSubscription) -> str | None:
        """The key a subscription without a wildcard matches (None: it has one)."""
        return None if "*" in sub.chunks or "**" in sub.chunks else sub.key_expr

    def _add_sub(self, sub: _MemSubscription) -> None:
        with self._lock:
            sub.order = next(self._order)
            self._subs[id(sub)] = sub
            key = self._exact_key(sub)
            if key is None:
                self._wild[id(sub)] = sub
            else:
                self._exact.setdefault(key, {})[id(sub)] = sub
            self._routes.clear()

    def _remove_sub(self, sub: _MemSubscription) -> None:
        with self._lock:
            if self._subs.pop(id(sub), None) is not None:
                key = self._exact_key(sub)
                if key is None:
                    self._wild.pop(id(sub), None)
                else:
                    same = self._exact.get(key, {})
                    same.pop(id(sub), None)
                    if not same:
                        self._exact.pop(key, None)
                self._routes.clear()

    # -- liveliness -------------------------------------------------------------------

    def _add_live_sub(self, sub: _MemLivelinessSubscription) -> None:
        with self._lock:
            self._live_subs[id(sub)] = sub
            history = [k for k in self._tokens if chunks_intersect(sub.chunks, parse_key(k))]
        for key in history:
            sub.schedule(sub.deliver, key, True)

    def _remove_live_sub(self, sub: _MemLivelinessSubscription) -> None:
        with self._lock:
            self._live_subs.pop(id(sub), None)

    def _notify_liveliness(self, key: str, alive: bool) -> None:
        with self._lock:
            chunks = parse_key(key)
            targets = [s for s in self._live_subs.values() if chunks_intersect(s.chunks, chunks)]
        for sub in targets:
            sub.schedule(sub.deliver, key, alive)

    def _add_token(self, key: str) -> None:
        with self._lock:
            count = self._tokens.get(key, 0)
            self._tokens[key] = count + 1
        if count == 0:
            self._notify_liveliness(key, True)

    def _remove_token(self, key: str) -> None:
        with self._lock:
            count = self._tokens.get(key, 0)
            if count <= 1:
                self._tokens.pop(key, None)
            else:
                self._tokens[key] = count - 1
        if count == 1:
            self._notify_liveliness(key, False)

    @property
    def tokens(self) -> tuple[str, ...]:
        """Keys of the live tokens, in declaration order."""
        with self._lock:
            return tuple(self._tokens)


class MemoryTransport(Transport):
    """One endpoint on a :class:`MemoryBus`. Several may share a bus (one per agent)."""

    def __init__(self, bus: MemoryBus) -> None:
        self._bus = bus
        self._owned: dict[int, Subscription] = {}  # subscriptions and tokens, for close()

    @property
    def bus(self) -> MemoryBus:
        """The bus this transport is attached to."""
        return self._bus

    def _forget(self, handle: Subscription) -> None:
        self._owned.pop(id(handle), None)

    async def publish(self, key: str, payload: bytes, *, sent_tick: int | None = None) -> None:
        """Schedule delivery to every matching subscriber (``call_soon``, FIFO)."""
        self._check_open(f"publish on {key!r}")
        validate_sent_tick(sent_tick)
        targets = self._bus._route(key)  # validates the key (once per key)
        data = payload if type(payload) is bytes else bytes(payload)
        _schedule_deliveries(targets, Delivery(key=key, payload=data, sent_tick=sent_tick))

    async def subscribe(self, key_expr: str, callback: DeliveryCallback) -> Subscription:
        """Subscribe; callbacks run on the calling loop."""
        self._check_open(f"subscribe to {key_expr!r}")
        loop = asyncio.get_running_loop()
        schedule = loop_dispatcher(loop)

        def on_close(s: _MemSubscription) -> None:
            self._bus._remove_sub(s)
            self._forget(s)

        # validates key_expr (ValueError) before anything is registered
        sub = _MemSubscription(key_expr, callback, self, schedule, on_close, loop)
        self._owned[id(sub)] = sub
        self._bus._add_sub(sub)
        return sub

    async def declare_liveliness(self, key: str) -> Subscription:
        """Declare a token on the concrete ``key``."""
        self._check_open(f"declare liveliness token {key!r}")
        parse_key(key)

        def on_close(t: _MemToken) -> None:
            self._bus._remove_token(t.key)
            self._forget(t)

        token = _MemToken(key, on_close)
        self._owned[id(token)] = token
        self._bus._add_token(key)
        return token

    async def subscribe_liveliness(
        self, key_expr: str, callback: LivelinessCallback
    ) -> Subscription:
        """Subscribe to token changes; existing tokens are reported first (history)."""
        self._check_open(f"subscribe to liveliness {key_expr!r}")
        schedule = loop_dispatcher(asyncio.get_running_loop())

        def on_close(s: _MemLivelinessSubscription) -> None:
            self._bus._remove_live_sub(s)
            self._forget(s)

        sub = _MemLivelinessSubscription(key_expr, callback, schedule, on_close)  # validates
        self._owned[id(sub)] = sub
        self._bus._add_live_sub(sub)
        return sub

    async def close(self) -> None:
        """Close subscriptions first, then withdraw tokens (others see them vanish). Idempotent."""
        if self._closed:
            return
        self._closed = True
        handles = list(self._owned.values())
        tokens = [h for h in handles if isinstance(h, _MemToken)]
        for h in handles:
            if not isinstance(h, _MemToken):
                h.close()
        for t in tokens:
            t.close()
        self._owned.clear()
