"""Process faults on a ``uav`` host: the UAVs of ``swarm-async uav`` that the schedule kills,
pauses or restarts, each in a child process of its own, and their fault injector.

Over several hosts no launcher holds the UAV processes, so each ``uav`` process whose
``--ids`` include such a UAV does what ``launch``'s launcher does for them: it runs the UAV
as a child (``python -m agents.process uav``, a client of the same router, with the same
scenario, run key and Zenoh configuration), and its
:class:`~agents.fault_injector.ProcessFaultInjector` signals that child when the world
asks (SIGKILL, SIGSTOP / SIGCONT, a new child at a restart, which rejoins as the next
incarnation) and confirms on a key of its own, naming its UAVs. The world
(:class:`~agents.fault_injector.ProcessFaultBarrier`) holds each fault's tick until the
UAV's host confirmed, bounded as under ``launch``. The other UAVs of the process stay in
it, as without faults.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Collection, Sequence
from pathlib import Path

from agents.fault_injector import ProcessFaultInjector
from agents.wiring import secured
from swarm_async.faults import FaultSchedule
from swarm_async.scenario import Scenario
from transport.auth import RUN_KEY_ENV, Signer
from transport.base import Transport

#: the fault kinds a ``uav`` host plays on a UAV's process (signals, a new process)
PROCESS_FAULT_KINDS = ("kill", "pause", "restart")
#: how long a child still running at the end has to leave after SIGTERM before SIGKILL, s
CHILD_EXIT_TIMEOUT_S = 10.0


def process_faulted(scenario: Scenario, ids: Collection[int]) -> list[int]:
    """The UAVs of ``ids`` that a process fault of the schedule kills, pauses or restarts."""
    hit = {f.uavs[0] for f in FaultSchedule.of(scenario).of_kind(*PROCESS_FAULT_KINDS)}
    return sorted(i for i in ids if i in hit)


def injector_name(uavs: Sequence[int]) -> str:
    """This host's injector name (its confirmation key's last chunk): ``uavs-2_3``."""
    return "uavs-" + "_".join(map(str, uavs))


class FaultedUavProcesses:
    """The child processes of ``uavs`` on this host and their injector (module docstring).
    :meth:`start` subscribes the injector (on ``session``, authenticated with ``signer``)
    and starts one child per UAV; :meth:`done` tells when every child has left and no
    fault of theirs is left to apply; :meth:`close` stops the injector (SIGCONT to a child
    it stopped) and whatever child is still running. ``connect``: the router endpoints;
    ``zenoh_config_file``: the ``--zenoh-config`` of this process, for the children too."""

    def __init__(self, scenario: Scenario, uavs: Sequence[int], run_id: str,
                 connect: Sequence[str], *, signer: Signer | None,
                 zenoh_config_file: Path | None = None,
                 startup_timeout_s: float | None = None) -> None:
        self.scenario = scenario
        self.uavs = list(uavs)
        self.run_id = run_id
        self.connect = list(connect)
        self.signer = signer
        self.zenoh_config_file = zenoh_config_file.resolve() if zenoh_config_file else None
        self.startup_timeout_s = startup_timeout_s
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.schedule = FaultSchedule.of(scenario)
        self._dir: Path | None = None
        self._link: Transport | None = None
        self._session: Transport | None = None
        self._task: asyncio.Task[None] | None = None
        self.injector: ProcessFaultInjector | None = None

    @staticmethod
    def process_name(uav: int) -> str:
        return f"uav-{uav}"

    def _command(self, spec: Path, uav: int) -> list[str]:
        cmd = [sys.executable, "-m", "agents.process", "uav", "--scenario", str(spec),
               "--run-id", self.run_id, "--ids", str(uav)]
        for endpoint in self.connect:
            cmd += ["--connect", endpoint]
        if self.zenoh_config_file is not None:
            cmd += ["--zenoh-config", str(self.zenoh_config_file)]
        if self.startup_timeout_s is not None:
            cmd += ["--startup-timeout", f"{self.startup_timeout_s:g}"]
        return cmd

    def _env(self) -> dict[str, str]:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.pop(RUN_KEY_ENV, None)
        if self.signer is not None:
            env[RUN_KEY_ENV] = self.signer.key.hex()  # out of band, as launch does
        return env

    def _start_child(self, uav: int) -> None:
        assert self._dir is not None
        # its output is this process's (the host's log); a session of its own, so a
        # terminal's Ctrl-C reaches this process, which stops it
        self.procs[self.process_name(uav)] = subprocess.Popen(
            self._command(self._dir / "scenario.json", uav), env=self._env(),
            start_new_session=True)

    def _restart(self, uav: int) -> None:
        """A scheduled restart: a new child, which joins as the next incarnation."""
        old = self.procs.get(self.process_name(uav))
        if old is not None:
            if old.poll() is None:  # a restart without a kill before it: the old one goes
                old.kill()
            old.wait()
        self._start_child(uav)

    async def start(self, session: Transport) -> None:
        self._dir = Path(tempfile.mkdtemp(prefix="swarm-uav-"))
        (self._dir / "scenario.json").write_text(
            json.dumps(self.scenario.model_dump(mode="json")), encoding="utf-8")
        self._session = session
        self._link = secured(session, self.signer, self.scenario, close_inner=False)
        self.injector = ProcessFaultInjector(
            self.schedule, self.run_id, self.procs, self._restart,
            max_bytes=self.scenario.network.max_message_bytes, process_name=self.process_name,
            uavs=self.uavs, name=injector_name(self.uavs))
        await self.injector.start(self._link)  # listening before any child joins
        for uav in self.uavs:
            self._start_child(uav)
        self._task = asyncio.create_task(self.injector.run(), name="uav-host-faults")

    def done(self) -> bool:
        """Every child has left and none of their faults is left to apply (a restart)."""
        if self._task is not None and self._task.done():
            return True  # the injector failed: nothing more will be applied
        return (all(p.poll() is not None for p in self.procs.values())
                and not (self.injector and self.injector.todo))

    def failures(self) -> list[str]:
        """The children that left with an error (not the scheduled kills): ``uav-3 (code 1)``."""
        killed = {f.uavs[0] for f in self.schedule.of_kind("kill")}
        out = []
        for uav in self.uavs:
            proc = self.procs.get(self.process_name(uav))
            code = None if proc is None else proc.poll()
            if code is None or code == 0 or (code == -signal.SIGKILL and uav in killed):
                continue
            out.append(f"{self.process_name(uav)} (code {code})")
        return out

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()  # and a child it stopped gets SIGCONT
            await asyncio.gather(self._task, return_exceptions=True)
            if not self._task.cancelled() and self._task.exception() is not None:
                print(f"error: the fault injector of this host failed: "
                      f"{self._task.exception()!r}", file=sys.stderr, flush=True)
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.terminate()  # agents.process: SIGTERM, its agents leave
        loop = asyncio.get_running_loop()
        deadline = loop.time() + CHILD_EXIT_TIMEOUT_S
        for proc in self.procs.values():
            while proc.poll() is None and loop.time() < deadline:
                await asyncio.sleep(0.05)
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        if self._link is not None and self._link is not self._session:
            await self._link.close()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
