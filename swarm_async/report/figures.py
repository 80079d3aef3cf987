"""Figures of a run, after the paper's (Cai et al. 2020) Figs. 14-36.

Each ``fig_*`` function takes a :class:`~swarm_async.report.loader.RunData` and returns a
matplotlib :class:`~matplotlib.figure.Figure` (Agg canvas, no pyplot state), so tests can
inspect it before :func:`save_figure`. A function raises :class:`SkipFigure` when the run
has nothing to show for it (the reason goes into the report).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from .loader import RunData

#: Distance-error band when the scenario gives no settle threshold (the paper's 20 m).
ERROR_BAND_M = 20.0
#: Interval between formation snapshots on the trajectories figure.
SNAPSHOT_EVERY_S = 20.0
#: Window of the rolling message counts.
MESSAGE_WINDOW_S = 10.0

_LINESTYLES = ("-", "--", "-.", ":")
_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown",
            "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "h", "<", ">", "p")
_DPI = 120


class SkipFigure(Exception):
    """The run has nothing to show in this figure; the message says why."""


def uav_style(uav: int) -> dict[str, Any]:
    """Line style of a UAV: UAV 1 solid, 2 dashed, 3 dash-dot (as the paper), then dotted."""
    return {
        "color": _COLOURS[(uav - 1) % len(_COLOURS)],
        "linestyle": _LINESTYLES[(uav - 1) % len(_LINESTYLES)],
    }


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _title(name: str, data: RunData, paper: str) -> str:
    state = "" if data.complete else " [interrupted]"
    return f"{name} — {data.scenario_name}{state}\n(cf. paper {paper})"


def _condition_key(cond: str) -> tuple[str, int, str]:
    m = re.fullmatch(r"([A-Za-z]*)(\d+)(.*)", cond)
    return (m.group(1), int(m.group(2)), m.group(3)) if m else (cond, -1, "")


def _pair_distance(data: RunData, a: int, b: int) -> np.ndarray:
    ua, ub = data.uavs[a], data.uavs[b]
    distance: np.ndarray = np.hypot(ua.px - ub.px, ua.py - ub.py)
    return distance


# --------------------------------------------------------------------------- 1 trajectories


def _equal_aspect_height(data: RunData, width: float) -> float:
    """Figure height (in) that fits the scene at equal aspect: a long, flat scene (a straight
    path) gets a flat figure instead of a square one that is mostly empty."""
    xs = [u.px[np.isfinite(u.px)] for u in data.uavs.values()]
    ys = [u.py[np.isfinite(u.py)] for u in data.uavs.values()]
    if data.virtual_path is not None:
        xs.append(data.virtual_path[:, 1])
        ys.append(data.virtual_path[:, 2])
    x = np.concatenate(xs) if xs else np.zeros(1)
    y = np.concatenate(ys) if ys else np.zeros(1)
    if not x.size or not y.size:
        return 7.5
    span_x = max(float(np.ptp(x)), 1.0)
    span_y = max(float(np.ptp(y)), 1.0)
    return float(np.clip(width * span_y / span_x * 1.3 + 1.6, 4.0, 9.0))


def fig_trajectories(data: RunData) -> Figure:
    """Formation trajectories, virtual path, obstacles and snapshots (Figs. 14, 19, 25, 31)."""
    fig = _new_figure(9.0, _equal_aspect_height(data, width=9.0))
    ax = fig.add_subplot()
    if data.virtual_path is not None:
        vp = data.virtual_path
        ax.plot(vp[:, 1], vp[:, 2], color="0.6", linewidth=3.0, alpha=0.6, zorder=1,
                label="virtual trajectory")
    for uid in data.uav_ids:
        u = data.uavs[uid]
        ax.plot(u.px, u.py, linewidth=1.4, zorder=3, label=f"UAV {uid}", **uav_style(uid))
        first = np.flatnonzero(np.isfinite(u.px))
        if first.size:
            ax.plot(u.px[first[0]], u.py[first[0]], marker="o", markersize=5, zorder=4,
                    color=uav_style(uid)["color"], linestyle="none")
    for ob in data.obstacles:
        ax.add_patch(Circle(ob.center_m, ob.radius_m, facecolor="0.35", edgecolor="0.2",
                            alpha=0.7, zorder=2))
        ax.add_patch(Circle(ob.center_m, ob.radius_m + ob.safe_distance_m, fill=False,
                            edgecolor="0.2", linestyle="--", linewidth=1.0, zorder=2))
        top = ob.radius_m + ob.safe_distance_m
        ax.annotate(f"obstacle {ob.id}", (ob.center_m[0], ob.center_m[1] + top), ha="center",
                    va="bottom", fontsize=8, color="0.15", zorder=5,
                    xytext=(0, 2), textcoords="offset points")
    # Formation snapshots: the UAVs joined along the neighbour edges every ~20 s.
    t = data.t
    if len(t):
        marks = list(np.arange(t[0], t[-1] + 1e-9, SNAPSHOT_EVERY_S))
        if t[-1] - marks[-1] > SNAPSHOT_EVERY_S / 2:  # the final formation, unless too close
            marks.append(t[-1])
        idx = sorted({int(np.argmin(np.abs(t - m))) for m in marks})
        for j in idx:
            for e in data.edges:
                ua, ub = data.uavs[e.a], data.uavs[e.b]
                ax.plot([ua.px[j], ub.px[j]], [ua.py[j], ub.py[j]], color="black",
                        linewidth=0.8, alpha=0.8, zorder=4)
            for uid in data.uav_ids:
                ax.plot(data.uavs[uid].px[j], data.uavs[uid].py[j], marker="^", markersize=6,
                        color=uav_style(uid)["color"], markeredgecolor="black",
                        markeredgewidth=0.5, linestyle="none", zorder=5)
            xs = [data.uavs[i].px[j] for i in data.uav_ids]
            ys = [data.uavs[i].py[j] for i in data.uav_ids]
            if np.isfinite(xs).any():
                ax.annotate(f"{t[j]:.0f} s", (np.nanmax(xs), np.nanmax(ys)), fontsize=7,
                            color="0.25", xytext=(4, 4), textcoords="offset points")
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], color="black", linewidth=0.8, marker="^", markersize=6,
                          markerfacecolor="white"))
    labels.append(f"formation every {SNAPSHOT_EVERY_S:.0f} s")
    if data.obstacles:
        handles.append(Circle((0, 0), 1, facecolor="0.35", alpha=0.7))
        labels.append("obstacle (radius R)")
        handles.append(Line2D([], [], color="0.2", linestyle="--"))
        labels.append("safe circle R + ΔR")
    ax.legend(handles, labels, loc="best", fontsize=8, framealpha=0.9)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.grid(True, alpha=0.3)
    ax.set_title(_title("Formation trajectories", data, "Figs. 14, 19, 25, 31"))
    return fig


# --------------------------------------------------------------------------- 2 distances


def fig_distances(data: RunData) -> Figure:
    """Neighbour distances with desired distances, and distance errors (Figs. 15, 20, 26, 32).

    The top axes holds exactly one solid line per edge plus its dashed desired line; without
    a scenario, one line per pair of UAVs and no desired line.
    """
    with_desired = list(data.edges)
    fig = _new_figure(9.0, 7.0 if with_desired else 4.5)
    ax = fig.add_subplot(2 if with_desired else 1, 1, 1)
    for n, (a, b) in enumerate(data.pairs):
        colour = _COLOURS[n % len(_COLOURS)]
        ax.plot(data.t, _pair_distance(data, a, b), color=colour, linewidth=1.4,
                label=f"{edge_label(a, b)}: UAV {a}–UAV {b}")
    for n, e in enumerate(with_desired):
        ax.axhline(e.distance_m, color=_COLOURS[n % len(_COLOURS)], linestyle="--",
                   linewidth=1.0, label=f"desired {edge_label(e.a, e.b)} = {e.distance_m:g} m")
    ax.set_ylabel("distance [m]")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best", ncol=2)
    ax.set_title(_title("Distances between neighbour UAVs", data, "Figs. 15, 20, 26, 32"))
    if with_desired:
        ax2 = fig.add_subplot(2, 1, 2, sharex=ax)
        band = error_band(data)
        ax2.axhspan(-band, band, color="tab:green", alpha=0.12, label=f"±{band:g} m")
        for n, e in enumerate(with_desired):
            ax2.plot(data.t, _pair_distance(data, e.a, e.b) - e.distance_m,
                     color=_COLOURS[n % len(_COLOURS)], linewidth=1.2,
                     label=f"{edge_label(e.a, e.b)} error")
        for y in (-band, band):
            ax2.axhline(y, color="tab:green", linestyle="--", linewidth=0.8)
        eps_p = _eps_p(data)
        if eps_p is not None and eps_p != band:
            for n, y in enumerate((-eps_p, eps_p)):
                ax2.axhline(y, color="tab:purple", linestyle=":", linewidth=1.0,
                            label=f"E3 threshold ±{eps_p:g} m" if n == 0 else None)
        settle = data.summary.formation.settle_time_s if data.summary is not None else None
        if settle is not None:
            ax2.axvline(settle, color="black", linestyle=":", linewidth=1.0,
                        label=f"settled at {settle:g} s")
        ax2.set_ylabel("distance error [m]")
        ax2.set_xlabel("time [s]")
        ax2.grid(True, alpha=0.3)
        ax2.legend(fontsize=8, loc="best", ncol=2)
        # Zoom on the band region once the start-up transient is over, when it is large.
        errs = np.concatenate([_pair_distance(data, e.a, e.b) - e.distance_m for e in with_desired])
        finite = errs[np.isfinite(errs)]
        if finite.size:
            lim = max(float(np.max(np.abs(finite))), band, eps_p or 0.0) * 1.1
            ax2.set_ylim(-lim, lim)
    return fig


def edge_label(a: int, b: int) -> str:
    """``d12`` for the edge 1-2 (``d10-11`` once an id has two digits)."""
    return f"d{a}{b}" if a < 10 and b < 10 else f"d{a}-{b}"


def error_band(data: RunData) -> float:
    """The settle band: the scenario's ``formation.settle_threshold_m``, else 20 m."""
    return data.scenario.formation.settle_threshold_m if data.scenario else ERROR_BAND_M


def _eps_p(data: RunData) -> float | None:
    """E3's distance threshold eps_p when E3 is among the trigger conditions."""
    if data.scenario is None or "E3" not in data.scenario.trigger.conditions:
        return None
    return data.scenario.trigger.eps_p_m


# --------------------------------------------------------------------------- 3 states


def fig_states_controls(data: RunData) -> Figure:
    """v, theta, a, omega per UAV with the limits dashed (Figs. 16, 21, 27, 33)."""
    fig = _new_figure(11.0, 7.5)
    axes = fig.subplots(2, 2, sharex=True).ravel()
    lim = data.scenario.mpc.limits if data.scenario is not None else None
    panels: list[tuple[str, str, Callable[[np.ndarray], np.ndarray], list[float]]] = [
        ("v", "speed v [m/s]", lambda x: x, [lim.v_min, lim.v_max] if lim else []),
        ("theta", "heading θ [deg]", lambda x: np.degrees(_unwrap(x)), []),
        ("a", "acceleration a [m/s²]", lambda x: x, [lim.a_max, -lim.a_max] if lim else []),
        ("omega", "turn rate ω [deg/s]", np.degrees,
         [lim.omega_max, -lim.omega_max] if lim else []),
    ]
    for ax, (col, label, conv, limits) in zip(axes, panels):
        for uid in data.uav_ids:
            ax.plot(data.t, conv(data.uavs[uid].columns[col]), linewidth=1.1,
                    label=f"UAV {uid}", **uav_style(uid))
        for n, y in enumerate(limits):
            y_plot = math.degrees(y) if col == "omega" else y
            ax.axhline(y_plot, color="black", linestyle="--", linewidth=0.9,
                       label="limit" if n == 0 else None)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("time [s]")
    handles, labels = axes[2].get_legend_handles_labels()
    if not any(lb == "limit" for lb in labels):
        handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9)
    fig.suptitle(_title("State and control trajectories", data, "Figs. 16, 21, 27, 33"))
    return fig


def _unwrap(x: np.ndarray) -> np.ndarray:
    out = x.copy()
    ok = np.isfinite(x)
    if ok.any():
        out[ok] = np.unwrap(x[ok])
    return out


# --------------------------------------------------------------------------- 4 VTG


def tracker_rows(data: RunData, column: str) -> np.ndarray:
    """The value of ``column`` on the tracker's row at each tick (NaN with no single tracker)."""
    tid = data.tracker_id
    out = np.full(len(data.ticks), np.nan)
    for uid in data.uav_ids:
        sel = tid == uid
        out[sel] = data.uavs[uid].columns[column][sel]
    return out


def fig_vtg(data: RunData) -> Figure:
    """V_T and Va, S and S* from the tracker's rows (Figs. 17, 22, 28, 34).

    With one tracker the paper's marks are used (blue asterisks for V_T and S, black crosses
    for Va and S*); when the tracker changes, V_T and S take the tracker UAV's colour (Fig. 34).
    """
    tid = data.tracker_id
    if not np.isfinite(tid).any():
        raise SkipFigure("no tick has a single tracker (tracker column empty)")
    if not any(data.uavs[i].has("vt_speed") or data.uavs[i].has("S") for i in data.uav_ids):
        raise SkipFigure("trajectory.csv has no vt_speed / S values")
    vt, va = tracker_rows(data, "vt_speed"), tracker_rows(data, "v")
    s, s_star = tracker_rows(data, "S"), tracker_rows(data, "S_star")
    on_arc = tracker_rows(data, "on_arc")
    trackers = sorted({int(x) for x in tid[np.isfinite(tid)]})
    fig = _new_figure(10.0, 7.0)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ms = 4.0 if len(data.t) > 200 else 6.0
    for ax, own, other, own_name, other_name, unit in (
        (ax1, vt, va, "V_T (virtual target)", "Va (tracker UAV)", "speed [m/s]"),
        (ax2, s, s_star, "S (target–tracker)", "S* = Va·T_H", "distance [m]"),
    ):
        _shade_arcs(ax, data.t, on_arc)
        if len(trackers) == 1:
            ax.plot(data.t, own, linestyle="none", marker="*", markersize=ms, color="tab:blue",
                    label=own_name)
        else:
            for uid in trackers:
                sel = tid == uid
                ax.plot(data.t[sel], own[sel], linestyle="none", marker="*", markersize=ms,
                        color=uav_style(uid)["color"], label=f"{own_name}, tracker UAV {uid}")
        ax.plot(data.t, other, linestyle="none", marker="x", markersize=ms * 0.8,
                color="black", markeredgewidth=0.8, label=other_name)
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    ax2.set_xlabel("time [s]")
    fig.suptitle(_title("Velocity and distance variables in VTG", data, "Figs. 17, 22, 28, 34"))
    return fig


def _shade_arcs(ax: Any, t: np.ndarray, on_arc: np.ndarray) -> None:
    """Shade the intervals where the virtual target is on an arc."""
    flag = np.nan_to_num(on_arc) > 0.5
    if not flag.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flag.astype(int), [0]])))
    half = (t[1] - t[0]) / 2 if len(t) > 1 else 0.5
    for n, (lo, hi) in enumerate(zip(edges[::2], edges[1::2])):
        ax.axvspan(t[lo] - half, t[hi - 1] + half, color="0.85", alpha=0.6, zorder=0,
                   label="target on arc" if n == 0 else None)


# --------------------------------------------------------------------------- 5 triggers


def fig_triggers(data: RunData) -> Figure:
    """Event-triggered instants, one row (axes) per UAV, marked by first fired condition
    (Figs. 23, 29, 35)."""
    n = len(data.uav_ids)
    firsts: dict[int, list[str]] = {}
    times: dict[int, np.ndarray] = {}
    for uid in data.uav_ids:
        u = data.uavs[uid]
        sel = np.flatnonzero(np.nan_to_num(u.solved) > 0.5)
        times[uid] = data.t[sel]
        firsts[uid] = [u.fired[j][0] if u.fired[j] else "none" for j in sel]
    conds = sorted({c for f in firsts.values() for c in f if c != "none"}, key=_condition_key)
    if any("none" in f for f in firsts.values()):
        conds.append("none")
    style = {
        c: (_MARKERS[k % len(_MARKERS)], _COLOURS[k % len(_COLOURS)]) for k, c in enumerate(conds)
    }
    if "none" in style:
        style["none"] = (".", "0.4")
    ms = 4.0 if len(data.t) <= 200 else 2.5
    fig = _new_figure(10.0, 1.3 + 1.05 * n)
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0])
    for ax, uid in zip(axes, data.uav_ids):
        first = np.array(firsts[uid], dtype=object)
        for c in conds:
            sel = first == c
            if sel.any():
                marker, colour = style[c]
                ax.vlines(times[uid][sel], 0, 1, color=colour, linewidth=0.6, alpha=0.6)
                ax.plot(times[uid][sel], np.ones(int(sel.sum())), linestyle="none",
                        marker=marker, markersize=ms, color=colour, label=c)
        ax.set_ylim(0, 1.35)
        ax.set_yticks([])
        ax.set_ylabel(f"UAV {uid}\n{len(times[uid])} solves", rotation=0, ha="right",
                      va="center", fontsize=9)
        ax.grid(True, axis="x", alpha=0.3)
        if len(data.t):
            ax.set_xlim(data.t[0] - data.ts, data.t[-1] + data.ts)
    axes[-1].set_xlabel("time [s]")
    handles = [Line2D([], [], linestyle="none", marker=style[c][0], color=style[c][1])
               for c in conds]
    labels = [c if c != "none" else "solved, no condition logged" for c in conds]
    if handles:
        fig.legend(handles, labels, loc="outside right upper", fontsize=8,
                   title="first condition", title_fontsize=8)
    per_uav = ", ".join(f"UAV {u}: {len(times[u])}" for u in data.uav_ids)
    fig.suptitle(_title("Event-triggered instants", data, "Figs. 23, 29, 35")
                 + f"\nsolves — {per_uav}", fontsize=10)
    return fig


# --------------------------------------------------------------------------- 6 tracker


def fig_tracker(data: RunData) -> Figure:
    """The tracker UAV id against time (Fig. 36)."""
    tid = data.tracker_id
    if not np.isfinite(tid).any():
        raise SkipFigure("no tick has a single tracker (tracker column empty)")
    fig = _new_figure(9.0, 3.5)
    ax = fig.add_subplot()
    ax.step(data.t, tid, where="post", color="black", linewidth=1.5, label="tracker")
    gaps = ~np.isfinite(tid)
    if gaps.any():
        ax.plot(data.t[gaps], np.full(int(gaps.sum()), min(data.uav_ids) - 0.4), "|",
                color="tab:red", label="no single tracker")
    finite = np.flatnonzero(np.isfinite(tid))
    changes = [j for a, j in zip(finite, finite[1:]) if tid[j] != tid[a]]
    for j in changes:
        prev = tid[finite[finite < j][-1]]
        ax.annotate(f"{int(prev)}→{int(tid[j])}\n{data.t[j]:.1f} s", (data.t[j], tid[j]),
                    xytext=(4, -2 if tid[j] > prev else 4), textcoords="offset points",
                    fontsize=8, va="top" if tid[j] > prev else "bottom")
    ax.set_yticks(list(data.uav_ids), [f"UAV {i}" for i in data.uav_ids])
    ax.set_ylim(min(data.uav_ids) - 0.6, max(data.uav_ids) + 0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tracking UAV")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(_title("UAV tracking the virtual target", data, "Fig. 36"))
    return fig


# --------------------------------------------------------------------------- safety

def min_separation_per_uav(data: RunData) -> dict[int, np.ndarray]:
    """Per UAV and tick, the distance to the nearest other UAV, m."""
    pos = {i: np.column_stack([data.uavs[i].px, data.uavs[i].py]) for i in data.uav_ids}
    out = {}
    for i in data.uav_ids:
        gaps = [np.hypot(*(pos[j] - pos[i]).T) for j in data.uav_ids if j != i]
        out[i] = np.min(gaps, axis=0) if gaps else np.full(len(data.t), np.nan)
    return out


def min_clearance_per_uav(data: RunData) -> dict[int, np.ndarray]:
    """Per UAV and tick, the distance to the nearest obstacle's edge |p - O| - R, m."""
    out = {}
    for i in data.uav_ids:
        gaps = [np.hypot(data.uavs[i].px - o.center_m[0], data.uavs[i].py - o.center_m[1])
                - o.radius_m for o in data.obstacles]
        out[i] = np.min(gaps, axis=0)
    return out


def fig_safety(data: RunData) -> Figure:
    """Each UAV's separation to its nearest UAV and clearance to the nearest obstacle's edge,
    with the constraint lines and the safety fallbacks marked."""
    if len(data.uav_ids) < 2 and not data.obstacles:
        raise SkipFigure("one UAV and no obstacle: nothing to keep apart")
    panels = 2 if data.obstacles else 1
    fig = _new_figure(9.0, 3.2 * panels)
    axes = fig.subplots(panels, 1, sharex=True, squeeze=False)[:, 0]
    separation = data.scenario.mpc.separation_m if data.scenario is not None else None
    safety = data.scenario.safety if data.scenario is not None else None
    hard = safety is not None and safety.mode == "hard"
    fallbacks = data.events_of("safety_fallback")
    fallback_t = np.array([float(e["t"]) for e in fallbacks])
    fallback_uav = [int(e["uav"]) for e in fallbacks]

    def mark_fallbacks(ax: Any, values: dict[int, np.ndarray]) -> None:
        if not len(fallback_t):
            return
        index = np.clip(np.searchsorted(data.t, fallback_t), 0, len(data.t) - 1)
        ys = [values[u][k] for u, k in zip(fallback_uav, index)]
        ax.plot(fallback_t, ys, "x", color="tab:red", markersize=6,
                label=f"safety fallback ({len(fallback_t)})")

    seps = min_separation_per_uav(data)
    ax = axes[0]
    for i in data.uav_ids:
        ax.plot(data.t, seps[i], label=f"UAV {i}", **uav_style(i))
    if separation is not None:
        ax.axhline(separation, color="tab:red", linestyle="--", linewidth=1.2,
                   label=f"separation {separation:g} m")
        margin = safety.separation_margin_m if safety is not None else 0.0
        if hard and margin:
            ax.axhline(separation + margin, color="tab:red", linestyle=":", linewidth=1.0,
                       label=f"hard constraint {separation + margin:g} m (+ r(age))")
    mark_fallbacks(ax, seps)
    ax.set_ylabel("nearest UAV [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best", ncol=2)
    if data.obstacles:
        clear = min_clearance_per_uav(data)
        ax = axes[1]
        for i in data.uav_ids:
            ax.plot(data.t, clear[i], label=f"UAV {i}", **uav_style(i))
        ax.axhline(0.0, color="tab:red", linestyle="--", linewidth=1.2, label="obstacle edge R")
        margin = safety.obstacle_margin_m if safety is not None else 0.0
        if hard and margin:
            ax.axhline(margin, color="tab:red", linestyle=":", linewidth=1.0,
                       label=f"hard constraint R + {margin:g} m")
        safe = [o.safe_distance_m for o in data.obstacles]
        if safe:
            ax.axhline(min(safe), color="tab:gray", linestyle="--", linewidth=1.0,
                       label=f"R + dR (dR = {min(safe):g} m)")
        mark_fallbacks(ax, clear)
        low = min(float(np.nanmin(c)) for c in clear.values())
        ax.set_ylim(min(-10.0, low - 10.0), max(200.0, 3 * max(safe, default=50.0)))
        ax.set_ylabel("nearest obstacle edge [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best", ncol=2)
    axes[-1].set_xlabel("time [s]")
    mode = safety.mode if safety is not None else "unknown"
    state = "" if data.complete else " [interrupted]"
    axes[0].set_title(f"Separation and obstacle clearance ({mode} safety) — "
                      f"{data.scenario_name}{state}\n(no paper counterpart)")
    return fig


# --------------------------------------------------------------------------- 7 messages

def network_impaired(data: RunData) -> bool:
    """Whether the scenario's ``network`` impairs any link (default or per-link override)."""
    return data.scenario is not None and data.scenario.network.impaired


def _counter(data: RunData, uid: int, name: str) -> np.ndarray:
    return data.uavs[uid].columns[f"msg_{name}"]


def messages_skip_reason(data: RunData) -> str | None:
    """Why the messages figure is not drawn, or None if it should be."""
    lost = any(
        np.nan_to_num(_counter(data, u, c)).max(initial=0) > 0
        for u in data.uav_ids for c in ("dropped", "late")
    )
    if lost or network_impaired(data):
        return None
    if not any(data.uavs[u].has("msg_sent") for u in data.uav_ids):
        return "trajectory.csv has no message counters"
    return "network not impaired and no message was dropped or late"


def rolling_increments(cumulative: np.ndarray, window: int) -> np.ndarray:
    """Per-tick increments of a cumulative counter, summed over the last ``window`` ticks."""
    c = np.nan_to_num(np.maximum.accumulate(np.nan_to_num(cumulative, nan=0.0)))
    shifted = np.concatenate([np.zeros(window), c])[: len(c)]
    increments: np.ndarray = c - shifted
    return increments


def fig_messages(data: RunData) -> Figure:
    """Messages sent / received / lost / late per UAV, rolling sums over 10 s."""
    reason = messages_skip_reason(data)
    if reason is not None:
        raise SkipFigure(reason)
    window = max(1, round(MESSAGE_WINDOW_S / data.ts))
    n = len(data.uav_ids)
    fig = _new_figure(10.0, 1.5 + 2.0 * n)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    series = (("sent", "tab:blue", "-"), ("received", "tab:green", "--"),
              ("dropped", "tab:red", "-"), ("late", "tab:orange", "-."))
    for ax, uid in zip(axes, data.uav_ids):
        for name, colour, ls in series:
            label = "dropped (lost)" if name == "dropped" else name
            ax.plot(data.t, rolling_increments(_counter(data, uid, name), window), color=colour,
                    linestyle=ls, linewidth=1.2, label=label)
        ax.set_ylabel(f"UAV {uid}\nmsgs / {MESSAGE_WINDOW_S:g} s")
        ax.grid(True, alpha=0.3)
        ax.set_ylim(bottom=0)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=4,
               fontsize=9)
    axes[-1].set_xlabel("time [s]")
    state = "" if data.complete else " [interrupted]"
    impaired = "impaired network" if network_impaired(data) else "network"
    fig.suptitle(f"Prediction messages per UAV ({impaired}), rolling sum over "
                 f"{MESSAGE_WINDOW_S:g} s — {data.scenario_name}{state}")
    return fig


# --------------------------------------------------------------------------- registry


@dataclass(frozen=True)
class FigureSpec:
    """A figure of the report: file name, builder and caption."""

    name: str
    title: str
    build: Callable[[RunData], Figure]
    caption: str


FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("trajectories", "Formation trajectories", fig_trajectories,
               "Formation trajectories with the virtual trajectory, obstacles and formation "
               "snapshots (mirrors paper Figs. 14, 19, 25, 31)."),
    FigureSpec("distances", "Distances between neighbour UAVs", fig_distances,
               "Distances between neighbour UAVs with the desired distances dashed, and the "
               "distance errors against the ±20 m band (mirrors Figs. 15, 20, 26, 32)."),
    FigureSpec("states_controls", "States and controls", fig_states_controls,
               "Speed, heading, acceleration and turn rate of each UAV with their limits "
               "(mirrors Figs. 16, 21, 27, 33)."),
    FigureSpec("vtg", "Virtual target guidance", fig_vtg,
               "Virtual-target speed V_T against the tracker's speed Va, and distance S against "
               "S* (mirrors Figs. 17, 22, 28, 34)."),
    FigureSpec("triggers", "Event-triggered instants", fig_triggers,
               "Event-triggered instants of each UAV, marked by the first condition that fired "
               "(mirrors Figs. 23, 29, 35)."),
    FigureSpec("tracker", "Tracking UAV", fig_tracker,
               "UAV tracking the virtual target against time (mirrors Fig. 36)."),
    FigureSpec("safety", "Separation and obstacle clearance", fig_safety,
               "Each UAV's distance to its nearest UAV and to the nearest obstacle edge, with "
               "the separation, the obstacle edge and the hard-constraint lines; red crosses "
               "mark safety fallbacks (no paper counterpart: the hard safety layer)."),
    FigureSpec("messages", "Messages", fig_messages,
               "Prediction messages sent, received, lost and late per UAV, rolling sums over "
               "10 s (no paper counterpart: network impairments)."),
)


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG to ``path``."""
    fig.savefig(path, dpi=_DPI)
    return path


def render_all(
    data: RunData, out_dir: Path, names: Iterable[str] | None = None
) -> tuple[dict[str, Path], dict[str, str], list[str]]:
    """Build and save the figures; returns (written paths, skipped reasons, warnings)."""
    wanted = set(names) if names is not None else None
    written: dict[str, Path] = {}
    skipped: dict[str, str] = {}
    warnings: list[str] = []
    out_dir.mkdir(parents=True, exist_ok=True)
    for spec in FIGURES:
        if wanted is not None and spec.name not in wanted:
            continue
        target = out_dir / f"{spec.name}.png"
        try:
            fig = spec.build(data)
        except SkipFigure as exc:
            skipped[spec.name] = str(exc)
            target.unlink(missing_ok=True)
            continue
        except Exception as exc:  # one bad figure must not lose the rest of the report
            skipped[spec.name] = f"could not be drawn: {type(exc).__name__}: {exc}"
            warnings.append(f"{target.name} could not be drawn: {type(exc).__name__}: {exc}")
            target.unlink(missing_ok=True)
            continue
        written[spec.name] = save_figure(fig, target)
    return written, skipped, warnings
