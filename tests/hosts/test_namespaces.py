"""Hosts with their own network stacks: network namespaces on one bridge (made and removed
by the test; skipped with the reason where they cannot be made). Router and world on one
host, UAV agents on two others: the lockstep run writes the memory run's trajectory.csv,
and a killed ``uav`` process started again on its host rejoins."""

from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path

import pytest

from tests.agents.conftest import CLI, ROOT, cli_env, events_of, rows_of, run_cli, summary_of
from tests.hosts.conftest import live_events, wait_for
from tests.hosts.netns import NamespaceHosts, namespaces_unavailable

pytestmark = [pytest.mark.zenoh, pytest.mark.multiprocess]

EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"
EXAMPLE3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"
PORT = 7447


@pytest.fixture
def hosts(tmp_path: Path):
    reason = namespaces_unavailable()
    if reason:
        pytest.skip(reason)
    with NamespaceHosts(3) as h:
        yield h
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not [n for n in h.hosts + [h.switch] if n in out], "namespaces left behind"


def start(hosts: NamespaceHosts, k: int, name: str, args: list[str], logs: Path):
    return hosts.popen(k, [str(CLI), *args], log=logs / f"{name}.log", env=cli_env(), cwd=logs)


def log(logs: Path, name: str) -> str:
    return (logs / f"{name}.log").read_text(encoding="utf-8", errors="replace")


def finish(proc: subprocess.Popen, timeout: float, logs: Path, name: str) -> int:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{name} still running after {timeout} s:\n{log(logs, name)[-3000:]}")


def test_a_run_over_three_namespace_hosts_writes_the_memory_log(
        tmp_path: Path, hosts: NamespaceHosts) -> None:
    opts = ["--duration", "80", "--loss", "0.3", "--delay-ticks", "2"]
    reference = tmp_path / "memory"
    r = run_cli(["run", str(EXAMPLE3), "--no-dashboard", "--out", str(reference), *opts],
                timeout=240, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    logs = tmp_path / "logs"
    logs.mkdir()
    router = f"tcp/{hosts.address(0)}:{PORT}"
    start(hosts, 0, "router", ["router", "--listen", router], logs)
    out = tmp_path / "hosts"
    world = start(hosts, 0, "world", ["world", str(EXAMPLE3), "--connect", router, "--out",
                                      str(out), "--no-dashboard", *opts], logs)
    uavs = [start(hosts, 1, "uav-a", ["uav", str(EXAMPLE3), "--connect", router, "--ids", "1,2",
                                      *opts], logs),
            start(hosts, 2, "uav-b", ["uav", str(EXAMPLE3), "--connect", router, "--ids", "3",
                                      *opts], logs)]
    assert finish(world, 300, logs, "world") == 0, log(logs, "world")
    for proc, name in zip(uavs, ("uav-a", "uav-b")):
        assert finish(proc, 30, logs, name) == 0, log(logs, name)
    s = summary_of(out)
    assert s.deployment == "multi-host" and s.complete
    assert s.tracker_switches and s.uavs["1"].messages.dropped > 0
    late = [e["type"] for e in events_of(out) if e["type"] in ("agent_missed", "agents_missing")]
    assert (out / "trajectory.csv").read_bytes() == (reference / "trajectory.csv").read_bytes(), late


def test_a_killed_uav_process_restarted_on_its_host_rejoins(
        tmp_path: Path, hosts: NamespaceHosts) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    router = f"tcp/{hosts.address(0)}:{PORT}"
    opts = ["--duration", "90"]
    start(hosts, 0, "router", ["router", "--listen", router], logs)
    out = tmp_path / "run"
    world = start(hosts, 0, "world", ["world", str(EXAMPLE1), "--connect", router, "--out",
                                      str(out), "--no-dashboard", *opts], logs)
    run_id = wait_for("the run id", lambda: re.search(r"run id: (\S+)", log(logs, "world")), 30)[1]
    common = ["--connect", router, "--run-id", run_id, *opts]
    start(hosts, 1, "uav-a", ["uav", str(EXAMPLE1), "--ids", "1,2", *common], logs)
    victim = start(hosts, 2, "uav-b", ["uav", str(EXAMPLE1), "--ids", "3", *common], logs)
    wait_for("tick 20", lambda: any(e["tick"] >= 20 for e in live_events(out)), 60)
    victim.kill()
    victim.wait(timeout=10)
    wait_for("agent_lost", lambda: [e for e in live_events(out) if e["type"] == "agent_lost"], 30)
    again = start(hosts, 2, "uav-b2", ["uav", str(EXAMPLE1), "--ids", "3", *common], logs)
    assert finish(world, 150, logs, "world") == 0, log(logs, "world")
    assert finish(again, 30, logs, "uav-b2") == 0, log(logs, "uav-b2")
    events = events_of(out)
    assert [e["uav"] for e in events if e["type"] == "agent_lost"] == [3]
    rejoined = [(e["uav"], e["incarnation"]) for e in events if e["type"] == "agent_rejoined"]
    assert rejoined == [(3, 1)]
    back = [e["tick"] for e in events if e["type"] == "agent_rejoined"][0]
    mine = [r["agent_alive"] == "1" for r in rows_of(out) if r["uav"] == "3"]
    assert not all(mine[:back]) and all(mine[back + 1:])
    assert summary_of(out).complete
