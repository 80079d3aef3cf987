"""Faults on a schedule on paper Example III (two obstacles): kill + restart, pause,
partition and stall each complete with no obstacle incursion, separation kept and the
formation settled again after the fault; in one process (memory bus, then real Zenoh
sessions) and under ``launch`` (real OS processes, SIGKILL / SIGSTOP / SIGCONT, real
Zenoh), where the world holds each process fault's tick until the launcher confirms the
signal landed (agents/fault_injector.py). Nothing is mocked."""

from __future__ import annotations

import asyncio
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.fault_injector import (
    FaultAppliedMsg,
    ProcessFaultBarrier,
    ProcessFaultInjector,
    fault_applied_key,
)
from agents.recorder import Recorder
from agents.world import World
from swarm_async.faults import FaultSchedule, fault_outcome
from swarm_async.scenario import Scenario, load_scenario, with_overrides
from tests.agents.conftest import (
    ROOT,
    assert_whole_ticks,
    events_of,
    example1,
    rows_of,
    run_cli,
    run_in_memory,
    summary_of,
)
from tests.agents.test_interrupt import our_processes
from transport.auth import AuthenticatedTransport, RunKey, Signer
from transport.memory import MemoryBus, MemoryTransport
from transport.messages import encode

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


def assert_survived(out: Path, sc: Scenario, specs: list[dict]) -> dict:
    """Complete, every tick once, no incursion, separation kept, one tracker, re-settled,
    and every fault (``specs``, as given, in tick order) logged at its tick with its fields,
    none unconfirmed."""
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
    starts = [e for e in faults if e["phase"] == "start"]
    assert len(starts) == len(specs)
    for e, spec in zip(starts, specs):  # the specs in tick order
        assert {k: e[k] for k in spec} == spec
    assert not [e for e in events if e["type"] == "fault_unconfirmed"]
    return o


def assert_case_effect(out: Path, sc: Scenario, case: str) -> None:
    """The fault did what it says (seen in the log)."""
    events = events_of(out)
    rows = rows_of(out)
    if case == "kill_restart":
        lost = [e["tick"] for e in events if e["type"] == "agent_lost" and e["uav"] == 3]
        joined = [e["tick"] for e in events if e["type"] == "agent_joined" and e["uav"] == 3]
        rejoined = [e for e in events if e["type"] == "agent_rejoined" and e["uav"] == 3]
        assert lost == [40], lost  # killed at 20 s: lost at that tick (launch: held for it)
        assert len(joined) == 1 and [e["tick"] for e in rejoined] == [70], events
        assert rejoined[0]["incarnation"] == 1
        restart = [e for e in events if e["type"] == "fault" and e["kind"] == "restart"]
        assert restart[0]["incarnation"] == 1
        dead = [int(r["tick"]) for r in rows if r["uav"] == "3" and r["agent_alive"] == "0"]
        assert dead == list(range(40, 70)), dead  # down from the kill to the restart
        late = [int(r["tick"]) for r in rows if r["uav"] == "3" and r["solved"] == "1"]
        assert any(k >= 70 for k in late)  # the new incarnation solves
    elif case == "pause":
        missed = {e["tick"] for e in events if e["type"] == "agent_missed" and e["uav"] == 2}
        # frozen over [50 s, 55 s) exactly (launch: SIGSTOP before tick 100 is served,
        # SIGCONT before tick 110), answering again from the pause's end
        assert missed == set(range(100, 110)), sorted(missed)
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
    assert_survived(out, sc, CASES[case])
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


#: the process faults ``launch`` applies (signals, a new process), flown together: UAV 3
#: is down over [20 s, 35 s), UAV 2 paused over [50 s, 55 s), so neither touches the other
LAUNCH_CASES = ("kill_restart", "pause")


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_process_faults_on_example3_land_at_their_tick_under_launch(tmp_path: Path) -> None:
    """Kill + restart of UAV 3 and a pause of UAV 2 in ONE ``launch`` (real OS processes,
    SIGKILL / SIGSTOP / SIGCONT, real Zenoh): the world holds each of their ticks until the
    launcher confirms the signal landed, so each takes effect at its tick, whatever the load.
    Partition and stall are network faults, applied by tick by each receiver's impairment
    layer alike in every deployment: covered in memory (test_a_fault_on_example3_in_memory)
    and over Zenoh (test_every_fault_on_example3_in_one_process_over_zenoh)."""
    faults = [f for case in LAUNCH_CASES for f in CASES[case]]
    out = tmp_path / "launch"
    args = ["launch", str(EXAMPLE3), "--no-dashboard", "--out", str(out)]
    for f in faults:
        args += ["--fault", as_option(f)]
    proc = run_cli(args, timeout=600, cwd=tmp_path)
    try:
        assert proc.returncode == 0, proc.stdout + proc.stderr
        sc = with_overrides(load_scenario(EXAMPLE3), faults=faults)
        assert summary_of(out).deployment == "multi-process"
        assert_survived(out, sc, faults)
        for case in LAUNCH_CASES:
            assert_case_effect(out, sc, case)
        assert "Traceback" not in proc.stderr
    finally:
        assert our_processes(out) == []  # no orphan (nor a stopped) process


# -- the barrier itself: the world's hold and the launcher's confirmation ---------------------


def process_state(proc: subprocess.Popen) -> str:
    """The state letter of ``/proc/<pid>/stat`` (``T``: stopped; ``Z``: a zombie)."""
    return Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[-1].split()[0]


def barrier_world(tmp_path: Path, transport: AuthenticatedTransport, run_id: str) -> World:
    sc = with_overrides(load_scenario(EXAMPLE3), transport="memory",
                        faults=[f for case in LAUNCH_CASES for f in CASES[case]])
    return World(sc, transport, run_id, Recorder(tmp_path, sc, None), transport_name="memory",
                 deployment="multi-process")


@pytest.mark.multiprocess
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
async def test_the_world_holds_a_process_fault_tick_until_the_launcher_confirms_it(
        tmp_path: Path) -> None:
    """On one memory bus, both sides authenticated with the run key: before each fault tick
    the world asks, the launcher signals real processes and confirms; when the world goes
    on the signal has landed (UAV 3's process reaped, UAV 2's stopped, then running again,
    the restart called). A confirmation without the run key is dropped and releases nothing."""
    bus = MemoryBus()
    key = RunKey.generate()
    world_side = AuthenticatedTransport(MemoryTransport(bus), Signer(key))
    launcher_side = AuthenticatedTransport(MemoryTransport(bus), Signer(key))
    world = barrier_world(tmp_path, world_side, "barrier-1")
    procs = {f"uav-{i}": subprocess.Popen(["sleep", "60"]) for i in (2, 3)}
    restarted: list[int] = []
    injector = ProcessFaultInjector(world.faults, "barrier-1", procs, restarted.append,
                                    max_bytes=world.sc.network.max_message_bytes)
    barrier = ProcessFaultBarrier(world, confirm_timeout_s=5.0)
    await injector.start(launcher_side)
    await barrier.start()
    task = asyncio.create_task(injector.run())
    try:
        async with asyncio.timeout(20):
            forged = encode(FaultAppliedMsg(run_id="barrier-1", tick=400, uavs=[2, 3]))
            await MemoryTransport(bus).publish(fault_applied_key("barrier-1"), forged, sent_tick=40)
            await asyncio.sleep(0.05)
            assert barrier.confirmed == {}
            assert world_side.rejected_counts().get("unauthenticated") == 1
            await barrier(39)  # no fault: nothing asked
            assert procs["uav-3"].poll() is None and barrier.confirmed == {}
            await barrier(40)  # kill UAV 3
            assert procs["uav-3"].poll() == -9 and barrier.confirmed == {2: 40, 3: 40}
            await barrier(70)  # restart UAV 3
            assert restarted == [3]
            await barrier(100)  # pause UAV 2
            assert process_state(procs["uav-2"]) == "T"
            await barrier(110)  # its end
            assert process_state(procs["uav-2"]) != "T"
            assert barrier.confirmed == {2: 110, 3: 110} and injector.rejected == 0
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        barrier.close()
        for proc in procs.values():
            proc.kill()
            proc.wait()
    assert not [e for e in events_of(tmp_path) if e["type"] == "fault_unconfirmed"]


@pytest.mark.multiprocess
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
async def test_over_hosts_each_injector_confirms_its_own_uavs_and_the_world_waits_for_the_right_one(
        tmp_path: Path) -> None:
    """Two injectors, as on two ``uav`` hosts (agents/uav_processes.py): one for UAV 2, one
    for UAV 3, each on its own key. UAV 2's host alone does not release UAV 3's kill: the
    world logs it unconfirmed (UAV 3 only); with UAV 3's host there, the next fault ticks
    are held until it applied them."""
    bus = MemoryBus()
    key = RunKey.generate()
    world = barrier_world(tmp_path, AuthenticatedTransport(MemoryTransport(bus), Signer(key)),
                          "barrier-3")
    procs = {f"uav-{i}": subprocess.Popen(["sleep", "60"]) for i in (2, 3)}
    restarted: list[int] = []
    injectors = {uav: ProcessFaultInjector(world.faults, "barrier-3", procs, restarted.append,
                                           max_bytes=world.sc.network.max_message_bytes,
                                           uavs=[uav], name=f"uavs-{uav}")
                 for uav in (2, 3)}
    barrier = ProcessFaultBarrier(world, confirm_timeout_s=0.5)
    await barrier.start()
    tasks = []
    try:
        async with asyncio.timeout(20):
            for uav in (2, 3):
                await injectors[uav].start(AuthenticatedTransport(MemoryTransport(bus), Signer(key)))
            tasks.append(asyncio.create_task(injectors[2].run()))
            await barrier(40)  # kill UAV 3: its host is not answering
            assert procs["uav-3"].poll() is None and barrier.confirmed == {2: 40}
            tasks.append(asyncio.create_task(injectors[3].run()))
            await barrier(70)  # the restart, and the kill still due before it
            assert procs["uav-3"].poll() == -9 and restarted == [3]
            await barrier(100)  # pause UAV 2
            assert process_state(procs["uav-2"]) == "T"
            assert barrier.confirmed == {2: 100, 3: 100}
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        barrier.close()
        for proc in procs.values():
            proc.kill()
            proc.wait()
    unconfirmed = [e for e in events_of(tmp_path) if e["type"] == "fault_unconfirmed"]
    assert [(e["tick"], e["kind"], e["uav"]) for e in unconfirmed] == [(40, "kill", 3)]


async def test_a_process_fault_nobody_confirms_is_an_event_not_a_hang(tmp_path: Path) -> None:
    """No launcher answering: the world holds the tick for the timeout, logs a
    ``fault_unconfirmed`` event naming the fault, and goes on."""
    transport = AuthenticatedTransport(MemoryTransport(MemoryBus()), Signer(RunKey.generate()))
    world = barrier_world(tmp_path, transport, "barrier-2")
    barrier = ProcessFaultBarrier(world, confirm_timeout_s=0.3)
    await barrier.start()
    loop = asyncio.get_running_loop()
    started = loop.time()
    async with asyncio.timeout(5):
        await barrier(100)
    held = loop.time() - started
    barrier.close()
    assert held >= 0.3, held  # it did hold (and asyncio.timeout bounds it)
    unconfirmed = [e for e in events_of(tmp_path) if e["type"] == "fault_unconfirmed"]
    assert [(e["tick"], e["kind"], e["uav"]) for e in unconfirmed] == [(100, "pause", 2)]
    assert "0.3 s" in unconfirmed[0]["reason"]


async def test_the_world_names_the_uavs_back_from_a_pause_or_a_restart(tmp_path: Path) -> None:
    """StateMsg.resumed at tick k: the UAVs that answered tick k - 1 but not k - 2 (the
    lockstep wait of the others also waits for their message of tick k - 1)."""
    from agents.runner import run_single_process

    sc = example1(duration_s=30.0, clock="lockstep", faults=[
        {"kind": "pause", "uav": 2, "at_s": 5.0, "duration_s": 2.0},
        {"kind": "kill", "uav": 3, "at_s": 10.0}, {"kind": "restart", "uav": 3, "at_s": 15.0}])
    seen: dict[int, list[int]] = {}
    send = World._send_states

    async def recorded(self, k: int) -> None:  # type: ignore[no-untyped-def]
        seen[k] = list(self._back_now)
        await send(self, k)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(World, "_send_states", recorded)
        async with asyncio.timeout(120):
            outcome = await run_single_process(sc, tmp_path / "run")
    assert not outcome.interrupted
    back = {k: v for k, v in seen.items() if v}
    # paused for ticks 10-13, answering 14 again; killed at 20, answering from 30 on
    assert back == {15: [2], 31: [3]}, back
