"""Seeded network impairments per directed link, applied on the receive side of one receiver.

Time is simulated: every delay is in *ticks*, and held deliveries are released only when the
agent calls :meth:`ImpairedTransport.advance_to` (at the start of each tick), so lockstep runs
stay deterministic whatever the wall-clock timing.

For a delivery on a key naming a sending UAV (``keys.sender_of(key)`` not None and not the
receiver itself), in this order:

1. the link's random draws are taken (always five uniforms per message, so streams stay
   aligned whatever the parameters): loss, Gilbert-Elliott transition, jitter, reorder,
   duplicate. A link without any impairment (no loss model, jitter, reorder or duplicates)
   draws none: every fate would be "delivered, no extra delay", and each link has its own
   stream;
2. a loss draw drops it (counted ``lost``);
3. ``release = base + 1 + delay_ticks + jitter`` (+ ``reorder_extra_ticks`` when the reorder
   draw hits), with ``base = sent_tick`` if the sender gave one, else the receiver's current
   tick (0 before the first ``advance_to``). Delay 0 therefore means "usable at the next
   tick", the natural one-step delay of distributed MPC;
4. a duplicate draw adds a second copy released one tick later (counted ``duplicated``);
5. a copy whose release tick is ``<=`` the last tick given to ``advance_to`` (its release
   point has already gone by) is delivered at once and counted ``late``; others are held.

Two inputs beyond the fixed per-link parameters, both off by default (then nothing of the
above changes, draw for draw):

* a sender's transmit capacity (``ImpairmentPolicy.capacity_bytes_per_tick``): every message
  of a sender first goes through that sender's queue (:class:`~transport.capacity.SenderQueue`,
  simulated by each receiver from the sender's messages in order, so every receiver computes
  the same queue): it is dropped when the queue is full (counted ``lost`` and ``queue_full``),
  else its release is later by the queue's extra delay (``queued``);
* a link-quality input (``ImpairmentPolicy.link_quality``): the receiver is told, tick by
  tick (:meth:`ImpairedTransport.set_link_loss`), the chance that a message from each sender
  is lost; a message sent at tick ``k`` meets the newest chance told at a tick before ``k``
  (in lockstep the receiver has always been told tick ``k - 1`` by then: it answered that
  tick), and is lost (``lost`` and ``radio_lost``) when one more uniform, from the link's
  own radio stream (``spawn_key=(sender, receiver, 1)``), falls below it.

Both are applied after the five draws and before the windows, in this order: queue, then
the loss draw of step 2, then the link-quality draw (always taken when on).

Everything else (world keys, liveliness, the receiver's own keys) passes straight through.

Time-windowed overrides (:class:`LinkWindow`, in ``ImpairmentPolicy.windows``), applied after
the draws (which are always taken, so the streams stay aligned): a ``cut`` window drops every
message of its links whose send tick (else the receiver's tick) is in ``[start_tick,
end_tick)`` (counted ``lost``: a partition); a ``hold`` window holds every copy of its links
whose release tick falls in ``[start_tick, end_tick)`` until ``end_tick``, when they are
released at once (a stalled transport).

Randomness: each directed link (sender, receiver) has its own ``numpy`` Generator seeded by
``SeedSequence(entropy=seed, spawn_key=(sender, receiver))``; links are independent and the
same seed plus the same arrival order gives identical decisions.
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import heapq
import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Union

import numpy as np

from transport.base import BatchCallback, Delivery, DeliveryCallback, LivelinessCallback
from transport.base import ArrivalsView, Subscription, Transport
from transport.base import LinkCounters
from transport.capacity import SenderQueue
from transport.keys import sender_of, senders_of
from transport.receipt_hub import HubReceiver, ReceiptHub

__all__ = [
    "BernoulliLoss",
    "GilbertElliottLoss",
    "LossModel",
    "LinkImpairment",
    "ImpairmentPolicy",
    "LinkWindow",
    "ImpairedTransport",
]


# --------------------------------------------------------------------------- validation


def _check_probability(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a probability (float in [0, 1]), got {value!r}")
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")


def _check_ticks(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be a non-negative int (ticks), got {value!r}")


def _check_uav(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be a non-negative int (UAV id), got {value!r}")


# --------------------------------------------------------------------------- policy


@dataclass(frozen=True)
class BernoulliLoss:
    """Independent loss: each message is dropped with ``probability``."""

    probability: float

    def __post_init__(self) -> None:
        _check_probability("BernoulliLoss.probability", self.probability)

    @property
    def mean_loss_rate(self) -> float:
        """Long-run fraction of messages lost."""
        return float(self.probability)


@dataclass(frozen=True)
class GilbertElliottLoss:
    """Bursty loss: a Good/Bad Markov chain stepped once per message on the link.

    The chain starts in Good. A message is lost with ``loss_in_good`` / ``loss_in_bad``
    according to the state it meets; the chain then moves G->B with ``p_good_to_bad`` or
    B->G with ``p_bad_to_good``. With ``loss_in_bad=1`` and ``loss_in_good=0`` the mean
    burst length (consecutive losses) is ``1 / p_bad_to_good`` messages.
    """

    p_good_to_bad: float
    p_bad_to_good: float
    loss_in_good: float = 0.0
    loss_in_bad: float = 1.0

    def __post_init__(self) -> None:
        for f in ("p_good_to_bad", "p_bad_to_good", "loss_in_good", "loss_in_bad"):
            _check_probability(f"GilbertElliottLoss.{f}", getattr(self, f))

    @property
    def mean_burst_length(self) -> float:
        """Mean number of consecutive messages spent in Bad (``1/p_bad_to_good``)."""
        return math.inf if self.p_bad_to_good == 0 else 1.0 / self.p_bad_to_good

    @property
    def mean_loss_rate(self) -> float:
        """Stationary fraction of messages lost."""
        total = self.p_good_to_bad + self.p_bad_to_good
        pi_bad = 0.0 if total == 0 else self.p_good_to_bad / total
        return pi_bad * self.loss_in_bad + (1.0 - pi_bad) * self.loss_in_good


LossModel = Union[BernoulliLoss, GilbertElliottLoss]


@dataclass(frozen=True)
class LinkImpairment:
    """Impairment of one directed link. All times in ticks of simulated time.

    Attributes:
        delay_ticks: fixed extra delay beyond the natural one tick.
        jitter_ticks: extra delay drawn uniformly from the integers ``0..jitter_ticks``.
        loss: loss model, or None for no loss.
        duplicate_probability: chance that a second copy is delivered one tick later.
        reorder_probability: chance that a message is held ``reorder_extra_ticks`` more,
            letting later messages overtake it.
        reorder_extra_ticks: extra hold of a reordered message.
    """

    delay_ticks: int = 0
    jitter_ticks: int = 0
    loss: LossModel | None = None
    duplicate_probability: float = 0.0
    reorder_probability: float = 0.0
    reorder_extra_ticks: int = 2

    def __post_init__(self) -> None:
        _check_ticks("LinkImpairment.delay_ticks", self.delay_ticks)
        _check_ticks("LinkImpairment.jitter_ticks", self.jitter_ticks)
        _check_ticks("LinkImpairment.reorder_extra_ticks", self.reorder_extra_ticks)
        _check_probability("LinkImpairment.duplicate_probability", self.duplicate_probability)
        _check_probability("LinkImpairment.reorder_probability", self.reorder_probability)
        if self.loss is not None and not isinstance(self.loss, (BernoulliLoss, GilbertElliottLoss)):
            raise ValueError(
                f"LinkImpairment.loss must be BernoulliLoss, GilbertElliottLoss or None, got {self.loss!r}"
            )

    @property
    def draws_matter(self) -> bool:
        """False for a link without any impairment (no loss model, no jitter, no reorder,
        no duplicates): every draw's fate is then "delivered, no extra delay", so its
        uniforms need not be drawn (the link's stream is its own: no other link's moves)."""
        return not (self.loss is None and self.jitter_ticks == 0
                    and self.reorder_probability == 0.0 and self.duplicate_probability == 0.0)

    @property
    def max_release_delay(self) -> int:
        """Largest possible ``release - base`` in ticks (including the natural 1 and duplicates)."""
        reorder = self.reorder_extra_ticks if self.reorder_probability > 0 else 0
        dup = 1 if self.duplicate_probability > 0 else 0
        return 1 + self.delay_ticks + self.jitter_ticks + reorder + dup


@dataclass(frozen=True)
class LinkWindow:
    """A time-windowed override of some directed links, in ticks ``[start_tick, end_tick)``.

    ``action``: ``"cut"`` (messages sent in the window are lost) or ``"hold"`` (copies due in
    the window are held until ``end_tick``). ``links``: the ``(sender, receiver)`` pairs.
    """

    start_tick: int
    end_tick: int
    links: frozenset[tuple[int, int]]
    action: str = "cut"

    def __post_init__(self) -> None:
        _check_ticks("LinkWindow.start_tick", self.start_tick)
        _check_ticks("LinkWindow.end_tick", self.end_tick)
        if self.end_tick < self.start_tick:
            raise ValueError(f"LinkWindow ends ({self.end_tick}) before it starts ({self.start_tick})")
        if self.action not in ("cut", "hold"):
            raise ValueError(f"LinkWindow.action must be 'cut' or 'hold', got {self.action!r}")
        object.__setattr__(self, "links", frozenset((int(a), int(b)) for a, b in self.links))

    def covers(self, sender: int, receiver: int, tick: int) -> bool:
        return self.start_tick <= tick < self.end_tick and (sender, receiver) in self.links


@dataclass(frozen=True)
class ImpairmentPolicy:
    """Impairments of all directed links of a run, with the seed of their randomness.

    Attributes:
        seed: non-negative int; the entropy of every link's SeedSequence.
        default: impairment of links without an override.
        overrides: ``(sender, receiver) -> LinkImpairment``.
        windows: time-windowed cuts and holds (partitions and stalls), see :class:`LinkWindow`.
        link_quality: apply the receiver's link-loss input (:meth:`ImpairedTransport.set_link_loss`).
        capacity_bytes_per_tick: each sender's transmit capacity, bytes per tick (None: unlimited).
        queue_messages: messages a sender's queue holds (waiting or in transmission).
    """

    seed: int
    default: LinkImpairment = field(default_factory=LinkImpairment)
    overrides: Mapping[tuple[int, int], LinkImpairment] = field(default_factory=dict)
    windows: tuple[LinkWindow, ...] = ()
    link_quality: bool = False
    capacity_bytes_per_tick: float | None = None
    queue_messages: int = 8

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"ImpairmentPolicy.seed must be a non-negative int, got {self.seed!r}")
        if not isinstance(self.default, LinkImpairment):
            raise ValueError(f"ImpairmentPolicy.default must be a LinkImpairment, got {self.default!r}")
        checked: dict[tuple[int, int], LinkImpairment] = {}
        for link, imp in dict(self.overrides).items():
            if not (isinstance(link, tuple) and len(link) == 2):
                raise ValueError(
                    f"ImpairmentPolicy.overrides keys must be (sender, receiver) tuples, got {link!r}"
                )
            _check_uav("ImpairmentPolicy.overrides sender", link[0])
            _check_uav("ImpairmentPolicy.overrides receiver", link[1])
            if not isinstance(imp, LinkImpairment):
                raise ValueError(
                    f"ImpairmentPolicy.overrides[{link!r}] must be a LinkImpairment, got {imp!r}"
                )
            checked[(int(link[0]), int(link[1]))] = imp
        object.__setattr__(self, "overrides", MappingProxyType(checked))
        windows = tuple(self.windows)
        if not all(isinstance(w, LinkWindow) for w in windows):
            raise ValueError(f"ImpairmentPolicy.windows must be LinkWindows, got {windows!r}")
        object.__setattr__(self, "windows", windows)
        if not isinstance(self.link_quality, bool):
            raise ValueError(f"ImpairmentPolicy.link_quality must be a bool, got {self.link_quality!r}")
        cap = self.capacity_bytes_per_tick
        if cap is not None and (isinstance(cap, bool) or not isinstance(cap, (int, float))
                                or not (math.isfinite(cap) and cap > 0)):
            raise ValueError(f"ImpairmentPolicy.capacity_bytes_per_tick must be > 0 or None, got {cap!r}")
        if isinstance(self.queue_messages, bool) or not isinstance(self.queue_messages, int) \
                or self.queue_messages < 1:
            raise ValueError(f"ImpairmentPolicy.queue_messages must be an int >= 1, got {self.queue_messages!r}")

    def cut(self, sender: int, receiver: int, sent_tick: int) -> bool:
        """A ``cut`` window drops this link's messages sent at ``sent_tick``."""
        return any(w.action == "cut" and w.covers(sender, receiver, sent_tick) for w in self.windows)

    def held_release(self, sender: int, receiver: int, release: int) -> int:
        """The release tick after ``hold`` windows: the end of a window it falls in."""
        moved = True
        while moved:  # back-to-back windows chain
            moved = False
            for w in self.windows:
                if w.action == "hold" and w.covers(sender, receiver, release):
                    release, moved = w.end_tick, True
        return release

    @functools.cached_property
    def only_delays(self) -> bool:
        """True if no link is impaired (no loss, jitter, reordering, duplicates, window,
        link-quality input or sender capacity): every message is only delayed."""
        return not (self.windows or self.link_quality or self.capacity_bytes_per_tick is not None
                    or self.default.draws_matter
                    or any(imp.draws_matter for imp in self.overrides.values()))

    @functools.cached_property
    def uniform_delay_ticks(self) -> int | None:
        """The delay of every link, ticks (None: an override gives a link another)."""
        delay = self.default.delay_ticks
        if any(imp.delay_ticks != delay for imp in self.overrides.values()):
            return None
        return delay

    def delay_ticks(self, sender: int, receiver: int) -> int:
        """The fixed delay of link ``sender -> receiver``, ticks."""
        return self.link(sender, receiver).delay_ticks

    def link(self, sender: int, receiver: int) -> LinkImpairment:
        """The impairment of the directed link ``sender -> receiver``."""
        return self.overrides.get((sender, receiver), self.default)

    def rng(self, sender: int, receiver: int) -> np.random.Generator:
        """A fresh Generator for link ``sender -> receiver`` (same seed and link => same stream)."""
        _check_uav("sender", sender)
        _check_uav("receiver", receiver)
        ss = np.random.SeedSequence(entropy=int(self.seed), spawn_key=(int(sender), int(receiver)))
        return np.random.Generator(np.random.PCG64(ss))

    def radio_rng(self, sender: int, receiver: int) -> np.random.Generator:
        """The link-quality draws' Generator of link ``sender -> receiver``."""
        ss = np.random.SeedSequence(entropy=int(self.seed),
                                    spawn_key=(int(sender), int(receiver), 1))
        return np.random.Generator(np.random.PCG64(ss))


# --------------------------------------------------------------------------- link state


class _Link:
    """Random state of one directed link.

    The five uniforms of each message are taken from a block of ``BLOCK`` messages' worth
    drawn at once: the same stream, value for value, as five per message (a Generator's
    ``random(n)`` is ``n`` successive doubles), with one numpy call (which releases and
    retakes the GIL) per ``BLOCK`` messages instead of one per message.
    """

    BLOCK = 64
    """Messages whose uniforms are drawn in one call."""

    __slots__ = ("impairment", "rng", "bad", "counters", "_uniforms", "_next",
                 "radio_rng", "_radio", "_radio_next", "plain_release")

    def __init__(self, impairment: LinkImpairment, rng: np.random.Generator | None) -> None:
        """``rng`` None: a link whose draws do not matter (:attr:`LinkImpairment.draws_matter`
        False), which draws nothing."""
        self.impairment = impairment
        self.rng = rng
        self.bad = False  # Gilbert-Elliott state; starts in Good
        self.counters = LinkCounters()
        self._uniforms: list[float] = []
        self._next = 0
        self.radio_rng: np.random.Generator | None = None
        self._radio: list[float] = []
        self._radio_next = 0
        # release - sent tick of every message of an unimpaired link (None: impaired)
        self.plain_release = 1 + impairment.delay_ticks if rng is None else None

    def radio_uniform(self) -> float:
        """The next link-quality uniform (from ``radio_rng``, drawn ``BLOCK`` at a time)."""
        assert self.radio_rng is not None
        if self._radio_next >= len(self._radio):
            self._radio = self.radio_rng.random(self.BLOCK).tolist()
            self._radio_next = 0
        self._radio_next += 1
        return self._radio[self._radio_next - 1]

    def draw(self) -> tuple[bool, int, bool]:
        """One message's fate: ``(lost, extra_delay_ticks, duplicate)``."""
        if self.rng is None:  # no impairment: the fate of every draw
            return False, 0, False
        imp = self.impairment
        k = self._next
        if k + 5 > len(self._uniforms):
            self._uniforms = self.rng.random(5 * self.BLOCK).tolist()
            k = 0
        self._next = k + 5
        u_loss, u_state, u_jitter, u_reorder, u_dup = self._uniforms[k : k + 5]
        loss = imp.loss
        if loss is None:
            lost = False
        elif isinstance(loss, BernoulliLoss):
            lost = bool(u_loss < loss.probability)
        else:
            lost = bool(u_loss < (loss.loss_in_bad if self.bad else loss.loss_in_good))
            if self.bad:
                self.bad = not (u_state < loss.p_bad_to_good)
            else:
                self.bad = bool(u_state < loss.p_good_to_bad)
        extra = min(int(u_jitter * (imp.jitter_ticks + 1)), imp.jitter_ticks)
        if u_reorder < imp.reorder_probability:
            extra += imp.reorder_extra_ticks
        duplicate = bool(u_dup < imp.duplicate_probability)
        return lost, extra, duplicate


class _ImpairedSubscription:
    """Subscription handle of :class:`ImpairedTransport`: one key expression's, or several
    with one batch callback (:meth:`ImpairedTransport.subscribe_batches`; ``callback`` then
    hands it one delivery at a time)."""

    __slots__ = ("callback", "batch", "closed", "inner", "on_close", "_owner")

    def __init__(self, callback: DeliveryCallback, owner: dict[int, _ImpairedSubscription],
                 batch: BatchCallback | None = None) -> None:
        self.callback = callback
        self.batch = batch
        self.closed = False
        self.inner: list[Subscription] = []
        self.on_close: Callable[[], None] | None = None  # a hub registration's leave
        self._owner = owner

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._owner.pop(id(self), None)
            for inner in self.inner:
                inner.close()
            if self.on_close is not None:
                self.on_close()


def _hand_over(sub: _ImpairedSubscription, batch: Sequence[Delivery],
               first_error: BaseException | None) -> BaseException | None:
    """Give ``batch`` to ``sub``'s batch callback; the first exception so far, kept."""
    assert sub.batch is not None
    try:
        sub.batch(batch)
    except Exception as exc:
        return first_error if first_error is not None else exc
    return first_error


# --------------------------------------------------------------------------- transport


class ImpairedTransport(Transport):
    """Wraps any Transport and impairs what one receiver (UAV ``receiver``) gets.

    Publishing, liveliness and non-UAV keys pass straight through. Call :meth:`advance_to`
    at the start of each tick, on the loop thread, to release held deliveries. Closing this
    transport closes the inner one unless ``close_inner=False``.

    The agent-facing extension points of :class:`Transport`: :meth:`advance_to` releases the
    held copies; :meth:`watch_arrivals` callbacks are told of every UAV message once this
    layer has dropped, held or delivered it (so a lockstep waiter told of an arrival can rely
    on :meth:`advance_to` releasing it; a second subscription on the inner transport could be
    told before this layer holds it); :meth:`link_counters` and :meth:`lost_sent_before`
    count per link.
    """

    def __init__(
        self,
        inner: Transport,
        policy: ImpairmentPolicy,
        receiver: int,
        *,
        close_inner: bool = True,
        hub: ReceiptHub | None = None,
    ) -> None:
        """``hub``: the process's shared receipt (:mod:`transport.receipt_hub`), which then
        takes in what :meth:`subscribe_batches` asks for; only for a policy it serves."""
        _check_uav("receiver", receiver)
        if hub is not None and not hub.serves(policy):
            raise ValueError("this ReceiptHub cannot serve the policy: a link is impaired")
        self._hub = hub
        # the hub's registrations of this receiver's batch subscriptions (open ones), and
        # every one ever made (their counts stay, as a closed subscription's links' do)
        self._hub_receivers: list[tuple[HubReceiver, _ImpairedSubscription]] = []
        self._hub_counted: list[HubReceiver] = []
        # own subscriptions that may take in other UAVs' keys (their arrivals told here)
        self._own_uav_subscriptions = 0
        self._view_receivers: list[HubReceiver] = []  # those reading the hub's view
        self._inner = inner
        self._policy = policy
        self._receiver = int(receiver)
        self._close_inner = close_inner
        self._now: int | None = None
        # held copies by release tick, each list in arrival order (the release order is
        # (release tick, arrival)), and the release ticks that have a list (a heap)
        self._held: dict[int, list[tuple[int, _ImpairedSubscription, Delivery]]] = {}
        self._release_ticks: list[int] = []
        self._links: dict[int, _Link] = {}
        self._subs: dict[int, _ImpairedSubscription] = {}
        self._lost_settled = 0  # losses with a send tick before the last lost_sent_before tick
        self._lost_by_sent_tick: Counter[int] = Counter()  # the others, over every link
        self._lost_query_tick = 0
        self._queues: dict[int, SenderQueue] = {}  # sender -> its simulated transmit queue
        self._loss_ticks: list[int] = []  # ticks of the link-loss inputs, ascending
        self._loss_tables: list[dict[int, float]] = []
        # sender-side counts by send tick (radio_lost, queue_full, queued, max delay), and
        # those settled (send tick before the last sender_side_sent_before tick)
        self._side_by_sent: dict[int, list[int]] = {}
        self._side_settled = [0, 0, 0, 0]
        self._side_query_tick = 0
        self._late = 0  # copies delivered late, over every link
        # no window and no sender side: an unimpaired link's message is only delayed
        self._plain = (not policy.windows and not policy.link_quality
                       and policy.capacity_bytes_per_tick is None)

    # -- introspection ----------------------------------------------------------------

    @property
    def inner(self) -> Transport:
        """The wrapped transport."""
        return self._inner

    @property
    def policy(self) -> ImpairmentPolicy:
        return self._policy

    @property
    def receiver(self) -> int:
        return self._receiver

    @property
    def current_tick(self) -> int | None:
        """Last tick given to :meth:`advance_to` (None before the first call)."""
        return self._now

    @property
    def pending(self) -> int:
        """Number of held copies not yet released."""
        own = sum(1 for held in self._held.values() for item in held if not item[1].closed)
        hub = self._hub
        return own + sum(sum(hub.pending(r).values()) for r, _ in self._hub_receivers
                         if hub is not None)

    def link_counters(self) -> dict[int, LinkCounters]:
        """Snapshot ``sender -> LinkCounters`` of every link that has seen traffic."""
        counters = {s: dataclasses.replace(link.counters) for s, link in self._links.items()}
        for r in self._hub_counted:  # the hub's copies: none lost, none duplicated
            assert self._hub is not None
            for sender, (arrived, delivered, late) in self._hub.link_counts(r).items():
                c = counters.setdefault(sender, LinkCounters())
                c.arrived += arrived
                c.delivered += delivered
                c.late += late
        return dict(sorted(counters.items()))

    def late_count(self) -> int:
        """Copies delivered late over every link, kept as they happen (no snapshot)."""
        return self._late + sum(sum(r.late.values()) for r in self._hub_counted)

    @property
    def counters(self) -> dict[int, LinkCounters]:
        """:meth:`link_counters` as a property."""
        return self.link_counters()

    def _note_own_subscription(self, key_exprs: Sequence[str]) -> None:
        """Count a subscription of its own that may take in another UAV's key (a wildcard,
        or another UAV's key): its arrivals are told to the watchers here, not the hub."""
        if any("*" in k or sender_of(k) not in (None, self._receiver) for k in key_exprs):
            self._own_uav_subscriptions += 1

    def shared_arrivals(self) -> ArrivalsView | None:
        """The hub's arrivals view (:meth:`Transport.shared_arrivals`) when every UAV key
        this transport listens to goes through the hub and each registration came before
        anything arrived on its keys; else None."""
        hub, pairs = self._hub, self._hub_receivers
        if hub is None or not pairs or self._own_uav_subscriptions:
            return None
        receivers = [receiver for receiver, _ in pairs]
        if not all(hub.can_share_arrivals(r) for r in receivers):
            return None
        view = None
        for receiver in receivers:
            view = hub.arrivals_view(receiver)
        self._view_receivers = receivers
        return view

    def nudge_on_arrival(self, callback: Callable[[], None] | None) -> None:
        """With :meth:`shared_arrivals`: ``callback()`` at each arrival on its keys."""
        if self._hub is not None:
            for receiver in self._view_receivers:
                self._hub.set_nudge(receiver, callback)

    def rejected_counts(self) -> dict[str, int]:
        """The inner transport's (this layer rejects nothing), and what the hub's checking
        layers dropped on the keys it takes in for this receiver."""
        counts = self._inner.rejected_counts()
        hub = self._hub
        if hub is None or not self._hub_counted:
            return counts
        for receiver in self._hub_counted:
            seen, cached = receiver.rejected_cache
            if not receiver.closed and seen != hub.rejections_seen:  # a drop since (rare)
                seen = hub.rejections_seen
                cached = hub.rejected_counts(receiver)
                receiver.rejected_cache = (seen, cached)
            for reason, n in cached.items():
                counts[reason] = counts.get(reason, 0) + n
        return counts

    def lost_sent_before(self, tick: int) -> int:
        """Copies lost of the messages sent before ``tick``, over every link. Unlike
        ``counters`` (which count at arrival), this does not depend on how early the
        messages of the current tick happen to arrive, so a per-tick snapshot of it is the
        same under any transport. Ticks must not go backwards (ValueError): losses are moved
        into a running total once their send tick is passed, so each call is cheap."""
        if tick < self._lost_query_tick:
            raise ValueError(f"tick went backwards: {tick} < {self._lost_query_tick}")
        self._lost_query_tick = tick
        for sent in [t for t in self._lost_by_sent_tick if t < tick]:
            self._lost_settled += self._lost_by_sent_tick.pop(sent)
        return self._lost_settled

    #: link-loss inputs kept (the newest); older ones are forgotten
    LOSS_TABLES_KEPT = 256

    def set_link_loss(self, tick: int, loss: Mapping[int, float]) -> None:
        """The link-quality input of ``tick``: ``loss[sender]`` in [0, 1] (others: 0); it
        applies to messages sent after ``tick`` (see the module docstring). Ignored unless
        the policy has ``link_quality``; a tick told twice keeps the newest input."""
        if not self._policy.link_quality:
            return
        table = {int(s): float(p) for s, p in loss.items()}
        at = bisect.bisect_left(self._loss_ticks, tick)
        if at < len(self._loss_ticks) and self._loss_ticks[at] == tick:
            self._loss_tables[at] = table
        else:
            self._loss_ticks.insert(at, int(tick))
            self._loss_tables.insert(at, table)
        if len(self._loss_ticks) > self.LOSS_TABLES_KEPT:
            del self._loss_ticks[0], self._loss_tables[0]

    def link_loss(self, sender: int, sent_tick: int) -> float:
        """The chance that a message from ``sender`` sent at ``sent_tick`` is lost: the
        newest input told at a tick before ``sent_tick`` (0 if none)."""
        at = bisect.bisect_left(self._loss_ticks, sent_tick) - 1
        return 0.0 if at < 0 else self._loss_tables[at].get(sender, 0.0)

    # -- impairment -------------------------------------------------------------------

    def _link(self, sender: int) -> _Link:
        link = self._links.get(sender)
        if link is None:
            impairment = self._policy.link(sender, self._receiver)
            link = _Link(  # an unimpaired link's draws do not matter: none drawn
                impairment,
                self._policy.rng(sender, self._receiver) if impairment.draws_matter else None,
            )
            if self._policy.link_quality:
                link.radio_rng = self._policy.radio_rng(sender, self._receiver)
            self._links[sender] = link
        return link

    def sender_side_sent_before(self, tick: int) -> dict[str, int]:
        """Of the messages sent before ``tick`` (over every link): ``radio_lost``,
        ``queue_full``, ``queued`` and ``max_queue_delay_ticks`` -- like
        :meth:`lost_sent_before`, the same under any transport. Ticks must not go
        backwards (ValueError)."""
        if tick < self._side_query_tick:
            raise ValueError(f"tick went backwards: {tick} < {self._side_query_tick}")
        self._side_query_tick = tick
        for sent in [t for t in self._side_by_sent if t < tick]:
            counts = self._side_by_sent.pop(sent)
            for k in range(3):
                self._side_settled[k] += counts[k]
            self._side_settled[3] = max(self._side_settled[3], counts[3])
        radio_lost, queue_full, queued, longest = self._side_settled
        return {"radio_lost": radio_lost, "queue_full": queue_full, "queued": queued,
                "max_queue_delay_ticks": longest}

    def _sender_side(self, sender: int, link: _Link, delivery: Delivery,
                     lost: bool) -> tuple[bool, int]:
        """The sender's queue and the link-quality draw: ``(lost, queue delay ticks)``."""
        policy = self._policy
        sent = delivery.sent_tick if delivery.sent_tick is not None else (self._now or 0)
        side = self._side_by_sent.setdefault(sent, [0, 0, 0, 0])
        queue_delay = 0
        if policy.capacity_bytes_per_tick is not None:
            queue = self._queues.get(sender)
            if queue is None:
                queue = SenderQueue(policy.capacity_bytes_per_tick, policy.queue_messages)
                self._queues[sender] = queue
            offered = queue.offer(sent, len(delivery.payload))
            if offered is None:
                link.counters.queue_full += 1
                side[1] += 1
                lost = True
            elif offered > 0:
                queue_delay = offered
                link.counters.queued += 1
                link.counters.max_queue_delay_ticks = max(link.counters.max_queue_delay_ticks, offered)
                side[2] += 1
                side[3] = max(side[3], offered)
        if policy.link_quality:
            u = link.radio_uniform()
            if not lost and u < self.link_loss(sender, sent):
                link.counters.radio_lost += 1
                side[0] += 1
                lost = True
        return lost, queue_delay

    def _on_arrival(self, sub: _ImpairedSubscription, delivery: Delivery) -> None:
        """Inner callback (loop thread): pass through, drop, hold or deliver late."""
        if sub.closed:
            return
        sender = sender_of(delivery.key)
        if sender is None or sender == self._receiver:
            sub.callback(delivery)
            return
        link = self._links.get(sender) or self._link(sender)
        link.counters.arrived += 1
        if self._plain and link.plain_release is not None and delivery.sent_tick is not None:
            # the common case (N - 1 per UAV-tick): an unimpaired link, no window, no
            # sender side: what the general path below does (its _place too), without calls
            release = delivery.sent_tick + link.plain_release
            if self._now is not None and release <= self._now:
                self._place(sender, link, sub, delivery, release)
            else:
                held = self._held.get(release)
                if held is None:
                    held = self._held[release] = []
                    heapq.heappush(self._release_ticks, release)
                held.append((sender, sub, delivery))
            for watcher in self._arrival_watchers:
                watcher(sender, delivery.sent_tick)
            return
        if link.rng is None:  # an unimpaired link (draws nothing)
            lost, extra, duplicate = False, 0, False
        else:
            lost, extra, duplicate = link.draw()
        if self._policy.link_quality or self._policy.capacity_bytes_per_tick is not None:
            lost, queue_delay = self._sender_side(sender, link, delivery, lost)
            extra += queue_delay
        if not lost and self._policy.windows:
            sent = delivery.sent_tick if delivery.sent_tick is not None else (self._now or 0)
            lost = self._policy.cut(sender, self._receiver, sent)
        if lost:
            link.counters.lost += 1
            sent = delivery.sent_tick if delivery.sent_tick is not None else (self._now or 0)
            self._lost_by_sent_tick[sent] += 1
            self._tell_arrival(sender, delivery.sent_tick)
            return
        if delivery.sent_tick is not None:
            base = delivery.sent_tick
        else:
            base = self._now if self._now is not None else 0
        release = base + 1 + link.impairment.delay_ticks + extra
        hold = self._policy.held_release if self._policy.windows else None
        self._place(sender, link, sub, delivery,
                    release if hold is None else hold(sender, self._receiver, release))
        if duplicate:
            link.counters.duplicated += 1
            again = release + 1
            self._place(sender, link, sub, delivery,
                        again if hold is None else hold(sender, self._receiver, again))
        self._tell_arrival(sender, delivery.sent_tick)

    def _place(
        self, sender: int, link: _Link, sub: _ImpairedSubscription, delivery: Delivery, release: int
    ) -> None:
        if self._now is not None and release <= self._now:
            link.counters.late += 1
            self._late += 1
            link.counters.delivered += 1
            sub.callback(delivery)
        else:
            held = self._held.get(release)
            if held is None:
                held = self._held[release] = []
                heapq.heappush(self._release_ticks, release)
            held.append((sender, sub, delivery))

    def advance_to(self, tick: int) -> None:
        """Set the current tick and release held copies with release tick ``<= tick``.

        Released in ``(release tick, arrival order)`` order, synchronously, on the calling
        (loop) thread; consecutive copies for one :meth:`subscribe_batches` subscription in
        one call. Ticks must not go backwards (ValueError). If callbacks raise, every
        released copy is still handed over and the first exception is re-raised at the end.
        """
        if isinstance(tick, bool) or not isinstance(tick, (int, np.integer)):
            raise ValueError(f"tick must be an int, got {tick!r}")
        if self._now is not None and tick < self._now:
            raise ValueError(f"tick went backwards: {tick} < current tick {self._now}")
        self._now = int(tick)
        first_error: BaseException | None = None
        if self._hub is not None:  # the hub's copies first, one batch per subscription
            for receiver, hub_sub in list(self._hub_receivers):
                taken = self._hub.take(receiver, self._now)
                if taken and not hub_sub.closed:
                    first_error = _hand_over(hub_sub, taken, first_error)
        # a copy placed by a callback meanwhile is due after ``tick`` or delivered at once
        # (its release point gone by), so no list due now grows while it is released
        links = self._links
        # consecutive copies of one batch subscription go to it in one call
        batch_sub: _ImpairedSubscription | None = None
        batch: list[Delivery] = []
        while self._release_ticks and self._release_ticks[0] <= tick:
            for sender, sub, delivery in self._held.pop(heapq.heappop(self._release_ticks)):
                if sub.closed:
                    continue
                links[sender].counters.delivered += 1
                if sub is batch_sub:
                    batch.append(delivery)
                    continue
                if batch_sub is not None:
                    first_error = _hand_over(batch_sub, batch, first_error)
                    batch_sub, batch = None, []
                if sub.batch is not None:
                    batch_sub, batch = sub, [delivery]
                    continue
                try:
                    sub.callback(delivery)
                except Exception as exc:  # deliver the rest, then report
                    if first_error is None:
                        first_error = exc
        if batch_sub is not None:
            first_error = _hand_over(batch_sub, batch, first_error)
        if first_error is not None:
            raise first_error

    # -- Transport --------------------------------------------------------------------

    async def publish(self, key: str, payload: bytes, *, sent_tick: int | None = None) -> None:
        """Pass-through to the inner transport (impairment is applied by receivers)."""
        self._check_open(f"publish on {key!r}")
        await self._inner.publish(key, payload, sent_tick=sent_tick)

    async def subscribe(self, key_expr: str, callback: DeliveryCallback) -> Subscription:
        """Subscribe on the inner transport with impairment applied to UAV-sent keys."""
        self._check_open(f"subscribe to {key_expr!r}")
        sub = _ImpairedSubscription(callback, self._subs)
        self._note_own_subscription([key_expr])
        sub.inner.append(
            await self._inner.subscribe(key_expr, functools.partial(self._on_arrival, sub)))
        self._subs[id(sub)] = sub
        return sub

    async def subscribe_batches(
        self, key_exprs: Sequence[str], callback: BatchCallback
    ) -> Subscription:
        """:meth:`subscribe` to each of ``key_exprs``, impaired the same way; the copies one
        :meth:`advance_to` releases are handed to ``callback`` in one call (those delivered
        at once, late or passed through, one at a time)."""
        self._check_open(f"subscribe to {list(key_exprs)!r}")

        def each(delivery: Delivery) -> None:
            callback((delivery,))

        sub = _ImpairedSubscription(each, self._subs, callback)
        self._subs[id(sub)] = sub
        senders = senders_of(key_exprs)
        if self._hub is not None and None not in senders and self._receiver not in senders:
            # other UAVs' keys, taken in once for the process; this transport only takes its
            # copies out (a wildcard, a world key or its own key: its own subscription below)
            receiver = HubReceiver(self._receiver, frozenset(key_exprs), self, each)
            receiver.now = self._now
            pair = (receiver, sub)
            self._hub_receivers.append(pair)
            self._hub_counted.append(receiver)
            hub = self._hub

            def leave() -> None:
                hub.unregister(receiver)
                if pair in self._hub_receivers:
                    self._hub_receivers.remove(pair)

            sub.on_close = leave
            try:
                await hub.register(receiver)
            except BaseException:
                sub.close()
                raise
            return sub
        arrived = functools.partial(self._on_arrival, sub)
        self._note_own_subscription(key_exprs)
        try:
            for key_expr in key_exprs:
                sub.inner.append(await self._inner.subscribe(key_expr, arrived))
        except BaseException:
            sub.close()
            raise
        return sub

    async def declare_liveliness(self, key: str) -> Subscription:
        """Pass-through (liveliness is not impaired)."""
        self._check_open(f"declare liveliness token {key!r}")
        return await self._inner.declare_liveliness(key)

    async def subscribe_liveliness(
        self, key_expr: str, callback: LivelinessCallback
    ) -> Subscription:
        """Pass-through (liveliness is not impaired)."""
        self._check_open(f"subscribe to liveliness {key_expr!r}")
        return await self._inner.subscribe_liveliness(key_expr, callback)

    async def close(self) -> None:
        """Close own subscriptions, drop held copies, close the inner transport. Idempotent."""
        if self._closed:
            return
        self._closed = True
        for sub in list(self._subs.values()):
            sub.close()
        self._subs.clear()
        self._held.clear()
        self._release_ticks.clear()
        if self._close_inner:
            await self._inner.close()
