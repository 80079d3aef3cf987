"""The results folder writer (format: docs/results-format.md). Only the world's telemetry
(:mod:`agents.telemetry`) uses it; the columns are those of :mod:`swarm_async.telemetry`.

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
from swarm_async.summary import RunSummary
from swarm_async import telemetry
from swarm_async.telemetry import UavTick, column_names, row_cells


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
        self._columns = telemetry.columns()  # one declaration for the whole file
        self._writer.writerow(column_names(self._columns))
        self._events = open(out_dir / "events.jsonl", "w", encoding="utf-8")

    def write_path(self, samples: np.ndarray) -> None:
        with open(self.out_dir / "virtual_path.csv", "w", encoding="utf-8") as f:
            f.write("s,x,y\n")
            # Python floats (numpy's format them as these do, slower), one write
            f.write("".join([f"{s:.3f},{x:.3f},{y:.3f}\n" for s, x, y in samples.tolist()]))

    def write_rows(self, rows: list[UavTick]) -> None:
        """One ``trajectory.csv`` row per UAV of a tick, by the declared columns."""
        columns = self._columns
        self._writer.writerows([row_cells(row, columns) for row in rows])
        self._traj.flush()

    def event(self, event: dict[str, Any]) -> None:
        self._events.write(json.dumps(event, separators=(",", ":")) + "\n")
        self._events.flush()

    def finish(self, summary: RunSummary) -> None:
        summary.write(self.out_dir / "summary.json")
        self.close()

    def close(self) -> None:
        for f in (self._traj, self._events):
            if not f.closed:
                f.close()
