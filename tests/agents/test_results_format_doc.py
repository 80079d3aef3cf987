"""docs/results-format.md describes what a run really writes: every trajectory column,
every summary.json key and every event type of a real results folder is documented."""

from __future__ import annotations

import re
from pathlib import Path

from agents.recorder import TRAJECTORY_COLUMNS
from tests.agents.conftest import ROOT, events_of, summary_of

DOC = (ROOT / "docs" / "results-format.md").read_text(encoding="utf-8")
NAMES = set(re.findall(r"`([A-Za-z_0-9]+)`", DOC)) | set(re.findall(r'"([A-Za-z_0-9]+)":', DOC))
# event types emitted by the world that a short clean run does not show
RARE_EVENTS = {"agent_missed", "agents_missing", "agent_lost", "agent_joined", "rejected",
               "handover", "obstacle_detected", "fault"}


def test_every_trajectory_column_is_documented() -> None:
    assert sorted(set(TRAJECTORY_COLUMNS) - NAMES) == []


def test_every_summary_key_is_documented(clean_short_run: Path) -> None:
    s = summary_of(clean_short_run)
    keys = set(s) | set(s.formation) | set(s.solve_time_ms) | {"dead_processes"}
    for u in s.uavs.values():
        keys |= set(u) | set(u.messages) | set(u.traffic)
    assert sorted(keys - NAMES) == []


def test_every_event_type_is_documented(clean_short_run: Path) -> None:
    types = {e["type"] for e in events_of(clean_short_run)} | RARE_EVENTS
    missing = [t for t in sorted(types) if not re.search(rf"^- `{t}`|/ `{t}`", DOC, re.M)]
    assert missing == []
