"""A sender's transmit capacity: a FIFO queue served at a fixed number of bytes per tick.

Time is in ticks. A message of ``s`` bytes enqueued at tick ``a`` (its send tick) starts
when the transmitter is free, ``start = max(a, finish of the previous message)``, and
finishes ``s / B`` ticks later (``B`` bytes per tick: the capacity in bytes per second
times the tick length). It is usable one tick after it was sent if it has finished by then,
so its extra delay is ``ceil(finish - a) - 1`` ticks (0 when the link keeps up). When it
arrives, the messages not yet finished (``finish > a``) are in the queue; if they are
already ``limit``, it is dropped (``queue_full``) and takes no transmit time.

Deterministic: the outcome depends only on the sequence of (send tick, size) of one
sender, so every receiver that sees that sequence computes the same queue.
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["SenderQueue"]

#: finish times within this many ticks of a tick boundary count as on it (float rounding)
_EPS = 1e-9


class SenderQueue:
    """The transmit queue of one sender: ``bytes_per_tick`` > 0, at most ``limit`` >= 1
    messages waiting or in transmission."""

    __slots__ = ("bytes_per_tick", "limit", "_finishes", "_last_finish")

    def __init__(self, bytes_per_tick: float, limit: int) -> None:
        if not (math.isfinite(bytes_per_tick) and bytes_per_tick > 0):
            raise ValueError(f"bytes_per_tick must be a finite number > 0, got {bytes_per_tick!r}")
        if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
            raise ValueError(f"limit must be an int >= 1 (messages), got {limit!r}")
        self.bytes_per_tick = float(bytes_per_tick)
        self.limit = limit
        self._finishes: deque[float] = deque()
        self._last_finish = -math.inf

    def offer(self, sent_tick: int, size: int) -> int | None:
        """Enqueue a message of ``size`` bytes sent at ``sent_tick``: its extra delay in
        ticks, or None if the queue is full (dropped)."""
        a = float(sent_tick)
        while self._finishes and self._finishes[0] <= a + _EPS:
            self._finishes.popleft()
        if len(self._finishes) >= self.limit:
            return None
        finish = max(a, self._last_finish) + size / self.bytes_per_tick
        self._last_finish = finish
        self._finishes.append(finish)
        return max(0, math.ceil(finish - a - _EPS) - 1)

    @property
    def backlog(self) -> int:
        """Messages queued after the last offer (waiting or in transmission)."""
        return len(self._finishes)
