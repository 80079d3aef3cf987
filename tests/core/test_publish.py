"""The on_event publish decision (swarm_async/publish.py), condition by condition, the
heartbeat, the lockstep marker, and recovery after a lost event message."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from swarm_async.model import rollout
from swarm_async.publish import (
    PUBLISH_REASONS,
    LastPublished,
    PublishConfig,
    PublishInputs,
    Recovery,
    decide_publish,
    drift,
    publish_reasons,
)

TS = 0.5
HORIZON = 10
CFG = PublishConfig(mode="on_event", drift_m=4.0, heartbeat_ticks=4, ts=TS)
START = np.array([0.0, 0.0, 25.0, 0.0])  # px, py, v, theta
# a plan that turns left: the prediction is not a straight line
STATES = np.vstack([START, rollout(START, np.tile([0.0, 0.1], (HORIZON, 1)), TS)])


def last(**changes) -> LastPublished:
    base = LastPublished(
        seq=7, tick=100, states=STATES, tracker=False, obstacles=frozenset({1}),
        lease_state=((), ()), target_s=1000.0, target_speed=25.0, target_tick=101,
        last_message_tick=100,
    )
    return dataclasses.replace(base, **changes)


def inputs(tick: int = 102, **changes) -> PublishInputs:
    """Nothing changed since ``last()``: the measured state is on the prediction."""
    base = PublishInputs(
        tick=tick, solved=False, state=STATES[min(max(tick - 100, 0), HORIZON)].copy(), tracker=False,
        obstacles=frozenset({1}), lease_state=((), ()), lease_messages=False,
        target_s=1000.0 + 25.0 * TS * (tick + 1 - 101), target_tick=tick + 1,
    )
    return dataclasses.replace(base, **changes)


def test_nothing_changed_sends_a_marker_in_lockstep_and_nothing_in_realtime() -> None:
    assert publish_reasons(inputs(), last(), CFG) == ()
    assert decide_publish(inputs(), last(), CFG).kind == "marker"
    realtime = dataclasses.replace(CFG, sync_markers=False)
    assert decide_publish(inputs(), last(), realtime).kind == "none"


def test_every_tick_always_publishes_a_prediction() -> None:
    cfg = dataclasses.replace(CFG, mode="every_tick")
    for tick in (101, 102, 110):
        assert decide_publish(inputs(tick=tick), last(), cfg).kind == "prediction"
    assert decide_publish(inputs(), None, cfg).reasons == ("every_tick",)


def test_first_message_is_a_prediction() -> None:
    d = decide_publish(inputs(tick=0), None, CFG)
    assert (d.kind, d.reasons) == ("prediction", ("first",))


def test_solved() -> None:
    assert publish_reasons(inputs(solved=True), last(), CFG) == ("solved",)


def test_drift_fires_just_above_the_threshold_only() -> None:
    state = STATES[2].copy()
    state[1] += 3.9  # 3.9 m off the prediction laterally
    assert publish_reasons(inputs(state=state), last(), CFG) == ()
    state[1] += 0.2  # 4.1 m
    assert publish_reasons(inputs(state=state), last(), CFG) == ("drift",)


def test_drift_uses_e2s_weights_speed_and_heading_count() -> None:
    state = STATES[2].copy()
    state[2] += 4.5  # 4.5 m/s faster, weight 1 s -> 4.5 m
    assert publish_reasons(inputs(state=state), last(), CFG) == ("drift",)
    state = STATES[2].copy()
    state[3] += 0.2  # 0.2 rad x 25 m = 5 m
    assert drift(inputs(state=state), last(), CFG) == pytest.approx(5.0)
    assert publish_reasons(inputs(state=state), last(), CFG) == ("drift",)


def test_drift_past_the_horizon_compares_with_the_extrapolation() -> None:
    """A receiver extrapolates past the last state at constant speed and heading; a sender
    that flies exactly that (zero control past its plan) does not publish."""
    tick = 100 + HORIZON + 6
    end = STATES[-1]
    steps = tick - 100 - HORIZON
    flown = end.copy()
    flown[0] += steps * TS * end[2] * np.cos(end[3])
    flown[1] += steps * TS * end[2] * np.sin(end[3])
    assert publish_reasons(inputs(tick=tick, state=flown), last(), CFG) == ()
    # following the plan's turn instead (not what was published) is drift
    turned = np.vstack([end, rollout(end, np.tile([0.0, 0.1], (steps, 1)), TS)])[-1]
    assert publish_reasons(inputs(tick=tick, state=turned), last(), CFG) == ("drift",)


def test_role_change() -> None:
    assert publish_reasons(inputs(tracker=True), last(), CFG)[0] == "role"
    assert publish_reasons(inputs(tracker=False), last(tracker=True), CFG) == ("role",)


def test_lease_messages_and_lease_state_changes() -> None:
    assert publish_reasons(inputs(lease_messages=True), last(), CFG) == ("lease",)
    started = (((0, True, True, False, False, True),), ())
    assert publish_reasons(inputs(lease_state=started), last(), CFG) == ("lease",)
    assert publish_reasons(inputs(lease_state=started), last(lease_state=started), CFG) == ()


def test_obstacle_knowledge_change() -> None:
    assert publish_reasons(inputs(obstacles=frozenset({1, 2})), last(), CFG) == ("obstacles",)


def test_target_drift_counts_for_the_tracker_only() -> None:
    on_time = inputs(tracker=True)
    assert publish_reasons(on_time, last(tracker=True), CFG) == ()
    ahead = dataclasses.replace(on_time, target_s=on_time.target_s + 4.5)
    assert publish_reasons(ahead, last(tracker=True), CFG) == ("target",)
    not_tracker = dataclasses.replace(ahead, tracker=False)
    assert publish_reasons(not_tracker, last(), CFG) == ()


def test_request_from_a_neighbour() -> None:
    assert publish_reasons(inputs(requested=True), last(), CFG) == ("request",)


def test_every_reason_is_documented_and_all_are_reported() -> None:
    state = STATES[2].copy()
    state[1] += 10.0
    everything = inputs(
        solved=True, state=state, tracker=True, lease_messages=True,
        obstacles=frozenset(), target_s=0.0, requested=True,
    )
    reasons = publish_reasons(everything, last(), CFG)
    assert reasons == ("solved", "drift", "role", "lease", "obstacles", "target", "request")
    assert set(reasons) | {"first", "every_tick"} == set(PUBLISH_REASONS)


def test_heartbeat_once_heartbeat_ticks_have_passed_since_the_last_message() -> None:
    kinds = [decide_publish(inputs(tick=t), last(), CFG).kind for t in range(101, 107)]
    assert kinds == ["marker", "marker", "marker", "heartbeat", "heartbeat", "heartbeat"]
    # after the heartbeat at 104 the agent records it; the next one is due at 108
    beat = last(last_message_tick=104)
    kinds = [decide_publish(inputs(tick=t), beat, CFG).kind for t in range(105, 109)]
    assert kinds == ["marker", "marker", "marker", "heartbeat"]
    # an event prediction beats the heartbeat
    assert decide_publish(inputs(tick=104, solved=True), last(), CFG).kind == "prediction"


def test_own_requests_go_out_alone_when_nothing_else_is_sent() -> None:
    assert decide_publish(inputs(has_requests=True), last(), CFG).kind == "request"
    assert decide_publish(inputs(tick=104, has_requests=True), last(), CFG).kind == "heartbeat"


# -- receiver side: recovery of a lost event message --------------------------------------


def test_a_heartbeat_naming_a_prediction_not_held_asks_for_it_once() -> None:
    r = Recovery()
    r.on_prediction(2, 5)
    assert r.on_heartbeat(2, 5) is False and r.take_requests() == {}
    assert r.on_heartbeat(2, 6) is True  # prediction 6 was lost
    assert r.take_requests() == {2: 6}
    assert r.take_requests() == {}  # asked once
    r.on_prediction(2, 7)  # the answer (a fresh prediction) arrives
    assert (r.asked, r.answered, r.outstanding) == (1, 1, {})
    assert r.on_heartbeat(2, 7) is False


def test_a_lost_request_is_asked_again_at_the_next_heartbeat() -> None:
    r = Recovery()
    r.on_prediction(3, 0)
    r.on_heartbeat(3, 1)
    assert r.take_requests() == {3: 1}  # this request is lost
    r.on_heartbeat(3, 1)  # the next heartbeat still names 1
    assert r.take_requests() == {3: 1}
    r.on_prediction(3, 2)
    assert (r.asked, r.answered) == (2, 1)


def test_stale_or_reordered_heartbeats_ask_nothing() -> None:
    r = Recovery()
    r.on_prediction(1, 9)
    assert r.on_heartbeat(1, 4) is False and r.take_requests() == {}


def test_recovery_after_a_lost_event_message_end_to_end() -> None:
    """A sender and a receiver over a link that loses exactly the sender's event message
    at tick 3: the receiver learns of it from the heartbeat, asks, the sender publishes
    afresh, and the receiver holds the sender's current prediction again."""
    cfg = dataclasses.replace(CFG, heartbeat_ticks=3)
    sender_last: LastPublished | None = None
    seq = 0
    receiver = Recovery()
    requested = False
    in_flight: list[tuple[str, int]] = []  # sender -> receiver, delivered next tick
    back: list[dict[int, int]] = []  # receiver -> sender
    held_at: dict[int, int] = {}
    for tick in range(0, 12):
        # deliveries of tick - 1 (the natural one-tick delay)
        for kind, s in in_flight:
            if kind == "prediction":
                receiver.on_prediction(2, s)
            elif kind == "heartbeat":
                receiver.on_heartbeat(2, s)
        in_flight = []
        for req in back:
            requested = requested or 2 in req
        back = []
        # the sender's tick: it solves at 0 and 3 only
        d = decide_publish(
            PublishInputs(
                tick=tick, solved=tick in (0, 3), state=STATES[0], tracker=False,
                obstacles=frozenset(), lease_state=(), lease_messages=False,
                target_s=0.0, target_tick=tick + 1, requested=requested,
            ),
            sender_last, cfg,
        )
        if d.kind == "prediction":
            sender_last = LastPublished(
                seq=seq, tick=tick, states=np.tile(STATES[0], (HORIZON + 1, 1)),
                tracker=False, obstacles=frozenset(), lease_state=(), target_s=0.0,
                target_speed=0.0, target_tick=tick + 1, last_message_tick=tick,
            )
            if tick != 3:  # the event message of tick 3 is lost
                in_flight.append(("prediction", seq))
            seq += 1
            requested = False
        elif d.kind == "heartbeat":
            in_flight.append(("heartbeat", sender_last.seq))
            sender_last = dataclasses.replace(sender_last, last_message_tick=tick)
        # the receiver's tick: its requests go out with whatever it sends
        wanted = receiver.take_requests()
        if wanted:
            back.append(wanted)
        held_at[tick] = receiver.held.get(2, -1)
    # seq 1 (tick 3) lost; heartbeat at 6 names it; received at 7, asked at 7; the sender
    # answers at 8 with seq 2, held from 9 on
    assert held_at[6] == 0 and held_at[7] == 0 and held_at[8] == 0
    assert held_at[9] == 2 and held_at[11] == 2
    assert (receiver.asked, receiver.answered) == (1, 1)
