"""docs/benchmarks.md, written from the benches' ``--json`` output kept in docs/bench/.

    python bench/make_benchmarks_md.py                 # rewrite docs/benchmarks.md from docs/bench/*.json
    python bench/make_benchmarks_md.py --measure solve # re-run one bench with --json, keep its output, rewrite
    python bench/make_benchmarks_md.py --check         # exit 1 if docs/benchmarks.md is not what the JSON says

Each docs/bench/NAME.json is ``{"command": ..., "measured": ..., "note": ..., "result": ...}``
where ``result`` is the bench's own ``--json`` object (``--measure`` writes all of it;
``measured`` is the UTC time and the load average of that run). Every figure in
docs/benchmarks.md comes from those files, so re-measuring never edits prose by hand.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BENCH_DIR = ROOT / "docs" / "bench"
OUT = ROOT / "docs" / "benchmarks.md"

#: name -> the bench's command (run with ``--json`` appended by ``--measure``)
COMMANDS: dict[str, list[str]] = {
    "solve": ["python", "bench/bench_solve.py"],
    "runs": ["python", "bench/bench_runs.py"],
    "deployments": ["python", "bench/bench_deployments.py"],
    "tick": ["python", "bench/bench_tick.py", "--n", "100", "--duration", "20"],
    "scale": ["python", "bench/bench_scale.py", "--sizes", "3,6,12,25,50,100", "--duration", "20"],
    "hosts": ["sudo", "python", "bench/bench_hosts.py", "--uavs", "50", "--agent-hosts", "2"],
}


def _f(value: Any, fmt: str = ".2f", unit: str = "") -> str:
    """A number as text (``-`` when missing)."""
    if value is None:
        return "-"
    return f"{value:{fmt}}{unit}"


def _provenance(entry: dict[str, Any]) -> str:
    lines = [f"Command: `{entry['command']}`. Measured: {entry.get('measured', 'unknown')}."]
    if entry.get("note"):
        lines.append(entry["note"])
    return " ".join(lines)


def solve_section(entry: dict[str, Any]) -> list[str]:
    r = entry["result"]
    out = [
        "## One solve: the compiled kernel against the references",
        "",
        f"{r.get('problems', '-')} problems (the tracker of Example I in formation at points along "
        f"its path, perturbed), {r.get('particles', '-')} particles x {r.get('iterations', '-')} "
        f"iterations, horizon {r.get('horizon', '-')}, {r.get('neighbours', '-')} neighbours, all "
        "in one run (pyswarms needs `pip install -e '.[bench]'`).",
        "",
        "| solver | median ms | p95 ms | x kernel | median final cost |",
        "|---|---|---|---|---|",
        f"| compiled kernel (numba) | {_f(r.get('median_ms'))} | {_f(r.get('p95_ms'))} | 1 "
        f"| {_f(r.get('final_cost_median'), ',.0f')} |",
        f"| numpy reference PSO | {_f(r.get('numpy_reference_median_ms'), '.1f')} "
        f"| {_f(r.get('numpy_reference_p95_ms'), '.1f')} | {_f(r.get('ratio_vs_numpy_reference'), '.1f')} "
        f"| {_f(r.get('numpy_reference_final_cost_median'), ',.0f')} |",
        f"| pyswarms GlobalBestPSO | {_f(r.get('pyswarms_median_ms'), '.1f')} | - "
        f"| {_f(r.get('ratio_vs_pyswarms'), '.1f')} | {_f(r.get('pyswarms_final_cost_median'), ',.0f')} |",
        "",
        "The kernel's final costs equal the numpy reference's (same random stream; every term "
        "agrees to 1e-9: `tests/core/test_kernel.py`). The kernel is compiled once per machine "
        "into `__pycache__`.",
        "",
        _provenance(entry),
    ]
    return out


def runs_section(entry: dict[str, Any]) -> list[str]:
    rows = entry["result"]["rows"]
    out = [
        "## Whole runs: memory bus, lockstep",
        "",
        "`swarm-async run FILE --transport memory --clock lockstep --no-dashboard`, one run each.",
        "",
        "| scenario | trigger | simulated s | wall s | x real time | solves |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(f"| {r['scenario']} | {r['trigger']} | {_f(r['sim_s'], '.0f')} "
                   f"| {_f(r['wall_s'], '.1f')} | {_f(r['rtf'], '.0f')} | {_f(r.get('solves'), ',d')} |")
    out += ["", _provenance(entry)]
    return out


def deployments_section(entry: dict[str, Any]) -> list[str]:
    r = entry["result"]
    out = [
        "## The same run in three deployments",
        "",
        f"One lockstep run in memory, over Zenoh in one process and under `launch` (one OS process "
        f"per UAV), {_f(r.get('duration_s'), 'g')} s simulated, median of {r.get('repeats', '-')}; "
        "the ratios are measured in one session (the machine is noisy: read them, not the times).",
        "",
        "| scenario | deployment | wall s | wall / memory | same trajectory.csv as memory |",
        "|---|---|---|---|---|",
    ]
    for row in r["rows"]:
        same = row.get("same_as_memory")
        out.append(f"| {row['scenario']} | {row['deployment']} | {_f(row.get('wall_s'))} "
                   f"| {_f(row.get('ratio_to_memory'))} | {'-' if same is None else ('yes' if same else 'NO')} |")
    out += ["", _provenance(entry)]
    return out


def tick_section(entry: dict[str, Any]) -> list[str]:
    r = entry["result"]
    stages = r.get("stages") or {}
    out = [
        "## Where a UAV-tick goes",
        "",
        f"A block of {r.get('n', '-')} UAVs ({r.get('trigger', '-')}), {_f(r.get('sim_s'), 'g')} s "
        f"simulated in memory, lockstep: {_f(r.get('rtf'))}x real time, "
        f"{_f(r.get('outside_solve_us_per_uav_tick', r.get('loop_plus_controller_us_per_uav_tick')), '.0f')} us of CPU per UAV-tick outside "
        f"the solves (loop {_f(r.get('loop_us_per_uav_tick'), '.0f')} us, controller "
        f"{_f(r.get('controller_us_per_uav_tick'), '.0f')} us), solves "
        f"{_f(r.get('solve_us_per_uav_tick'), '.0f')} us per UAV-tick; median solve "
        f"{_f(r.get('solve_ms_median_in_run'), '.2f')} ms in the run, "
        f"{_f(r.get('solve_ms_median_alone'), '.2f')} ms alone.",
    ]
    if r.get("authenticated"):
        out += ["", f"Authenticated messages (on, as over Zenoh; `--no-auth` flies without): "
                f"stage `auth`, every seal and check where it runs, "
                f"{_f(r.get('auth_us_per_uav_tick'), '.1f')} us per UAV-tick "
                f"({_f(r.get('auth_seals_per_uav_tick'), '.2f')} seals and "
                f"{_f(r.get('auth_checks_per_uav_tick'), '.2f')} checks), "
                f"{_f(100 * r['auth_share_of_cpu'] if r.get('auth_share_of_cpu') is not None else None, '.1f')} % "
                f"of the process CPU per UAV-tick ({_f(r.get('cpu_us_per_uav_tick'), '.0f')} us)."]
    elif "authenticated" not in r:
        out += ["", "This measurement predates the `auth` stage (messages were not "
                "authenticated in it); `--measure tick` re-measures with it. Its cost: "
                "[security.md](security.md#3-what-authentication-costs)."]
    if stages:
        out += ["", "| stage | us per UAV-tick |", "|---|---|"]
        out += [f"| {name} | {_f(v, '.1f')} |" for name, v in stages.items()]
    out += ["", _provenance(entry)]
    return out


def scale_section(entry: dict[str, Any]) -> list[str]:
    r = entry["result"]
    out = [
        "## Scaling with the number of UAVs",
        "",
        f"Formation blocks of N UAVs (`swarm_async/formations.py`), {_f(r.get('duration_s'), 'g')} s "
        f"simulated, lockstep, {r.get('solver_threads', '-')} solver threads, {r.get('cpus', '-')} CPUs "
        f"(load average {r.get('load_average_1min', '-')} at the end). Wall time of the flight "
        "(the world's first tick to its end) per simulated second, and the start-up before it "
        "(with the world's wait for every agent to join, where the JSON has it).",
        "",
        "| N | trigger | deployment | sim s | wall s per simulated s | x real time | start-up s "
        "| solves | missed UAV-ticks |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in r.get("rows", []):
        trig = "{E2,E4,E5}" if row["trigger"] == "event" else "E1"
        out.append(f"| {row['n']} | {trig} | {row['deployment']} | {_f(row.get('sim_s'), 'g')} "
                   f"| {_f(row['wall_per_sim_s'], '.3f')} | {_f(row['rtf'], '.1f')} "
                   f"| {_f(row.get('startup_s'), '.1f')} | {row['solves']} | {row['missed_ticks']} |")
    growth = r.get("growth_exponent") or {}
    if growth:
        out += ["", "Growth of the wall time in N (log-log slope; 1 = linear): "
                + ", ".join(f"{k} {v}" for k, v in growth.items()) + "."]
    out += ["", "![wall time per simulated second against N](figures/scale.png)", "",
            _provenance(entry)]
    return out


def hosts_section(entry: dict[str, Any]) -> list[str]:
    runs = entry["result"]["runs"]
    out = [
        "## A run over namespace hosts",
        "",
        "A block formation over network-namespace hosts (router and world on one, the UAVs split "
        "over the others) against the same lockstep run in memory in one process (process "
        "start-up included); needs root and `ip netns`.",
        "",
        "| UAVs | hosts | simulated s | solves | hosts: wall s per simulated s | memory: wall s per simulated s | ratio | missed ticks | same trajectory.csv |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        out.append(f"| {r['uavs']} | {r['hosts']} | {_f(r['sim_s'], '.0f')} | {r['solves_total']} "
                   f"| {_f(r['hosts_wall_per_sim_s'])} | {_f(r['memory_wall_per_sim_s'])} "
                   f"| {_f(r['ratio_hosts_to_memory'])} | {r['missed_ticks']} "
                   f"| {'yes' if r['same_trajectory_csv'] else 'NO'} |")
    out += ["", _provenance(entry)]
    return out


SECTIONS: dict[str, Callable[[dict[str, Any]], list[str]]] = {
    "solve": solve_section,
    "runs": runs_section,
    "deployments": deployments_section,
    "tick": tick_section,
    "scale": scale_section,
    "hosts": hosts_section,
}


def render(bench_dir: Path = BENCH_DIR) -> str:
    """docs/benchmarks.md from the JSON files in ``bench_dir``."""
    lines = [
        "# Benchmarks",
        "",
        "<!-- written by `python bench/make_benchmarks_md.py` from docs/bench/*.json: do not "
        "edit by hand; re-measure with `--measure NAME` -->",
        "",
        "Speed of the pieces and of whole runs. Every figure below comes from a bench's `--json` "
        "output kept in `docs/bench/`; each section names the command and when it was measured. "
        "The machine these were measured on is a shared 2-core one: ratios measured in one run "
        "are what to read, absolute times move with its load. Results against the paper are in "
        "[results.md](results.md); `bash bench/same_logs.sh BASE [REV]` checks that a refactor "
        "changed no log (it prints `same logs`).",
        "",
        "The benches (each asserts nothing; `--json` prints one object):",
        "",
        "- `bench/bench_solve.py`: one FHOCP solve, the compiled kernel against the numpy "
        "reference PSO and pyswarms over the same cost;",
        "- `bench/bench_runs.py`: whole shipped scenarios in memory, lockstep;",
        "- `bench/bench_deployments.py`: one lockstep run in memory, over Zenoh in one process "
        "and under `launch`, and whether all wrote the same `trajectory.csv`;",
        "- `bench/bench_tick.py`: where a UAV-tick of a large block goes, by stage;",
        "- `bench/bench_scale.py`: formation blocks of N UAVs, event-triggered and E1, memory "
        "and `launch`, with the growth exponent in N and the curve (`--png`, `--replot`);",
        "- `bench/bench_hosts.py`: a block over network-namespace hosts (root, `ip netns`).",
    ]
    for name, section in SECTIONS.items():
        path = bench_dir / f"{name}.json"
        if not path.exists():
            continue
        lines += ["", *section(json.loads(path.read_text(encoding="utf-8")))]
    return "\n".join(lines) + "\n"


def measure(name: str, bench_dir: Path = BENCH_DIR) -> None:
    """Run bench ``name`` with ``--json`` and keep its output in ``bench_dir/NAME.json``."""
    cmd = [*COMMANDS[name], "--json"]
    if cmd[0] == "sudo" and os.geteuid() == 0:  # root already (and sudo may not be there)
        cmd = cmd[1:]
    cmd = [sys.executable if part == "python" else part for part in cmd]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True)
    result = json.loads(done.stdout)
    path = bench_dir / f"{name}.json"
    previous = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    if name == "hosts":  # one run per measurement, kept side by side
        result = {"runs": [*previous.get("result", {}).get("runs", []), result]}
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    entry = {"command": " ".join(COMMANDS[name]) + " --json",
             "measured": f"{now}, load average {os.getloadavg()[0]:.1f}",
             "note": previous.get("note_keep", ""), "result": result}
    path.write_text(json.dumps(entry, indent=1) + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--measure", choices=sorted(COMMANDS), action="append", default=[],
                   help="re-run this bench first (repeatable)")
    p.add_argument("--check", action="store_true",
                   help="only check that docs/benchmarks.md is what the JSON files say")
    a = p.parse_args(argv)
    text = render()
    if a.check:
        if OUT.read_text(encoding="utf-8") != text:
            print(f"{OUT} is not what docs/bench/*.json say: run python bench/make_benchmarks_md.py")
            return 1
        print(f"{OUT}: up to date")
        return 0
    for name in a.measure:
        measure(name)
    OUT.write_text(render(), encoding="utf-8")
    print(f"written: {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
