"""``swarm-async router | world | uav`` as real processes on loopback: a lockstep run split
over processes writes the memory run's trajectory.csv; an outside zenoh-python client on
the router (the docs' subscriber, run as written) receives every prediction; a UAV with
another scenario is refused; ``uav`` without ``--run-id`` finds the one run or says why
not; a killed ``uav`` process started again rejoins with the next incarnation."""

from __future__ import annotations

import json
import re
import signal
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from agents.wiring import PAUSE_SIGNAL, RESUME_SIGNAL
from tests.agents.conftest import EXAMPLE1, events_of, example1, rows_of, run_in_memory, summary_of
from tests.hosts.conftest import Procs, live_events, wait_for
from transport.zenoh_transport import free_tcp_port, loopback_endpoint

pytestmark = [pytest.mark.zenoh, pytest.mark.multiprocess]

ROOT = Path(__file__).resolve().parents[2]
DURATION = "20"


def watcher_script(tmp_path: Path) -> Path:
    """The subscriber of docs/watching.md, saved as it is printed there."""
    text = (ROOT / "docs" / "watching.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert len(code.strip().splitlines()) <= 13, "the docs promise a short subscriber"
    path = tmp_path / "watch.py"
    path.write_text(code, encoding="utf-8")
    return path


def start_router(procs: Procs) -> str:
    endpoint = loopback_endpoint(free_tcp_port())
    procs.start("router", ["router", "--listen", endpoint])
    wait_for("the router", lambda: "listening" in procs.log("router"), 20)
    return endpoint


def world_args(endpoint: str, out: Path, *extra: str) -> list[str]:
    return ["world", str(EXAMPLE1), "--connect", endpoint, "--out", str(out),
            "--no-dashboard", "--duration", DURATION, *extra]


def uav_args(endpoint: str, ids: str, *extra: str) -> list[str]:
    return ["uav", str(EXAMPLE1), "--connect", endpoint, "--ids", ids, "--duration", DURATION,
            *extra]


def test_world_and_uav_processes_write_the_memory_log_and_an_outside_client_sees_it_all(
        tmp_path: Path, procs: Procs) -> None:
    reference = tmp_path / "memory"
    run_in_memory(example1(duration_s=float(DURATION)), reference, scenario_file=EXAMPLE1)
    endpoint = start_router(procs)
    procs.start_command("watch", [sys.executable, str(watcher_script(tmp_path)), endpoint])
    wait_for("the watcher", lambda: "subscribed" in procs.log("watch"), 30)
    out = tmp_path / "hosts"
    procs.start("world", world_args(endpoint, out))
    procs.start("uav-1-2", uav_args(endpoint, "1,2"))  # finds the run by its scenario
    procs.start("uav-3", uav_args(endpoint, "3"))
    assert procs.wait("world", 120) == 0, procs.log("world")
    assert procs.wait("uav-1-2", 30) == 0, procs.log("uav-1-2")
    assert procs.wait("uav-3", 30) == 0, procs.log("uav-3")
    run_id = summary_of(out).run_id
    assert f"run id: {run_id}" in procs.log("world")
    assert (out / "trajectory.csv").read_bytes() == (reference / "trajectory.csv").read_bytes()
    s = summary_of(out)
    assert (s.deployment, s.complete, s.join_refused) == ("multi-host", True, 0)

    procs.stop("watch", signal.SIGTERM)
    lines = [l for l in procs.log("watch").splitlines() if l.startswith("swarm/")]
    kinds: Counter[str] = Counter()
    for line in lines:
        key, payload = line.split(" ", 1)
        assert key.startswith(f"swarm/{run_id}/"), key
        if not key.endswith("/snapshot"):
            kinds[json.loads(payload)["kind"]] += 1
    ticks, uavs = s.ticks, len(s.uavs)
    sent = sum(u.messages.sent for u in s.uavs.values())
    assert sent == ticks * uavs
    assert kinds["prediction"] == sent, kinds  # every prediction of the run, none lost
    assert kinds["control"] == ticks * uavs, kinds
    assert kinds["state"] == ticks * uavs, kinds
    assert kinds["bye"] == 1 and kinds["join"] >= uavs and kinds["welcome"] >= uavs, kinds


def test_a_uav_with_another_scenario_is_refused(tmp_path: Path, procs: Procs) -> None:
    endpoint = start_router(procs)
    out = tmp_path / "run"
    procs.start("world", world_args(endpoint, out))
    run_id = wait_for("the run id", lambda: re.search(r"run id: (\S+)", procs.log("world")), 30)[1]
    procs.start("other", uav_args(endpoint, "2", "--seed", "99", "--run-id", run_id))
    assert procs.wait("other", 60) == 2
    assert "scenario hash" in procs.log("other") and "refused" in procs.log("other")
    assert "Traceback" not in procs.log("other")
    procs.start("uavs", uav_args(endpoint, "1-3", "--run-id", run_id))
    assert procs.wait("world", 120) == 0, procs.log("world")
    assert procs.wait("uavs", 30) == 0
    s = summary_of(out)
    assert s.complete and s.join_refused == 1
    refused = [e for e in events_of(out) if e["type"] == "join_refused"]
    assert [e["uav"] for e in refused] == [2] and "scenario hash" in refused[0]["reason"]
    assert s.uavs["2"].missed_ticks == 0  # the right UAV 2 flew the whole run


def test_uav_finds_no_run_or_too_many(tmp_path: Path, procs: Procs) -> None:
    endpoint = start_router(procs)
    procs.start("lonely", uav_args(endpoint, "1", "--startup-timeout", "2"))
    assert procs.wait("lonely", 30) == 2
    assert "no run of scenario 'paper_example1' found within 2 s" in procs.log("lonely")
    for name in ("world-a", "world-b"):
        procs.start(name, world_args(endpoint, tmp_path / name, "--startup-timeout", "60"))
    for name in ("world-a", "world-b"):
        wait_for(name, lambda: "run id:" in procs.log(name), 30)
    procs.start("confused", uav_args(endpoint, "1", "--startup-timeout", "20"))
    assert procs.wait("confused", 40) == 2
    assert "2 runs of scenario 'paper_example1'" in procs.log("confused")
    assert "--run-id" in procs.log("confused")
    for name in ("world-a", "world-b"):
        assert procs.stop(name) == 130  # interrupted while waiting: no tick simulated


def test_bad_ids_and_endpoints_are_exit_2(tmp_path: Path, procs: Procs) -> None:
    for n, args in enumerate((
        ["uav", str(EXAMPLE1), "--connect", "tcp/127.0.0.1:1", "--ids", "3-1"],
        ["uav", str(EXAMPLE1), "--connect", "tcp/127.0.0.1:1", "--ids", "x"],
        ["uav", str(EXAMPLE1), "--connect", "nonsense", "--ids", "1"],
        ["world", str(EXAMPLE1), "--connect", "nonsense"],
        ["router", "--listen", "nonsense"],
    )):
        procs.start(f"bad-{n}", args)
        assert procs.wait(f"bad-{n}", 30) == 2, (args, procs.log(f"bad-{n}"))
        assert "Traceback" not in procs.log(f"bad-{n}")


def test_a_killed_uav_process_started_again_rejoins(tmp_path: Path, procs: Procs) -> None:
    endpoint = start_router(procs)
    out = tmp_path / "run"
    procs.start("world", world_args(endpoint, out, "--duration", "90"))
    run_id = wait_for("the run id", lambda: re.search(r"run id: (\S+)", procs.log("world")), 30)[1]
    common = ("--duration", "90", "--run-id", run_id)
    procs.start("uav-1-2", uav_args(endpoint, "1,2", *common))
    procs.start("uav-3", uav_args(endpoint, "3", *common))
    wait_for("tick 20", lambda: any(e["tick"] >= 20 for e in live_events(out)), 60)
    procs.procs["uav-3"].kill()
    procs.wait("uav-3", 10)
    lost = wait_for("agent_lost", lambda: [e for e in live_events(out)
                                           if e["type"] == "agent_lost"], 30)
    # hold the world (the dashboard's pause signal) while the new process starts: a run
    # that flies its remaining ticks faster than an interpreter starts would end first
    procs.procs["world"].send_signal(PAUSE_SIGNAL)
    procs.start("uav-3-again", uav_args(endpoint, "3", *common))
    wait_for("agent_rejoined", lambda: [e for e in live_events(out)
                                        if e["type"] == "agent_rejoined"], 60)
    procs.procs["world"].send_signal(RESUME_SIGNAL)
    assert procs.wait("world", 150) == 0, procs.log("world")
    assert procs.wait("uav-3-again", 30) == 0, procs.log("uav-3-again")
    events = events_of(out)
    assert [e["uav"] for e in lost] == [3]
    rejoined = [e for e in events if e["type"] == "agent_rejoined"]
    assert [(e["uav"], e["incarnation"]) for e in rejoined] == [(3, 1)], rejoined
    back = rejoined[0]["tick"]
    s = summary_of(out)
    assert s.complete and s.ticks == 180
    rows = [r for r in rows_of(out)]
    mine = [r for r in rows if r["uav"] == "3"]
    alive = [r["agent_alive"] == "1" for r in mine]
    died = alive.index(False)
    # the world is paused right after the loss is logged, so the rejoin may be stamped with
    # the very tick whose row first shows UAV 3 down (never an earlier one)
    assert died >= 20 and lost[0]["tick"] <= back and died <= back
    # from the tick after it rejoined, UAV 3 answers every tick again
    assert all(alive[back + 1:]), [k for k, a in enumerate(alive) if not a]
    # its neighbour UAV 2 takes up the new incarnation's predictions (sequence numbers
    # restarted at 0): at the end it receives one prediction per neighbour per tick again
    received = [int(r["msg_received"]) for r in rows if r["uav"] == "2"]
    assert all(b - a == 2 for a, b in zip(received[-20:], received[-19:])), received[-20:]
    assert all(b - a == 1 for a, b in zip(received[died + 3:back - 1], received[died + 4:back]))


def test_a_realtime_run_over_processes(tmp_path: Path, procs: Procs) -> None:
    endpoint = start_router(procs)
    out = tmp_path / "rt"
    rt = ("--clock", "realtime", "--speed", "1", "--duration", "6")
    procs.start("world", world_args(endpoint, out, *rt))
    time.sleep(1.5)  # the UAVs come later: the world waits for them before its first tick
    procs.start("uavs", uav_args(endpoint, "1-3", *rt))
    assert procs.wait("world", 90) == 0, procs.log("world")
    assert procs.wait("uavs", 30) == 0, procs.log("uavs")
    s = summary_of(out)
    assert s.clock == "realtime" and s.complete and s.ticks == 12
    # the wait for them is reported apart from the flight, which is paced at speed 1
    assert 1.5 <= s.join_wait_s < s.wall_time_s
    assert s.wall_time_s - s.join_wait_s >= 0.9 * s.sim_time_s
    for uid, u in s.uavs.items():  # a tick lasts 0.5 s: even a loaded machine answers most
        assert u.solves > 0 and u.missed_ticks < 6, (uid, u)


def test_launch_with_agents_grouped_and_a_watcher_on_base_port(tmp_path: Path, procs: Procs) -> None:
    from tests.hosts.test_ports import fixed_base, with_base_port

    reference = tmp_path / "memory"
    run_in_memory(example1(duration_s=float(DURATION)), reference, scenario_file=EXAMPLE1)
    base = fixed_base(5)
    spec = with_base_port(tmp_path, base)
    procs.start_command("watch", [sys.executable, str(watcher_script(tmp_path)),
                                  loopback_endpoint(base)])
    out = tmp_path / "launch"
    procs.start("launch", ["launch", str(spec), "--ids-per-process", "2", "--no-dashboard",
                           "--duration", DURATION, "--out", str(out)])
    assert procs.wait("launch", 120) == 0, procs.log("launch")
    assert (out / "trajectory.csv").read_bytes() == (reference / "trajectory.csv").read_bytes()
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["uav-1,2.log", "uav-3.log", "world.log"]
    s = summary_of(out)
    assert s.deployment == "multi-process" and s.dead_processes == []
    procs.stop("watch", signal.SIGTERM)
    seen: dict[int, list[int]] = {1: [], 2: [], 3: []}
    for line in procs.log("watch").splitlines():
        if line.startswith(f"swarm/{s.run_id}/uav/") and "/prediction " in line:
            msg = json.loads(line.split(" ", 1)[1])
            seen[msg["sender"]].append(msg["tick"])
    # the watcher may connect once launch's router is up, after the first ticks under load;
    # from then on it gets every prediction, in order, to the last tick
    for uav, ticks in seen.items():
        assert ticks and ticks == list(range(ticks[0], s.ticks)), (uav, ticks)


def test_uav_processes_leave_when_the_world_dies(tmp_path: Path, procs: Procs) -> None:
    endpoint = start_router(procs)
    out = tmp_path / "run"
    procs.start("world", world_args(endpoint, out, "--duration", "300"))
    procs.start("uavs", uav_args(endpoint, "1-3", "--duration", "300"))
    wait_for("tick 5", lambda: any(e["tick"] >= 5 for e in live_events(out)), 60)
    procs.procs["world"].kill()  # no bye
    assert procs.wait("uavs", 30) == 1
    assert "went away without saying bye" in procs.log("uavs")


async def test_run_over_zenoh_shows_every_message_to_a_client_on_base_port(tmp_path: Path) -> None:
    import asyncio

    from agents.runner import run_single_process
    from swarm_async.scenario import parse_scenario
    from tests.hosts.test_ports import fixed_base
    from transport.zenoh_transport import ZenohTransport

    base = fixed_base(4)
    data = example1(transport="zenoh", duration_s=10.0).model_dump(mode="json")
    data["transport"]["base_port"] = base
    sc = parse_scenario(data, "<test>")
    kinds: Counter[str] = Counter()

    async def watch() -> ZenohTransport:  # connects as soon as the world's router is up
        client = await ZenohTransport.open(connect=[loopback_endpoint(base)], mode="client",
                                           extra_config={"connect/timeout_ms": 30000})
        await client.subscribe("swarm/**", lambda d: kinds.update([d.key.rsplit("/", 1)[-1]]))
        return client

    async with asyncio.timeout(90):
        watcher = asyncio.create_task(watch())
        outcome = await run_single_process(sc, tmp_path / "run")
        client = await watcher
        await client.close()
    ticks = outcome.summary.ticks
    assert outcome.summary.complete and ticks == 20
    assert kinds["prediction"] == kinds["control"] == ticks * 3, kinds
