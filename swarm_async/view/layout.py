"""The dashboard frame of one snapshot: the header, then the map and the UAV table side by
side, stacked, or one of them (``mode``), fitted to ``width`` x ``height`` cells."""

from __future__ import annotations

from rich.console import Group
from rich.text import Text

from swarm_async.scene import Scene
from swarm_async.snapshot import WorldSnapshot
from swarm_async.view.header import header_lines
from swarm_async.view.map import map_block
from swarm_async.view.rates import Rates
from swarm_async.view.table import COLUMNS, table_lines

__all__ = ["KEYS_HELP", "MODES", "render"]

MODES = ("both", "map", "table")
KEYS_HELP = "q quit  p pause  m map/table  w whole path"


def render(
    snapshot: WorldSnapshot | None,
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
    if snapshot is None:
        return Group(Text("waiting for agents..."))
    lines = header_lines(snapshot, width, rates)
    if keys_help:
        tail = [Text(KEYS_HELP, style="dim")]
    else:
        tail = []
    body = max(0, height - len(lines) - len(tail))
    n = len(snapshot.uavs)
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
