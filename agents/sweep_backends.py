"""Where a sweep's runs fly: ``processes`` (this machine: inline for one job, else that many
spawned worker processes) or ``ray`` (tasks on a Ray cluster: an existing one at
``--ray-address``/``RAY_ADDRESS``, else a local one started for the sweep; the optional
extra ``ray``). Each backend yields ``(position, summary)`` as runs finish, in any order;
every run is seeded on its own and lockstep, so the summaries do not depend on the backend,
the number of workers or the order they finish in.

A Ray task whose worker dies is retried by Ray (``max_retries``) and returns once, so a run
is never counted twice; an exception raised by a run itself is not retried (it is a real
failure of the run and stops the sweep, as with processes). On Ctrl-C or any error the
pending runs are cancelled and the workers stopped; the runs already yielded are kept by
the caller.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
from collections.abc import Generator, Sequence

from agents.batch import BatchRun, fly
from swarm_async.summary import RunSummary
from swarm_async.sweep_grid import BACKENDS

__all__ = ["BACKENDS", "BackendUnavailable", "fly_each", "require_backend"]


#: how often Ray re-runs a task whose worker process died
RAY_TASK_RETRIES = 3


class BackendUnavailable(RuntimeError):
    """The backend cannot run here (its extra is not installed, its cluster not reachable)."""


def require_backend(backend: str) -> None:
    """:class:`BackendUnavailable` if ``backend`` cannot run here (before anything is written)."""
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            raise BackendUnavailable(
                "--backend ray needs Ray: pip install 'swarm-async[ray]'") from exc


def _ignore_sigint() -> None:
    """Worker processes leave Ctrl-C to the sweep, which stops them itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _processes(runs: Sequence[BatchRun], jobs: int) -> Generator[tuple[int, RunSummary], None, None]:
    if jobs == 1 or len(runs) <= 1:
        for n, run in enumerate(runs):
            yield n, fly(run)
        return
    context = multiprocessing.get_context("spawn")
    others = set(multiprocessing.active_children())  # not the pool's: never stopped here
    pool = concurrent.futures.ProcessPoolExecutor(min(jobs, len(runs)), mp_context=context,
                                                  initializer=_ignore_sigint)
    finished = False
    try:
        futures = {pool.submit(fly, run): n for n, run in enumerate(runs)}
        for future in concurrent.futures.as_completed(futures):
            yield futures[future], future.result()
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:  # Ctrl-C, an error, or the caller stopped early: no run left behind
            pool.shutdown(wait=False, cancel_futures=True)
            workers = [c for c in multiprocessing.active_children() if c not in others]
            for child in workers:
                child.terminate()
            for child in workers:
                child.join(timeout=10)


def ray_address_of(address: str | None) -> str | None:
    """The cluster to join: ``address``, else ``RAY_ADDRESS``, else None (a local one)."""
    return address or os.environ.get("RAY_ADDRESS") or None


def _ray(runs: Sequence[BatchRun], jobs: int, address: str | None
         ) -> Generator[tuple[int, RunSummary], None, None]:
    try:
        import ray
    except ImportError as exc:
        raise BackendUnavailable(
            "--backend ray needs Ray: pip install 'swarm-async[ray]'") from exc
    started_here = False
    if not ray.is_initialized():
        address = ray_address_of(address)
        # the workers import this project as the driver does (its PYTHONPATH, e.g. a checkout)
        env = {k: os.environ[k] for k in ("PYTHONPATH",) if k in os.environ}
        runtime_env = {"env_vars": env} if env else None
        try:
            if address:
                ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
            else:
                ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False,
                         runtime_env=runtime_env)
        except Exception as exc:  # Ray's own errors: connection refused, no cluster...
            raise BackendUnavailable(f"--backend ray: cannot start or join Ray "
                                     f"({address or 'local'}): {exc}") from exc
        started_here = True
    task = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES, retry_exceptions=False)(fly)
    pending: dict[object, int] = {}
    try:
        pending = {task.options(name="swarm-sweep-run").remote(run): n
                   for n, run in enumerate(runs)}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                n = pending.pop(ref)
                yield n, ray.get(ref)
    finally:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # already finished or gone: nothing to stop
                pass
        if started_here:
            ray.shutdown()


def fly_each(runs: Sequence[BatchRun], *, jobs: int = 1, backend: str = "processes",
             ray_address: str | None = None) -> Generator[tuple[int, RunSummary], None, None]:
    """Fly ``runs`` on ``backend``; ``(position in runs, summary)`` as each finishes."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an int >= 1, got {jobs!r}")
    if backend == "processes":
        return _processes(runs, jobs)
    if backend == "ray":
        return _ray(runs, jobs, ray_address)
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
