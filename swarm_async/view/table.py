"""The dashboard's UAV table: the columns that fit the width, and the UAVs that fit the
height, the most worth seeing first (dead, missing ticks, the tracker, stale neighbours,
the largest errors) when all do not."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from rich.text import Text

from swarm_async.snapshot import UavSnapshot, WorldSnapshot
from swarm_async.view.header import uav_errors

__all__ = ["COLUMNS", "Column", "columns_for", "table_lines", "worth_seeing"]

STALE_AGE_TICKS = 3  # a neighbour prediction this old (ticks) makes a UAV worth seeing


@dataclass(frozen=True)
class Column:
    title: str
    width: int
    value: Callable[[int, UavSnapshot, float], str]


def _fired(u: UavSnapshot) -> str:
    return " ".join(f"{k}:{n}" for k, n in sorted(u.fired.items()))


#: in the order they are dropped last-to-first when the terminal is narrow
COLUMNS: tuple[Column, ...] = (
    Column("UAV", 4, lambda i, u, e: str(i)),
    Column("role", 4, lambda i, u, e: "TRK" if u.tracker else ""),
    Column("alive", 5, lambda i, u, e: "DOWN" if u.down else "yes" if u.alive else "NO"),
    Column("|err| m", 7, lambda i, u, e: f"{e:.1f}"),
    Column("px m", 8, lambda i, u, e: f"{u.state[0]:.1f}"),
    Column("py m", 8, lambda i, u, e: f"{u.state[1]:.1f}"),
    Column("v m/s", 5, lambda i, u, e: f"{u.state[2]:.1f}"),
    Column("θ deg", 6, lambda i, u, e: f"{math.degrees(u.state[3]):.1f}"),
    Column("solves", 6, lambda i, u, e: str(u.solves)),
    # "!": a neighbour silent past mpc.neighbour_lost_age_s, treated as lost
    Column("nbr age", 7, lambda i, u, e: ("-" if u.max_age is None else str(u.max_age))
           + ("!" if u.lost else "")),
    Column("lost", 5, lambda i, u, e: str(u.message_count("dropped"))),
    Column("late", 5, lambda i, u, e: str(u.message_count("late"))),
    Column("rej", 4, lambda i, u, e: str(u.message_count("rejected"))),
    Column("missed", 6, lambda i, u, e: str(u.missed)),
    Column("solve ms", 8, lambda i, u, e: "" if u.solve_ms is None else f"{u.solve_ms:.1f}"),
    Column("sent", 6, lambda i, u, e: str(u.message_count("sent"))),
    Column("recv", 6, lambda i, u, e: str(u.message_count("received"))),
    Column("fired", 22, lambda i, u, e: _fired(u)),
)


def columns_for(width: int) -> list[Column]:
    cols: list[Column] = []
    used = 0
    for col in COLUMNS:
        need = col.width + (1 if cols else 0)
        if used + need > width:
            break
        cols.append(col)
        used += need
    return cols


def worth_seeing(snap: WorldSnapshot) -> list[int]:
    """UAV ids, the most worth seeing first: dead, then missed ticks, the tracker, stale
    neighbour predictions, then by largest edge distance error."""
    errors = uav_errors(snap)

    def rank(item: tuple[int, UavSnapshot]) -> tuple[bool, bool, bool, bool, float, int]:
        uid, u = item
        age = u.max_age
        return (u.alive, not u.missed, not u.tracker,
                not (age is not None and age >= STALE_AGE_TICKS), -errors.get(uid, 0.0), uid)

    return [uid for uid, _ in sorted(snap.by_id(), key=rank)]


def table_lines(snap: WorldSnapshot, width: int, height: int) -> list[Text]:
    """The UAV table in at most ``height`` lines of at most ``width`` cells: every UAV by
    id when they fit, else the most worth seeing and a line counting the rest."""
    cols = columns_for(width)
    uavs = dict(snap.by_id())
    errors = uav_errors(snap)
    room = height - 2  # title row and rule
    if room < 1 or not cols:
        return []
    if len(uavs) <= room:
        shown, rest = sorted(uavs), []
    else:
        order = worth_seeing(snap)
        shown, rest = order[: max(0, room - 1)], order[max(0, room - 1):]
    head = Text(no_wrap=True, style="bold")
    for n, col in enumerate(cols):
        head.append((" " if n else "") + col.title.rjust(col.width)[: col.width])
    rule = Text("─" * min(width, head.cell_len), style="dim")
    out = [head, rule]
    for uid in shown:
        u = uavs[uid]
        line = Text(no_wrap=True)
        style = "bold red" if not u.alive else ("bold yellow" if u.tracker else "")
        for n, col in enumerate(cols):
            cell = col.value(uid, u, errors.get(uid, 0.0))
            if len(cell) > col.width:
                cell = cell[: col.width - 1] + "…"
            line.append((" " if n else "") + cell.rjust(col.width), style=style)
        out.append(line)
    if rest:
        dead = sum(1 for i in rest if not uavs[i].alive)
        worst = max((errors.get(i, 0.0) for i in rest), default=0.0)
        note = Text(
            f"+ {len(rest)} more UAVs ({'all alive' if not dead else f'{dead} dead'}, "
            f"|err| ≤ {worst:.1f} m)", style="dim"
        )
        note.truncate(width)
        out.append(note)
    return out
