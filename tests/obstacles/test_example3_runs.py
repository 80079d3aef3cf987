"""Example III end to end: obstacle avoidance with the tracker lease, clean and lossy."""

from __future__ import annotations

import asyncio
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from agents.runner import run_single_process
from swarm_async.metrics import settle_time
from swarm_async.scenario import load_scenario, with_overrides
from tests.slow import slow_seeds

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper_example3_obstacles.toml"
SLOW_SEEDS = slow_seeds()  # short by default; the full form: SWARM_SLOW_SEEDS=10 or more


def trackers_per_tick(run_dir: Path) -> dict[int, list[int]]:
    per_tick: dict[int, list[int]] = defaultdict(list)
    with open(run_dir / "trajectory.csv", newline="") as f:
        for row in csv.DictReader(f):
            per_tick[int(row["tick"])]
            if row["tracker"] == "1":
                per_tick[int(row["tick"])].append(int(row["uav"]))
    return per_tick


def check_safe(summary: dict, scenario) -> None:
    assert summary.complete
    assert summary.min_obstacle_clearance_m > 0.0  # never within R of a centre
    assert summary.min_separation_m > scenario.mpc.separation_m


async def run(tmp_path: Path, name: str, **overrides) -> tuple[dict, Path]:
    scenario = with_overrides(load_scenario(SCENARIO), **overrides)
    out = tmp_path / name
    async with asyncio.timeout(240):
        outcome = await run_single_process(scenario, out, SCENARIO)
    return outcome.summary, out


@pytest.mark.parametrize("trigger", [["E1"], None], ids=["E1", "event"])
async def test_example3_avoids_obstacles_and_switches_tracker_as_the_paper(tmp_path, trigger):
    summary, out = await run(tmp_path, "clean", transport="memory", trigger=trigger)
    scenario = load_scenario(SCENARIO)
    check_safe(summary, scenario)
    switches = [(s.from_uav, s.to_uav) for s in summary.tracker_switches]
    assert switches == [(2, 1), (1, 2), (2, 3), (3, 2)]
    assert summary.ticks_without_single_tracker == 0
    assert all(len(t) == 1 for t in trackers_per_tick(out).values())
    # the formation re-settles after each return to the default tracker
    returns = [s.t_s for s in summary.tracker_switches if s.to_uav == 2]
    ticks = summary.ticks
    positions = {u: [] for u in (1, 2, 3)}
    with open(out / "trajectory.csv", newline="") as f:
        for row in csv.DictReader(f):
            positions[int(row["uav"])].append((float(row["px"]), float(row["py"])))
    p = {u: np.array(v) for u, v in positions.items()}
    worst = np.maximum(
        np.abs(np.hypot(*(p[1] - p[2]).T) - 150.0), np.abs(np.hypot(*(p[3] - p[2]).T) - 150.0)
    )
    ts = scenario.run.ts_s
    times = ts * np.arange(len(worst))
    switch_times = [s.t_s for s in summary.tracker_switches] + [times[-1] + ts]
    for t_return in returns:
        next_switch = min(t for t in switch_times if t > t_return)
        after = times >= t_return
        settle = settle_time(times[after], worst[after], 20.0, 10.0)
        assert settle is not None and settle + 10.0 <= next_switch, (
            f"formation not re-settled between the return at {t_return} s and {next_switch} s"
        )
    assert ticks == scenario.run.ticks
    if trigger is None:
        e1_solves = 3 * scenario.run.ticks
        assert summary.solves_total < 0.8 * e1_solves


@pytest.mark.zenoh
@pytest.mark.parametrize("trigger", [["E1"], None], ids=["E1", "event"])
async def test_example3_over_zenoh_avoids_obstacles_and_switches_tracker(tmp_path, trigger):
    summary, out = await run(tmp_path, "zenoh", transport="zenoh", trigger=trigger)
    check_safe(summary, load_scenario(SCENARIO))
    assert [(s.from_uav, s.to_uav) for s in summary.tracker_switches] == [(2, 1), (1, 2), (2, 3), (3, 2)]
    assert all(len(t) == 1 for t in trackers_per_tick(out).values())


@pytest.mark.slow
@pytest.mark.parametrize("impairment", [{"loss": 0.3}, {"delay_ticks": 3}], ids=["loss30", "delay3"])
async def test_example3_keeps_exactly_one_tracker_under_loss_and_delay(tmp_path, impairment):
    """Every tick of the log has exactly one tracker, no incursion and no collision."""
    scenario = load_scenario(SCENARIO)
    for seed in range(1, SLOW_SEEDS + 1):
        summary, out = await run(tmp_path, f"seed{seed}", transport="memory", seed=seed, **impairment)
        check_safe(summary, scenario)
        per_tick = trackers_per_tick(out)
        assert len(per_tick) == scenario.run.ticks
        bad = {k: v for k, v in per_tick.items() if len(v) != 1}
        assert not bad, f"seed {seed}: ticks without exactly one tracker: {sorted(bad)[:10]}"
        if "loss" in impairment:
            dropped = sum(u.messages.dropped for u in summary.uavs.values())
            assert dropped > 0
