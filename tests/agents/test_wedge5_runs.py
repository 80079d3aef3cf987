"""Beyond the paper's three UAVs: a five-UAV wedge whose outer wings talk to the apex only
through the inner ones (a chain of edges), event-triggered, in one process and as seven OS
processes over Zenoh."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from agents.launcher import launch
from agents.runner import run_single_process
from swarm_async.scenario import Scenario, load_scenario, with_overrides
from tests.agents.conftest import assert_acceptance, assert_own_traffic_only

WEDGE5 = Path(__file__).resolve().parents[2] / "scenarios" / "wedge5.toml"

#: the same bounds as the paper's cases A/B (issue "reproduce the paper")
EVENT_SOLVE_FRACTION = 0.6
STEADY_DISTANCE_ERROR_M = 15.0


def check_wedge(summary: dict, scenario: Scenario) -> None:
    ticks = scenario.run.ticks
    f = summary.formation
    assert f.max_distance_error_steady_m < STEADY_DISTANCE_ERROR_M, f
    assert summary.min_separation_m >= scenario.mpc.separation_m
    assert summary.tracker_switches == []
    for uid in map(str, scenario.uav_ids):
        solves = summary.uavs[uid].solves
        assert 0 < solves <= EVENT_SOLVE_FRACTION * ticks, (uid, solves)
        assert set(summary.uavs[uid].fired) <= {"init", "E2", "E4", "E5"}


def test_the_chain_of_edges_is_what_each_uav_hears() -> None:
    sc = load_scenario(WEDGE5)
    assert {u: sc.neighbours(u) for u in sc.uav_ids} == {
        1: [2], 2: [1, 3], 3: [2, 4], 4: [3, 5], 5: [4],
    }


async def test_five_uav_wedge_forms_and_holds_in_memory(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario(WEDGE5), transport="memory")
    async with asyncio.timeout(120):
        outcome = await run_single_process(sc, tmp_path / "run", WEDGE5)
    summary = assert_acceptance(tmp_path / "run", sc, every_tick_solved=False)
    assert not outcome.interrupted
    check_wedge(summary, sc)


@pytest.mark.zenoh
@pytest.mark.multiprocess
async def test_five_uav_wedge_as_seven_processes_over_zenoh(tmp_path: Path) -> None:
    sc = load_scenario(WEDGE5)
    async with asyncio.timeout(180):
        outcome = await launch(sc, tmp_path / "launch", WEDGE5)
    summary = assert_acceptance(tmp_path / "launch", sc, every_tick_solved=False)
    assert (summary.transport, summary.deployment) == ("zenoh", "multi-process")
    assert summary.dead_processes == []
    assert_own_traffic_only(summary, sc, tmp_path / "launch")
    assert not outcome.interrupted
    check_wedge(summary, sc)
