"""What a broadcast says, worked out once per process.

Every UAV hears every other UAV: the agents of one process are handed the same
:class:`~transport.base.Delivery` of each broadcast (one per message, whatever the
transport). Its decode, its checks and the prediction a receiver keeps of it depend on the
bytes, the key and the run's limits only, so they are worked out at the first receiver and
shared by the others (:func:`heard`); each receiver still counts and uses it as its own.
"""

from __future__ import annotations

import bisect
import weakref
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from swarm_async.controller import NeighbourPrediction, OthersTable
from transport.base import Delivery
from transport.keys import sender_of
from transport.receipt_hub import SharedRelease
from transport.messages import MessageRejected, PredictionMsg, StateRows, Wire, decode_broadcast

__all__ = ["Board", "Heard", "ReleaseDigest", "SenderItems", "Without", "board_of", "heard"]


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


@dataclass(frozen=True, slots=True)
class SenderItems:
    """The predictions of one sender in a tick's release: how many, how many were newer
    than the newest before them, their payload bytes, their ticks and their positions."""

    count: int
    newer: int
    payload_bytes: int
    ticks: tuple[int, ...]
    positions: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class ReleaseDigest:
    """What the copies of one :class:`~transport.receipt_hub.SharedRelease` say together,
    worked out once per process (:meth:`Board.digest`), in the order the receivers take
    them: ``index`` (the board's count of releases before it); ``only_predictions``: every
    copy a prediction that passed the checks; the newest order and prediction of each
    sender that sent a newer one; per sender its items; the totals; every item's tick,
    sorted; per sender the copies on its key (any kind); and the board's newest
    prediction and order of every UAV after it (``predictions_after``, ``orders_after``:
    never changed once made, so a receiver may hold them as what it holds itself)."""

    index: int
    only_predictions: bool
    newest_orders: dict[int, tuple[int, int]]
    newest_predictions: dict[int, NeighbourPrediction]
    by_sender: dict[int, SenderItems]
    count: int
    newer: int
    payload_bytes: int
    sorted_ticks: tuple[int, ...]
    on_key: dict[int | None, int]
    predictions_after: dict[int, NeighbourPrediction]
    orders_after: dict[int, tuple[int, int]]

    def aged(self, limit_tick: int) -> int:
        """Items whose tick is below ``limit_tick``."""
        return bisect.bisect_left(self.sorted_ticks, limit_tick)


class Board:
    """One process's view of every UAV's newest prediction order, release by release (the
    releases of one receipt hub, :mod:`transport.receipt_hub`): a receiver that has taken
    exactly the board's releases so far holds, for each UAV it hears, the board's order,
    so the board's verdict on a new release (which copy is newer) is its own."""

    #: digests kept (the newest): receivers of one process are a tick or two apart at most
    KEEP = 64

    def __init__(self, run_id: str, max_bytes: int, horizon: int | None) -> None:
        self.limits = (run_id, max_bytes, horizon)
        self.orders: dict[int, tuple[int, int]] = {}
        self.history: list[ReleaseDigest] = []  # the newest KEEP, in order
        self.first = 0  # index of history[0]
        self._by_tick: dict[int, ReleaseDigest] = {}
        self.last_tick: int | None = None
        self._newest: dict[int, NeighbourPrediction] = {}  # each UAV's, by the orders
        self._table: tuple[int, OthersTable | None] = (-1, None)  # (made at, table)

    @property
    def taken(self) -> int:
        """Releases digested so far (the index of the next)."""
        return self.first + len(self.history)

    def table(self, exclude: tuple[int, ...]) -> OthersTable | None:
        """Every UAV's newest prediction after the board's last release as an
        :class:`~swarm_async.controller.OthersTable` for a reader that skips ``exclude``
        (None if they differ in length); made once per release."""
        made_at, table = self._table
        if made_at != self.taken:
            newest = self._newest
            ids = sorted(newest)
            shapes = {newest[j].states.shape for j in ids}
            table = None
            if len(shapes) == 1 and next(iter(shapes))[1:] == (4,):
                table = OthersTable(
                    np.array(ids, dtype=np.int64),
                    np.array([newest[j].tick for j in ids], dtype=np.int64),
                    np.array([newest[j].states for j in ids], dtype=np.float64))
            self._table = (self.taken, table)
        if table is None:
            return None
        return OthersTable(table.ids, table.ticks, table.states, exclude)

    def digest(self, release: SharedRelease) -> ReleaseDigest | None:
        """The digest of ``release`` (made at its first request, which must come after the
        board's last release: None otherwise)."""
        known = self._by_tick.get(release.tick)
        if known is not None:
            return known
        if self.last_tick is not None and release.tick <= self.last_tick:
            return None
        run_id, max_bytes, horizon = self.limits
        # a new table per release (the one before stays as the digest before left it)
        orders = self.orders = dict(self.orders)
        newest_orders: dict[int, tuple[int, int]] = {}
        newest_predictions: dict[int, NeighbourPrediction] = {}
        items: dict[int, list[tuple[int, bool, int, int]]] = {}
        only_predictions = True
        ticks: list[int] = []
        on_key: dict[int | None, int] = {}
        for position, delivery in enumerate(release.deliveries):
            key_sender = sender_of(delivery.key)
            on_key[key_sender] = on_key.get(key_sender, 0) + 1
            said = heard(delivery, run_id, max_bytes, horizon)
            prediction = said.prediction
            if prediction is None:
                only_predictions = False
                continue
            sender, order = prediction.uav, said.order
            assert order is not None
            newer = order > orders.get(sender, (-1, -1))
            if newer:
                orders[sender] = newest_orders[sender] = order
                newest_predictions[sender] = prediction
            items.setdefault(sender, []).append(
                (prediction.tick, newer, len(delivery.payload), position))
            ticks.append(prediction.tick)
        self._newest = {**self._newest, **newest_predictions}
        by_sender = {
            sender: SenderItems(1, int(rows[0][1]), rows[0][2], (rows[0][0],), (rows[0][3],))
            if len(rows) == 1  # the common case: one prediction per sender and release
            else SenderItems(len(rows), sum(1 for r in rows if r[1]), sum(r[2] for r in rows),
                             tuple(r[0] for r in rows), tuple(r[3] for r in rows))
            for sender, rows in items.items()}
        index = self.first + len(self.history)
        digest = ReleaseDigest(
            index, only_predictions, newest_orders, newest_predictions, by_sender,
            sum(s.count for s in by_sender.values()), sum(s.newer for s in by_sender.values()),
            sum(s.payload_bytes for s in by_sender.values()), tuple(sorted(ticks)), on_key,
            self._newest, orders)
        self.history.append(digest)
        self._by_tick[release.tick] = digest
        self.last_tick = release.tick
        if len(self.history) > self.KEEP:
            dropped = self.history[: len(self.history) - self.KEEP]
            del self.history[: len(dropped)]
            self.first += len(dropped)
            self._by_tick = {t: d for t, d in self._by_tick.items() if d.index >= self.first}
        return digest

    def skipped_only(self, since: int, until: int, uav: int) -> bool:
        """True if the releases from index ``since`` up to ``until`` (excluded) hold copies
        on ``uav``'s own key alone (a receiver that is ``uav`` got none of them, and none
        changed what it holds)."""
        if since < self.first:
            return False
        return all(all(j == uav for j in digest.on_key)
                   for digest in self.history[since - self.first: until - self.first])


class Without(Mapping[int, NeighbourPrediction]):
    """A read-only view of ``held`` less the ``excluded`` ids (``held`` is never changed:
    a digest's ``predictions_after``), in ``held``'s order."""

    __slots__ = ("_held", "_excluded")

    def __init__(self, held: Mapping[int, NeighbourPrediction], excluded: frozenset[int]) -> None:
        self._held, self._excluded = held, excluded

    def __getitem__(self, uav: int) -> NeighbourPrediction:
        if uav in self._excluded:
            raise KeyError(uav)
        return self._held[uav]

    def __iter__(self) -> Iterator[int]:
        excluded = self._excluded
        return (uav for uav in self._held if uav not in excluded)

    def __len__(self) -> int:
        return len(self._held) - sum(1 for uav in self._excluded if uav in self._held)

    def __contains__(self, uav: object) -> bool:
        return uav not in self._excluded and uav in self._held


# the boards of the hubs of this process (one per hub: a run's)
_boards: weakref.WeakKeyDictionary[object, Board] = weakref.WeakKeyDictionary()


def board_of(release: SharedRelease, run_id: str, max_bytes: int,
             horizon: int | None) -> Board | None:
    """The board of ``release``'s hub for receivers with these limits (None if the board
    was made for others)."""
    board = _boards.get(release.stream)
    if board is None:
        board = _boards[release.stream] = Board(run_id, max_bytes, horizon)
    return board if board.limits == (run_id, max_bytes, horizon) else None
