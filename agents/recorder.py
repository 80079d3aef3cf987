"""The results folder writer (format: docs/results-format.md). Only the world uses it.

Rows and events are flushed as they are written, so an interrupted run keeps every tick
it simulated; ``finish`` writes summary.json (``complete`` false when interrupted).
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from swarm_async.scenario import Scenario

TRAJECTORY_COLUMNS = [
    "tick", "t", "uav", "px", "py", "v", "theta", "a", "omega", "tracker", "solved", "fired",
    "vt_s", "vt_x", "vt_y", "vt_speed", "S", "S_star", "on_arc",
    "msg_sent", "msg_received", "msg_dropped", "msg_late", "msg_rejected", "agent_alive",
]


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float | np.floating):
        return f"{float(value):.6g}" if abs(value) < 1e-3 else f"{float(value):.6f}".rstrip("0").rstrip(".")
    return str(value)


class Recorder:
    """Writes one results folder."""

    def __init__(self, out_dir: Path, scenario: Scenario, scenario_file: Path | None) -> None:
        self.out_dir = out_dir
        out_dir.mkdir(parents=True, exist_ok=True)
        if scenario_file is not None and scenario_file.exists():
            shutil.copyfile(scenario_file, out_dir / "scenario.toml")
        (out_dir / "scenario.json").write_text(
            json.dumps(scenario.model_dump(mode="json"), indent=2), encoding="utf-8"
        )
        self._traj = open(out_dir / "trajectory.csv", "w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._traj, lineterminator="\n")
        self._writer.writerow(TRAJECTORY_COLUMNS)
        self._events = open(out_dir / "events.jsonl", "w", encoding="utf-8")

    def write_path(self, samples: np.ndarray) -> None:
        with open(self.out_dir / "virtual_path.csv", "w", encoding="utf-8") as f:
            f.write("s,x,y\n")
            for s, x, y in samples:
                f.write(f"{s:.3f},{x:.3f},{y:.3f}\n")

    def rows(self, rows: list[dict[str, Any]]) -> None:
        for row in rows:
            self._writer.writerow([_fmt(row.get(c)) for c in TRAJECTORY_COLUMNS])
        self._traj.flush()

    def event(self, event: dict[str, Any]) -> None:
        self._events.write(json.dumps(event, separators=(",", ":")) + "\n")
        self._events.flush()

    def finish(self, summary: dict[str, Any]) -> None:
        (self.out_dir / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
        self.close()

    def close(self) -> None:
        for f in (self._traj, self._events):
            if not f.closed:
                f.close()
