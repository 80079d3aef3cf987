"""The tracker lease protocol on its own (no asyncio, no transport): two Coordination
objects of Example III exchange predictions tick by tick through a filter that can lose any
message, and the role is checked at every tick."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from agents.coordination import Coordination, first_free_ticks
from swarm_async.controller import NeighbourPrediction
from swarm_async.scenario import load_scenario
from transport.messages import ObstacleInfo, PredictionMsg

SCENARIO = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "paper_example3_obstacles.toml")
OWNER, HOLDER = 2, 1  # the default tracker and the wing on the first obstacle's side
TICKS = 160  # 80 s: the first detour (obstacle at x = 1300 m) is flown and left
Drop = Callable[[PredictionMsg], bool]


def coordination(uav: int) -> Coordination:
    return Coordination.of(SCENARIO, uav)


def state(uav: int, tick: int) -> np.ndarray:
    """Both UAVs fly east in formation at 25 m/s: UAV 1 106 m behind and 106 m left of 2."""
    x = 25.0 * SCENARIO.run.ts_s * tick
    return np.array([x - 106.0, 106.0, 25.0, 0.0]) if uav == HOLDER else np.array([x, 0.0, 25.0, 0.0])


def fly(drop: Drop, delay: int = 0, holder_restarts_at: int | None = None
        ) -> tuple[list[tuple[bool, bool]], list[dict]]:
    """Per tick (owner tracks, holder tracks); and every handover note. A message sent at
    tick k is usable at k + 1 + ``delay``. ``holder_restarts_at``: the holder's coordination
    starts afresh at that tick (a restarted agent: every lease it held forgotten)."""
    agents = {OWNER: coordination(OWNER), HOLDER: coordination(HOLDER)}
    obstacle = SCENARIO.obstacles.items[0]
    agents[OWNER].learn_obstacles([ObstacleInfo(
        id=obstacle.id, center=tuple(obstacle.center_m), radius=obstacle.radius_m,
        safe_distance=obstacle.safe_distance_m)])
    roles, notes = [], []
    in_flight: list[tuple[int, PredictionMsg]] = []
    for tick in range(TICKS):
        if tick == holder_restarts_at:
            agents[HOLDER] = coordination(HOLDER)
        for due, msg in [m for m in in_flight if m[0] == tick]:
            agents[HOLDER if msg.sender == OWNER else OWNER].receive_prediction(msg)
        in_flight = [m for m in in_flight if m[0] > tick]
        sent = []
        role = {}
        for uav, coord in agents.items():
            own = state(uav, tick)
            role[uav], _, new_notes = coord.begin_tick(tick, own)
            notes += new_notes
            states = [tuple(own + [25.0 * SCENARIO.run.ts_s * k, 0.0, 0.0, 0.0])
                      for k in range(SCENARIO.mpc.horizon + 1)]
            sent.append(PredictionMsg(
                run_id="t", sender=uav, seq=tick, tick=tick, states=states, tracker=role[uav],
                target=coord.target_info(), obstacles=coord.obstacle_infos(),
                leases=coord.outgoing_leases(tick)))
        for msg in sent:  # usable from the next tick plus the delay
            if not drop(msg):
                in_flight.append((tick + 1 + delay, msg))
        roles.append((role[OWNER], role[HOLDER]))
    return roles, notes


def test_with_every_message_delivered_the_role_goes_to_the_wing_and_back():
    roles, notes = fly(lambda msg: False)
    assert all(owner != holder for owner, holder in roles), "zero or two trackers at some tick"
    held = [k for k, (_, holder) in enumerate(roles) if holder]
    assert held and held == list(range(held[0], held[-1] + 1))  # one stretch
    assert roles[-1] == (True, False)  # and back to the default tracker
    assert [n["phase"] for n in notes] == ["switch", "return"]


def test_with_every_message_lost_the_default_tracker_keeps_the_role():
    roles, notes = fly(lambda msg: True)
    assert all(roles_k == (True, False) for roles_k in roles)
    assert notes == []


def test_with_every_lease_message_of_the_owner_lost_the_offer_is_abandoned():
    roles, _ = fly(lambda msg: msg.sender == OWNER and bool(msg.leases))
    assert all(roles_k == (True, False) for roles_k in roles)


def lease_messages(phase: str) -> Drop:
    """Drop every prediction that carries a lease message of ``phase``."""
    return lambda msg: any(lease.phase == phase for lease in msg.leases)


def test_lost_confirms_change_nothing():
    """Ack delivered, every confirm lost (generated seeds 2 and 11 at bursty 0.3 lost 12 in a
    row): the owner committed, and the holder, which acked in time and heard no abort, takes
    the role at the lease's start all the same: one tracker at every tick. Before issue 18's
    presumed commit the holder waited for a confirm and the formation had no tracker until
    the owner saw the holder's "not tracker" prediction."""
    roles, notes = fly(lease_messages("confirm"))
    assert all(owner != holder for owner, holder in roles), "zero or two trackers at some tick"
    assert any(holder for _, holder in roles)
    assert [n["phase"] for n in notes] == ["switch", "return"]


def test_a_confirm_that_arrives_after_start_changes_nothing():
    """Only the last confirm survives and, 3 ticks late, arrives after the lease's start:
    the holder decided at start (it acked in time: take the role) and a late confirm neither
    hands the role over twice nor takes it away."""
    def drop(msg: PredictionMsg) -> bool:
        confirms = [lease for lease in msg.leases if lease.phase == "confirm"]
        return msg.sender == OWNER and any(msg.tick < lease.start - 1 for lease in confirms)

    roles, notes = fly(drop, delay=3)
    assert all(owner != holder for owner, holder in roles)
    assert [n["phase"] for n in notes] == ["switch", "return"]


def test_lost_acks_with_aborts_delivered_leave_the_role_with_the_owner():
    """No ack reaches the owner: it abandons the offer and aborts it; the holder, which
    acked in time, hears the abort before start and does not take the role."""
    roles, notes = fly(lease_messages("ack"))
    assert all(roles_k == (True, False) for roles_k in roles)
    assert notes == []


def test_lost_acks_and_lost_aborts_make_two_trackers_only_until_the_owner_is_heard():
    """The two-generals case left: every ack and every abort of the first lease lost. The
    holder presumes the commit and takes the role; the owner never gave it away. Two
    trackers (never none) until the owner's prediction of the lease's first tick, "tracker",
    reaches the holder: 1 tick plus the delay; the holder then stands down, and the owner's
    next offer (delivered) hands the role over once."""
    delay = 2

    def drop(msg: PredictionMsg) -> bool:
        return any(lease.lease_id == 0 and lease.phase in ("ack", "abort") for lease in msg.leases)

    roles, notes = fly(drop, delay=delay)
    assert all(owner or holder for owner, holder in roles)  # never no tracker
    both = [k for k, (owner, holder) in enumerate(roles) if owner and holder]
    assert len(both) == 1 + delay, both
    assert both == list(range(both[0], both[0] + len(both)))
    assert [n["phase"] for n in notes] == ["switch", "switch", "return"]


def test_an_offer_heard_too_late_to_ack_in_time_is_never_taken():
    """Every offer sent while an ack could still commit the lease is lost, and so is every
    abort: the holder hears of the lease only after the owner's deadline, so it knows the
    owner cannot have committed and keeps out of the role without any abort."""
    margin = SCENARIO.obstacles.handover_margin_ticks

    def drop(msg: PredictionMsg) -> bool:
        # an offer sent at k is acked at k + 1, in time if k + 2 <= start - margin
        return msg.sender == OWNER and any(
            lease.phase == "abort" or (lease.phase == "offer" and msg.tick + 2 <= lease.start - margin)
            for lease in msg.leases)

    roles, notes = fly(drop)
    assert all(roles_k == (True, False) for roles_k in roles)
    assert notes == []


def test_a_holder_that_restarts_and_forgets_its_lease_leaves_one_tick_without_a_tracker():
    """The zero-tracker case left: the holder takes the role, then restarts and forgets the
    lease. The owner sees the restarted holder's "not tracker" prediction of a tick inside
    the lease and tracks again at the next one (a ``resume``)."""
    roles, _ = fly(lambda msg: False)
    start = next(k for k, (_, holder) in enumerate(roles) if holder)
    roles, notes = fly(lambda msg: False, holder_restarts_at=start + 1)
    gap = [k for k, (owner, holder) in enumerate(roles) if not owner and not holder]
    assert gap == [start + 1], gap
    assert [k for k, (_, holder) in enumerate(roles) if holder] == [start]
    assert [n["phase"] for n in notes] == ["switch", "resume"]
    assert notes[1]["from_uav"] == HOLDER and notes[1]["to_uav"] == OWNER


def test_an_ack_too_slow_for_the_owner_is_not_presumed_to_commit():
    """A 4-tick delay each way, and the offers that reach the holder are the last three
    before the owner's deadline: the holder's first ack goes out before start - margin but
    reaches the owner after it decided, so the owner abandons; every abort is lost. With the
    delay it measured on the owner's offers the holder knows its ack could not have arrived
    in time, and does not presume the commit (the random-obstacle stress sweep, bursty 0.3 /
    4 ticks, seed 1, had two trackers for 2 ticks when the holder judged by the sending tick
    alone)."""
    delay, margin = 4, SCENARIO.obstacles.handover_margin_ticks

    def drop(msg: PredictionMsg) -> bool:
        # offers sent at k are acked at k + 1 + delay: by the sending tick in time up to
        # k = start - margin - 6, usable by the owner in time only up to start - margin - 9
        return msg.sender == OWNER and any(
            lease.phase == "abort" or (lease.phase == "offer" and msg.tick < lease.start - margin - 8)
            for lease in msg.leases)

    roles, notes = fly(drop, delay=delay)
    assert all(roles_k == (True, False) for roles_k in roles)
    assert notes == []


def test_free_ticks_are_the_first_part_of_an_interval_no_other_covers():
    assert first_free_ticks(10, 20, []) == (10, 20)
    assert first_free_ticks(10, 20, [(0, 10), (20, 30)]) == (10, 20)  # touching is free
    assert first_free_ticks(10, 20, [(5, 14)]) == (14, 20)
    assert first_free_ticks(10, 20, [(15, 30)]) == (10, 15)
    assert first_free_ticks(10, 20, [(12, 14), (5, 11)]) == (11, 12)
    start, end = first_free_ticks(10, 20, [(0, 25)])
    assert start >= end


def test_two_detours_close_together_are_leased_one_after_the_other():
    """Generated seed 114 (a line abreast of 7, no loss): two obstacles on either side of
    the path, 240 m apart, their detours' leases overlapped and two wings tracked for 27
    ticks. Here Example III's second obstacle is moved to 400 m past the first, on the
    other side: the owner offers the first detour to the left wing and the second to the
    right wing, and the second lease starts where the first ends."""
    first = SCENARIO.obstacles.items[0]
    second = SCENARIO.obstacles.items[1].model_copy(
        update={"center_m": (first.center_m[0] + 400.0, -90.0)})
    owner = coordination(OWNER)
    owner.learn_obstacles([ObstacleInfo(
        id=o.id, center=tuple(o.center_m), radius=o.radius_m, safe_distance=o.safe_distance_m)
        for o in (first, second)])
    assert len(owner.detour_spans) == 2
    horizon = SCENARIO.mpc.horizon
    for uav, (dx, dy) in {1: (-106.0, 106.0), 3: (-106.0, -106.0)}.items():
        flown = np.array([[dx + 12.5 * k, dy, 25.0, 0.0] for k in range(horizon + 1)])
        owner.neighbours[uav] = NeighbourPrediction(uav, 0, flown)
    owner.begin_tick(0, np.array([0.0, 0.0, 25.0, 0.0]))
    leases = sorted((lease.info for lease in owner.owned_leases.values()), key=lambda l: l.start)
    assert [(lease.obstacle, lease.holder) for lease in leases] == [(first.id, 1), (second.id, 3)]
    assert leases[0].start < leases[0].end == leases[1].start < leases[1].end


def test_held_tables_of_the_others_read_and_take_predictions_as_its_own_would() -> None:
    def pred(j: int, tick: int) -> NeighbourPrediction:
        return NeighbourPrediction(j, tick, np.full((2, 4), float(j)))

    shared = {j: pred(j, 5) for j in (1, 2, 7, 9)}  # a board's tables: never changed
    orders = {j: (0, 5) for j in shared}
    coord = coordination(2)
    coord.hold_others(shared, orders, frozenset({2, 3}))
    view = coord.others_now()
    assert dict(view) == {1: shared[1], 7: shared[7], 9: shared[9]} and 2 not in view
    assert not coord.receive_other(pred(7, 5), (0, 5))  # not newer than the held order
    assert coord.receive_other(pred(7, 6), (0, 6))
    assert coord.others[7].tick == 6 and coord.other_order == {1: (0, 5), 7: (0, 6), 9: (0, 5)}
    assert shared[7].tick == 5 and orders[7] == (0, 5)  # the shared tables are untouched
    assert coord.others_now() == coord.others and coord.others_now() is not coord.others
