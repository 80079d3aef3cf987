"""Synthetic results folders (docs/results-format.md, schema 1) for the report tests.

:func:`write_synthetic_run` is a plain function so other tests can import it
(``from tests.report.conftest import write_synthetic_run``); the fixtures wrap it.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from swarm_async.summary import (
    FormationSummary,
    MessageCounts,
    RunSummary,
    SafetySummary,
    SolveTimes,
    TrackerSwitch,
    TrafficCounts,
    UavSummary,
)
from swarm_async.telemetry import column_names

#: the order in which this fixture produces a row's values (written by the declared columns)
SYNTHETIC_FIELDS = (
    "tick", "t", "uav", "px", "py", "v", "theta", "a", "omega", "tracker", "solved", "fired",
    "vt_s", "vt_x", "vt_y", "vt_speed", "S", "S_star", "on_arc",
    "msg_sent", "msg_received", "msg_dropped", "msg_late", "msg_rejected", "agent_alive",
)
EDGES = ((1, 2), (2, 3))
D = 150.0
#: Offsets from the apex UAV 2 (V formation flying east, UAVs 1 and 3 behind-left/-right).
OFFSETS = {1: (D * math.cos(math.radians(135)), D * math.sin(math.radians(135))),
           2: (0.0, 0.0),
           3: (D * math.cos(math.radians(-135)), D * math.sin(math.radians(-135)))}


def _edge_angle_deg(a: int, b: int) -> float:
    dx = OFFSETS[b][0] - OFFSETS[a][0]
    dy = OFFSETS[b][1] - OFFSETS[a][1]
    return math.degrees(math.atan2(dy, dx))


def write_synthetic_run(
    run_dir: Path,
    *,
    ticks: int = 60,
    ts: float = 0.5,
    drops: bool = True,
    interrupted: bool = False,
    obstacle: bool = True,
    tracker_switch: bool = True,
    name: str = "synthetic_v",
) -> Path:
    """Write a made-up 3-UAV run: a V formation flying east along y = 0 at 25 m/s.

    UAV 2 tracks the virtual target, except ticks 30-41 where UAV 1 does (obstacle on its
    side) when ``tracker_switch``; solves fire E5 at tick 0, then E2 / E2|E4 every 4 ticks
    per UAV and E4 at a tracker change; with ``drops`` the network loses 10 % (UAV 3 loses a
    prediction every 9 ticks, UAV 1 gets one late every 13). ``interrupted`` cuts the file in
    the middle of the last tick and writes ``complete: false``. Returns ``run_dir``.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    ids = (1, 2, 3)
    speed, s_star = 25.0, 25.0
    limits = {"a_max": 2.0, "omega_max": 0.25, "v_min": 15.0, "v_max": 35.0}
    ob = {"id": 1, "center_m": [420.0, 260.0], "radius_m": 50.0, "safe_distance_m": 30.0}
    link: dict[str, Any] = {"delay_ticks": 0, "jitter_ticks": 0, "loss": None}
    if drops:
        link["loss"] = {"model": "bernoulli", "probability": 0.1}
    # The shape of swarm_async.scenario.Scenario.model_dump(mode="json") (defaults omitted).
    scenario: dict[str, Any] = {
        "run": {"name": name, "seed": 7, "duration_s": ticks * ts, "ts_s": ts},
        "uavs": [{"id": i, "position_m": [100.0 + OFFSETS[i][0], OFFSETS[i][1]],
                  "speed_mps": speed, "heading_deg": 0.0} for i in ids],
        "formation": {"edges": [{"a": a, "b": b, "distance_m": D,
                                 "angle_deg": _edge_angle_deg(a, b)} for a, b in EDGES],
                      "settle_threshold_m": 20.0, "settle_hold_s": 10.0},
        "mpc": {"horizon": 10, "limits": limits},
        "vtg": {"segments": [{"kind": "line", "length_m": 2000.0}], "k_v": 0.5,
                "t_h_line_s": 1.0, "t_h_arc_s": 2.0, "default_tracker": 2},
        "trigger": {"conditions": ["E2", "E4", "E5"], "eps_x_m": 8.0, "rho": 1.2},
        "obstacles": {"detection_range_m": 350.0, "items": [ob] if obstacle else []},
        "network": {"default": link, "links": []},
        "clock": {"mode": "lockstep"},
        "transport": {"kind": "memory"},
    }
    (run_dir / "scenario.toml").write_text(f'name = "{name}"\n', encoding="utf-8")
    (run_dir / "scenario.json").write_text(json.dumps(scenario, indent=2), encoding="utf-8")
    with (run_dir / "virtual_path.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["s", "x", "y"])
        for s in np.arange(0.0, 2000.0 + 1e-9, 5.0):
            w.writerow([f"{s:.1f}", f"{s:.1f}", "0.0"])

    events: list[dict[str, Any]] = [
        {"t": 0.0, "tick": 0, "type": "run_start", "scenario": name, "seed": 7,
         "transport": "memory", "clock": "lockstep", "deployment": "single-process",
         "uavs": list(ids)},
    ]
    counters = {i: dict.fromkeys(("sent", "received", "dropped", "late", "rejected"), 0)
                for i in ids}
    solves = {i: 0 for i in ids}
    fired_counts: dict[int, dict[str, int]] = {i: {} for i in ids}
    neighbours = {1: (2,), 2: (1, 3), 3: (2,)}
    rows: list[list[str]] = []
    tracker_prev = 2
    for k in range(ticks):
        t = k * ts
        apex_x = 100.0 + speed * t
        tracker = 1 if tracker_switch and 30 <= k <= 41 else 2
        if tracker != tracker_prev:
            events.append({"t": t, "tick": k, "type": "handover", "from": tracker_prev,
                           "to": tracker, "obstacle": 1 if tracker == 1 else None,
                           "messages": 2, "phase": "switch" if tracker == 1 else "return"})
        if obstacle and k == 28:
            events.append({"t": t, "tick": k, "type": "obstacle_detected", "uav": 1,
                           "obstacle": 1})
        gap = s_star + 5.0 * math.exp(-t / 4.0)  # S: target ahead of its tracker
        vt_s = apex_x + s_star
        for i in ids:
            decay = math.exp(-t / 5.0)
            ox, oy = OFFSETS[i]
            px = apex_x + ox + (-30.0 * decay if i == 3 else 0.0)
            py = oy + (40.0 * decay if i == 1 else 0.0)
            v = speed + 2.0 * decay * math.sin(t + i)
            theta = 0.05 * decay * math.cos(0.5 * t + i)
            a = max(-2.0, min(2.0, 1.5 * decay * math.cos(t + i)))
            omega = 0.1 * decay * math.sin(0.8 * t + i)
            if k == 0:
                fired = ["E5"]
            elif tracker != tracker_prev:
                fired = ["E4"]
            elif (k + i) % 4 == 0:
                fired = ["E2"] if (k // 4) % 2 else ["E2", "E4"]
            else:
                fired = []
            solved = bool(fired)
            if solved:
                solves[i] += 1
                for c in fired:
                    fired_counts[i][c] = fired_counts[i].get(c, 0) + 1
                events.append({"t": t, "tick": k, "type": "solve", "uav": i, "fired": fired,
                               "cost": 100.0 * decay + 1.0, "solve_ms": 3.0 + 0.1 * i})
            counters[i]["sent"] += 1
            for _j in neighbours[i]:
                counters[i]["received"] += 1
            if drops and i == 3 and k % 9 == 4:
                counters[i]["dropped"] += 1
                counters[i]["received"] -= 1
            if drops and i == 1 and k % 13 == 6:
                counters[i]["late"] += 1
            is_tracker = i == tracker
            s_target = s_star * v / speed  # S* = Va T_H with T_H = 1 s
            vt_speed = min(35.0, max(15.0, v + 0.5 * (s_target - gap)))
            rows.append([
                str(k), f"{t:.3f}", str(i), f"{px:.3f}", f"{py:.3f}", f"{v:.4f}",
                f"{theta:.5f}", f"{a:.4f}", f"{omega:.5f}", str(int(is_tracker)),
                str(int(solved)), "|".join(fired), f"{vt_s:.3f}", f"{vt_s:.3f}", "0.000",
                f"{vt_speed:.4f}", f"{gap:.3f}" if is_tracker else "", f"{s_target:.3f}",
                "1" if 30 <= k <= 41 else "0",
                *(str(counters[i][c]) for c in ("sent", "received", "dropped", "late", "rejected")),
                "1",
            ])
            if k % 20 == 19:
                events.append({"t": t, "tick": k, "type": "messages", "uav": i, **counters[i]})
        tracker_prev = tracker

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(column_names())
    w.writerows([dict(zip(SYNTHETIC_FIELDS, r)).get(c, "") for c in column_names()] for r in rows)
    text = buf.getvalue()
    full_ticks = ticks
    if interrupted:
        # Last tick: UAV 1's row complete, UAV 2's cut mid-line, UAV 3's never written.
        lines = text.splitlines(keepends=True)
        uav2_row = lines[-2]
        text = "".join(lines[:-2]) + uav2_row[: len(uav2_row) // 2]
        full_ticks = ticks - 1
    (run_dir / "trajectory.csv").write_text(text, encoding="utf-8")
    end_t = full_ticks * ts
    events.append({"t": end_t, "tick": full_ticks, "type": "run_end",
                   "complete": not interrupted,
                   "reason": "interrupted" if interrupted else "finished"})
    (run_dir / "events.jsonl").write_text(
        "".join(json.dumps(e) + "\n" for e in events), encoding="utf-8")

    summary = RunSummary(
        scenario=name, seed=7, run_id=f"{name}-0000", transport="memory", clock="lockstep",
        deployment="single-process", ticks=full_ticks, sim_time_s=end_t, wall_time_s=1.23,
        complete=not interrupted, trigger=["E2", "E4", "E5"], publish="every_tick",
        solves_total=sum(solves.values()),
        uavs={str(i): UavSummary(solves=solves[i], fired=fired_counts[i],
                                 messages=MessageCounts(**counters[i]), traffic=TrafficCounts(),
                                 missed_ticks=0) for i in ids},
        formation=FormationSummary(settle_time_s=6.5, max_distance_error_after_settle_m=13.37,
                                   rms_distance_error_m=9.87, max_shape_error_after_settle_m=17.25),
        min_separation_m=148.61,
        min_obstacle_clearance_m=91.42 if obstacle else None,
        min_obstacle_safe_clearance_m=61.42 if obstacle else None,
        safety=SafetySummary(mode="hard"),
        tracker_switches=([TrackerSwitch(t_s=15.0, from_uav=2, to_uav=1),
                           TrackerSwitch(t_s=21.0, from_uav=1, to_uav=2)]
                          if tracker_switch else []),
        solve_time_ms=SolveTimes(median=3.2, p95=3.3),
    )
    summary.write(run_dir / "summary.json")
    return run_dir


@pytest.fixture
def make_run(tmp_path: Path) -> Callable[..., Path]:
    """Factory: ``make_run(name="run", **options)`` writes a synthetic run under tmp_path."""

    def _make(dirname: str = "run", **options: Any) -> Path:
        return write_synthetic_run(tmp_path / dirname, **options)

    return _make


@pytest.fixture
def synthetic_run(make_run: Callable[..., Path]) -> Path:
    """A complete synthetic run with drops, an obstacle and a tracker switch."""
    return make_run()
