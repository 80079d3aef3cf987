"""Per-UAV-tick budget of a run: where the CPU of one UAV's tick goes, stage by stage.

Flies a block of ``--n`` UAVs (:func:`swarm_async.formations.block_data`, event-triggered
{E2,E4,E5} by default or ``--trigger E1``) in memory, lockstep (deadline raised to 120 s so
no tick is cut short), with the stage clock (:mod:`swarm_async.stage_clock`) on, and reports
per UAV-tick (one UAV at one tick):

* ``loop_us_per_uav_tick``: CPU of the event-loop thread (world, bus, impairment layer,
  every agent's message handling, and the controller's work outside the solve, which runs
  there) / UAV-ticks, us;
* ``controller_us_per_uav_tick``: CPU of the controller outside the solve (neighbour
  alignment, problem build, trigger evaluation, the decision around the solve; any thread)
  / UAV-ticks, us; ``outside_solve_us_per_uav_tick``: all CPU but the solves (the loop
  thread plus the controller's stages on other threads);
* ``solve_us_per_uav_tick``: CPU of the solves / UAV-ticks, us;
* ``solve_ms_median_in_run``: median wall time of one ``solve_fhocp`` call during the run;
  ``solve_ms_median_alone``: median of the same problems (up to ``--alone`` of them, the
  first solved) solved again one after the other with nothing else running in the process;
* ``stages``: exclusive CPU per stage, us per UAV-tick (``stages_wall``: wall; ``stage_calls``:
  entries). Loop thread: ``receive_decode`` (world and neighbour messages decoded, checked,
  taken in, held ones released), ``tick_observe`` (the observation: obstacles, tracker role,
  partners), ``publish`` (prediction / marker and control built, encoded, published),
  ``world_serve`` (state messages), ``world_apply`` (answers applied, states integrated),
  ``recorder`` (rows built and written), ``snapshot`` (the dashboard's snapshot), and
  ``loop_other`` (what is left of the loop's CPU: asyncio, the bus, the lockstep waits).
  The controller: ``neighbour_alignment``, ``problem_build``, ``trigger_evaluation``,
  ``decision`` (on the loop thread) and ``solve`` (in the solver threads);
* ``messages_per_uav_tick`` and ``bytes_per_uav_tick`` by kind (state, control, broadcast =
  what a UAV publishes on its prediction key), and ``bytes_per_prediction``;
* ``clock_overhead_us_per_uav_tick``: the stage clock's own cost (entries x the cost of one
  empty stage measured here), included in the figures above;
* authentication (:mod:`transport.auth`; on by default here, as over Zenoh, where every run
  reachable from outside its process seals and checks; ``--no-auth`` flies without):
  ``auth_us_per_uav_tick``: the CPU of every seal and every check, timed where they run
  (inside the stages ``publish``, ``world_serve`` and ``receive_decode``, which include it;
  not a stage itself: :class:`AuthTimer`, whose own reading, ``auth_timer_us_per_call``, is
  taken off), ``auth_share_of_cpu`` (of the process CPU per UAV-tick,
  ``cpu_us_per_uav_tick``), ``auth_seals_per_uav_tick`` and ``auth_checks_per_uav_tick``;
  with ``--paired`` the same flight is flown again without authentication right after
  (instrumented alike), and ``auth_paired`` gives the process CPU per UAV-tick of both and
  their difference: the whole layer (its subscription wrapper and copies besides the seals
  and checks), with the noise of two flights.

Run: ``python bench/bench_tick.py [--json] [--n 100] [--duration 20] [--trigger event]
[--no-auth | --paired]``.
Asserts nothing; the machine's load moves wall times (CPU times much less): compare ratios
measured in one run, e.g. ``solve_in_run_over_alone``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from agents.runner import run_single_process  # noqa: E402
from agents.solver_pool import solver_threads  # noqa: E402
from swarm_async import kernel, stage_clock  # noqa: E402
from swarm_async.formations import block_data  # noqa: E402
from swarm_async.kernel import solve_fhocp, warm_up  # noqa: E402
from swarm_async.scenario import Scenario, parse_scenario  # noqa: E402
from transport.auth import AuthenticatedTransport, Signer  # noqa: E402

CONTROLLER_STAGES = ("neighbour_alignment", "problem_build", "trigger_evaluation", "decision")
LOCKSTEP_DEADLINE_S = 120.0


class SolveSampler:
    """Wraps ``kernel.solve_fhocp`` (every solve of the controller) for the bench: the wall
    time of every call, and the first ``keep`` problems (with their config and warm start)
    to solve again alone."""

    def __init__(self, keep: int) -> None:
        self.keep = keep
        self.times_s: list[float] = []
        self.samples: list[tuple[Any, Any, Any]] = []
        self._lock = threading.Lock()

    def __call__(self, problem: Any, config: Any, rng: Any, warm_start: Any = None) -> Any:
        started = time.perf_counter()
        result = solve_fhocp(problem, config, rng, warm_start)
        elapsed = time.perf_counter() - started
        with self._lock:
            self.times_s.append(elapsed)
            if len(self.samples) < self.keep:
                self.samples.append((problem, config, warm_start))
        return result

    def alone_ms(self) -> list[float]:
        """Each kept problem solved again, one at a time, ms."""
        rng = np.random.default_rng(0)
        out = []
        for problem, config, warm in self.samples:
            started = time.perf_counter()
            solve_fhocp(problem, config, rng, warm)
            out.append((time.perf_counter() - started) * 1e3)
        return out


def clock_cost_s(repeats: int = 20000) -> float:
    """CPU s of one empty stage with the clock on (entered and left)."""
    stage_clock.enable()
    started = time.thread_time()
    for _ in range(repeats):
        with stage_clock.stage("calibration"):
            pass
    cost = (time.thread_time() - started) / repeats
    stage_clock.disable()
    stage_clock.reset()
    return cost


class AuthTimer:
    """CPU of every seal (:meth:`Signer.seal`) and every check
    (:meth:`AuthenticatedTransport.check`: on the memory bus all five checks run there, on
    the loop), read with ``time.thread_time`` around each call while :meth:`installed`,
    less the cost of an empty reading (:meth:`calibrate`) per call. Not a stage of the stage
    clock: its own cost per entry is larger than a check's, and a UAV-tick of a large block
    has a check per other UAV; the calls are inside the stages that make them."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.seals = 0
        self.checks = 0
        self.empty_s = 0.0

    def calibrate(self, repeats: int = 20000) -> None:
        """The CPU s an empty reading shows (two clock reads back to back), the smallest
        mean over five passes."""
        clock = time.thread_time
        best = math.inf
        for _ in range(5):
            total = 0.0
            for _ in range(repeats):
                started = clock()
                total += clock() - started
            best = min(best, total / repeats)
        self.empty_s = best

    def net_seconds(self) -> float:
        return max(0.0, self.seconds - (self.seals + self.checks) * self.empty_s)

    @contextmanager
    def installed(self) -> Iterator[None]:
        seal, check = Signer.seal, AuthenticatedTransport.check
        clock = time.thread_time

        def timed_seal(signer: Signer, *args: Any) -> bytes:
            started = clock()
            try:
                return seal(signer, *args)
            finally:
                self.seconds += clock() - started
                self.seals += 1

        def timed_check(transport: AuthenticatedTransport, *args: Any) -> bytes | None:
            started = clock()
            try:
                return check(transport, *args)
            finally:
                self.seconds += clock() - started
                self.checks += 1

        Signer.seal = timed_seal  # type: ignore[method-assign, assignment]
        AuthenticatedTransport.check = timed_check  # type: ignore[method-assign, assignment]
        try:
            yield
        finally:
            Signer.seal = seal  # type: ignore[method-assign]
            AuthenticatedTransport.check = check  # type: ignore[method-assign]


def fly(sc: Scenario, authenticate: bool) -> tuple[Any, float, float, float]:
    """One flight: (outcome, wall s, loop-thread CPU s, process CPU s)."""
    with tempfile.TemporaryDirectory() as tmp:
        wall0, loop0, cpu0 = time.perf_counter(), time.thread_time(), time.process_time()
        outcome = asyncio.run(run_single_process(sc, Path(tmp) / "run",
                                                 authenticate=authenticate))
        return (outcome, time.perf_counter() - wall0, time.thread_time() - loop0,
                time.process_time() - cpu0)


def measure(n: int, trigger: str, duration: float, keep: int,
            authenticate: bool = True, paired: bool = False) -> dict[str, Any]:
    data = block_data(n, trigger=trigger, duration_s=duration)  # type: ignore[arg-type]
    data["clock"] = {"mode": "lockstep", "deadline_s": LOCKSTEP_DEADLINE_S}
    data["transport"] = {"kind": "memory"}
    sc = parse_scenario(data, f"<block of {n}>")
    warm_up()
    per_stage_cost = clock_cost_s()
    sampler = SolveSampler(keep)
    # the controller's solves go through kernel.solve_fhocp (solve_fhocp_in_speed_band's)
    original = kernel.solve_fhocp
    kernel.solve_fhocp = sampler  # type: ignore[assignment]
    try:
        timer = AuthTimer()
        timer.calibrate()
        with timer.installed():
            stage_clock.enable()
            outcome, wall, loop_cpu, cpu = fly(sc, authenticate)
            stage_clock.disable()
    finally:
        kernel.solve_fhocp = original  # type: ignore[assignment]
    totals = stage_clock.totals()
    on_loop = stage_clock.totals("MainThread")
    counts = stage_clock.counts()
    s = outcome.summary
    uav_ticks = n * s.ticks
    if not uav_ticks:
        raise SystemExit("error: the run simulated no tick")

    def us(seconds: float) -> float:
        return round(seconds / uav_ticks * 1e6, 2)

    stages = {name: us(t.cpu_s) for name, t in totals.items()}
    loop_staged = sum(t.cpu_s for t in on_loop.values())
    stages["loop_other"] = us(max(0.0, loop_cpu - loop_staged))
    controller_cpu = sum(totals[name].cpu_s for name in CONTROLLER_STAGES if name in totals)
    controller_on_loop = sum(on_loop[name].cpu_s for name in CONTROLLER_STAGES if name in on_loop)
    solve_cpu = totals["solve"].cpu_s if "solve" in totals else 0.0
    alone = sampler.alone_ms()
    in_run_ms = [t * 1e3 for t in sampler.times_s]
    median_in_run = statistics.median(in_run_ms) if in_run_ms else None
    median_alone = statistics.median(alone) if alone else None
    predictions = s.uavs and sum(u.traffic.predictions_sent for u in s.uavs.values())
    prediction_bytes = sum(u.traffic.prediction_bytes_sent for u in s.uavs.values())
    kinds = ("state", "control", "broadcast")
    entries = sum(t.calls for t in totals.values())
    result = {
        "n": n, "trigger": trigger, "ticks": s.ticks, "uav_ticks": uav_ticks,
        "sim_s": s.sim_time_s, "wall_s": round(wall, 3),
        # the flight proper: the world's first tick to its end (not the agents' start-up)
        "rtf": (round(s.sim_time_s / (s.wall_time_s - s.join_wait_s), 3)
                if s.wall_time_s > s.join_wait_s else None),
        "join_wait_s": round(s.join_wait_s, 3),  # the world's wait for its agents
        "cpu_s": round(cpu, 3), "loop_cpu_s": round(loop_cpu, 3),
        "loop_us_per_uav_tick": us(loop_cpu),
        "controller_us_per_uav_tick": us(controller_cpu),
        "outside_solve_us_per_uav_tick": us(loop_cpu + controller_cpu - controller_on_loop),
        "solve_us_per_uav_tick": us(solve_cpu),
        "solves": len(in_run_ms),
        "solve_ms_median_in_run": None if median_in_run is None else round(median_in_run, 3),
        "solve_ms_median_alone": None if median_alone is None else round(median_alone, 3),
        "solve_in_run_over_alone": (
            round(median_in_run / median_alone, 3) if median_in_run and median_alone else None),
        "solves_timed_alone": len(alone),
        "stages": stages,
        "stages_wall": {name: us(t.wall_s) for name, t in totals.items()},
        "stage_calls": {name: t.calls for name, t in totals.items()},
        "messages_per_uav_tick": {
            k: round(counts.get(f"{k}_messages", 0) / uav_ticks, 3) for k in kinds},
        "bytes_per_uav_tick": {
            k: round(counts.get(f"{k}_bytes", 0) / uav_ticks, 1) for k in kinds},
        "bytes_per_prediction": round(prediction_bytes / predictions, 1) if predictions else None,
        "clock_overhead_us_per_uav_tick": us(entries * per_stage_cost),
        "missed_ticks": sum(u.missed_ticks for u in s.uavs.values()),
        "complete": s.complete,
        "python": platform.python_version(), "cpus": os.cpu_count(),
        "solver_threads": solver_threads(), "load_average_1min": round(os.getloadavg()[0], 2),
        "cpu_us_per_uav_tick": us(cpu),
        "authenticated": authenticate,
        "auth_us_per_uav_tick": us(timer.net_seconds()),
        "auth_share_of_cpu": round(timer.net_seconds() / cpu, 4) if cpu else None,
        "auth_timer_us_per_call": round(timer.empty_s * 1e6, 3),
        "auth_seals_per_uav_tick": round(timer.seals / uav_ticks, 2),
        "auth_checks_per_uav_tick": round(timer.checks / uav_ticks, 2),
    }
    if paired:  # the same flight the other way, instrumented as the first
        stage_clock.reset()
        with AuthTimer().installed():
            stage_clock.enable()
            other, _, _, other_cpu = fly(sc, not authenticate)
            stage_clock.disable()
        stage_clock.reset()
        other_ticks = n * other.summary.ticks
        with_us, without_us = ((cpu / uav_ticks, other_cpu / other_ticks) if authenticate
                               else (other_cpu / other_ticks, cpu / uav_ticks))
        result["auth_paired"] = {
            "with_us": round(with_us * 1e6, 1), "without_us": round(without_us * 1e6, 1),
            "extra_us": round((with_us - without_us) * 1e6, 1),
            "ratio": round(with_us / without_us, 3)}
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=100, help="UAVs in the block (>= 2)")
    p.add_argument("--duration", type=float, default=20.0, help="simulated s")
    p.add_argument("--trigger", choices=("event", "E1"), default="event")
    p.add_argument("--alone", type=int, default=100, help="solves timed again alone")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    auth = p.add_mutually_exclusive_group()
    auth.add_argument("--no-auth", action="store_true",
                      help="fly without authenticated messages (stage auth then absent)")
    auth.add_argument("--paired", action="store_true",
                      help="fly again without authentication and report the difference")
    a = p.parse_args(argv)
    if a.n < 2:
        p.exit(2, f"error: --n must be >= 2, got {a.n}\n")
    if not (math.isfinite(a.duration) and a.duration > 0):
        p.exit(2, f"error: --duration must be a positive number of seconds, got {a.duration}\n")
    if a.alone < 1:
        p.exit(2, f"error: --alone must be >= 1, got {a.alone}\n")
    r = measure(a.n, a.trigger, a.duration, a.alone, authenticate=not a.no_auth,
                paired=a.paired)
    if a.json:
        print(json.dumps(r))
        return 0
    print(f"block of {r['n']} UAVs, {'{E2,E4,E5}' if r['trigger'] == 'event' else 'E1'}, "
          f"{r['sim_s']:g} s simulated ({r['uav_ticks']} UAV-ticks) in {r['wall_s']} s wall, "
          f"real-time x {r['rtf']}; python {r['python']}, {r['cpus']} CPUs, load average "
          f"{r['load_average_1min']}; missed ticks {r['missed_ticks']}")
    print(f"per UAV-tick: all CPU outside the solve {r['outside_solve_us_per_uav_tick']} us "
          f"(loop thread {r['loop_us_per_uav_tick']} us; of it and elsewhere, the controller "
          f"outside the solve {r['controller_us_per_uav_tick']} us), solve "
          f"{r['solve_us_per_uav_tick']} us (stage clock's own cost "
          f"{r['clock_overhead_us_per_uav_tick']} us, included)")
    print(f"solve: median {r['solve_ms_median_in_run']} ms in the run, "
          f"{r['solve_ms_median_alone']} ms alone ({r['solves_timed_alone']} of its problems) "
          f"-> {r['solve_in_run_over_alone']}x; {r['solves']} solves")
    if r["authenticated"]:
        print(f"authentication: {r['auth_us_per_uav_tick']} us per UAV-tick "
              f"({r['auth_seals_per_uav_tick']} seals and {r['auth_checks_per_uav_tick']} "
              f"checks), {100 * r['auth_share_of_cpu']:.1f} % of the process CPU per UAV-tick "
              f"({r['cpu_us_per_uav_tick']} us)")
    else:
        print("authentication: off (--no-auth)")
    if "auth_paired" in r:
        ap = r["auth_paired"]
        print(f"paired flights: process CPU per UAV-tick {ap['with_us']} us with "
              f"authentication, {ap['without_us']} us without: +{ap['extra_us']} us, ratio "
              f"{ap['ratio']}")
    print("| stage | CPU us per UAV-tick | wall us per UAV-tick | entries |")
    print("|---|---|---|---|")
    for name, value in sorted(r["stages"].items(), key=lambda kv: -kv[1]):
        print(f"| {name} | {value} | {r['stages_wall'].get(name, '-')} | "
              f"{r['stage_calls'].get(name, '-')} |")
    print("messages per UAV-tick " + ", ".join(f"{k} {v}" for k, v in r["messages_per_uav_tick"].items())
          + "; bytes per UAV-tick " + ", ".join(f"{k} {v}" for k, v in r["bytes_per_uav_tick"].items())
          + f"; bytes per prediction {r['bytes_per_prediction']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
