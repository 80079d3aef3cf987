"""Clock skew end to end: ``swarm-async run --clock realtime --fault kind=clock_skew,...``
(a real CLI process, realtime pacing). The skewed UAV's predictions carry its skewed time
base; the run never crashes, logs every tick and the fault, keeps separation, and the
skewed agent either keeps the formation or is seen in the report (its neighbours count its
predictions late or stale, or ticks it missed)."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_async.scenario import load_scenario
from tests.agents.conftest import ROOT, assert_whole_ticks, events_of, rows_of, run_cli, summary_of

CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"


@pytest.mark.parametrize("offset_s", [0.5, -20.0], ids=["half-a-second-ahead", "20s-behind"])
def test_a_skewed_agent_in_a_realtime_run_keeps_the_formation_or_is_reported(
        tmp_path: Path, offset_s: float) -> None:
    out = tmp_path / "run"
    r = run_cli(["run", str(CASE_A), "--transport", "memory", "--clock", "realtime",
                 "--speed", "6", "--duration", "24", "--no-dashboard", "--out", str(out),
                 "--fault", f"kind=clock_skew,uav=2,offset_s={offset_s:g},at_s=5"],
                timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    sc = load_scenario(CASE_A)
    s = summary_of(out)
    assert s.complete and s.clock == "realtime"
    assert assert_whole_ticks(rows_of(out), sc.uav_ids) == 48
    events = events_of(out)
    skew = [e for e in events if e["type"] == "fault" and e["kind"] == "clock_skew"]
    assert [(e["phase"], e["tick"], e["uav"], e["offset_s"]) for e in skew] == [
        ("start", 10, 2, offset_s)]
    assert s.min_separation_m is not None and s.min_separation_m >= sc.mpc.separation_m
    kept = s.formation.settle_time_s is not None
    neighbours_saw_it = any(s.uavs[u].messages.late > 0 for u in ("1", "3"))
    missed = [e for e in events if e["type"] == "agent_missed" and e["uav"] == 2]
    assert kept or neighbours_saw_it or missed, s
