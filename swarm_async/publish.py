"""Event-triggered communication: when a UAV publishes its prediction (``network.publish``).

Pure computation on small frozen dataclasses; the agent (agents/uav.py) fills them in each
tick and sends what :func:`decide_publish` says.

``every_tick``: a prediction at every tick (re-rolled from the measured state along the
stored plan), as the time-triggered paper scheme does.

``on_event``: a prediction only when what the neighbours hold of this UAV has changed — one
of :data:`PUBLISH_REASONS` — else a small heartbeat ("alive, prediction ``seq`` still holds")
once ``heartbeat_ticks`` have passed since this UAV's last prediction or heartbeat, else
nothing. Two more kinds exist only to keep the protocol and the lockstep clock exact:

* ``request``: this UAV holds an outdated prediction of a neighbour (that neighbour's
  heartbeat named a newer ``seq``: the event message was lost) and has nothing else to send
  this tick; its requests otherwise ride on the prediction or heartbeat it sends. The
  neighbour answers at its next tick with a fresh prediction (reason ``request``).
* ``marker``: with the ``lockstep`` clock, a tick with nothing to send still sends a tiny
  "nothing new" marker, so that every UAV sends exactly one message per tick and a lockstep
  neighbour knows when to stop waiting (agents/uav.py ``_await_neighbours``). It carries no
  information the control uses and is counted apart; the ``realtime`` clock sends none.

A receiver uses a prediction kept alive by heartbeats like any other: aligned by its age,
extrapolated at constant speed and heading past its last state. That is what the sender
flies too: past its stored plan it applies zero control (``StoredPlan.remaining_controls``
pads with zeros), i.e. constant speed and heading; and the ``drift`` reason re-publishes as
soon as the measured state leaves the published prediction by more than ``drift_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from swarm_async.controller import NeighbourPrediction
from swarm_async.triggers import state_error

Array = NDArray[np.float64]

PublishMode = Literal["every_tick", "on_event"]
MessageKind = Literal["prediction", "heartbeat", "request", "marker", "none"]

PUBLISH_REASONS: dict[str, str] = {
    "every_tick": "network.publish = every_tick: a prediction at every tick",
    "first": "nothing published yet",
    "solved": "this UAV re-solved its FHOCP (a new plan)",
    "drift": "measured state farther than publish_drift_m from the last published prediction",
    "role": "tracker role changed",
    "lease": "lease messages to piggyback, or a lease of this UAV started, ended, was "
             "acknowledged, confirmed, abandoned, aborted or revoked",
    "obstacles": "obstacle knowledge changed",
    "target": "tracker: its virtual target left the last published one (propagated) by "
              "more than publish_drift_m",
    "request": "a neighbour asked for the current prediction (it lost the last one)",
}


@dataclass(frozen=True)
class PublishConfig:
    """``network.publish`` settings plus E2's state-error weights (the drift measure)."""

    mode: PublishMode
    drift_m: float  # m, E2's weighted state error
    heartbeat_ticks: int
    speed_weight_s: float = 1.0
    heading_weight_m: float = 25.0
    sync_markers: bool = True  # lockstep clock: one message per tick (marker if nothing else)
    ts: float = 0.5  # s, to propagate the published target


@dataclass(frozen=True)
class LastPublished:
    """What the neighbours hold of this UAV: its last published prediction and when it
    last sent a prediction or heartbeat."""

    seq: int
    tick: int  # first tick of the prediction
    states: Array  # (Np + 1, 4), ticks tick .. tick + Np
    tracker: bool
    obstacles: frozenset[int]
    lease_state: tuple[object, ...]
    target_s: float  # m, the target it published, valid at target_tick
    target_speed: float  # m/s
    target_tick: int
    last_message_tick: int  # last tick a prediction or heartbeat went out


@dataclass(frozen=True)
class PublishInputs:
    """What this UAV knows at ``tick`` after its decision."""

    tick: int
    solved: bool
    state: Array  # (4,) measured
    tracker: bool
    obstacles: frozenset[int]
    lease_state: tuple[object, ...]
    lease_messages: bool  # offers / acks / confirms / aborts to piggyback this tick
    target_s: float  # m, the target this UAV would publish now, valid at target_tick
    target_tick: int
    requested: bool = False  # a neighbour asked for the current prediction
    has_requests: bool = False  # this UAV has requests of its own to send


@dataclass(frozen=True)
class PublishDecision:
    kind: MessageKind
    reasons: tuple[str, ...] = ()


def drift(inputs: PublishInputs, last: LastPublished, cfg: PublishConfig) -> float:
    """E2's weighted state error, m, between the measured state and the last published
    prediction aligned by its age (extrapolated past its end, as a receiver does)."""
    held = NeighbourPrediction(0, last.tick, last.states)
    predicted = held.states_at(np.array([inputs.tick]), cfg.ts)[0]
    return state_error(inputs.state, predicted, cfg.speed_weight_s, cfg.heading_weight_m)


def target_drift(inputs: PublishInputs, last: LastPublished, cfg: PublishConfig) -> float:
    """|s - s_published propagated|, m, of the virtual target at ``inputs.target_tick``."""
    propagated = last.target_s + last.target_speed * (inputs.target_tick - last.target_tick) * cfg.ts
    return abs(inputs.target_s - propagated)


def publish_reasons(
    inputs: PublishInputs, last: LastPublished | None, cfg: PublishConfig
) -> tuple[str, ...]:
    """Every reason (keys of :data:`PUBLISH_REASONS`) to publish a prediction now."""
    if cfg.mode == "every_tick":
        return ("every_tick",)
    if last is None:
        return ("first",)
    reasons = []
    if inputs.solved:
        reasons.append("solved")
    if drift(inputs, last, cfg) > cfg.drift_m:
        reasons.append("drift")
    if inputs.tracker != last.tracker:
        reasons.append("role")
    if inputs.lease_messages or inputs.lease_state != last.lease_state:
        reasons.append("lease")
    if inputs.obstacles != last.obstacles:
        reasons.append("obstacles")
    if inputs.tracker and target_drift(inputs, last, cfg) > cfg.drift_m:
        reasons.append("target")
    if inputs.requested:
        reasons.append("request")
    return tuple(reasons)


def decide_publish(
    inputs: PublishInputs, last: LastPublished | None, cfg: PublishConfig
) -> PublishDecision:
    """What this UAV sends at ``inputs.tick`` (see the module docstring)."""
    reasons = publish_reasons(inputs, last, cfg)
    if reasons:
        return PublishDecision("prediction", reasons)
    assert last is not None
    if inputs.tick - last.last_message_tick >= cfg.heartbeat_ticks:
        return PublishDecision("heartbeat")
    if inputs.has_requests:
        return PublishDecision("request")
    if cfg.sync_markers:
        return PublishDecision("marker")
    return PublishDecision("none")


@dataclass
class Recovery:
    """Receiver side of ``on_event``: which neighbours' current predictions are missing.

    A heartbeat names the sequence number of the sender's current prediction; if it is newer
    than the one held, that prediction was lost (or is still in flight behind a delay) and
    this UAV asks for it once, with its next message. It asks again only when a later
    heartbeat still names a prediction it does not hold, so a lost request costs one
    heartbeat period and requests cannot flood the link."""

    held: dict[int, int] = field(default_factory=dict)  # neighbour -> newest seq held
    wanted: dict[int, int] = field(default_factory=dict)  # neighbour -> seq to ask for
    outstanding: dict[int, int] = field(default_factory=dict)  # asked, not yet answered
    asked: int = 0  # requests handed out
    answered: int = 0  # asked-for predictions (or newer ones) that then arrived

    def on_prediction(self, sender: int, seq: int) -> None:
        if seq > self.held.get(sender, -1):
            self.held[sender] = seq
        if seq >= self.wanted.get(sender, seq + 1):
            del self.wanted[sender]
        if seq >= self.outstanding.get(sender, seq + 1):
            del self.outstanding[sender]
            self.answered += 1

    def on_heartbeat(self, sender: int, seq: int) -> bool:
        """True if the heartbeat reveals a prediction this UAV does not hold."""
        if seq > self.held.get(sender, -1):
            self.wanted[sender] = max(seq, self.wanted.get(sender, -1))
            return True
        return False

    def take_requests(self) -> dict[int, int]:
        """The requests to send now, neighbour -> seq (each is handed out once)."""
        out, self.wanted = dict(sorted(self.wanted.items())), {}
        self.outstanding.update(out)
        self.asked += len(out)
        return out
