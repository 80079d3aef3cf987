"""The tracker lease protocol on its own (no asyncio, no transport): two Coordination
objects of Example III exchange predictions tick by tick through a filter that can lose any
message, and the role is checked at every tick."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from agents.coordination import Coordination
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


def fly(drop: Drop, delay: int = 0) -> tuple[list[tuple[bool, bool]], list[dict]]:
    """Per tick (owner tracks, holder tracks); and every handover note. A message sent at
    tick k is usable at k + 1 + ``delay``."""
    agents = {OWNER: coordination(OWNER), HOLDER: coordination(HOLDER)}
    obstacle = SCENARIO.obstacles.items[0]
    agents[OWNER].learn_obstacles([ObstacleInfo(
        id=obstacle.id, center=tuple(obstacle.center_m), radius=obstacle.radius_m,
        safe_distance=obstacle.safe_distance_m)])
    roles, notes = [], []
    in_flight: list[tuple[int, PredictionMsg]] = []
    for tick in range(TICKS):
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


def test_lost_confirms_leave_no_tracker_for_one_tick_only():
    """Ack delivered, every confirm lost: the owner has committed and the holder never takes
    the role. The owner sees the holder's "not tracker" prediction of the lease's first tick
    and tracks again at the next one (before this, the gap lasted the whole lease)."""
    def drop(msg: PredictionMsg) -> bool:
        return msg.sender == OWNER and any(lease.phase == "confirm" for lease in msg.leases)

    roles, notes = fly(drop)
    gap = [k for k, (owner, holder) in enumerate(roles) if not owner and not holder]
    assert len(gap) == 1, gap
    assert not any(holder for _, holder in roles)
    assert [n["phase"] for n in notes] == ["resume"]
    assert notes[0]["from_uav"] == HOLDER and notes[0]["to_uav"] == OWNER


def test_a_confirm_that_arrives_after_start_does_not_hand_the_role_over_late():
    """Only the last confirm survives and, 3 ticks late, arrives after the lease's start:
    the holder decided at start (no confirm: not the tracker) and must not take the role
    afterwards, while the owner has already resumed it (that made two trackers, then none)."""
    def drop(msg: PredictionMsg) -> bool:
        confirms = [lease for lease in msg.leases if lease.phase == "confirm"]
        return msg.sender == OWNER and any(msg.tick < lease.start - 1 for lease in confirms)

    roles, notes = fly(drop, delay=3)
    assert not any(holder for _, holder in roles)
    assert all(not (owner and holder) for owner, holder in roles)
    assert [n["phase"] for n in notes] == ["resume"]
