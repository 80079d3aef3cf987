"""Faults on a schedule on paper Example III (two obstacles): kill + restart, pause,
partition and stall each complete with no obstacle incursion, separation kept and the
formation settled again after the fault; in one process (memory bus, then real Zenoh
sessions) and under ``launch`` (real OS processes, SIGKILL / SIGSTOP / SIGCONT, real
Zenoh). Nothing is mocked."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from swarm_async.faults import FaultSchedule, fault_outcome
from swarm_async.scenario import Scenario, load_scenario, with_overrides
from tests.agents.conftest import (
    ROOT,
    assert_whole_ticks,
    events_of,
    rows_of,
    run_cli,
    run_in_memory,
    summary_of,
)
from tests.agents.test_interrupt import our_processes

EXAMPLE3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"

#: the issue's examples, timed on Example III: the target meets obstacle 1 near t = 50 s
#: (UAV 1 tracks on its arc) and obstacle 2 near t = 130 s (UAV 3 tracks on its arc)
CASES: dict[str, list[dict]] = {
    "kill_restart": [{"kind": "kill", "uav": 3, "at_s": 20.0},
                     {"kind": "restart", "uav": 3, "at_s": 35.0}],
    "pause": [{"kind": "pause", "uav": 2, "at_s": 50.0, "duration_s": 5.0}],
    "partition": [{"kind": "partition", "uavs": [1], "at_s": 30.0, "duration_s": 10.0}],
    "stall": [{"kind": "stall", "uav": 1, "at_s": 20.0, "duration_s": 3.0}],
}


def as_option(fault: dict) -> str:
    return ",".join(
        f"{k}={'+'.join(map(str, v)) if isinstance(v, list) else v}" for k, v in fault.items()
    )


def outcome(out: Path, sc: Scenario) -> dict:
    with open(out / "trajectory.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    ids = sc.uav_ids
    times = np.array([float(r["t"]) for r in rows if int(r["uav"]) == ids[0]])
    pos = {i: np.array([[float(r["px"]), float(r["py"])] for r in rows if int(r["uav"]) == i])
           for i in ids}
    return fault_outcome(sc, times, pos)


def assert_survived(out: Path, sc: Scenario, case: str) -> dict:
    """Complete, every tick once, no incursion, separation kept, one tracker, re-settled,
    and every fault logged at its tick with its fields."""
    s = summary_of(out)
    assert s.complete is True, s
    assert assert_whole_ticks(rows_of(out), sc.uav_ids) == sc.run.ticks
    assert s.min_obstacle_clearance_m > 0.0, s.min_obstacle_clearance_m
    assert s.min_separation_m >= sc.mpc.separation_m, s.min_separation_m
    assert s.ticks_without_single_tracker == 0
    o = outcome(out, sc)
    assert o["resettle_s"] is not None, o
    events = events_of(out)
    faults = [e for e in events if e["type"] == "fault"]
    schedule = FaultSchedule.of(sc)
    expected = [(phase, f.start_tick if phase == "start" else f.end_tick, f.kind)
                for k in range(sc.run.ticks) for phase, f in schedule.events_at(k)]
    assert [(e["phase"], e["tick"], e["kind"]) for e in faults] == expected
    for e, spec in zip([e for e in faults if e["phase"] == "start"], CASES[case]):
        assert {k: e[k] for k in spec} == spec
    return o


def assert_case_effect(out: Path, sc: Scenario, case: str) -> None:
    """The fault did what it says (seen in the log)."""
    events = events_of(out)
    rows = rows_of(out)
    if case == "kill_restart":
        lost = [e["tick"] for e in events if e["type"] == "agent_lost" and e["uav"] == 3]
        joined = [e["tick"] for e in events if e["type"] == "agent_joined" and e["uav"] == 3]
        rejoined = [e for e in events if e["type"] == "agent_rejoined" and e["uav"] == 3]
        assert lost and 40 <= lost[0] < 70, lost
        assert len(joined) == 1 and len(rejoined) == 1 and rejoined[0]["tick"] >= 70, events
        assert rejoined[0]["incarnation"] == 1
        restart = [e for e in events if e["type"] == "fault" and e["kind"] == "restart"]
        assert restart[0]["incarnation"] == 1
        dead = [int(r["tick"]) for r in rows if r["uav"] == "3" and r["agent_alive"] == "0"]
        # down from the kill (under launch the SIGKILL lands within a tick or two of it),
        # answering again after the restart
        assert dead and 40 <= min(dead) <= 43 and max(dead) < 100, dead
        late = [int(r["tick"]) for r in rows if r["uav"] == "3" and r["solved"] == "1"]
        assert any(k >= 70 for k in late)  # the new incarnation solves
    elif case == "pause":
        missed = {e["tick"] for e in events if e["type"] == "agent_missed" and e["uav"] == 2}
        window = set(range(100, 110))
        assert len(missed & window) >= 5, sorted(missed)  # frozen (signals land within a tick or so)
        assert not {k for k in missed if k >= 115}
    elif case == "partition":
        by_tick = {(int(r["tick"]), r["uav"]): r for r in rows}
        dropped = int(by_tick[(85, "2")]["msg_dropped"]) - int(by_tick[(55, "2")]["msg_dropped"])
        assert dropped >= 15  # UAV 1's predictions to UAV 2 sent in [60, 80) are lost
        assert by_tick[(200, "2")]["msg_dropped"] == by_tick[(85, "2")]["msg_dropped"]
    elif case == "stall":
        s = summary_of(out)
        assert all(u.messages.dropped == 0 for u in s.uavs.values())


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_fault_on_example3_in_memory(tmp_path: Path, case: str) -> None:
    sc = with_overrides(load_scenario(EXAMPLE3), transport="memory", faults=CASES[case])
    out = tmp_path / case
    outcome_ = run_in_memory(sc, out)
    assert not outcome_.interrupted
    assert_survived(out, sc, case)
    assert_case_effect(out, sc, case)


def test_a_faulted_lockstep_run_writes_the_same_log_twice(tmp_path: Path) -> None:
    faults = [f for fs in CASES.values() for f in fs]
    sc = with_overrides(load_scenario(EXAMPLE3), transport="memory", faults=faults,
                        duration_s=70.0)
    for name in ("a", "b"):
        run_in_memory(sc, tmp_path / name)
    assert (tmp_path / "a" / "trajectory.csv").read_bytes() == (
        tmp_path / "b" / "trajectory.csv").read_bytes()


@pytest.mark.zenoh
def test_every_fault_on_example3_in_one_process_over_zenoh(tmp_path: Path) -> None:
    faults = [f for fs in CASES.values() for f in fs if f["kind"] != "pause"]
    out = tmp_path / "zenoh"
    args = ["run", str(EXAMPLE3), "--transport", "zenoh", "--no-dashboard", "--out", str(out)]
    for f in faults:
        args += ["--fault", as_option(f)]
    proc = run_cli(args, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    sc = with_overrides(load_scenario(EXAMPLE3), faults=faults)
    s = summary_of(out)
    assert s.complete and s.min_obstacle_clearance_m > 0
    assert s.min_separation_m >= sc.mpc.separation_m
    assert outcome(out, sc)["resettle_s"] is not None
    kinds = [e["kind"] for e in events_of(out) if e["type"] == "fault" and e["phase"] == "start"]
    assert kinds == [f.kind for f in FaultSchedule.of(sc).faults]  # by tick, then file order
    assert sorted(kinds) == ["kill", "partition", "restart", "stall"]


@pytest.mark.zenoh
@pytest.mark.multiprocess
@pytest.mark.parametrize("case", sorted(CASES))
def test_a_fault_on_example3_under_launch(tmp_path: Path, case: str) -> None:
    out = tmp_path / case
    args = ["launch", str(EXAMPLE3), "--no-dashboard", "--out", str(out)]
    for f in CASES[case]:
        args += ["--fault", as_option(f)]
    proc = run_cli(args, timeout=600, cwd=tmp_path)
    try:
        assert proc.returncode == 0, proc.stdout + proc.stderr
        sc = with_overrides(load_scenario(EXAMPLE3), faults=CASES[case])
        assert summary_of(out).deployment == "multi-process"
        assert_survived(out, sc, case)
        assert_case_effect(out, sc, case)
        assert "Traceback" not in proc.stderr
    finally:
        assert our_processes(out) == []  # no orphan (nor a stopped) process
