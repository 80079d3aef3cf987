"""bench/bench_scale.py runs end to end (tiny sizes; the figures themselves are not checked)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_bench_scale_json_and_png(tmp_path: Path) -> None:
    png = tmp_path / "scale.png"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, "bench/bench_scale.py", "--json", "--sizes", "3,4", "--duration", "2",
         "--deployments", "memory", "--png", str(png), "--profile", "3", "--top", "3"],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=300,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    rows = result["rows"]
    assert [(r["n"], r["trigger"]) for r in rows] == [(3, "event"), (4, "event"), (3, "E1"), (4, "E1")]
    for r in rows:
        assert r["complete"] and r["valid"] and r["sim_s"] == 2.0
        assert r["rtf"] == pytest.approx(r["sim_s"] / r["flight_s"], rel=2e-3, abs=5e-4)  # rtf is rounded to 3 decimals
        assert r["solves"] > 0
        assert 0 < r["loop_cpu_s"] <= r["cpu_s"] and r["loop_cpu_us_per_uav_tick"] > 0
    e1 = {r["n"]: r["solves"] for r in rows if r["trigger"] == "E1"}
    assert e1 == {3: 3 * 4, 4: 4 * 4}  # E1: every UAV solves every tick (2 s at Ts = 0.5 s)
    assert set(result["growth_exponent"]) == {"memory/event", "memory/E1"}
    assert png.stat().st_size > 1000
    assert result["profile"]["top"] and result["profile"]["solver_threads_profiled"] >= 1
    replot = tmp_path / "again.png"
    (tmp_path / "saved.json").write_text(done.stdout)
    again = subprocess.run(
        [sys.executable, "bench/bench_scale.py", "--replot", str(tmp_path / "saved.json"),
         "--png", str(replot)], capture_output=True, text=True, cwd=ROOT, env=env, timeout=120,
    )
    assert again.returncode == 0, again.stderr
    assert replot.stat().st_size > 1000


def test_bench_scale_refuses_bad_sizes() -> None:
    done = subprocess.run(
        [sys.executable, "bench/bench_scale.py", "--sizes", "1,x"],
        capture_output=True, text=True, cwd=ROOT, timeout=60,
    )
    assert done.returncode == 2 and "--sizes" in done.stderr
