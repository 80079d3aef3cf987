"""``swarm-async export RUN_DIR --mcap [OUT]``: one MCAP file of a results folder.

Reads the folder only (scenario.json, trajectory.csv, events.jsonl, summary.json; see
docs/results-format.md) and writes the channels of :mod:`swarm_async.export.foxglove_channels`
with the Foxglove SDK, stamped in simulated time. Open the file in Foxglove with the layout
docs/foxglove_layout.json.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from swarm_async.export import require_foxglove
from swarm_async.scenario import ScenarioError, parse_scenario
from swarm_async.scene import Scene, scene_of
from swarm_async.summary import RunSummary
from swarm_async.telemetry import columns

if TYPE_CHECKING:
    from swarm_async.export.foxglove_channels import TickFrame



class ExportError(ValueError):
    """The folder cannot be exported (the message names the file)."""


@dataclass(frozen=True)
class ExportResult:
    path: Path
    ticks: int
    rows: int
    events: int


def default_mcap_path(run_dir: Path) -> Path:
    return run_dir / "run.mcap"


def _value(kind: str | None, text: str) -> Any:
    """A ``trajectory.csv`` cell as the JSON value of its declared kind
    (swarm_async/telemetry.py); a column not declared is read as a number."""
    if kind == "text":
        return text
    if text == "":
        return None
    if kind == "int":
        return int(text)
    if kind == "flag":
        return text == "1"
    value = float(text)
    return value if math.isfinite(value) else None


def read_scene(run_dir: Path) -> Scene:
    path = run_dir / "scenario.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ExportError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ExportError(f"{path}: not JSON: {exc}") from None
    try:
        return scene_of(parse_scenario(data, path))
    except ScenarioError as exc:
        raise ExportError(exc.render()) from None


def read_ticks(run_dir: Path) -> list[list[dict[str, Any]]]:
    """trajectory.csv as one list of rows per tick, in file order; a row cut short by an
    interrupted run (missing fields) is left out."""
    path = run_dir / "trajectory.csv"
    try:
        f = open(path, newline="", encoding="utf-8")
    except OSError as exc:
        raise ExportError(f"{path}: cannot read: {exc.strerror or exc}") from None
    ticks: list[list[dict[str, Any]]] = []
    with f:
        reader = csv.reader(f)
        header = next(reader, None)
        if not header or not {"tick", "t", "uav", "px", "py", "theta"} <= set(header):
            raise ExportError(f"{path}: not a trajectory.csv (needs columns tick, t, uav, px, py, theta)")
        kinds = {c.name: c.kind for c in columns()}
        for line_no, fields in enumerate(reader, start=2):
            if len(fields) != len(header):
                continue  # the last line of an interrupted run
            try:
                row = {c: _value(kinds.get(c), v) for c, v in zip(header, fields)}
            except ValueError:
                raise ExportError(f"{path}:{line_no}: not a number in {fields!r}") from None
            if row["px"] is None or row["py"] is None:
                continue
            if not ticks or ticks[-1][0]["tick"] != row["tick"]:
                ticks.append([])
            ticks[-1].append(row)
    return ticks


def read_events(run_dir: Path) -> list[dict[str, Any]]:
    path = run_dir / "events.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue  # the last line of an interrupted run
    return out


def tick_frames(scene: Scene, ticks: list[list[dict[str, Any]]]) -> Iterator[TickFrame]:
    """One :class:`TickFrame` per tick of trajectory.csv. The virtual target and the
    reference heading are the single tracker's (the last one known when there is none or
    several), as the world computes them."""
    from swarm_async.export.foxglove_channels import TickFrame, UavFrame, formation_figures

    target_s: float | None = None
    vt: tuple[float, float] | None = None
    for rows in ticks:
        trackers = [r for r in rows if r.get("tracker")]
        if len(trackers) == 1 and trackers[0].get("vt_s") is not None:
            target_s = trackers[0]["vt_s"]
            if trackers[0].get("vt_x") is not None:
                vt = (trackers[0]["vt_x"], trackers[0]["vt_y"])
        psi = float(scene.path.heading(target_s if target_s is not None else 0.0))
        uavs = [UavFrame(id=r["uav"], x=r["px"], y=r["py"], theta=r["theta"] or 0.0,
                         tracker=bool(r.get("tracker")), alive=r.get("agent_alive", True) is not False,
                         numbers=r) for r in rows]
        xy = {u.id: (u.x, u.y) for u in uavs}
        tick, t = rows[0]["tick"], rows[0]["t"]
        yield TickFrame(tick=tick, t=t, uavs=uavs, vt=vt,
                        formation=formation_figures(scene, tick, t, xy, psi, [u.id for u in uavs if u.tracker]))


def export_mcap(run_dir: Path, out: Path | None = None) -> ExportResult:
    """Write ``out`` (default RUN_DIR/run.mcap) from the results folder ``run_dir``."""
    require_foxglove()
    import foxglove

    from swarm_async.export.foxglove_channels import SwarmChannels

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ExportError(f"{run_dir}: not a results folder (no such directory)")
    scene = read_scene(run_dir)
    ticks = read_ticks(run_dir)
    events = read_events(run_dir)
    summary_path = run_dir / "summary.json"
    summary = RunSummary.read(summary_path).as_file_object() if summary_path.exists() else None
    out = Path(out) if out is not None else default_mcap_path(run_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    context = foxglove.Context()
    writer = foxglove.open_mcap(out, allow_overwrite=True, context=context)
    try:
        channels = SwarmChannels(context, scene)
        channels.log_static(0.0)
        pending = sorted(events, key=lambda e: (e.get("tick", 0)))
        k = 0
        last_t = 0.0
        for frame in tick_frames(scene, ticks):
            while k < len(pending) and pending[k].get("tick", 0) <= frame.tick:
                channels.log_event(pending[k])
                k += 1
            channels.log_frame(frame)
            last_t = frame.t
        for event in pending[k:]:
            channels.log_event(event)
            last_t = max(last_t, float(event.get("t", 0.0)))
        if summary is not None:
            channels.log_summary(last_t, summary)
    finally:
        writer.close()
    return ExportResult(out, len(ticks), sum(len(r) for r in ticks), len(events))


def export_after_run(run_dir: Path, mcap: str | None) -> None:
    """``run``/``launch --mcap [OUT]``: export the folder just written (``mcap`` "" for the
    default RUN_DIR/run.mcap; None: nothing to do)."""
    if mcap is None:
        return
    result = export_mcap(run_dir, Path(mcap) if mcap else None)
    print(f"mcap: {result.path} ({result.ticks} ticks, {result.rows} poses, {result.events} events)")
