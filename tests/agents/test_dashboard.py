"""The dashboard renders real world snapshots (rich) and prints plain progress lines."""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import re
from pathlib import Path

import pytest
from rich.console import Console

from agents.dashboard import Dashboard, progress_line, render
from agents.recorder import Recorder
from agents.runner import impairment_policy
from agents.uav import UavAgent
from agents.world import World
from tests.agents.conftest import example1
from transport.impairments import ImpairedTransport
from transport.memory import MemoryBus, MemoryTransport

TICKS = 6


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A World's snapshot after a few ticks of Example I (world and agents on a memory bus)."""
    sc = example1(duration_s=TICKS * 0.5)
    out = tmp_path_factory.mktemp("dash")

    async def main() -> dict:
        async with asyncio.timeout(60):
            bus = MemoryBus()
            world = World(sc, MemoryTransport(bus), "dash", Recorder(out, sc, None),
                          transport_name="memory", deployment="single-process")
            policy = impairment_policy(sc)
            with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
                agents = [UavAgent(sc, i, ImpairedTransport(MemoryTransport(bus), policy, i), "dash",
                                   pool) for i in sc.uav_ids]
                tasks = [asyncio.create_task(a.run()) for a in agents]
                summary = await world.run()
                await asyncio.gather(*tasks)
            assert summary["complete"] and summary["ticks"] == TICKS
            return world.snapshot

    return asyncio.run(main())


def text_of(renderable) -> str:
    console = Console(record=True, width=160)
    console.print(renderable)
    return console.export_text()


def test_render_real_snapshot(snapshot: dict) -> None:
    text = text_of(render(snapshot))
    assert f"tick {TICKS}/{TICKS}" in text and "100.0 %" in text
    assert "paper_example1" in text and "memory / lockstep" in text
    table_rows = {int(m.group(1)): m.group(0) for m in re.finditer(r"^\W*([123])\s.*$", text, re.M)}
    assert sorted(table_rows) == [1, 2, 3], text
    assert text.count("TRACKER") == 1 and "TRACKER" in table_rows[2]
    for uid, u in snapshot["uavs"].items():
        px, py = u["state"][:2]
        assert f"{px:8.1f}".strip() in table_rows[uid] and f"{py:8.1f}".strip() in table_rows[uid]
        assert f"E1:{TICKS}" in table_rows[uid]
        assert "yes" in table_rows[uid]
    assert set(snapshot["distance_errors"]) == {"2-1", "2-3"}
    for edge, err in snapshot["distance_errors"].items():
        assert f"{edge}: {err:+6.1f} m" in text


def test_render_snapshot_as_published_by_launch(snapshot: dict) -> None:
    """launch's dashboard gets the snapshot as JSON (string UAV ids): same picture."""
    wire = json.loads(json.dumps(snapshot))
    assert text_of(render(wire)) == text_of(render(snapshot))


def test_render_before_the_first_snapshot() -> None:
    assert "waiting for agents" in text_of(render({}))


def test_progress_line(snapshot: dict) -> None:
    line = progress_line(snapshot)
    assert line.startswith(f"t={TICKS * 0.5:.1f}s tick {TICKS}/{TICKS} solves={3 * TICKS} tracker=2 ")
    assert "2-1 " in line and "2-3 " in line


async def test_progress_view_prints_when_not_a_terminal(snapshot: dict, capsys) -> None:
    async with asyncio.timeout(10):
        view = Dashboard(lambda: snapshot, live=False, progress=True, hz=50)
        task = asyncio.create_task(view.run())
        await asyncio.sleep(0.1)
        view.stop()
        await task
    out = capsys.readouterr().out
    assert progress_line(snapshot) in out.splitlines()
    assert "\x1b[" not in out


async def test_live_view_runs_and_stops(snapshot: dict, capsys) -> None:
    async with asyncio.timeout(10):
        view = Dashboard(lambda: snapshot, live=True, progress=False, hz=50)
        task = asyncio.create_task(view.run())
        await asyncio.sleep(0.1)
        view.stop()
        await task
    out = capsys.readouterr().out  # a non-terminal console: the final frame is printed
    assert f"tick {TICKS}/{TICKS}" in out and "distance errors" in out


def test_snapshot_carries_the_traffic_counters(snapshot: dict) -> None:
    """Messages and bytes by kind per UAV (the dashboard may show them; every_tick here)."""
    for u in snapshot["uavs"].values():
        t = u["traffic"]
        assert t["predictions_sent"] == TICKS and t["prediction_bytes_sent"] > 500 * TICKS
        assert t["heartbeats_sent"] == t["markers_sent"] == 0
        assert t["predictions_received"] == u["messages"]["received"]
