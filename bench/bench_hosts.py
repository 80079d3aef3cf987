"""Benchmark of a run over several hosts: a block formation of N UAVs
(:func:`swarm_async.formations.block_data`, default 50: rows of 5 behind the apex on
wedge5's path, as ``scenarios/block50.toml``) flown by ``swarm-async router | world | uav``
on network-namespace hosts (router and world on one, the UAV agents split over the
others, ``--ids`` ranges), against the same lockstep run in memory in one process.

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
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from swarm_async.formations import block_data, scenario_toml  # noqa: E402
from swarm_async.summary import RunSummary  # noqa: E402
from tests.hosts.netns import NamespaceHosts, namespaces_unavailable  # noqa: E402
from transport.auth import RunKey  # noqa: E402

CLI = Path(sys.executable).with_name("swarm-async")


def summary(out: Path) -> RunSummary:
    return RunSummary.read(out / "summary.json")


def run_hosts(spec: Path, uavs: int, agent_hosts: int, work: Path) -> tuple[float, Path]:
    out = work / "hosts"
    logs = work / "logs"
    logs.mkdir()
    # the run key the world and the uav processes share (transport/auth.py)
    env = dict(os.environ, PYTHONUNBUFFERED="1", SWARM_RUN_KEY=RunKey.generate().hex())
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
        data = block_data(args.uavs, duration_s=args.duration, name=f"block{args.uavs}")
        spec.write_text(scenario_toml(data), encoding="utf-8")
        started = time.monotonic()
        r = subprocess.run([str(CLI), "run", str(spec), "--transport", "memory", "--no-dashboard",
                            "--out", str(work / "memory")], capture_output=True, text=True)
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
