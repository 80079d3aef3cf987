"""The dashboard's map: the scene drawn in terminal cells (the path, each obstacle's R and
R + dR, the virtual target, every UAV as an arrow along its heading), auto-scaled to the
formation or to the whole path, with the whole path as an inset when there is room."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from rich.text import Text

from swarm_async.scene import Scene
from swarm_async.snapshot import UavSnapshot, WorldSnapshot

__all__ = ["ARROWS", "ROW_ASPECT", "TRACKER_ARROWS", "View", "fit_view", "map_block", "map_lines"]

#: a terminal cell is about twice as tall as wide: one row spans ROW_ASPECT columns of metres
ROW_ASPECT = 2.0
ARROWS = "→↗↑↖←↙↓↘"
TRACKER_ARROWS = "⇒⇗⇑⇖⇐⇙⇓⇘"  # the tracker stands out in plain text too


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


UavEntry = tuple[int, UavSnapshot]


def _uav_cells(view: View, uavs: list[UavEntry]) -> dict[tuple[int, int], list[UavEntry]]:
    cells: dict[tuple[int, int], list[UavEntry]] = {}
    for uid, u in uavs:
        cells.setdefault(view.cell(u.state[0], u.state[1]), []).append((uid, u))
    return cells


def map_lines(snap: WorldSnapshot, scene: Scene | None, cols: int, rows: int, *,
              whole_path: bool = False) -> tuple[list[Text], View]:
    """The map as ``rows`` lines of ``cols`` cells. Every UAV is drawn: an arrow along its
    heading (the tracker black on yellow, a dead one a red x), or the count of UAVs when
    several share a cell; ``+`` the virtual target, ``▒`` obstacle (R), ``.`` R + dR,
    ``·`` the virtual trajectory. Auto-scaled to the formation (``whole_path``: to the
    path and obstacles), with the whole path as an inset when room allows."""
    uavs = snap.by_id()
    xy = np.array([u.state[:2] for _, u in uavs], dtype=float).reshape(-1, 2)
    vt = snap.vt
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
        tracker = any(u.tracker for _, u in here)
        style = "bold black on yellow" if tracker else "bold cyan"
        if len(here) == 1:
            uid, u = here[0]
            if not u.alive:
                canvas.put(r, c, "x", "bold red")
            else:
                canvas.put(r, c, _arrow(float(u.state[3]), bool(u.tracker)), style)
        else:
            canvas.put(r, c, str(len(here)) if len(here) < 10 else "*", style)
    if not whole_path and scene is not None:
        _inset(canvas, snap, scene, view, set(cells) | ({view.cell(*vt)} if vt is not None else set()))
    return canvas.lines(), view


def _inset(canvas: _Canvas, snap: WorldSnapshot, scene: Scene, main: View, busy: set[tuple[int, int]]) -> None:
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


def map_block(snap: WorldSnapshot, scene: Scene | None, width: int, height: int, *,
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
