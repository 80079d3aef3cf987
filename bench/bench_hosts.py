"""Benchmark of a run over several hosts: a block formation of N UAVs (default 50 = 5 rows
x 10) flown by ``swarm-async router | world | uav`` on network-namespace hosts (router and
world on one, the UAV agents split over the others, ``--ids`` ranges), against the same
lockstep run in memory in one process.

Prints the wall time per simulated second of each, their ratio, the ticks at which the
world had to apply a stored plan (``missed``), and whether the two wrote the same
trajectory.csv. Needs root and ``ip netns`` (the namespaces are removed afterwards).

Run: ``python bench/bench_hosts.py [--uavs 50] [--agent-hosts 2] [--duration 20] [--json]``.
Asserts nothing; machines here are noisy, so read the ratio, not the absolute times.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.hosts.netns import NamespaceHosts, namespaces_unavailable  # noqa: E402
from swarm_async.summary import RunSummary

CLI = Path(sys.executable).with_name("swarm-async")
SPACING_M = 100.0
ROWS = 5


def block_scenario(uavs: int, duration_s: float) -> str:
    """TOML of wedge5's settings with ``uavs`` UAVs in ROWS rows flying east on a straight
    line: row r trails its front UAV by SPACING_M per place; the front UAVs sit beside the
    centre row's front UAV (the tracker). Edges form a tree: each UAV to the one ahead in
    its row, each front UAV to its inner neighbour row's front UAV."""
    base = tomllib.loads((ROOT / "scenarios" / "wedge5.toml").read_text(encoding="utf-8"))
    cols = -(-uavs // ROWS)
    centre = ROWS // 2
    ids: dict[tuple[int, int], int] = {}
    lines = []
    n = 0
    for c in range(cols):
        for r in range(ROWS):
            if n == uavs:
                break
            n += 1
            ids[(r, c)] = n
            x, y = -SPACING_M * c, SPACING_M * (centre - r)
            lines.append(f"[[uavs]]\nid = {n}\nposition_m = [{x}, {y}]\nspeed_mps = 25.0\n"
                         f"heading_deg = 0.0\n")
    edges = []
    for (r, c), i in ids.items():
        if c > 0:
            edges.append(f"{{ a = {ids[(r, c - 1)]}, b = {i}, distance_m = {SPACING_M}, angle_deg = 180.0 }}")
        elif r != centre:
            inner = r + 1 if r < centre else r - 1
            angle = -90.0 if r > centre else 90.0
            edges.append(f"{{ a = {ids[(inner, 0)]}, b = {i}, distance_m = {SPACING_M}, angle_deg = {angle} }}")
    text = (f'[run]\nname = "block{uavs}"\nseed = 1\nduration_s = {duration_s}\nts_s = 0.5\n\n'
            + "\n".join(lines) + "\n[formation]\nedges = [\n  " + ",\n  ".join(edges) + ",\n]\n")
    for section in ("mpc", "pso", "trigger", "world"):
        text += "\n" + toml_section(section, base[section])
    vtg = dict(base["vtg"], default_tracker=ids[(centre, 0)],
               segments=[{"kind": "line", "length_m": 20000.0}])
    text += "\n" + toml_section("vtg", vtg)
    return text


def toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    return repr(v)


def toml_section(name: str, table: dict) -> str:
    flat = {k: v for k, v in table.items() if not isinstance(v, dict)}
    out = f"[{name}]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in flat.items())
    for k, v in table.items():
        if isinstance(v, dict):
            out += f"\n[{name}.{k}]\n" + "".join(f"{kk} = {toml_value(vv)}\n" for kk, vv in v.items())
    return out


def summary(out: Path) -> RunSummary:
    return RunSummary.read(out / "summary.json")


def run_hosts(spec: Path, uavs: int, agent_hosts: int, work: Path) -> tuple[float, Path]:
    out = work / "hosts"
    logs = work / "logs"
    logs.mkdir()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with NamespaceHosts(1 + agent_hosts) as hosts:
        router = f"tcp/{hosts.address(0)}:7447"
        hosts.popen(0, [str(CLI), "router", "--listen", router], log=logs / "router.log", env=env)
        started = time.monotonic()
        world = hosts.popen(0, [str(CLI), "world", str(spec), "--connect", router, "--out",
                                str(out), "--no-dashboard", "--startup-timeout", "300"],
                            log=logs / "world.log", env=env)
        per = -(-uavs // agent_hosts)
        agents = []
        for k in range(agent_hosts):
            lo, hi = k * per + 1, min(uavs, (k + 1) * per)
            agents.append(hosts.popen(1 + k, [str(CLI), "uav", str(spec), "--connect", router,
                                              "--ids", f"{lo}-{hi}", "--startup-timeout", "300"],
                                      log=logs / f"uav-{k}.log", env=env))
        if world.wait(timeout=3600) != 0:
            raise SystemExit((logs / "world.log").read_text()[-3000:])
        wall = time.monotonic() - started
        for a in agents:
            a.wait(timeout=60)
    return wall, out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uavs", type=int, default=50)
    p.add_argument("--agent-hosts", type=int, default=2)
    p.add_argument("--duration", type=float, default=20.0, help="simulated s")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    reason = namespaces_unavailable()
    if reason:
        raise SystemExit(f"cannot run: {reason}")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        spec = work / f"block{args.uavs}.toml"
        spec.write_text(block_scenario(args.uavs, args.duration), encoding="utf-8")
        started = time.monotonic()
        r = subprocess.run([str(CLI), "run", str(spec), "--no-dashboard", "--out",
                            str(work / "memory")], capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(r.stderr)
        memory_wall = time.monotonic() - started
        hosts_wall, out = run_hosts(spec, args.uavs, args.agent_hosts, work)
        s = summary(out)
        same = (out / "trajectory.csv").read_bytes() == (work / "memory" / "trajectory.csv").read_bytes()
        result = {
            "uavs": args.uavs, "hosts": 1 + args.agent_hosts, "sim_s": s.sim_time_s,
            "ticks": s.ticks, "solves_total": s.solves_total,
            "memory_wall_per_sim_s": memory_wall / s.sim_time_s,
            "hosts_wall_per_sim_s": hosts_wall / s.sim_time_s,
            "ratio_hosts_to_memory": hosts_wall / memory_wall,
            "missed_ticks": sum(u.missed_ticks for u in s.uavs.values()),
            "same_trajectory_csv": same,
            "cpus": os.cpu_count(), "python": platform.python_version(),
        }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{result['uavs']} UAVs, {result['sim_s']:.0f} s simulated ({result['ticks']} ticks, "
              f"{result['solves_total']} solves) on {result['cpus']} CPUs:")
        print(f"  memory, one process:        {result['memory_wall_per_sim_s']:.2f} s wall per simulated s")
        print(f"  {result['hosts']} namespace hosts:         {result['hosts_wall_per_sim_s']:.2f} s wall per "
              f"simulated s (x{result['ratio_hosts_to_memory']:.2f}; includes process start-up)")
        print(f"  missed ticks: {result['missed_ticks']}; same trajectory.csv: {result['same_trajectory_csv']}")


if __name__ == "__main__":
    main()
