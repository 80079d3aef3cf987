"""Real-time factor and solves per wall second over the last snapshots (the header's
``x1.0 real time`` and ``solves/s``)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from swarm_async.snapshot import WorldSnapshot

__all__ = ["Rates"]


@dataclass
class Rates:
    """Real-time factor and solves per wall second over a short window of snapshots."""

    window_s: float = 2.0
    _seen: deque[tuple[float, float, int]] = field(default_factory=deque)  # (wall_s, sim t_s, solves)

    def add(self, snap: WorldSnapshot | None) -> None:
        if snap is None:
            return
        sample = (float(snap.wall_s), float(snap.t), snap.solves)
        if self._seen and sample[0] <= self._seen[-1][0]:
            return
        self._seen.append(sample)
        while len(self._seen) > 2 and sample[0] - self._seen[1][0] >= self.window_s:
            self._seen.popleft()

    def of(self, snap: WorldSnapshot) -> tuple[float | None, float | None]:
        """(simulated s per wall s, solves per wall s); from the start of the run when no
        window is known yet (None before any wall time passed)."""
        if len(self._seen) >= 2:
            w0, t0, n0 = self._seen[0]
            w1, t1, n1 = self._seen[-1]
        else:
            w0, t0, n0 = 0.0, 0.0, 0
            w1, t1, n1 = float(snap.wall_s), float(snap.t), snap.solves
        dw = w1 - w0
        if dw <= 0:
            return None, None
        return (t1 - t0) / dw, (n1 - n0) / dw
