"""The fault schedule (swarm_async.faults): seconds to ticks, who is down, cut or skewed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarm_async.faults import FaultSchedule, last_fault_end_s, resettle_time_s, tick_of
from swarm_async.scenario import load_scenario, with_overrides

EXAMPLE1 = Path(__file__).resolve().parents[2] / "scenarios" / "paper_example1.toml"


def schedule(*faults: dict, clock: str | None = None) -> FaultSchedule:
    return FaultSchedule.of(with_overrides(load_scenario(EXAMPLE1), faults=list(faults),
                                           clock=clock))


def test_seconds_become_the_first_tick_at_or_after_them():
    assert tick_of(40.0, 0.5) == 80 and tick_of(40.1, 0.5) == 81 and tick_of(0.0, 0.5) == 0
    assert tick_of(0.3, 0.1) == 3  # 0.3 / 0.1 = 2.9999999999999996


def test_kill_then_restart_counts_incarnations():
    s = schedule({"kind": "kill", "uav": 3, "at_s": 20.0},
                 {"kind": "restart", "uav": 3, "at_s": 30.0},
                 {"kind": "kill", "uav": 3, "at_s": 50.0})
    assert [s.killed(3, k) for k in (39, 40, 59, 60, 99, 100)] == [False, True, True, False, False, True]
    assert not any(s.killed(1, k) for k in range(200))
    assert [s.incarnation(3, k) for k in (0, 59, 60, 150)] == [0, 0, 1, 1]
    assert s.down(3, 45) and not s.down(3, 70)


def test_a_pause_is_a_window_of_at_least_one_tick():
    s = schedule({"kind": "pause", "uav": 2, "at_s": 10.0, "duration_s": 5.0},
                 {"kind": "pause", "uav": 1, "at_s": 3.0, "duration_s": 0.01})
    assert [k for k in range(100) if s.paused(2, k)] == list(range(20, 30))
    assert [k for k in range(100) if s.paused(1, k)] == [6]
    assert [(p, f.kind) for p, f in s.events_at(20)] == [("start", "pause")]
    assert [(p, f.kind) for p, f in s.events_at(30)] == [("end", "pause")]


def test_a_partition_cuts_every_link_across_it_both_ways_only_while_it_lasts():
    s = schedule({"kind": "partition", "uavs": [1], "at_s": 10.0, "duration_s": 2.0})
    (f,) = s.faults
    assert s.cut_links(f) == {(1, 2), (2, 1), (1, 3), (3, 1)}
    assert s.link_cut(1, 2, 20) and s.link_cut(3, 1, 23)
    assert not s.link_cut(2, 3, 21) and not s.link_cut(1, 2, 24) and not s.link_cut(1, 2, 19)


def test_a_stall_acts_on_every_link_to_and_from_its_uav():
    s = schedule({"kind": "stall", "uav": 2, "at_s": 1.0, "duration_s": 1.0})
    assert s.cut_links(s.faults[0]) == {(2, 1), (2, 3), (1, 2), (3, 2)}


def test_clock_skew_in_ticks_from_its_start():
    s = schedule({"kind": "clock_skew", "uav": 2, "offset_s": -1.0, "at_s": 5.0}, clock="realtime")
    assert [s.clock_offset_ticks(2, k) for k in (9, 10, 300)] == [0, -2, -2]
    assert s.clock_offset_ticks(1, 50) == 0


def test_resettle_counts_from_the_end_of_the_fault():
    times = np.arange(0, 60, 0.5)
    worst = np.where((times >= 20) & (times < 34), 50.0, 5.0)
    assert resettle_time_s(times, worst, 25.0, 20.0, 10.0) == 9.0
    assert resettle_time_s(times, np.full_like(times, 50.0), 25.0, 20.0, 10.0) is None
    s = schedule({"kind": "pause", "uav": 2, "at_s": 10.0, "duration_s": 5.0},
                 {"kind": "kill", "uav": 1, "at_s": 12.0})
    assert last_fault_end_s(s) == 15.0 and last_fault_end_s(schedule()) is None
