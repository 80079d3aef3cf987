"""``sweep --backend ray`` on a real local Ray cluster of 2 CPUs (one for the module): the
same rows and sweep.json as the process backend, also when a worker is killed mid-sweep
(the task is retried and counted once), and a run over real Zenoh sessions inside a task."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from agents.sweep import sweep
from agents.sweep_store import RowStore
from swarm_async.scenario import load_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"
LOSSES, DELAYS, SEEDS = [0.0, 0.4], [1], [1, 2]
TASK_TITLE = b"ray::swarm-sweep-run"
#: lockstep waits this long for an answer: a first solve in a fresh worker of a loaded
#: machine must not miss its tick (a missed tick is not the reproducible run)
PATIENT = {"clock": {"deadline_s": 120.0}}

pytestmark = pytest.mark.multiprocess


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[None]:
    """A local Ray cluster of 2 CPUs shared by the module's tests."""
    try:
        import ray
    except ImportError:
        pytest.skip("Ray is not installed (pip install '.[ray]')")
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    except Exception as exc:  # no shared memory, no ports: Ray cannot start here
        pytest.skip(f"Ray cannot start here: {exc}")
    yield
    ray.shutdown()


def grid_sweep(out: Path, duration_s: float = 10.0, **kw: Any) -> dict[str, Any]:
    sc = with_overrides(load_scenario(CASE_A).with_patch(PATIENT), duration_s=duration_s)
    return sweep(sc, LOSSES, DELAYS, SEEDS, out, CASE_A, **kw)


def machine_free(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The grid on the process backend (inline: one job)."""
    out = tmp_path_factory.mktemp("processes")
    grid_sweep(out, jobs=1)
    return out


def _task_pids() -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    if f.read().startswith(TASK_TITLE):
                        pids.append(int(entry))
            except OSError:
                continue
    return pids


def test_ray_tasks_give_the_process_backends_rows_and_table(
        ray_cluster: None, reference: Path, tmp_path: Path) -> None:
    grid_sweep(tmp_path, backend="ray", jobs=2)
    assert (tmp_path / "sweep.json").read_text() == (reference / "sweep.json").read_text()
    assert machine_free(RowStore.read_folder(tmp_path)) == machine_free(
        RowStore.read_folder(reference))


def test_a_worker_killed_mid_sweep_is_retried_and_its_run_counted_once(
        ray_cluster: None, reference: Path, tmp_path: Path) -> None:
    killed: list[int] = []
    stop = threading.Event()

    def kill_first_task() -> None:
        while not stop.is_set() and not killed:
            for pid in _task_pids():
                os.kill(pid, signal.SIGKILL)  # the worker dies in the middle of a run
                killed.append(pid)
                break
            time.sleep(0.01)

    watcher = threading.Thread(target=kill_first_task, daemon=True)
    watcher.start()
    try:
        grid_sweep(tmp_path, backend="ray", jobs=2)
    finally:
        stop.set()
        watcher.join(timeout=5)
    assert len(killed) == 1
    rows = RowStore.read_folder(tmp_path)
    assert [r["run_index"] for r in rows] == list(range(len(LOSSES) * len(SEEDS)))
    assert machine_free(rows) == machine_free(RowStore.read_folder(reference))
    assert (tmp_path / "sweep.json").read_text() == (reference / "sweep.json").read_text()


def test_a_run_over_zenoh_inside_a_ray_task_logs_what_memory_does(
        ray_cluster: None, tmp_path: Path) -> None:
    sc = with_overrides(load_scenario(CASE_A).with_patch(PATIENT), duration_s=5.0)
    zenoh = sweep(sc, [0.2], [1], [1], tmp_path / "zenoh", CASE_A, backend="ray",
                  transport="zenoh")
    memory = sweep(sc, [0.2], [1], [1], tmp_path / "memory", CASE_A)
    assert zenoh["cells"] == memory["cells"]
    run = "loss0.2-delay1-seed1"
    assert '"transport": "zenoh"' in (tmp_path / "zenoh" / run / "summary.json").read_text()
    assert ((tmp_path / "zenoh" / run / "trajectory.csv").read_bytes()
            == (tmp_path / "memory" / run / "trajectory.csv").read_bytes())
