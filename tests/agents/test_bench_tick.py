"""bench/bench_tick.py runs end to end and reports every stage (the figures are not checked)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

STAGES = {"receive_decode", "tick_observe", "neighbour_alignment", "problem_build",
          "trigger_evaluation", "solve", "decision", "publish", "world_serve", "world_apply",
          "recorder", "loop_other"}  # and "snapshot" when the world makes one


def test_bench_tick_reports_the_budget_of_every_stage() -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, "bench/bench_tick.py", "--json", "--n", "3", "--duration", "2",
         "--alone", "3"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    r = json.loads(done.stdout)
    assert r["uav_ticks"] == 3 * 4 and r["complete"] and r["missed_ticks"] == 0
    for key in ("loop_us_per_uav_tick", "controller_us_per_uav_tick",
                "outside_solve_us_per_uav_tick", "solve_ms_median_alone", "solve_ms_median_in_run"):
        assert r[key] > 0, key
    assert STAGES <= set(r["stages"]) <= STAGES | {"snapshot", "auth"}  # auth: on by default
    assert r["solves_timed_alone"] == 3
    # every UAV sent a state, a control and a broadcast each tick (every_tick publishing)
    assert r["messages_per_uav_tick"] == {"state": 1.0, "control": 1.0, "broadcast": 1.0}
    assert r["bytes_per_prediction"] < 800  # the compact frame, not JSON (~1,100 bytes)


def test_bench_tick_refuses_a_bad_size() -> None:
    done = subprocess.run([sys.executable, "bench/bench_tick.py", "--n", "1"],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert done.returncode == 2 and "--n" in done.stderr
