"""Joining a run: agent incarnations, the scenario hash check, and finding a run on the network.

A UAV agent on another host (``swarm-async uav``) does not start with the run: it asks.

1. It publishes a :class:`JoinMsg` on ``swarm/<run_id>/uav/<i>/join`` (again every 0.2 s
   until answered: the world may not be listening yet) with the hash of its scenario
   (:func:`scenario_hash`) and a nonce naming this process.
2. The world's :class:`JoinDesk` answers on ``swarm/<run_id>/world/welcome/<i>`` with a
   :class:`WelcomeMsg`: refused if the hash differs (counted in the summary as
   ``join_refused``, logged as a ``join_refused`` event), else accepted with the agent's
   **incarnation** (0 at its first join, one more at each later join of that UAV), the
   world's current tick and the freshest virtual target it knows.
3. The agent declares its liveliness token ``alive/uav-<i>`` (incarnation 0) or
   ``alive/uav-<i>-<n>``; the world counts it alive from then on (``agent_joined``, or
   ``agent_rejoined`` with the incarnation after a loss), sends it the current tick's state
   and waits for its answers. Controls and predictions carry the incarnation: the world
   ignores an older incarnation's controls, neighbours its predictions (a newer incarnation
   supersedes every older sequence number).

No asyncio objects live here beyond the two coroutines that talk to the transport; the
world and the agents stay unaware of the protocol's messages.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import socket
import time
from typing import TYPE_CHECKING, Literal

from pydantic import Field

from agents.roles import agent_role, parse_agent_role
from swarm_async.scenario import Scenario, once_per_scenario
from transport.base import Delivery, Subscription, Transport
from transport.keys import liveliness_key, run_id_of, run_prefix, uav_key
from transport.messages import MessageRejected, TargetInfo, Wire, decode, encode

if TYPE_CHECKING:
    from agents.world import World

__all__ = [
    "JoinDesk",
    "JoinError",
    "JoinMsg",
    "WelcomeMsg",
    "agent_role",
    "find_run",
    "parse_agent_role",
    "request_join",
    "scenario_hash",
]

#: how often a UAV repeats its join request until the world answers, s
JOIN_RETRY_S = 0.2
#: after the first run is found, how long to listen for others before choosing, s
FIND_GRACE_S = 1.0


@once_per_scenario  # every agent of a process asks it; at 1,000 UAVs the dump takes ms
def scenario_hash(scenario: Scenario) -> str:
    """SHA-256 (first 16 hex digits) of the validated scenario, command-line overrides
    applied, as canonical JSON: two hosts agree iff they fly the same scenario."""
    text = json.dumps(scenario.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


class JoinMsg(Wire):
    """UAV agent -> world: let UAV ``sender`` (this process, ``nonce``) join the run."""

    v: Literal[1] = 1
    kind: Literal["join"] = "join"
    run_id: str
    sender: int = Field(ge=1)
    nonce: str = Field(min_length=1, max_length=200)
    scenario_hash: str = Field(min_length=1, max_length=64)


class WelcomeMsg(Wire):
    """World -> UAV agent: the answer to a :class:`JoinMsg` with that ``nonce``."""

    v: Literal[1] = 1
    kind: Literal["welcome"] = "welcome"
    run_id: str
    uav: int = Field(ge=1)
    nonce: str
    accepted: bool
    incarnation: int = Field(default=0, ge=0)
    tick: int = Field(default=0, ge=0)
    target: TargetInfo | None = None
    reason: str | None = None


def join_key(run_id: str, uav: int) -> str:
    """``swarm/<run_id>/uav/<uav>/join``."""
    return uav_key(run_id, uav, "join")


def welcome_key(run_id: str, uav: int) -> str:
    """``swarm/<run_id>/world/welcome/<uav>``."""
    return f"{run_prefix(run_id)}/world/welcome/{int(uav)}"


class JoinError(RuntimeError):
    """This agent cannot join: no run, several runs, refused, or no answer in time."""


def process_nonce(uav: int) -> str:
    """Names one agent process: host, pid, UAV and a monotonic clock reading (no randomness)."""
    return f"{socket.gethostname()}-{os.getpid()}-{uav}-{time.monotonic_ns()}"


class JoinDesk:
    """The world side of the join protocol (see module docstring). ``start()`` subscribes on
    the world's transport; ``close()`` stops answering."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.expected_hash = scenario_hash(world.sc)
        self._answers: dict[str, WelcomeMsg] = {}  # nonce -> answer (join requests repeat)
        self._joins: dict[int, int] = {}  # uav -> joins accepted so far
        self._sub: Subscription | None = None

    async def start(self) -> None:
        self._sub = await self.world.transport.subscribe(
            f"{run_prefix(self.world.run_id)}/uav/*/join", self._on_join
        )

    def close(self) -> None:
        if self._sub is not None:
            self._sub.close()
            self._sub = None

    def _on_join(self, delivery: Delivery) -> None:
        w = self.world
        try:
            msg = decode(JoinMsg, delivery.payload, key=delivery.key, run_id=w.run_id,
                         max_bytes=w.sc.network.max_message_bytes)
        except MessageRejected as exc:
            w.telemetry.message_rejected(w.tick, exc.reason, delivery.key)
            return
        answer = self._answers.get(msg.nonce)
        if answer is None:
            answer = self._answer(msg)
            self._answers[msg.nonce] = answer
        asyncio.get_running_loop().create_task(
            w.transport.publish(welcome_key(w.run_id, msg.sender), encode(answer))
        )

    def _answer(self, msg: JoinMsg) -> WelcomeMsg:
        w = self.world
        reason = None
        if msg.sender not in w.records:
            reason = f"UAV {msg.sender} is not in scenario {w.sc.run.name!r} (ids {w.ids})"
        elif msg.scenario_hash != self.expected_hash:
            reason = (f"scenario hash {msg.scenario_hash} differs from the world's "
                      f"{self.expected_hash}: run every host with the same scenario file and "
                      f"the same --seed/--loss/--delay-ticks/--trigger/--clock/--duration options")
        if reason is not None:
            w.telemetry.join_refused += 1
            w.join_refusals.append(f"UAV {msg.sender}: {reason}")
            w.telemetry.event("join_refused", w.tick, uav=msg.sender,
                              scenario_hash=msg.scenario_hash, reason=reason)
            return WelcomeMsg(run_id=w.run_id, uav=msg.sender, nonce=msg.nonce, accepted=False,
                              tick=w.tick, reason=reason)
        # 0 for a UAV's first agent; one more than the world's newest for any later one
        # (also after agents the desk never saw, e.g. those `run` starts itself)
        seen = msg.sender in self._joins or w.records[msg.sender].ever_alive
        incarnation = w.incarnation[msg.sender] + 1 if seen else 0
        self._joins[msg.sender] = self._joins.get(msg.sender, 0) + 1
        # from now on only this incarnation's controls count (an older one may still run)
        w.incarnation[msg.sender] = incarnation
        w.admit(msg.sender, incarnation)
        return WelcomeMsg(run_id=w.run_id, uav=msg.sender, nonce=msg.nonce, accepted=True,
                          incarnation=incarnation, tick=w.tick, target=w.freshest_target())


async def request_join(transport: Transport, scenario: Scenario, uav: int, run_id: str, *,
                       timeout_s: float, nonce: str | None = None) -> WelcomeMsg:
    """Ask the world of ``run_id`` to let ``uav`` join; returns its accepted answer.

    Raises :class:`JoinError` if refused (the world's reason) or unanswered in ``timeout_s``.
    """
    nonce = nonce or process_nonce(uav)
    answer: asyncio.Future[WelcomeMsg] = asyncio.get_running_loop().create_future()

    def on_welcome(delivery: Delivery) -> None:
        try:
            msg = decode(WelcomeMsg, delivery.payload, key=delivery.key, run_id=run_id,
                         max_bytes=scenario.network.max_message_bytes)
        except MessageRejected:
            return
        if msg.nonce == nonce and msg.uav == uav and not answer.done():
            answer.set_result(msg)

    sub = await transport.subscribe(welcome_key(run_id, uav), on_welcome)
    request = encode(JoinMsg(run_id=run_id, sender=uav, nonce=nonce,
                             scenario_hash=scenario_hash(scenario)))
    try:
        async with asyncio.timeout(timeout_s):
            while not answer.done():
                await transport.publish(join_key(run_id, uav), request)
                await asyncio.wait({answer}, timeout=JOIN_RETRY_S)
    except TimeoutError:
        raise JoinError(f"UAV {uav}: no world of run {run_id!r} answered within "
                        f"{timeout_s:g} s (--startup-timeout)") from None
    finally:
        sub.close()
    msg = answer.result()
    if not msg.accepted:
        raise JoinError(f"UAV {uav}: the world of run {run_id!r} refused it: {msg.reason}")
    return msg


async def find_run(transport: Transport, scenario: Scenario, *, timeout_s: float,
                   grace_s: float = FIND_GRACE_S) -> str:
    """The run id of the one world of ``scenario`` (by run name) live on the network.

    Listens to world liveliness tokens; once one is seen, ``grace_s`` more for others.
    Raises :class:`JoinError` if none is found in ``timeout_s`` or several are."""
    name = scenario.run.name
    found: set[str] = set()
    changed = asyncio.Event()

    def on_world(key: str, alive: bool) -> None:
        run_id = run_id_of(key)
        if run_id is None or not run_id.startswith(f"{name}-"):
            return
        if alive:
            found.add(run_id)
        else:
            found.discard(run_id)
        changed.set()

    sub = await transport.subscribe_liveliness("swarm/*/alive/world", on_world)
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    try:
        while not found:
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise JoinError(f"no run of scenario {name!r} found within {timeout_s:g} s "
                                f"(is its world started and connected to the same router?)")
            changed.clear()
            try:
                await asyncio.wait_for(changed.wait(), remaining)
            except TimeoutError:
                pass
        await asyncio.sleep(grace_s)
    finally:
        sub.close()
    if len(found) != 1:
        raise JoinError(f"{len(found)} runs of scenario {name!r} on the network "
                        f"({', '.join(sorted(found))}): choose one with --run-id")
    return found.pop()


def world_token_key(run_id: str) -> str:
    """``swarm/<run_id>/alive/world``: the world's liveliness token (how runs are found)."""
    return liveliness_key(run_id, "world")
