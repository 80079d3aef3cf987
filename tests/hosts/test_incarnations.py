"""Agent incarnations in one process on the memory bus: :func:`start_uav_incarnation` stops
and restarts a UAV agent (what fault injection builds on), the world logs the rejoin, the
neighbours take up the new incarnation's predictions; and the ordering rule itself."""

from __future__ import annotations

import asyncio
import concurrent.futures
from pathlib import Path

import numpy as np

from agents.coordination import Coordination
from agents.hosts import start_uav_incarnation
from agents.join import JoinDesk, agent_role, parse_agent_role, scenario_hash
from agents.recorder import Recorder
from agents.world import World
from swarm_async.build import guidance_params, initial_states, nominal_path
from swarm_async.vtg import initial_target
from tests.agents.conftest import events_of, example1, rows_of, summary_of
from transport.memory import MemoryBus, MemoryTransport
from transport.messages import PredictionMsg


def test_agent_roles_round_trip() -> None:
    assert agent_role(3) == "uav-3" and agent_role(3, 2) == "uav-3-2"
    assert parse_agent_role("uav-3") == (3, 0) and parse_agent_role("uav-3-2") == (3, 2)
    for bad in ("world", "uav-", "uav-x", "uav-3-x", "uav-3-1-1", "uav-٣"):
        assert parse_agent_role(bad) is None, bad


def prediction(sender: int, seq: int, tick: int, incarnation: int) -> PredictionMsg:
    return PredictionMsg(run_id="r", sender=sender, seq=seq, tick=tick, tracker=False,
                         states=[(0.0, 0.0, 20.0, 0.0)] * 11, incarnation=incarnation)


def test_the_scenario_hash_names_the_scenario_flown_whichever_object_holds_it() -> None:
    sc = example1()
    same = example1()  # another object, the same scenario
    other = example1(duration_s=20.0)
    assert sc is not same and scenario_hash(sc) == scenario_hash(same) == scenario_hash(sc)
    assert scenario_hash(other) != scenario_hash(sc)
    assert len(scenario_hash(sc)) == 16


def test_a_newer_incarnation_supersedes_older_sequence_numbers() -> None:
    sc = example1()
    path = nominal_path(sc)
    start = initial_states(sc)[2]
    coord = Coordination(uav=1, default_tracker=2, ts=0.5, margin=2, lead_m=0.0,
                         guidance=guidance_params(sc), nominal_path=path,
                         target=initial_target(path, start[:2], float(start[2]), guidance_params(sc)),
                         target_owner=2)
    assert coord.receive_prediction(prediction(2, 50, 50, 0))
    assert not coord.receive_prediction(prediction(2, 0, 51, 0))  # old rule: stale
    assert coord.receive_prediction(prediction(2, 0, 60, 1))  # restarted: seq from 0 again
    assert coord.neighbours[2].tick == 60
    assert not coord.receive_prediction(prediction(2, 51, 52, 0))  # the old one, later
    assert coord.receive_prediction(prediction(2, 1, 61, 1))
    assert not coord.receive_prediction(prediction(2, 1, 61, 1))


async def test_stop_and_restart_an_agent_in_process(tmp_path: Path) -> None:
    sc = example1(duration_s=60.0)
    bus = MemoryBus()
    run_id = "memrejoin-1"
    world = World(sc, MemoryTransport(bus), run_id, Recorder(tmp_path, sc, None),
                  transport_name="memory", deployment="single-process")
    desk = JoinDesk(world)
    await desk.start()
    executor = concurrent.futures.ThreadPoolExecutor(max_workers=2)
    async with asyncio.timeout(120):
        first = {i: await start_uav_incarnation(sc, i, MemoryTransport(bus), run_id,
                                                executor=executor) for i in sc.uav_ids}
        assert {r.incarnation for r in first.values()} == {0}
        task = asyncio.create_task(world.run())
        while world.tick < 20:
            await asyncio.sleep(0.01)
        await first[3].stop()  # a kill: no goodbye, the token vanishes
        while world.tick < 40:
            await asyncio.sleep(0.01)
        again = await start_uav_incarnation(sc, 3, MemoryTransport(bus), run_id,
                                            executor=executor)
        assert again.incarnation == 1 and again.joined_tick >= 40
        summary = await task
        await asyncio.gather(*(r.task for r in (first[1], first[2], again)))
    executor.shutdown()
    desk.close()
    assert summary.complete
    events = events_of(tmp_path)
    assert [e["uav"] for e in events if e["type"] == "agent_lost"] == [3]
    rejoin = [e for e in events if e["type"] == "agent_rejoined"]
    assert [(e["uav"], e["incarnation"]) for e in rejoin] == [(3, 1)]
    rows = rows_of(tmp_path)
    alive = [r["agent_alive"] == "1" for r in rows if r["uav"] == "3"]
    back = rejoin[0]["tick"]
    assert not any(alive[22:back]) and all(alive[back + 1:])
    received = np.diff([int(r["msg_received"]) for r in rows if r["uav"] == "2"])
    assert set(received[25:back - 1]) == {1} and set(received[back + 3:]) == {2}
    assert summary_of(tmp_path).join_refused == 0
