"""The dashboard renders world snapshots (rich), fitted to the terminal for any number of
UAVs, and prints plain progress lines.

Two kinds of snapshot: one from a real run of Example I (world and agents on a memory bus),
and snapshots of 3, 12 and 100 UAVs made by the world's own snapshot code
(``RunTelemetry.snapshot``) on a scenario built for the size, with states placed by hand.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import io
import json
import math
import re
from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from swarm_async.snapshot import MAX_SNAPSHOT_BYTES, WorldSnapshot
from swarm_async.view.dashboard import Dashboard
from swarm_async.view.header import progress_line
from swarm_async.view.layout import render
from swarm_async.view.map import ARROWS, TRACKER_ARROWS
from agents.recorder import Recorder
from agents.wiring import agent_transport, impairment_policy, make_agent, world_of
from agents.world import World
from swarm_async.faults import FaultSchedule
from swarm_async.scenario import Scenario, load_scenario, parse_scenario
from swarm_async.scene import scene_of
from tests.agents.conftest import ROOT, example1
from transport.memory import MemoryBus, MemoryTransport
from transport.messages import ControlMsg, MessageCountsWire

TICKS = 6
SIZES = [(80, 24), (200, 50)]
EXAMPLE3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"


@contextlib.asynccontextmanager
async def world_and_agents(sc: Scenario, out: Path,
                           run_id: str) -> AsyncIterator[tuple[World, list[asyncio.Task[None]]]]:
    """A world on a memory bus (results in ``out``) and every UAV agent running on it, built
    by the wiring every deployment uses."""
    bus = MemoryBus()
    policy = impairment_policy(sc)
    schedule = FaultSchedule.of(sc)
    async with world_of(sc, MemoryTransport(bus), out, run_id=run_id, scenario_file=None,
                        transport_name="memory", deployment="single-process") as world:
        with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
            agents = [make_agent(sc, i, agent_transport(MemoryTransport(bus), policy, i, schedule,
                                                        run_id), run_id, pool)
                      for i in sc.uav_ids]
            yield world, [asyncio.create_task(a.run()) for a in agents]


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory: pytest.TempPathFactory) -> WorldSnapshot:
    """A World's snapshot after a few ticks of Example I (world and agents on a memory bus)."""
    sc = example1(duration_s=TICKS * 0.5)
    out = tmp_path_factory.mktemp("dash")

    async def main() -> WorldSnapshot:
        async with asyncio.timeout(60), world_and_agents(sc, out, "dash") as (world, agents):
            summary = await world.run()
            await asyncio.gather(*agents)
        assert summary.complete and summary.ticks == TICKS
        return world.snapshot_now()

    return asyncio.run(main())


# -- snapshots of any size, made by the world's snapshot code ---------------------------------


def block_scenario(n: int) -> Scenario:
    """Example III (two obstacles) with ``n`` UAVs in a block of rows of up to 10, 80 m
    apart, a chain of edges through them, UAV 1 the default tracker."""
    base = load_scenario(EXAMPLE3).model_dump(mode="json")
    cols = min(n, 10)
    uavs, edges = [], []
    for k in range(n):
        r, c = divmod(k, cols)
        uavs.append({"id": k + 1, "position_m": [-80.0 * r, 80.0 * (c - (cols - 1) / 2)],
                     "speed_mps": 25.0, "heading_deg": 0.0})
        if k:
            prev = k - 1 if k % cols else k - cols
            pr, pc = divmod(prev, cols)
            dx, dy = -80.0 * (r - pr), 80.0 * (c - pc)
            edges.append({"a": prev + 1, "b": k + 1, "distance_m": math.hypot(dx, dy),
                          "angle_deg": math.degrees(math.atan2(dy, dx))})
    base["uavs"] = uavs
    base["formation"]["edges"] = edges
    base["run"]["name"] = f"block{n}"
    base["vtg"]["default_tracker"] = 1
    return parse_scenario(base)


def world_snapshot(sc: Scenario, out: Path, *, tick: int = 40, dead: tuple[int, ...] = (),
                   jitter_m: float = 6.0) -> WorldSnapshot:
    """The snapshot the world publishes after ``tick``, from states placed by hand (the
    block, moved along the path, a seeded jitter) and one control message per UAV."""
    world = World(sc, MemoryTransport(MemoryBus()), "dash", Recorder(out, sc, None),
                  transport_name="memory", deployment="single-process")
    rng = np.random.default_rng(7)
    shift = 25.0 * tick * sc.run.ts_s
    for i in sc.uav_ids:
        st = world.states[i].copy()
        st[0] += shift + rng.normal(0, jitter_m)
        st[1] += rng.normal(0, jitter_m)
        st[3] = rng.normal(0, 0.3)
        world.states[i] = st
        rec = world.records[i]
        rec.alive = i not in dead
        rec.tracker_claim = i == sc.vtg.default_tracker
        stats = world.telemetry.stats[i]
        stats.solves = tick // 2
        stats.fired.update({"E2": tick // 4, "E4": tick // 4})
        stats.solve_ms.append(12.5)
        rec.last = ControlMsg(
            run_id="dash", tick=tick, sender=i, control=(0.0, 0.0), plan=[(0.0, 0.0)] * sc.mpc.horizon,
            tracker=rec.tracker_claim, solved=True, fired=["E2"],
            counters=MessageCountsWire(sent=tick, received=2 * tick, dropped=tick // 5, late=1, rejected=0),
            neighbour_age_ticks={str(j): (5 if i == 3 else 1) for j in sc.neighbours(i)},
        )
    world.telemetry.history_target_s.append(shift + 150.0)  # ahead of the front row
    world.telemetry.history_psi.append(0.0)
    source = world.telemetry.snapshot_source(tick, world.states, world._snapshot_uavs(tick))
    snapshot = world.telemetry.snapshot(source, False)
    world.telemetry.recorder.close()
    return snapshot


@pytest.fixture(scope="module", params=[3, 12, 100])
def sized(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    sc = block_scenario(request.param)
    return sc, world_snapshot(sc, tmp_path_factory.mktemp(f"n{request.param}"), dead=(5,))


def frame_text(snap: WorldSnapshot, width: int, height: int, **kw) -> list[str]:
    console = Console(record=True, width=width, height=height, color_system=None, file=io.StringIO())
    console.print(render(snap, width=width, height=height, **kw))
    return console.export_text().rstrip("\n").split("\n")


def map_rows(lines: list[str]) -> list[str]:
    """The cells inside the map's frame."""
    top = next(k for k, line in enumerate(lines) if line.startswith("┌"))
    bottom = next(k for k in range(top + 1, len(lines)) if lines[k].startswith("└"))
    width = lines[bottom].index("┘") - 1
    return [line[1:1 + width] for line in lines[top + 1:bottom]]


def table_of(lines: list[str]) -> tuple[list[str], list[str]]:
    """(data rows from the UAV column on, column titles) of the UAV table in a frame."""
    ti, col0 = next((k, m.start()) for k, line in enumerate(lines)
                    if (m := re.search(r" UAV +role +alive", line)))
    titles = re.sub(r"(\w) (\w)", r"\1_\2", lines[ti][col0:]).split()
    rows = [line[col0:] for line in lines[ti + 2:]]
    return [r for r in rows if re.match(r" *\d+ ", r)], titles


def uavs_drawn(rows: list[str]) -> int:
    """UAVs on the map: arrows and x count one, a digit counts that many, * ten or more."""
    n = 0
    for row in rows:
        for ch in row:
            if ch in ARROWS or ch in TRACKER_ARROWS or ch == "x":
                n += 1
            elif ch.isdigit():
                n += int(ch)
    return n


# -- the acceptance: 3, 12, 100 UAVs in 80x24 and 200x50 --------------------------------------


@pytest.mark.parametrize("width,height", SIZES)
def test_frame_fits_the_terminal_and_shows_every_uav(sized, width: int, height: int) -> None:
    sc, snap = sized
    n = len(sc.uav_ids)
    scene = scene_of(sc)
    lines = frame_text(snap, width, height, scene=scene, keys_help=True)
    assert len(lines) <= height, f"{len(lines)} lines in a {height}-line terminal"
    assert all(len(line) <= width for line in lines)
    # the header comes first, whole
    head = "\n".join(lines[:4])
    assert lines[0].startswith(f"block{n}") and "tick 41/420" in head
    for figure in ("worst edge", "worst shape", "min sep", "min clearance", "solves/s",
                   "msgs lost", "alive"):
        assert figure in "\n".join(lines[:6]), (figure, lines[:6])
    assert f"alive {n - 1}/{n}" in "\n".join(lines) if n >= 5 else f"alive {n}/{n}"
    # every UAV is on the map (no 10-or-more cell: that would hide a count)
    rows = map_rows(lines)
    assert "*" not in "".join(rows)
    assert uavs_drawn(rows) == n, "\n".join(rows)
    assert "+" in "".join(rows)  # the virtual target
    # the table: whole rows only, every row of the right shape
    data, titles = table_of(lines)
    assert data, lines
    for row in data:
        cells = row.split()
        assert int(cells[0]) in sc.uav_ids
        assert len(cells) >= len(titles) - 2, row  # role may be empty; never a cut-off row
        assert not row.rstrip().endswith("…")
    shown = [int(r.split()[0]) for r in data]
    if len(shown) < n:
        assert any(f"+ {n - len(shown)} more UAVs" in line for line in lines)
        assert 5 in shown and 1 in shown  # the dead one and the tracker are worth seeing
    else:
        assert sorted(shown) == sc.uav_ids


def test_wide_frame_shows_the_obstacle_and_whole_path(tmp_path: Path) -> None:
    sc = block_scenario(12)
    snap = world_snapshot(sc, tmp_path, tick=100)  # near the first obstacle at x = 1300 m
    lines = frame_text(snap, 200, 50, scene=scene_of(sc))
    text = "\n".join(lines)
    assert "▒" in text and "whole path" in text
    full = frame_text(snap, 200, 50, scene=scene_of(sc), whole_path=True)
    rows = map_rows(full)
    assert sum(row.count("O") for row in rows) == 2  # both obstacle centres
    assert uavs_drawn(rows) == 12


def test_modes_map_only_and_table_only(sized) -> None:
    sc, snap = sized
    n = len(sc.uav_ids)
    only_map = frame_text(snap, 80, 24, scene=scene_of(sc), mode="map")
    assert not any("UAV role" in re.sub(r"\s+", " ", line) for line in only_map)
    assert uavs_drawn(map_rows(only_map)) == n
    only_table = frame_text(snap, 200, 50, scene=scene_of(sc), mode="table")
    assert not any(line.startswith("┌") for line in only_table)
    assert len(only_table) <= 50
    data, _ = table_of(only_table)
    head = next(k for k, line in enumerate(only_table) if " UAV " in line)  # header lines above
    room = 50 - head - 2
    assert len(data) == (n if n <= room else room - 1)  # else one line counts the rest


def test_dead_uav_is_a_red_x(tmp_path: Path) -> None:
    sc = block_scenario(12)
    snap = world_snapshot(sc, tmp_path, dead=(5,), jitter_m=0.0)
    rows = map_rows(frame_text(snap, 200, 50, scene=scene_of(sc)))
    assert "".join(rows).count("x") == 1


# -- a real run's snapshot -----------------------------------------------------------------------


def text_of(renderable, width: int = 160) -> str:
    console = Console(record=True, width=width)
    console.print(renderable)
    return console.export_text()


def test_render_real_snapshot(snapshot: WorldSnapshot) -> None:
    text = text_of(render(snapshot, scene=scene_of(example1())))
    assert f"tick {TICKS}/{TICKS}" in text and "100.0 %" in text
    assert "paper_example1" in text and "memory/lockstep" in text
    data, _ = table_of(text.split("\n"))
    table_rows = {int(row.split()[0]): row for row in data}
    assert sorted(table_rows) == [1, 2, 3], text
    assert text.count("TRK") == 1 and "TRK" in table_rows[2]
    assert all("yes" in row for row in table_rows.values())
    for uid, u in snapshot.uavs.items():
        px, py = u.state[:2]
        assert f"{px:.1f}" in table_rows[uid] and f"{py:.1f}" in table_rows[uid]
    worst = max(snapshot.distance_errors.items(), key=lambda kv: abs(kv[1]))
    assert f"worst edge {worst[0]} {worst[1]:+.1f} m" in text
    assert snapshot.min_separation_m is not None and "min sep " in text
    assert "min clearance no obstacles" in text


def test_render_snapshot_as_published_by_launch(snapshot: WorldSnapshot) -> None:
    """launch's dashboard gets the snapshot as JSON over Zenoh, validated: same picture."""
    payload = snapshot.encode()
    assert json.loads(payload)["v"] == 1 and "1" in json.loads(payload)["uavs"]
    wire = WorldSnapshot.decode(payload, MAX_SNAPSHOT_BYTES)
    assert wire == snapshot
    assert text_of(render(wire)) == text_of(render(snapshot))


def test_a_bad_published_snapshot_is_dropped(snapshot: WorldSnapshot) -> None:
    data = json.loads(snapshot.encode())
    for bad in ({**data, "v": 2}, {**data, "tick": "three"}, {**data, "extra": 1},
                {**data, "uavs": {"1": {"state": [0, 0, 0]}}}):
        assert WorldSnapshot.decode(json.dumps(bad).encode(), MAX_SNAPSHOT_BYTES) is None
    assert WorldSnapshot.decode(b"not json", MAX_SNAPSHOT_BYTES) is None
    assert WorldSnapshot.decode(snapshot.encode(), 100) is None  # oversized


def test_the_launcher_counts_and_drops_bad_snapshots(snapshot: WorldSnapshot) -> None:
    from types import SimpleNamespace

    from agents.launcher import SnapshotFeed

    feed = SnapshotFeed()
    assert feed.last is None and feed.tick() == 0
    feed.on_delivery(SimpleNamespace(payload=snapshot.encode()))
    for bad in (b"{}", b"\xff", json.dumps({**json.loads(snapshot.encode()), "v": 9}).encode()):
        feed.on_delivery(SimpleNamespace(payload=bad))
    assert feed.last == snapshot and feed.tick() == snapshot.tick and feed.rejected == 3


def test_render_before_the_first_snapshot() -> None:
    assert "waiting for agents" in text_of(render(None))


def test_progress_line(snapshot: WorldSnapshot) -> None:
    line = progress_line(snapshot)
    assert line.startswith(f"t={TICKS * 0.5:.1f}s tick {TICKS}/{TICKS} solves={3 * TICKS} tracker=2 ")
    assert "2-1 " in line and "2-3 " in line


def test_progress_line_names_only_the_worst_three_edges(sized) -> None:
    sc, snap = sized
    line = progress_line(snap)
    named = re.findall(r"(\d+-\d+) [+-]\d", line)
    errors = snap.distance_errors
    assert len(named) == min(3, len(errors))
    worst = sorted(errors, key=lambda e: -abs(errors[e]))[:3]
    assert named == worst
    assert f"({len(errors)})" in line


async def test_progress_view_prints_when_not_a_terminal(snapshot: WorldSnapshot, capsys) -> None:
    async with asyncio.timeout(10):
        view = Dashboard(lambda: snapshot, live=False, progress=True, hz=50)
        task = asyncio.create_task(view.run())
        await asyncio.sleep(0.1)
        view.stop()
        await task
    out = capsys.readouterr().out
    assert progress_line(snapshot) in out.splitlines()
    assert "\x1b[" not in out


async def test_live_view_runs_and_stops(snapshot: WorldSnapshot, capsys) -> None:
    async with asyncio.timeout(10):
        view = Dashboard(lambda: snapshot, live=True, progress=False, hz=50)
        task = asyncio.create_task(view.run())
        await asyncio.sleep(0.1)
        view.stop()
        await task
    out = capsys.readouterr().out  # a non-terminal console: the final frame is printed
    assert f"tick {TICKS}/{TICKS}" in out and "worst edge" in out


def test_keys_quit_pause_and_modes() -> None:
    calls: list = []
    view = Dashboard(dict, live=True, progress=False, on_quit=lambda: calls.append("quit"),
                     on_pause=lambda p: calls.append(("pause", p)))
    for ch in "pmPmmmwq":
        view.key(ch)
    assert calls == [("pause", True), ("pause", False), "quit"]
    assert view.mode == "map" and view.whole_path  # both -> map -> table -> both -> map
    view2 = Dashboard(lambda: None, live=True, progress=False)
    view2.key("q")
    view2.key("p")  # no run to pause: nothing happens
    assert not view2.paused


# -- pause and quit on a real run ------------------------------------------------------------


async def test_pause_holds_a_realtime_run(tmp_path: Path) -> None:
    """``p`` (World.set_paused) holds the world at a tick boundary; resumed, the run ends
    complete with every tick. Forty ticks, so a world that is behind its schedule (a
    loaded machine rushes the ticks it owes) cannot finish before the key is honoured."""
    sc = example1(duration_s=20.0, clock="realtime", speed=8.0)
    async with asyncio.timeout(60), world_and_agents(sc, tmp_path, "pause") as (world, tasks):
        world_task = asyncio.create_task(world.run())
        view = Dashboard(world.snapshot, live=False, progress=False,
                         on_pause=world.set_paused)
        while (snap := world.snapshot()) is None or snap.tick < 1:
            await asyncio.sleep(0.01)
        view.key("p")
        await asyncio.sleep(0.3)  # let the tick under way finish
        held = world.snapshot_now().tick
        assert world.snapshot_now().paused is True and held < sc.run.ticks - 1
        await asyncio.sleep(1.0)  # 16 ticks at speed 8
        assert world.snapshot_now().tick == held
        view.key("p")
        summary = await world_task
        await asyncio.gather(*tasks)
    assert summary.complete and summary.ticks == sc.run.ticks
    assert world.snapshot_now().paused is False


def test_q_in_a_terminal_stops_the_run_like_ctrl_c(tmp_path: Path) -> None:
    """``swarm-async run`` on a pseudo-terminal: the live dashboard draws the map; ``q``
    ends the run as Ctrl-C does (exit 130, partial results kept)."""
    import os
    import pty
    import select
    import subprocess
    import sys
    import time

    from tests.agents.conftest import CLI, EXAMPLE1, summary_of

    master, slave = pty.openpty()
    import fcntl
    import struct
    import termios

    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    out = tmp_path / "run"
    env = dict(os.environ, TERM="xterm-256color", COLUMNS="80", LINES="24")
    proc = subprocess.Popen(
        [str(CLI), "run", str(EXAMPLE1), "--transport", "memory", "--clock", "realtime",
         "--out", str(out)],
        stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True,
    )
    os.close(slave)
    seen = b""
    deadline = time.monotonic() + 60
    try:
        while b"worst edge" not in seen or b"map" not in seen:
            assert time.monotonic() < deadline, seen[-2000:]
            if select.select([master], [], [], 0.5)[0]:
                seen += os.read(master, 65536)
        os.write(master, b"q")
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        try:
            while select.select([master], [], [], 0.2)[0]:
                seen += os.read(master, 65536)
        except OSError:
            pass
        os.close(master)
    assert rc == 130, seen[-2000:]
    s = summary_of(out)
    assert s.complete is False and 0 < s.ticks < 410
    assert b"INTERRUPTED" in seen


def test_paused_shows_in_the_header(snapshot: WorldSnapshot) -> None:
    view = Dashboard(lambda: snapshot, live=True, progress=False, on_pause=lambda p: None)
    console = Console(record=True, width=120, height=40, file=io.StringIO())
    assert "PAUSED" not in text_of(view.frame(console), 120)
    view.key("p")
    assert "PAUSED" in text_of(view.frame(console), 120)


def test_snapshot_carries_the_traffic_counters(snapshot: WorldSnapshot) -> None:
    """Messages and bytes by kind per UAV (the dashboard may show them; every_tick here)."""
    for u in snapshot.uavs.values():
        t, m = u.traffic, u.messages
        assert t is not None and m is not None
        assert t.predictions_sent == TICKS and t.prediction_bytes_sent > 500 * TICKS
        assert t.heartbeats_sent == t.markers_sent == 0
        assert t.predictions_received == m.received


def test_radio_and_wind_show_in_the_snapshot_and_the_header(tmp_path: Path) -> None:
    """radio_stretch in windy_wedge's wind, 2 s: the snapshot carries each formation link's
    chance of loss and the wind at each UAV; the header names the worst link, the bytes on
    the air and the wind."""
    sc = load_scenario(ROOT / "scenarios" / "radio_stretch.toml").with_patch(
        {"run": {"duration_s": 2.0}, "transport": {"kind": "memory"},
         "world": {"wind": load_scenario(ROOT / "scenarios" / "windy_wedge.toml")
                   .world.wind.model_dump()}})

    async def main() -> WorldSnapshot:
        async with asyncio.timeout(60), world_and_agents(sc, tmp_path, "sky") as (world, agents):
            await world.run()
            await asyncio.gather(*agents)
        return world.snapshot_now()

    snap = asyncio.run(main())
    assert set(snap.link_quality) == {f"{a}>{b}" for e in sc.formation.edges
                                      for a, b in ((e.a, e.b), (e.b, e.a))}
    assert all(0.0 <= p <= 1.0 for p in snap.link_quality.values())
    assert set(snap.wind_mps) == set(sc.uav_ids)
    assert WorldSnapshot.decode(snap.encode(), MAX_SNAPSHOT_BYTES) == snap
    worst, loss = max(snap.link_quality.items(), key=lambda kv: (kv[1], kv[0]))
    text = text_of(render(snap, width=200, height=50), 200)
    assert f"worst link {worst} {100 * loss:.0f} %" in text
    assert "kB/s per UAV" in text and re.search(r"wind \d+\.\d m/s", text)
