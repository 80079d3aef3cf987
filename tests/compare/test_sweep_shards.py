"""Sweeps in pieces: ``--shard I/N`` slices merged back equal the whole sweep, and
``--resume`` after a real Ctrl-C (SIGINT to a real sweep process) finishes it with no run
lost or flown twice."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from agents.sweep import SweepError, merge, sweep
from agents.sweep_store import RowStore
from swarm_async.scenario import load_scenario, with_overrides
from swarm_async.sweep_grid import Shard

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"
CLI = Path(sys.executable).with_name("swarm-async")
DURATION_S = 10.0
LOSSES, DELAYS, SEEDS = [0.0, 0.4], [1], [1, 2, 3, 4]


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Case A with a lockstep deadline no loaded machine misses (a missed tick is not the
    reproducible run)."""
    path = tmp_path_factory.mktemp("scenario") / "case_a.toml"
    path.write_text(CASE_A.read_text() + "\n[clock]\ndeadline_s = 120.0\n", encoding="utf-8")
    return path


def grid_sweep(scenario_file: Path, out: Path, **kw: Any) -> dict[str, Any]:
    sc = with_overrides(load_scenario(scenario_file), duration_s=DURATION_S)
    return sweep(sc, LOSSES, DELAYS, SEEDS, out, scenario_file, **kw)


def machine_free(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the one column that depends on the machine (the run's wall time)."""
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory, scenario_file: Path) -> Path:
    """The unsharded sweep of the grid, flown once for the module's tests."""
    out = tmp_path_factory.mktemp("whole")
    grid_sweep(scenario_file, out)
    return out


def test_three_shards_merged_equal_the_unsharded_sweep(whole: Path, scenario_file: Path,
                                                       tmp_path: Path) -> None:
    parts = []
    for i in (1, 2, 3):
        part = grid_sweep(scenario_file, tmp_path / f"shard{i}", shard=Shard(i, 3))
        assert part["shard"] == f"{i}/3"
        assert sum(c["runs"] for c in part["cells"]) in (2, 3)  # a third of the 8 runs
        parts.append(tmp_path / f"shard{i}")
    names = [{r["run"] for r in RowStore.read_folder(p)} for p in parts]
    assert not (names[0] & names[1]) and not (names[1] & names[2]) and not (names[0] & names[2])
    r = subprocess.run([str(CLI), "sweep-merge", *map(str, parts), "--out",
                        str(tmp_path / "merged")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "merged" / "sweep.json").read_text() == (whole / "sweep.json").read_text()
    assert (tmp_path / "merged" / "sweep.md").read_text() == (whole / "sweep.md").read_text()
    assert machine_free(RowStore.read_folder(tmp_path / "merged")) == machine_free(
        RowStore.read_folder(whole))
    r = subprocess.run([str(CLI), "sweep-merge", *map(str, parts[:2]), "--out",
                        str(tmp_path / "partial")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "shard(s) 3/3 missing" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    with pytest.raises(SweepError, match="different shard counts: 1/3, 1/1"):
        merge([parts[0], whole], tmp_path / "mixed")
    other = tmp_path / "other"
    sweep(with_overrides(load_scenario(CASE_A), duration_s=5.0), [0.0], [0], [1], other, CASE_A,
          shard=Shard(3, 3))
    with pytest.raises(SweepError, match="different sweeps"):
        merge([*parts[:2], other], tmp_path / "mixed")
    assert not (tmp_path / "partial").exists() and not (tmp_path / "mixed").exists()


def test_partial_join_is_marked_incomplete_and_resume_finishes_it(
        whole: Path, scenario_file: Path, tmp_path: Path) -> None:
    parts = []
    for i in (1, 3):  # shard 2/3 never flown
        grid_sweep(scenario_file, tmp_path / f"shard{i}", shard=Shard(i, 3))
        parts.append(tmp_path / f"shard{i}")
    held = {r["run"] for p in parts for r in RowStore.read_folder(p)}
    packed = tmp_path / "packed"
    r = subprocess.run([str(CLI), "sweep-merge", *map(str, parts), "--partial", "--out",
                        str(packed)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    result = json.loads((packed / "sweep.json").read_text())
    planned = len(LOSSES) * len(DELAYS) * len(SEEDS)
    assert result["incomplete"] == {"runs_recorded": len(held), "runs_planned": planned}
    assert len(held) < planned
    assert f"**Incomplete:** {len(held)} of {planned}" in (packed / "sweep.md").read_text()
    assert [f.name for f in (packed / "rows").iterdir()] == ["part-0.parquet"]  # one file
    assert {r["run"] for r in RowStore.read_folder(packed)} == held
    # the packed folder is the whole sweep's, so --resume flies only the runs it lacks
    finished = grid_sweep(scenario_file, packed, resume=True)
    flown = {d.name for d in packed.iterdir() if d.is_dir() and d.name != "rows"}
    assert flown == {r["run"] for r in RowStore.read_folder(whole)} - held
    assert "incomplete" not in finished
    assert (packed / "sweep.json").read_text() == (whole / "sweep.json").read_text()
    assert machine_free(RowStore.read_folder(packed)) == machine_free(RowStore.read_folder(whole))
    with pytest.raises(SweepError, match="given twice"):
        merge([parts[0], parts[0]], tmp_path / "twice", partial=True)


def test_resume_after_sigint_loses_and_repeats_no_run(whole: Path, scenario_file: Path,
                                                      tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    command = [str(CLI), "sweep", str(scenario_file), "--duration", f"{DURATION_S:g}",
               "--loss", ",".join(f"{x:g}" for x in LOSSES),
               "--delay-ticks", ",".join(map(str, DELAYS)), "--seeds", str(len(SEEDS)),
               "--jobs", "2", "--out", str(out)]
    # Ctrl-C's default handling in the sweep even where this test runs in the background
    # (a shell's background job inherits an ignored SIGINT)
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while len(list((out / "rows").glob("run-*.parquet"))) < 2:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no rows in time"
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted:" in err and "--resume" in err and "Traceback" not in err
    kept = {r["run"]: (out / r["run"] / "summary.json").stat().st_mtime_ns
            for r in RowStore.read_folder(out)}
    assert 2 <= len(kept) < len(LOSSES) * len(SEEDS)
    partial = json.loads((out / "sweep.json").read_text())  # the table so far, marked
    assert partial["incomplete"] == {"runs_recorded": len(kept),
                                     "runs_planned": len(LOSSES) * len(SEEDS)}
    assert sum(c["runs"] for c in partial["cells"]) == len(kept)
    assert "**Incomplete:**" in (out / "sweep.md").read_text()
    time.sleep(0.05)
    r = subprocess.run([*command, "--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = RowStore.read_folder(out)
    assert [x["run_index"] for x in rows] == list(range(len(LOSSES) * len(SEEDS)))
    # the runs recorded before the interrupt were not flown again
    assert {k: (out / k / "summary.json").stat().st_mtime_ns for k in kept} == kept
    assert json.loads((out / "sweep.json").read_text()) == json.loads(
        (whole / "sweep.json").read_text())
    assert machine_free(rows) == machine_free(RowStore.read_folder(whole))
