"""Shared helpers of the agents-layer integration tests (real buses, sessions, processes).

Nothing is mocked: the memory tests use a real :class:`MemoryBus`, the Zenoh tests real peer
sessions on 127.0.0.1 (free ports), the launch tests real OS processes.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from swarm_async.scenario import Scenario, load_scenario, with_overrides
from swarm_async.summary import RunSummary
from transport.auth import RUN_KEY_ENV, RunKey

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"
CLI = Path(sys.executable).with_name("swarm-async")

#: acceptance bounds of the issue "Asynchronous agents over Zenoh"
SETTLE_BY_S = 30.0
DISTANCE_ERROR_M = 20.0
SHAPE_ERROR_M = 30.0


def example1(**overrides: Any) -> Scenario:
    """Paper Example I with :func:`with_overrides` applied (memory transport unless given)."""
    overrides.setdefault("transport", "memory")
    return with_overrides(load_scenario(EXAMPLE1), **overrides)


# -- results folder ----------------------------------------------------------------------


def summary_of(out: Path) -> RunSummary:
    return RunSummary.read(out / "summary.json")


def rows_of(out: Path) -> list[dict[str, str]]:
    with open(out / "trajectory.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def events_of(out: Path) -> list[dict[str, Any]]:
    lines = (out / "events.jsonl").read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines]


def assert_whole_ticks(rows: list[dict[str, str]], ids: list[int]) -> int:
    """Rows are ordered by tick then UAV, every tick has one row per UAV; returns #ticks."""
    assert len(rows) % len(ids) == 0, f"{len(rows)} rows is not a whole number of ticks"
    ticks = len(rows) // len(ids)
    for k in range(ticks):
        chunk = rows[k * len(ids):(k + 1) * len(ids)]
        assert [int(r["tick"]) for r in chunk] == [k] * len(ids), f"tick {k} is not whole"
        assert [int(r["uav"]) for r in chunk] == ids, f"tick {k}: rows not ordered by UAV"
    return ticks


def assert_acceptance(out: Path, scenario: Scenario, *, every_tick_solved: bool = True) -> dict:
    """The issue's acceptance bounds on a finished results folder; returns the summary."""
    s = summary_of(out)
    ticks = scenario.run.ticks
    ids = scenario.uav_ids
    assert s.complete is True
    assert s.ticks == ticks
    assert assert_whole_ticks(rows_of(out), ids) == ticks
    f = s.formation
    assert f.settle_time_s is not None and f.settle_time_s <= SETTLE_BY_S, f
    assert f.max_distance_error_after_settle_m < DISTANCE_ERROR_M, f
    assert f.max_shape_error_after_settle_m < SHAPE_ERROR_M, f
    assert s.ticks_without_single_tracker == 0
    if every_tick_solved:  # E1: a solve at every instant, by every UAV
        assert s.trigger == ["E1"]
        for uid in map(str, ids):
            u = s.uavs[uid]
            assert u.solves == ticks, (uid, u)
            assert u.fired == {"E1": ticks}, (uid, u)
            assert u.missed_ticks == 0, (uid, u)
        assert s.solves_total == ticks * len(ids)
    events = events_of(out)
    assert events[0]["type"] == "run_start"
    end = events[-1]
    assert (end["type"], end["complete"], end["reason"]) == ("run_end", True, "finished")
    return s


def assert_own_traffic_only(s: dict[str, Any], scenario: Scenario, out: Path) -> None:
    """Counters match this run's own traffic: nothing foreign, nothing rejected."""
    ticks = s.ticks
    assert s.world_rejected == 0
    for uid in scenario.uav_ids:
        m = s.uavs[str(uid)].messages
        assert m.sent == ticks, (uid, m)
        assert m.rejected == 0, (uid, m)
        assert m.dropped == 0, (uid, m)
        # each other UAV's prediction of ticks 0..T-2 is used (T-1's is due after the end;
        # every UAV hears every other UAV, not only its neighbours: 0a6b1a7)
        assert m.received == (ticks - 1) * (len(scenario.uav_ids) - 1), (uid, m)
    assert not [e for e in events_of(out) if e["type"] == "rejected"]


# -- command line ------------------------------------------------------------------------


#: the run key every ``world`` and ``uav`` process of a test shares (transport/auth.py)
TEST_RUN_KEY = RunKey.generate().hex()


def cli_env() -> dict[str, str]:
    """The environment of a test's ``swarm-async`` processes: unbuffered, with the run key
    (``world`` and ``uav`` processes of one run must share one)."""
    return dict(os.environ, PYTHONUNBUFFERED="1", **{RUN_KEY_ENV: TEST_RUN_KEY})


def run_cli(args: list[str], *, timeout: float, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``swarm-async ARGS`` as a real process (stdout a pipe: no terminal, no live view)."""
    return subprocess.run(
        [str(CLI), *args], cwd=cwd, env=cli_env(), capture_output=True, text=True,
        timeout=timeout,
    )


def run_in_memory(scenario: Scenario, out: Path, **kwargs: Any):
    """``run_single_process`` in a fresh event loop (for session fixtures), bounded."""
    import asyncio

    from agents.runner import run_single_process

    async def main():
        async with asyncio.timeout(120):
            return await run_single_process(scenario, out, **kwargs)

    return asyncio.run(main())


#: the short in-memory run shared by the determinism, injection and concurrency tests
SHORT_S = 40.0


@pytest.fixture(scope="session")
def clean_short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example I, seed 1, memory, lockstep, 40 s: a clean reference results folder."""
    out = tmp_path_factory.mktemp("clean") / "run"
    outcome = run_in_memory(example1(duration_s=SHORT_S), out, scenario_file=EXAMPLE1)
    assert not outcome.interrupted
    return out


def without_columns(path: Path, *names: str) -> bytes:
    """trajectory.csv bytes with the named columns removed from every line."""
    lines = path.read_bytes().split(b"\n")
    header = lines[0].split(b",")
    drop = {header.index(n.encode()) for n in names}
    return b"\n".join(
        b",".join(c for n, c in enumerate(line.split(b",")) if n not in drop) if line else line
        for line in lines
    )
