"""network.publish = "on_event" in whole runs: case A sends a prediction about when it solves
(plus heartbeats) and keeps the formation; a lost event message is recovered through the
heartbeat and a request; over real Zenoh sessions with 20 % loss the run is the same as in
memory."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from agents.runner import run_single_process
from swarm_async.scenario import load_scenario, with_overrides
from tests.agents.conftest import (
    DISTANCE_ERROR_M,
    ROOT,
    assert_whole_ticks,
    events_of,
    rows_of,
    run_in_memory,
    summary_of,
)

CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"


def case_a(**overrides):
    overrides.setdefault("transport", "memory")
    return with_overrides(load_scenario(CASE_A), **overrides)


@pytest.fixture(scope="module")
def case_a_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Case A, seed 1, lockstep, memory: every_tick and on_event, clean and with 20 % loss."""
    base = tmp_path_factory.mktemp("on_event")
    outs = {}
    for name, kw in {
        "every_tick": dict(publish="every_tick"),
        "on_event": dict(publish="on_event"),
        "on_event_loss": dict(publish="on_event", loss=0.2),
    }.items():
        outs[name] = base / name
        outcome = run_in_memory(case_a(**kw), outs[name], scenario_file=CASE_A)
        assert not outcome.interrupted
    return outs


def test_case_a_on_event_sends_about_one_prediction_per_solve(case_a_runs) -> None:
    s = summary_of(case_a_runs["on_event"])
    assert s.publish == "on_event" and s.complete
    for uid, u in s.uavs.items():
        t = u.traffic
        sent = t.predictions_sent + t.heartbeats_sent
        expected = u.solves + t.heartbeats_sent
        assert abs(sent - expected) <= 0.10 * expected, (uid, u.solves, t)
        assert t.reasons["solved"] == u.solves - 1  # the first solve is reason "first"
        # lockstep: exactly one message per tick (a prediction, heartbeat, request or marker)
        assert sent + t.requests_sent + t.markers_sent == s.ticks, (uid, t)
        assert u.messages.sent == t.predictions_sent
    f = s.formation
    assert f.max_distance_error_steady_m < DISTANCE_ERROR_M, f
    assert s.ticks_without_single_tracker == 0


def test_on_event_saves_most_of_the_bytes_of_every_tick(case_a_runs) -> None:
    on, every = summary_of(case_a_runs["on_event"]), summary_of(case_a_runs["every_tick"])
    for uid in on.uavs:
        t_on, t_every = on.uavs[uid].traffic, every.uavs[uid].traffic
        assert t_every.predictions_sent == every.ticks
        assert t_every.heartbeats_sent == t_every.markers_sent == 0
        on_air = t_on.prediction_bytes_sent + t_on.heartbeat_bytes_sent + t_on.request_bytes_sent
        assert on_air < 0.5 * t_every.prediction_bytes_sent, (uid, t_on, t_every)
        # a heartbeat is a small fraction of a prediction
        assert t_on.heartbeat_bytes_sent / t_on.heartbeats_sent < 0.2 * (
            t_on.prediction_bytes_sent / t_on.predictions_sent)


def test_received_counts_match_what_the_other_uavs_sent(case_a_runs) -> None:
    """No loss: each other UAV's messages of ticks 0..T-2 are received (T-1's are due after
    the end), by kind (every UAV hears every other UAV, not only its neighbours: 0a6b1a7)."""
    s = summary_of(case_a_runs["on_event"])
    sc = case_a(publish="on_event")
    for uid in sc.uav_ids:
        heard = [j for j in sc.uav_ids if j != uid]
        got = s.uavs[str(uid)].traffic
        for kind in ("prediction", "heartbeat", "marker"):
            sent = sum(s.uavs[str(j)].traffic.model_dump()[f"{kind}s_sent"] for j in heard)
            received = got.model_dump()[f"{kind}s_received"]
            assert sent - len(heard) <= received <= sent, (uid, kind)
        total_sent = sum(
            s.uavs[str(j)].traffic.model_dump()[f"{k}s_sent"] for j in heard
            for k in ("prediction", "heartbeat", "request", "marker"))
        total_received = sum(got.model_dump()[f"{k}s_received"] for k in ("prediction", "heartbeat", "request", "marker"))
        assert total_received == total_sent - len(heard)


def test_lost_event_messages_are_recovered_by_request(case_a_runs) -> None:
    s = summary_of(case_a_runs["on_event_loss"])
    assert s.complete and s.ticks == case_a().run.ticks
    asked = sum(u.traffic.recovery_requests for u in s.uavs.values())
    recovered = sum(u.traffic.recovered for u in s.uavs.values())
    answers = sum(u.traffic.reasons.get("request", 0) for u in s.uavs.values())
    assert asked > 0 and answers > 0
    # a request or its answer may be lost too (20 % each), but most get through
    assert recovered >= asked // 2, (asked, recovered)
    assert all(u.messages.dropped > 0 for u in s.uavs.values())
    # the same ticks lose the same messages with every_tick: one message per tick per UAV
    for u in s.uavs.values():
        t = u.traffic
        assert sum(t.model_dump()[f"{k}s_sent"] for k in ("prediction", "heartbeat", "request", "marker")) == s.ticks


async def test_realtime_on_event_sends_no_markers(tmp_path: Path) -> None:
    """Without the lockstep wait there is nothing to mark: a tick without an event sends
    nothing (how many ticks an agent serves in realtime depends on the machine's load)."""
    sc = case_a(publish="on_event", clock="realtime", speed=2.0, duration_s=30.0)
    async with asyncio.timeout(90):
        outcome = await run_single_process(sc, tmp_path / "rt", CASE_A)
    s = outcome.summary
    assert s.complete
    for u in s.uavs.values():
        t = u.traffic
        assert t.markers_sent == 0 and t.predictions_sent > 0
        assert t.predictions_sent + t.heartbeats_sent + t.requests_sent < s.ticks


@pytest.mark.zenoh
async def test_zenoh_run_with_on_event_and_20_percent_loss_is_the_memory_run(
    tmp_path: Path, case_a_runs
) -> None:
    """Real Zenoh peer sessions on loopback, on_event, 20 % loss on every link: the run
    completes, recovers lost event messages, and writes the same trajectory as in memory
    (80 s of case A: the formation forms and flies the first arc)."""
    sc = case_a(publish="on_event", loss=0.2, duration_s=80.0)
    mem = case_a(publish="on_event", loss=0.2, duration_s=80.0)
    async with asyncio.timeout(240):
        zenoh_out = await run_single_process(
            with_overrides(sc, transport="zenoh"), tmp_path / "zenoh", CASE_A)
        mem_out = await run_single_process(mem, tmp_path / "memory", CASE_A)
    assert not zenoh_out.interrupted
    s = summary_of(tmp_path / "zenoh")
    assert (s.transport, s.publish, s.complete) == ("zenoh", "on_event", True)
    assert assert_whole_ticks(rows_of(tmp_path / "zenoh"), sc.uav_ids) == sc.run.ticks
    assert sum(u.traffic.recovery_requests for u in s.uavs.values()) > 0
    assert sum(u.messages.dropped for u in s.uavs.values()) > 0
    fallbacks = [e["type"] for e in events_of(tmp_path / "zenoh")
                 if e["type"] in ("agent_missed", "agents_missing")]
    assert (tmp_path / "zenoh" / "trajectory.csv").read_bytes() == (
        tmp_path / "memory" / "trajectory.csv").read_bytes(), fallbacks
    assert {u: v.traffic for u, v in s.uavs.items()} == {
        u: v.traffic for u, v in mem_out.summary.uavs.items()}
