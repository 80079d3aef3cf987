"""``swarm-async run`` (memory, zenoh) and ``swarm-async launch`` on paper Example I, end to end.

Each is a real ``swarm-async`` process with stdout on a pipe, so the plain progress-line
path of the dashboard (no terminal) is the one exercised.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from agents.launcher import default_groups, group_name
from agents.solver_pool import solver_threads
from swarm_async.deployment import parse_ids
from tests.agents.conftest import (
    EXAMPLE1,
    assert_acceptance,
    assert_own_traffic_only,
    example1,
    run_cli,
    summary_of,
)

PROGRESS = re.compile(r"^t=\d+\.\ds tick (\d+)/(\d+) solves=\d+ tracker=2 alive=3/3 worst edges \(2\): 2-[13] ", re.M)


def check_progress(stdout: str, ticks: int) -> None:
    lines = PROGRESS.findall(stdout)
    assert lines, stdout
    assert {int(total) for _, total in lines} == {ticks}
    assert int(lines[-1][0]) == ticks  # the last line is printed when the view stops
    assert "\x1b[" not in stdout  # no terminal control codes when stdout is not a terminal


def test_run_memory_full_scenario(tmp_path: Path) -> None:
    out = tmp_path / "mem"
    r = run_cli(["run", str(EXAMPLE1), "--transport", "memory", "--no-dashboard", "--out", str(out)],
                timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    sc = example1()
    s = assert_acceptance(out, sc)
    assert (s.transport, s.deployment, s.clock) == ("memory", "single-process", "lockstep")
    assert_own_traffic_only(s, sc, out)
    assert summary_of(out).ticks == 410
    check_progress(r.stdout, 410)
    assert "complete: 410 ticks" in r.stdout
    assert (out / "scenario.toml").read_bytes() == EXAMPLE1.read_bytes()


@pytest.mark.zenoh
def test_run_zenoh_single_process(tmp_path: Path) -> None:
    out = tmp_path / "zen"
    r = run_cli(["run", str(EXAMPLE1), "--transport", "zenoh", "--no-dashboard", "--duration", "80",
                 "--out", str(out)], timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    sc = example1(transport="zenoh", duration_s=80.0)
    s = assert_acceptance(out, sc)
    assert (s.transport, s.deployment) == ("zenoh", "single-process")
    assert_own_traffic_only(s, sc, out)
    check_progress(r.stdout, 160)


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_launch_full_scenario(tmp_path: Path) -> None:
    out = tmp_path / "launch"
    r = run_cli(["launch", str(EXAMPLE1), "--no-dashboard", "--out", str(out)], timeout=180,
                cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    sc = example1(transport="zenoh")
    s = assert_acceptance(out, sc)
    assert (s.transport, s.deployment) == ("zenoh", "multi-process")
    assert_own_traffic_only(s, sc, out)
    check_progress(r.stdout, 410)
    assert "warning" not in r.stderr
    assert not (out / ".launch-scenario.json").exists()
    # the default split (docs/commands.md): one UAV process per CPU, each log named for
    # its UAVs (``uav-3``, ``uav-1,2``, ``uav-1-25``); every UAV in exactly one of them
    logs = sorted(p.name for p in (out / "logs").iterdir())
    assert "world.log" in logs
    uav_logs = [name for name in logs if name != "world.log"]
    assert all(re.fullmatch(r"uav-[0-9,-]+\.log", name) for name in uav_logs), logs
    covered = [i for name in uav_logs for i in parse_ids(name[len("uav-"):-len(".log")])]
    assert sorted(covered) == sorted(sc.uav_ids), logs
    expected = [group_name(g) + ".log" for g in default_groups(sc.uav_ids, solver_threads())]
    assert sorted(uav_logs) == sorted(expected), (logs, solver_threads())
