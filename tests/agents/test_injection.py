"""Garbage injected onto the memory bus during a run is counted, dropped, and changes nothing.

An extra :class:`MemoryTransport` on the run's own bus publishes raw bytes on the keys the
agents and the world subscribe to (``swarm/<run_id>/uav/<i>/prediction``, ``.../control``,
``world/state/<i>``, ``world/bye``) at a few ticks. Every one must be rejected with its
reason, counted by its receiver, and the trajectory must equal the clean run's.
"""

from __future__ import annotations

import asyncio
import json
from collections import Counter
from pathlib import Path
from typing import Any

from agents.runner import run_single_process
from tests.agents.conftest import (
    SHORT_S,
    events_of,
    example1,
    summary_of,
    without_columns,
)
from transport.keys import control_key, prediction_key, world_key, world_state_key
from transport.memory import MemoryBus, MemoryTransport
from transport.messages import (
    ByeMsg,
    ControlMsg,
    MessageRejected,
    PredictionMsg,
    StateMsg,
    TargetInfo,
    decode,
)

RUN = "inject-test"
HORIZON = 10
MAX_BYTES = 65536
INJECT_AT = (1, 17, 50)  # ticks of the 80-tick run at which a volley is published


def prediction(sender: int, **update: Any) -> dict[str, Any]:
    msg = PredictionMsg(
        run_id=RUN, sender=sender, seq=10_000, tick=0,
        states=[(0.0, 0.0, 25.0, 0.0)] * (HORIZON + 1), tracker=False,
        target=TargetInfo(s=0.0, speed=25.0, tick=0, owner=2, epoch=0),
    ).model_dump(mode="json")
    return {**msg, **update}


def control(sender: int, **update: Any) -> dict[str, Any]:
    msg = ControlMsg(
        run_id=RUN, sender=sender, tick=0, control=(0.0, 0.0), plan=[(0.0, 0.0)] * HORIZON,
        solved=True, tracker=False,
    ).model_dump(mode="json")
    return {**msg, **update}


def state(uav: int, **update: Any) -> dict[str, Any]:
    msg = StateMsg(run_id=RUN, tick=0, t=0.0, uav=uav, state=(0.0, 0.0, 25.0, 0.0))
    return {**msg.model_dump(mode="json"), **update}


def raw(obj: Any) -> bytes:
    return json.dumps(obj).encode()  # json.dumps writes NaN / Infinity tokens as given


def garbage(kind: str, make, sender: int) -> list[tuple[bytes, str]]:
    """(payload, expected reject reason) for one key; ``make(sender, **update)`` is valid."""
    ok = make(sender)
    items = [
        (b"", "malformed"),
        (b"\xff\xfe\x00garbage", "malformed"),
        (b"[1, 2, 3]", "malformed"),
        (b"[" * 20_000 + b"]" * 20_000, "malformed"),  # nesting bomb, under the size cap
        (raw({k: v for k, v in ok.items() if k != "run_id"}), "malformed"),  # missing field
        (raw({**ok, "extra": 1}), "malformed"),
        (raw({**ok, "v": 2}), "version"),
        (b"x" * (MAX_BYTES + 1), "oversized"),
        (raw({**ok, "pad": "y" * MAX_BYTES}), "oversized"),
        (raw({**ok, "run_id": "some-other-run"}), "foreign-run"),
    ]
    if kind == "prediction":
        items += [
            (raw({**ok, "states": [[float("nan"), 0.0, 25.0, 0.0]] * (HORIZON + 1)}), "malformed"),
            (raw({**ok, "states": [[float("inf"), 0.0, 25.0, 0.0]] * (HORIZON + 1)}), "malformed"),
            (raw({**ok, "states": ok["states"][:5]}), "bad-horizon"),
            (raw({**ok, "states": ok["states"] * 2}), "bad-horizon"),
            (raw({**ok, "sender": 3 if sender != 3 else 1}), "sender-mismatch"),
        ]
    elif kind == "control":
        items += [
            (raw({**ok, "control": [float("nan"), 0.0]}), "malformed"),
            (raw({**ok, "plan": [[0.0, float("-inf")]] * HORIZON}), "malformed"),
            (raw({**ok, "plan": ok["plan"][:3]}), "bad-horizon"),
            (raw({**ok, "sender": 3 if sender != 3 else 1}), "sender-mismatch"),
        ]
    elif kind == "state":
        items += [
            (raw({**ok, "state": [float("nan"), 0.0, 25.0, 0.0]}), "malformed"),
            (raw({**ok, "uav": 3 if sender != 3 else 1}), "sender-mismatch"),  # not for me
        ]
    return items


def volley() -> list[tuple[str, bytes, str]]:
    """Every (key, payload, reason) published at each injection tick."""
    out = []
    for i in (1, 2, 3):
        out += [(prediction_key(RUN, i), p, r) for p, r in garbage("prediction", prediction, i)]
        out += [(control_key(RUN, i), p, r) for p, r in garbage("control", control, i)]
        out += [(world_state_key(RUN, i), p, r) for p, r in garbage("state", state, i)]
    out += [(world_key(RUN, "bye"), p, r) for p, r in garbage("bye", lambda s: ByeMsg(
        run_id=RUN, tick=0, reason="x").model_dump(mode="json"), 0)]
    return out


def check_reason(key: str, payload: bytes, reason: str) -> None:
    """What the receiver's decode says (the receivers also reject a state for another UAV)."""
    model = (PredictionMsg if key.endswith("prediction") else ControlMsg if key.endswith("control")
             else ByeMsg if key.endswith("bye") else StateMsg)
    try:
        msg = decode(model, payload, key=key, run_id=RUN, max_bytes=MAX_BYTES, horizon=HORIZON)
    except MessageRejected as exc:
        assert exc.reason == reason, (key, payload[:80], exc)
        return
    assert model is StateMsg and reason == "sender-mismatch" and msg.uav != int(key[-1])


def test_every_injected_payload_is_rejected_by_decode() -> None:
    items = volley()
    assert {r for _, _, r in items} == {
        "malformed", "version", "oversized", "foreign-run", "bad-horizon", "sender-mismatch"
    }
    for key, payload, reason in items:
        check_reason(key, payload, reason)


async def test_injected_garbage_is_counted_dropped_and_harmless(
    tmp_path: Path, clean_short_run: Path
) -> None:
    sc = example1(duration_s=SHORT_S)
    assert sc.network.max_message_bytes == MAX_BYTES and sc.mpc.horizon == HORIZON
    bus = MemoryBus()
    injector = MemoryTransport(bus)
    ticks: asyncio.Queue[int] = asyncio.Queue()
    # the world's state message for UAV 1 tells the injector which tick is being served
    await injector.subscribe(
        world_state_key(RUN, 1), lambda d: ticks.put_nowait(json.loads(d.payload)["tick"])
    )
    items = volley()
    published: list[int] = []

    async def inject() -> None:
        while True:
            k = await ticks.get()
            if k in INJECT_AT:
                for key, payload, _ in items:
                    await injector.publish(key, payload)  # no sent_tick: held to the next tick
                published.append(k)

    out = tmp_path / "injected"
    async with asyncio.timeout(120):
        task = asyncio.create_task(inject())
        try:
            outcome = await run_single_process(sc, out, run_id=RUN, bus=bus)
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            await injector.close()
    assert not outcome.interrupted
    assert published == list(INJECT_AT)
    s = summary_of(out)
    assert s.complete is True and s.ticks == sc.run.ticks

    # what each receiver subscribes to: predictions of every other UAV (each hears every
    # other's, 0a6b1a7), its own state, bye; the world: every UAV's control
    n = len(INJECT_AT)
    per_key = Counter(key for key, _, _ in items)
    for uid in sc.uav_ids:
        mine = [prediction_key(RUN, j) for j in sc.uav_ids if j != uid]
        mine += [world_state_key(RUN, uid), world_key(RUN, "bye")]
        expected = n * sum(per_key[k] for k in mine)
        m = s.uavs[str(uid)].messages
        assert m.rejected == expected, (uid, m, expected)
        clean = summary_of(clean_short_run).uavs[str(uid)].messages
        assert m.model_dump(exclude={"rejected"}) == clean.model_dump(exclude={"rejected"})
    controls = [k for k in per_key if k.endswith("/control")]
    assert s.world_rejected == n * sum(per_key[k] for k in controls)

    # the world logs each control it rejected with its reason; the agents report theirs
    world_rej = Counter(e["reason"] for e in events_of(out) if e["type"] == "rejected" and e["uav"] == 0)
    expected_world = Counter(r for k, _, r in items if k.endswith("/control"))
    assert world_rej == Counter({r: c * n for r, c in expected_world.items()})
    agent_rej = [e for e in events_of(out) if e["type"] == "rejected" and e["uav"] != 0]
    assert agent_rej and all(e["reason"].split(":")[0] in {
        "malformed", "version", "oversized", "foreign-run", "bad-horizon", "sender-mismatch"
    } for e in agent_rej)

    # the flight is the clean run's, byte for byte, but for the rejection counter (and the
    # measured solve wall times)
    assert without_columns(out / "trajectory.csv", "msg_rejected") == without_columns(
        clean_short_run / "trajectory.csv", "msg_rejected"
    )
    assert s.formation == summary_of(clean_short_run).formation


async def test_garbage_flood_from_before_the_first_tick(tmp_path: Path) -> None:
    """Garbage already on the bus while the agents start up is also just counted."""
    sc = example1(duration_s=5.0)
    bus = MemoryBus()
    injector = MemoryTransport(bus)
    items = volley()

    async def flood() -> None:
        while True:
            for key, payload, _ in items[:: 7]:
                await injector.publish(key, payload, sent_tick=0)
            await asyncio.sleep(0.01)

    async with asyncio.timeout(60):
        task = asyncio.create_task(flood())
        try:
            outcome = await run_single_process(sc, tmp_path / "r", run_id=RUN, bus=bus)
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            await injector.close()
    s = outcome.summary
    assert s.complete is True and s.ticks == sc.run.ticks
    assert s.world_rejected > 0
    assert all(u.messages.rejected > 0 for u in s.uavs.values())
    assert all(u.solves == sc.run.ticks for u in s.uavs.values())
