"""``swarm-async launch``: the world and the UAV agents in their own OS processes over Zenoh.

Built on the pieces of a run over several hosts (:mod:`agents.hosts`), all on this machine:
the launcher itself is the run's Zenoh **router**, listening on one loopback port
(``transport.base_port`` when it is set, else a free one); the world process and the UAV
processes (``--ids-per-process M`` agents each, one asyncio task per agent) are clients of
it and join through the world's join desk exactly as ``swarm-async uav`` does. Every
message of the run passes the router, so an outside Zenoh client connected to
``tcp/127.0.0.1:<base_port>`` receives all of them under ``swarm/<run_id>/**``. The
launcher's router session also receives the world's snapshots for the dashboard.
Children are cleaned up on success, failure and Ctrl-C; a UAV process that dies is
reported and the run goes on, the world applying that UAV's last plan. The schedule's
process faults (kill, pause, restart) are the launcher's to apply: the world holds before
each such tick until the launcher confirms it applied it (:mod:`agents.fault_injector`).

Every message is authenticated (:mod:`transport.auth`) unless ``authenticate=False``: the
launcher makes the run key (or takes the one given) and hands it to its children in their
environment (:data:`~transport.auth.RUN_KEY_ENV`), never on the bus; an outside client
connected to the router still receives every message, and whatever it publishes without
the key is dropped and counted.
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
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

from agents.fault_injector import ProcessFaultInjector
from agents.security import SettingError, run_key_of, zenoh_config_of
from agents.solver_pool import solver_threads
from agents.runner import RunOutcome, default_out_dir, finish_command, new_run_id, session_ports
from agents.wiring import NO_VIEW, PAUSE_SIGNAL, RESUME_SIGNAL, View, stop_on_signals
from swarm_async.faults import FaultSchedule
from swarm_async.kernel import warm_up
from swarm_async.scenario import Scenario
from swarm_async.summary import RunSummary
from swarm_async.scene import scene_of
from swarm_async.snapshot import MAX_SNAPSHOT_BYTES, WorldSnapshot
from transport.auth import RUN_KEY_ENV, AuthenticatedTransport, RunKey, Signer
from transport.keys import world_key
from transport.zenoh_transport import (
    ZenohTransport,
    link_protocol,
    loopback_endpoint,
    read_zenoh_config,
)


class SnapshotFeed:
    """The launcher's copy of the world's newest snapshot (what its dashboard reads): every published one is validated (:meth:`WorldSnapshot.decode`); a bad
    one is counted in ``rejected`` and dropped, the last good one kept."""

    def __init__(self, max_bytes: int = MAX_SNAPSHOT_BYTES) -> None:
        self.max_bytes = max_bytes
        self.last: WorldSnapshot | None = None
        self.rejected = 0

    def on_delivery(self, delivery: Any) -> None:
        snap = WorldSnapshot.decode(delivery.payload, self.max_bytes)
        if snap is None:
            self.rejected += 1
        else:
            self.last = snap

    def tick(self) -> int:
        """The tick the newest snapshot shows (0 before the first)."""
        return self.last.tick if self.last is not None else 0


def process_command(role: str, spec: Path, run_id: str, connect: str, *,
                    ids: Sequence[int] = (), out: Path | None = None,
                    scenario_file: Path | None = None,
                    zenoh_config_file: Path | None = None) -> list[str]:
    """The command line of one launch child (``python -m agents.process``). Starting a
    ``uav`` child again for UAVs whose process died makes them rejoin (next incarnation)."""
    cmd = [sys.executable, "-m", "agents.process", role, "--scenario", str(spec),
           "--run-id", run_id, "--connect", connect]
    if zenoh_config_file is not None:
        cmd += ["--zenoh-config", str(zenoh_config_file)]
    if out is not None:
        cmd += ["--out", str(out)]
    if scenario_file is not None:
        cmd += ["--scenario-file", str(scenario_file)]
    if ids:
        cmd += ["--ids", ids_text(ids)]
    return cmd


def uav_groups(ids: Sequence[int], per_process: int) -> list[list[int]]:
    """``ids`` in order, ``per_process`` to a process (the last group may be smaller)."""
    if isinstance(per_process, bool) or not isinstance(per_process, int) or per_process < 1:
        raise ValueError(f"--ids-per-process must be an int >= 1, got {per_process!r}")
    return [list(ids[n:n + per_process]) for n in range(0, len(ids), per_process)]


#: fault kinds ``launch`` plays on a UAV's process (signals, a new process)
PROCESS_FAULT_KINDS = ("kill", "pause", "restart")


def default_groups(ids: Sequence[int], processes: int, alone: Collection[int] = ()) -> list[list[int]]:
    """The default split of ``launch``: ``ids`` in order over ``processes`` UAV processes (as
    even as can be), except that each UAV of ``alone`` (one a process fault kills, pauses or
    restarts) gets a process of its own, so a fault on it touches no other UAV."""
    if isinstance(processes, bool) or not isinstance(processes, int) or processes < 1:
        raise ValueError(f"processes must be an int >= 1, got {processes!r}")
    single = [[i] for i in ids if i in alone]
    rest = [i for i in ids if i not in alone]
    if not rest:
        return single
    per_process = -(-len(rest) // min(processes, len(rest)))  # ceil
    return uav_groups(rest, per_process) + single


def ids_text(ids: Sequence[int]) -> str:
    """``ids`` in ``--ids`` syntax, runs of three or more consecutive ids as ranges:
    ``3``, ``1,2``, ``1-25``, ``1-4,7`` (short for a thousand UAVs: a file name, a command)."""
    parts: list[str] = []
    start = 0
    while start < len(ids):
        end = start
        while end + 1 < len(ids) and ids[end + 1] == ids[end] + 1:
            end += 1
        if end - start >= 2:
            parts.append(f"{ids[start]}-{ids[end]}")
        else:
            parts.extend(str(i) for i in ids[start:end + 1])
        start = end + 1
    return ",".join(parts)


def group_name(ids: Sequence[int]) -> str:
    """Process name of a UAV group: ``uav-3``, ``uav-1,2``, ``uav-1-25``."""
    return "uav-" + ids_text(ids)


async def launch(
    scenario: Scenario,
    out_dir: Path,
    scenario_file: Path | None = None,
    *,
    stop: asyncio.Event | None = None,
    kill_uav_after_s: dict[int, float] | None = None,
    ids_per_process: int | None = None,
    view: View = NO_VIEW,
    authenticate: bool = True,
    run_key: RunKey | None = None,
    zenoh_config_file: Path | None = None,
) -> RunOutcome:
    """Run ``scenario`` as separate processes, shown by ``view`` (from the world's
    snapshots); ``kill_uav_after_s`` (UAV id -> wall seconds after the world's first tick)
    kills the process of that UAV, for fault tests. ``ids_per_process``: UAV agents per
    process; by default (None) as many UAV processes as this machine has CPUs for the run
    (:func:`~agents.solver_pool.solver_threads`), a UAV that a process fault or
    ``kill_uav_after_s`` names in a process of its own (:func:`default_groups`).
    ``authenticate``: every message sealed and checked with ``run_key`` (a new one by
    default); ``zenoh_config_file``: the Zenoh JSON5 configuration of the router and of
    every child (``--zenoh-config``)."""
    zenoh_config = read_zenoh_config(zenoh_config_file) if zenoh_config_file else None
    ids = scenario.uav_ids
    if ids_per_process is None:
        alone = set(kill_uav_after_s or {})
        for f in FaultSchedule.of(scenario).of_kind(*PROCESS_FAULT_KINDS):
            alone.update(f.uavs)
        groups = default_groups(ids, solver_threads(), alone)
    else:
        groups = uav_groups(ids, ids_per_process)
    # the router on base_port when fixed; taken before anything is written, so a busy
    # fixed port leaves no results folder
    port = session_ports(scenario, 1)[0]
    endpoint = loopback_endpoint(port, link_protocol(zenoh_config))
    out_dir.mkdir(parents=True, exist_ok=True)
    warm_up()  # compile or load the solver kernel once here, not in every child at once
    run_id = new_run_id(scenario)
    spec = out_dir / ".launch-scenario.json"
    spec.write_text(json.dumps(scenario.model_dump(mode="json")), encoding="utf-8")
    key = (run_key or RunKey.generate()) if authenticate else None
    router = await ZenohTransport.open(listen=[endpoint], mode="router",
                                       base_config=zenoh_config)
    # snapshots are larger than a wire message: bounded by MAX_SNAPSHOT_BYTES here
    session = (AuthenticatedTransport(router, Signer(key), max_payload_bytes=MAX_SNAPSHOT_BYTES)
               if key else router)
    feed = SnapshotFeed()
    sub = await session.subscribe(world_key(run_id, "snapshot"), feed.on_delivery)
    log_dir = out_dir / "logs"
    log_dir.mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop(RUN_KEY_ENV, None)
    if key is not None:
        env[RUN_KEY_ENV] = key.hex()  # out of band: the children's environment
    procs: dict[str, subprocess.Popen] = {}
    logs = []

    def start(name: str, cmd: list[str]) -> None:
        log = open(log_dir / f"{name}.log", "w")
        logs.append(log)
        procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                       start_new_session=True)

    config_arg = zenoh_config_file.resolve() if zenoh_config_file else None
    process_of: dict[int, str] = {}
    group_of: dict[int, list[int]] = {}
    reported: set[str] = set()

    def restart_uav(uav: int) -> None:  # a scheduled restart: a new process, which rejoins
        name = process_of[uav]  # with --ids-per-process > 1 the whole group goes and comes
        procs[name].wait()  # killed before (the schedule says so): reap it
        (log_dir / f"{name}.log").replace(log_dir / f"{name}.before-restart.log")
        start(name, process_command("uav", spec, run_id, endpoint, ids=group_of[uav],
                                    zenoh_config_file=config_arg))
        reported.discard(name)

    # the world asks before serving a tick with a process fault: listening before it starts
    injector = ProcessFaultInjector(FaultSchedule.of(scenario), run_id, procs, restart_uav,
                                    max_bytes=scenario.network.max_message_bytes,
                                    process_name=process_of.__getitem__)
    await injector.start(session)
    start("world", process_command("world", spec, run_id, endpoint, out=out_dir,
                                   scenario_file=scenario_file, zenoh_config_file=config_arg))
    for group in groups:
        name = group_name(group)
        start(name, process_command("uav", spec, run_id, endpoint, ids=group,
                                    zenoh_config_file=config_arg))
        process_of.update(dict.fromkeys(group, name))
        group_of.update(dict.fromkeys(group, list(group)))
    stop = stop or asyncio.Event()

    def pause(paused: bool) -> None:  # agents.wiring.pause_on_signals in the world process
        if procs["world"].poll() is None:
            procs["world"].send_signal(PAUSE_SIGNAL if paused else RESUME_SIGNAL)

    shown = view.show(lambda: feed.last, scene_of(scenario), stop=stop, on_pause=pause)
    first_tick: float | None = None  # when the world's first snapshot (tick 0 done) came
    faults = asyncio.create_task(injector.run())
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
            if feed.last is not None and first_tick is None:
                first_tick = time.monotonic()
            for uav, after in (kill_uav_after_s or {}).items():
                p = procs[process_of[uav]]
                if p.poll() is None and first_tick is not None and time.monotonic() - first_tick > after:
                    p.kill()
            if stop.is_set() and not interrupted:
                interrupted = True
                procs["world"].send_signal(signal.SIGINT)
            await asyncio.sleep(0.1)
    finally:
        faults.cancel()  # and every process it stopped gets SIGCONT
        await shown.close()
        await asyncio.gather(faults, return_exceptions=True)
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
    if feed.rejected:
        print(f"warning: {feed.rejected} published snapshot(s) dropped (oversized, malformed or "
              f"of another version)", file=sys.stderr, flush=True)
    if failure is not None:
        raise RuntimeError(failure)
    # the world process wrote the summary; only the launcher knows which children died
    summary_file = out_dir / "summary.json"
    summary = RunSummary.read(summary_file).model_copy(update={"dead_processes": sorted(reported)})
    summary.write(summary_file)
    return RunOutcome(summary, out_dir, interrupted or not summary.complete)


def launch_command(scenario: Scenario, args: argparse.Namespace, view: View = NO_VIEW) -> int:
    """``swarm-async launch`` (its parsed options ``args``), shown by ``view``."""
    out_dir = args.out or default_out_dir(scenario)
    try:
        zenoh_config_of(args)  # checked here: a bad file is exit code 2, nothing started
        key = run_key_of(args, "launch")
    except SettingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    async def main() -> RunOutcome:
        return await launch(scenario, out_dir, args.scenario, stop=stop_on_signals(),
                            ids_per_process=getattr(args, "ids_per_process", None),
                            view=view, authenticate=key is not None,
                            run_key=key, zenoh_config_file=getattr(args, "zenoh_config", None))

    per_process = getattr(args, "ids_per_process", None)
    if per_process is not None and per_process < 1:
        print(f"error: --ids-per-process must be >= 1, got {args.ids_per_process}", file=sys.stderr)
        return 2
    try:
        outcome = asyncio.run(main())
    except RuntimeError as exc:  # PortsInUseError included: it names transport.base_port
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return finish_command(outcome, args)
