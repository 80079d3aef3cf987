"""The forging client on a lab network: three network-namespace hosts (router and world on
one, UAV agents on two), the intruder a process on an agent host, a Zenoh client of the
router on its real interface without the run key. Lockstep: the run writes the clean
flight's trajectory.csv but for the column counting the forgeries, and each UAV other than
the victim counts them."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from tests.agents.conftest import CLI, EXAMPLE1, cli_env, summary_of, without_columns
from tests.hosts.conftest import wait_for
from tests.hosts.test_namespaces import PORT, finish, hosts, log  # noqa: F401 (fixture)
from tests.hosts.netns import NamespaceHosts
from tests.security.conftest import FLIGHT_S, LATE_ROUNDS, TRANSIT_S, forger_rounds_by

ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.zenoh, pytest.mark.multiprocess]


def fly_with_a_forger(tmp_path: Path, hosts: NamespaceHosts, port: int) -> tuple[Any, dict, int]:
    """One flight of Example I over the three hosts with the forging client on host 2:
    (the run's summary folder, the forger's counts, the rounds it had answered a transit
    allowance before the world ended)."""
    logs = tmp_path / "logs"
    logs.mkdir(parents=True)
    router = f"tcp/{hosts.address(0)}:{port}"
    opts = ["--duration", str(FLIGHT_S)]

    # the intruder is this repository's tests.security.intruder: importable from the logs
    # folder only with the repository on its path (a fresh clone has no PYTHONPATH set)
    env = dict(cli_env(), PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p))

    def start(k: int, name: str, cmd: list[str]):
        return hosts.popen(k, cmd, log=logs / f"{name}.log", env=env, cwd=logs)

    router_proc = start(0, "router", [str(CLI), "router", "--listen", router])
    progress = logs / "forger.progress"
    intruder = start(2, "intruder", [sys.executable, "-m", "tests.security.intruder", "forge",
                                     "--connect", router, "--progress", str(progress)])
    wait_for("the intruder", lambda: "subscribed" in log(logs, "intruder"), 60)
    out = tmp_path / "hosts"
    world = start(0, "world", [str(CLI), "world", str(EXAMPLE1), "--connect", router, "--out",
                               str(out), "--no-dashboard", *opts])
    uavs = [start(1, "uav-a", [str(CLI), "uav", str(EXAMPLE1), "--connect", router,
                               "--ids", "1,2", *opts]),
            start(2, "uav-b", [str(CLI), "uav", str(EXAMPLE1), "--connect", router,
                               "--ids", "3", *opts])]
    assert finish(world, 120, logs, "world") == 0, log(logs, "world")
    world_done = time.monotonic()  # the same clock as the forger's, on every namespace host
    for proc, name in zip(uavs, ("uav-a", "uav-b")):
        assert finish(proc, 30, logs, name) == 0, log(logs, name)
    intruder.send_signal(signal.SIGTERM)
    assert finish(intruder, 30, logs, "intruder") == 0, log(logs, "intruder")
    router_proc.send_signal(signal.SIGTERM)
    finish(router_proc, 30, logs, "router")
    counts = json.loads(log(logs, "intruder").strip().splitlines()[-1])
    return out, counts, forger_rounds_by(progress, world_done - TRANSIT_S)


def test_a_forging_client_on_a_three_host_network_changes_nothing(
        tmp_path: Path, hosts: NamespaceHosts, clean_flight: Path) -> None:
    shortfalls = []
    for attempt in range(2):
        out, counts, answered = fly_with_a_forger(tmp_path / f"attempt{attempt}", hosts,
                                                  PORT + attempt)
        s = summary_of(out)
        assert counts["rounds"] >= s.ticks - 3, counts
        assert without_columns(out / "trajectory.csv", "msg_rejected") == without_columns(
            clean_flight / "trajectory.csv", "msg_rejected")
        assert s.uavs["1"].messages.rejected == 0
        for uav, u in s.uavs.items():
            assert u.messages.rejected <= counts["published"], (uav, u.messages, counts)
        short = {uav: u.messages.rejected for uav, u in s.uavs.items()
                 if uav != "1" and u.messages.rejected < 4 * (answered - LATE_ROUNDS)}
        if not short:
            return
        shortfalls.append((short, counts, answered))
    pytest.fail(f"forged copies counted short of 4 x (rounds answered - {LATE_ROUNDS}) in both "
                f"flights: {shortfalls}")
