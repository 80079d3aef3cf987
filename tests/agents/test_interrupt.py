"""Ctrl-C (SIGINT) on ``swarm-async run`` and ``swarm-async launch``: exit 130, and a results
folder that is whole up to the last simulated tick."""

from __future__ import annotations

import os
import signal
import subprocess
import time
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


def interrupt_after(args: list[str], out: Path, cwd: Path, min_rows: int, timeout: float):
    """Start ``swarm-async ARGS``, SIGINT it once trajectory.csv has ``min_rows`` rows."""
    proc = subprocess.Popen([str(CLI), *args], cwd=cwd, env=cli_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + timeout
        while data_lines(out) < min_rows:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no rows written in time"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, stdout, stderr


def check_partial(out: Path, total_ticks: int) -> dict:
    s = summary_of(out)
    assert s["complete"] is False
    rows = rows_of(out)
    ticks = assert_whole_ticks(rows, IDS)  # no partial tick
    assert 0 < ticks < total_ticks
    assert s["ticks"] == ticks == len(rows) // 3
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
        assert s["uavs"][uid]["solves"] == ticks
        assert s["uavs"][uid]["missed_ticks"] == 0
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
    assert s["deployment"] == "multi-process"
    assert "INTERRUPTED" in stdout
    assert "Traceback" not in stderr
    assert "Traceback" not in "".join(p.read_text() for p in (out / "logs").iterdir())
    assert our_processes(out) == []  # the world and every UAV process are gone
