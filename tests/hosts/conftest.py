"""Helpers of the multi-host tests: real ``swarm-async router | world | uav`` processes.

Every process a test starts goes through :class:`Procs`, whose fixture kills whatever is
still running at the end (pass or fail), so no test leaves a child behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest

from tests.agents.conftest import CLI, cli_env

ROUTER_UP_S = 20.0


class Procs:
    """Processes started by one test, each with its output in ``<dir>/<name>.log``."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen[str]] = {}

    def start(self, name: str, args: Sequence[str], *, prefix: Sequence[str] = (),
              cwd: Path | None = None) -> subprocess.Popen[str]:
        """``[*prefix, swarm-async, *args]`` with stdout+stderr to ``<name>.log``."""
        log = open(self.log_dir / f"{name}.log", "w", encoding="utf-8")
        proc = subprocess.Popen([*prefix, str(CLI), *args], cwd=cwd or self.log_dir,
                                env=cli_env(), stdout=log, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        log.close()
        self.procs[name] = proc
        return proc

    def start_command(self, name: str, cmd: Sequence[str]) -> subprocess.Popen[str]:
        """Any command (not ``swarm-async``), output to ``<name>.log``."""
        log = open(self.log_dir / f"{name}.log", "w", encoding="utf-8")
        proc = subprocess.Popen(list(cmd), cwd=self.log_dir, env=cli_env(), stdout=log,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True)
        log.close()
        self.procs[name] = proc
        return proc

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(encoding="utf-8", errors="replace")

    def wait(self, name: str, timeout: float) -> int:
        try:
            return self.procs[name].wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{name} still running after {timeout} s; log:\n{self.log(name)[-3000:]}")

    def stop(self, name: str, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(sig)
        try:
            return proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()

    def kill_all(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait()


@pytest.fixture
def procs(tmp_path: Path):
    logs = tmp_path / "logs"
    logs.mkdir()
    p = Procs(logs)
    try:
        yield p
    finally:
        p.kill_all()


def wait_for(what: str, check: Callable[[], Any], timeout: float, poll: float = 0.05) -> Any:
    """Poll ``check()`` until it returns something truthy; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(poll)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def live_events(out: Path) -> list[dict[str, Any]]:
    """events.jsonl of a run still going (complete lines only)."""
    try:
        text = (out / "events.jsonl").read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    return [json.loads(line) for line in text.splitlines() if line.endswith("}")]
