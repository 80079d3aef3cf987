"""In-memory lockstep runs: determinism and injected network impairments (real MemoryBus,
real ImpairedTransport, the runner of ``swarm-async run``)."""

from __future__ import annotations

import asyncio
import csv
from pathlib import Path

from agents.runner import run_single_process
from swarm_async.telemetry import column_names
from tests.agents.conftest import (
    SHORT_S,
    assert_acceptance,
    assert_whole_ticks,
    events_of,
    example1,
    rows_of,
    summary_of,
    without_columns,
)

IMPAIRED_S = 80.0


async def run(scenario, out: Path, timeout: float = 120):
    async with asyncio.timeout(timeout):
        outcome = await run_single_process(scenario, out)
    assert not outcome.interrupted
    return summary_of(out)


# -- determinism -------------------------------------------------------------------------


async def test_same_seed_same_trajectory_bytes(tmp_path: Path, clean_short_run: Path) -> None:
    """Two lockstep runs, same seed: trajectory.csv is byte-identical."""
    again = tmp_path / "again"
    await run(example1(duration_s=SHORT_S), again)
    a = (clean_short_run / "trajectory.csv").read_bytes()
    b = (again / "trajectory.csv").read_bytes()
    assert len(a.splitlines()) == len(b.splitlines()) == 1 + 3 * 80
    assert a == b
    # the summaries differ only in what is per run or measured in wall time
    per_run = {"run_id", "wall_time_s", "join_wait_s", "solve_time_ms"}
    first, second = summary_of(clean_short_run), summary_of(again)
    assert first.run_id != second.run_id
    assert first.model_dump(exclude=per_run) == second.model_dump(exclude=per_run)


async def test_different_seed_different_trajectory(tmp_path: Path, clean_short_run: Path) -> None:
    other = tmp_path / "seed2"
    s = await run(example1(duration_s=SHORT_S, seed=2), other)
    assert s.seed == 2
    assert (clean_short_run / "trajectory.csv").read_bytes() != (
        other / "trajectory.csv"
    ).read_bytes()
    # the initial states are the scenario's: the first tick's states agree, later ones do not
    r1, r2 = rows_of(clean_short_run), rows_of(other)
    assert [r["px"] for r in r1[:3]] == [r["px"] for r in r2[:3]]
    assert [r["px"] for r in r1[-3:]] != [r["px"] for r in r2[-3:]]


# -- impairments -------------------------------------------------------------------------


def last_counters(rows: list[dict[str, str]], uav: int) -> dict[str, int]:
    last = [r for r in rows if int(r["uav"]) == uav][-1]
    return {k: int(last[f"msg_{k}"]) for k in ("sent", "received", "dropped", "late", "rejected")}


def monotone(rows: list[dict[str, str]], uav: int, column: str) -> bool:
    values = [int(r[column]) for r in rows if int(r["uav"]) == uav]
    return all(x <= y for x, y in zip(values, values[1:]))


async def test_twenty_percent_loss_still_settles(tmp_path: Path) -> None:
    sc = example1(duration_s=IMPAIRED_S, loss=0.2)
    out = tmp_path / "loss20"
    s = await run(sc, out)
    assert_acceptance(out, sc)
    ticks = s.ticks
    rows = rows_of(out)
    for uid in sc.uav_ids:
        m = s.uavs[str(uid)].messages
        n = len(sc.uav_ids) - 1  # every UAV hears every other UAV's predictions (0a6b1a7)
        arrived = ticks * n  # every other UAV's prediction reached this UAV's impairment layer
        assert m.dropped > 0
        assert 0.1 < m.dropped / arrived < 0.3, (uid, m)
        # what was not lost was used, except the predictions due after the end
        assert (ticks - 1) * n <= m.received + m.dropped <= ticks * n, (uid, m)
        assert m.rejected == 0 and m.sent == ticks
        assert last_counters(rows, uid) == m.model_dump()
        assert monotone(rows, uid, "msg_dropped")
    # the "messages" events report the same counters as they grow
    msgs = [e for e in events_of(out) if e["type"] == "messages"]
    assert msgs and any(e["dropped"] > 0 for e in msgs)


async def test_two_tick_delay_still_settles(tmp_path: Path) -> None:
    sc = example1(duration_s=IMPAIRED_S, delay_ticks=2)
    out = tmp_path / "delay2"
    s = await run(sc, out)
    assert_acceptance(out, sc)
    ticks = s.ticks
    for uid in sc.uav_ids:
        m = s.uavs[str(uid)].messages
        # a prediction sent at tick k is usable at k + 3: the last three are never used
        # every UAV hears every other UAV's predictions (0a6b1a7)
        assert m.received == (ticks - 3) * (len(sc.uav_ids) - 1), (uid, m)
        assert m.dropped == 0 and m.late == 0 and m.rejected == 0, (uid, m)
    assert all(r["agent_alive"] == "1" for r in rows_of(out))


async def test_total_loss_completes_on_own_plans(tmp_path: Path) -> None:
    """100 % loss: no prediction is ever received; the run completes, every tick logged,
    each UAV flying on its own plan with its (never refreshed) knowledge of the others."""
    sc = example1(duration_s=SHORT_S, loss=1.0)
    out = tmp_path / "loss100"
    s = await run(sc, out)
    ticks = sc.run.ticks
    assert s.complete is True and s.ticks == ticks
    rows = rows_of(out)
    assert assert_whole_ticks(rows, sc.uav_ids) == ticks
    assert list(rows[0]) == column_names()
    for uid in sc.uav_ids:
        u = s.uavs[str(uid)]
        m = u.messages
        assert m.received == 0, (uid, m)
        # the counters are those of the agent's last report, sent before the other UAVs'
        # last predictions reached it (every UAV hears every other one's, 0a6b1a7)
        n = len(sc.uav_ids) - 1
        assert (ticks - 1) * n <= m.dropped <= ticks * n, (uid, m)
        assert m.sent == ticks
        assert u.solves == ticks and u.missed_ticks == 0
        assert all(int(r["msg_received"]) == 0 for r in rows if int(r["uav"]) == uid)
    assert all(r["agent_alive"] == "1" and r["solved"] == "1" for r in rows)
    # each UAV still moved (its own plans were applied) and exactly one tracker throughout
    assert s.ticks_without_single_tracker == 0
    for uid in sc.uav_ids:
        mine = [r for r in rows if int(r["uav"]) == uid]
        assert (mine[0]["px"], mine[0]["py"]) != (mine[-1]["px"], mine[-1]["py"])
    end = events_of(out)[-1]
    assert (end["type"], end["complete"]) == ("run_end", True)
