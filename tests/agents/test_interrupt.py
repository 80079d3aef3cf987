"""Ctrl-C (SIGINT) on ``swarm-async run`` and ``swarm-async launch``: exit 130, and a results
folder that is whole up to the last simulated tick."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.agents.conftest import (
    CLI,
    EXAMPLE1,
    assert_whole_ticks,
    cli_env,
    events_of,
    rows_of,
    summary_of,
)

IDS = [1, 2, 3]


def data_lines(out: Path) -> int:
    try:
        return max(0, (out / "trajectory.csv").read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


@contextlib.contextmanager
def running_until_rows(args: list[str], out: Path, cwd: Path, min_rows: int,
                       timeout: float) -> Iterator[subprocess.Popen[str]]:
    """``swarm-async ARGS`` started and let run until trajectory.csv has ``min_rows`` rows
    (asserting it still runs); killed on leaving if it is still alive."""
    proc = subprocess.Popen([str(CLI), *args], cwd=cwd, env=cli_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + timeout
        while data_lines(out) < min_rows:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no rows written in time"
            time.sleep(0.02)
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def interrupt_after(args: list[str], out: Path, cwd: Path, min_rows: int, timeout: float):
    """Start ``swarm-async ARGS``, SIGINT it once trajectory.csv has ``min_rows`` rows."""
    with running_until_rows(args, out, cwd, min_rows, timeout) as proc:
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    return proc.returncode, stdout, stderr


def check_partial(out: Path, total_ticks: int) -> dict:
    s = summary_of(out)
    assert s.complete is False
    rows = rows_of(out)
    ticks = assert_whole_ticks(rows, IDS)  # no partial tick
    assert 0 < ticks < total_ticks
    assert s.ticks == ticks == len(rows) // 3
    assert (out / "trajectory.csv").read_bytes().endswith(b"\n")
    events = events_of(out)  # every line is whole JSON
    end = events[-1]
    assert (end["type"], end["complete"], end["reason"]) == ("run_end", False, "interrupted")
    assert end["tick"] == ticks
    assert max(e["tick"] for e in events) <= ticks
    # the tick being served when Ctrl-C came is dropped, not applied with every agent
    # counted as missed: the agents were alive and answered every recorded tick
    assert all(r["agent_alive"] == "1" and r["solved"] == "1" for r in rows)
    assert not [e for e in events if e["type"] in ("agent_missed", "agent_lost")]
    for uid in map(str, IDS):
        assert s.uavs[uid].solves == ticks
        assert s.uavs[uid].missed_ticks == 0
    return s


def test_ctrl_c_run_memory(tmp_path: Path) -> None:
    out = tmp_path / "run"
    rc, stdout, stderr = interrupt_after(
        ["run", str(EXAMPLE1), "--transport", "memory", "--no-dashboard", "--out", str(out)],
        out, tmp_path, min_rows=3 * 20, timeout=60,
    )
    assert rc == 130, stderr
    check_partial(out, 410)
    assert "INTERRUPTED" in stdout
    assert "Traceback" not in stderr


def our_processes(out: Path) -> list[int]:
    """Pids of live processes whose command line names ``out`` (read-only /proc scan)."""
    found = []
    needle = str(out).encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes()
            status = (entry / "status").read_text()
        except OSError:
            continue
        if needle in cmd and "State:\tZ" not in status:
            found.append(int(entry.name))
    return found


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_ctrl_c_launch(tmp_path: Path) -> None:
    out = tmp_path / "launch"
    rc, stdout, stderr = interrupt_after(
        ["launch", str(EXAMPLE1), "--no-dashboard", "--out", str(out)],
        out, tmp_path, min_rows=3 * 20, timeout=90,
    )
    assert rc == 130, stdout + stderr
    s = check_partial(out, 410)
    assert s.deployment == "multi-process"
    assert "INTERRUPTED" in stdout
    assert "Traceback" not in stderr
    assert "Traceback" not in "".join(p.read_text() for p in (out / "logs").iterdir())
    assert our_processes(out) == []  # the world and every UAV process are gone


# -- SIGTERM at any moment (issue 11): every process gone within 5 s, each tick once ---------

import random  # noqa: E402

EXIT_WITHIN_S = 5.0


def terminate_after(args: list[str], out: Path, cwd: Path, min_rows: int, timeout: float):
    """Start ``swarm-async ARGS``, SIGTERM it once trajectory.csv has ``min_rows`` rows;
    returns (exit code, stderr, seconds until it and every process of the run were gone)."""
    with running_until_rows(args, out, cwd, min_rows, timeout) as proc:
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
        while our_processes(out) and time.monotonic() - sent < 30:
            time.sleep(0.05)
        gone_after = time.monotonic() - sent
    return proc.returncode, stderr, gone_after


def check_every_tick_once(out: Path, ids: list[int]) -> int:
    s = summary_of(out)
    assert s.complete is False
    ticks = assert_whole_ticks(rows_of(out), ids)  # ticks 0..k, each exactly once
    assert s.ticks == ticks
    end = events_of(out)[-1]
    assert (end["type"], end["complete"], end["tick"]) == ("run_end", False, ticks)
    return ticks


def test_sigterm_run_memory_at_a_random_tick(tmp_path: Path) -> None:
    at = random.Random().randint(1, 150)
    out = tmp_path / "run"
    rc, stderr, gone = terminate_after(
        ["run", str(EXAMPLE1), "--transport", "memory", "--no-dashboard", "--out", str(out)],
        out, tmp_path, min_rows=3 * at, timeout=120,
    )
    assert rc == 130, (at, stderr)
    assert gone < EXIT_WITHIN_S, (at, gone)
    assert check_every_tick_once(out, IDS) >= at
    assert "Traceback" not in stderr


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_sigterm_launch_at_a_random_tick(tmp_path: Path) -> None:
    at = random.Random().randint(1, 150)
    out = tmp_path / "launch"
    rc, stderr, gone = terminate_after(
        ["launch", str(EXAMPLE1), "--no-dashboard", "--out", str(out)],
        out, tmp_path, min_rows=3 * at, timeout=120,
    )
    assert rc == 130, (at, stderr)
    assert gone < EXIT_WITHIN_S, (at, gone)  # the launcher, the world and every UAV
    assert check_every_tick_once(out, IDS) >= at
    assert "Traceback" not in stderr
    assert "Traceback" not in "".join(p.read_text() for p in (out / "logs").iterdir())


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_sigterm_launch_while_a_uav_is_stopped(tmp_path: Path) -> None:
    """A SIGSTOPped child (a pause) would outlive the run unless it gets SIGCONT."""
    out = tmp_path / "paused"
    rc, stderr, gone = terminate_after(
        ["launch", str(EXAMPLE1), "--no-dashboard", "--out", str(out),
         "--fault", "kind=pause,uav=2,at_s=5,duration_s=150"],
        out, tmp_path, min_rows=3 * 24, timeout=120,
    )
    assert rc == 130, stderr
    assert gone < EXIT_WITHIN_S, gone
    ticks = check_every_tick_once(out, IDS)
    missed = {e["tick"] for e in events_of(out) if e["type"] == "agent_missed" and e["uav"] == 2}
    assert set(range(12, ticks)) <= missed  # it really was stopped
