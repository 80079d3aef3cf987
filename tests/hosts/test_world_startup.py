"""Errors instead of hangs: a ``world`` whose startup timeout passes with a UAV missing exits
1 within the timeout plus a few seconds, naming the UAV and the joins it refused (unless
``--allow-missing``); in lockstep a tick never waits for an agent the world knows is not
alive."""

from __future__ import annotations

import asyncio
import re
import time
from pathlib import Path

import pytest

from agents.hosts import serve_world
from tests.agents.conftest import EXAMPLE1, events_of, example1, summary_of
from tests.hosts.conftest import Procs, wait_for
from tests.hosts.test_loopback import start_router, uav_args, world_args
from transport.memory import MemoryBus, MemoryTransport

#: long enough for the UAV processes that do come to start (imports, the compiled kernels
#: loaded, a Zenoh session) and join on a loaded two-core machine: at 4 s, UAVs 1 and 2
#: once missed it under the suite's two workers and were named missing with UAV 3
STARTUP_S = 10.0
#: beyond the startup timeout: process start (imports), Zenoh session, writing the results
#: folder, on a loaded two-core machine
SLACK_S = 15.0


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_a_world_missing_a_uav_exits_1_naming_it_and_the_refused_join(
        tmp_path: Path, procs: Procs) -> None:
    endpoint = start_router(procs)
    out = tmp_path / "run"
    started = time.monotonic()
    procs.start("world", world_args(endpoint, out, "--startup-timeout", str(STARTUP_S)))
    run_id = wait_for("the run id", lambda: re.search(r"run id: (\S+)", procs.log("world")), 30)[1]
    # UAVs 1 and 2 come; UAV 3 is started with another seed, refused, and never comes
    procs.start("uav-3", uav_args(endpoint, "3", "--seed", "99", "--run-id", run_id,
                                  "--startup-timeout", str(STARTUP_S)))
    procs.start("uav-1-2", uav_args(endpoint, "1,2", "--run-id", run_id))
    code = procs.wait("world", STARTUP_S + SLACK_S)
    assert time.monotonic() - started < STARTUP_S + SLACK_S
    log = procs.log("world")
    assert code == 1, log
    assert f"error: UAV 3 did not join within {STARTUP_S:g} s (--startup-timeout)" in log, log
    assert "joins refused: UAV 3: scenario hash" in log, log
    assert "Traceback" not in log
    assert procs.wait("uav-3", 30) == 2  # refused: exit 2, as before
    s = summary_of(out)
    assert not s.complete and s.ticks == 0 and s.join_refused == 1
    assert [e["uavs"] for e in events_of(out) if e["type"] == "agents_missing"] == [[3]]


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_allow_missing_flies_without_the_uav(tmp_path: Path, procs: Procs) -> None:
    endpoint = start_router(procs)
    out = tmp_path / "run"
    procs.start("world", world_args(endpoint, out, "--startup-timeout", "3", "--allow-missing",
                                    "--duration", "3"))
    wait_for("the run id", lambda: "run id:" in procs.log("world"), 30)
    procs.start("uav-1-2", uav_args(endpoint, "1,2", "--duration", "3"))
    assert procs.wait("world", 60) == 0, procs.log("world")
    s = summary_of(out)
    assert s.complete and s.uavs["3"].missed_ticks == s.ticks == 6


async def test_a_lockstep_tick_does_not_wait_for_agents_that_are_not_alive(tmp_path: Path) -> None:
    """No agent ever comes (allowed): each of the 40 ticks would wait ``clock.deadline_s``
    (5 s) for them; it is served at once instead."""
    sc = example1(duration_s=20.0, clock="lockstep")
    assert sc.clock.deadline_s == 5.0
    started = time.monotonic()
    async with asyncio.timeout(60):
        summary = await serve_world(sc, MemoryTransport(MemoryBus()), tmp_path / "run",
                                    scenario_file=EXAMPLE1, startup_timeout_s=0.5,
                                    transport_name="memory", allow_missing=True)
    assert summary.complete and summary.ticks == 40
    assert all(u.missed_ticks == 40 for u in summary.uavs.values())
    assert time.monotonic() - started < 30.0  # the old wait: 40 x 5 s
