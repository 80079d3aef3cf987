"""A neighbour silent longer than ``mpc.neighbour_lost_age_s`` is lost: no formation partner,
kept apart as traffic from its last prediction; listed under ``lost`` in the snapshot."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from agents.recorder import Recorder
from agents.uav import UavAgent
from agents.world import World
from swarm_async.controller import NeighbourPrediction
from tests.agents.conftest import example1
from transport.memory import MemoryBus, MemoryTransport


def scenario(lost_age_s: float | None):
    sc = example1()
    data = sc.model_dump(mode="json")
    data["mpc"]["neighbour_lost_age_s"] = lost_age_s
    return type(sc).model_validate(data)


def prediction(uav: int, tick: int) -> NeighbourPrediction:
    states = np.array([[100.0 * uav + 25.0 * 0.5 * k, 0.0, 25.0, 0.0] for k in range(11)])
    return NeighbourPrediction(uav, tick, states)


def test_an_old_neighbour_becomes_traffic_extrapolated_to_now() -> None:
    agent = UavAgent(scenario(2.0), 2, MemoryTransport(MemoryBus()), "run")
    agent.coord.neighbours.update({1: prediction(1, 95), 3: prediction(3, 100)})
    partners, traffic = agent._partners(100)  # ages 5 and 0 ticks, limit 2 s = 4 ticks
    assert sorted(partners) == [3] and sorted(traffic) == [1]
    np.testing.assert_allclose(traffic[1], [100.0 + 25.0 * 0.5 * 5, 0.0, 25.0, 0.0])
    partners, traffic = agent._partners(99)  # 4 ticks = 2 s: not yet older than the limit
    assert sorted(partners) == [1, 3] and traffic == {}


def test_without_the_setting_no_neighbour_is_ever_lost() -> None:
    agent = UavAgent(scenario(None), 2, MemoryTransport(MemoryBus()), "run")
    agent.coord.neighbours.update({1: prediction(1, 0)})
    partners, traffic = agent._partners(10_000)
    assert sorted(partners) == [1] and traffic == {}


def test_the_snapshot_lists_the_lost_neighbours(tmp_path) -> None:
    sc = scenario(2.0)
    world = World(sc, MemoryTransport(MemoryBus()), "run", Recorder(tmp_path, sc, None),
                  transport_name="memory", deployment="single-process")
    assert world._lost_neighbours(SimpleNamespace(neighbour_age_ticks={"1": 5, "3": 4})) == [1]
    assert world._lost_neighbours(None) == []
