"""One row per sweep run, and the per-cell statistics made from rows. Pure: no I/O.

A row holds the run's cell and seed, every figure of the sweep table, the worst
separation and clearance and why the run failed, split into **safety** failures (two UAVs
closer than ``mpc.separation_m``, a UAV inside an obstacle's radius) and **liveness**
failures (the run did not complete, the formation never settled, ticks without exactly
one tracker). ``sweep.json``'s cells are computed from rows alone
(:func:`cell_statistics`), so a sweep read back from its rows, resumed, or merged from
shards gives the same table. :data:`METRIC_COLUMNS` declares the row's figures (name,
Parquet type, how a run summary gives it): a new figure is one line there.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from swarm_async.aggregate import Stats, stats
from swarm_async.bounds import clopper_pearson_upper
from swarm_async.scenario import Scenario
from swarm_async.summary import RunSummary

__all__ = ["CONFIDENCE", "METRIC_COLUMNS", "RunFailures", "cell_statistics", "failures_of",
           "held_formation", "row_columns", "row_of", "verdict"]

#: the confidence of the per-cell upper bounds on failure rates
CONFIDENCE = 0.95

Row = dict[str, Any]


@dataclass(frozen=True)
class RunFailures:
    """What went wrong in one run, by kind; ``problems``: the words of the sweep table."""

    incomplete: bool
    never_settled: bool
    separation_breach: bool
    incursion: bool
    tracker_gap_ticks: int
    problems: tuple[str, ...]

    @property
    def safety(self) -> bool:
        """A hard-safety failure: separation breach or obstacle incursion."""
        return self.separation_breach or self.incursion

    @property
    def liveness(self) -> bool:
        """A liveness failure: incomplete, never settled, or ticks without one tracker."""
        return self.incomplete or self.never_settled or self.tracker_gap_ticks > 0


def held_formation(final_distance_error_m: float | None, scenario: Scenario) -> bool:
    """Did a run end in formation: its worst edge-length error over the last settle-hold
    seconds (``formation.max_distance_error_final_m``) within the scenario's
    ``formation.settle_threshold_m`` (no figure: no)."""
    return (final_distance_error_m is not None
            and final_distance_error_m <= scenario.formation.settle_threshold_m)


def failures_of(summary: RunSummary, scenario: Scenario) -> RunFailures:
    """The failures of one run against its scenario's separation distance."""
    problems = []
    if not summary.complete:
        problems.append("incomplete")
    never_settled = summary.formation.settle_time_s is None
    if never_settled:
        problems.append("never settled")
    sep = summary.min_separation_m
    breach = sep is not None and sep < scenario.mpc.separation_m
    if breach:
        problems.append(f"separation {sep:.1f} m")
    clearance = summary.min_obstacle_clearance_m
    incursion = clearance is not None and clearance < 0.0
    if incursion:
        problems.append(f"obstacle incursion {clearance:.1f} m")
    gaps = summary.ticks_without_single_tracker
    if gaps:
        problems.append(f"{gaps} ticks without one tracker")
    return RunFailures(not summary.complete, never_settled, breach, incursion, gaps,
                       tuple(problems))


def verdict(summary: RunSummary, scenario: Scenario) -> list[str]:
    """What went wrong in one run (empty list: it survived)."""
    return list(failures_of(summary, scenario).problems)


def _per_uav(summary: RunSummary, value: float) -> float:
    return value / len(summary.uavs)


#: the figures of a row: (column, Parquet type, value from the run summary)
METRIC_COLUMNS: tuple[tuple[str, str, Callable[[RunSummary], Any]], ...] = (
    ("uavs", "int64", lambda s: len(s.uavs)),
    ("ticks", "int64", lambda s: s.ticks),
    ("sim_time_s", "float64", lambda s: s.sim_time_s),
    ("complete", "bool", lambda s: s.complete),
    ("settle_time_s", "float64", lambda s: s.formation.settle_time_s),
    ("steady_max_distance_error_m", "float64", lambda s: s.formation.max_distance_error_steady_m),
    ("steady_max_shape_error_m", "float64", lambda s: s.formation.max_shape_error_steady_m),
    ("final_max_shape_error_m", "float64", lambda s: s.formation.max_shape_error_final_m),
    ("final_max_distance_error_m", "float64", lambda s: s.formation.max_distance_error_final_m),
    ("min_separation_m", "float64", lambda s: s.min_separation_m),
    ("min_obstacle_clearance_m", "float64", lambda s: s.min_obstacle_clearance_m),
    ("ticks_without_single_tracker", "int64", lambda s: s.ticks_without_single_tracker),
    ("fallback_ticks", "int64", lambda s: s.safety.fallback_ticks),
    # ticks at which the world applied some UAV's stored plan because its answer did not come
    # in time (lockstep: clock.deadline_s of wall time): a run with any is not the
    # reproducible lockstep run (an overloaded machine), whatever its verdict
    ("missed_ticks", "int64", lambda s: sum(u.missed_ticks for u in s.uavs.values())),
    ("solves_total", "int64", lambda s: s.solves_total),
    ("solves_per_uav", "float64", lambda s: _per_uav(s, s.solves_total)),
    ("messages_dropped", "int64", lambda s: sum(u.messages.dropped for u in s.uavs.values())),
    ("messages_received", "int64", lambda s: sum(u.messages.received for u in s.uavs.values())),
    ("messages_per_uav_per_s", "float64", lambda s: s.mean_traffic_per_uav()["messages_per_s"]),
    ("bytes_per_uav_per_s", "float64", lambda s: s.mean_traffic_per_uav()["bytes_per_s"]),
)

#: the failure columns of a row
FAILURE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("survived", "bool"), ("safety_failure", "bool"), ("liveness_failure", "bool"),
    ("separation_breach", "bool"), ("incursion", "bool"), ("incomplete", "bool"),
    ("never_settled", "bool"), ("problems", "list<string>"),
)

#: did the run end in formation: every edge within ``formation.settle_threshold_m`` of its
#: length over the last ``settle_hold_s`` (a figure beside the verdict, not part of it: a
#: run that settled once and lost its shape for good is still "settled")
HELD_COLUMN = ("formation_held_at_end", "bool")

#: the one column that depends on the machine (left out when rows are compared)
WALL_TIME_COLUMN = ("wall_time_s", "float64")


def row_columns(dimension_columns: Sequence[tuple[str, str]]) -> list[tuple[str, str]]:
    """Every column of a row, in order: run name, grid position, the sweep's dimensions,
    seed, figures, failures, wall time."""
    return [("run", "string"), ("run_index", "int64"), *dimension_columns, ("seed", "int64"),
            *((name, kind) for name, kind, _ in METRIC_COLUMNS), HELD_COLUMN, *FAILURE_COLUMNS,
            WALL_TIME_COLUMN]


def row_of(summary: RunSummary, scenario: Scenario, *, run: str, run_index: int,
           cell: dict[str, Any], seed: int) -> Row:
    """The row of one finished run."""
    f = failures_of(summary, scenario)
    row: Row = {"run": run, "run_index": run_index, **cell, "seed": seed}
    row.update({name: get(summary) for name, _, get in METRIC_COLUMNS})
    row[HELD_COLUMN[0]] = held_formation(summary.formation.max_distance_error_final_m, scenario)
    row.update({"survived": not f.problems, "safety_failure": f.safety,
                "liveness_failure": f.liveness, "separation_breach": f.separation_breach,
                "incursion": f.incursion, "incomplete": f.incomplete,
                "never_settled": f.never_settled, "problems": list(f.problems),
                "wall_time_s": summary.wall_time_s})
    return row


def _worst(rows: Sequence[Row], column: str) -> dict[str, Any]:
    """The smallest value of ``column`` and the seed of the run that had it."""
    have = [r for r in rows if r[column] is not None]
    if not have:
        return {"value": None, "seed": None}
    low = min(have, key=lambda r: (r[column], r["seed"]))
    return {"value": low[column], "seed": low["seed"]}


def cell_statistics(rows: Sequence[Row]) -> dict[str, Any]:
    """The figures of one cell (sweep.json) from its rows, in their seed order."""

    def of(column: str) -> Stats:
        return stats(r.get(column) for r in rows)  # .get: rows of a sweep before a column

    n = len(rows)
    failing = [r for r in rows if not r["survived"]]
    safety = sum(1 for r in rows if r["safety_failure"])
    liveness = sum(1 for r in rows if r["liveness_failure"])
    dropped = sum(r["messages_dropped"] for r in rows)
    received = sum(r["messages_received"] for r in rows)
    return {
        "runs": n,
        "survived": n - len(failing),
        "problems": [list(r["problems"]) for r in failing],
        "settled": of("settle_time_s").n,
        "incursions": sum(1 for r in rows if r["incursion"]),
        "separation_breaches": sum(1 for r in rows if r["separation_breach"]),
        "settle_time_s": of("settle_time_s").mean_worst(),
        "steady_max_shape_error_m": of("steady_max_shape_error_m").mean_worst(),
        "final_max_shape_error_m": of("final_max_shape_error_m").mean_worst(),
        "final_max_distance_error_m": of("final_max_distance_error_m").mean_worst(),
        "ended_in_formation": sum(1 for r in rows if r.get(HELD_COLUMN[0])),
        "fallback_ticks": sum(r["fallback_ticks"] for r in rows),
        "runs_with_missed_ticks": sum(1 for r in rows if r.get("missed_ticks")),
        "steady_max_distance_error_m": of("steady_max_distance_error_m").mean_worst(),
        "min_separation_m": of("min_separation_m").min,
        "min_obstacle_clearance_m": of("min_obstacle_clearance_m").min,
        "ticks_without_single_tracker": sum(r["ticks_without_single_tracker"] for r in rows),
        "solves_per_uav": of("solves_per_uav").mean,
        "dropped_share": dropped / (dropped + received) if dropped + received else 0.0,
        "messages_per_uav_per_s": of("messages_per_uav_per_s").mean,
        "bytes_per_uav_per_s": of("bytes_per_uav_per_s").mean,
        "failures": len(failing),
        "safety_failures": safety,
        "liveness_failures": liveness,
        "failure_rate_upper_95": clopper_pearson_upper(len(failing), n, CONFIDENCE),
        "safety_failure_rate_upper_95": clopper_pearson_upper(safety, n, CONFIDENCE),
        "liveness_failure_rate_upper_95": clopper_pearson_upper(liveness, n, CONFIDENCE),
        "worst_separation": _worst(rows, "min_separation_m"),
        "worst_clearance": _worst(rows, "min_obstacle_clearance_m"),
        "failing_runs": [
            {"seed": r["seed"], "run": r["run"],
             "kind": "+".join(k for k, on in (("safety", r["safety_failure"]),
                                               ("liveness", r["liveness_failure"])) if on),
             "problems": list(r["problems"])}
            for r in failing
        ],
    }


def rows_by_cell(rows: Iterable[Row], cells: Sequence[tuple[tuple[str, Any], ...]]
                 ) -> dict[tuple[tuple[str, Any], ...], list[Row]]:
    """``rows`` grouped by cell (in ``cells`` order), each cell's rows in grid order."""
    keys = [k for k, _ in cells[0]] if cells else []
    grouped: dict[tuple[tuple[str, Any], ...], list[Row]] = {c: [] for c in cells}
    for r in sorted(rows, key=lambda r: r["run_index"]):
        grouped[tuple((k, r[k]) for k in keys)].append(r)
    return grouped
