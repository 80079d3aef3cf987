"""The dashboard frame of a run at a given simulated time, as plain text (the README
picture): ``python -m swarm_async.cli.frame SCENARIO --at 55 --width 100 --height 30``.

Front layer: it flies the run (memory bus, lockstep clock) with a view that keeps the
world's last snapshot, then renders that snapshot with the dashboard."""

from __future__ import annotations

import argparse
import asyncio
import io
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rich.console import Console

from swarm_async.scenario import load_scenario, with_overrides
from swarm_async.scene import Scene, scene_of
from swarm_async.view.dashboard import Snapshot
from swarm_async.view.layout import render

__all__ = ["LastSnapshot", "frame_of_run"]


class LastSnapshot:
    """A view that shows nothing while the run flies and keeps its last snapshot."""

    def __init__(self) -> None:
        self.last: Snapshot = None

    def show(self, snapshot: Callable[[], Snapshot], scene: Scene, *, stop: asyncio.Event,
             on_pause: Callable[[bool], None] | None) -> _Keeper:
        return _Keeper(self, snapshot)


class _Keeper:
    def __init__(self, owner: LastSnapshot, snapshot: Callable[[], Snapshot]) -> None:
        self.owner = owner
        self.snapshot = snapshot

    async def close(self) -> None:
        self.owner.last = self.snapshot()


def frame_of_run(scenario_file: str | Path, at_s: float, width: int, height: int,
                 overrides: dict[str, Any] | None = None) -> str:
    """Plain text of the frame after ``at_s`` simulated seconds of a memory / lockstep run
    of ``scenario_file`` (``overrides``: more :func:`with_overrides` arguments)."""
    from agents.runner import run_single_process

    sc = with_overrides(load_scenario(scenario_file), transport="memory", clock="lockstep",
                        duration_s=at_s, **(overrides or {}))
    kept = LastSnapshot()
    with tempfile.TemporaryDirectory() as tmp:
        asyncio.run(run_single_process(sc, Path(tmp) / "run", view=kept))
    console = Console(record=True, width=width, height=height, color_system=None, file=io.StringIO())
    console.print(render(kept.last, width=width, height=height, scene=scene_of(sc), keys_help=True))
    return console.export_text().rstrip("\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_async.cli.frame",
                                description="print the dashboard frame of a run at a given time")
    p.add_argument("scenario", type=Path)
    p.add_argument("--at", type=float, default=60.0, help="simulated time, s")
    p.add_argument("--width", type=int, default=100)
    p.add_argument("--height", type=int, default=30)
    p.add_argument("--loss", type=float, default=None)
    a = p.parse_args(argv)
    print(frame_of_run(a.scenario, a.at, a.width, a.height, {"loss": a.loss} if a.loss else None))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
