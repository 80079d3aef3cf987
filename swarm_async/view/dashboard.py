"""Live terminal dashboard (rich) or plain progress lines, fed from a world snapshot.

The view never touches the simulation: it calls ``snapshot()`` (a plain dict the world
replaces each tick) a few times a second and renders it. ``Live(auto_refresh=False)`` is
refreshed from this asyncio task only.

The frame is fitted to the terminal (any number of UAVs, any size): a header of swarm-wide
figures, a map of the scene drawn in characters (auto-scaled to the formation, with the
whole path as an inset) and the UAV table, cut to the UAVs most worth seeing when all do not
fit. Keys (read only when stdin is a terminal, without blocking the loop): ``q`` quit (as
Ctrl-C), ``p`` pause / resume, ``m`` cycle map + table / map / table, ``w`` whole path.
"""

from __future__ import annotations

import asyncio
import math
import os
import sys
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rich.console import Console, Group
from rich.live import Live
from rich.text import Text

from swarm_async.scene import Scene

Snapshot = dict[str, Any]

MODES = ("both", "map", "table")
KEYS_HELP = "q quit  p pause  m map/table  w whole path"
#: a terminal cell is about twice as tall as wide: one row spans ROW_ASPECT columns of metres
ROW_ASPECT = 2.0
ARROWS = "→↗↑↖←↙↓↘"
TRACKER_ARROWS = "⇒⇗⇑⇖⇐⇙⇓⇘"  # the tracker stands out in plain text too
STALE_AGE_TICKS = 3  # a neighbour prediction this old (ticks) makes a UAV worth seeing


# -- rates over the last snapshots --------------------------------------------------------


@dataclass
class Rates:
    """Real-time factor and solves per wall second over a short window of snapshots."""

    window_s: float = 2.0
    _seen: deque[tuple[float, float, int]] = field(default_factory=deque)  # (wall_s, sim t_s, solves)

    def add(self, snap: Snapshot) -> None:
        if not snap:
            return
        sample = (float(snap["wall_s"]), float(snap["t"]), _solves(snap))
        if self._seen and sample[0] <= self._seen[-1][0]:
            return
        self._seen.append(sample)
        while len(self._seen) > 2 and sample[0] - self._seen[1][0] >= self.window_s:
            self._seen.popleft()

    def of(self, snap: Snapshot) -> tuple[float | None, float | None]:
        """(simulated s per wall s, solves per wall s); from the start of the run when no
        window is known yet (None before any wall time passed)."""
        if len(self._seen) >= 2:
            w0, t0, n0 = self._seen[0]
            w1, t1, n1 = self._seen[-1]
        else:
            w0, t0, n0 = 0.0, 0.0, 0
            w1, t1, n1 = float(snap["wall_s"]), float(snap["t"]), _solves(snap)
        dw = w1 - w0
        if dw <= 0:
            return None, None
        return (t1 - t0) / dw, (n1 - n0) / dw


def _solves(snap: Snapshot) -> int:
    return sum(int(u["solves"]) for u in snap["uavs"].values())


# -- swarm-wide figures --------------------------------------------------------------------


def _uavs(snap: Snapshot) -> list[tuple[int, dict[str, Any]]]:
    """UAVs by id (launch's JSON snapshots have string keys)."""
    return sorted(((int(k), u) for k, u in snap["uavs"].items()), key=lambda kv: kv[0])


def message_shares(snap: Snapshot) -> tuple[float, float, float]:
    """Lost, late, rejected as fractions of the neighbour predictions due to the UAVs
    (received + lost + late + rejected, summed over UAVs)."""
    tot = dict.fromkeys(("received", "dropped", "late", "rejected"), 0)
    for _, u in _uavs(snap):
        for k in tot:
            tot[k] += int((u.get("messages") or {}).get(k, 0))
    base = sum(tot.values())
    if not base:
        return 0.0, 0.0, 0.0
    return tot["dropped"] / base, tot["late"] / base, tot["rejected"] / base


def uav_errors(snap: Snapshot) -> dict[int, float]:
    """Per UAV, the largest |distance error| of its edges, m."""
    out: dict[int, float] = {}
    for edge, err in snap["distance_errors"].items():
        for uid in map(int, edge.split("-")):
            out[uid] = max(out.get(uid, 0.0), abs(float(err)))
    return out


def worst_edges(errors: Mapping[str, float], n: int) -> list[tuple[str, float]]:
    return sorted(errors.items(), key=lambda kv: -abs(kv[1]))[:n]


def _m(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f} m"


def header_lines(snap: Snapshot, width: int, rates: Rates | None = None) -> list[Text]:
    """Swarm-wide figures packed into as few lines of at most ``width`` cells as they need."""
    tick, ticks = snap["tick"], snap["ticks"]
    frac = tick / max(1, ticks)
    bar_n = 10
    bar = "#" * int(bar_n * frac) + "-" * (bar_n - int(bar_n * frac))
    rtf, sps = (rates or Rates()).of(snap)
    uavs = _uavs(snap)
    alive = sum(1 for _, u in uavs if u["alive"])
    lost, late, rej = message_shares(snap)
    dist = worst_edges(snap["distance_errors"], 1)
    shape = worst_edges(snap.get("shape_errors") or {}, 1)
    clear = snap.get("min_clearance_m")
    parts: list[Text] = [
        Text(str(snap["scenario"]), style="bold"),
        Text(f"tick {tick}/{ticks} [{bar}] {100 * frac:5.1f} %"),
        Text(f"t {snap['t']:.1f} s"),
        Text("x" + ("-" if rtf is None else f"{rtf:.1f}") + " real time"),
        Text(f"{snap['transport']}/{snap['clock']}", style="dim"),
    ]
    if snap.get("paused"):
        parts.append(Text(" PAUSED ", style="bold reverse yellow"))
    parts += [
        Text("worst edge " + (f"{dist[0][0]} {dist[0][1]:+.1f} m" if dist else "-"),
             style="bold red" if dist and abs(dist[0][1]) > 20 else ""),
        Text("worst shape " + (f"{shape[0][0]} {shape[0][1]:.1f} m" if shape else "-")),
        Text(f"min sep {_m(snap.get('min_separation_m'))}"),
        Text("min clearance " + ("no obstacles" if clear is None else f"{clear:.1f} m"),
             style="bold red" if clear is not None and clear < 0 else ""),
        Text("solves/s " + ("-" if sps is None else f"{sps:.0f}")),
        Text(f"msgs lost {100 * lost:.1f} % late {100 * late:.1f} % rej {100 * rej:.1f} %"),
        Text(f"alive {alive}/{len(uavs)}", style="" if alive == len(uavs) else "bold red"),
    ]
    return _pack(parts, width)


def _pack(parts: Sequence[Text], width: int, sep: str = "  ") -> list[Text]:
    lines: list[Text] = []
    line = Text()
    for part in parts:
        part = part.copy()
        part.truncate(width)
        if line.cell_len and line.cell_len + len(sep) + part.cell_len > width:
            lines.append(line)
            line = Text()
        if line.cell_len:
            line.append(sep)
        line.append_text(part)
    if line.cell_len:
        lines.append(line)
    return lines


# -- map -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class View:
    """World window of a map of ``cols`` x ``rows`` cells: centre (m) and metres per column."""

    cx: float
    cy: float
    m_per_col: float
    cols: int
    rows: int

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of a point, clamped to the map."""
        col = int(math.floor((x - self.cx) / self.m_per_col + self.cols / 2))
        row = int(math.floor(-(y - self.cy) / (self.m_per_col * ROW_ASPECT) + self.rows / 2))
        return min(max(row, 0), self.rows - 1), min(max(col, 0), self.cols - 1)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of every cell centre, each (rows, cols)."""
        cols = self.cx + (np.arange(self.cols) + 0.5 - self.cols / 2) * self.m_per_col
        rows = self.cy - (np.arange(self.rows) + 0.5 - self.rows / 2) * self.m_per_col * ROW_ASPECT
        return np.meshgrid(cols, rows)


def fit_view(points: np.ndarray, cols: int, rows: int, margin: float = 0.1,
             min_m_per_col: float = 2.0) -> View:
    """The window that holds every (x, y) of ``points`` with a margin on each side."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 1e-6)
    usable_c = max(1.0, cols * (1 - 2 * margin) - 1)
    usable_r = max(1.0, rows * (1 - 2 * margin) - 1)
    mpc = max(span[0] / usable_c, span[1] / (usable_r * ROW_ASPECT), min_m_per_col)
    c = (lo + hi) / 2
    return View(float(c[0]), float(c[1]), float(mpc), cols, rows)


class _Canvas:
    def __init__(self, cols: int, rows: int) -> None:
        self.cols, self.rows = cols, rows
        self.chars = [[" "] * cols for _ in range(rows)]
        self.styles: list[list[str]] = [[""] * cols for _ in range(rows)]

    def put(self, row: int, col: int, ch: str, style: str = "") -> None:
        if 0 <= row < self.rows and 0 <= col < self.cols:
            self.chars[row][col] = ch
            self.styles[row][col] = style

    def lines(self) -> list[Text]:
        out = []
        for chars, styles in zip(self.chars, self.styles):
            line = Text(no_wrap=True, overflow="crop")
            start = 0
            for c in range(1, self.cols + 1):  # one span per run of one style
                if c == self.cols or styles[c] != styles[start]:
                    line.append("".join(chars[start:c]), style=styles[start])
                    start = c
            out.append(line)
        return out


def _draw_scene(canvas: _Canvas, view: View, scene: Scene | None, *, path_style: str = "dim") -> None:
    if scene is None:
        return
    # the path: its samples densified to half a column, so a fine map still shows a line
    pts = scene.path_xy
    if len(pts) > 1:
        seg = np.hypot(*np.diff(pts, axis=0).T)
        n = np.maximum(1, (seg / (view.m_per_col / 2)).astype(int))
        owner = np.repeat(np.arange(len(seg)), n)
        frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + 1) / np.repeat(n, n)
        pts = np.vstack([pts[:1], pts[owner] + (pts[owner + 1] - pts[owner]) * frac[:, None]])
    col = np.floor((pts[:, 0] - view.cx) / view.m_per_col + view.cols / 2).astype(int)
    row = np.floor(-(pts[:, 1] - view.cy) / (view.m_per_col * ROW_ASPECT) + view.rows / 2).astype(int)
    keep = (col >= 0) & (col < view.cols) & (row >= 0) & (row < view.rows)
    for r, c in set(zip(row[keep].tolist(), col[keep].tolist())):
        canvas.put(r, c, "·", path_style)
    xs, ys = view.centres()
    half = view.m_per_col * 0.75
    for o in scene.obstacles:
        d = np.hypot(xs - o.center_m[0], ys - o.center_m[1])
        for r, c in zip(*np.nonzero(np.abs(d - o.avoid_radius) <= half)):
            canvas.put(int(r), int(c), ".", "yellow")
        for r, c in zip(*np.nonzero(d <= o.radius_m)):
            canvas.put(int(r), int(c), "▒", "red")
        if _inside(view, *o.center_m):
            r, c = view.cell(*o.center_m)
            canvas.put(r, c, "O", "bold red")


def _inside(view: View, x: float, y: float) -> bool:
    return (abs(x - view.cx) <= view.m_per_col * view.cols / 2
            and abs(y - view.cy) <= view.m_per_col * ROW_ASPECT * view.rows / 2)


def _arrow(theta: float, tracker: bool = False) -> str:
    return (TRACKER_ARROWS if tracker else ARROWS)[int(round(theta / (math.pi / 4))) % 8]


UavEntry = tuple[int, dict[str, Any]]


def _uav_cells(view: View, uavs: list[UavEntry]) -> dict[tuple[int, int], list[UavEntry]]:
    cells: dict[tuple[int, int], list[UavEntry]] = {}
    for uid, u in uavs:
        cells.setdefault(view.cell(u["state"][0], u["state"][1]), []).append((uid, u))
    return cells


def map_lines(snap: Snapshot, scene: Scene | None, cols: int, rows: int, *,
              whole_path: bool = False) -> tuple[list[Text], View]:
    """The map as ``rows`` lines of ``cols`` cells. Every UAV is drawn: an arrow along its
    heading (the tracker black on yellow, a dead one a red x), or the count of UAVs when
    several share a cell; ``+`` the virtual target, ``▒`` obstacle (R), ``.`` R + dR,
    ``·`` the virtual trajectory. Auto-scaled to the formation (``whole_path``: to the
    path and obstacles), with the whole path as an inset when room allows."""
    uavs = _uavs(snap)
    xy = np.array([u["state"][:2] for _, u in uavs], dtype=float).reshape(-1, 2)
    vt = snap.get("vt")
    focus = [xy] + ([np.array([vt], dtype=float)] if vt is not None else [])
    if whole_path and scene is not None:
        focus.append(scene.path_xy)
        for o in scene.obstacles:
            focus.append(np.array(o.center_m) + o.avoid_radius * np.array([[-1, -1], [1, 1]]))
    view = fit_view(np.vstack(focus), cols, rows)
    canvas = _Canvas(cols, rows)
    _draw_scene(canvas, view, scene)
    if vt is not None:
        r, c = view.cell(*vt)
        canvas.put(r, c, "+", "bold magenta")
    cells = _uav_cells(view, uavs)
    for (r, c), here in cells.items():
        tracker = any(u["tracker"] for _, u in here)
        style = "bold black on yellow" if tracker else "bold cyan"
        if len(here) == 1:
            uid, u = here[0]
            if not u["alive"]:
                canvas.put(r, c, "x", "bold red")
            else:
                canvas.put(r, c, _arrow(float(u["state"][3]), bool(u["tracker"])), style)
        else:
            canvas.put(r, c, str(len(here)) if len(here) < 10 else "*", style)
    if not whole_path and scene is not None:
        _inset(canvas, snap, scene, view, set(cells) | ({view.cell(*vt)} if vt is not None else set()))
    return canvas.lines(), view


def _inset(canvas: _Canvas, snap: Snapshot, scene: Scene, main: View, busy: set[tuple[int, int]]) -> None:
    """The whole path in a small box in a corner of the map that holds no UAV."""
    w, h = canvas.cols // 3, canvas.rows // 3
    if w < 16 or h < 6:
        return
    free = [(r0, c0) for r0, c0 in ((0, canvas.cols - w), (0, 0), (canvas.rows - h, canvas.cols - w),
                                    (canvas.rows - h, 0))
            if not any(r0 <= r < r0 + h and c0 <= c < c0 + w for r, c in busy)]
    if not free:
        return

    def ink(corner: tuple[int, int]) -> int:  # obstacle cells the inset would hide
        r0, c0 = corner
        return sum(1 for r in range(r0, r0 + h) for c in range(c0, c0 + w)
                   if canvas.chars[r][c] in "▒.O")

    r0, c0 = min(free, key=ink)
    pts = [scene.path_xy] + [np.array(o.center_m) + o.avoid_radius * np.array([[-1, -1], [1, 1]])
                             for o in scene.obstacles]
    inner = _Canvas(w - 2, h - 2)
    view = fit_view(np.vstack(pts), w - 2, h - 2, margin=0.0, min_m_per_col=0.0)
    _draw_scene(inner, view, scene, path_style="green")
    # where the main map looks
    (ra, ca), (rb, cb) = (view.cell(main.cx - main.m_per_col * main.cols / 2,
                                    main.cy + main.m_per_col * ROW_ASPECT * main.rows / 2),
                          view.cell(main.cx + main.m_per_col * main.cols / 2,
                                    main.cy - main.m_per_col * ROW_ASPECT * main.rows / 2))
    for r in range(ra, rb + 1):
        for c in range(ca, cb + 1):
            inner.put(r, c, "■", "bold cyan")
    for r in range(h):
        for c in range(w):
            edge_r, edge_c = r in (0, h - 1), c in (0, w - 1)
            if edge_r or edge_c:
                ch = "+" if edge_r and edge_c else ("-" if edge_r else "|")
                canvas.put(r0 + r, c0 + c, ch, "dim")
            else:
                canvas.put(r0 + r, c0 + c, inner.chars[r - 1][c - 1], inner.styles[r - 1][c - 1])
    title = " whole path "
    for i, ch in enumerate(title[: w - 2]):
        canvas.put(r0, c0 + 1 + i, ch, "dim")


def map_block(snap: Snapshot, scene: Scene | None, width: int, height: int, *,
              whole_path: bool = False) -> list[Text]:
    """The map with a title line (scale and legend) and a frame: ``height`` lines of
    ``width`` cells."""
    cols, rows = max(4, width - 2), max(2, height - 2)
    body, view = map_lines(snap, scene, cols, rows, whole_path=whole_path)
    title = (f" map  1 col = {view.m_per_col:.0f} m  → UAV  "
             f"[black on yellow]⇒[/] tracker  [magenta]+[/] target  [red]▒[/] R  [yellow].[/] R+dR ")
    top = Text("┌", style="dim")
    label = Text.from_markup(title)
    label.truncate(cols)
    top.append_text(label)
    top.append("─" * (cols - label.cell_len), style="dim")
    top.append("┐", style="dim")
    out = [top]
    for line in body:
        row = Text("│", style="dim", no_wrap=True)
        row.append_text(line)
        row.append("│", style="dim")
        out.append(row)
    out.append(Text("└" + "─" * cols + "┘", style="dim"))
    return out


# -- table ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Column:
    title: str
    width: int
    value: Callable[[int, dict[str, Any], float], str]


def _fired(u: dict[str, Any]) -> str:
    return " ".join(f"{k}:{n}" for k, n in sorted(u["fired"].items()))


def _max_age(u: dict[str, Any]) -> int | None:
    ages = [int(a) for a in (u.get("ages") or {}).values()]
    return max(ages) if ages else None


#: in the order they are dropped last-to-first when the terminal is narrow
COLUMNS: tuple[Column, ...] = (
    Column("UAV", 4, lambda i, u, e: str(i)),
    Column("role", 4, lambda i, u, e: "TRK" if u["tracker"] else ""),
    Column("alive", 5, lambda i, u, e: "DOWN" if u.get("down") else "yes" if u["alive"] else "NO"),
    Column("|err| m", 7, lambda i, u, e: f"{e:.1f}"),
    Column("px m", 8, lambda i, u, e: f"{u['state'][0]:.1f}"),
    Column("py m", 8, lambda i, u, e: f"{u['state'][1]:.1f}"),
    Column("v m/s", 5, lambda i, u, e: f"{u['state'][2]:.1f}"),
    Column("θ deg", 6, lambda i, u, e: f"{math.degrees(u['state'][3]):.1f}"),
    Column("solves", 6, lambda i, u, e: str(u["solves"])),
    # "!": a neighbour silent past mpc.neighbour_lost_age_s, treated as lost
    Column("nbr age", 7, lambda i, u, e: ("-" if _max_age(u) is None else str(_max_age(u)))
           + ("!" if u.get("lost") else "")),
    Column("lost", 5, lambda i, u, e: str((u.get("messages") or {}).get("dropped", 0))),
    Column("late", 5, lambda i, u, e: str((u.get("messages") or {}).get("late", 0))),
    Column("rej", 4, lambda i, u, e: str((u.get("messages") or {}).get("rejected", 0))),
    Column("missed", 6, lambda i, u, e: str(u.get("missed", 0))),
    Column("solve ms", 8, lambda i, u, e: "" if u["solve_ms"] is None else f"{u['solve_ms']:.1f}"),
    Column("sent", 6, lambda i, u, e: str((u.get("messages") or {}).get("sent", 0))),
    Column("recv", 6, lambda i, u, e: str((u.get("messages") or {}).get("received", 0))),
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


def worth_seeing(snap: Snapshot) -> list[int]:
    """UAV ids, the most worth seeing first: dead, then missed ticks, the tracker, stale
    neighbour predictions, then by largest edge distance error."""
    errors = uav_errors(snap)

    def rank(item: tuple[int, dict[str, Any]]) -> tuple[bool, bool, bool, bool, float, int]:
        uid, u = item
        age = _max_age(u)
        return (u["alive"], not u.get("missed", 0), not u["tracker"],
                not (age is not None and age >= STALE_AGE_TICKS), -errors.get(uid, 0.0), uid)

    return [uid for uid, _ in sorted(_uavs(snap), key=rank)]


def table_lines(snap: Snapshot, width: int, height: int) -> list[Text]:
    """The UAV table in at most ``height`` lines of at most ``width`` cells: every UAV by
    id when they fit, else the most worth seeing and a line counting the rest."""
    cols = columns_for(width)
    uavs = dict(_uavs(snap))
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
        style = "bold red" if not u["alive"] else ("bold yellow" if u["tracker"] else "")
        for n, col in enumerate(cols):
            cell = col.value(uid, u, errors.get(uid, 0.0))
            if len(cell) > col.width:
                cell = cell[: col.width - 1] + "…"
            line.append((" " if n else "") + cell.rjust(col.width), style=style)
        out.append(line)
    if rest:
        dead = sum(1 for i in rest if not uavs[i]["alive"])
        worst = max((errors.get(i, 0.0) for i in rest), default=0.0)
        note = Text(
            f"+ {len(rest)} more UAVs ({'all alive' if not dead else f'{dead} dead'}, "
            f"|err| ≤ {worst:.1f} m)", style="dim"
        )
        note.truncate(width)
        out.append(note)
    return out


# -- the frame -----------------------------------------------------------------------------


def render(
    snapshot: Snapshot,
    *,
    width: int = 160,
    height: int = 50,
    scene: Scene | None = None,
    mode: str = "both",
    whole_path: bool = False,
    rates: Rates | None = None,
    keys_help: bool = False,
) -> Group:
    """The dashboard for one snapshot in at most ``height`` lines of at most ``width`` cells
    (also used by the tests and the README frame)."""
    if not snapshot:
        return Group(Text("waiting for agents..."))
    lines = header_lines(snapshot, width, rates)
    if keys_help:
        tail = [Text(KEYS_HELP, style="dim")]
    else:
        tail = []
    body = max(0, height - len(lines) - len(tail))
    n = len(snapshot["uavs"])
    table_need = min(n, 200) + 2
    if mode == "map" or (mode == "both" and body < 12):
        lines += map_block(snapshot, scene, width, body, whole_path=whole_path) if body >= 4 else []
    elif mode == "table":
        lines += table_lines(snapshot, width, body)
    else:
        table_width = sum(c.width + 1 for c in COLUMNS[:10])
        if width - table_width >= 60:  # side by side
            left = map_block(snapshot, scene, width - table_width - 1, body, whole_path=whole_path)
            right = table_lines(snapshot, table_width, body)
            for k, line in enumerate(left):
                if k < len(right):
                    line = line.copy()
                    line.append(" ")
                    line.append_text(right[k])
                lines.append(line)
        else:
            table_h = min(table_need, max(4, body // 2))
            map_h = body - table_h
            lines += map_block(snapshot, scene, width, map_h, whole_path=whole_path)
            lines += table_lines(snapshot, width, table_h)
    for line in lines:
        line.no_wrap = True
        line.overflow = "crop"
    return Group(*lines, *tail)


def progress_line(snapshot: Snapshot) -> str:
    """One plain line: time, tick, solves, tracker and the worst three edges."""
    errors = snapshot["distance_errors"]
    worst = ", ".join(f"{e} {v:+.1f} m" for e, v in worst_edges(errors, 3))
    solves = _solves(snapshot)
    tracker = [str(i) for i, u in _uavs(snapshot) if u["tracker"]]
    alive = sum(1 for _, u in _uavs(snapshot) if u["alive"])
    return (
        f"t={snapshot['t']:.1f}s tick {snapshot['tick']}/{snapshot['ticks']} solves={solves} "
        f"tracker={','.join(tracker) or '-'} alive={alive}/{len(snapshot['uavs'])} "
        f"worst edges ({len(errors)}): {worst}"
    )


# -- keys ----------------------------------------------------------------------------------


class KeyReader:
    """Single keys from a terminal stdin, read by the event loop when they come (cbreak
    mode: Ctrl-C still raises SIGINT); does nothing when stdin is not a terminal."""

    def __init__(self, on_key: Callable[[str], None]) -> None:
        self.on_key = on_key
        self._fd: int | None = None
        self._saved: Any = None

    def start(self) -> bool:
        try:
            if not sys.stdin.isatty():
                return False
            import termios
            import tty

            fd = sys.stdin.fileno()
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
            asyncio.get_running_loop().add_reader(fd, self._readable)
            self._fd = fd
            return True
        except (OSError, ValueError, ImportError, NotImplementedError, AttributeError):
            return False

    def _readable(self) -> None:
        assert self._fd is not None
        try:
            data = os.read(self._fd, 64)
        except OSError:
            return
        for ch in data.decode(errors="ignore"):
            self.on_key(ch)

    def stop(self) -> None:
        if self._fd is None:
            return
        import termios

        try:
            asyncio.get_running_loop().remove_reader(self._fd)
        except RuntimeError:
            pass
        termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
        self._fd = None


class Dashboard:
    """Refreshes a rich Live view (``live``) or prints progress lines (``progress``).

    ``scene``: the static picture (path, obstacles) for the map. ``on_quit``: called on
    ``q`` (give it what Ctrl-C does); ``on_pause(paused)``: called on ``p``, None when the
    run cannot be paused.
    """

    def __init__(
        self,
        snapshot: Callable[[], Snapshot],
        *,
        live: bool,
        progress: bool,
        hz: float = 4.0,
        scene: Scene | None = None,
        on_quit: Callable[[], None] | None = None,
        on_pause: Callable[[bool], None] | None = None,
        console: Console | None = None,
    ) -> None:
        self.snapshot = snapshot
        self.live = live
        self.progress = progress
        self.period = 1.0 / hz
        self.scene = scene
        self.on_quit = on_quit
        self.on_pause = on_pause
        self.console = console
        self.mode = "both"
        self.whole_path = False
        self.paused = False
        self.rates = Rates()
        self._stopped = asyncio.Event()
        self._redraw = asyncio.Event()

    def stop(self) -> None:
        self._stopped.set()

    def key(self, ch: str) -> None:
        """Handle one key press."""
        ch = ch.lower()
        if ch == "q" and self.on_quit is not None:
            self.on_quit()
        elif ch == "p" and self.on_pause is not None:
            self.paused = not self.paused
            self.on_pause(self.paused)
        elif ch == "m":
            self.mode = MODES[(MODES.index(self.mode) + 1) % len(MODES)]
        elif ch == "w":
            self.whole_path = not self.whole_path
        else:
            return
        self._redraw.set()

    async def _sleep(self, seconds: float) -> bool:
        self._redraw.clear()
        stop = asyncio.ensure_future(self._stopped.wait())
        redraw = asyncio.ensure_future(self._redraw.wait())
        try:
            await asyncio.wait({stop, redraw}, timeout=seconds, return_when=asyncio.FIRST_COMPLETED)
        finally:
            stop.cancel()
            redraw.cancel()
        return self._stopped.is_set()

    def frame(self, console: Console) -> Group:
        snap = self.snapshot()
        self.rates.add(snap)
        if snap and self.paused:  # launch's world publishes no snapshot while it holds
            snap = {**snap, "paused": True}
        size = console.size
        return render(snap, width=size.width, height=max(3, size.height - 1), scene=self.scene,
                      mode=self.mode, whole_path=self.whole_path, rates=self.rates,
                      keys_help=True)

    async def run(self) -> None:
        if self.live:
            console = self.console or Console()
            keys = KeyReader(self.key)
            keys.start()
            try:
                with Live(render({}), console=console, auto_refresh=False, transient=False,
                          vertical_overflow="crop") as live:
                    while True:
                        stopped = await self._sleep(self.period)
                        live.update(self.frame(console), refresh=True)
                        if stopped:
                            return
            finally:
                keys.stop()
        elif self.progress:
            last_printed = -1.0
            while True:
                stopped = await self._sleep(self.period)
                snap = self.snapshot()
                if snap and (snap["t"] - last_printed >= 20.0 or stopped):
                    print(progress_line(snap), flush=True, file=sys.stdout)
                    last_printed = snap["t"]
                if stopped:
                    return
        else:
            await self._stopped.wait()
