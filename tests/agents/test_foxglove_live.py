"""``run --foxglove PORT``: a WebSocket client (the ``websockets`` package, Foxglove's
protocol) connects during a short realtime run and receives the advertised channels and
their messages, stamped in simulated time."""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import subprocess
from collections import defaultdict
from pathlib import Path

import pytest

from tests.agents.conftest import CLI, EXAMPLE1, summary_of
from tests.export.protowire import pose_in_frame
from tests.export.test_mcap_export import documented_channels, topic_pattern

websockets = pytest.importorskip("websockets")

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # server -> client binary opcode: subscription id u32, log time u64, payload


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def connect(port: int, deadline_s: float = 30.0):
    loop = asyncio.get_running_loop()
    end = loop.time() + deadline_s
    while True:
        try:
            return await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,
                                            max_size=None)
        except OSError:
            if loop.time() > end:
                raise
            await asyncio.sleep(0.1)


@pytest.mark.parametrize("command", [
    ["run", "--transport", "memory"],
    pytest.param(["launch"], marks=[pytest.mark.zenoh, pytest.mark.multiprocess]),
], ids=["run", "launch"])
async def test_live_stream_during_a_run(tmp_path: Path, command: list[str]) -> None:
    port = free_port()
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [str(CLI), command[0], str(EXAMPLE1), *command[1:], "--clock", "realtime",
         "--speed", "4", "--duration", "12", "--no-dashboard", "--out", str(out),
         "--foxglove", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    channels: dict[int, dict] = {}
    received: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    server_info = None
    try:
        async with asyncio.timeout(90):
            ws = await connect(port)
            assert ws.subprotocol in SUBPROTOCOLS
            try:
                async for frame in ws:
                    if isinstance(frame, str):
                        msg = json.loads(frame)
                        if msg["op"] == "serverInfo":
                            server_info = msg
                        elif msg["op"] == "advertise":
                            new = [c for c in msg["channels"] if c["id"] not in channels]
                            channels.update({c["id"]: c for c in new})
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": c["id"], "channelId": c["id"]} for c in new]}))
                    elif frame[0] == MESSAGE_DATA:
                        sub, log_time = struct.unpack_from("<IQ", frame, 1)
                        received[channels[sub]["topic"]].append((log_time, frame[13:]))
                    if len(received.get("/uav/1/pose", [])) >= 8 and "/scene/static" in received:
                        break
            finally:
                await ws.close()
            rc = await asyncio.to_thread(proc.wait, 60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 0, proc.stderr.read()
    assert f"ws://127.0.0.1:{port}" in proc.stderr.read()
    assert server_info is not None and "time" in server_info["capabilities"]
    # advertised: the documented channels (handovers and the summary once they have a message)
    doc = documented_channels()
    advertised = {c["topic"]: c for c in channels.values()}
    assert {topic_pattern(t) for t in advertised} >= set(doc) - {"/events/handover", "/events/log", "/summary"}
    for topic, c in advertised.items():
        name, encoding = doc[topic_pattern(topic)]
        assert c["schemaName"] == name and c["encoding"] == encoding, c
    # received: poses in simulated time, the scene, the formation
    ts_ns = 500_000_000
    poses = received["/uav/1/pose"]
    assert len(poses) >= 5
    times = [t for t, _ in poses]
    assert times == sorted(times) and len(set(times)) == len(times)
    for log_time, payload in poses:
        t, frame_id, x, y, _ = pose_in_frame(payload)
        assert log_time % ts_ns == 0 and t == pytest.approx(log_time * 1e-9) and frame_id == "world"
    assert received["/scene/swarm"] and received["/tf"]
    formation = [json.loads(p) for _, p in received["/formation"]]
    assert formation and set(formation[-1]["distance_error_m"]) == {"2-1", "2-3"}
    assert any(f["trackers"] == [2] for f in formation)  # early realtime ticks may have none
    numbers = [json.loads(p) for _, p in received["/uav/2/numbers"]]
    assert numbers and all(n["uav"] == 2 for n in numbers)
    assert any(n["tracker"] is True for n in numbers)
    assert b"path" in received["/scene/static"][0][1]
    assert summary_of(out).complete is True
