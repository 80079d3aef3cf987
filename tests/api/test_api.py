"""The Python API (swarm_async.api): load, typed overrides, simulate from plain Python,
inside asyncio.run and a running loop, from a thread, Ctrl-C keeping what was flown, and the
documented example script."""

from __future__ import annotations

import _thread
import asyncio
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import swarm_async as s
from swarm_async.scenario import Scenario, ScenarioError
from swarm_async.summary import RunSummary

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"


def _short(duration_s: float = 20.0) -> Scenario:
    return s.load(EXAMPLE1).with_duration(duration_s)


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def test_the_one_liner_runs_in_a_fresh_interpreter(tmp_path: Path) -> None:
    short = tmp_path / "example1.toml"
    short.write_text(EXAMPLE1.read_text().replace("duration_s = 205.0", "duration_s = 30.0"))
    code = ("import swarm_async as s; r = s.simulate(s.load(%r), transport='memory'); "
            "print(r.summary.settle_s)" % str(short))
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert 0.0 < float(done.stdout.strip()) < 30.0


def test_importing_the_package_and_the_scheme_imports_no_agents() -> None:
    code = ("import sys, swarm_async, swarm_async.scenario, swarm_async.controller; "
            "print([m for m in sys.modules if m.split('.')[0] in ('agents', 'transport')])")
    done = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_simulate_returns_the_typed_summary_and_the_flown_trajectory(tmp_path: Path) -> None:
    run = s.simulate(_short(), transport="memory", out=tmp_path / "run")
    assert isinstance(run.summary, RunSummary)
    assert run.summary == RunSummary.read(tmp_path / "run" / "summary.json")
    assert run.summary.complete and not run.interrupted
    traj = run.trajectory_array
    assert traj.shape[0] == run.summary.ticks * 3
    assert set(np.unique(traj["uav"])) == {1, 2, 3}
    t, closest = run.separation()
    assert closest.shape == t.shape == (run.summary.ticks,)
    assert np.nanmin(closest) == pytest.approx(run.summary.min_separation_m, abs=1e-3)
    events = run.events_array
    assert events["type"][0] == "run_start" and events["type"][-1] == "run_end"
    assert (events["type"] == "solve").sum() == run.summary.solves_total


def test_the_same_seed_flies_the_same_trajectory_and_another_seed_does_not() -> None:
    one, two = s.simulate(_short(10.0)), s.simulate(_short(10.0))
    other = s.simulate(_short(10.0).with_seed(7))
    csv = "trajectory.csv"
    assert (one.out_dir / csv).read_bytes() == (two.out_dir / csv).read_bytes()
    assert not np.array_equal(one.trajectory_array["px"], other.trajectory_array["px"])


def test_simulate_inside_asyncio_run_and_inside_a_running_loop() -> None:
    async def in_loop() -> s.Run:
        return s.simulate(_short(10.0))

    assert asyncio.run(in_loop()).summary.complete


async def test_simulate_async_flies_in_the_running_loop() -> None:
    async with asyncio.timeout(60):
        run = await s.simulate_async(_short(10.0))
        blocking = s.simulate(_short(10.0))  # also works here (a worker thread's own loop)
    assert run.summary.complete and blocking.summary.complete
    csv = "trajectory.csv"
    assert (run.out_dir / csv).read_bytes() == (blocking.out_dir / csv).read_bytes()


def test_simulate_from_a_thread() -> None:
    runs: list[s.Run] = []
    worker = threading.Thread(target=lambda: runs.append(s.simulate(_short(10.0))))
    worker.start()
    worker.join(60)
    assert runs and runs[0].summary.complete


def _interrupt_after_rows(trajectory: Path, rows: int) -> threading.Thread:
    """A watcher that sends this process's main thread a KeyboardInterrupt once
    ``trajectory`` holds ``rows`` lines (as Ctrl-C would, whatever the machine's speed)."""

    def watch() -> None:
        for _ in range(6000):
            if trajectory.exists() and trajectory.read_text().count("\n") > rows:
                _thread.interrupt_main()
                return
            threading.Event().wait(0.01)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    return watcher


@pytest.mark.xdist_group("serial")  # a realtime flight (tests/conftest.py)
def test_keyboard_interrupt_keeps_every_tick_flown(tmp_path: Path) -> None:
    scenario = s.load(EXAMPLE1).with_clock("realtime", speed=20.0)  # ~10 s of wall time
    # Python's own Ctrl-C handler, as in a terminal: a process started in the background
    # by a non-interactive shell (nohup'd CI, `cmd &`) inherits SIGINT ignored, where the
    # interrupt below would be a no-op
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupt_after_rows(tmp_path / "run" / "trajectory.csv", 30 * 3)
        run = s.simulate(scenario, out=tmp_path / "run")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert run.interrupted and not run.summary.complete
    assert 30 <= run.summary.ticks < scenario.run.ticks
    assert run.trajectory_array.shape[0] == run.summary.ticks * 3
    end = json.loads((tmp_path / "run" / "events.jsonl").read_text().splitlines()[-1])
    assert end["type"] == "run_end" and end["complete"] is False


def test_overrides_apply_to_every_link_and_name_a_bad_field() -> None:
    base = s.load(ROOT / "scenarios" / "paper_example2_case_a.toml")
    changed = base.with_network(loss=0.2, delay_ticks=3).with_safety("soft").with_seed(4)
    for link in [changed.network.default, *changed.network.links]:
        assert link.delay_ticks == 3 and link.loss is not None
        assert link.loss.model == "bernoulli" and link.loss.probability == 0.2
    assert changed.safety.mode == "soft" and changed.run.seed == 4
    bursty = base.with_network(loss=0.3, burst_length=4.0)
    assert bursty.network.default.loss is not None
    assert bursty.network.default.loss.model == "gilbert_elliott"
    assert base.network == s.load(ROOT / "scenarios" / "paper_example2_case_a.toml").network
    with pytest.raises(ScenarioError, match=r"network\.default\.loss.*probability"):
        base.with_network(loss=1.5)
    with pytest.raises(ScenarioError, match=r"run\.duration_s"):
        base.with_duration(-1.0)
    with pytest.raises(ScenarioError, match=r"safety\.mode"):
        base.with_safety("sometimes")


def test_run_report_and_mcap(tmp_path: Path) -> None:
    run = s.simulate(_short(5.0), out=tmp_path / "run")
    report = run.report()
    assert report.markdown.exists() and report.figures
    pytest.importorskip("foxglove")
    exported = run.to_mcap()
    assert exported.path.exists() and exported.ticks == run.summary.ticks


def test_sweep_judges_every_seed_of_every_cell(tmp_path: Path) -> None:
    result = s.sweep(_short(8.0), loss=[0.0, 0.5], delay_ticks=[0], seeds=2, out=tmp_path)
    assert [c["loss"] for c in result.cells] == [0.0, 0.5]
    assert all(c["runs"] == 2 for c in result.cells)
    assert result.cell(0.5, 0)["dropped_share"] > 0.3
    assert (tmp_path / "sweep.json").exists()


def test_the_documented_example_script_runs(tmp_path: Path) -> None:
    script = ROOT / "docs" / "examples" / "example3_loss.py"
    assert script.name in (ROOT / "docs" / "api.md").read_text()
    out = tmp_path / "separation.png"
    done = subprocess.run([sys.executable, str(script), "--out", str(out), "--duration", "10"],
                          cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert out.stat().st_size > 10_000
    assert done.stdout.count("min separation") == 2


def test_sweep_side_by_side_flies_each_variant_on_the_same_seeds(tmp_path: Path) -> None:
    results = s.sweep_side_by_side(_short(6.0), controllers=["vtg_dmpc", "consensus_pd"],
                                   loss=[0.2], delay_ticks=[1], seeds=[3], out=tmp_path)
    assert list(results) == ["vtg_dmpc", "consensus_pd"]
    for label, result in results.items():
        assert result.raw["seeds"] == [3] and result.out_dir == tmp_path / label
        flown = json.loads((tmp_path / label / "loss0.2-delay1-seed3" / "scenario.json").read_text())
        assert flown["controller"]["kind"] == label and flown["run"]["seed"] == 3
    table = (tmp_path / "side_by_side.md").read_text()
    assert "| 0.2 | 1 | vtg_dmpc |" in table and "| 0.2 | 1 | consensus_pd |" in table


def test_variants_are_labelled_by_what_they_replace() -> None:
    from agents.variants import variants

    labels = [label for label, _ in variants(_short(), ["pso", "sqp"], ["vtg_dmpc", "consensus_pd"])]
    assert labels == ["vtg_dmpc-pso", "vtg_dmpc-sqp", "consensus_pd-pso", "consensus_pd-sqp"]
    with pytest.raises(ValueError, match="given twice"):
        variants(_short(), ["pso", "pso"])


def test_events_of_any_shape_and_a_cut_last_line_are_read(tmp_path: Path) -> None:
    from swarm_async.api import _events_array

    path = tmp_path / "events.jsonl"
    path.write_text(
        '{"type":"run_start","tick":0,"t":0.0,"uavs":[1,2]}\n'
        '{"type":"a_rather_long_event_type_name","uav":true,"tick":null}\n'
        '[1, 2]\n'
        '{"type":"solve","tick":3,"t":1.5,"uav":2,"cost":4.0}\n'
        '{"type":"run_e')
    events = _events_array(path)
    assert list(events["type"]) == ["run_start", "a_rather_long_event_type_name", "solve"]
    assert list(events["tick"]) == [0, -1, 3] and list(events["uav"]) == [-1, -1, 2]
    assert json.loads(events["data"][2]) == {"cost": 4.0}
