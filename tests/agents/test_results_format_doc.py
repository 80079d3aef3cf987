"""One declaration per fact of the results folder: the trajectory columns
(swarm_async/telemetry.py) and the summary (swarm_async/summary.py) are what the writer
writes, what the reader reads and what docs/results-format.md documents."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from pydantic import BaseModel

from swarm_async import telemetry
from swarm_async.report.loader import load_run
from swarm_async.summary import RunSummary
from swarm_async.telemetry import TRAJECTORY_COLUMNS, Column
from tests.agents.conftest import ROOT, events_of, example1, run_in_memory, summary_of

DOC = (ROOT / "docs" / "results-format.md").read_text(encoding="utf-8")
NAMES = set(re.findall(r"`([A-Za-z_0-9]+)`", DOC)) | set(re.findall(r'"([A-Za-z_0-9]+)":', DOC))


def documented_columns() -> list[tuple[str, str]]:
    """(name, unit) of each row of the trajectory.csv table in the docs, in order."""
    section = DOC.split("## trajectory.csv", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| `([A-Za-z_0-9]+)` \| ([^|]+?) \|", section, re.M)


def model_keys(model: type[BaseModel]) -> set[str]:
    """Every key a model writes (aliases), nested models included."""
    keys: set[str] = set()
    for name, info in model.model_fields.items():
        keys.add(info.alias or name)
        for arg in (info.annotation, *getattr(info.annotation, "__args__", ())):
            for inner in (arg, *getattr(arg, "__args__", ())):
                if isinstance(inner, type) and issubclass(inner, BaseModel):
                    keys |= model_keys(inner)
    return keys


def test_the_docs_table_is_the_column_declaration() -> None:
    assert documented_columns() == [(c.name, c.unit) for c in TRAJECTORY_COLUMNS]


def test_writer_and_reader_follow_the_column_declaration(clean_short_run: Path) -> None:
    with open(clean_short_run / "trajectory.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0] == [c.name for c in TRAJECTORY_COLUMNS]
    data = load_run(clean_short_run)
    numeric = [c.name for c in TRAJECTORY_COLUMNS
               if c.kind != "text" and c.name not in ("tick", "t", "uav")]
    for track in data.uavs.values():
        assert sorted(track.columns) == sorted(numeric)
    body = [dict(zip(rows[0], r)) for r in rows[1:]]
    first = {int(r["uav"]): r for r in body if r["tick"] == "0"}
    for uid, row in first.items():
        for name in numeric:
            cell = row[name]
            read = data.uavs[uid].columns[name][0]
            assert (np.isnan(read) if cell == "" else read == float(cell)), (uid, name)


def test_a_column_added_to_the_declaration_is_written_and_read(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """The one change a new column needs: its declaration (here a number and a text)."""
    extra = Column("speed_above_cruise", "m/s", "float", lambda r: r.state[2] - 25.0)
    role = Column("role", "–", "text", lambda r: "tracker" if r.tracker else "wing")
    monkeypatch.setattr(telemetry, "TRAJECTORY_COLUMNS", (*TRAJECTORY_COLUMNS, extra, role))
    out = tmp_path / "run"
    run_in_memory(example1(duration_s=5.0), out)
    with open(out / "trajectory.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[-2:] == ["speed_above_cruise", "role"]
    data = load_run(out)
    assert data.warnings == ()
    for uid, track in data.uavs.items():
        np.testing.assert_allclose(track.columns["speed_above_cruise"], track.v - 25.0, atol=1e-5)
        assert track.texts["role"] == tuple("tracker" if f else "wing" for f in track.tracker)


def test_every_summary_field_is_written_read_and_documented(clean_short_run: Path) -> None:
    raw = json.loads((clean_short_run / "summary.json").read_text(encoding="utf-8"))
    declared = [info.alias or name for name, info in RunSummary.model_fields.items()]
    # the writer: every field in declaration order (dead_processes is launch's only,
    # network that of runs with [network.radio])
    assert list(raw) == [k for k in declared if k not in ("dead_processes", "network")]
    # the reader: the file parses back to the same model
    summary = summary_of(clean_short_run)
    assert summary.as_file_object() == raw and json.loads(summary.to_json()) == raw
    # the docs: every key of the model and its nested records
    assert sorted(model_keys(RunSummary) - NAMES) == []


def test_every_event_type_is_declared_and_documented(clean_short_run: Path) -> None:
    seen = {e["type"] for e in events_of(clean_short_run)}
    assert seen <= set(telemetry.EVENT_TYPES)
    missing = [t for t in telemetry.EVENT_TYPES if not re.search(rf"^- `{t}`|/ `{t}`", DOC, re.M)]
    assert missing == []
