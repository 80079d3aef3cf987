"""``swarm-async launch``: the world and every UAV in its own OS process over Zenoh.

The launcher allocates one loopback port per participant (itself, the world, each UAV)
and starts each child with explicit endpoints of a full mesh (multicast scouting off).
Its own Zenoh session receives the world's snapshots for the dashboard. Children are
cleaned up on success, failure and Ctrl-C; a UAV process that dies is reported and the
run goes on, the world applying that UAV's last plan.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from agents.dashboard import Dashboard
from agents.foxglove_live import start_live, stop_live
from agents.runner import RunOutcome, default_out_dir, new_run_id, print_result, session_ports
from swarm_async.export.mcap_export import export_after_run
from agents.fault_injector import inject_process_faults
from agents.runner import RunOutcome, default_out_dir, new_run_id, print_result, session_ports
from swarm_async.faults import FaultSchedule
from swarm_async.scenario import Scenario
from swarm_async.scene import scene_of
from transport.keys import world_key
from transport.zenoh_transport import ZenohTransport, mesh_endpoints


def _child_command(role: str, uav: int | None, spec: Path, scenario_file: Path | None,
                   run_id: str, out: Path, ports: list[int], index: int) -> list[str]:
    listen, connect = mesh_endpoints(ports, index)
    cmd = [sys.executable, "-m", "agents.process", role, "--scenario", str(spec),
           "--run-id", run_id, "--out", str(out)]
    if scenario_file is not None:
        cmd += ["--scenario-file", str(scenario_file)]
    if uav is not None:
        cmd += ["--id", str(uav)]
    for e in listen:
        cmd += ["--listen", e]
    for e in connect:
        cmd += ["--connect", e]
    return cmd


async def launch(
    scenario: Scenario,
    out_dir: Path,
    scenario_file: Path | None = None,
    *,
    dashboard: bool = False,
    progress: bool = False,
    stop: asyncio.Event | None = None,
    kill_uav_after_s: dict[int, float] | None = None,
    foxglove_port: int | None = None,
) -> RunOutcome:
    """Run ``scenario`` as separate processes; ``kill_uav_after_s`` is for fault tests."""
    ids = scenario.uav_ids
    # launcher (dashboard) on ports[0] (base_port when fixed), the world next, then the UAVs;
    # taken before anything is written, so a busy fixed range leaves no results folder
    ports = session_ports(scenario, len(ids) + 2)
    out_dir.mkdir(parents=True, exist_ok=True)
    run_id = new_run_id(scenario)
    spec = out_dir / ".launch-scenario.json"
    spec.write_text(json.dumps(scenario.model_dump(mode="json")), encoding="utf-8")
    listen, connect = mesh_endpoints(ports, 0)
    session = await ZenohTransport.open(listen=listen, connect=connect)
    snapshot: dict[str, Any] = {}

    def on_snapshot(delivery: Any) -> None:
        nonlocal snapshot
        try:
            snapshot = json.loads(delivery.payload)
        except ValueError:
            pass

    sub = await session.subscribe(world_key(run_id, "snapshot"), on_snapshot)
    log_dir = out_dir / "logs"
    log_dir.mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs: dict[str, subprocess.Popen] = {}
    logs = []

    def start(name: str, cmd: list[str]) -> None:
        log = open(log_dir / f"{name}.log", "w")
        logs.append(log)
        procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                       start_new_session=True)

    start("world", _child_command("world", None, spec, scenario_file, run_id, out_dir, ports, 1))
    for n, i in enumerate(ids, start=2):
        start(f"uav-{i}", _child_command("uav", i, spec, scenario_file, run_id, out_dir, ports, n))
    stop = stop or asyncio.Event()

    def pause(paused: bool) -> None:  # agents.process: SIGUSR1 holds the world, SIGUSR2 resumes
        if procs["world"].poll() is None:
            procs["world"].send_signal(signal.SIGUSR1 if paused else signal.SIGUSR2)

    view = Dashboard(lambda: snapshot, live=dashboard, progress=progress,
                     scene=scene_of(scenario), on_quit=stop.set, on_pause=pause)
    view_task = asyncio.create_task(view.run())
    live = start_live(view.scene, lambda: snapshot, foxglove_port)
    started = time.monotonic()
    reported: set[str] = set()

    def restart_uav(uav: int) -> None:  # a scheduled restart: a new process for the UAV
        name = f"uav-{uav}"
        procs[name].wait()  # killed before (the schedule says so): reap it
        (log_dir / f"{name}.log").replace(log_dir / f"{name}.before-restart.log")
        n = 2 + ids.index(uav)
        start(name, _child_command("uav", uav, spec, scenario_file, run_id, out_dir, ports, n))
        reported.discard(name)

    faults = asyncio.create_task(inject_process_faults(
        FaultSchedule.of(scenario), lambda: int(snapshot.get("tick", 0)), procs, restart_uav))
    interrupted = False
    failure = None
    try:
        while True:
            world_rc = procs["world"].poll()
            if world_rc is not None:
                if world_rc not in (0, 130):
                    failure = f"world process exited with code {world_rc} (see {log_dir / 'world.log'})"
                break
            for name, proc in procs.items():
                if name != "world" and name not in reported and proc.poll() not in (None, 0):
                    reported.add(name)
                    print(f"warning: {name} process exited with code {proc.returncode}; "
                          f"the world applies its last plan", file=sys.stderr, flush=True)
            for uav, after in (kill_uav_after_s or {}).items():
                p = procs[f"uav-{uav}"]
                if p.poll() is None and time.monotonic() - started > after:
                    p.kill()
            if stop.is_set() and not interrupted:
                interrupted = True
                procs["world"].send_signal(signal.SIGINT)
            await asyncio.sleep(0.1)
    finally:
        faults.cancel()  # and every process it stopped gets SIGCONT
        view.stop()
        await asyncio.gather(view_task, faults, return_exceptions=True)
        await stop_live(live)
        if procs["world"].poll() is None:
            procs["world"].send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10
        for name, proc in procs.items():
            if name == "world":
                continue
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.terminate()
        for proc in procs.values():
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for log in logs:
            log.close()
        sub.close()
        await session.close()
        spec.unlink(missing_ok=True)
    if failure is not None:
        raise RuntimeError(failure)
    summary_file = out_dir / "summary.json"
    summary = json.loads(summary_file.read_text())
    summary["dead_processes"] = sorted(reported)
    summary_file.write_text(json.dumps(summary, indent=2), encoding="utf-8")
    return RunOutcome(summary, out_dir, interrupted or not summary["complete"])


def launch_command(scenario: Scenario, args: argparse.Namespace) -> int:
    out_dir = args.out or default_out_dir(scenario)
    interactive = sys.stdout.isatty() and not args.no_dashboard

    async def main() -> RunOutcome:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        loop.add_signal_handler(signal.SIGINT, stop.set)
        loop.add_signal_handler(signal.SIGTERM, stop.set)
        return await launch(scenario, out_dir, args.scenario, dashboard=interactive,
                            progress=not interactive, stop=stop,
                            foxglove_port=getattr(args, "foxglove", None))

    try:
        outcome = asyncio.run(main())
    except RuntimeError as exc:  # PortsInUseError included: it names transport.base_port
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print_result(outcome)
    export_after_run(out_dir, getattr(args, "mcap", None))
    return 130 if outcome.interrupted else 0
