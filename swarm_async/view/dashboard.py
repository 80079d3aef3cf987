"""Live terminal dashboard (rich) or plain progress lines, fed from the world's snapshot.

The view never touches the simulation: it calls ``snapshot()`` (the world builds a
:class:`~swarm_async.snapshot.WorldSnapshot` when asked) a few times a second and renders
it. ``Live(auto_refresh=False)`` is refreshed from this asyncio task only.

The frame (:mod:`swarm_async.view.layout`) is fitted to the terminal (any number of UAVs,
any size): a header of swarm-wide figures (:mod:`~swarm_async.view.header`), a map of the
scene drawn in characters (:mod:`~swarm_async.view.map`) and the UAV table, cut to the UAVs
most worth seeing when all do not fit (:mod:`~swarm_async.view.table`). Keys
(:mod:`~swarm_async.view.keys`, read only when stdin is a terminal): ``q`` quit (as Ctrl-C),
``p`` pause / resume, ``m`` cycle map + table / map / table, ``w`` whole path.
"""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Callable

from rich.console import Console, Group
from rich.live import Live

from swarm_async.scene import Scene
from swarm_async.snapshot import WorldSnapshot
from swarm_async.view.header import progress_line
from swarm_async.view.keys import KeyReader
from swarm_async.view.layout import MODES, render
from swarm_async.view.rates import Rates

__all__ = ["Dashboard", "Snapshot"]

#: what the dashboard reads: the world's newest snapshot, None before the first tick
Snapshot = WorldSnapshot | None


class Dashboard:
    """Refreshes a rich Live view (``live``) or prints progress lines (``progress``).

    ``scene``: the static picture (path, obstacles) for the map. ``on_quit``: called on
    ``q`` (give it what Ctrl-C does); ``on_pause(paused)``: called on ``p``, None when the
    run cannot be paused.
    """

    def __init__(
        self,
        snapshot: Callable[[], WorldSnapshot | None],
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
        if snap is not None and self.paused:  # launch's world publishes none while it holds
            snap = snap.model_copy(update={"paused": True})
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
                with Live(render(None), console=console, auto_refresh=False, transient=False,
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
                if snap is not None and (snap.t - last_printed >= 20.0 or stopped):
                    print(progress_line(snap), flush=True, file=sys.stdout)
                    last_printed = snap.t
                if stopped:
                    return
        else:
            await self._stopped.wait()
