"""Scheduled process faults over several hosts (network namespaces on one bridge, made and
removed by the test): the faults of tests/agents/test_fault_runs.py's ``launch`` test --
UAV 3 killed at 20 s and restarted at 35 s, UAV 2 paused over [50 s, 55 s) -- given as
``--fault`` options to the world and to every ``uav`` process. Each ``uav`` process runs
its faulted UAVs as child processes and signals them (SIGKILL, SIGSTOP / SIGCONT, a new
process) when the world asks; the world holds each fault's tick until the UAV's host
confirmed (agents/uav_processes.py). The outcome is the one under ``launch``, tick for tick:
UAV 3 lost at its tick, dead over the interval, rejoined as incarnation 1 at the restart's
tick and solving again; UAV 2 missing exactly the paused ticks; nothing unconfirmed."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from swarm_async.scenario import load_scenario, with_overrides
from tests.agents.conftest import CLI, cli_env, summary_of
from tests.agents.test_fault_runs import (
    CASES,
    EXAMPLE3,
    LAUNCH_CASES,
    as_option,
    assert_case_effect,
    assert_survived,
)
from tests.hosts.conftest import wait_for
from tests.hosts.netns import NamespaceHosts, namespaces_unavailable

pytestmark = [pytest.mark.zenoh, pytest.mark.multiprocess]

PORT = 7448
#: long enough for the re-settling after the last fault (the pause ends at 55 s; in memory
#: the formation is settled again from 82 s, held 10 s, since the plans' speed saturation)
DURATION_S = 100.0


@pytest.fixture
def hosts():
    reason = namespaces_unavailable()
    if reason:
        pytest.skip(reason)
    with NamespaceHosts(3, tag=f"f{os.getpid() % 10000}") as h:
        yield h
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not [n for n in h.hosts + [h.switch] if n in listed], "namespaces left behind"


def log(logs: Path, name: str) -> str:
    return (logs / f"{name}.log").read_text(encoding="utf-8", errors="replace")


def pids_on(hosts: NamespaceHosts, k: int) -> list[str]:
    """The processes still inside host ``k``'s namespace."""
    return subprocess.run(["ip", "netns", "pids", hosts.hosts[k]], capture_output=True,
                          text=True).stdout.split()


def test_scheduled_kill_pause_and_restart_on_namespace_hosts_land_as_under_launch(
        tmp_path: Path, hosts: NamespaceHosts) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()

    def start(k: int, name: str, args: list[str]) -> subprocess.Popen:
        return hosts.popen(k, [str(CLI), *args], log=logs / f"{name}.log", env=cli_env(),
                           cwd=logs)

    faults = [f for case in LAUNCH_CASES for f in CASES[case]]
    opts = ["--duration", f"{DURATION_S:g}"]
    for f in faults:
        opts += ["--fault", as_option(f)]
    router = f"tcp/{hosts.address(0)}:{PORT}"
    start(0, "router", ["router", "--listen", router])
    out = tmp_path / "run"
    world = start(0, "world", ["world", str(EXAMPLE3), "--connect", router, "--out", str(out),
                               "--no-dashboard", *opts])
    run_id = wait_for("the run id", lambda: re.search(r"run id: (\S+)", log(logs, "world")), 60)[1]
    common = ["--connect", router, "--run-id", run_id, *opts]
    # host 1: UAV 1 in the uav process, UAV 2 (paused) in its child; host 2: UAV 3 (killed,
    # restarted) in a child of its own, nothing in the uav process itself
    uav_a = start(1, "uav-a", ["uav", str(EXAMPLE3), "--ids", "1,2", *common])
    uav_b = start(2, "uav-b", ["uav", str(EXAMPLE3), "--ids", "3", *common])
    try:
        assert world.wait(timeout=300) == 0, log(logs, "world")[-3000:]
        assert uav_a.wait(timeout=30) == 0, log(logs, "uav-a")[-3000:]
        assert uav_b.wait(timeout=30) == 0, log(logs, "uav-b")[-3000:]
    except subprocess.TimeoutExpired:
        pytest.fail(f"the run did not finish:\n{log(logs, 'world')[-3000:]}\n"
                    f"{log(logs, 'uav-b')[-2000:]}")
    # the uav processes left no child behind on their hosts
    assert wait_for("the hosts' processes gone", lambda: not pids_on(hosts, 1)
                    and not pids_on(hosts, 2), 10)
    sc = with_overrides(load_scenario(EXAMPLE3), faults=faults, duration_s=DURATION_S)
    assert summary_of(out).deployment == "multi-host"
    assert_survived(out, sc, faults)  # complete, every fault at its tick, none unconfirmed
    for case in LAUNCH_CASES:
        assert_case_effect(out, sc, case)  # lost at 40, dead 40..69, rejoined at 70; paused 100..109
    for name in ("world", "uav-a", "uav-b"):
        assert "Traceback" not in log(logs, name), name
