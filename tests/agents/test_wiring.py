"""The wiring written once (agents.wiring): a world served for agents of other processes
writes the same results folder as ``run``; SIGINT/SIGTERM set the stop event of a real
process; a stopped world ends within its grace."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from agents.hosts import serve_uavs, serve_world
from agents.runner import run_single_process
from agents.wiring import run_world, world_of
from tests.agents.conftest import ROOT, cli_env, events_of, example1, summary_of
from transport.memory import MemoryBus, MemoryTransport

PER_RUN = {"run_id", "wall_time_s", "join_wait_s", "solve_time_ms"}


def _events(out: Path) -> list[dict]:
    return [{k: v for k, v in e.items() if k != "solve_ms"} for e in events_of(out)]


async def test_a_served_world_writes_the_results_folder_of_run(tmp_path: Path) -> None:
    """One seed, impaired links: ``run`` (agents in its loop) and ``serve_world`` with
    ``serve_uavs`` (agents joining through the desk, over one shared session) write the
    same files, byte for byte, and the same events and summary (wall clock aside; the
    same run id, so messages have the same size)."""
    sc = example1(duration_s=20.0, loss=0.2, delay_ticks=1, clock="lockstep")
    async with asyncio.timeout(120):
        await run_single_process(sc, tmp_path / "run", run_id="wiring-seed1")
        bus = MemoryBus()
        world = asyncio.create_task(serve_world(
            sc, MemoryTransport(bus), tmp_path / "served", run_id="wiring-seed1",
            deployment="single-process", transport_name="memory"))
        uavs = asyncio.create_task(serve_uavs(sc, sc.uav_ids, MemoryTransport(bus),
                                              run_id="wiring-seed1"))
        summary = await world
        assert await uavs == "wiring-seed1"
    assert summary.complete
    run, served = tmp_path / "run", tmp_path / "served"
    assert sorted(p.name for p in run.iterdir()) == sorted(p.name for p in served.iterdir())
    for name in ("trajectory.csv", "virtual_path.csv", "scenario.json"):
        assert (run / name).read_bytes() == (served / name).read_bytes(), name
    assert _events(run) == _events(served)
    a, b = summary_of(run).model_dump(), summary_of(served).model_dump()
    assert a["uavs"]["1"]["messages"]["dropped"] > 0  # the impairment layer was there
    assert {k: v for k, v in a.items() if k not in PER_RUN} == {
        k: v for k, v in b.items() if k not in PER_RUN}


async def test_a_stopped_world_without_agents_ends_and_keeps_its_folder(tmp_path: Path) -> None:
    """``run_world`` returns once ``stop`` is set, while the world still waits for its
    agents (60 s startup timeout): an incomplete summary, a whole results folder."""
    sc = example1(duration_s=10.0)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    async with asyncio.timeout(20):
        async with world_of(sc, MemoryTransport(MemoryBus()), tmp_path / "w", run_id="lonely",
                            scenario_file=None, transport_name="memory",
                            deployment="single-process") as world:
            loop.call_later(0.3, stop.set)
            started = loop.time()
            summary = await run_world(world, stop, grace_s=5.0)
            waited = loop.time() - started
    assert summary.complete is False and summary.ticks == 0
    assert waited < 5.0, waited  # the stop, not the startup timeout, ended it
    end = events_of(tmp_path / "w")[-1]
    assert (end["type"], end["complete"], end["reason"]) == ("run_end", False, "interrupted")


CHILD = textwrap.dedent("""
    import asyncio, sys
    from agents.wiring import stop_on_signals

    async def main() -> int:
        stop = stop_on_signals()
        print("ready", flush=True)
        await asyncio.wait_for(stop.wait(), 30)
        print("stopped", flush=True)
        return 130

    sys.exit(asyncio.run(main()))
""")


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_stop_on_signals_turns_a_real_signal_into_the_stop_event(sig: str) -> None:
    import signal

    proc = subprocess.Popen([sys.executable, "-c", CHILD], cwd=ROOT, env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready", proc.stderr
        proc.send_signal(getattr(signal, sig))
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert out.strip() == "stopped"
    assert "Traceback" not in err  # no KeyboardInterrupt: the handler took the signal
