"""Network namespaces as hosts, for tests and the multi-host benchmark.

:class:`NamespaceHosts` makes ``count`` namespaces ("hosts") and one more holding a bridge
(the "switch"); each host gets one veth whose other end is on the bridge, and an address
``10.99.0.<k+1>/24`` assigned inside its own namespace only. Nothing is added to the
calling namespace (the veth pairs are created directly inside the namespaces), so traffic
stays among them. :meth:`close` kills every process started on the hosts and deletes the
namespaces; use it as a context manager so that happens whatever fails.
"""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Sequence
from pathlib import Path

SUBNET = "10.99.0"


def _ip(*args: str) -> None:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        raise NamespaceError(f"ip {' '.join(args)}: {r.stderr.strip() or r.returncode}")


class NamespaceError(RuntimeError):
    """A namespace, veth or address could not be set up."""


def namespaces_unavailable() -> str | None:
    """Why namespace hosts cannot be made here (a skip reason), or None if they can."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    name = f"sa-probe-{os.getpid()}"
    try:
        _ip("netns", "add", name)
    except (NamespaceError, FileNotFoundError, subprocess.TimeoutExpired) as exc:
        return f"'ip netns add' does not work here: {exc}"
    try:
        _ip("netns", "del", name)
    except NamespaceError:
        pass
    return None


class NamespaceHosts:
    """``count`` namespace hosts on one bridge (see module docstring)."""

    def __init__(self, count: int, tag: str | None = None) -> None:
        self.tag = tag or f"{os.getpid() % 100000}"
        self.switch = f"sa{self.tag}-sw"
        self.hosts = [f"sa{self.tag}-h{k}" for k in range(count)]
        self.procs: list[subprocess.Popen] = []
        self._made: list[str] = []

    def address(self, k: int) -> str:
        """Host ``k``'s address (assigned inside its namespace only)."""
        return f"{SUBNET}.{k + 1}"

    def __enter__(self) -> NamespaceHosts:
        try:
            self._setup()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _setup(self) -> None:
        for ns in (self.switch, *self.hosts):
            _ip("netns", "add", ns)
            self._made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.switch, "link", "set", "br0", "up")
        for k, ns in enumerate(self.hosts):
            # created directly inside the two namespaces: nothing appears in ours
            _ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", f"p{k}",
                "netns", self.switch)
            _ip("-n", self.switch, "link", "set", f"p{k}", "master", "br0", "up")
            _ip("-n", ns, "addr", "add", f"{self.address(k)}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")

    def popen(self, k: int, cmd: Sequence[str], *, log: Path, env: dict[str, str] | None = None,
              cwd: Path | None = None) -> subprocess.Popen:
        """Start ``cmd`` on host ``k`` (``ip netns exec``), output to ``log``."""
        with open(log, "w", encoding="utf-8") as f:
            proc = subprocess.Popen(["ip", "netns", "exec", self.hosts[k], *cmd], stdout=f,
                                    stderr=subprocess.STDOUT, env=env, cwd=cwd,
                                    start_new_session=True)
        self.procs.append(proc)
        return proc

    def close(self) -> None:
        """Kill every process started here, then delete the namespaces. Idempotent."""
        for proc in self.procs:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        self.procs.clear()
        for ns in reversed(self._made):
            # a process still inside (started by someone else) would keep the namespace:
            # kill whatever 'ip netns pids' lists before deleting
            r = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True)
            for pid in r.stdout.split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        self._made.clear()
