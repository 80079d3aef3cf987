"""``sweep --backend ray`` on a real Ray cluster of 2 CPUs, started for the module with ``ray
start --head`` on free ports and a temp dir of its own (tests/compare/ray_cluster.py: only its
own processes are stopped at the end, pass or fail). A sweep told the cluster's address in
``RAY_ADDRESS`` joins it (and leaves it) and writes the process backend's rows and
sweep.json; on a driver already connected to it (what a sweep finds with Ray initialized),
a worker killed mid-sweep is retried and its run counted once, and a run over real Zenoh
sessions inside a task logs what memory does. Skipped, with the reason, only where Ray is
not installed or cannot start. One xdist group: the module's tests share its cluster."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from agents.sweep import sweep
from agents.sweep_store import RowStore
from swarm_async.scenario import load_scenario, with_overrides
from tests.compare.ray_cluster import LocalRayCluster, RayCannotStart

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"
LOSSES, DELAYS, SEEDS = [0.0, 0.4], [1], [1, 2]
TASK_TITLE = b"ray::swarm-sweep-run"
#: lockstep waits this long for an answer: a first solve in a fresh worker of a loaded
#: machine must not miss its tick (a missed tick is not the reproducible run)
PATIENT = {"clock": {"deadline_s": 120.0}}

pytestmark = [pytest.mark.multiprocess, pytest.mark.xdist_group("ray")]


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[LocalRayCluster]:
    """A real Ray cluster of 2 CPUs on this machine (``ray start --head``), shared by the
    module's tests that join one; stopped (its own processes only) at the end."""
    try:
        import ray  # noqa: F401
    except ImportError:
        pytest.skip("Ray is not installed (pip install '.[ray]')")
    import ray

    try:
        with LocalRayCluster(num_cpus=2) as cluster, pytest.MonkeyPatch.context() as mp:
            for name, value in cluster.env.items():  # its token, for this process's drivers
                mp.setenv(name, value)
            try:
                yield cluster
            finally:
                ray.shutdown()  # this process's driver (ray_driver), before the cluster goes
    except RayCannotStart as exc:  # no shared memory, no ports: Ray cannot start here
        pytest.skip(f"Ray cannot start here: {exc}")


@pytest.fixture
def ray_driver(ray_cluster: LocalRayCluster) -> LocalRayCluster:
    """This process connected to the cluster as a sweep's driver would be (kept between
    tests, so their tasks reuse the workers): a sweep finds Ray initialized and uses it."""
    import ray

    if not ray.is_initialized():
        env = {k: os.environ[k] for k in ("PYTHONPATH",) if k in os.environ}
        ray.init(address=ray_cluster.address, log_to_driver=False,
                 runtime_env={"env_vars": env} if env else None)
    return ray_cluster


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


def _task_pids(cluster: LocalRayCluster) -> list[int]:
    """The cluster's workers running a sweep run (no other Ray's on the machine)."""
    pids = []
    for pid in cluster.pids():
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                if f.read().startswith(TASK_TITLE):
                    pids.append(pid)
        except OSError:
            continue
    return pids


def _ray_sweep_watched(out: Path, poll: Callable[[], bool]) -> None:
    """The grid's sweep on the Ray backend (2 jobs) while a thread calls ``poll`` every
    10 ms until it returns True or the sweep ends."""
    stop = threading.Event()

    def watch() -> None:
        while not stop.is_set() and not poll():
            time.sleep(0.01)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        grid_sweep(out, backend="ray", jobs=2)
    finally:
        stop.set()
        watcher.join(timeout=5)


def test_a_sweep_on_a_ray_cluster_at_ray_address_gives_the_process_backends_rows_and_table(
        ray_cluster: LocalRayCluster, reference: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    import ray

    ray.shutdown()  # not connected: the sweep joins the cluster itself
    monkeypatch.setenv("RAY_ADDRESS", ray_cluster.address)  # how a cluster's driver is told
    seen: set[int] = set()

    def watch_tasks() -> bool:
        seen.update(_task_pids(ray_cluster))
        return False

    _ray_sweep_watched(tmp_path, watch_tasks)
    assert seen  # the runs were tasks on this cluster's workers (not a Ray of its own)
    assert not ray.is_initialized()  # the sweep left the cluster at the end ...
    assert ray_cluster.proc is not None and ray_cluster.proc.poll() is None  # ... still up
    assert (tmp_path / "sweep.json").read_text() == (reference / "sweep.json").read_text()
    assert machine_free(RowStore.read_folder(tmp_path)) == machine_free(
        RowStore.read_folder(reference))


def test_a_worker_killed_mid_sweep_is_retried_and_its_run_counted_once(
        ray_driver: LocalRayCluster, reference: Path, tmp_path: Path) -> None:
    killed: list[int] = []

    def kill_first_task() -> bool:
        for pid in _task_pids(ray_driver):
            os.kill(pid, signal.SIGKILL)  # the worker dies in the middle of a run
            killed.append(pid)
            return True
        return False

    _ray_sweep_watched(tmp_path, kill_first_task)
    assert len(killed) == 1
    rows = RowStore.read_folder(tmp_path)
    assert [r["run_index"] for r in rows] == list(range(len(LOSSES) * len(SEEDS)))
    assert machine_free(rows) == machine_free(RowStore.read_folder(reference))
    assert (tmp_path / "sweep.json").read_text() == (reference / "sweep.json").read_text()


def test_a_run_over_zenoh_inside_a_ray_task_logs_what_memory_does(
        ray_driver: LocalRayCluster, tmp_path: Path) -> None:
    sc = with_overrides(load_scenario(CASE_A).with_patch(PATIENT), duration_s=5.0)
    zenoh = sweep(sc, [0.2], [1], [1], tmp_path / "zenoh", CASE_A, backend="ray",
                  transport="zenoh")
    memory = sweep(sc, [0.2], [1], [1], tmp_path / "memory", CASE_A)
    assert zenoh["cells"] == memory["cells"]
    run = "loss0.2-delay1-seed1"
    assert '"transport": "zenoh"' in (tmp_path / "zenoh" / run / "summary.json").read_text()
    assert ((tmp_path / "zenoh" / run / "trajectory.csv").read_bytes()
            == (tmp_path / "memory" / run / "trajectory.csv").read_bytes())
