"""``--foxglove [PORT]``: a live Foxglove WebSocket server on 127.0.0.1 fed from the world's
snapshots (the same ones the dashboard reads), with the channels of the MCAP export.

The server runs on the Foxglove SDK's own threads; this asyncio task only polls the
snapshot a few times a second and logs the ticks it has not seen yet, so the run is never
waited on. Ticks between two polls are not streamed (the MCAP export has them all); solve
and handover events are derived from the snapshots (solve counters that grew, a tracker
that changed). Any deployment that has a snapshot callable can serve it:
:class:`FoxgloveLive` (``start`` then ``await run()``, ``stop``), as :func:`start_live` does.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from swarm_async.export import require_foxglove
from swarm_async.scene import Scene
from swarm_async.snapshot import WorldSnapshot

if TYPE_CHECKING:
    from swarm_async.export.foxglove_channels import TickFrame

Snapshot = WorldSnapshot | None
DEFAULT_PORT = 8765
STATIC_EVERY_S = 2.0  # the path and obstacles again, for viewers that connect late


def frame_of(scene: Scene, snap: WorldSnapshot) -> TickFrame:
    """The :class:`TickFrame` of one world snapshot (its tick is the state's tick)."""
    from swarm_async.export.foxglove_channels import TickFrame, UavFrame, formation_figures

    tick, t = snap.tick, snap.t
    uavs = []
    for uid, u in snap.by_id():
        px, py, v, theta = u.state
        m = u.messages
        numbers = {
            "t": t, "tick": tick, "uav": uid, "px": px, "py": py, "v": v, "theta": theta,
            "tracker": u.tracker, "agent_alive": u.alive,
            "solves": u.solves, "solve_ms": u.solve_ms, "missed": u.missed,
            **({f"msg_{k}": getattr(m, k) for k in ("sent", "received", "dropped", "late", "rejected")}
               if m is not None else {}),
        }
        uavs.append(UavFrame(uid, px, py, theta, u.tracker, u.alive, numbers))
    xy = {u.id: (u.x, u.y) for u in uavs}
    trackers = [u.id for u in uavs if u.tracker]
    return TickFrame(tick=tick, t=t, uavs=uavs, vt=snap.vt,
                     formation=formation_figures(scene, tick, t, xy, snap.psi, trackers))


class FoxgloveLive:
    """Streams ``snapshot()`` to Foxglove on ``host:port`` (port 0: any free port)."""

    def __init__(self, scene: Scene, snapshot: Callable[[], Snapshot], *, port: int = DEFAULT_PORT,
                 host: str = "127.0.0.1", hz: float = 5.0) -> None:
        require_foxglove()
        self.scene = scene
        self.snapshot = snapshot
        self.host = host
        self.requested_port = port
        self.period = 1.0 / hz
        self.server: Any = None
        self._stopped = asyncio.Event()
        self._last_tick = -1
        self._last: Snapshot = None
        self.frames = 0  # ticks streamed

    @property
    def port(self) -> int:
        return int(self.server.port)

    def start(self) -> int:
        """Open the server (before the run, so a viewer can connect early); returns its port."""
        import foxglove
        from foxglove.websocket import Capability

        from swarm_async.export.foxglove_channels import SwarmChannels

        self.context = foxglove.Context()
        self.channels = SwarmChannels(self.context, self.scene)
        self.server = foxglove.start_server(
            name=f"swarm-async {self.scene.name}", host=self.host, port=self.requested_port,
            capabilities=[Capability.Time], context=self.context,
        )
        return self.port

    def stop(self) -> None:
        self._stopped.set()

    def close(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None

    def poll(self) -> bool:
        """Log the current snapshot if it is a tick not streamed yet; True if it was."""
        snap = self.snapshot()
        if snap is None or snap.tick == self._last_tick:
            return False
        frame = frame_of(self.scene, snap)
        self.channels.log_frame(frame)
        for event in self._events(snap, frame.t):
            self.channels.log_event(event)
        self.server.broadcast_time(int(round(frame.t * 1e9)))
        self._last_tick, self._last = frame.tick, snap
        self.frames += 1
        return True

    def _events(self, snap: WorldSnapshot, t: float) -> list[dict[str, Any]]:
        """Solves and tracker changes since the last streamed snapshot."""
        out: list[dict[str, Any]] = []
        before = self._last.uavs if self._last is not None else {}
        tick = snap.tick
        for uid, u in snap.by_id():
            prev = before.get(uid)
            n_prev = prev.solves if prev else 0
            if u.solves > n_prev:
                grew = sorted(k for k, n in u.fired.items()
                              if n > (prev.fired.get(k, 0) if prev else 0))
                out.append({"t": t, "tick": tick, "type": "solve", "uav": uid, "fired": grew,
                            "solves": u.solves - n_prev, "solve_ms": u.solve_ms})
        was = sorted(k for k, u in before.items() if u.tracker)
        now = sorted(k for k, u in snap.uavs.items() if u.tracker)
        if before and was != now and len(was) == 1 and len(now) == 1:
            out.append({"t": t, "tick": tick, "type": "handover", "from": was[0], "to": now[0],
                        "obstacle": None, "phase": "observed", "messages": None})
        return out

    async def run(self) -> None:
        """Poll until :meth:`stop`, then stream the last snapshot and close the server."""
        if self.server is None:
            self.start()
        last_static = -STATIC_EVERY_S
        try:
            while True:
                stopped = self._stopped.is_set()
                now = time.monotonic()
                if now - last_static >= STATIC_EVERY_S:
                    snap = self.snapshot()
                    self.channels.log_static(snap.t if snap is not None else 0.0)
                    last_static = now
                self.poll()
                if stopped:
                    return
                try:
                    await asyncio.wait_for(self._stopped.wait(), self.period)
                except TimeoutError:
                    pass
        finally:
            self.close()


LiveHandle = tuple["FoxgloveLive", "asyncio.Task[None]"]


def start_live(scene: Scene, snapshot: Callable[[], Snapshot], port: int | None) -> LiveHandle | None:
    """The runners' hook: None when ``port`` is None, else a started :class:`FoxgloveLive`
    and its task (announced on stderr)."""
    if port is None:
        return None
    import sys

    live = FoxgloveLive(scene, snapshot, port=port)
    bound = live.start()
    print(f"Foxglove live: ws://127.0.0.1:{bound} (open it in Foxglove: Open connection, "
          f"Foxglove WebSocket)", file=sys.stderr, flush=True)
    return live, asyncio.create_task(live.run(), name="foxglove-live")


async def stop_live(handle: LiveHandle | None) -> None:
    if handle is None:
        return
    live, task = handle
    live.stop()
    await asyncio.gather(task, return_exceptions=True)
