"""Process faults over several hosts (network namespaces on one bridge): a ``uav`` process
on its host is paused (SIGSTOP / SIGCONT), then killed (SIGKILL) and started again, and the
run has the outcome it has under ``launch`` (tests/agents/test_fault_runs.py): the paused
agent misses ticks and answers again without being taken for lost, the killed one is lost
once and rejoins as incarnation 1, whose agent solves again, and the run completes."""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.agents.conftest import CLI, ROOT, cli_env, events_of, rows_of, summary_of
from tests.hosts.conftest import live_events, wait_for
from tests.hosts.netns import NamespaceHosts, namespaces_unavailable

pytestmark = [pytest.mark.zenoh, pytest.mark.multiprocess]

EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"
PORT = 7448
PAUSE_S = 7.0


@pytest.fixture
def hosts():
    reason = namespaces_unavailable()
    if reason:
        pytest.skip(reason)
    with NamespaceHosts(3, tag=f"f{__import__('os').getpid() % 10000}") as h:
        yield h


def log(logs: Path, name: str) -> str:
    return (logs / f"{name}.log").read_text(encoding="utf-8", errors="replace")


def test_a_paused_then_killed_uav_process_on_its_host_rejoins_as_under_launch(
        tmp_path: Path, hosts: NamespaceHosts) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()

    def start(k: int, name: str, args: list[str]) -> subprocess.Popen:
        return hosts.popen(k, [str(CLI), *args], log=logs / f"{name}.log", env=cli_env(),
                           cwd=logs)

    router = f"tcp/{hosts.address(0)}:{PORT}"
    opts = ["--duration", "120"]  # time left for the restarted process to join (it races the world)
    start(0, "router", ["router", "--listen", router])
    out = tmp_path / "run"
    world = start(0, "world", ["world", str(EXAMPLE1), "--connect", router, "--out", str(out),
                               "--no-dashboard", *opts])
    run_id = wait_for("the run id", lambda: re.search(r"run id: (\S+)", log(logs, "world")), 30)[1]
    common = ["--connect", router, "--run-id", run_id, *opts]
    start(1, "uav-a", ["uav", str(EXAMPLE1), "--ids", "1,2", *common])
    victim = start(2, "uav-b", ["uav", str(EXAMPLE1), "--ids", "3", *common])
    wait_for("tick 10", lambda: any(e["tick"] >= 10 for e in live_events(out)), 90)

    def missed_by_3() -> list[int]:
        return [e["tick"] for e in live_events(out)
                if e["type"] == "agent_missed" and e["uav"] == 3]

    # paused for longer than the lockstep deadline (5 s: the world moves on without its
    # answer) and shorter than the Zenoh session lease (10 s: it is not taken for gone)
    victim.send_signal(signal.SIGSTOP)
    try:
        time.sleep(PAUSE_S)
    finally:
        victim.send_signal(signal.SIGCONT)
    paused_at = wait_for("a tick missed by the paused UAV 3", missed_by_3, 30)[0]
    wait_for("UAV 3 answering again", lambda: any(
        e["tick"] >= paused_at + 10 for e in live_events(out)), 60)
    victim.kill()
    victim.wait(timeout=10)
    wait_for("agent_lost", lambda: [e for e in live_events(out) if e["type"] == "agent_lost"], 30)
    again = start(2, "uav-b2", ["uav", str(EXAMPLE1), "--ids", "3", *common])
    try:
        assert world.wait(timeout=240) == 0, log(logs, "world")
        assert again.wait(timeout=30) == 0, log(logs, "uav-b2")
    except subprocess.TimeoutExpired:
        pytest.fail(f"the run did not finish:\n{log(logs, 'world')[-3000:]}")
    events = events_of(out)
    # paused: missed ticks, not lost; killed: lost once, rejoined once as incarnation 1
    assert [e["uav"] for e in events if e["type"] == "agent_lost"] == [3]
    lost_at = [e["tick"] for e in events if e["type"] == "agent_lost"][0]
    assert paused_at < lost_at
    assert [(e["uav"], e["incarnation"]) for e in events if e["type"] == "agent_rejoined"] == [(3, 1)]
    back = [e["tick"] for e in events if e["type"] == "agent_rejoined"][0]
    mine = [r for r in rows_of(out) if r["uav"] == "3"]
    assert any(r["agent_alive"] == "0" for r in mine[lost_at:back + 1])
    assert all(r["agent_alive"] == "1" for r in mine[back + 1:])
    assert any(r["solved"] == "1" for r in mine[back + 1:])  # the new incarnation solves
    s = summary_of(out)
    assert s.complete and s.deployment == "multi-host"
    assert s.min_separation_m is not None and s.min_separation_m >= 60.0
