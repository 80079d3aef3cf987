"""Live terminal dashboard (rich) or plain progress lines, fed from a world snapshot.

The view never touches the simulation: it calls ``snapshot()`` (a plain dict the world
replaces each tick) a few times a second and renders it. ``Live(auto_refresh=False)`` is
refreshed from this asyncio task only.
"""

from __future__ import annotations

import asyncio
import math
import sys
from collections.abc import Callable
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

Snapshot = dict[str, Any]


def render(snapshot: Snapshot) -> Group:
    """The dashboard for one snapshot (also used by the tests and the README frame)."""
    if not snapshot:
        return Group(Text("waiting for agents..."))
    tick, ticks = snapshot["tick"], snapshot["ticks"]
    frac = tick / max(1, ticks)
    bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
    head = Text(
        f"{snapshot['scenario']}  t = {snapshot['t']:7.1f} s  tick {tick}/{ticks}  [{bar}] "
        f"{100 * frac:5.1f} %   {snapshot['transport']} / {snapshot['clock']}   "
        f"wall {snapshot['wall_s']:.1f} s",
        style="bold",
    )
    table = Table(expand=False, pad_edge=False)
    for col in ("UAV", "px m", "py m", "v m/s", "θ deg", "role", "solves", "fired", "solve ms",
                "sent", "recv", "lost", "late", "rej", "nbr age", "alive"):
        table.add_column(col, justify="right")
    for uid, u in sorted(snapshot["uavs"].items(), key=lambda kv: int(kv[0])):
        px, py, v, th = u["state"]
        m = u.get("messages") or {}
        fired = " ".join(f"{k}:{n}" for k, n in sorted(u["fired"].items()))
        lost = {str(j) for j in u.get("lost", [])}  # silent past mpc.neighbour_lost_age_s
        ages = " ".join(f"{j}:{a}{'!' if j in lost else ''}" for j, a in sorted(u["ages"].items()))
        table.add_row(
            str(uid), f"{px:8.1f}", f"{py:8.1f}", f"{v:5.1f}", f"{math.degrees(th):6.1f}",
            "TRACKER" if u["tracker"] else "", str(u["solves"]), fired,
            "" if u["solve_ms"] is None else f"{u['solve_ms']:.1f}",
            str(m.get("sent", 0)), str(m.get("received", 0)), str(m.get("dropped", 0)),
            str(m.get("late", 0)), str(m.get("rejected", 0)), ages,
            "DOWN" if u.get("down") else "yes" if u["alive"] else "NO",
        )
    errors = "  ".join(f"{edge}: {err:+6.1f} m" for edge, err in snapshot["distance_errors"].items())
    return Group(head, table, Text(f"distance errors (|p_b - p_a| - d):  {errors}"))


def progress_line(snapshot: Snapshot) -> str:
    errors = ", ".join(f"{e} {v:+.1f} m" for e, v in snapshot["distance_errors"].items())
    solves = sum(u["solves"] for u in snapshot["uavs"].values())
    tracker = [k for k, u in snapshot["uavs"].items() if u["tracker"]]
    return (
        f"t={snapshot['t']:.1f}s tick {snapshot['tick']}/{snapshot['ticks']} solves={solves} "
        f"tracker={','.join(map(str, tracker)) or '-'} distance errors: {errors}"
    )


class Dashboard:
    """Refreshes a rich Live view (``live``) or prints progress lines (``progress``)."""

    def __init__(
        self, snapshot: Callable[[], Snapshot], *, live: bool, progress: bool, hz: float = 4.0
    ) -> None:
        self.snapshot = snapshot
        self.live = live
        self.progress = progress
        self.period = 1.0 / hz
        self._stopped = asyncio.Event()

    def stop(self) -> None:
        self._stopped.set()

    async def _sleep(self, seconds: float) -> bool:
        try:
            await asyncio.wait_for(self._stopped.wait(), seconds)
            return True
        except TimeoutError:
            return False

    async def run(self) -> None:
        if self.live:
            console = Console()
            with Live(render({}), console=console, auto_refresh=False, transient=False) as live:
                while True:
                    stopped = await self._sleep(self.period)
                    live.update(render(self.snapshot()), refresh=True)
                    if stopped:
                        return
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
