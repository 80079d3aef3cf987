"""Attacks from a Zenoh session that has the run's endpoint but not its run key.

Each test flies Paper Example I (lockstep, 8 s) over real Zenoh sessions on loopback under
attack and checks that the attack changed nothing -- trajectory.csv byte for byte that of
the clean flight (``clean_flight``) except the ``msg_rejected`` column, which counts the
attack -- and that every message of the attacker was dropped and counted."""

from __future__ import annotations

import asyncio
import csv
import json
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import pytest

from agents.hosts import open_client
from agents.join import JoinError, agent_role, join_key, request_join
from agents.launcher import launch
from agents.runner import RunOutcome, run_single_process
from swarm_async.scenario import Scenario
from tests.agents.conftest import EXAMPLE1, cli_env, events_of, example1, without_columns
from tests.agents.test_zenoh_runs import free_port_range, with_base_port
from tests.security.conftest import FLIGHT_S, LATE_ROUNDS
from tests.security.intruder import Forger
from transport.auth import AuthenticatedTransport, RunKey, Signer
from transport.base import Transport
from transport.keys import liveliness_key, prediction_key
from transport.zenoh_transport import ZenohTransport, loopback_endpoint

pytestmark = pytest.mark.zenoh

class CountingPublisher(AuthenticatedTransport):
    """An attacker's authenticated transport (its own key) that counts what it publishes,
    by key, so a test compares the victim's rejections with what was really sent."""

    def __init__(self, inner: Transport, signer: Signer) -> None:
        super().__init__(inner, signer, close_inner=False)
        self.published: Counter[str] = Counter()

    async def publish(self, key: str, payload: bytes, *, sent_tick: int | None = None) -> None:
        self.published[key] += 1
        await super().publish(key, payload, sent_tick=sent_tick)


def scenario_on(base: int) -> Scenario:
    return with_base_port(example1(transport="zenoh", duration_s=FLIGHT_S), base)


def assert_same_flight(clean: Path, attacked: Path) -> None:
    """The same trajectory.csv but for the column counting the rejected messages, and
    the same per-UAV message counts but for ``rejected``."""
    assert without_columns(attacked / "trajectory.csv", "msg_rejected") == without_columns(
        clean / "trajectory.csv", "msg_rejected")
    a, c = (json.loads((d / "summary.json").read_text())["uavs"] for d in (attacked, clean))
    for uav in c:
        assert {k: v for k, v in a[uav]["messages"].items() if k != "rejected"} == {
            k: v for k, v in c[uav]["messages"].items() if k != "rejected"}, uav


def rejected_by_uav(out: Path) -> dict[int, int]:
    uavs = json.loads((out / "summary.json").read_text())["uavs"]
    return {int(k): v["messages"]["rejected"] for k, v in uavs.items()}


def transport_reasons(out: Path) -> Counter[str]:
    """What the agents' transports dropped, by reason, from the agents' rejection events."""
    counts: Counter[str] = Counter()
    for e in events_of(out):
        if e["type"] == "rejected" and e["uav"] != 0 and "dropped by the transport" in e["reason"]:
            reason, _, rest = e["reason"].partition(": ")
            counts[reason] += int(rest.split()[0])
    return counts


async def intruder_on(sc: Scenario) -> Transport:
    """A Zenoh client session connected to the run's router (``transport.base_port``), as
    soon as it listens (the client retries every 0.1 s)."""
    return await open_client([loopback_endpoint(sc.transport.base_port)], 30.0)


async def attacked_run(sc: Scenario, out: Path, attack: Callable[[Transport], Awaitable[None]],
                       **kwargs: Any) -> RunOutcome:
    """``run --transport zenoh`` of ``sc`` with an intruder client attached to its router
    before its first tick (the world waits for its agents and then half a second)."""
    task = asyncio.create_task(run_single_process(sc, out, EXAMPLE1, **kwargs))
    intruder = await intruder_on(sc)
    try:
        await attack(intruder)
        return await task
    finally:
        await intruder.close()


async def test_forging_client_against_a_zenoh_run_changes_nothing(
        tmp_path: Path, clean_flight: Path) -> None:
    sc = scenario_on(free_port_range(len(example1().uav_ids) + 1))
    victim, target = 1, 2
    forger: Forger | None = None

    async def forge(intruder: Transport) -> None:
        nonlocal forger
        forger = Forger(intruder, victim=victim, target=target)
        await forger.start()

    async with asyncio.timeout(120):
        attacked = await attacked_run(sc, tmp_path / "attacked", forge)
    assert forger is not None
    in_flight = forger.rounds  # answered while the run flew (it answers more after)
    assert not attacked.interrupted
    assert forger.rounds >= sc.run.ticks - 3, "the forger heard too little to test anything"
    assert_same_flight(clean_flight, tmp_path / "attacked")
    assert set(rejected_by_uav(clean_flight).values()) == {0}
    rejected = rejected_by_uav(tmp_path / "attacked")
    for uav in sc.uav_ids:  # every UAV hears every other's predictions
        if uav != victim:
            # every forged copy heard before its last answer: 4 a round, the last rounds
            # (answered after the final ticks, LATE_ROUNDS) maybe not
            low = 4 * (in_flight - LATE_ROUNDS)
            assert low <= rejected[uav] <= forger.published, (uav, rejected)
        else:
            assert rejected[uav] == 0, (uav, rejected)
    reasons = transport_reasons(tmp_path / "attacked")
    assert set(reasons) == {"unauthenticated", "replay"}
    # 3 forged copies and a replay per round, in that order: a receiver's count may stop
    # between them at its last answer
    others = len(sc.uav_ids) - 1
    assert 3 * reasons["replay"] <= reasons["unauthenticated"] <= 3 * reasons["replay"] + 3 * others


async def test_the_forger_changes_a_zenoh_run_without_authentication(
        tmp_path: Path, clean_flight: Path) -> None:
    """The control of the test above: the same forger against the same run with
    authentication off is a real attack (the victim's forged predictions are taken), so
    the flight differs from the clean one."""
    sc = scenario_on(free_port_range(len(example1().uav_ids) + 1))
    forger: Forger | None = None

    async def forge(intruder: Transport) -> None:
        nonlocal forger
        forger = Forger(intruder, victim=1, target=2)
        await forger.start()

    async with asyncio.timeout(120):
        attacked = await attacked_run(sc, tmp_path / "attacked", forge, authenticate=False)
    assert forger is not None
    assert not attacked.interrupted
    assert forger.rounds >= sc.run.ticks - 3, "the forger heard too little to test anything"
    with pytest.raises(AssertionError):
        assert_same_flight(clean_flight, tmp_path / "attacked")
    # not only the message counts: the UAVs flew elsewhere
    assert positions_of(tmp_path / "attacked") != positions_of(clean_flight)


def positions_of(out: Path) -> list[tuple[str, str, str, str]]:
    """(tick, uav, px, py) of every row of a run's trajectory.csv."""
    with (out / "trajectory.csv").open(newline="") as f:
        return [(r["tick"], r["uav"], r["px"], r["py"]) for r in csv.DictReader(f)]


async def test_forging_client_and_an_impostor_against_launch_change_nothing(
        tmp_path: Path, clean_flight: Path) -> None:
    """Against ``launch`` at once: the forging client, and an impostor that asks to join as
    UAV 1 (a new incarnation would supersede the real agent) with a key of its own, after
    declaring UAV 1's incarnation 3 liveliness token. Nothing answers the join, the token is
    not admitted, nothing forged is used."""
    sc = scenario_on(free_port_range(2))
    async with asyncio.timeout(150):
        intruder = await ZenohTransport.open(connect=[loopback_endpoint(sc.transport.base_port)])
        forger = Forger(intruder)
        await forger.start()
        world_ids: list[str] = []
        refused: list[str] = []
        joins: list[CountingPublisher] = []

        async def impostor() -> None:
            while not world_ids:
                await asyncio.sleep(0.05)
            run_id = world_ids[0]
            # the token first, then the joins for 0.6 s: the world is seen about 1.4 s
            # before the run ends, and what comes after its end is not counted
            await intruder.declare_liveliness(liveliness_key(run_id, agent_role(1, 3)))
            foreign = CountingPublisher(intruder, Signer(RunKey.generate()))
            joins.append(foreign)
            try:
                await request_join(foreign, sc, 1, run_id, timeout_s=0.6)
            except JoinError as exc:
                refused.append(str(exc))

        def on_world(k: str, alive: bool) -> None:
            if alive and not world_ids:
                world_ids.append(k.split("/")[1])

        try:
            await intruder.subscribe_liveliness("swarm/*/alive/world", on_world)
            task = asyncio.create_task(impostor())
            outcome = await launch(sc, tmp_path / "attacked", EXAMPLE1)
            in_flight = forger.rounds  # answered while the run flew (it answers more after)
            await task
            await forger.drain()
        finally:
            await intruder.close()
    assert not outcome.interrupted
    assert forger.rounds >= sc.run.ticks - 3
    assert_same_flight(clean_flight, tmp_path / "attacked")
    assert refused and "no world" in refused[0]  # never answered
    events = events_of(tmp_path / "attacked")
    assert not [e for e in events if e["type"] in ("agent_rejoined", "agent_lost", "join_refused")]
    world_drops = [e for e in events if e["type"] == "rejected" and e["uav"] == 0]
    assert {e["reason"] for e in world_drops} == {"unauthenticated"}
    # every join request it sent (one every 0.2 s for the 0.6 s it tried), and the token
    sent_joins = sum(joins[0].published.values())
    assert sent_joins >= 2 and set(joins[0].published) == {join_key(world_ids[0], 1)}
    assert outcome.summary.world_rejected >= sent_joins + 1
    rejected = rejected_by_uav(tmp_path / "attacked")
    for uav in sc.uav_ids:
        if uav != 1:
            low = 4 * (in_flight - LATE_ROUNDS)
            assert low <= rejected[uav] <= forger.published, (uav, rejected, in_flight)
    assert set(transport_reasons(tmp_path / "attacked")) == {"unauthenticated", "replay"}


def flood_put_between(progress: Path, start: float, end: float) -> int:
    """How many messages the flooder's progress file says it put between the monotonic
    times ``start`` and ``end`` (its last line before each)."""
    def put_by(t: float) -> int:
        return max((n for stamp, n in lines if stamp <= t), default=0)

    lines = [(float(a), int(b)) for a, b in
             (line.split() for line in progress.read_text().splitlines() if line)]
    return put_by(end) - put_by(start)


async def test_a_flood_on_a_uav_key_is_dropped_and_changes_nothing(
        tmp_path: Path, clean_flight: Path) -> None:
    """20,000 messages a second, from a process of its own, on UAV 1's prediction key
    through the whole flight: each neighbour of UAV 1 drops (before decoding anything) at
    least 5,000, and at least half of what the flooder put during the flight's wall time
    (its own count, by the clock both processes share: a loaded machine slows the flooder,
    and ``block`` congestion control slows it to what the run takes in), and flies as it
    does without them."""
    sc = scenario_on(free_port_range(len(example1().uav_ids) + 1))
    run_id = "flood-run"
    async with asyncio.timeout(120):
        flooder = subprocess.Popen(
            [sys.executable, "-m", "tests.security.intruder", "flood",
             "--connect", loopback_endpoint(sc.transport.base_port),
             "--key", prediction_key(run_id, 1), "--seconds", "30", "--rate", "20000",
             "--progress", str(tmp_path / "flood.txt")],
            stdout=subprocess.PIPE, text=True, env=cli_env())
        try:
            # started: it connects within 0.1 s of the run's router listening, before tick 0
            assert await asyncio.to_thread(flooder.stdout.readline) == "ready\n"
            outcome = await run_single_process(sc, tmp_path / "attacked", EXAMPLE1,
                                               run_id=run_id)
            returned = time.monotonic()
        finally:
            flooder.kill()
            flooder.wait()
    assert not outcome.interrupted
    assert_same_flight(clean_flight, tmp_path / "attacked")
    rejected = rejected_by_uav(tmp_path / "attacked")
    flight_s = outcome.summary.wall_time_s
    put = flood_put_between(tmp_path / "flood.txt", returned - flight_s, returned)
    for uav in sc.uav_ids:  # every UAV hears every other's predictions
        if uav != 1:
            assert rejected[uav] >= max(5_000, put / 2), (uav, rejected[uav], put, flight_s)
        else:
            assert rejected[uav] == 0
    assert set(transport_reasons(tmp_path / "attacked")) == {"unauthenticated"}
