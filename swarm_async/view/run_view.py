"""How a run is shown while it flies: the terminal dashboard (or progress lines) and the
live Foxglove stream, both fed by the world's snapshot.

:class:`ViewOptions` is what the front layer hands the runners (``agents.wiring.run_world``
takes any object with its :meth:`ViewOptions.show`); the agents never import this package.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from collections.abc import Callable
from dataclasses import dataclass

from swarm_async.scene import Scene
from swarm_async.view.dashboard import Dashboard, Snapshot
from swarm_async.view.foxglove_live import start_live, stop_live

__all__ = ["RunView", "ViewOptions"]


@dataclass(frozen=True)
class ViewOptions:
    """How a run is shown while it flies: the live terminal ``dashboard``, plain
    ``progress`` lines (or neither), and a live Foxglove stream on ``foxglove_port``
    (127.0.0.1; 0: any free port; None: none)."""

    dashboard: bool = False
    progress: bool = False
    foxglove_port: int | None = None

    @classmethod
    def of_args(cls, args: argparse.Namespace) -> ViewOptions:
        """The command line's choice: the dashboard on a terminal unless ``--no-dashboard``,
        else progress lines; ``--foxglove [PORT]``."""
        interactive = sys.stdout.isatty() and not args.no_dashboard
        return cls(dashboard=interactive, progress=not interactive,
                   foxglove_port=getattr(args, "foxglove", None))

    def show(self, snapshot: Callable[[], Snapshot], scene: Scene, *, stop: asyncio.Event,
             on_pause: Callable[[bool], None] | None) -> RunView:
        """Start showing ``snapshot()`` (inside the running loop); close what it returns."""
        return RunView(snapshot, scene, self, stop=stop, on_pause=on_pause)


class RunView:
    """The terminal view of a run and its live Foxglove stream as ``options`` say; both
    read ``snapshot()``. Its 'q' sets ``stop``; its 'p' calls ``on_pause``. Start it inside
    the loop; :meth:`close` it."""

    def __init__(
        self,
        snapshot: Callable[[], Snapshot],
        scene: Scene,
        options: ViewOptions,
        *,
        stop: asyncio.Event,
        on_pause: Callable[[bool], None] | None,
    ) -> None:
        self.dashboard = Dashboard(snapshot, live=options.dashboard, progress=options.progress,
                                   scene=scene, on_quit=stop.set, on_pause=on_pause)
        self._task = asyncio.create_task(self.dashboard.run(), name="dashboard")
        self._live = start_live(scene, snapshot, options.foxglove_port)

    async def close(self) -> None:
        self.dashboard.stop()
        await asyncio.gather(self._task, return_exceptions=True)
        await stop_live(self._live)
