"""`sweep` with a fault as a grid dimension (``--partition-s``) and ``--fault`` on every run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"
CLI = Path(sys.executable).with_name("swarm-async")


def test_partition_length_is_a_grid_dimension(tmp_path):
    out = tmp_path / "sweep"
    r = subprocess.run(
        [str(CLI), "sweep", str(CASE_A), "--loss", "0", "--delay-ticks", "0", "--seeds", "1",
         "--duration", "40", "--partition-s", "0,10", "--partition-at-s", "10",
         "--partition-uavs", "1", "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    assert r.returncode == 0, r.stderr
    cells = {c["partition_s"]: c for c in json.loads((out / "sweep.json").read_text())["cells"]}
    assert sorted(cells) == [0.0, 10.0]
    assert cells[0.0]["dropped_share"] == 0.0
    assert cells[10.0]["dropped_share"] > 0.0  # UAV 1's links cut for 10 s of 40
    copy = json.loads((out / "loss0-delay0-partition10-seed1" / "scenario.json").read_text())
    assert copy["faults"] == [{"kind": "partition", "uavs": [1], "at_s": 10.0, "duration_s": 10.0}]
    assert json.loads((out / "loss0-delay0-partition0-seed1" / "scenario.json").read_text())["faults"] == []
    assert "| partition s |" in (out / "sweep.md").read_text()


def test_a_bad_partition_grid_is_rejected_before_running(tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([str(CLI), "sweep", str(CASE_A), "--partition-s", "5", "--partition-uavs",
                        "9", "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "UAV(s) [9] not in uavs" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
