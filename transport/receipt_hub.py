"""One receipt of each UAV message per process, shared by the receivers of that process.

Every UAV hears every other UAV, so on a bus inside one process (the memory transport) a
prediction published once reaches N - 1 receivers, and each receiver's
:class:`~transport.impairments.ImpairedTransport` used to take it in on its own: a
subscription per sender per receiver (N^2 of them), and per receipt a placement in that
receiver's held queue and a release from it -- the same work N - 1 times.

When no link of the run is impaired (:attr:`ReceiptHub.serves` of the policy: no loss,
jitter, reordering, duplicates, windows, link-quality input or sender capacity) a message's
fate is the same at every receiver: held until ``sent_tick + 1 + delay_ticks``. A
:class:`ReceiptHub` then takes each message in once for the whole process: one subscription
per key (on its own inner transport, checked once if that is an authenticating one), one
entry per message in a queue by release tick. Each receiver's impaired transport registers
its :meth:`~transport.impairments.ImpairedTransport.subscribe_batches` keys with the hub and,
at each tick gate, takes from the hub's queue the copies due for it, in the order the
receiver's own queue would have released them (release tick, then arrival).

What a receiver is told is what its own impaired transport would have told it, message for
message: the arrival notices (:meth:`~transport.base.Transport.watch_arrivals`) at arrival,
the copies at their release tick, a copy whose release tick the receiver has already passed
delivered at once and counted late, nothing from before it subscribed. One difference:
a receiver gets what reaches the hub after it registers, where its own subscription on the
memory bus gets what was published after it subscribed (the bus routes at publish); they
differ only for a message published before and still on its way when a receiver subscribes.
In a lockstep run nothing is on its way then (agents subscribe before tick 0, and a
restarted one before the world sends the tick it rejoins at, when every message of the
previous tick has been delivered). Moves bytes only.

A take that releases one tick of copies, all of them for every receiver on their keys, is
handed over as a :class:`ReleasedBatch`: the receiver's copies, and the
:class:`SharedRelease` they come from (the same object at every receiver of the process),
so that a consumer may work out once per process what the copies of a tick say together.
"""

from __future__ import annotations

import bisect
import functools
import threading
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import NamedTuple, Protocol, overload

from transport.base import ArrivalsView, Delivery, Subscription, Transport
from transport.keys import sender_of

__all__ = ["LinkDelays", "ReceiptHub", "HubReceiver", "ReleasedBatch", "SharedRelease"]


class SharedRelease:
    """The copies a hub released at tick ``tick`` for every receiver listening on their
    keys, in release order: one object, shared by every receiver of the hub (``stream``)
    that takes them. A receiver's batch holds those of them on its keys."""

    __slots__ = ("stream", "tick", "deliveries", "key_counts", "keys", "__weakref__")

    def __init__(self, stream: object, tick: int, deliveries: tuple[Delivery, ...],
                 key_counts: dict[str, int] | None = None) -> None:
        """``key_counts``: the copies per key of ``deliveries`` when already counted (read
        only; counted here if None)."""
        self.stream = stream
        self.tick = tick
        self.deliveries = deliveries
        if key_counts is None:
            key_counts = {}
            for delivery in deliveries:
                key_counts[delivery.key] = key_counts.get(delivery.key, 0) + 1
        self.key_counts = key_counts  # copies per key
        self.keys = frozenset(key_counts)


class ReleasedBatch(Sequence[Delivery]):
    """A receiver's copies of one :class:`SharedRelease`: those not on the keys ``skip``
    (the release's keys it does not listen to), in order; listed when first read."""

    __slots__ = ("release", "_skip", "_length", "_items")

    def __init__(self, release: SharedRelease, skip: frozenset[str]) -> None:
        self.release = release
        self._skip = skip
        self._length = len(release.deliveries) - sum(release.key_counts[k] for k in skip)
        self._items: list[Delivery] | None = None

    def _listed(self) -> list[Delivery]:
        if self._items is None:
            skip = self._skip
            self._items = [d for d in self.release.deliveries if d.key not in skip]
        return self._items

    def __len__(self) -> int:
        return self._length

    @overload
    def __getitem__(self, index: int) -> Delivery: ...

    @overload
    def __getitem__(self, index: slice) -> list[Delivery]: ...

    def __getitem__(self, index: int | slice) -> Delivery | list[Delivery]:
        return self._listed()[index]

    def __iter__(self) -> Iterator[Delivery]:
        return iter(self._listed())


class _ReleaseSummary(NamedTuple):
    """What the copies queued for one release tick come to (made once per change)."""

    entries: int  # copies queued when it was made
    for_everyone: bool  # none of them is for one receiver alone
    first: int  # arrival number of the first
    by_sender: dict[int, int]  # copies per sender
    by_key: dict[str, int]  # copies per key
    keys: frozenset[str]


class LinkDelays(Protocol):
    """What a hub needs of the run's impairment policy
    (:class:`~transport.impairments.ImpairmentPolicy` is one)."""

    @property
    def only_delays(self) -> bool:
        """True if no link is impaired: every message is only delayed."""
        ...

    @property
    def uniform_delay_ticks(self) -> int | None:
        """The delay of every link, ticks (None: links differ)."""
        ...

    def delay_ticks(self, sender: int, receiver: int) -> int:
        """The delay of link ``sender -> receiver``, ticks."""
        ...


class HubReceiver:
    """One receiver's registration (one :meth:`ImpairedTransport.subscribe_batches`): its
    keys, the first arrival it may get (``since``), its tick gate, and what to call."""

    __slots__ = ("receiver", "keys", "since", "now", "deliver_now", "owner", "closed",
                 "late", "held_at_close", "arrived_before", "arrived_at_close",
                 "rejected_before", "rejected_cache", "view_only", "nudge", "unheard")

    def __init__(self, receiver: int, keys: frozenset[str], owner: Transport,
                 deliver_now: Callable[[Delivery], None]) -> None:
        self.receiver = receiver
        self.keys = keys
        self.since = 0  # arrival number of the first message this receiver may get
        self.now: int | None = None  # the receiver's last tick gate
        self.owner = owner  # the receiver's transport: its arrival watchers are told
        self.deliver_now = deliver_now  # a late copy, handed over at once
        self.closed = False
        self.late: dict[int, int] = {}  # sender -> copies delivered late
        # key -> messages that had reached the hub on it when this receiver came / left
        self.arrived_before: dict[str, int] = {}
        self.arrived_at_close: dict[str, int] | None = None
        self.held_at_close: dict[int, int] = {}  # sender -> copies still queued at close
        # key -> reason -> drops on it before it registered; and (drops seen, its counts)
        self.rejected_before: dict[str, dict[str, int]] = {}
        self.rejected_cache: tuple[int, dict[str, int]] = (0, {})
        # its owner reads the hub's arrivals view (ReceiptHub.arrivals_view) instead of
        # being told of each arrival; ``nudge``: what to call at an arrival meanwhile
        self.view_only = False
        self.nudge: Callable[[], None] | None = None
        # (the hub's key version, the hub's keys it does not listen to) when worked out
        self.unheard: tuple[int, frozenset[str]] | None = None


class ReceiptHub:
    """The shared receipt of one process's UAV messages (see the module docstring).

    ``inner``: the transport the hub subscribes through (on the receivers' bus);
    ``policy``: the run's impairment policy, which :meth:`serves` must accept.
    """

    def __init__(self, inner: Transport, policy: LinkDelays, *,
                 checked: Callable[[Transport], Transport] | None = None) -> None:
        """``checked``: the checking layer each key's subscription goes through, made per
        key over ``inner`` (an authenticating one: what it drops on a key is counted for
        every receiver of that key, as each receiver's own layer counted it)."""
        if not self.serves(policy):
            raise ValueError("a ReceiptHub serves only a policy with no impaired link")
        self._inner = inner
        self._policy = policy
        self._checked = checked
        self._key_layers: list[Transport] = []  # the per-key checking layers made
        # drops by the checking layers, per key and reason (written on receive threads)
        self._rejected: dict[str, dict[str, int]] = {}
        self._rejected_lock = threading.Lock()
        self.rejections_seen = 0  # counted drops so far: a receiver's cache is fresh while equal
        self._arrivals = 0  # messages taken in so far (their arrival numbers)
        # per release tick, in arrival order: (arrival number, key, sender, delivery, the
        # one receiver it is for or None: every receiver listening on its key)
        self._due: dict[int, list[tuple[int, str, int, Delivery, HubReceiver | None]]] = {}
        self._takes = 0  # tick gates since the queue was last trimmed
        self._key_arrivals: dict[str, int] = {}  # key -> messages taken in on it
        self._arrivals_version = 0  # changes of _key_arrivals
        self._arrivals_snapshot: tuple[int, dict[str, int]] = (-1, {})
        # release tick -> what its copies come to (pending's counts, the shared release's)
        self._summaries: dict[int, _ReleaseSummary] = {}
        self._release_ticks: list[int] = []  # the ticks of _due, ascending
        self._subs: dict[str, Subscription] = {}  # key -> the hub's one subscription
        self._subscribing: set[str] = set()  # keys whose subscription is being declared
        # key -> how many receivers came listening on it, and how many of them left (both
        # Counters, counted in C); a key none listens to any more is in neither
        self._listening: Counter[str] = Counter()
        self._left: Counter[str] = Counter()
        # the receivers by id, in registration order; and those of them told of each
        # arrival (not reading the view). A key's listeners are the receivers with it among
        # their keys, in this order: kept per receiver, not per key (every receiver of a
        # process hears every other UAV, so a per-key table cost N^2 entries to build)
        self._receivers: dict[int, HubReceiver] = {}
        self._told: dict[int, HubReceiver] = {}
        self._latest_now: int | None = None  # the most advanced receiver's tick gate
        # release tick -> (its copies as first taken, entries then, the count of keys left
        # then or -1 if a key of it was already left) or None: not shared (a copy for one
        # receiver alone in it, or one added after it was first taken)
        self._shared: dict[int, tuple[SharedRelease, int, int] | None] = {}
        # changes of the set of keys listened to (any, and the keys left: none listens)
        self._keys_version = 0
        self._keys_dropped = 0
        # key -> the newest sent tick that reached the hub on it (arrivals_view), how many
        # keys have each newest tick, and the view-only receivers with a nudge set (by id)
        self._newest_sent: dict[str, int] = {}
        self._newest_by_tick: dict[int, int] = {}
        self._view = ArrivalsView(self._newest_sent, self._newest_by_tick)
        self._nudged: dict[int, HubReceiver] = {}

    @staticmethod
    def serves(policy: LinkDelays) -> bool:
        """True if no link of ``policy`` is impaired: every message is only delayed."""
        return policy.only_delays

    @property
    def inner(self) -> Transport:
        return self._inner

    async def register(self, receiver: HubReceiver) -> None:
        """Deliver the messages on ``receiver.keys`` arriving from now on to ``receiver``
        (whose tick gate is ``receiver.now``: a copy due by then is delivered at once)."""
        keys = receiver.keys
        receiver.since = self._arrivals
        # (only the keys with arrivals: the others' count is 0; none at a run's start)
        receiver.arrived_before = {key: n for key, n in self._key_arrivals.items()
                                   if key in keys}
        if receiver.now is not None and (self._latest_now is None
                                         or receiver.now > self._latest_now):
            self._latest_now = receiver.now
        rid = id(receiver)
        self._receivers[rid] = receiver
        with self._rejected_lock:  # what was dropped before it came is not its own
            receiver.rejected_before = {key: dict(counts)
                                        for key, counts in self._rejected.items() if key in keys}
        self._told[rid] = receiver
        # every key taken for this receiver before the first await: a receiver registering
        # meanwhile (agents of a process start together) neither subscribes a key again
        # nor misses one
        self._listening.update(keys)
        self._keys_version += 1
        subs, subscribing = self._subs, self._subscribing
        new_keys = [] if keys <= subs.keys() else [
            key for key in keys if key not in subs and key not in subscribing]
        subscribing.update(new_keys)
        for key in new_keys:
            layer = self._inner
            if self._checked is not None:
                layer = self._checked(self._inner)
                self._key_layers.append(layer)
                layer.watch_rejections(functools.partial(self._on_rejected, key))
            try:
                self._subs[key] = await layer.subscribe(key, self._on_arrival)
            finally:
                self._subscribing.discard(key)

    @staticmethod
    def can_share_arrivals(receiver: HubReceiver) -> bool:
        """True if ``receiver`` came before anything arrived on its keys: what reached the
        hub on them since has reached it (:meth:`arrivals_view`)."""
        return not receiver.closed and not any(receiver.arrived_before.values())

    def arrivals_view(self, receiver: HubReceiver) -> ArrivalsView:
        """For a receiver that :meth:`can_share_arrivals`: the live view ``key -> newest sent
        tick`` of every arrival on the hub's keys; from now on ``receiver``'s owner is no
        longer told of each arrival (:meth:`set_nudge` instead)."""
        if not self.can_share_arrivals(receiver):
            raise ValueError("this receiver came after arrivals on its keys")
        receiver.view_only = True
        self._told.pop(id(receiver), None)
        return self._view

    def set_nudge(self, receiver: HubReceiver, nudge: Callable[[], None] | None) -> None:
        """Call ``nudge()`` at each arrival on ``receiver``'s keys (None: stop)."""
        receiver.nudge = nudge
        if nudge is None:
            self._nudged.pop(id(receiver), None)
        else:
            self._nudged[id(receiver)] = receiver

    def _on_rejected(self, key: str, reason: str) -> None:
        """A checking layer dropped a message on ``key`` (any thread)."""
        with self._rejected_lock:
            counts = self._rejected.setdefault(key, {})
            counts[reason] = counts.get(reason, 0) + 1
            self.rejections_seen += 1

    def rejected_counts(self, receiver: HubReceiver) -> dict[str, int]:
        """What the checking layers dropped on ``receiver``'s keys since it registered, by
        reason (what its own checking layer would have counted)."""
        totals: dict[str, int] = {}
        with self._rejected_lock:
            for key, counts in self._rejected.items():
                if key in receiver.keys:
                    before = receiver.rejected_before.get(key, {})
                    for reason, n in counts.items():
                        if n > before.get(reason, 0):
                            totals[reason] = totals.get(reason, 0) + n - before.get(reason, 0)
        return totals

    def unregister(self, receiver: HubReceiver) -> None:
        """Stop delivering to ``receiver``; a key nobody wants any more is unsubscribed."""
        if receiver.closed:
            return
        receiver.held_at_close = self.pending(receiver)
        receiver.arrived_at_close = self._arrivals_now()
        receiver.rejected_cache = (-1, self.rejected_counts(receiver))  # no more after
        receiver.closed = True
        rid = id(receiver)
        del self._receivers[rid]
        self._nudged.pop(rid, None)
        self._told.pop(rid, None)
        listening, left, subs = self._listening, self._left, self._subs
        left.update(receiver.keys)
        for key in [key for key in receiver.keys if left[key] == listening[key]]:
            del listening[key], left[key]
            self._keys_version += 1
            self._keys_dropped += 1
            sub = subs.pop(key, None)
            if sub is not None:
                sub.close()
        self._forget_released()

    def _arrivals_now(self) -> dict[str, int]:
        """``key -> messages taken in on it`` so far: one copy per change, shared (read
        only) by the receivers that leave meanwhile (every agent at a run's end)."""
        version, snapshot = self._arrivals_snapshot
        if version != self._arrivals_version:
            snapshot = dict(self._key_arrivals)
            self._arrivals_snapshot = (self._arrivals_version, snapshot)
        return snapshot

    def _on_arrival(self, delivery: Delivery) -> None:
        """The hub's subscription callback (loop thread): queue the message once, tell each
        listening receiver of its arrival, hand it at once to one already past its release."""
        sender = sender_of(delivery.key)
        if sender is None or not self._listening.get(delivery.key):
            return
        self._key_arrivals[delivery.key] = self._key_arrivals.get(delivery.key, 0) + 1
        self._arrivals_version += 1
        sent = delivery.sent_tick
        if sent is not None:
            newest = self._newest_sent.get(delivery.key)
            if newest is None or sent > newest:
                self._newest_sent[delivery.key] = sent
                by_tick = self._newest_by_tick
                if newest is not None:
                    left = by_tick[newest] - 1
                    if left:
                        by_tick[newest] = left
                    else:
                        del by_tick[newest]
                by_tick[sent] = by_tick.get(sent, 0) + 1
            if self._nudged:
                for receiver in list(self._nudged.values()):
                    if delivery.key in receiver.keys and receiver.nudge is not None:
                        receiver.nudge()
        if sent is None:  # no sender tick: each receiver's own "now" is the base
            for receiver in self._listeners(delivery.key):
                base = receiver.now if receiver.now is not None else 0
                self._queue_one(receiver, sender, delivery, base)
            return
        number = self._arrivals
        self._arrivals += 1
        delay = self._policy.uniform_delay_ticks
        if delay is None:  # per-link delays: each receiver its own release
            for receiver in self._listeners(delivery.key):
                own = sent + 1 + self._policy.delay_ticks(sender, receiver.receiver)
                self._place(receiver, number, delivery, sender, own)
            return
        release = sent + 1 + delay
        latest = self._latest_now
        if latest is not None and release <= latest:  # some receiver is already past it
            for receiver in self._listeners(delivery.key):
                self._place(receiver, number, delivery, sender, release)
            return
        due = self._due.get(release)
        if due is None:
            due = self._due[release] = []
            bisect.insort(self._release_ticks, release)
        due.append((number, delivery.key, sender, delivery, None))
        if self._told:
            key = delivery.key
            for receiver in list(self._told.values()):
                if key in receiver.keys:
                    for watcher in receiver.owner._arrival_watchers:
                        watcher(sender, sent)

    def _listeners(self, key: str) -> list[HubReceiver]:
        """The receivers listening on ``key``, in registration order."""
        return [receiver for receiver in self._receivers.values() if key in receiver.keys]

    def _queue_one(self, receiver: HubReceiver, sender: int, delivery: Delivery,
                   base: int) -> None:
        """A message without a sender tick: placed for ``receiver`` alone."""
        number = self._arrivals
        self._arrivals += 1
        release = base + 1 + self._policy.delay_ticks(sender, receiver.receiver)
        self._place(receiver, number, delivery, sender, release)

    def _place(self, receiver: HubReceiver, number: int, delivery: Delivery, sender: int,
               release: int) -> None:
        """One receiver's copy: at once (late) if its gate is past ``release``, else queued
        for it alone (its key in the entry names it)."""
        if receiver.now is not None and release <= receiver.now:
            receiver.late[sender] = receiver.late.get(sender, 0) + 1
            receiver.deliver_now(delivery)
        else:
            due = self._due.get(release)
            if due is None:
                due = self._due[release] = []
                bisect.insort(self._release_ticks, release)
            due.append((number, delivery.key, sender, delivery, receiver))
        if not receiver.view_only:
            for watcher in receiver.owner._arrival_watchers:
                watcher(sender, delivery.sent_tick)

    def take(self, receiver: HubReceiver, tick: int) -> Sequence[Delivery]:
        """The copies due for ``receiver`` at its tick gate ``tick`` (release tick <= tick,
        not taken before), in release order."""
        previous = receiver.now
        receiver.now = tick
        if self._latest_now is None or tick > self._latest_now:
            self._latest_now = tick
        ticks = self._release_ticks
        start = 0 if previous is None else bisect.bisect_right(ticks, previous)
        stop = bisect.bisect_right(ticks, tick)
        keys, since = receiver.keys, receiver.since
        out: Sequence[Delivery] | None = None
        if stop - start == 1:  # one tick's copies: shared, if all are for everyone
            shared = self._shared_release(ticks[start])
            if shared is not None and since <= self._due[ticks[start]][0][0]:
                batch = ReleasedBatch(shared, self._unheard_in(receiver, ticks[start], shared))
                out = batch if len(batch) else []
        if out is None:
            listed: list[Delivery] = []
            for release in ticks[start:stop]:
                listed += [delivery for number, key, _, delivery, target in self._due[release]
                           if number >= since and (target is receiver if target is not None
                                                   else key in keys)]
            out = listed
        self._takes += 1
        if self._takes >= len(self._receivers):  # about once a round of every receiver
            self._forget_released()
        return out

    def _unheard_in(self, receiver: HubReceiver, release: int,
                    shared: SharedRelease) -> frozenset[str]:
        """The keys of ``shared`` (the copies released at ``release``) that ``receiver``
        does not listen to: ``shared.keys - receiver.keys``, found among the few keys
        the hub listens to for others alone (every receiver hears every other UAV) while
        no key was left since the release was made (its keys are all still listened to)."""
        known = self._shared.get(release)
        if known is None or known[2] != self._keys_dropped:
            return shared.keys - receiver.keys
        unheard = receiver.unheard
        if unheard is None or unheard[0] != self._keys_version:
            keys = receiver.keys
            unheard = receiver.unheard = (
                self._keys_version, frozenset(k for k in self._listening if k not in keys))
        release_keys = shared.keys
        return frozenset(k for k in unheard[1] if k in release_keys)

    def _shared_release(self, release: int) -> SharedRelease | None:
        """The copies due at ``release`` as one :class:`SharedRelease`, made at its first
        take; None if one is for a single receiver or was queued after that take."""
        entries = self._due[release]
        if release in self._shared:
            known = self._shared[release]
            if known is None or known[1] == len(entries):
                return None if known is None else known[0]
            self._shared[release] = None
            return None
        summary = self._summary(release)
        if not summary.for_everyone:
            self._shared[release] = None
            return None
        shared = SharedRelease(self, release, tuple(entry[3] for entry in entries),
                               summary.by_key)
        # (the count of keys left then, when every key of it was still listened to)
        self._shared[release] = (shared, len(entries), self._keys_dropped
                                 if shared.keys <= self._listening.keys() else -1)
        return shared

    def _summary(self, release: int) -> _ReleaseSummary:
        """What the copies queued for ``release`` come to, made again when more were queued."""
        entries = self._due[release]
        summary = self._summaries.get(release)
        if summary is None or summary.entries != len(entries):
            by_sender: dict[int, int] = {}
            by_key: dict[str, int] = {}
            for _, key, sender, _, _ in entries:
                by_sender[sender] = by_sender.get(sender, 0) + 1
                by_key[key] = by_key.get(key, 0) + 1
            summary = _ReleaseSummary(len(entries), all(entry[4] is None for entry in entries),
                                      entries[0][0], by_sender, by_key, frozenset(by_key))
            self._summaries[release] = summary
        return summary

    def link_counts(self, receiver: HubReceiver) -> dict[int, tuple[int, int, int]]:
        """Per sender: ``(arrived, delivered, late)`` copies of ``receiver`` (none is lost:
        delivered = arrived - still queued)."""
        now = receiver.arrived_at_close
        if now is None:
            now = self._key_arrivals
        waiting = receiver.held_at_close if receiver.closed else self.pending(receiver)
        counts: dict[int, tuple[int, int, int]] = {}
        for key in receiver.keys:
            arrived = now.get(key, 0) - receiver.arrived_before.get(key, 0)
            sender = sender_of(key)
            if arrived and sender is not None:
                a, d, late = counts.get(sender, (0, 0, 0))
                counts[sender] = (a + arrived, d, late)
        for sender, (a, _, _) in list(counts.items()):
            counts[sender] = (a, a - waiting.get(sender, 0), receiver.late.get(sender, 0))
        return counts

    def pending(self, receiver: HubReceiver) -> dict[int, int]:
        """Copies queued for ``receiver`` and not yet taken, per sender."""
        ticks = self._release_ticks
        start = 0 if receiver.now is None else bisect.bisect_right(ticks, receiver.now)
        counts: dict[int, int] = {}
        for release in ticks[start:]:
            entries = self._due[release]
            _, for_everyone, first, by_sender, by_key, keys = self._summary(release)
            if for_everyone and receiver.since <= first:
                # every copy of the release less those on keys it does not listen to
                if not counts:
                    counts = dict(by_sender)
                else:
                    for sender, n in by_sender.items():
                        counts[sender] = counts.get(sender, 0) + n
                for key in keys - receiver.keys:
                    skipped = sender_of(key)
                    assert skipped is not None
                    counts[skipped] -= by_key[key]
                    if not counts[skipped]:
                        del counts[skipped]
                continue
            for number, key, sender, delivery, target in entries:
                if number >= receiver.since and (target is receiver if target is not None
                                                 else key in receiver.keys):
                    counts[sender] = counts.get(sender, 0) + 1
        return counts

    def _forget_released(self) -> None:
        """Drop the queue's ticks every receiver has passed."""
        self._takes = 0
        if not self._receivers:
            self._due.clear()
            self._shared.clear()
            self._summaries.clear()
            self._release_ticks.clear()
            return
        gates = [r.now for r in self._receivers.values() if r.now is not None]
        if len(gates) < len(self._receivers):
            return
        oldest = min(gates)
        cut = bisect.bisect_right(self._release_ticks, oldest)
        if cut:
            for release in self._release_ticks[:cut]:
                del self._due[release]
                self._shared.pop(release, None)
                self._summaries.pop(release, None)
            del self._release_ticks[:cut]

    async def close(self) -> None:
        """Close the hub's subscriptions and per-key checking layers (not its inner
        transport)."""
        for sub in self._subs.values():
            sub.close()
        self._subs.clear()
        self._listening.clear()
        self._left.clear()
        self._told.clear()
        for layer in self._key_layers:
            await layer.close()
        self._key_layers.clear()

