"""The telemetry of a run, declared once: the ``trajectory.csv`` columns and the event types.

Each :class:`Column` names its unit, where its value comes from (a function of the
:class:`UavTick` the world assembles for one UAV at one tick) and how it is written. The
world fills :class:`UavTick`, the recorder writes :data:`TRAJECTORY_COLUMNS` in order with
:func:`format_cell`, the report reads the columns by their declared kind, and
tests/agents/test_results_format_doc.py checks docs/results-format.md against this table.
Adding a column is adding one :class:`Column` here (and its line in the docs).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from swarm_async.formatting import format_number

ColumnKind = Literal["int", "float", "flag", "text"]
CellValue = int | float | bool | str | None


@dataclass(frozen=True)
class UavTick:
    """What the world knows of one UAV at one tick (SI units: m, s, rad, m/s, m/s², rad/s).

    ``state`` is the true state (px, py, v, theta) at t = tick Ts, before the control;
    ``control`` the (a, omega) applied over [t, t + Ts); the ``target_*``, ``distance_*``
    and ``on_arc`` fields are the UAV's own report (None when it never answered or did not
    answer this tick); ``counters`` its last reported message counters (sent, received,
    dropped, late, rejected), None before its first answer.
    """

    tick: int
    t: float
    uav: int
    state: tuple[float, float, float, float]
    control: tuple[float, float]
    tracker: bool
    answered: bool
    solved: bool
    fired: tuple[str, ...]
    target_s: float | None
    target_xy: tuple[float | None, float | None]
    target_speed: float | None
    distance_to_target: float | None
    desired_distance: float | None
    on_arc: bool | None
    counters: tuple[int, int, int, int, int] | None


@dataclass(frozen=True)
class Column:
    """One ``trajectory.csv`` column: ``unit`` as in the docs ("–" for none, "0/1" for a
    flag), ``kind`` (how it is written and read), ``source`` (its value in a row) and
    ``required`` (a folder without it cannot be reported)."""

    name: str
    unit: str
    kind: ColumnKind
    source: Callable[[UavTick], CellValue]
    required: bool = False


def _counter(index: int) -> Callable[[UavTick], CellValue]:
    return lambda row: None if row.counters is None else row.counters[index]


#: the columns of ``trajectory.csv``, in file order (docs/results-format.md)
TRAJECTORY_COLUMNS: tuple[Column, ...] = (
    Column("tick", "–", "int", lambda r: r.tick, required=True),
    Column("t", "s", "float", lambda r: r.t, required=True),
    Column("uav", "–", "int", lambda r: r.uav, required=True),
    Column("px", "m", "float", lambda r: r.state[0], required=True),
    Column("py", "m", "float", lambda r: r.state[1], required=True),
    Column("v", "m/s", "float", lambda r: r.state[2]),
    Column("theta", "rad", "float", lambda r: r.state[3]),
    Column("a", "m/s²", "float", lambda r: r.control[0]),
    Column("omega", "rad/s", "float", lambda r: r.control[1]),
    Column("tracker", "0/1", "flag", lambda r: r.tracker),
    Column("solved", "0/1", "flag", lambda r: r.solved),
    Column("fired", "–", "text", lambda r: "|".join(r.fired)),
    Column("vt_s", "m", "float", lambda r: r.target_s),
    Column("vt_x", "m", "float", lambda r: r.target_xy[0]),
    Column("vt_y", "m", "float", lambda r: r.target_xy[1]),
    Column("vt_speed", "m/s", "float", lambda r: r.target_speed),
    Column("S", "m", "float", lambda r: r.distance_to_target),
    Column("S_star", "m", "float", lambda r: r.desired_distance),
    Column("on_arc", "0/1", "flag", lambda r: r.on_arc),
    Column("msg_sent", "–", "int", _counter(0)),
    Column("msg_received", "–", "int", _counter(1)),
    Column("msg_dropped", "–", "int", _counter(2)),
    Column("msg_late", "–", "int", _counter(3)),
    Column("msg_rejected", "–", "int", _counter(4)),
    Column("agent_alive", "0/1", "flag", lambda r: r.answered),
)


def columns() -> tuple[Column, ...]:
    """The declared columns, looked up when called (so the writer and the reader of one
    process always agree, whatever the declaration holds)."""
    return TRAJECTORY_COLUMNS


def column_names(declared: tuple[Column, ...] | None = None) -> list[str]:
    return [c.name for c in (declared if declared is not None else columns())]


def format_cell(value: CellValue) -> str:
    """One CSV cell: empty for None, 1/0 for a flag, :func:`format_number` for a float."""
    kind = type(value)
    if kind is float:  # most cells (no other test first: a float is neither None nor a bool)
        return format_number(value)  # type: ignore[arg-type]
    if value is None:
        return ""
    if kind is bool:  # bool has no subclasses
        return "1" if value else "0"
    if isinstance(value, float):  # a float subclass (numpy's float64)
        return format_number(value)
    return str(value)


def row_cells(row: UavTick, declared: tuple[Column, ...] | None = None) -> list[str]:
    """The CSV cells of ``row``, one per column: :func:`format_cell` of each value, its
    common cases (float, None, flag, int, text) written out here (one call per row, not two
    per cell)."""
    cells: list[str] = []
    append = cells.append
    for column in (declared if declared is not None else columns()):
        value = column.source(row)
        kind = type(value)
        if kind is float:  # format_number's, inlined (-1e-3 < x < 1e-3 is abs(x) < 1e-3)
            append(f"{value:.6g}" if -1e-3 < value < 1e-3  # type: ignore[operator]
                   else f"{value:.6f}".rstrip("0").rstrip("."))
        elif value is None:
            append("")
        elif kind is bool:
            append("1" if value else "0")
        elif kind is int or kind is str:
            append(str(value))
        else:  # a float subclass (numpy's float64) or anything else
            append(format_cell(value))
    return cells


def parse_cell(text: str) -> float:
    """A numeric cell as read back: empty -> NaN, else float (ValueError if malformed)."""
    text = text.strip()
    return math.nan if text == "" else float(text)


#: every ``events.jsonl`` type the world writes (docs/results-format.md lists each)
EVENT_TYPES: tuple[str, ...] = (
    "run_start", "solve", "handover", "obstacle_detected", "safety_fallback",
    "agents_missing", "agent_missed", "agent_lost", "agent_joined", "agent_rejoined",
    "join_refused", "rejected", "messages", "fault", "fault_unconfirmed", "link_quality",
    "run_end",
)
