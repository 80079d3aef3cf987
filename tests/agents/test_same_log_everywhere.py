"""One seed, one log: the lockstep run of a scenario writes the same trajectory.csv, byte for
byte, in memory, over Zenoh in one process and as separate OS processes over Zenoh, even
with loss, delay, obstacles and tracker handovers, because every random draw is seeded per
agent and per link and a lockstep agent waits until its neighbours' messages of the last
tick have reached its impairment layer; and with a scheduled pause, which the agent of one
process plays itself and ``launch`` plays with SIGSTOP / SIGCONT: the woken process drops
the states of its pause that it finds queued, as the agent in one process never saw them;
and across a kill and restart, whose new agent starts from the virtual target of the
world's welcome in every deployment."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.agents.conftest import ROOT, events_of, run_cli, summary_of

EXAMPLE3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"
# 80 s covers the first obstacle and both handovers around it
IMPAIRED = ["--duration", "80", "--loss", "0.3", "--delay-ticks", "2", "--no-dashboard"]
PER_RUN = {"run_id", "wall_time_s", "join_wait_s", "solve_time_ms", "transport", "deployment", "dead_processes"}


def timing_fallbacks(out: Path) -> list[str]:
    """What would make a lockstep run depend on timing: an agent the world stopped waiting
    for, or a message released after its due tick."""
    notes = [e["type"] for e in events_of(out) if e["type"] in ("agent_missed", "agents_missing")]
    s = summary_of(out)
    notes += [f"uav {u}: {m.messages.late} late" for u, m in s.uavs.items()
              if m.messages.late]
    return notes


def write_the_same_log_everywhere(tmp_path: Path, extra: list[str]) -> dict:
    """Runs memory / zenoh / launch; asserts identical logs; returns the memory summary."""
    outs = {name: tmp_path / name for name in ("memory", "zenoh", "launch")}
    for name, args in (
        ("memory", ["run", str(EXAMPLE3), "--transport", "memory"]),
        ("zenoh", ["run", str(EXAMPLE3), "--transport", "zenoh"]),
        ("launch", ["launch", str(EXAMPLE3)]),
    ):
        r = run_cli([*args, *IMPAIRED, *extra, "--out", str(outs[name])], timeout=240,
                    cwd=tmp_path)
        assert r.returncode == 0, (name, r.stderr)
    reference = (outs["memory"] / "trajectory.csv").read_bytes()
    s_ref = summary_of(outs["memory"])
    assert s_ref.tracker_switches and s_ref.uavs["1"].messages.dropped > 0
    for name in ("zenoh", "launch"):
        got = (outs[name] / "trajectory.csv").read_bytes()
        assert got == reference, (name, timing_fallbacks(outs[name]))
        s = summary_of(outs[name])
        assert s.model_dump(exclude=PER_RUN) == s_ref.model_dump(exclude=PER_RUN)
    return s_ref


#: UAV 3 killed at 20 s and restarted at 35 s (a new agent: ``launch`` a new OS process that
#: joins, one process a new agent that the world lets in; each starts from the freshest
#: virtual target the world knows), UAV 2 paused over [50 s, 55 s), as the target reaches
#: the first obstacle
PROCESS_FAULTS = ["--fault", "kind=kill,uav=3,at_s=20", "--fault", "kind=restart,uav=3,at_s=35",
                  "--fault", "kind=pause,uav=2,at_s=50,duration_s=5"]


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_memory_zenoh_and_launch_write_the_same_log_across_a_kill_restart_and_a_pause(
        tmp_path: Path) -> None:
    s = write_the_same_log_everywhere(tmp_path, PROCESS_FAULTS)
    assert s.uavs["2"].missed_ticks == 10  # ticks 100..109: the pause did happen
    events = events_of(tmp_path / "memory")
    assert [(e["tick"], e["incarnation"]) for e in events
            if e["type"] == "agent_rejoined" and e["uav"] == 3] == [(70, 1)]


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_the_same_log_everywhere_with_on_event_publishing(tmp_path: Path) -> None:
    """network.publish = on_event: predictions only on events, heartbeats, requests after a
    loss and the lockstep markers — still one log (the handovers' lease messages included)."""
    s = write_the_same_log_everywhere(tmp_path, ["--publish", "on_event"])
    assert s.publish == "on_event"
    traffic = [u.traffic for u in s.uavs.values()]
    assert all(t.predictions_sent < s.ticks and t.heartbeats_sent > 0 for t in traffic)
    assert sum(t.recovery_requests for t in traffic) > 0
    assert sum(t.reasons.get("lease", 0) for t in traffic) > 0
