"""The dashboard's header: swarm-wide figures of one snapshot packed into as few lines as the
width allows, and the one-line progress report of a run shown without a terminal."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from rich.text import Text

from swarm_async.snapshot import WorldSnapshot
from swarm_async.view.rates import Rates

__all__ = ["header_lines", "message_shares", "progress_line", "uav_errors", "worst_edges"]


def message_shares(snap: WorldSnapshot) -> tuple[float, float, float]:
    """Lost, late, rejected as fractions of the neighbour predictions due to the UAVs
    (received + lost + late + rejected, summed over UAVs)."""
    tot = dict.fromkeys(("received", "dropped", "late", "rejected"), 0)
    for _, u in snap.by_id():
        for k in tot:
            tot[k] += u.message_count(k)
    base = sum(tot.values())
    if not base:
        return 0.0, 0.0, 0.0
    return tot["dropped"] / base, tot["late"] / base, tot["rejected"] / base


def uav_errors(snap: WorldSnapshot) -> dict[int, float]:
    """Per UAV, the largest |distance error| of its edges, m."""
    out: dict[int, float] = {}
    for edge, err in snap.distance_errors.items():
        for uid in map(int, edge.split("-")):
            out[uid] = max(out.get(uid, 0.0), abs(float(err)))
    return out


def worst_edges(errors: Mapping[str, float], n: int) -> list[tuple[str, float]]:
    return sorted(errors.items(), key=lambda kv: -abs(kv[1]))[:n]


def _m(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f} m"


def header_lines(snap: WorldSnapshot, width: int, rates: Rates | None = None) -> list[Text]:
    """Swarm-wide figures packed into as few lines of at most ``width`` cells as they need."""
    tick, ticks = snap.tick, snap.ticks
    frac = tick / max(1, ticks)
    bar_n = 10
    bar = "#" * int(bar_n * frac) + "-" * (bar_n - int(bar_n * frac))
    rtf, sps = (rates or Rates()).of(snap)
    uavs = snap.by_id()
    alive = sum(1 for _, u in uavs if u.alive)
    lost, late, rej = message_shares(snap)
    dist = worst_edges(snap.distance_errors, 1)
    shape = worst_edges(snap.shape_errors, 1)
    clear = snap.min_clearance_m
    parts: list[Text] = [
        Text(str(snap.scenario), style="bold"),
        Text(f"tick {tick}/{ticks} [{bar}] {100 * frac:5.1f} %"),
        Text(f"t {snap.t:.1f} s"),
        Text("x" + ("-" if rtf is None else f"{rtf:.1f}") + " real time"),
        Text(f"{snap.transport}/{snap.clock}", style="dim"),
    ]
    if snap.paused:
        parts.append(Text(" PAUSED ", style="bold reverse yellow"))
    parts += [
        Text("worst edge " + (f"{dist[0][0]} {dist[0][1]:+.1f} m" if dist else "-"),
             style="bold red" if dist and abs(dist[0][1]) > 20 else ""),
        Text("worst shape " + (f"{shape[0][0]} {shape[0][1]:.1f} m" if shape else "-")),
        Text(f"min sep {_m(snap.min_separation_m)}"),
        Text("min clearance " + ("no obstacles" if clear is None else f"{clear:.1f} m"),
             style="bold red" if clear is not None and clear < 0 else ""),
        Text("solves/s " + ("-" if sps is None else f"{sps:.0f}")),
        Text(f"msgs lost {100 * lost:.1f} % late {100 * late:.1f} % rej {100 * rej:.1f} %"),
        Text(f"alive {alive}/{len(uavs)}", style="" if alive == len(uavs) else "bold red"),
        *environment_parts(snap),
    ]
    return _pack(parts, width)


def environment_parts(snap: WorldSnapshot) -> list[Text]:
    """With ``[network.radio]``: the worst link (its mean chance of loss over the last 5 s,
    ``link_quality``) and the payload bytes each UAV puts on the air per simulated second
    (mean over the UAVs); with ``[world.wind]``: the mean wind speed at the UAVs
    (``wind_mps``). Nothing otherwise."""
    parts: list[Text] = []
    if snap.link_quality:
        link, loss = max(snap.link_quality.items(), key=lambda kv: (kv[1], kv[0]))
        parts.append(Text(f"worst link {link} {100 * loss:.0f} %",
                          style="bold red" if loss > 0.5 else ""))
        sent = [t.prediction_bytes_sent + t.heartbeat_bytes_sent + t.request_bytes_sent
                for t in (u.traffic for u in snap.uavs.values()) if t is not None]
        if sent and snap.t > 0:
            parts.append(Text(f"on air {sum(sent) / len(snap.uavs) / snap.t / 1000:.2f} kB/s per UAV"))
    if snap.wind_mps:
        mean = sum(math.hypot(x, y) for x, y in snap.wind_mps.values()) / len(snap.wind_mps)
        parts.append(Text(f"wind {mean:.1f} m/s"))
    return parts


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


def progress_line(snapshot: WorldSnapshot) -> str:
    """One plain line: time, tick, solves, tracker and the worst three edges."""
    errors = snapshot.distance_errors
    worst = ", ".join(f"{e} {v:+.1f} m" for e, v in worst_edges(errors, 3))
    solves = snapshot.solves
    tracker = [str(i) for i, u in snapshot.by_id() if u.tracker]
    alive = sum(1 for _, u in snapshot.by_id() if u.alive)
    return (
        f"t={snapshot.t:.1f}s tick {snapshot.tick}/{snapshot.ticks} solves={solves} "
        f"tracker={','.join(tracker) or '-'} alive={alive}/{len(snapshot.uavs)} "
        f"worst edges ({len(errors)}): {worst}"
    )
