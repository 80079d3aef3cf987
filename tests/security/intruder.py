"""An intruder on a run's Zenoh network: it has the transport (an endpoint to connect to)
but not the run key.

* :class:`Forger` -- the attack of issue 24: subscribes to ``swarm/*/uav/*/prediction``,
  and for every prediction of the victim UAV publishes, on the victim's key with the same
  tick, altered copies (sequence number and incarnation raised, every predicted state
  moved onto the target UAV's position), re-encoded with the project's own wire encoder
  (a prediction frame, as the agents send it), three ways -- bare, sealed with a key of
  its own, and spliced behind the genuine envelope -- plus a verbatim replay of the
  genuine message;
* :func:`flood` -- as many messages a second as it can (at least ``rate``) on one key:
  zeros (junk a receiver drops at its version byte) or, with ``envelope``, a well-formed
  envelope sealed with a key of its own (which costs a receiver one MAC each);
* ``python -m tests.security.intruder forge --connect E`` runs the :class:`Forger` as a
  client of the router at ``E`` until SIGTERM (prints ``subscribed``, then its counts);
* ``python -m tests.security.intruder flood --connect E --key K --seconds S [--rate R]
  [--envelope] [--progress FILE]``
  runs the flood in a process of its own (so it does not share the run's interpreter):
  it prints ``ready`` once started, connects as a client as soon as the router listens,
  floods and prints ``{"sent": n, "seconds": s}``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import IO

import numpy as np

from transport.auth import ENVELOPE_BYTES, AuthenticatedTransport, RunKey, Signer
from transport.base import Delivery, Transport
from transport.keys import sender_of
from transport.memory import MemoryBus, MemoryTransport
from transport.messages import (MessageRejected, PredictionMsg, StateRows, decode_frame,
                                encode, is_frame)


class Forger:
    """Forges the victim's predictions (module docstring) on ``transport``."""

    def __init__(self, transport: Transport, *, victim: int = 1, target: int = 2,
                 progress: IO[str] | None = None) -> None:
        """``progress``: a line ``<time.monotonic()> <rounds so far>`` after each round
        (flushed), so that an observer can tell how many it answered by a time of its own."""
        self.transport = transport
        self.progress = progress
        self.victim = victim
        self.target = target
        self.target_state: tuple[float, ...] | None = None
        self.rounds = 0  # genuine predictions of the victim answered with forgeries
        self.published = 0  # messages the forger put on the victim's key
        self._own: set[bytes] = set()  # digests of what it published (it hears itself)
        self._tasks: set[asyncio.Task[None]] = set()
        # the forger's own key: a well-formed envelope that fails the check
        self._sealer = AuthenticatedTransport(MemoryTransport(MemoryBus()), Signer(RunKey.generate()))

    async def start(self) -> None:
        await self.transport.subscribe("swarm/*/uav/*/prediction", self._on_prediction)

    def _on_prediction(self, d: Delivery) -> None:
        if hashlib.sha256(d.payload).digest() in self._own:
            return
        sender = sender_of(d.key)
        message = _prediction_of(d.payload, d.key)
        if message is None:
            return
        if sender == self.target:
            self.target_state = message.states[0]
            return
        if sender != self.victim or self.target_state is None:
            return
        rows = len(message.states)
        forged = message.model_copy(update={
            "seq": message.seq + 1000, "incarnation": message.incarnation + 5,
            "states": StateRows(np.tile(np.asarray(self.target_state), (rows, 1)))})
        text = encode(forged)
        copies = [
            text,  # bare: no envelope
            self._sealer.signer.seal(d.key, text, d.sent_tick),  # sealed with another key
            d.payload[:ENVELOPE_BYTES] + text,  # the genuine envelope, another payload
            d.payload,  # a replay, verbatim
        ]
        self.rounds += 1
        for payload in copies:
            self._own.add(hashlib.sha256(payload).digest())
            task = asyncio.get_running_loop().create_task(
                self.transport.publish(d.key, payload, sent_tick=d.sent_tick))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)
        self.published += len(copies)
        if self.progress is not None:
            self.progress.write(f"{time.monotonic():.6f} {self.rounds}\n")
            self.progress.flush()

    async def drain(self) -> None:
        await asyncio.gather(*self._tasks, return_exceptions=True)


def _prediction_of(payload: bytes, key: str) -> PredictionMsg | None:
    """The prediction a payload carries, sealed (behind an envelope) or bare, decoded with
    the project's own decoder (a frame, or the JSON form); None if it carries none."""
    for start in (ENVELOPE_BYTES, 0):
        body = payload[start:]
        try:
            if is_frame(body):
                return decode_frame(body, key)
            value = json.loads(body)
            if isinstance(value, dict) and value.get("kind") == "prediction":
                return PredictionMsg.model_validate(value)
        except (MessageRejected, ValueError):
            continue
    return None


async def flood(transport: Transport, key: str, seconds: float, *, rate: float,
                tick: int = 0, size: int = 200, envelope: bool = False,
                progress: IO[str] | None = None) -> int:
    """Publish ``rate`` messages a second on ``key`` for ``seconds`` (in bursts of 100,
    paced by the clock); each burst carries a sender tick one more than the last (so a
    per-tick bound is not enough by itself). ``size`` bytes of zeros, or with ``envelope``
    envelopes of that size sealed with a key of the flooder's own (the version, size and
    sender of a genuine one: only its tag fails), each with a counter of its own so that no
    two are the same bytes. With ``progress``, a line ``<time.monotonic()> <published so
    far>`` after each burst (flushed), so that an observer can tell how many went out in a
    window of its own. Returns the number published."""
    loop = asyncio.get_running_loop()
    payload = bytes(size)
    if envelope:
        payload = Signer(RunKey.generate()).seal(key, bytes(max(0, size - ENVELOPE_BYTES)), 0)
    head, tail = payload[:13], payload[21:]  # around an envelope's counter
    start = loop.time()
    end = start + seconds
    sent = 0
    while (now := loop.time()) < end:
        due = (now - start) * rate
        if sent >= due:
            await asyncio.sleep(min(0.005, (sent - due) / rate))
            continue
        for n in range(sent, sent + 100):
            if envelope:  # every one different (its counter), as a real attacker's can be
                payload = head + n.to_bytes(8, "big") + tail
            await transport.publish(key, payload, sent_tick=tick)
        sent += 100
        tick += 1
        if progress is not None:
            progress.write(f"{time.monotonic():.6f} {sent}\n")
            progress.flush()
    return sent


async def _flood_main(args: argparse.Namespace) -> None:
    from agents.hosts import open_client

    print("ready", flush=True)  # imported; connects as soon as the run's router listens
    session = await open_client(args.connect, 30.0)  # a client of the run's router
    try:
        await asyncio.sleep(args.delay)
        start = time.monotonic()
        with open(args.progress, "w") if args.progress else contextlib.nullcontext() as log:
            sent = await flood(session, args.key, args.seconds, rate=args.rate,
                               envelope=args.envelope, progress=log)
        print(json.dumps({"sent": sent, "seconds": time.monotonic() - start}), flush=True)
    finally:
        await session.close()


async def _forge_main(args: argparse.Namespace) -> None:
    from agents.hosts import open_client
    from agents.wiring import stop_on_signals

    stop = stop_on_signals()
    session = await open_client(args.connect, 30.0)
    try:
        with open(args.progress, "w") if args.progress else contextlib.nullcontext() as log:
            forger = Forger(session, victim=args.victim, target=args.target, progress=log)
            await forger.start()
            print("subscribed", flush=True)
            await stop.wait()
            await forger.drain()
        print(json.dumps({"rounds": forger.rounds, "published": forger.published}), flush=True)
    finally:
        await session.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.security.intruder")
    sub = p.add_subparsers(dest="attack", required=True)
    g = sub.add_parser("forge", help="the Forger until SIGTERM; prints its counts")
    g.add_argument("--connect", action="append", required=True)
    g.add_argument("--victim", type=int, default=1)
    g.add_argument("--target", type=int, default=2)
    g.add_argument("--progress", type=Path, help="file for a line per round: time, rounds")
    f = sub.add_parser("flood")
    f.add_argument("--connect", action="append", required=True)
    f.add_argument("--key", required=True)
    f.add_argument("--seconds", type=float, required=True)
    f.add_argument("--rate", type=float, default=12_000.0, help="messages a second")
    f.add_argument("--delay", type=float, default=0.0, help="wait before flooding, s")
    f.add_argument("--progress", type=Path, help="file for a line per burst: time, published")
    f.add_argument("--envelope", action="store_true",
                   help="well-formed envelopes under another key instead of zeros")
    args = p.parse_args(argv)
    asyncio.run(_forge_main(args) if args.attack == "forge" else _flood_main(args))
    return 0


if __name__ == "__main__":
    sys.exit(main())
