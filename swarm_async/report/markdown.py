"""``report.md``: the run's summary numbers as tables, then the figures with captions.

Numbers come from ``summary.json``; when it lacks one (a killed run leaves no summary), the
simple counts are taken from ``trajectory.csv`` and marked with a dagger.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from swarm_async.formatting import MISSING
from swarm_async.formatting import report_value as fmt
from swarm_async.summary import FormationSummary, RunSummary, SolveTimes, TrackerSwitch

from .figures import FIGURES, error_band
from .loader import RunData

_DAGGER = "†"
_MISSING = MISSING
_COUNTERS = ("sent", "received", "dropped", "late", "rejected")


class _Numbers:
    """Summary values; without ``summary.json`` (a killed run) the run_start event's, the
    scenario's, or a count derived from the trajectory (remembered, to mark it)."""

    def __init__(self, data: RunData) -> None:
        self.data = data
        self.summary: RunSummary | None = data.summary
        self.derived = False
        self.start: Mapping[str, Any] = next(iter(data.events_of("run_start")), {})

    def _from_scenario(self, key: str) -> Any:
        sc = self.data.scenario
        if sc is None:
            return None
        return {"seed": sc.run.seed, "transport": sc.transport.kind, "clock": sc.clock.mode,
                "trigger": list(sc.trigger.conditions)}.get(key)

    def get(self, key: str, fallback: Any = None) -> tuple[Any, bool]:
        """(value, derived?) from summary.json, else run_start, else scenario.json, else
        ``fallback`` (derived from the trajectory)."""
        if self.summary is not None:
            return getattr(self.summary, key), False
        if key in self.start:
            return self.start[key], False
        value = self._from_scenario(key)
        if value is not None:
            return value, False
        if fallback is not None:
            self.derived = True
        return fallback, fallback is not None

    def cell(self, key: str, fallback: Any = None, unit: str = "") -> str:
        value, derived = self.get(key, fallback)
        return fmt(value, unit) + (_DAGGER if derived else "")


def _solves(data: RunData, uid: int) -> tuple[int, Counter[str]]:
    u = data.uavs[uid]
    solved = np.nan_to_num(u.solved) > 0.5
    fired: Counter[str] = Counter(c for j in np.flatnonzero(solved) for c in u.fired[j])
    return int(solved.sum()), fired


def _tracker_switches(data: RunData) -> list[TrackerSwitch]:
    tid = data.tracker_id
    finite = np.flatnonzero(np.isfinite(tid))
    return [
        TrackerSwitch(t_s=float(data.t[j]), from_uav=int(tid[i]), to_uav=int(tid[j]))
        for i, j in zip(finite, finite[1:])
        if tid[j] != tid[i]
    ]


def _min_separation(data: RunData) -> float | None:
    ids = data.uav_ids
    best = math.inf
    for n, a in enumerate(ids):
        for b in ids[n + 1:]:
            d = np.hypot(data.uavs[a].px - data.uavs[b].px, data.uavs[a].py - data.uavs[b].py)
            if np.isfinite(d).any():
                best = min(best, float(np.nanmin(d)))
    return best if math.isfinite(best) else None


def _fired_text(fired: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} {fmt(v)}" for k, v in sorted(fired.items())) or _MISSING


def run_table(data: RunData, nums: _Numbers) -> list[str]:
    """The run-level summary table."""
    ticks = len(data.ticks)
    status = "complete"
    if not data.complete:
        reason = data.end_reason
        status = "interrupted" + (f" ({reason})" if reason and reason != "interrupted" else "")
    trigger, trig_derived = nums.get("trigger", None)
    if trigger is None:
        seen = sorted({c for u in data.uav_ids for f in data.uavs[u].fired for c in f})
        trigger, trig_derived = (seen or None), bool(seen)
        nums.derived |= bool(seen)
    trigger_text = (" + ".join(trigger) if isinstance(trigger, list) else fmt(trigger))
    total = sum(_solves(data, u)[0] for u in data.uav_ids)
    form = nums.summary.formation if nums.summary is not None else FormationSummary()
    band = error_band(data)
    hold = data.scenario.formation.settle_hold_s if data.scenario is not None else 10.0
    settle_text = fmt(form.settle_time_s, "s") if form.settle_time_s is not None else (
        "not settled" if nums.summary is not None else _MISSING)
    switches, sw_derived = nums.get("tracker_switches", _tracker_switches(data))
    switch_text = ", ".join(
        f"{fmt(s.t_s, 's')}: {s.from_uav} → {s.to_uav}" for s in switches
    ) if switches else "none"
    solve_t = nums.summary.solve_time_ms if nums.summary is not None else SolveTimes()

    def dag(derived: bool) -> str:
        return _DAGGER if derived else ""

    rows = [
        ("Status", status),
        ("Scenario", fmt(data.scenario_name)),
        ("Seed", nums.cell("seed")),
        ("Ticks", nums.cell("ticks", ticks)),
        ("Sample time Ts", fmt(data.ts, "s")),
        ("Simulated time", nums.cell("sim_time_s", ticks * data.ts, "s")),
        ("Wall time", nums.cell("wall_time_s", unit="s")),
        ("Transport", nums.cell("transport")),
        ("Clock", nums.cell("clock")),
        ("Deployment", nums.cell("deployment")),
        ("Trigger set", trigger_text + dag(trig_derived)),
        ("FHOCP solves (total)", nums.cell("solves_total", total)),
        (f"Settle time (all edge errors < {fmt(band)} m for {fmt(hold)} s)", settle_text),
        ("Max distance error after settle", fmt(form.max_distance_error_after_settle_m, "m")),
        ("Max shape error after settle", fmt(form.max_shape_error_after_settle_m, "m")),
        ("RMS distance error", fmt(form.rms_distance_error_m, "m")),
        (f"Steady state (from {fmt(form.steady_from_s, 's')}): max / RMS distance error",
         f"{fmt(form.max_distance_error_steady_m, 'm')} / "
         f"{fmt(form.rms_distance_error_steady_m, 'm')}"),
        ("Max shape error in steady state", fmt(form.max_shape_error_steady_m, "m")),
        ("Min separation between UAVs", nums.cell("min_separation_m", _min_separation(data), "m")),
        ("Min obstacle clearance (to R)", _clearance(nums, "min_obstacle_clearance_m", data)),
        ("Min obstacle clearance (to R + ΔR)", _clearance(nums, "min_obstacle_safe_clearance_m", data)),
        ("Tracker switches", switch_text + dag(sw_derived)),
        ("Ticks without a single tracker", nums.cell(
            "ticks_without_single_tracker", int(np.isnan(data.tracker_id).sum()))),
        ("Solve time median / p95", f"{fmt(solve_t.median, 'ms')} / {fmt(solve_t.p95, 'ms')}"),
    ]
    out = ["| quantity | value |", "|---|---|"]
    out += [f"| {k} | {v} |" for k, v in rows]
    return out


def _clearance(nums: _Numbers, key: str, data: RunData) -> str:
    value, _ = nums.get(key)
    if value is None:
        return "no obstacles" if not data.obstacles and nums.summary is not None else _MISSING
    return fmt(value, "m")


def uav_table(data: RunData, nums: _Numbers) -> list[str]:
    """Per-UAV solves, fired counts and message counters."""
    per = nums.summary.uavs if nums.summary is not None else {}
    out = [
        "| UAV | solves | fired (count per condition) | sent | received | dropped (lost) "
        "| late | rejected |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for uid in data.uav_ids:
        s = per.get(str(uid))
        solves, fired = _solves(data, uid)
        cells = []
        cells.append(fmt(s.solves) if s is not None else fmt(solves) + _DAGGER)
        cells.append(_fired_text(s.fired) if s is not None else _fired_text(fired) + _DAGGER)
        for c in _COUNTERS:
            if s is not None:
                cells.append(fmt(getattr(s.messages, c)))
            else:
                col = data.uavs[uid].columns[f"msg_{c}"]
                last = col[np.isfinite(col)]
                cells.append(fmt(int(last[-1])) + _DAGGER if last.size else _MISSING)
        if any(_DAGGER in c for c in cells):
            nums.derived = True
        out.append(f"| {uid} | " + " | ".join(cells) + " |")
    return out


def render_markdown(
    data: RunData,
    figures: Mapping[str, Path],
    skipped: Mapping[str, str],
    warnings: list[str],
) -> str:
    """The text of report.md (figure links are relative to the report folder)."""
    nums = _Numbers(data)
    state = "" if data.complete else " (interrupted run)"
    lines = [f"# {data.scenario_name}{state}", ""]
    lines.append(f"Results folder: `{data.run_dir}`")
    lines.append("")
    if not data.complete:
        why = data.end_reason if data.end_reason not in (None, "interrupted") else None
        lines += [
            f"> **This run was interrupted**{f' ({why})' if why else ''}: "
            f"the report covers the {len(data.ticks)} ticks it simulated.",
            "",
        ]
    lines += ["## Summary", ""]
    lines += run_table(data, nums)
    lines += ["", "### Per UAV", ""]
    lines += uav_table(data, nums)
    if nums.derived:
        lines += ["", f"{_DAGGER} computed from trajectory.csv (not in summary.json)."]
    lines += ["", "## Figures", ""]
    for spec in FIGURES:
        if spec.name in figures:
            path = figures[spec.name]
            caption = spec.caption.replace("*", "\\*")
            lines += [f"### {spec.title}", "", f"![{spec.title}]({path.name})", "",
                      f"*{caption}*", ""]
    if skipped:
        lines += ["Not drawn:", ""]
        lines += [f"- `{name}.png`: {why}" for name, why in skipped.items()]
        lines.append("")
    if warnings:
        lines += ["## Warnings", ""]
        lines += [f"- {w}" for w in warnings]
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def write_markdown(
    data: RunData,
    report_dir: Path,
    figures: Mapping[str, Path],
    skipped: Mapping[str, str],
    warnings: list[str],
) -> Path:
    """Write ``report.md`` into ``report_dir``; returns its path."""
    path = report_dir / "report.md"
    path.write_text(render_markdown(data, figures, skipped, warnings), encoding="utf-8")
    return path
