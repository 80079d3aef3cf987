"""The sweep's rows: one per finished run (Parquet, or JSON lines without pyarrow), the
figures of its summary, its failures split into safety and liveness, and the per-cell
statistics and bounds of sweep.json made from them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.sweep import SweepError, sweep
from agents.sweep_store import RowStore
from swarm_async.bounds import clopper_pearson_upper
from swarm_async.scenario import load_scenario, with_overrides
from swarm_async.summary import RunSummary
from swarm_async.sweep_rows import cell_statistics, failures_of, row_of

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"


def short_case_a(duration_s: float = 30.0):
    """Case A, short, with a lockstep deadline no loaded machine misses."""
    patient = load_scenario(CASE_A).with_patch({"clock": {"deadline_s": 120.0}})
    return with_overrides(patient, duration_s=duration_s)


def test_every_run_appends_a_row_with_its_summary_figures(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet", reason="the Parquet rows need pyarrow")
    result = sweep(short_case_a(10.0), [0.0, 0.5], [2], [1, 2], tmp_path, CASE_A)
    rows = pq.read_table(tmp_path / "rows").to_pylist()
    assert [r["run"] for r in rows] == ["loss0-delay2-seed1", "loss0-delay2-seed2",
                                        "loss0.5-delay2-seed1", "loss0.5-delay2-seed2"]
    assert [r["run_index"] for r in rows] == [0, 1, 2, 3]
    for r in rows:
        s = RunSummary.read(tmp_path / r["run"] / "summary.json")
        assert (r["seed"], r["loss"], r["delay_ticks"]) == (s.seed, r["loss"], 2)
        assert r["min_separation_m"] == s.min_separation_m
        assert r["settle_time_s"] == s.formation.settle_time_s
        assert r["solves_total"] == s.solves_total
        assert r["messages_dropped"] == sum(u.messages.dropped for u in s.uavs.values())
        assert r["survived"] == (not r["problems"])
        assert r["never_settled"] == (s.formation.settle_time_s is None)
    lossy = [r for r in rows if r["loss"] == 0.5]
    assert all(r["messages_dropped"] > 0 for r in lossy)
    for cell in result["cells"]:
        mine = [r for r in rows if r["loss"] == cell["loss"]]
        assert cell["runs"] == 2
        assert cell["failures"] == sum(not r["survived"] for r in mine)
        assert cell["failure_rate_upper_95"] == clopper_pearson_upper(cell["failures"], 2)
        assert cell["worst_separation"]["value"] == min(r["min_separation_m"] for r in mine)
    assert json.loads((tmp_path / "sweep.json").read_text()) == json.loads(json.dumps(result))
    assert "95 % bound" in (tmp_path / "sweep.md").read_text()


def test_failures_split_into_safety_and_liveness(tmp_path: Path) -> None:
    from tests.report.conftest import write_synthetic_run

    sc = load_scenario(CASE_A)
    ok = RunSummary.read(write_synthetic_run(tmp_path / "run") / "summary.json").model_copy(
        update={"complete": True, "min_separation_m": 100.0, "min_obstacle_clearance_m": None,
                "ticks_without_single_tracker": 0})
    f = failures_of(ok, sc)
    assert (f.safety, f.liveness, f.problems) == (False, False, ())
    close = failures_of(ok.model_copy(update={"min_separation_m": 40.0}), sc)
    assert (close.safety, close.liveness, close.separation_breach) == (True, False, True)
    inside = failures_of(ok.model_copy(update={"min_obstacle_clearance_m": -0.5}), sc)
    assert (inside.safety, inside.incursion) == (True, True)
    gap = failures_of(ok.model_copy(update={"ticks_without_single_tracker": 3}), sc)
    assert (gap.safety, gap.liveness, gap.tracker_gap_ticks) == (False, True, 3)
    unsettled = ok.model_copy(update={
        "formation": ok.formation.model_copy(update={"settle_time_s": None})})
    assert (failures_of(unsettled, sc).safety, failures_of(unsettled, sc).liveness) == (False, True)


def _row(seed: int, **kw: object) -> dict[str, object]:
    row: dict[str, object] = {
        "run": f"loss0-delay0-seed{seed}", "run_index": seed - 1, "loss": 0.0,
        "delay_ticks": 0, "seed": seed, "settle_time_s": 10.0 + seed,
        "steady_max_distance_error_m": 5.0, "steady_max_shape_error_m": 4.0,
        "final_max_shape_error_m": 3.0, "min_separation_m": 200.0 - seed,
        "min_obstacle_clearance_m": 20.0, "ticks_without_single_tracker": 0, "fallback_ticks": 0,
        "solves_per_uav": 80.0, "messages_dropped": 1, "messages_received": 9,
        "messages_per_uav_per_s": 2.0, "bytes_per_uav_per_s": 100.0, "survived": True,
        "safety_failure": False, "liveness_failure": False, "separation_breach": False,
        "incursion": False, "problems": [], "missed_ticks": 0}
    row.update(kw)
    return row


def test_cell_counts_safety_and_liveness_apart_with_bounds_worst_case_and_seeds() -> None:
    rows = [_row(s) for s in range(1, 101)]
    rows[16] = _row(17, min_separation_m=41.0, survived=False, safety_failure=True,
                    separation_breach=True, problems=["separation 41.0 m"])
    rows[41] = _row(42, settle_time_s=None, survived=False, liveness_failure=True,
                    problems=["never settled"])
    rows[50] = _row(51, missed_ticks=3)  # an overloaded machine: not the reproducible run
    cell = cell_statistics(rows)
    assert (cell["runs"], cell["survived"], cell["failures"]) == (100, 98, 2)
    assert (cell["safety_failures"], cell["liveness_failures"]) == (1, 1)
    assert cell["separation_breaches"] == 1 and cell["incursions"] == 0
    assert cell["safety_failure_rate_upper_95"] == clopper_pearson_upper(1, 100)
    assert cell["failure_rate_upper_95"] == clopper_pearson_upper(2, 100)
    assert cell["worst_separation"] == {"value": 41.0, "seed": 17}
    assert [(f["seed"], f["kind"]) for f in cell["failing_runs"]] == [(17, "safety"),
                                                                     (42, "liveness")]
    assert cell["settled"] == 99
    assert cell["runs_with_missed_ticks"] == 1
    assert cell["dropped_share"] == pytest.approx(0.1)


def test_a_row_says_whether_the_run_ended_in_formation_beside_its_verdict(tmp_path: Path) -> None:
    from tests.report.conftest import write_synthetic_run

    sc = load_scenario(CASE_A)
    ok = RunSummary.read(write_synthetic_run(tmp_path / "run") / "summary.json").model_copy(
        update={"complete": True, "min_separation_m": 100.0, "min_obstacle_clearance_m": None,
                "ticks_without_single_tracker": 0})

    def ending(final_m: float | None) -> RunSummary:
        return ok.model_copy(update={"formation": ok.formation.model_copy(
            update={"settle_time_s": 0.0, "max_distance_error_final_m": final_m})})

    limit = sc.formation.settle_threshold_m
    rows = [row_of(ending(final), sc, run=f"r{n}", run_index=n, cell={}, seed=n + 1)
            for n, final in enumerate((limit / 2, limit, 3 * limit, None))]
    assert [r["formation_held_at_end"] for r in rows] == [True, True, False, False]
    assert [r["survived"] for r in rows] == [True] * 4  # settled once: not a failure
    cell = cell_statistics(rows)
    assert cell["ended_in_formation"] == 2
    assert cell["final_max_distance_error_m"]["worst"] == 3 * limit
    # rows of a sweep recorded before the column: counted as not held, no error
    assert cell_statistics([{k: v for k, v in rows[0].items()
                             if "final_max_distance" not in k and "held" not in k}]
                           )["ended_in_formation"] == 0


def test_json_lines_rows_without_pyarrow_give_the_same_table_and_survive_a_torn_line(
        tmp_path: Path) -> None:
    sc = short_case_a(10.0)
    parquet = sweep(sc, [0.0], [1], [1, 2], tmp_path / "pq", CASE_A)
    jsonl = sweep(sc, [0.0], [1], [1, 2], tmp_path / "jl", CASE_A, rows_format="jsonl")
    assert jsonl == parquet
    rows_file = tmp_path / "jl" / "rows.jsonl"
    assert len(rows_file.read_text().splitlines()) == 2
    with rows_file.open("a") as f:
        f.write('{"run": "loss0-delay1-seed3", "run_ind')  # a crash mid-write
    assert [r["run"] for r in RowStore.read_folder(tmp_path / "jl")] == [
        "loss0-delay1-seed1", "loss0-delay1-seed2"]
    # the next run is appended after the torn line is cut
    store = RowStore(tmp_path / "jl", [], "jsonl")
    third = {**RowStore.read_folder(tmp_path / "jl")[1], "run": "loss0-delay1-seed3",
             "run_index": 2, "seed": 3}
    assert store.append(third) and not store.append(third)
    assert [json.loads(line)["seed"] for line in rows_file.read_text().splitlines()] == [1, 2, 3]


def test_a_folder_with_rows_is_not_overwritten_or_resumed_with_another_grid(
        tmp_path: Path) -> None:
    sc = short_case_a(10.0)
    sweep(sc, [0.0], [1], [1], tmp_path, CASE_A)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    with pytest.raises(SweepError, match="already holds a sweep's rows: add --resume"):
        sweep(sc, [0.0], [1], [1], tmp_path, CASE_A)
    with pytest.raises(SweepError, match="holds another sweep"):
        sweep(sc, [0.0], [2], [1], tmp_path, CASE_A, resume=True)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_every_row_column_is_documented_in_docs_sweeps() -> None:
    from swarm_async.sweep_grid import DIMENSIONS
    from swarm_async.sweep_rows import row_columns

    doc = (ROOT / "docs" / "sweeps.md").read_text(encoding="utf-8")
    table = "\n".join(line.split("|")[1] for line in doc.splitlines()
                      if line.startswith("| `"))
    columns = [name for name, _ in row_columns([(d.key, d.column_type) for d in DIMENSIONS])]
    missing = [c for c in columns if f"`{c}`" not in table]
    assert not missing, f"row columns not in docs/sweeps.md's table: {missing}"
