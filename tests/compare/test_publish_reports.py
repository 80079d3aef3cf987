"""`compare` and `sweep` report messages and bytes per UAV, and take --publish."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from agents.sweep import sweep
from swarm_async.scenario import load_scenario, with_overrides
from swarm_async.summary import RunSummary

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"


def test_compare_with_on_event_reports_messages_and_bytes_of_both_schemes(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    proc = subprocess.run(
        [sys.executable, "-m", "swarm_async.cli", "compare", str(CASE_A), "--seeds", "1",
         "--duration", "30", "--publish", "on_event", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Messages sent per UAV" in proc.stdout and "heartbeats" in proc.stdout
    data = json.loads((out / "compare.json").read_text())
    assert data["publish"] == "on_event"
    ev, tt = data["event"]["traffic_per_uav"], data["time"]["traffic_per_uav"]
    ticks = 60
    # E1 publishes at every tick (the time-triggered scheme is every_tick whatever --publish)
    assert tt["predictions_sent"]["mean"] == ticks and tt["heartbeats_sent"]["mean"] == 0
    assert ev["predictions_sent"]["mean"] < ticks / 2 and ev["heartbeats_sent"]["mean"] > 0
    assert ev["bytes_sent"]["mean"] < tt["bytes_sent"]["mean"] / 2
    assert data["per_seed"][0]["event_messages_per_uav"] == ev["messages_sent"]["mean"]
    event_run = RunSummary.read(out / "event-seed1" / "summary.json")
    time_run = RunSummary.read(out / "time-seed1" / "summary.json")
    assert (event_run.publish, time_run.publish) == ("on_event", "every_tick")


def test_sweep_reports_messages_per_uav_per_second(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario(CASE_A), duration_s=20.0)
    every = sweep(sc, [0.0], [0], [1], tmp_path / "every", publish="every_tick")
    on = sweep(sc, [0.0, 0.3], [0], [1], tmp_path / "on", publish="on_event")
    assert on["publish"] == "on_event" and every["publish"] == "every_tick"
    # every tick, Ts = 0.5 s: 2 predictions per UAV per second
    assert every["cells"][0]["messages_per_uav_per_s"] == 2.0
    clean, lossy = on["cells"]
    assert 0 < clean["messages_per_uav_per_s"] < 1.0
    assert clean["bytes_per_uav_per_s"] < every["cells"][0]["bytes_per_uav_per_s"] / 2
    assert lossy["messages_per_uav_per_s"] > 0
    assert "messages per UAV per s" in (tmp_path / "on" / "sweep.md").read_text()
