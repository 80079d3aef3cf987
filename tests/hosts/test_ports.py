"""Fixed ports: usable again at once after a run (the pre-check is no stricter than Zenoh's
own bind), and a port another program really holds is still a clear error."""

from __future__ import annotations

import random
import socket
import time
from pathlib import Path

import pytest

from tests.agents.conftest import EXAMPLE1, run_cli, summary_of
from tests.hosts.conftest import Procs
from transport.zenoh_transport import (
    ZenohTransport,
    consecutive_ports,
    free_tcp_port,
    loopback_endpoint,
    port_bindable,
)

pytestmark = pytest.mark.zenoh


def port_in_time_wait() -> int:
    """A port on 127.0.0.1 whose only socket is a closed connection in TIME_WAIT."""
    port = free_tcp_port()
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", port))
    server.listen()
    client = socket.create_connection(("127.0.0.1", port))
    conn, _ = server.accept()
    conn.close()  # the server side closes first: its end (on `port`) goes to TIME_WAIT
    time.sleep(0.05)
    client.close()
    server.close()
    return port


async def test_a_port_in_time_wait_is_free_for_the_check_and_for_zenoh() -> None:
    port = port_in_time_wait()
    plain = socket.socket()
    with pytest.raises(OSError):  # what the old check did: refused for about a minute
        plain.bind(("127.0.0.1", port))
    plain.close()
    assert port_bindable(port)
    assert consecutive_ports(port, 1) == [port]
    router = await ZenohTransport.open(listen=[loopback_endpoint(port)], mode="router")
    await router.close()


def test_a_listening_port_is_busy() -> None:
    holder = socket.socket()
    holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # even so
    holder.bind(("0.0.0.0", 0))
    holder.listen()
    try:
        assert not port_bindable(holder.getsockname()[1])
    finally:
        holder.close()


def fixed_base(count: int) -> int:
    """A base port below the ephemeral range (so no outgoing connection of another program
    takes one of the run's ports meanwhile) whose ``count`` ports are free now."""
    rng = random.Random()
    for _ in range(100):
        base = rng.randrange(20000, 32000)
        if all(port_bindable(p) for p in range(base, base + count)):
            return base
    pytest.fail("no free range of ports in 20000..32000")


def with_base_port(tmp_path: Path, base: int) -> Path:
    spec = tmp_path / "fixed.toml"
    text = EXAMPLE1.read_text(encoding="utf-8") + f"\n[transport]\nbase_port = {base}\n"
    spec.write_text(text, encoding="utf-8")
    return spec


@pytest.mark.multiprocess
@pytest.mark.parametrize("command", [["run", "--transport", "zenoh"], ["launch"]])
def test_the_same_fixed_ports_right_after_a_run(tmp_path: Path, command: list[str]) -> None:
    spec = with_base_port(tmp_path, fixed_base(5))
    for n in range(2):
        out = tmp_path / f"out{n}"
        r = run_cli([*command, str(spec), "--no-dashboard", "--duration", "5", "--out", str(out)],
                    timeout=120, cwd=tmp_path)
        assert r.returncode == 0, (n, r.stderr)
        assert summary_of(out).complete


@pytest.mark.multiprocess
def test_a_held_port_is_a_clear_error_for_launch_and_router(tmp_path: Path, procs: Procs) -> None:
    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen()
    port = holder.getsockname()[1]
    try:
        spec = with_base_port(tmp_path, port)
        out = tmp_path / "out"
        r = run_cli(["launch", str(spec), "--no-dashboard", "--duration", "5", "--out", str(out)],
                    timeout=60, cwd=tmp_path)
        assert r.returncode == 1
        assert "transport.base_port" in r.stderr and "in use" in r.stderr, r.stderr
        assert not out.exists()
        procs.start("router", ["router", "--listen", loopback_endpoint(port)])
        assert procs.wait("router", 30) == 1
        log = procs.log("router")
        assert f"--listen {loopback_endpoint(port)}" in log and "Traceback" not in log, log
    finally:
        holder.close()
