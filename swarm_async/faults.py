"""The fault schedule of a scenario (``[[faults]]``) in ticks: which UAVs are down, cut off,
stalled or skewed at tick k. Pure: the agents layer asks it and applies what it says.

A fault at ``at_s`` acts from tick ``ceil(at_s / ts)``; a fault with ``duration_s`` acts on
the ticks ``[start, end)`` with ``end = ceil((at_s + duration_s) / ts)`` (at least one tick).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from swarm_async.scenario import (
    ClockSkewFault,
    KillFault,
    PartitionFault,
    PauseFault,
    RestartFault,
    Scenario,
    StallFault,
)

#: tolerance when turning seconds into ticks (so 40.0 / 0.5 is tick 80, not 81)
_EPS = 1e-9


def tick_of(seconds: float, ts: float) -> int:
    """The first tick at or after ``seconds`` of simulated time."""
    return max(0, math.ceil(seconds / ts - _EPS))


@dataclass(frozen=True)
class ScheduledFault:
    """One ``[[faults]]`` entry in ticks. ``end_tick`` is None for kill / restart / skew
    (they last until something else happens). ``uavs``: the UAV, or a partition's side."""

    index: int  # position in ``scenario.faults``
    kind: str
    uavs: tuple[int, ...]
    start_tick: int
    end_tick: int | None
    fields: dict[str, Any]  # the entry as written (for the ``fault`` event)

    def active(self, tick: int) -> bool:
        end = math.inf if self.end_tick is None else self.end_tick
        return self.start_tick <= tick < end


@dataclass(frozen=True)
class FaultSchedule:
    """Every fault of a run, in ticks, with the questions the agents layer asks."""

    ts: float
    uav_ids: tuple[int, ...]
    faults: tuple[ScheduledFault, ...]

    @classmethod
    def of(cls, scenario: Scenario) -> FaultSchedule:
        ts = scenario.run.ts_s
        out = []
        for index, f in enumerate(scenario.faults):
            start = tick_of(f.at_s, ts)
            end = None
            if isinstance(f, (PauseFault, PartitionFault, StallFault)):
                end = max(start + 1, tick_of(f.at_s + f.duration_s, ts))
            uavs = tuple(f.uavs) if isinstance(f, PartitionFault) else (f.uav,)
            out.append(ScheduledFault(index, f.kind, uavs, start, end, f.model_dump(mode="json")))
        out.sort(key=lambda f: (f.start_tick, f.index))
        return cls(ts, tuple(scenario.uav_ids), tuple(out))

    def __bool__(self) -> bool:
        return bool(self.faults)

    def of_kind(self, *kinds: str) -> list[ScheduledFault]:
        return [f for f in self.faults if f.kind in kinds]

    # -- process faults ------------------------------------------------------------------

    def killed(self, uav: int, tick: int) -> bool:
        """Killed at or before ``tick`` and not restarted since."""
        down = False
        for f in self.faults:
            if uav in f.uavs and f.start_tick <= tick:
                if f.kind == "kill":
                    down = True
                elif f.kind == "restart":
                    down = False
        return down

    def paused(self, uav: int, tick: int) -> bool:
        return any(f.kind == "pause" and uav in f.uavs and f.active(tick) for f in self.faults)

    def down(self, uav: int, tick: int) -> bool:
        """The schedule has this UAV's agent answering no tick at ``tick``."""
        return self.killed(uav, tick) or self.paused(uav, tick)

    def incarnation(self, uav: int, tick: int) -> int:
        """0 for the first agent of ``uav``, +1 for each restart at or before ``tick`` (the
        incarnation its messages and liveliness token carry, as a rejoin's)."""
        return sum(
            1 for f in self.faults if f.kind == "restart" and uav in f.uavs and f.start_tick <= tick
        )

    def clock_offset_ticks(self, uav: int, tick: int) -> int:
        """How many ticks ahead (+) or behind (-) this UAV's clock is at ``tick``."""
        offset = 0
        for f in self.faults:
            if f.kind == "clock_skew" and uav in f.uavs and f.start_tick <= tick:
                offset = int(round(f.fields["offset_s"] / self.ts))
        return offset

    # -- network faults ------------------------------------------------------------------

    def cut_links(self, fault: ScheduledFault) -> frozenset[tuple[int, int]]:
        """The directed UAV->UAV links a partition or stall acts on."""
        side = set(fault.uavs)
        if fault.kind == "partition":
            rest = [u for u in self.uav_ids if u not in side]
            return frozenset({(a, b) for a in side for b in rest} | {(b, a) for a in side for b in rest})
        if fault.kind == "stall":
            (k,) = fault.uavs
            return frozenset({(k, j) for j in self.uav_ids if j != k}
                             | {(j, k) for j in self.uav_ids if j != k})
        raise ValueError(f"a {fault.kind} fault acts on no link")

    def link_cut(self, sender: int, receiver: int, tick: int) -> bool:
        """A partition active at ``tick`` separates ``sender`` from ``receiver``."""
        return any(
            f.kind == "partition" and f.active(tick) and (sender, receiver) in self.cut_links(f)
            for f in self.faults
        )

    # -- events --------------------------------------------------------------------------

    def events_at(self, tick: int) -> list[tuple[str, ScheduledFault]]:
        """``(phase, fault)`` of every fault that starts (``"start"``) or ends (``"end"``)
        at ``tick``, in schedule order."""
        out = [("start", f) for f in self.faults if f.start_tick == tick]
        out += [("end", f) for f in self.faults if f.end_tick == tick]
        return out


def last_fault_end_s(schedule: FaultSchedule) -> float | None:
    """When the last fault is over, s: the end of the last window, or the last kill /
    restart / skew start (None without faults)."""
    ends = [(f.end_tick if f.end_tick is not None else f.start_tick) for f in schedule.faults]
    return max(ends) * schedule.ts if ends else None


def resettle_time_s(
    times: Any, worst_error_m: Any, after_s: float, threshold_m: float, hold_s: float
) -> float | None:
    """Seconds from ``after_s`` (a fault's end) until the worst edge distance error falls
    below ``threshold_m`` and stays there ``hold_s`` (the settle rule of the metrics, run
    from ``after_s``); None if it never does."""
    import numpy as np

    from swarm_async.metrics import settle_time

    t = np.asarray(times, dtype=float)
    keep = t >= after_s - 1e-9
    settled = settle_time(t[keep], np.asarray(worst_error_m, dtype=float)[keep], threshold_m, hold_s)
    return None if settled is None else max(0.0, settled - after_s)


def fault_outcome(scenario: Scenario, times: Any, positions: dict[int, Any]) -> dict[str, Any]:
    """How a faulted run came out, from its per-tick positions ((T, 2) per UAV):
    ``last_fault_end_s``, ``resettle_s`` (from then until the formation settles again, by
    the scenario's settle rule; None: never), ``worst_separation_m`` (closest pair, whole
    run) and ``worst_distance_error_m`` (worst edge distance error from the first fault on)."""
    import itertools

    import numpy as np

    t = np.asarray(times, dtype=float)
    errors = [np.abs(np.hypot(*(np.asarray(positions[e.b]) - np.asarray(positions[e.a])).T)
                     - e.distance_m) for e in scenario.formation.edges]
    worst = np.max(np.stack(errors, axis=1), axis=1)
    schedule = FaultSchedule.of(scenario)
    end = last_fault_end_s(schedule)
    first = min((f.start_tick for f in schedule.faults), default=0) * schedule.ts
    form = scenario.formation
    pairs = itertools.combinations(sorted(positions), 2)
    seps = [float(np.min(np.hypot(*(np.asarray(positions[a]) - np.asarray(positions[b])).T)))
            for a, b in pairs]
    return {
        "last_fault_end_s": end,
        "resettle_s": resettle_time_s(t, worst, end if end is not None else 0.0,
                                      form.settle_threshold_m, form.settle_hold_s),
        "worst_separation_m": min(seps) if seps else None,
        "worst_distance_error_m": float(worst[t >= first - 1e-9].max()),
    }


__all__ = ["fault_outcome", "last_fault_end_s", "resettle_time_s","FaultSchedule", "ScheduledFault", "tick_of",
           "KillFault", "RestartFault", "PauseFault", "PartitionFault", "StallFault",
           "ClockSkewFault"]
