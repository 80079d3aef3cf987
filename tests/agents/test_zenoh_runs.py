"""Real Zenoh sessions on loopback: two single-process runs at once, two launches at once, and
a UAV process that dies during a launch."""

from __future__ import annotations

import json

import asyncio
import csv
import subprocess
from pathlib import Path

import pytest

from agents.launcher import launch
from agents.runner import run_single_process
from swarm_async.scenario import parse_scenario
from transport.zenoh_transport import (
    PortsInUseError,
    ZenohTransport,
    consecutive_ports,
    free_tcp_port,
    loopback_endpoint,
)
from tests.agents.conftest import (
    CLI,
    EXAMPLE1,
    SHORT_S,
    assert_acceptance,
    assert_own_traffic_only,
    assert_whole_ticks,
    cli_env,
    events_of,
    example1,
    rows_of,
    summary_of,
)

pytestmark = pytest.mark.zenoh


def keys_tree(obj):
    """The nested key structure of a summary (values dropped)."""
    if isinstance(obj, dict):
        return {k: keys_tree(v) for k, v in obj.items()}
    return type(obj).__name__ if obj is not None else None


def assert_same_shape(out: Path, reference: Path) -> None:
    """Same files, same header, same (tick, uav) rows and same summary keys as ``reference``."""
    assert sorted(p.name for p in out.iterdir() if p.is_file()) == sorted(
        p.name for p in reference.iterdir() if p.is_file()
    )
    with open(out / "trajectory.csv", newline="") as a, open(reference / "trajectory.csv", newline="") as b:
        ra, rb = list(csv.reader(a)), list(csv.reader(b))
    assert ra[0] == rb[0]
    assert [r[:3] for r in ra] == [r[:3] for r in rb]  # tick, t, uav
    # the files as written (the model would hide a missing key behind its default)
    sa, sb = (json.loads((d / "summary.json").read_text(encoding="utf-8")) for d in (out, reference))
    launch_only = {"dead_processes"}  # the launcher adds the processes that died
    assert set(sa) - launch_only == set(sb) - launch_only
    assert set(sa["uavs"]) == set(sb["uavs"])
    assert set(sa["formation"]) == set(sb["formation"])
    assert sa["ticks"] == sb["ticks"] and sa["solves_total"] == sb["solves_total"]


async def test_two_single_process_zenoh_runs_at_once(tmp_path: Path, clean_short_run: Path) -> None:
    sc = example1(transport="zenoh", duration_s=SHORT_S)
    outs = [tmp_path / "a", tmp_path / "b"]
    async with asyncio.timeout(150):
        outcomes = await asyncio.gather(*(run_single_process(sc, o, EXAMPLE1) for o in outs))
    for outcome, out in zip(outcomes, outs):
        assert not outcome.interrupted
        s = assert_acceptance(out, sc)
        assert (s.transport, s.deployment) == ("zenoh", "single-process")
        assert_own_traffic_only(s, sc, out)
        assert not [e for e in events_of(out) if e["type"] in ("agent_missed", "agents_missing")]
        assert_same_shape(out, clean_short_run)


@pytest.mark.multiprocess
def test_two_launches_at_once(tmp_path: Path, clean_short_run: Path) -> None:
    outs = [tmp_path / "a", tmp_path / "b"]
    procs = [
        subprocess.Popen(
            [str(CLI), "launch", str(EXAMPLE1), "--no-dashboard", "--duration", str(SHORT_S),
             "--out", str(o)],
            cwd=tmp_path, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for o in outs
    ]
    try:
        results = [p.communicate(timeout=180) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
    sc = example1(transport="zenoh", duration_s=SHORT_S)
    for p, (stdout, stderr), out in zip(procs, results, outs):
        assert p.returncode == 0, stdout + stderr
        s = assert_acceptance(out, sc)
        assert s.deployment == "multi-process"
        assert_own_traffic_only(s, sc, out)
        assert_same_shape(out, clean_short_run)


@pytest.mark.multiprocess
async def test_uav_process_dies_during_launch(tmp_path: Path, capsys) -> None:
    # the compiled solver flies 205 s of Example I in a few wall seconds: kill early
    sc = example1(transport="zenoh")
    out = tmp_path / "kill"
    async with asyncio.timeout(150):
        outcome = await launch(sc, out, kill_uav_after_s={3: 0.5})
    s = outcome.summary
    ticks = sc.run.ticks
    assert not outcome.interrupted and s.complete is True and s.ticks == ticks
    assert s.dead_processes == ["uav-3"]
    assert "warning: uav-3 process exited" in capsys.readouterr().err

    rows = rows_of(out)
    assert assert_whole_ticks(rows, sc.uav_ids) == ticks
    mine = [r for r in rows if r["uav"] == "3"]
    alive = [r["agent_alive"] == "1" for r in mine]
    died = alive.index(False)
    assert died > 0, "UAV 3 was killed before the world's first tick (machine too slow?)"
    assert not any(alive[died:]), "UAV 3 answered again after it died"
    assert s.uavs["3"].missed_ticks == ticks - died
    assert s.uavs["3"].solves == died
    missed = [e["tick"] for e in events_of(out) if e["type"] == "agent_missed" and e["uav"] == 3]
    assert missed == list(range(died, ticks))
    assert [e["uav"] for e in events_of(out) if e["type"] == "agent_lost"] == [3]
    # the others fly on, solving at every tick
    for uid in ("1", "2"):
        assert s.uavs[uid].solves == ticks and s.uavs[uid].missed_ticks == 0
    # the world applies UAV 3's last plan (u at k+1 .. k+Np-1 of its last answer at k), then
    # zero control; UAV 3 keeps moving
    horizon = sc.mpc.horizon
    ctrl = [(float(r["a"]), float(r["omega"])) for r in mine]
    assert any(c != (0.0, 0.0) for c in ctrl[died:died + horizon - 1])
    assert all(c == (0.0, 0.0) for c in ctrl[died + horizon - 1:])
    assert all(r["solved"] == "0" for r in mine[died:])
    assert mine[-1]["px"] != mine[died]["px"]


def with_base_port(sc, base: int):
    data = sc.model_dump(mode="json")
    data["transport"]["base_port"] = base
    return parse_scenario(data, "<test>")


def free_port_range(count: int) -> int:
    """A base port whose ``count`` consecutive ports were all free a moment ago."""
    for _ in range(50):
        base = free_tcp_port()
        if base + count > 65000:
            continue
        try:
            consecutive_ports(base, count)
        except PortsInUseError:
            continue
        return base
    pytest.fail("no free range of consecutive ports on 127.0.0.1")


async def test_fixed_base_port_lets_an_outside_session_watch_the_world(tmp_path: Path) -> None:
    """transport.base_port: the world listens on base_port, so a Zenoh session that only
    knows that endpoint receives the run's world messages."""
    base = free_port_range(4)
    sc = with_base_port(example1(transport="zenoh", duration_s=SHORT_S), base)
    seen: list[str] = []
    async with asyncio.timeout(90):
        observer = await ZenohTransport.open(connect=[loopback_endpoint(base)])
        try:
            await observer.subscribe("swarm/**", lambda d: seen.append(d.key))
            outcome = await run_single_process(sc, tmp_path / "run", EXAMPLE1)
        finally:
            await observer.close()
    assert not outcome.interrupted
    run_id = outcome.summary.run_id
    assert seen, "the outside session heard nothing on the world's fixed port"
    assert all(k.startswith(f"swarm/{run_id}/") for k in seen)
    assert any(k.startswith(f"swarm/{run_id}/world/") for k in seen), sorted(set(seen))[:5]
    assert_acceptance(tmp_path / "run", sc)


def test_busy_fixed_base_port_is_a_clear_error_and_writes_nothing(tmp_path: Path) -> None:
    import socket

    base = free_port_range(4)
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    holder.bind(("127.0.0.1", base + 2))
    holder.listen()
    try:
        spec = tmp_path / "fixed.toml"
        text = EXAMPLE1.read_text(encoding="utf-8") + f"\n[transport]\nbase_port = {base}\n"
        spec.write_text(text, encoding="utf-8")
        out = tmp_path / "out"
        proc = subprocess.run(
            [str(CLI), "run", str(spec), "--no-dashboard", "--duration", "5", "--out", str(out)],
            cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=60,
        )
    finally:
        holder.close()
    assert proc.returncode == 1, proc.stderr
    assert f"transport.base_port: ports [{base + 2}]" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()
