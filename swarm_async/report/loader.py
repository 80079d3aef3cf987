"""Read a results folder (docs/results-format.md, schema 1) into a frozen :class:`RunData`.

The loader only reads. It is strict about what makes a folder a results folder
(``trajectory.csv`` with its key columns, ``summary.json`` of a known schema when present)
and tolerant about everything else: a missing optional file, column or scenario key becomes
a warning and the matching overlay is skipped. An interrupted run is expected: a partially
written last row and an incomplete final tick are dropped.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

SCHEMA = 1

#: Columns without which ``trajectory.csv`` cannot be reported.
REQUIRED_COLUMNS: tuple[str, ...] = ("tick", "t", "uav", "px", "py")

#: Numeric per-UAV columns of ``trajectory.csv`` (``fired`` is the only text column).
NUMERIC_COLUMNS: tuple[str, ...] = (
    "px", "py", "v", "theta", "a", "omega", "tracker", "solved",
    "vt_s", "vt_x", "vt_y", "vt_speed", "S", "S_star", "on_arc", "solve_ms",
    "msg_sent", "msg_received", "msg_dropped", "msg_late", "msg_rejected", "agent_alive",
)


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
    fired: tuple[tuple[str, ...], ...]

    def __getattr__(self, name: str) -> np.ndarray:
        cols = object.__getattribute__(self, "columns")
        if name in cols:
            return cols[name]
        raise AttributeError(name)

    def has(self, name: str) -> bool:
        """True if the column holds at least one finite value."""
        col = self.columns.get(name)
        return col is not None and bool(np.isfinite(col).any())


@dataclass(frozen=True)
class Edge:
    """A neighbour edge (a, b) with its desired distance (m) and angle (deg), if known."""

    a: int
    b: int
    distance_m: float | None
    angle_deg: float | None

    @property
    def label(self) -> str:
        return f"d{self.a}{self.b}" if self.a < 10 and self.b < 10 else f"d{self.a}-{self.b}"


@dataclass(frozen=True)
class Obstacle:
    """A circular obstacle: centre (m), radius R (m) and safe distance dR (m, if known)."""

    id: str
    center: tuple[float, float]
    radius_m: float
    safe_distance_m: float | None


@dataclass(frozen=True)
class Limits:
    """Control and speed limits (SI: m/s², rad/s, m/s); None where the scenario lacks them."""

    a_max: float | None = None
    omega_max: float | None = None
    v_min: float | None = None
    v_max: float | None = None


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
    edges: tuple[Edge, ...]
    edges_from_scenario: bool
    obstacles: tuple[Obstacle, ...]
    limits: Limits
    virtual_path: np.ndarray | None
    scenario: Mapping[str, Any]
    summary: Mapping[str, Any]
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

    def events_of(self, kind: str) -> list[Mapping[str, Any]]:
        """The events of one ``type``, in file order."""
        return [e for e in self.events if e.get("type") == kind]


# --------------------------------------------------------------------------- helpers


def _num(text: str) -> float:
    """Parse a CSV cell: empty -> NaN, otherwise float (raises ValueError if malformed)."""
    text = text.strip()
    return math.nan if text == "" else float(text)


def _opt_float(value: Any) -> float | None:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ReportError(f"{path.name} in {path.parent} is not valid JSON: {exc}") from exc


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
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ReportError(f"{path.name} in {path.parent} lacks required column(s): {', '.join(missing)}")
    # solve_ms is no column of schema 1 any more (wall time broke byte-identical logs);
    # it is read when an older folder has it, and is otherwise in summary.json / events
    absent = [c for c in (*NUMERIC_COLUMNS, "fired") if c not in header and c != "solve_ms"]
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
        i: {c: np.full(len(ticks), np.nan) for c in NUMERIC_COLUMNS} for i in ids
    }
    fired: dict[int, list[tuple[str, ...]]] = {i: [()] * len(ticks) for i in ids}
    bad_cells = 0
    for row, k, u in zip(rows, tick_col, uav_col):
        j = pos[int(k)]
        t[j] = float(row[index["t"]])
        target = cols[int(u)]
        for c in NUMERIC_COLUMNS:
            if c in index:
                try:
                    target[c][j] = _num(row[index[c]])
                except ValueError:
                    bad_cells += 1
        if "fired" in index:
            fired[int(u)][j] = tuple(x.strip() for x in row[index["fired"]].split("|") if x.strip())
    if bad_cells:
        warnings.append(f"{path.name}: {bad_cells} unreadable cell(s) read as empty")
    holes = [i for i in ids if np.isnan(cols[i]["px"]).any()]
    if holes:
        warnings.append(f"{path.name}: UAV(s) {', '.join(map(str, holes))} lack rows at some ticks")
    uavs = {
        i: UavTrack(id=i, columns=MappingProxyType(cols[i]), fired=tuple(fired[i])) for i in ids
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


def _read_summary(path: Path, warnings: list[str]) -> dict[str, Any]:
    """Parse ``summary.json`` and check its schema; an absent summary is a warning."""
    if not path.is_file():
        warnings.append(
            f"{path.name} is missing (run killed?): counts are taken from trajectory.csv"
        )
        return {}
    summary = _read_json(path)
    if not isinstance(summary, dict):
        raise ReportError(f"{path.name} in {path.parent} is not a JSON object")
    if "schema" not in summary:
        raise ReportError(f"{path.name} in {path.parent} has no 'schema' key")
    if summary["schema"] != SCHEMA:
        raise ReportError(
            f"{path.name} in {path.parent} has unknown schema {summary['schema']!r}"
            f" (this report reads schema {SCHEMA})"
        )
    return summary


def _read_scenario(path: Path, warnings: list[str]) -> dict[str, Any]:
    if not path.is_file():
        warnings.append(f"{path.name} is missing: edges, limits and obstacles are not drawn")
        return {}
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        warnings.append(f"{path.name} is not valid JSON ({exc}): scenario overlays skipped")
        return {}
    if not isinstance(obj, dict):
        warnings.append(f"{path.name} is not a JSON object: scenario overlays skipped")
        return {}
    return obj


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
                pts.append((_num(row.get("s") or ""), float(row["x"]), float(row["y"])))
            except (TypeError, ValueError):
                continue
    if not pts:
        warnings.append(f"{path.name} has no points: the virtual trajectory is not drawn")
        return None
    return np.array(pts, dtype=float)


def _scenario_edges(scenario: Mapping[str, Any], warnings: list[str]) -> list[Edge] | None:
    raw = (scenario.get("formation") or {}).get("edges") if isinstance(scenario.get("formation"), dict) else None
    if not isinstance(raw, list) or not raw:
        if scenario:
            warnings.append("scenario.json has no formation.edges: all UAV pairs are plotted, no desired distances")
        return None
    edges: list[Edge] = []
    for e in raw:
        try:
            a, b = int(e["a"]), int(e["b"])
        except (TypeError, KeyError, ValueError):
            warnings.append(f"scenario.json: unreadable formation edge {e!r} skipped")
            continue
        dist = _opt_float(e.get("distance_m"))
        angle = _opt_float(e.get("angle_deg"))
        if dist is None:
            warnings.append(f"scenario.json: edge ({a}, {b}) has no distance_m: no desired line")
        edges.append(Edge(a, b, dist, angle))
    return edges or None


def _scenario_limits(scenario: Mapping[str, Any], warnings: list[str]) -> Limits:
    mpc = scenario.get("mpc") if isinstance(scenario.get("mpc"), dict) else {}
    raw = mpc.get("limits") if isinstance(mpc.get("limits"), dict) else scenario.get("limits")
    if not isinstance(raw, dict):
        if scenario:
            warnings.append("scenario.json has no mpc.limits: limit lines are not drawn")
        return Limits()
    omega = _opt_float(raw.get("omega_max"))
    if omega is None:  # tolerate a degree-valued key (e.g. omega_max_deg_s)
        for key, value in raw.items():
            if key.startswith("omega_max") and "deg" in key and _opt_float(value) is not None:
                omega = math.radians(float(value))
                break
    limits = Limits(
        a_max=_opt_float(raw.get("a_max")),
        omega_max=omega,
        v_min=_opt_float(raw.get("v_min")),
        v_max=_opt_float(raw.get("v_max")),
    )
    lacking = [k for k, v in vars(limits).items() if v is None]
    if lacking:
        warnings.append(f"scenario.json: mpc.limits lacks {', '.join(lacking)}: those lines are not drawn")
    return limits


def _scenario_obstacles(scenario: Mapping[str, Any], warnings: list[str]) -> list[Obstacle]:
    """Obstacles from ``obstacles.items`` (the scenario schema) or a plain ``obstacles`` list."""
    raw = scenario.get("obstacles")
    if isinstance(raw, dict):
        raw = raw.get("items", [])
    if raw is None:
        return []
    if not isinstance(raw, list):
        warnings.append("scenario.json: obstacles is not a list: obstacles are not drawn")
        return []
    out: list[Obstacle] = []
    for n, o in enumerate(raw, start=1):
        try:
            cx, cy = (float(c) for c in (o["center_m"] if "center_m" in o else o["center"]))
            radius = float(o["radius_m"])
        except (TypeError, KeyError, ValueError):
            warnings.append(f"scenario.json: unreadable obstacle {o!r} skipped")
            continue
        safe = _opt_float(o.get("safe_distance_m"))
        if safe is None:
            warnings.append(f"scenario.json: obstacle {o.get('id', n)} has no safe_distance_m")
        out.append(Obstacle(str(o.get("id", n)), (cx, cy), radius, safe))
    return out


def _sample_time(t: np.ndarray, ticks: np.ndarray, configured: Any) -> float:
    """Ts from the ticks (t = k Ts), else the scenario's ``run.ts_s``, else 1.0."""
    ok = np.isfinite(t) & (ticks > 0)
    if ok.any():
        ts = float(np.median(t[ok] / ticks[ok]))
        if ts > 0:
            return ts
    return _opt_float(configured) or 1.0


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
    edges = _scenario_edges(scenario, warnings)
    from_scenario = edges is not None
    if edges is not None:
        unknown = [e for e in edges if e.a not in traj.uavs or e.b not in traj.uavs]
        if unknown:
            warnings.append(
                "scenario.json: edge(s) with UAVs absent from trajectory.csv skipped: "
                + ", ".join(f"({e.a}, {e.b})" for e in unknown)
            )
            edges = [e for e in edges if e not in unknown]
    else:
        edges = [Edge(a, b, None, None) for n, a in enumerate(ids) for b in ids[n + 1:]]

    end = next((e for e in reversed(events) if e.get("type") == "run_end"), None)
    if "complete" in summary:
        complete = bool(summary["complete"])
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

    run_cfg = scenario.get("run") if isinstance(scenario.get("run"), dict) else {}
    name = (
        summary.get("scenario") or run_cfg.get("name") or scenario.get("name")
        or start.get("scenario") or run_dir.name
    )
    return RunData(
        run_dir=run_dir,
        scenario_name=str(name),
        ticks=traj.ticks,
        t=traj.t,
        ts=_sample_time(traj.t, traj.ticks, run_cfg.get("ts_s")),
        uav_ids=ids,
        uavs=MappingProxyType(traj.uavs),
        edges=tuple(edges),
        edges_from_scenario=from_scenario,
        obstacles=tuple(_scenario_obstacles(scenario, warnings)),
        limits=_scenario_limits(scenario, warnings),
        virtual_path=virtual_path,
        scenario=MappingProxyType(scenario),
        summary=MappingProxyType(summary),
        events=events,
        complete=complete,
        end_reason=str(end_reason) if end_reason is not None else None,
        dropped_partial_tick=traj.dropped_partial_tick,
        warnings=tuple(warnings),
    )
