"""The report package on synthetic results folders (see conftest.write_synthetic_run)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from matplotlib.image import imread

from swarm_async.report import FIGURES, ReportError, load_run, write_report
from swarm_async.report.figures import (
    fig_distances,
    fig_states_controls,
    fig_triggers,
    fig_vtg,
    rolling_increments,
)
from swarm_async.formatting import report_value as fmt
from swarm_async.summary import RunSummary

ALL = [spec.name for spec in FIGURES]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _snapshot(run_dir: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}


def test_every_figure_is_a_valid_png(synthetic_run: Path) -> None:
    result = write_report(synthetic_run)
    assert sorted(result.figures) == sorted(ALL)
    assert result.report_dir == synthetic_run / "report"
    for name, path in result.figures.items():
        assert path == result.report_dir / f"{name}.png"
        data = path.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000, name
        image = imread(path)
        assert image.shape[0] > 200 and image.shape[1] > 200
        assert float(np.std(image)) > 0.01, f"{name} looks blank"
    assert result.warnings == []
    assert result.skipped == {}


def test_figure_titles_name_the_paper_figures(synthetic_run: Path) -> None:
    data = load_run(synthetic_run)
    for spec in FIGURES:
        fig = spec.build(data)
        titles = [ax.get_title() for ax in fig.axes]
        titles.append(fig._suptitle.get_text() if fig._suptitle else "")
        text = " ".join(titles)
        assert "synthetic_v" in text, spec.name
        if spec.name not in ("messages", "safety"):  # beyond the paper
            assert "cf. paper Fig" in text, spec.name
        for ax in fig.axes:
            if ax.get_xlabel():
                assert "[" in ax.get_xlabel(), (spec.name, ax.get_xlabel())  # units


def test_report_only_writes_its_own_folder(synthetic_run: Path) -> None:
    before = _snapshot(synthetic_run)
    write_report(synthetic_run)
    after = _snapshot(synthetic_run)
    assert {k: v for k, v in after.items() if not k.startswith("report")} == before


def test_markdown_links_figures_and_lists_summary_numbers(synthetic_run: Path) -> None:
    result = write_report(synthetic_run)
    md = result.markdown.read_text(encoding="utf-8")
    assert result.markdown == synthetic_run / "report" / "report.md"
    assert md.startswith("# synthetic_v\n")
    for name, path in result.figures.items():
        assert f"]({path.name})" in md
        assert path.exists()
    summary = RunSummary.read(synthetic_run / "summary.json")
    form = summary.formation
    expected = [
        "complete", f"| Ticks | {summary.ticks} |", f"{fmt(summary.sim_time_s)} s",
        "memory", "lockstep", "single-process", "E2 + E4 + E5",
        f"| FHOCP solves (total) | {summary.solves_total} |",
        f"{fmt(form.settle_time_s)} s", f"{fmt(form.max_distance_error_after_settle_m)} m",
        f"{fmt(form.max_shape_error_after_settle_m)} m", f"{fmt(form.rms_distance_error_m)} m",
        f"{fmt(summary.min_separation_m)} m", f"{fmt(summary.min_obstacle_clearance_m)} m",
        "15 s: 2 → 1", "21 s: 1 → 2",
        f"{fmt(summary.solve_time_ms.median)} ms / {fmt(summary.solve_time_ms.p95)} ms",
    ]
    for text in expected:
        assert text in md, text
    for uid, per in summary.uavs.items():
        m = per.messages
        fired = ", ".join(f"{k} {v}" for k, v in sorted(per.fired.items()))
        row = (f"| {uid} | {per.solves} | {fired} | {m.sent} | {m.received} | "
               f"{m.dropped} | {m.late} | {m.rejected} |")
        assert row in md
    assert "interrupted" not in md
    assert "†" not in md  # nothing had to be derived


def test_distances_figure_has_one_line_per_edge_plus_desired(synthetic_run: Path) -> None:
    data = load_run(synthetic_run)
    assert [(e.a, e.b, e.distance_m) for e in data.edges] == [(1, 2, 150.0), (2, 3, 150.0)]
    fig = fig_distances(data)
    top = fig.axes[0]
    solid = [ln for ln in top.lines if ln.get_linestyle() == "-"]
    dashed = [ln for ln in top.lines if ln.get_linestyle() == "--"]
    assert len(top.lines) == 2 * len(data.edges)
    assert len(solid) == len(data.edges) and len(dashed) == len(data.edges)
    assert sorted(float(ln.get_ydata()[0]) for ln in dashed) == [150.0, 150.0]
    assert len(fig.axes) == 2  # the error panel
    assert top.get_legend() is not None and fig.axes[1].get_legend() is not None


def test_triggers_figure_has_one_row_per_uav(synthetic_run: Path) -> None:
    data = load_run(synthetic_run)
    fig = fig_triggers(data)
    assert len(fig.axes) == len(data.uav_ids) == 3
    for ax, uid in zip(fig.axes, data.uav_ids):
        solves = int(np.nansum(data.uavs[uid].solved))
        assert ax.get_ylabel() == f"UAV {uid}\n{solves} solves"
    legend_texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend_texts == ["E2", "E4", "E5"]
    assert "UAV 1: 18" in fig._suptitle.get_text()


def test_vtg_colours_by_tracker_when_it_changes(make_run: Callable[..., Path]) -> None:
    data = load_run(make_run("switch"))
    labels = [ln.get_label() for ln in fig_vtg(data).axes[0].lines]
    assert any("tracker UAV 1" in lb for lb in labels) and any("tracker UAV 2" in lb for lb in labels)
    steady = load_run(make_run("steady", tracker_switch=False))
    labels = [ln.get_label() for ln in fig_vtg(steady).axes[0].lines]
    assert labels == ["V_T (virtual target)", "Va (tracker UAV)"]


def test_states_figure_draws_limits(synthetic_run: Path) -> None:
    fig = fig_states_controls(load_run(synthetic_run))
    v, theta, a, omega = fig.axes
    dashed = lambda ax: sorted(  # noqa: E731
        round(float(ln.get_ydata()[0]), 3) for ln in ax.lines if ln.get_color() == "black")
    assert dashed(v) == [15.0, 35.0]
    assert dashed(a) == [-2.0, 2.0]
    assert dashed(omega) == [round(-np.degrees(0.25), 3), round(np.degrees(0.25), 3)]
    assert dashed(theta) == []
    assert "[deg/s]" in omega.get_ylabel() and "[deg]" in theta.get_ylabel()


def test_interrupted_run_still_reports(make_run: Callable[..., Path]) -> None:
    run = make_run(interrupted=True)
    data = load_run(run)
    assert len(data.ticks) == 59 and data.ticks[-1] == 58
    assert data.dropped_partial_tick and not data.complete
    result = write_report(run)
    md = result.markdown.read_text(encoding="utf-8")
    assert "interrupted" in md.lower()
    assert "| Status | interrupted |" in md
    assert any("incomplete final tick" in w for w in result.warnings)
    assert set(result.figures) >= {"trajectories", "distances", "triggers"}


def test_killed_run_without_summary_uses_trajectory(make_run: Callable[..., Path]) -> None:
    run = make_run(interrupted=True)
    (run / "summary.json").unlink()
    lines = (run / "events.jsonl").read_text().splitlines()
    (run / "events.jsonl").write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:10])  # cut run_end
    result = write_report(run)
    md = result.markdown.read_text(encoding="utf-8")
    assert "| Status | interrupted |" in md
    assert "| Ticks | 59† |" in md
    assert "computed from trajectory.csv" in md
    assert any("summary.json is missing" in w for w in result.warnings)
    assert any("events.jsonl" in w for w in result.warnings)


def test_missing_trajectory_raises_naming_it(synthetic_run: Path) -> None:
    (synthetic_run / "trajectory.csv").unlink()
    with pytest.raises(ReportError, match="trajectory.csv"):
        write_report(synthetic_run)
    assert not (synthetic_run / "report").exists()


def test_not_a_results_folder(tmp_path: Path) -> None:
    with pytest.raises(ReportError, match="trajectory.csv"):
        write_report(tmp_path)
    with pytest.raises(ReportError, match="not a directory"):
        write_report(tmp_path / "nowhere")


def test_unknown_schema_raises_naming_summary(synthetic_run: Path) -> None:
    path = synthetic_run / "summary.json"
    summary = json.loads(path.read_text())
    summary["schema"] = 99
    path.write_text(json.dumps(summary))
    with pytest.raises(ReportError, match=r"summary\.json.*schema 99"):
        write_report(synthetic_run)


def test_trajectory_without_key_columns_raises(synthetic_run: Path) -> None:
    path = synthetic_run / "trajectory.csv"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0].replace("px", "qx", 1) + "".join(lines[1:]))
    with pytest.raises(ReportError, match=r"trajectory\.csv.*px"):
        load_run(synthetic_run)


def test_messages_figure_skipped_without_drops(make_run: Callable[..., Path]) -> None:
    run = make_run(drops=False)
    result = write_report(run)
    assert "messages" not in result.figures
    assert not (result.report_dir / "messages.png").exists()
    assert "no message was dropped or late" in result.skipped["messages"]
    md = result.markdown.read_text(encoding="utf-8")
    assert "messages.png" in md and "](messages.png)" not in md
    assert "no message was dropped or late" in md


def test_messages_figure_drawn_when_network_impaired(make_run: Callable[..., Path]) -> None:
    run = make_run(drops=False)
    path = run / "scenario.json"
    scenario = json.loads(path.read_text())
    scenario["network"]["default"]["delay_ticks"] = 1
    path.write_text(json.dumps(scenario))
    assert "messages" in write_report(run).figures


def test_rolling_increments() -> None:
    cumulative = np.array([1, 1, 3, 3, 3, 6, 6], dtype=float)
    np.testing.assert_array_equal(rolling_increments(cumulative, 2), [1, 1, 2, 2, 0, 3, 3])
    with_gap = np.array([1, np.nan, 2], dtype=float)
    np.testing.assert_array_equal(rolling_increments(with_gap, 1), [1, 0, 1])


def test_missing_scenario_and_path_are_warnings(synthetic_run: Path) -> None:
    (synthetic_run / "scenario.json").unlink()
    (synthetic_run / "virtual_path.csv").unlink()
    result = write_report(synthetic_run)
    assert any("scenario.json is missing" in w for w in result.warnings)
    assert any("virtual_path.csv is missing" in w for w in result.warnings)
    assert set(ALL) - set(result.figures) <= {"messages"}
    data = load_run(synthetic_run)
    assert data.scenario is None and data.edges == () and len(data.pairs) == 3  # all pairs
    top = fig_distances(data).axes[0]
    assert len(top.lines) == 3 and len(fig_distances(data).axes) == 1


def test_a_scenario_json_off_the_schema_is_a_warning_naming_the_fields(synthetic_run: Path) -> None:
    path = synthetic_run / "scenario.json"
    scenario = json.loads(path.read_text())
    del scenario["obstacles"]["items"][0]["safe_distance_m"]
    scenario["formation"]["edges"][0]["distance_m"] = -1.0
    path.write_text(json.dumps(scenario))
    result = write_report(synthetic_run)
    assert sorted(result.figures) == sorted(ALL)  # drawn, without the scenario's overlays
    joined = "\n".join(result.warnings)
    assert "does not match the scenario schema" in joined
    assert "obstacles.items.0.safe_distance_m" in joined and "formation.edges.0.distance_m" in joined
    data = load_run(synthetic_run)
    assert data.scenario is None and data.obstacles == ()
    top = fig_distances(data).axes[0]
    assert len(top.lines) == 3  # every pair, no desired line
    assert all(ln.get_color() != "black" for ax in fig_states_controls(data).axes for ln in ax.lines)


def test_the_loader_reads_what_the_scenario_schema_reads(synthetic_run: Path) -> None:
    from swarm_async.scenario import parse_scenario

    data = load_run(synthetic_run)
    expected = parse_scenario(json.loads((synthetic_run / "scenario.json").read_text()))
    assert data.scenario == expected
    assert data.obstacles == tuple(expected.obstacles.items)
    assert data.edges == tuple(expected.formation.edges)


def test_malformed_row_in_the_middle_is_skipped(synthetic_run: Path) -> None:
    path = synthetic_run / "trajectory.csv"
    lines = path.read_text().splitlines(keepends=True)
    lines[10] = "garbage,row\n"
    path.write_text("".join(lines))
    result = write_report(synthetic_run)
    assert any("malformed" in w for w in result.warnings)
    assert any("lack rows" in w for w in result.warnings)
    assert "trajectories" in result.figures


def test_synthetic_scenario_matches_the_scenario_schema(synthetic_run: Path) -> None:
    from swarm_async.scenario import parse_scenario

    scenario = parse_scenario(json.loads((synthetic_run / "scenario.json").read_text()))
    assert scenario.uav_ids == [1, 2, 3]
