"""Garbage from a foreign Zenoh session during a real Zenoh run is counted and dropped.

The run listens on fixed loopback ports (``transport.base_port``); an outside session
connects to every one of them and publishes, at a few ticks, the same volley of malformed,
oversized, NaN-carrying, wrong-version, foreign-run, wrong-horizon and wrong-sender payloads
as the memory-bus injection test, on the keys the world and the agents subscribe to. The
run authenticates its messages (the default over Zenoh) and the outside session has no run
key: each of them is dropped by the authenticating layer before it is decoded.
"""

from __future__ import annotations

import asyncio
import json
from collections import Counter
from pathlib import Path

import pytest

from agents.runner import run_single_process
from swarm_async.scenario import parse_scenario
from tests.agents.conftest import SHORT_S, assert_whole_ticks, events_of, example1, rows_of
from tests.agents.test_injection import INJECT_AT, RUN, volley
from tests.agents.test_zenoh_runs import free_port_range
from transport.auth import ENVELOPE_BYTES
from transport.keys import control_key, prediction_key, world_key, world_state_key
from transport.zenoh_transport import ZenohTransport, loopback_endpoint

pytestmark = pytest.mark.zenoh


async def test_garbage_from_a_foreign_zenoh_session_is_counted_and_dropped(tmp_path: Path) -> None:
    sc = example1(transport="zenoh", duration_s=SHORT_S)
    data = sc.model_dump(mode="json")
    base = free_port_range(len(sc.uav_ids) + 1)
    data["transport"]["base_port"] = base
    sc = parse_scenario(data, "<test>")
    endpoints = [loopback_endpoint(base + k) for k in range(len(sc.uav_ids) + 1)]

    ticks: asyncio.Queue[int] = asyncio.Queue()

    def on_state(delivery) -> None:  # the world's real states tell which tick is served
        try:
            tick = json.loads(delivery.payload[ENVELOPE_BYTES:])["tick"]
        except (ValueError, TypeError, KeyError, RecursionError):
            return  # our own garbage on that key
        if isinstance(tick, int):
            ticks.put_nowait(tick)

    items = volley()
    published: list[int] = []

    async def inject(injector: ZenohTransport) -> None:
        while len(published) < len(INJECT_AT):
            k = await ticks.get()
            if k in INJECT_AT and k not in published:
                for key, payload, _ in items:
                    await injector.publish(key, payload)
                published.append(k)

    out = tmp_path / "run"
    async with asyncio.timeout(150):
        injector = await ZenohTransport.open(connect=endpoints)
        try:
            await injector.subscribe(world_state_key(RUN, 1), on_state)
            task = asyncio.create_task(inject(injector))
            try:
                outcome = await run_single_process(sc, out, run_id=RUN)
            finally:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
        finally:
            await injector.close()

    assert not outcome.interrupted and published == list(INJECT_AT)
    s = outcome.summary
    assert s.complete is True and s.ticks == sc.run.ticks
    assert assert_whole_ticks(rows_of(out), sc.uav_ids) == sc.run.ticks
    assert s.formation.settle_time_s is not None

    # every garbage message reached its receivers over Zenoh and was rejected there
    n = len(INJECT_AT)
    per_key = Counter(key for key, _, _ in items)
    for uid in sc.uav_ids:
        # every UAV hears every other UAV's predictions (neighbour or not)
        mine = [prediction_key(RUN, j) for j in sc.uav_ids if j != uid]
        mine += [world_state_key(RUN, uid), world_key(RUN, "bye")]
        m = s.uavs[str(uid)].messages
        assert m.rejected == n * sum(per_key[k] for k in mine), (uid, m)
        # and the real traffic was untouched: every tick's prediction of each other UAV used
        assert m.received == (sc.run.ticks - 1) * (len(sc.uav_ids) - 1), (uid, m)
        assert s.uavs[str(uid)].solves == sc.run.ticks
    controls = [control_key(RUN, i) for i in sc.uav_ids]
    assert s.world_rejected == n * sum(per_key[k] for k in controls)
    reasons = Counter(e["reason"].split(":")[0] for e in events_of(out) if e["type"] == "rejected")
    # before any decoding: too large to be checked, or not sealed with the run key
    assert set(reasons) == {"unauthenticated", "oversized"}
