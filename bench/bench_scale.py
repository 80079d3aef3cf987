"""Scaling benchmark: formation blocks of N UAVs, event-triggered and E1, in memory and under
``launch``; wall time per simulated second and real-time factor for each.

Each run flies :func:`swarm_async.formations.block_scenario` (N UAVs in rows of 5 behind the
apex on wedge5's path, a tree of edges) in lockstep for ``--duration`` simulated seconds, with
``clock.deadline_s`` raised to 120 s so that no tick is cut short on a slow machine (the
``missed ticks`` column should stay 0; a missed tick is a solve not done and not timed):

* ``memory``: world and agents in this process on the in-memory bus (``run_single_process``,
  what ``swarm-async run FILE --transport memory --clock lockstep --no-dashboard`` does);
* ``launch``: the world in its own OS process and the UAVs in as many processes as CPUs
  (``swarm-async launch``'s default), over Zenoh, up to ``--launch-max`` UAVs (default 1000).
  Skipped sizes are printed and listed.

Columns: ``wall_s`` the whole run as the caller sees it (start-up included), ``flight_s`` the
world's wall time from its first tick to its end (summary ``wall_time_s - join_wait_s``),
``startup_s = wall_s - flight_s`` everything outside the flight: before the first tick
(interpreters, sessions, subscriptions, and ``join_wait_s``: the world's wait for every agent
to join, which holds the agents' own setup) and the closing after the world's summary,
``wall_per_sim_s = flight_s / sim_s`` and ``rtf = sim_s / flight_s`` (real-time factor: > 1 is
faster than real time). For memory runs also ``cpu_s`` (CPU seconds of the process, solver
threads included) and ``loop_cpu_us_per_uav_tick`` (CPU of the event-loop thread, which runs
the world, the bus and every agent's message handling, per UAV per tick): CPU times barely
move with the machine's load, wall times do. The growth exponent per series is the least-squares slope of
log(wall_per_sim_s) against log(N) (1 = linear in N). ``bench_solve_ms``: this machine's
compiled-solve median (``bench/bench_solve.py``'s measurement, 100 problems) taken just
before each run, so that every figure stands beside the machine's speed at that moment
(``rtf_x_solve_ms`` = rtf x bench_solve_ms: the real-time factor scaled to a 1 ms solve).

``--profile N`` also profiles one memory run of N UAVs (event-triggered) with cProfile, the
loop thread and every solver thread, and prints the top functions by own time.

Run: ``python bench/bench_scale.py [--json] [--sizes 3,6,12,25,50,100] [--duration S]
[--png docs/figures/scale.png]``. Asserts nothing; a loaded machine gives noisy figures.
"""

from __future__ import annotations

import argparse
import asyncio
import concurrent.futures
import cProfile
import json
import math
import os
import platform
import pstats
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from agents import runner  # noqa: E402
from agents.launcher import launch  # noqa: E402
from agents.runner import run_single_process  # noqa: E402
from agents.solver_pool import solver_threads  # noqa: E402
from swarm_async.formations import block_data  # noqa: E402
from swarm_async.scenario import parse_scenario  # noqa: E402
from bench_solve import solve_median_ms  # noqa: E402

TRIGGERS = ("event", "E1")
LOCKSTEP_DEADLINE_S = 120.0
DEPLOYMENTS = ("memory", "launch")


def _int_list(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated ints, got {text!r}") from None
    if not values or any(v < 2 for v in values):
        raise argparse.ArgumentTypeError(f"sizes must be ints >= 2, got {text!r}")
    return values


def _choices(allowed: tuple[str, ...]):
    def parse(text: str) -> list[str]:
        values = [x.strip() for x in text.split(",") if x.strip()]
        bad = [v for v in values if v not in allowed]
        if not values or bad:
            raise argparse.ArgumentTypeError(f"choose from {','.join(allowed)}, got {text!r}")
        return values
    return parse


async def fly(n: int, trigger: str, deployment: str, duration: float, out: Path) -> dict[str, Any]:
    """One lockstep run of a block of ``n``; its figures."""
    data = block_data(n, trigger=trigger, duration_s=duration)  # type: ignore[arg-type]
    # lockstep with a long deadline: a tick whose solves outlast the default 5 s on a loaded
    # machine would otherwise be cut short (a missed tick is work not done, and not timed)
    data["clock"] = {"mode": "lockstep", "deadline_s": LOCKSTEP_DEADLINE_S}
    data["transport"] = {"kind": "memory" if deployment == "memory" else "zenoh"}
    sc = parse_scenario(data, f"<block of {n}>")
    start = time.perf_counter()
    loop_cpu0, cpu0 = time.thread_time(), time.process_time()
    if deployment == "memory":
        outcome = await run_single_process(sc, out)
    else:
        outcome = await launch(sc, out)
    wall = time.perf_counter() - start
    loop_cpu, cpu = time.thread_time() - loop_cpu0, time.process_time() - cpu0
    s = outcome.summary
    sim = float(s.sim_time_s)
    flight = float(s.wall_time_s) - float(s.join_wait_s)
    return {
        "n": n, "trigger": trigger, "deployment": deployment,
        "sim_s": sim, "wall_s": round(wall, 6), "flight_s": round(flight, 6),
        "wall_per_sim_s": round(flight / sim, 4) if sim else None,
        "rtf": round(sim / flight, 3) if flight else None,
        "startup_s": round(wall - flight, 3),
        "join_wait_s": round(float(s.join_wait_s), 3),
        "solves": s.solves_total,
        "solve_ms_median": s.solve_time_ms.median,
        "missed_ticks": sum(u.missed_ticks for u in s.uavs.values()),
        "complete": s.complete,
        # a run with missed ticks did less work than asked (an agent failed or was too slow):
        # it is listed but left out of the growth exponent and the curve
        "valid": bool(s.complete) and sum(u.missed_ticks for u in s.uavs.values()) == 0,
        # memory only (launch runs elsewhere): CPU seconds of this process and of its loop
        # thread; unlike wall times they hardly move with the machine's load
        "cpu_s": round(cpu, 3) if deployment == "memory" else None,
        "loop_cpu_s": round(loop_cpu, 3) if deployment == "memory" else None,
        "loop_cpu_us_per_uav_tick": (
            round(loop_cpu / (n * s.ticks) * 1e6, 1) if deployment == "memory" and s.ticks else None
        ),
    }


def _opt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def growth_exponent(rows: list[dict[str, Any]]) -> float | None:
    """Least-squares slope of log(wall_per_sim_s) on log(N); None with fewer than 2 sizes."""
    pts = [(math.log(r["n"]), math.log(r["wall_per_sim_s"])) for r in rows
           if r["wall_per_sim_s"] and r.get("valid", True)]
    if len(pts) < 2:
        return None
    mx = sum(x for x, _ in pts) / len(pts)
    my = sum(y for _, y in pts) / len(pts)
    sxx = sum((x - mx) ** 2 for x, _ in pts)
    return None if sxx == 0 else round(sum((x - mx) * (y - my) for x, y in pts) / sxx, 3)


def plot(rows: list[dict[str, Any]], path: Path, duration: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for dep in DEPLOYMENTS:
        for trig in TRIGGERS:
            pts = sorted((r["n"], r["wall_per_sim_s"]) for r in rows
                         if r["deployment"] == dep and r["trigger"] == trig and r["wall_per_sim_s"]
                         and r.get("valid", True))
            if pts:
                label = f"{dep}, {'{E2,E4,E5}' if trig == 'event' else 'E1'}"
                ax.plot(*zip(*pts), marker="o" if dep == "memory" else "s",
                        linestyle="-" if trig == "event" else "--", label=label)
    base = sorted((r["n"], r["wall_per_sim_s"]) for r in rows
                  if r["deployment"] == "memory" and r["wall_per_sim_s"])
    if base:
        n0, y0 = base[0]
        ns = sorted({r["n"] for r in rows})
        ax.plot(ns, [y0 * n / n0 for n in ns], color="grey", linestyle=":", linewidth=1,
                label="linear in N (from the smallest memory point)")
    ax.axhline(1.0, color="grey", linewidth=0.8)
    ax.text(0.01, 1.0, "real time", transform=ax.get_yaxis_transform(), va="bottom",
            color="grey", fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    sizes = sorted({r["n"] for r in rows})
    ax.set_xticks(sizes, [str(s) for s in sizes])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("UAVs in the block (N)")
    ax.set_ylabel("wall s per simulated s (lower is faster)")
    ax.set_title(f"Scaling, lockstep, {duration:g} s simulated per run")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


class _ProfiledPool(concurrent.futures.ThreadPoolExecutor):
    """A solver pool whose every task runs under its thread's own cProfile.Profile."""

    def __init__(self, profiles: list[cProfile.Profile], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._profiles = profiles
        self._local = threading.local()
        self._guard = threading.Lock()

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def, override]
        def profiled():  # type: ignore[no-untyped-def]
            prof = getattr(self._local, "prof", None)
            if prof is None:
                prof = self._local.prof = cProfile.Profile()
                with self._guard:
                    self._profiles.append(prof)
            prof.enable()
            try:
                return fn(*args, **kwargs)
            finally:
                prof.disable()
        return super().submit(profiled)


def profile_run(n: int, duration: float, top: int) -> dict[str, Any]:
    """cProfile of one memory run of ``n`` UAVs (event-triggered): the loop thread plus every
    solver thread, merged; returns the top functions by own time."""
    profiles: list[cProfile.Profile] = []
    original = runner.solver_pool_for  # the run's one pool, as agents.solver_pool sizes it
    runner.solver_pool_for = lambda agents: _ProfiledPool(  # type: ignore[assignment]
        profiles, max_workers=max(1, min(agents, solver_threads())), thread_name_prefix="fhocp")
    main = cProfile.Profile()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            main.enable()
            start = time.perf_counter()
            row = asyncio.run(fly(n, "event", "memory", duration, Path(tmp) / "run"))
            wall = time.perf_counter() - start
            main.disable()
    finally:
        runner.solver_pool_for = original
    loop_stats = pstats.Stats(main)
    total = pstats.Stats(main)
    for p in profiles:
        total.add(p)
    entries = []
    idle = 0.0
    for (file, line, func), (cc, nc, tt, ct, _) in total.stats.items():  # type: ignore[attr-defined]
        if "poll" in func and "epoll" in func:  # the loop waiting for work: idle, not a cost
            idle += tt
            continue
        entries.append({"function": f"{Path(file).name}:{line}({func})" if line else func,
                        "calls": nc, "own_s": round(tt, 3), "cumulative_s": round(ct, 3)})
    entries.sort(key=lambda e: -e["own_s"])
    loop_entries = [
        {"function": f"{Path(file).name}:{line}({func})" if line else func, "calls": nc,
         "own_s": round(tt, 3), "cumulative_s": round(ct, 3)}
        for (file, line, func), (cc, nc, tt, ct, _) in loop_stats.stats.items()  # type: ignore[attr-defined]
        if not ("poll" in func and "epoll" in func)
    ]
    loop_entries.sort(key=lambda e: -e["own_s"])
    loop_own = sum(v[2] for v in loop_stats.stats.values())  # type: ignore[attr-defined]
    solver_own = sum(v[2] for p in profiles for v in pstats.Stats(p).stats.values())  # type: ignore[attr-defined]
    return {"n": n, "duration_s": duration, "wall_s": round(wall, 2), "run": row,
            "solver_threads_profiled": len(profiles), "loop_thread_own_s": round(loop_own, 2),
            "solver_threads_own_s": round(solver_own, 2), "loop_idle_s": round(idle, 2),
            "top": entries[:top], "loop_top": loop_entries[:top]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=_int_list, default=[3, 6, 12, 25, 50, 100])
    p.add_argument("--duration", type=float, default=60.0, help="simulated s per run")
    p.add_argument("--triggers", type=_choices(TRIGGERS), default=list(TRIGGERS))
    p.add_argument("--deployments", type=_choices(DEPLOYMENTS), default=list(DEPLOYMENTS))
    p.add_argument("--launch-max", type=int, default=1000, help="largest N run under launch")
    p.add_argument("--png", default=str(ROOT / "docs" / "figures" / "scale.png"),
                   help="curve of wall per simulated s against N ('' for none)")
    p.add_argument("--profile", type=int, default=None, metavar="N",
                   help="also cProfile one memory run of N UAVs (event) and print the top")
    p.add_argument("--top", type=int, default=15, help="--profile: functions shown")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--replot", type=Path, default=None, metavar="JSON",
                   help="only redraw --png from a saved --json output, or docs/bench/scale.json "
                        "(runs nothing)")
    a = p.parse_args(argv)
    if a.replot is not None:
        saved = json.loads(a.replot.read_text(encoding="utf-8"))
        saved = saved.get("result", saved)  # docs/bench/scale.json wraps the --json output
        plot(saved["rows"], Path(a.png), saved["duration_s"])
        print(f"curve written to {a.png}")
        return 0
    if not (math.isfinite(a.duration) and a.duration > 0):
        p.exit(2, f"error: --duration must be a positive number of seconds, got {a.duration}\n")

    say = (lambda *x, **k: None) if a.json else print
    say(f"python {platform.python_version()}, {os.cpu_count()} CPUs, solver threads "
        f"{solver_threads()}, load average {os.getloadavg()[0]:.2f}, {a.duration:g} s simulated "
        f"per run, lockstep")
    say("| N | trigger | deployment | sim s | wall s | flight s | wall per sim s | real-time x "
        "| start-up s | solves | solve ms median | missed ticks | CPU s | loop CPU us per UAV-tick "
        "| bench_solve ms | real-time x at 1 ms solve |")
    say("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows: list[dict[str, Any]] = []
    skipped: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for dep in a.deployments:
            for trig in a.triggers:
                for n in a.sizes:
                    if dep == "launch" and n > a.launch_max:
                        skipped.append({"n": n, "trigger": trig, "deployment": dep,
                                        "reason": f"launch only up to --launch-max {a.launch_max}"})
                        say(f"| {n} | {'{E2,E4,E5}' if trig == 'event' else 'E1'} | launch | skipped: above --launch-max {a.launch_max} |")
                        continue
                    out = Path(tmp) / f"{dep}-{trig}-{n}"
                    bench_ms = solve_median_ms()
                    r = asyncio.run(fly(n, trig, dep, a.duration, out))
                    r["bench_solve_ms"] = round(bench_ms, 3)
                    r["rtf_x_solve_ms"] = round(r["rtf"] * bench_ms, 3) if r["rtf"] else None
                    rows.append(r)
                    say(f"| {n} | {'{E2,E4,E5}' if trig == 'event' else 'E1'} | {dep} | "
                        f"{r['sim_s']:g} | {r['wall_s']:.2f} | {r['flight_s']:.2f} | "
                        f"{r['wall_per_sim_s']:.3f} | {r['rtf']:.2f} | {r['startup_s']:.2f} | "
                        f"{r['solves']} | {r['solve_ms_median'] or 0:.1f} | {r['missed_ticks']} | "
                        f"{_opt(r['cpu_s'], '.2f')} | {_opt(r['loop_cpu_us_per_uav_tick'], '.0f')} | "
                        f"{r['bench_solve_ms']:.2f} | {_opt(r['rtf_x_solve_ms'], '.2f')} |",
                        flush=True)
                    if not r["valid"]:
                        say(f"  ^ INVALID: {r['missed_ticks']} missed UAV-ticks (an agent failed or "
                            "was too slow; see its log): left out of the exponent and the curve")
    growth = {}
    for dep in a.deployments:
        for trig in a.triggers:
            g = growth_exponent([r for r in rows if r["deployment"] == dep and r["trigger"] == trig])
            if g is not None:
                growth[f"{dep}/{trig}"] = g
    say("growth exponent of wall per simulated s in N (1 = linear): "
        + (", ".join(f"{k} {v}" for k, v in growth.items()) or "n/a (one size)"))
    png = Path(a.png) if a.png else None
    if png is not None and rows:
        plot(rows, png, a.duration)
        say(f"curve written to {a.png}")
    result: dict[str, Any] = {
        "python": platform.python_version(), "cpus": os.cpu_count(),
        "solver_threads": solver_threads(), "load_average_1min": round(os.getloadavg()[0], 2),
        "duration_s": a.duration, "clock": "lockstep", "launch_max": a.launch_max,
        "rows": rows, "skipped": skipped, "growth_exponent": growth,
        "png": str(png) if png is not None and rows else None,
    }
    if a.profile is not None:
        prof = profile_run(a.profile, a.duration, a.top)
        result["profile"] = prof
        say(f"\ncProfile of one memory run, {a.profile} UAVs, {{E2,E4,E5}}, {a.duration:g} s "
            f"simulated: {prof['wall_s']} s wall under the profiler; own time "
            f"{prof['loop_thread_own_s']} s on the loop thread, {prof['solver_threads_own_s']} s "
            f"in {prof['solver_threads_profiled']} solver threads; the loop idled "
            f"{prof['loop_idle_s']} s in epoll (left out below)")
        say("| function | calls | own s | cumulative s |")
        say("|---|---|---|---|")
        for e in prof["top"]:
            say(f"| `{e['function']}` | {e['calls']} | {e['own_s']} | {e['cumulative_s']} |")
        say("\nthe loop thread alone (world, agents' message handling, bus; solves excluded):")
        say("| function | calls | own s | cumulative s |")
        say("|---|---|---|---|")
        for e in prof["loop_top"]:
            say(f"| `{e['function']}` | {e['calls']} | {e['own_s']} | {e['cumulative_s']} |")
    if a.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
