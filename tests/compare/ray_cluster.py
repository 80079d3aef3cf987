"""A real local Ray cluster for tests: ``ray start --head --block`` on free ports with a temp
dir of its own, so nothing else on the machine joins it by accident (``ray.init()`` without an
address looks in the default temp dir only) and its end touches nothing else: :meth:`close`
kills exactly the processes this cluster started (the ``ray start`` process's descendants,
its process group, and whatever names its temp dir), never ``ray stop``."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: how long ``ray start`` may take to write its address on a loaded machine, s
START_TIMEOUT_S = 90.0


class RayCannotStart(RuntimeError):
    """``ray start`` failed or wrote no address in time (the reason is the skip reason)."""


def free_ports(n: int) -> list[int]:
    """``n`` distinct TCP ports free on 127.0.0.1 right now (all bound at once, then freed)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _children() -> dict[int, list[int]]:
    """Every process's children, from ``/proc/<pid>/stat``."""
    kids: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[-1].split()[1])
        kids.setdefault(ppid, []).append(int(entry))
    return kids


def _group(pid: int) -> int | None:
    try:
        return os.getpgid(pid)
    except OSError:
        return None


def _names(pid: int, text: str) -> bool:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return text.encode() in f.read()
    except OSError:
        return False


class LocalRayCluster:
    """``num_cpus`` CPUs on this machine; :attr:`address` is its GCS address (``RAY_ADDRESS``)."""

    def __init__(self, num_cpus: int = 2) -> None:
        self.num_cpus = num_cpus
        # short: Ray's unix sockets live under it (a socket path has ~107 bytes)
        self.temp_dir = Path(tempfile.mkdtemp(prefix="sa-ray-", dir="/tmp"))
        self.log = self.temp_dir / "ray-start.log"
        self.proc: subprocess.Popen[bytes] | None = None
        self.address = ""
        self.token_file = self.temp_dir / "auth_token"
        #: what a driver of this cluster needs in its environment besides ``RAY_ADDRESS``
        self.env = {"RAY_AUTH_TOKEN_PATH": str(self.token_file)}

    def __enter__(self) -> LocalRayCluster:
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _start(self) -> None:
        ray = shutil.which("ray", path=os.path.dirname(sys.executable)) or shutil.which("ray")
        if ray is None:
            raise RayCannotStart("no 'ray' command next to this Python")
        # (no Ray client server: it needs the extra ray[client], and a sweep's driver joins
        # the GCS address)
        (gcs, node_manager, object_manager, agent, agent_grpc, metrics, env_agent,
         dashboard) = free_ports(8)
        cmd = [ray, "start", "--head", "--block", "--num-cpus", str(self.num_cpus),
               "--temp-dir", str(self.temp_dir), "--node-ip-address", "127.0.0.1",
               "--port", str(gcs), "--node-manager-port", str(node_manager),
               "--object-manager-port", str(object_manager),
               "--dashboard-agent-listen-port", str(agent),
               "--dashboard-agent-grpc-port", str(agent_grpc),
               "--metrics-export-port", str(metrics), "--runtime-env-agent-port", str(env_agent),
               "--include-dashboard", "false", "--dashboard-port", str(dashboard),
               "--disable-usage-stats"]
        env = dict(os.environ)
        env.pop("RAY_ADDRESS", None)
        # Ray 2.61 turns token authentication on by default, and `ray start` refuses to
        # start without a token: one of this cluster's own, which its drivers are given too
        # (:attr:`env`)
        self.token_file.write_text(secrets.token_hex(32))
        self.token_file.chmod(0o600)
        env.update(self.env)
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                         start_new_session=True)
        address_file = self.temp_dir / "ray_current_cluster"
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if address_file.exists() and address_file.read_text().strip():
                self.address = address_file.read_text().strip()
                return
            if self.proc.poll() is not None:
                raise RayCannotStart(f"ray start exited with code {self.proc.returncode}: "
                                     f"{self._log_tail()}")
            time.sleep(0.1)
        raise RayCannotStart(f"ray start wrote no address within {START_TIMEOUT_S:g} s: "
                             f"{self._log_tail()}")

    def _log_tail(self) -> str:
        try:
            return self.log.read_text(errors="replace")[-1500:]
        except OSError:
            return ""

    def pids(self) -> set[int]:
        """The live processes of this cluster: the ``ray start`` process, its descendants,
        its process group, and any process whose command line names the temp dir."""
        if self.proc is None:
            return set()
        root = self.proc.pid
        kids = _children()
        found: set[int] = set()
        todo = [root]
        while todo:
            pid = todo.pop()
            if pid in found:
                continue
            found.add(pid)
            todo.extend(kids.get(pid, []))
        for pids in kids.values():
            for pid in pids:
                if pid != os.getpid() and (_group(pid) == root or _names(pid, str(self.temp_dir))):
                    found.add(pid)
        return found

    def close(self) -> None:
        """Stop this cluster and only it (idempotent): SIGTERM to ``ray start`` (which stops
        what it started), then SIGKILL to whatever of :meth:`pids` is left; the temp dir goes."""
        if self.proc is not None:
            before = self.pids()
            if self.proc.poll() is None:
                self.proc.terminate()
                try:
                    self.proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    pass
            for pid in before | self.pids():
                if pid == os.getpid():
                    continue
                try:
                    os.kill(pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
            if self.proc.poll() is None:
                self.proc.wait(timeout=10)
            self.proc = None
        shutil.rmtree(self.temp_dir, ignore_errors=True)
