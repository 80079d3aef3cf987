"""Hard safety end to end: the obstacle on the path and Example III keep out of every
obstacle and apart, and re-form after each obstacle; the random-obstacle stress sweep of
the issue survives in hard mode (short form in CI: SWARM_SLOW_SEEDS seeds)."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

import pytest

from agents.runner import run_single_process
from agents.sweep import sweep
from swarm_async.scenario import load_scenario, with_overrides
from tests.slow import slow_seeds

ROOT = Path(__file__).resolve().parents[2]
ON_PATH = ROOT / "scenarios" / "obstacle_on_path.toml"
EX3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"
SLOW_SEEDS = slow_seeds()  # short by default; the full form: SWARM_SLOW_SEEDS=8 or more
RESETTLE_SHAPE_M = 30.0


@pytest.mark.parametrize("scenario_file", [ON_PATH, EX3], ids=["on_path", "example3"])
async def test_hard_mode_keeps_out_keeps_apart_and_reforms(tmp_path, scenario_file):
    scenario = with_overrides(load_scenario(scenario_file), transport="memory")
    assert scenario.safety.mode == "hard"  # the shipped default
    async with asyncio.timeout(240):
        summary = (await run_single_process(scenario, tmp_path / "run", scenario_file)).summary
    assert summary.complete
    assert summary.min_obstacle_clearance_m >= 0.0
    assert summary.min_separation_m >= scenario.mpc.separation_m
    resettle = summary.obstacle_resettle_s
    assert set(resettle) == {str(o.id) for o in scenario.obstacles.items}
    assert all(v is not None for v in resettle.values()), resettle  # re-formed after each
    assert summary.formation.max_shape_error_final_m < RESETTLE_SHAPE_M
    assert summary.ticks_without_single_tracker == 0


@pytest.mark.slow
def test_random_obstacle_stress_sweep_survives_in_hard_mode(tmp_path):
    """The issue's acceptance sweep (--random-obstacles 3, loss 0/0.3/0.5 x delay 0/2/4,
    bursty, mean burst 5), SWARM_SLOW_SEEDS seeds per cell (8 in the issue's form)."""
    scenario = load_scenario(EX3)
    result = sweep(scenario, [0.0, 0.3, 0.5], [0, 2, 4], list(range(1, SLOW_SEEDS + 1)),
                   tmp_path, EX3, burst_length=5.0, random_obstacles=3, jobs=os.cpu_count() or 1)
    failed = [(c["loss"], c["delay_ticks"], c["problems"]) for c in result["cells"] if c["problems"]]
    assert failed == []
    assert all(c["min_obstacle_clearance_m"] >= 0.0 for c in result["cells"])
    assert all(c["min_separation_m"] >= scenario.mpc.separation_m for c in result["cells"])
