"""Hard safety on a generated scenario (issue 18): a four-UAV arrowhead drawn by the
generator (seed 3: apex UAV 1, wings 2 and 3 joined only to the apex, tail UAV 4 joined only
to the apex, so 2-3, 2-4 and 3-4 are no neighbours), one arc, one obstacle, a 2-tick delay:
every UAV hears every other UAV's predictions, keeps apart and out, one tracker every tick."""

from __future__ import annotations

import asyncio
from pathlib import Path

from agents.runner import run_single_process
from swarm_async.scenario import with_overrides
from swarm_async.scenario_gen import generate

DELAY_TICKS = 2


async def test_a_generated_arrowhead_hears_every_uav_and_keeps_apart(tmp_path: Path) -> None:
    drawn = generate(3, n_min=4, n_max=4, formation="arrowhead", arcs=1, obstacles=1)
    edges = {frozenset((e.a, e.b)) for e in drawn.formation.edges}
    assert frozenset((2, 3)) not in edges  # the wings are no neighbours of each other
    scenario = with_overrides(drawn, transport="memory", clock="lockstep",
                              delay_ticks=DELAY_TICKS, duration_s=130.0)
    async with asyncio.timeout(240):
        summary = (await run_single_process(scenario, tmp_path / "run")).summary
    assert summary.complete
    assert summary.min_separation_m is not None
    assert summary.min_separation_m >= scenario.mpc.separation_m
    assert summary.min_obstacle_clearance_m is None or summary.min_obstacle_clearance_m >= 0.0
    assert summary.ticks_without_single_tracker == 0
    others = len(scenario.uavs) - 1
    for uid, uav in summary.uavs.items():
        # a prediction from each of the 3 others every tick (neighbours or not), less the
        # first ticks the delay holds back
        assert uav.traffic.predictions_received >= others * (summary.ticks - DELAY_TICKS - 2), uid
