"""The Zenoh security recipes of docs/security.md, as written in docs/zenoh/: mutual TLS
(certificates from docs/zenoh/make_certs.sh) and user/password logins with an access-control
list at the router. Each recipe file is used as it is, its relative ``certs/`` paths made
absolute for the test's folder."""

from __future__ import annotations

import asyncio
import shutil
import subprocess
from pathlib import Path

import pytest

from agents.hosts import RouterUnreachable, open_client, serve_uavs, serve_world
from agents.runner import run_single_process
from tests.agents.conftest import EXAMPLE1, ROOT, example1
from tests.security.conftest import FLIGHT_S
from tests.agents.test_zenoh_runs import free_port_range, with_base_port
from transport.auth import RunKey, Signer
from transport.base import Delivery
from transport.keys import prediction_key
from transport.zenoh_transport import ZenohTransport, free_tcp_port, read_zenoh_config

pytestmark = pytest.mark.zenoh

RECIPES = ROOT / "docs" / "zenoh"


def recipe(name: str, folder: Path, **replace: str) -> str:
    """The recipe file ``name`` with ``certs/`` under ``folder`` (and ``replace`` applied),
    written to ``folder`` and read back the way ``--zenoh-config`` reads it."""
    text = (RECIPES / name).read_text(encoding="utf-8").replace('"certs/', f'"{folder}/certs/')
    for old, new in replace.items():
        text = text.replace(old, new)
    path = folder / f"{len(list(folder.glob('*.json5')))}-{name}"
    path.write_text(text, encoding="utf-8")
    return read_zenoh_config(path)


def make_certs(folder: Path, *names: str) -> None:
    if shutil.which("openssl") is None:
        pytest.skip("the TLS recipe needs the openssl command line")
    subprocess.run(["bash", str(RECIPES / "make_certs.sh"), str(folder), *names], check=True,
                   timeout=60)


async def heard(listener: ZenohTransport, speaker: ZenohTransport, key: str) -> bool:
    """Does a put of ``speaker`` on ``key`` reach ``listener`` (probing for 1 s)?"""
    got: list[Delivery] = []
    sub = await listener.subscribe(key, got.append)
    try:
        for _ in range(50):
            await speaker.publish(key, b"probe")
            await asyncio.sleep(0.02)
            if got:
                return True
        return False
    finally:
        sub.close()


async def test_mutual_tls_recipe_refuses_a_session_without_the_run_certificate(
        tmp_path: Path) -> None:
    make_certs(tmp_path / "certs", "node")
    make_certs(tmp_path / "other", "node")  # another authority's certificate
    tls = recipe("tls.json5", tmp_path)
    foreign = tls.replace(f"{tmp_path}/certs/", f"{tmp_path}/other/")
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    async with asyncio.timeout(60):
        router = await ZenohTransport.open(listen=[endpoint], mode="router", base_config=tls)
        try:
            member = await open_client([endpoint], 5.0, zenoh_config=tls)
            assert await heard(router, member, "swarm/r/uav/1/prediction")
            await member.close()
            for config in (None, foreign):  # no certificate at all; one of another CA
                with pytest.raises(RouterUnreachable):
                    await open_client([endpoint], 1.0, zenoh_config=config)
            with pytest.raises(RouterUnreachable):  # plain TCP to a TLS listener
                await open_client([endpoint.replace("tls/", "tcp/")], 1.0)
        finally:
            await router.close()


async def test_a_zenoh_run_over_mutual_tls_flies_as_in_memory(
        tmp_path: Path, clean_flight: Path) -> None:
    make_certs(tmp_path / "certs", "node")
    tls = recipe("tls.json5", tmp_path)
    sc = with_base_port(example1(transport="zenoh", duration_s=FLIGHT_S),
                        free_port_range(len(example1().uav_ids) + 1))
    listening: list[bool] = []

    async def probe() -> None:  # while it flies, its router takes no plain TCP client
        await asyncio.sleep(0.3)
        try:
            await open_client([f"tcp/127.0.0.1:{sc.transport.base_port}"], 0.3)
        except RouterUnreachable:
            listening.append(False)
        else:
            listening.append(True)

    async with asyncio.timeout(120):
        prober = asyncio.create_task(probe())
        over_tls = await run_single_process(sc, tmp_path / "tls", EXAMPLE1, zenoh_config=tls)
        await prober
    assert not over_tls.interrupted and listening == [False]
    assert (tmp_path / "tls" / "trajectory.csv").read_bytes() == (
        clean_flight / "trajectory.csv").read_bytes()


def logins(folder: Path) -> dict[str, str]:
    """users.txt for the router, and each participant's login recipe."""
    (folder / "certs").mkdir(exist_ok=True)
    names = ["world", "uav-1", "uav-2", "uav-3"]
    users = folder / "certs" / "users.txt"
    users.write_text("".join(f"{n}:{n}-secret\n" for n in names), encoding="utf-8")
    users.chmod(0o600)
    return {n: recipe("login-uav-1.json5", folder, **{"uav-1": n}) for n in names}


async def test_access_control_recipe_lets_each_login_publish_only_its_own_keys(
        tmp_path: Path, clean_flight: Path) -> None:
    """Router, world and three UAVs (one client session each, in this process) with the
    login recipes; an intruder logged in as UAV 2 (it has the transport and a login, not
    the run key) publishes on UAV 1's key: the router drops it, so no agent even sees it.
    A wrong password cannot connect."""
    login = logins(tmp_path)
    router_config = recipe("acl-router.json5", tmp_path)
    sc = example1(transport="zenoh", duration_s=FLIGHT_S)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    signer = Signer(RunKey.generate())
    run_id = "acl-run"
    async with asyncio.timeout(120):
        router = await ZenohTransport.open(listen=[endpoint], mode="router",
                                           base_config=router_config)
        sessions = {n: await open_client([endpoint], 5.0, zenoh_config=c)
                    for n, c in login.items()}
        intruder = await open_client([endpoint], 5.0, zenoh_config=login["uav-2"])
        try:
            with pytest.raises(RouterUnreachable):
                await open_client([endpoint], 1.0, zenoh_config=login["uav-3"].replace(
                    "uav-3-secret", "guess"))
            assert await heard(router, intruder, prediction_key(run_id, 2))
            assert not await heard(router, intruder, prediction_key(run_id, 1))
            forging = asyncio.create_task(_publish_forever(intruder, prediction_key(run_id, 1)))
            world = asyncio.create_task(serve_world(
                sc, sessions["world"], tmp_path / "acl", run_id=run_id, signer=signer,
                startup_timeout_s=30))
            uavs = [asyncio.create_task(serve_uavs(sc, [i], sessions[f"uav-{i}"], run_id=run_id,
                                                   signer=signer, startup_timeout_s=30))
                    for i in sc.uav_ids]
            summary = await world
            await asyncio.gather(*uavs)
            forging.cancel()
        finally:
            for s in (*sessions.values(), intruder, router):
                await s.close()
    assert summary.complete
    # the clean flight, and not one forged message reached an agent
    assert (tmp_path / "acl" / "trajectory.csv").read_bytes() == (
        clean_flight / "trajectory.csv").read_bytes()
    assert {u.messages.rejected for u in summary.uavs.values()} == {0}


async def _publish_forever(transport: ZenohTransport, key: str) -> None:
    tick = 0
    while True:
        await transport.publish(key, b'{"kind": "prediction"}', sent_tick=tick)
        tick += 1
        await asyncio.sleep(0.005)
