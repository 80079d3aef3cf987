"""The realtime clock: ticks paced at Ts / speed; a late agent's stored plan is applied."""

from __future__ import annotations

import asyncio
import csv
import time
from pathlib import Path

from agents.runner import run_single_process
from swarm_async.scenario import load_scenario, parse_scenario, with_overrides

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper_example1.toml"


def rows(out: Path) -> list[dict[str, str]]:
    with open(out / "trajectory.csv", newline="") as f:
        return list(csv.DictReader(f))


async def test_realtime_clock_paces_ticks_and_logs_every_tick(tmp_path):
    scenario = with_overrides(
        load_scenario(SCENARIO), transport="memory", clock="realtime", speed=10.0, duration_s=15.0
    )
    started = time.monotonic()
    async with asyncio.timeout(120):
        outcome = await run_single_process(scenario, tmp_path / "rt")
    elapsed = time.monotonic() - started
    summary = outcome.summary
    assert summary.complete and summary.clock == "realtime"
    assert summary.ticks == 30
    # paced: 15 s of simulated time at 10x cannot take less than 1.5 s of wall time
    assert elapsed >= 1.5
    assert len(rows(tmp_path / "rt")) == 3 * 30


async def test_realtime_applies_the_stored_plan_of_an_agent_that_is_too_slow(tmp_path):
    data = with_overrides(
        load_scenario(SCENARIO), transport="memory", clock="realtime", speed=20.0, duration_s=10.0
    ).model_dump(mode="json")
    # a solver far too slow for Ts / speed = 25 ms of wall time per tick
    data["pso"].update(particles=400, iterations=300)
    scenario = parse_scenario(data)
    async with asyncio.timeout(180):
        outcome = await run_single_process(scenario, tmp_path / "late")
    summary = outcome.summary
    assert summary.complete and summary.ticks == 20
    missed = {u: v.missed_ticks for u, v in summary.uavs.items()}
    assert all(m > 0 for m in missed.values()), missed
    logged = rows(tmp_path / "late")
    assert len(logged) == 3 * 20
    not_answered = [r for r in logged if r["agent_alive"] == "0"]
    assert len(not_answered) == sum(missed.values())
    # a missed tick still flies: the world applied a control (the stored plan's, or zero
    # before any plan arrived) and the state moved on
    by_uav = {}
    for r in logged:
        by_uav.setdefault(r["uav"], []).append(float(r["px"]))
    assert all(xs[-1] > xs[0] for xs in by_uav.values())
