"""AuthenticatedTransport: sealed payloads pass; forged, altered, replayed, implausible and
flooding ones are dropped and counted by reason; the run key's handling."""

from __future__ import annotations

import asyncio
import hmac
import os
import time
from pathlib import Path

import pytest

from transport import auth
from transport import Delivery, MemoryBus, MemoryTransport, prediction_key, world_state_key
from transport.auth import (
    ENVELOPE_BYTES,
    MAX_EPOCH_AHEAD_NS,
    RUN_KEY_ENV,
    AuthenticatedTransport,
    RunKey,
    RunKeyError,
    Signer,
    load_run_key,
)

RUN = "auth"
KEY = prediction_key(RUN, 1)


async def drain() -> None:
    for _ in range(3):
        await asyncio.sleep(0)


class Rig:
    """A raw tap, an authenticated sender and an authenticated receiver on one memory bus."""

    def __init__(self, run_key: RunKey | None = None) -> None:
        self.bus = MemoryBus()
        self.key = run_key or RunKey.generate()
        self.raw = MemoryTransport(self.bus)
        self.sender = AuthenticatedTransport(MemoryTransport(self.bus), Signer(self.key))
        self.receiver = AuthenticatedTransport(MemoryTransport(self.bus), Signer(self.key),
                                               max_payload_bytes=1000)
        self.got: list[Delivery] = []
        self.wire: list[Delivery] = []

    async def start(self, key_expr: str = KEY) -> None:
        await self.receiver.subscribe(key_expr, self.got.append)
        await self.raw.subscribe(key_expr, self.wire.append)

    async def close(self) -> None:
        for t in (self.raw, self.sender, self.receiver):
            await t.close()


async def test_sealed_messages_arrive_bare_with_their_tick() -> None:
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start()
        for tick in range(3):
            await rig.sender.publish(KEY, f"m{tick}".encode(), sent_tick=tick)
        await drain()
        assert [(d.payload, d.sent_tick) for d in rig.got] == [(b"m0", 0), (b"m1", 1), (b"m2", 2)]
        assert all(len(d.payload) == ENVELOPE_BYTES + 2 for d in rig.wire)  # sealed on the bus
        assert rig.receiver.rejected_counts() == {}
        await rig.close()


async def test_forged_and_altered_messages_are_unauthenticated() -> None:
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start()
        await rig.sender.publish(KEY, b"genuine", sent_tick=5)
        await drain()
        sealed = rig.wire[0].payload
        intruder = AuthenticatedTransport(MemoryTransport(rig.bus), Signer(RunKey.generate()))
        await intruder.publish(KEY, b"forged with another key", sent_tick=6)
        await rig.raw.publish(KEY, b"plain bytes, no envelope at all", sent_tick=6)
        await rig.raw.publish(KEY, b"short", sent_tick=6)
        altered = bytearray(sealed)
        altered[-1] ^= 1  # one payload bit
        await rig.raw.publish(KEY, bytes(altered), sent_tick=5)
        await rig.raw.publish(KEY, sealed, sent_tick=6)  # the tick moved
        await rig.raw.publish(prediction_key(RUN, 2), sealed, sent_tick=5)  # another key
        await rig.raw.publish(KEY, b"\x03" + sealed[1:], sent_tick=5)  # another version
        # version 1 (HMAC-SHA256 tag), made correctly with the run key: no longer accepted
        head = auth._HEAD.pack(1, 1, rig.sender.signer.epoch, 2)
        v1_tag = hmac.digest(rig.key.secret, b"".join((
            b"swarm-async/auth/v1\x00" + KEY.encode() + b"\x00", head, auth._tick_bytes(6),
            b"old")), "sha256")
        await rig.raw.publish(KEY, head + v1_tag + b"old", sent_tick=6)
        await drain()
        assert [d.payload for d in rig.got] == [b"genuine"]
        assert rig.receiver.rejected_counts() == {"unauthenticated": 7}
        await intruder.close()
        await rig.close()


async def test_receivers_sharing_a_signer_verify_a_message_once() -> None:
    """Two receivers of one process (one Signer) hear the same messages: one MAC each, right
    or wrong, and each still checks freshness and counts its own rejections."""
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start()
        second = AuthenticatedTransport(MemoryTransport(rig.bus), rig.receiver.signer)
        got2: list[Delivery] = []
        await second.subscribe(KEY, got2.append)
        macs = 0
        original = auth._mac

        def counting(secret: bytes, message: bytes) -> bytes:
            nonlocal macs
            macs += 1
            return original(secret, message)

        auth._mac = counting
        try:
            for tick in range(3):
                await rig.sender.publish(KEY, f"m{tick}".encode(), sent_tick=tick)
            await drain()
            sealed = rig.wire[0].payload
            await rig.raw.publish(KEY, sealed, sent_tick=0)  # a replay: no MAC, still a replay
            await rig.raw.publish(KEY, sealed[:-1] + b"X", sent_tick=0)  # altered: a MAC each
            await drain()
        finally:
            auth._mac = original
        assert macs == 3 + 3 + 1  # 3 seals, 3 messages verified once, the altered copy once
        assert [d.payload for d in rig.got] == [d.payload for d in got2] == [b"m0", b"m1", b"m2"]
        for t in (rig.receiver, second):
            assert t.rejected_counts() == {"replay": 1, "unauthenticated": 1}
        await second.close()
        await rig.close()


async def test_replays_are_rejected_and_a_newer_epoch_supersedes() -> None:
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start()
        for tick in range(3):
            await rig.sender.publish(KEY, f"m{tick}".encode(), sent_tick=tick)
        await drain()
        recorded = list(rig.wire)
        for d in recorded:  # played again, in order, with their own ticks
            await rig.raw.publish(KEY, d.payload, sent_tick=d.sent_tick)
        restarted = AuthenticatedTransport(MemoryTransport(rig.bus), Signer(rig.key))
        assert restarted.signer.epoch > rig.sender.signer.epoch
        await restarted.publish(KEY, b"after restart", sent_tick=3)
        await rig.sender.publish(KEY, b"old epoch, new counter", sent_tick=4)
        await drain()
        assert [d.payload for d in rig.got] == [b"m0", b"m1", b"m2", b"after restart"]
        assert rig.receiver.rejected_counts() == {"replay": 4}
        await restarted.close()
        await rig.close()


async def test_implausible_epoch_and_counter_jumps() -> None:
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start()
        future = AuthenticatedTransport(MemoryTransport(rig.bus), Signer(
            rig.key, epoch=time.time_ns() + 2 * MAX_EPOCH_AHEAD_NS))
        await future.publish(KEY, b"from the future", sent_tick=0)
        await rig.sender.publish(KEY, b"ok", sent_tick=0)
        rig.sender.signer._counters[KEY] += 1 << 30  # a counter leap of 2**30 messages
        await rig.sender.publish(KEY, b"leap", sent_tick=1)
        await drain()
        assert [d.payload for d in rig.got] == [b"ok"]
        assert rig.receiver.rejected_counts() == {"implausible": 2}
        await future.close()
        await rig.close()


async def test_sender_must_be_the_uav_of_the_key() -> None:
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start(f"swarm/{RUN}/**")
        signer = rig.sender.signer
        sealed = signer.seal(world_state_key(RUN, 1), b"x", 0)  # sender 0 (world)
        # a valid tag over the UAV 1 key, with the world's sender id in the header
        head = auth._HEAD.pack(auth.VERSION, 0, signer.epoch, 11)
        tag = auth._mac(rig.key.secret, b"".join(
            (signer.prefix(KEY), head, auth._tick_bytes(0), b"x")))
        await rig.raw.publish(KEY, head + tag + b"x", sent_tick=0)
        await rig.raw.publish(world_state_key(RUN, 1), sealed, sent_tick=0)
        await drain()
        assert [(d.key, d.payload) for d in rig.got] == [(world_state_key(RUN, 1), b"x")]
        assert rig.receiver.rejected_counts() == {"sender-mismatch": 1}
        await rig.close()


async def test_rate_per_key_and_tick_and_untimed_per_second() -> None:
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start(f"swarm/{RUN}/**")
        for _ in range(20):
            await rig.sender.publish(KEY, b"flood", sent_tick=7)
        await rig.sender.publish(KEY, b"next tick", sent_tick=8)
        await rig.sender.publish(KEY, b"old tick", sent_tick=3)  # counts against tick 8
        other = prediction_key(RUN, 2)
        await rig.sender.publish(other, b"another sender", sent_tick=7)
        for _ in range(60):
            await rig.sender.publish(world_state_key(RUN, 9), b"untimed")
        await drain()
        per_key = {}
        for d in rig.got:
            per_key[d.key] = per_key.get(d.key, 0) + 1
        limit = rig.receiver.max_per_tick
        assert per_key[KEY] == limit + 2
        assert per_key[other] == 1
        untimed = per_key[world_state_key(RUN, 9)]
        # 50 per second of this host's clock; the loop may straddle one second boundary
        assert rig.receiver.max_untimed_per_s <= untimed <= 2 * rig.receiver.max_untimed_per_s
        assert rig.receiver.rejected_counts() == {"rate": 20 - limit + 60 - untimed}
        await rig.close()


async def test_oversized_payloads_are_dropped_before_the_mac() -> None:
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start()
        await rig.sender.publish(KEY, b"x" * 1001, sent_tick=0)
        await rig.sender.publish(KEY, b"x" * 1000, sent_tick=0)
        await drain()
        assert [len(d.payload) for d in rig.got] == [1000]
        assert rig.receiver.rejected_counts() == {"oversized": 1}
        await rig.close()


def test_run_key_file_env_and_repr(tmp_path: Path) -> None:
    key = RunKey.generate()
    assert key.hex() not in repr(key)
    path = key.write(tmp_path / "run.key")
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert load_run_key(path) == key
    with pytest.raises(FileExistsError):
        key.write(path)  # never overwrites a key
    os.chmod(path, 0o644)
    with pytest.raises(RunKeyError, match="readable by others"):
        load_run_key(path)
    with pytest.raises(RunKeyError, match="missing.key"):
        load_run_key(tmp_path / "missing.key")
    assert load_run_key(env={RUN_KEY_ENV: key.hex()}) == key
    assert load_run_key(env={}) is None
    with pytest.raises(RunKeyError, match=RUN_KEY_ENV):
        load_run_key(env={RUN_KEY_ENV: "abc"})
    with pytest.raises(RunKeyError, match="hexadecimal"):
        load_run_key(env={RUN_KEY_ENV: "zz" * 32})


async def test_two_subscriptions_each_get_every_message_once() -> None:
    async with asyncio.timeout(5):
        rig = Rig()
        await rig.start()
        second: list[Delivery] = []
        await rig.receiver.subscribe(KEY, second.append)
        for tick in range(3):
            await rig.sender.publish(KEY, b"m", sent_tick=tick)
        await drain()
        assert len(rig.got) == len(second) == 3
        assert rig.receiver.rejected_counts() == {}
        await rig.close()


@pytest.mark.zenoh
async def test_over_zenoh_forgeries_are_screened_off_the_loop() -> None:
    """Over real Zenoh sessions the size, version and tag checks run on Zenoh's thread: junk
    and well-formed envelopes under another key are counted and never scheduled on the
    loop."""
    from transport.zenoh_transport import ZenohTransport, free_tcp_port, loopback_endpoint

    async with asyncio.timeout(20):
        endpoint = loopback_endpoint(free_tcp_port())
        run_key = RunKey.generate()
        listener = await ZenohTransport.open(listen=[endpoint])
        raw = await ZenohTransport.open(connect=[endpoint])
        receiver = AuthenticatedTransport(listener, Signer(run_key), max_payload_bytes=1000)
        sender = AuthenticatedTransport(raw, Signer(run_key), close_inner=False)
        other = Signer(RunKey.generate())
        got: list[Delivery] = []
        tagged: list[bytes] = []  # what reached the MAC
        screen_tag = receiver.screen_tag

        def counting_tag(key: str, data: bytes, sent_tick: int | None) -> bool:
            tagged.append(data)
            return screen_tag(key, data, sent_tick)

        receiver.screen_tag = counting_tag  # type: ignore[method-assign]
        await receiver.subscribe(KEY, got.append)
        loop = asyncio.get_running_loop()
        scheduled = 0
        original = loop.call_soon_threadsafe

        def counting(*args, **kwargs):  # type: ignore[no-untyped-def]
            nonlocal scheduled
            scheduled += 1
            return original(*args, **kwargs)

        while not got:  # until the subscription has reached the sender's side
            await sender.publish(KEY, b"probe", sent_tick=0)
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.1)
        got.clear()
        loop.call_soon_threadsafe = counting  # type: ignore[method-assign]
        try:
            for tick in range(100):
                await raw.publish(KEY, b"x" * 100, sent_tick=tick)
            for tick in range(100):
                await raw.publish(KEY, other.seal(KEY, b"x" * 100, tick), sent_tick=tick)
            await sender.publish(KEY, b"genuine", sent_tick=1000)
            while not got:
                await asyncio.sleep(0.01)
        finally:
            loop.call_soon_threadsafe = original  # type: ignore[method-assign]
        assert [d.payload for d in got] == [b"genuine"]
        assert receiver.rejected_counts() == {"unauthenticated": 200}
        # cheapest first: the junk stopped at its version byte, no MAC computed over it
        assert not any(data.startswith(b"x") for data in tagged)
        assert sum(data.endswith(b"x" * 100) for data in tagged) == 100
        assert scheduled <= 2  # the genuine message (and maybe a late probe), no forgery
        await sender.close()
        await raw.close()
        await receiver.close()
