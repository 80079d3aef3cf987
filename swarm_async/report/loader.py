"""Read a results folder (docs/results-format.md, schema 1) into a frozen :class:`RunData`.

The loader only reads, and reads each file with the declaration its writer used: the
columns of :mod:`swarm_async.telemetry`, ``summary.json`` as a
:class:`~swarm_async.summary.RunSummary`, ``scenario.json`` with the scenario schema
(:class:`~swarm_async.scenario.Scenario`). It is strict about what makes a folder a results
folder (``trajectory.csv`` with its required columns, ``summary.json`` of a known schema when
present) and tolerant about a missing or unreadable optional file: a warning, and the
overlays drawn from it are skipped. An interrupted run is expected: a partially written last
row and an incomplete final tick are dropped.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np
from swarm_async.scenario import EdgeConfig, Obstacle, Scenario, ScenarioError, parse_scenario
from swarm_async.summary import RunSummary, RunSummaryError
from swarm_async import telemetry
from swarm_async.telemetry import parse_cell

KEY_COLUMNS = ("tick", "t", "uav")


def required_columns() -> tuple[str, ...]:
    """Columns without which ``trajectory.csv`` cannot be reported (as declared)."""
    return tuple(c.name for c in telemetry.columns() if c.required)


def numeric_columns() -> tuple[str, ...]:
    """Per-UAV columns read as numbers (NaN where empty), the key columns aside."""
    return tuple(c.name for c in telemetry.columns()
                 if c.kind != "text" and c.name not in KEY_COLUMNS)


def text_columns() -> tuple[str, ...]:
    """Columns read as text: ``fired``, the conditions joined by ``|``."""
    return tuple(c.name for c in telemetry.columns() if c.kind == "text")


class ReportError(ValueError):
    """The folder is not a results folder this report can read (message names the file)."""


@dataclass(frozen=True)
class UavTrack:
    """One UAV's columns of ``trajectory.csv``, aligned with :attr:`RunData.ticks`.

    Numeric arrays are float (NaN where the value was empty, the column absent or the UAV had
    no row at that tick); ``theta`` in rad, ``omega`` in rad/s as in the file.
    """

    id: int
    columns: Mapping[str, np.ndarray]
    texts: Mapping[str, tuple[str, ...]]  # the text columns, one cell per tick ("" if none)

    @cached_property
    def fired(self) -> tuple[tuple[str, ...], ...]:
        """Per tick, the conditions that fired (the ``fired`` cell split at ``|``)."""
        return tuple(tuple(x.strip() for x in cell.split("|") if x.strip())
                     for cell in self.texts["fired"])

    def __getattr__(self, name: str) -> np.ndarray:
        cols: Mapping[str, np.ndarray] = object.__getattribute__(self, "columns")
        if name in cols:
            return cols[name]
        raise AttributeError(name)

    def has(self, name: str) -> bool:
        """True if the column holds at least one finite value."""
        col = self.columns.get(name)
        return col is not None and bool(np.isfinite(col).any())


@dataclass(frozen=True)
class RunData:
    """Everything the report needs from one results folder."""

    run_dir: Path
    scenario_name: str
    ticks: np.ndarray
    t: np.ndarray
    ts: float
    uav_ids: tuple[int, ...]
    uavs: Mapping[int, UavTrack]
    virtual_path: np.ndarray | None
    scenario: Scenario | None  # None: scenario.json missing or not valid (a warning says)
    summary: RunSummary | None  # None: no summary.json (a killed run)
    events: tuple[Mapping[str, Any], ...]
    complete: bool
    end_reason: str | None
    dropped_partial_tick: bool
    warnings: tuple[str, ...] = field(default=())

    @property
    def tracker_id(self) -> np.ndarray:
        """Tracker UAV id per tick (float; NaN when no UAV or more than one holds the role)."""
        flags = np.array([np.nan_to_num(self.uavs[i].tracker) > 0.5 for i in self.uav_ids])
        out = np.full(len(self.ticks), np.nan)
        single = flags.sum(axis=0) == 1
        ids = np.asarray(self.uav_ids, dtype=float)
        out[single] = ids[np.argmax(flags[:, single], axis=0)]
        return out

    @property
    def edges(self) -> tuple[EdgeConfig, ...]:
        """The formation's neighbour edges between UAVs of the trajectory (none without a
        scenario)."""
        if self.scenario is None:
            return ()
        return tuple(e for e in self.scenario.formation.edges
                     if e.a in self.uavs and e.b in self.uavs)

    @property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        """The UAV pairs whose distance is plotted: the edges, else every pair."""
        if self.edges:
            return tuple((e.a, e.b) for e in self.edges)
        ids = self.uav_ids
        return tuple((a, b) for n, a in enumerate(ids) for b in ids[n + 1:])

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(self.scenario.obstacles.items) if self.scenario is not None else ()

    def events_of(self, kind: str) -> list[Mapping[str, Any]]:
        """The events of one ``type``, in file order."""
        return [e for e in self.events if e.get("type") == kind]


# --------------------------------------------------------------------------- trajectory


@dataclass
class _Trajectory:
    ticks: np.ndarray
    t: np.ndarray
    uavs: dict[int, UavTrack]
    dropped_partial_tick: bool


def _read_trajectory(path: Path, expected_uavs: list[int] | None, warnings: list[str]) -> _Trajectory:
    """Parse ``trajectory.csv``; drop a partially written last row and an incomplete last tick."""
    if not path.is_file():
        raise ReportError(f"not a results folder: {path.name} is missing in {path.parent}")
    text = path.read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise ReportError(f"{path.name} in {path.parent} is empty (no header)")
    header = next(csv.reader([lines[0]]))
    header = [h.strip() for h in header]
    missing = [c for c in required_columns() if c not in header]
    if missing:
        raise ReportError(f"{path.name} in {path.parent} lacks required column(s): {', '.join(missing)}")
    numeric = numeric_columns()
    absent = [c for c in (*numeric, *text_columns()) if c not in header]
    if absent:
        warnings.append(f"{path.name}: column(s) absent, their plots are empty: {', '.join(absent)}")
    index = {name: i for i, name in enumerate(header)}

    body = lines[1:]
    # A file not ending in a newline was cut mid-write: its last line may be truncated.
    if body and not text.endswith("\n"):
        body = body[:-1]
        warnings.append(f"{path.name}: dropped the partially written last row")
    rows: list[list[str]] = []
    bad = 0
    for row in csv.reader(io.StringIO("\n".join(body))):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            bad += 1
            continue
        try:
            int(row[index["tick"]]), int(row[index["uav"]]), float(row[index["t"]])
        except ValueError:
            bad += 1
            continue
        rows.append(row)
    if bad:
        warnings.append(f"{path.name}: skipped {bad} malformed row(s)")
    if not rows:
        raise ReportError(f"{path.name} in {path.parent} has no data rows")

    tick_col = np.array([int(r[index["tick"]]) for r in rows])
    uav_col = np.array([int(r[index["uav"]]) for r in rows])
    ids = sorted(set(uav_col.tolist()) | set(expected_uavs or []))

    # Drop an incomplete final tick (interrupted while writing it).
    dropped = False
    last = tick_col.max()
    if len(set(uav_col[tick_col == last].tolist())) < len(ids) and len(np.unique(tick_col)) > 1:
        keep = tick_col != last
        rows = [r for r, k in zip(rows, keep) if k]
        tick_col, uav_col = tick_col[keep], uav_col[keep]
        dropped = True
        warnings.append(f"{path.name}: dropped the incomplete final tick {last}")

    ticks = np.unique(tick_col)
    pos = {int(k): i for i, k in enumerate(ticks)}
    t = np.full(len(ticks), np.nan)
    cols: dict[int, dict[str, np.ndarray]] = {
        i: {c: np.full(len(ticks), np.nan) for c in numeric} for i in ids
    }
    text_cols = text_columns()
    texts: dict[int, dict[str, list[str]]] = {
        i: {c: [""] * len(ticks) for c in text_cols} for i in ids
    }
    bad_cells = 0
    for row, k, u in zip(rows, tick_col, uav_col):
        j = pos[int(k)]
        t[j] = float(row[index["t"]])
        target = cols[int(u)]
        for c in numeric:
            if c in index:
                try:
                    target[c][j] = parse_cell(row[index[c]])
                except ValueError:
                    bad_cells += 1
        for c in text_cols:
            if c in index:
                texts[int(u)][c][j] = row[index[c]]
    if bad_cells:
        warnings.append(f"{path.name}: {bad_cells} unreadable cell(s) read as empty")
    holes = [i for i in ids if np.isnan(cols[i]["px"]).any()]
    if holes:
        warnings.append(f"{path.name}: UAV(s) {', '.join(map(str, holes))} lack rows at some ticks")
    uavs = {
        i: UavTrack(id=i, columns=MappingProxyType(cols[i]),
                    texts=MappingProxyType({c: tuple(v) for c, v in texts[i].items()}))
        for i in ids
    }
    return _Trajectory(ticks=ticks, t=t, uavs=uavs, dropped_partial_tick=dropped)


# --------------------------------------------------------------------------- other files


def _read_events(path: Path, warnings: list[str]) -> tuple[Mapping[str, Any], ...]:
    """Parse ``events.jsonl``, skipping unreadable lines (a cut last line is normal)."""
    if not path.is_file():
        warnings.append(f"{path.name} is missing: run metadata and handovers come from elsewhere")
        return ()
    out: list[Mapping[str, Any]] = []
    bad = 0
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(obj, dict):
            out.append(obj)
        else:
            bad += 1
    if bad:
        warnings.append(f"{path.name}: skipped {bad} unreadable line(s)")
    return tuple(out)


def _read_summary(path: Path, warnings: list[str]) -> RunSummary | None:
    """Parse ``summary.json`` as a :class:`RunSummary`; an absent summary is a warning."""
    if not path.is_file():
        warnings.append(
            f"{path.name} is missing (run killed?): counts are taken from trajectory.csv"
        )
        return None
    try:
        return RunSummary.read(path)
    except RunSummaryError as exc:
        raise ReportError(str(exc)) from None


def _read_scenario(path: Path, warnings: list[str]) -> Scenario | None:
    """Parse ``scenario.json`` with the scenario schema; missing or invalid is a warning
    (naming the fields) and the overlays drawn from the scenario are skipped."""
    if not path.is_file():
        warnings.append(f"{path.name} is missing: edges, limits and obstacles are not drawn")
        return None
    try:
        return parse_scenario(json.loads(path.read_text(encoding="utf-8")), path)
    except json.JSONDecodeError as exc:
        problem = f"is not valid JSON ({exc})"
    except ScenarioError as exc:
        problem = "does not match the scenario schema (" + "; ".join(exc.problems[:5]) + ")"
    warnings.append(f"{path.name} {problem}: edges, limits and obstacles are not drawn")
    return None


def _read_virtual_path(path: Path, warnings: list[str]) -> np.ndarray | None:
    """``virtual_path.csv`` as an (N, 3) array of s, x, y; None (and a warning) if unusable."""
    if not path.is_file():
        warnings.append(f"{path.name} is missing: the virtual trajectory is not drawn")
        return None
    pts: list[tuple[float, float, float]] = []
    with path.open(encoding="utf-8", newline="") as fh:
        reader = csv.DictReader(fh)
        if not reader.fieldnames or not {"x", "y"} <= {f.strip() for f in reader.fieldnames}:
            warnings.append(f"{path.name} lacks x,y columns: the virtual trajectory is not drawn")
            return None
        for row in reader:
            row = {(k or "").strip(): v for k, v in row.items()}
            try:
                pts.append((parse_cell(row.get("s") or ""), float(row["x"]), float(row["y"])))
            except (TypeError, ValueError):
                continue
    if not pts:
        warnings.append(f"{path.name} has no points: the virtual trajectory is not drawn")
        return None
    return np.array(pts, dtype=float)


def _sample_time(t: np.ndarray, ticks: np.ndarray, configured: float | None) -> float:
    """Ts from the ticks (t = k Ts), else the scenario's ``run.ts_s``, else 1.0."""
    ok = np.isfinite(t) & (ticks > 0)
    if ok.any():
        ts = float(np.median(t[ok] / ticks[ok]))
        if ts > 0:
            return ts
    return configured or 1.0


# --------------------------------------------------------------------------- entry point


def load_run(run_dir: Path | str) -> RunData:
    """Read the results folder ``run_dir``; raises :class:`ReportError` if it is not one."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ReportError(f"{run_dir} is not a directory")
    warnings: list[str] = []
    summary = _read_summary(run_dir / "summary.json", warnings)
    events = _read_events(run_dir / "events.jsonl", warnings)
    start = next((e for e in events if e.get("type") == "run_start"), {})
    expected = start.get("uavs") if isinstance(start.get("uavs"), list) else None
    try:
        expected_ids = [int(i) for i in expected] if expected else None
    except (TypeError, ValueError):
        expected_ids = None
    traj = _read_trajectory(run_dir / "trajectory.csv", expected_ids, warnings)
    scenario = _read_scenario(run_dir / "scenario.json", warnings)
    virtual_path = _read_virtual_path(run_dir / "virtual_path.csv", warnings)

    ids = tuple(sorted(traj.uavs))
    if scenario is not None:
        unknown = [e for e in scenario.formation.edges
                   if e.a not in traj.uavs or e.b not in traj.uavs]
        if unknown:
            warnings.append(
                "scenario.json: edge(s) with UAVs absent from trajectory.csv skipped: "
                + ", ".join(f"({e.a}, {e.b})" for e in unknown)
            )

    end = next((e for e in reversed(events) if e.get("type") == "run_end"), None)
    if summary is not None:
        complete = summary.complete
    elif end is not None:
        complete = bool(end.get("complete"))
    else:
        complete = False
    if traj.dropped_partial_tick and complete:
        warnings.append("summary says complete, yet the last tick was partial: reported as interrupted")
        complete = False
    end_reason = end.get("reason") if end is not None else None
    if end_reason is None and not complete:
        end_reason = "interrupted"

    name = (
        (summary.scenario if summary is not None else None)
        or (scenario.run.name if scenario is not None else None)
        or start.get("scenario") or run_dir.name
    )
    return RunData(
        run_dir=run_dir,
        scenario_name=str(name),
        ticks=traj.ticks,
        t=traj.t,
        ts=_sample_time(traj.t, traj.ticks, scenario.run.ts_s if scenario is not None else None),
        uav_ids=ids,
        uavs=MappingProxyType(traj.uavs),
        virtual_path=virtual_path,
        scenario=scenario,
        summary=summary,
        events=events,
        complete=complete,
        end_reason=str(end_reason) if end_reason is not None else None,
        dropped_partial_tick=traj.dropped_partial_tick,
        warnings=tuple(warnings),
    )
