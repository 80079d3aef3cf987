"""The process's board (agents.receipts.Board): the other UAVs' predictions of a tick taken
in once for every agent of a process, and the others' table the hard keep-outs read, fly
exactly as each agent taking every copy in on its own (the per-copy path, kept for an agent
the board's verdicts are not its own)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import agents.uav as uav_module
from agents.receipts import Board
from agents.runner import run_single_process
from swarm_async.formations import block_data
from swarm_async.scenario import Scenario, parse_scenario, with_overrides
from tests.agents.conftest import example1
from transport.base import Delivery
from transport.messages import PredictionMsg, StateRows, encode
from transport.receipt_hub import SharedRelease

HORIZON = 10
PER_RUN = {"run_id", "wall_time_s", "join_wait_s", "solve_time_ms"}


def block(n: int, duration_s: float, **overrides: Any) -> Scenario:
    sc = parse_scenario(block_data(n, trigger="event", duration_s=duration_s), f"<block of {n}>")
    return with_overrides(sc, transport="memory", clock="lockstep", **overrides)


async def fly(sc: Scenario, out: Path, *, board: bool, small: bool = True) -> dict[str, int]:
    """One run; with ``board=False`` no agent gets a board (every copy taken in on its
    own, the others read from their dictionary); ``small``: agents that hear few others
    take the board too. Returns how often each path ran."""
    used = {"digest": 0, "each": 0, "table": 0}
    take, each, table = (uav_module.UavAgent._take_digest, uav_module.UavAgent._receive_each,
                         uav_module.UavAgent._others_table)

    def counted_take(self, *args):  # type: ignore[no-untyped-def]
        used["digest"] += 1
        return take(self, *args)

    def counted_each(self, *args):  # type: ignore[no-untyped-def]
        used["each"] += 1
        return each(self, *args)

    def counted_table(self):  # type: ignore[no-untyped-def]
        found = table(self)
        used["table"] += found is not None
        return found

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(uav_module.UavAgent, "_take_digest", counted_take)
        mp.setattr(uav_module.UavAgent, "_receive_each", counted_each)
        mp.setattr(uav_module.UavAgent, "_others_table", counted_table)
        if not board:
            mp.setattr(uav_module, "board_of", lambda *args: None)
        elif small:  # the board also for agents hearing fewer than it pays for
            mp.setattr(uav_module, "BOARD_MIN_OTHERS", 0)
        async with asyncio.timeout(240):
            outcome = await run_single_process(sc, out)
    assert not outcome.interrupted
    return used


def logs(out: Path) -> tuple[bytes, list[dict[str, Any]], dict[str, Any]]:
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    for event in events:
        event.pop("solve_ms", None)
    summary = json.loads((out / "summary.json").read_text())
    for key in PER_RUN:
        summary.pop(key, None)
    return (out / "trajectory.csv").read_bytes(), events, summary


CASES = {
    # 24 UAVs in hard mode: every agent hears 23 (the board's own threshold), the table
    # keeps them apart
    "block": lambda: block(24, 10.0),
    # 12: below the threshold, the board taken all the same
    "small block": lambda: block(12, 20.0),
    # on_event publishing: heartbeats and markers beside the predictions (releases the
    # board digests but every agent takes copy by copy, staying in step with it)
    "on_event": lambda: block(8, 20.0, publish="on_event"),
    # a kill and a restart: the restarted agent comes in after the board's first releases
    # (its verdicts are not the new agent's: copy by copy from then on)
    "restart": lambda: example1(duration_s=50.0, clock="lockstep", faults=[
        {"kind": "kill", "uav": 3, "at_s": 20.0}, {"kind": "restart", "uav": 3, "at_s": 35.0}]),
}


@pytest.mark.parametrize("case", sorted(CASES))
async def test_a_run_with_the_board_writes_the_logs_of_one_without_it(
        tmp_path: Path, case: str) -> None:
    sc = CASES[case]()
    with_board = await fly(sc, tmp_path / "board", board=True, small=case != "block")
    without = await fly(sc, tmp_path / "own", board=False)
    assert logs(tmp_path / "board") == logs(tmp_path / "own")
    assert without["digest"] == 0 and without["table"] == 0
    if case in ("block", "small block"):  # every release digested, keep-outs from the table
        assert with_board["each"] == 0 and with_board["digest"] > 0
        assert with_board["table"] > 0
    elif case == "on_event":  # heartbeats: copy by copy
        assert with_board["each"] > 0
    else:  # the restarted agent's 15 s copy by copy, the two others' from the board
        assert 0 < with_board["each"] < with_board["digest"]
        assert with_board["table"] > 0


# -- the board on its own ------------------------------------------------------------------


def prediction(sender: int, seq: int, tick: int, incarnation: int = 0) -> Delivery:
    states = np.full((HORIZON + 1, 4), float(sender))
    msg = PredictionMsg(run_id="run-a", sender=sender, seq=seq, tick=tick, tracker=False,
                        states=StateRows(states), incarnation=incarnation)
    return Delivery(f"swarm/run-a/uav/{sender}/prediction", encode(msg), tick)


def release(stream: object, tick: int, *deliveries: Delivery) -> SharedRelease:
    return SharedRelease(stream, tick, tuple(deliveries))


def test_the_board_judges_each_copy_against_the_newest_before_it() -> None:
    board, stream = Board("run-a", 65536, HORIZON), object()
    first = board.digest(release(stream, 1, prediction(1, 5, 4), prediction(2, 5, 4),
                                 prediction(1, 3, 2)))
    assert first is not None and first.only_predictions and first.index == 0
    assert first.newest_orders == {1: (0, 5), 2: (0, 5)}
    assert (first.count, first.newer) == (3, 2)
    assert first.by_sender[1].count == 2 and first.by_sender[1].newer == 1
    assert first.by_sender[1].positions == (0, 2)
    assert first.aged(4) == 1 and first.aged(5) == 3
    # a new incarnation counts again from its own numbers; an older seq is stale
    second = board.digest(release(stream, 2, prediction(1, 0, 6, incarnation=1),
                                  prediction(2, 4, 6)))
    assert second is not None and second.index == 1
    assert second.newest_orders == {1: (1, 0)} and second.newer == 1
    table = board.table((2,))
    assert table is not None and table.ids.tolist() == [1, 2] and table.exclude == (2,)
    assert table.ticks.tolist() == [6, 4]  # UAV 2's newest is still its seq-5 one
    assert table.states[0, 0, 0] == 1.0 and table.states[1, 0, 0] == 2.0


def test_the_board_digests_a_release_once_and_refuses_one_out_of_order() -> None:
    board, stream = Board("run-a", 65536, HORIZON), object()
    r3 = release(stream, 3, prediction(1, 1, 2))
    digest = board.digest(r3)
    assert board.digest(r3) is digest
    assert board.digest(release(stream, 2, prediction(2, 1, 1))) is None
    assert board.taken == 1


def test_releases_of_a_uavs_own_copies_alone_leave_it_in_step() -> None:
    board, stream = Board("run-a", 65536, HORIZON), object()
    board.digest(release(stream, 1, prediction(1, 1, 0)))
    board.digest(release(stream, 2, prediction(2, 1, 1)))
    assert board.skipped_only(0, 1, 1)  # UAV 1 got nothing of release 0: its own copy
    assert not board.skipped_only(0, 2, 1)  # release 1 held UAV 2's
    assert board.skipped_only(1, 2, 2)


def test_a_rejected_copy_leaves_a_release_to_the_copy_by_copy_path() -> None:
    board, stream = Board("run-a", 65536, HORIZON), object()
    foreign = Delivery("swarm/run-a/uav/2/prediction", b"{}", 1)
    digest = board.digest(release(stream, 1, prediction(1, 1, 0), foreign))
    assert digest is not None and not digest.only_predictions
    assert digest.on_key == {1: 1, 2: 1} and digest.newest_orders == {1: (0, 1)}


async def test_agents_that_hear_few_others_keep_off_the_board(tmp_path: Path) -> None:
    used = await fly(block(8, 5.0), tmp_path / "run", board=True, small=False)
    assert used["digest"] == 0 and used["table"] == 0 and used["each"] > 0
