"""The issue-24 attack in realtime: missed ticks and steady-state error with and without an
intruder, as the issue measured them (Paper Example I, ``run --transport zenoh``, realtime
clock at speed 2).

Flies the run three times, in this order: clean; with the forging client
(:class:`tests.security.intruder.Forger`: UAV 1's predictions, seq and incarnation raised,
every state moved onto UAV 2) connected to the world's router; with a flood of ``--rate``
messages a second on UAV 1's prediction key from another process. Prints, per flight, the
missed ticks of each UAV, the forged/flood messages the UAVs rejected, and the steady-state
distance error. Asserts nothing (realtime runs depend on the machine's load).

Run: ``python bench/attack_realtime.py [--duration 60] [--speed 2] [--rate 20000] [--json]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.hosts import open_client  # noqa: E402
from agents.runner import run_single_process  # noqa: E402
from swarm_async.scenario import Scenario, load_scenario, parse_scenario, with_overrides  # noqa: E402
from tests.security.intruder import Forger  # noqa: E402
from transport.keys import prediction_key  # noqa: E402
from transport.zenoh_transport import consecutive_ports, free_tcp_port, loopback_endpoint  # noqa: E402

EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"


def scenario(duration: float, speed: float) -> Scenario:
    sc = with_overrides(load_scenario(EXAMPLE1), transport="zenoh", duration_s=duration,
                        clock="realtime", speed=speed)
    data = sc.model_dump(mode="json")
    for _ in range(50):
        base = free_tcp_port()
        try:
            consecutive_ports(base, len(sc.uav_ids) + 1)
        except Exception:
            continue
        data["transport"]["base_port"] = base
        return parse_scenario(data, "<attack>")
    raise RuntimeError("no free port range")


def figures(out: Path) -> dict[str, Any]:
    s = json.loads((out / "summary.json").read_text())
    return {
        "missed_ticks": {u: v["missed_ticks"] for u, v in s["uavs"].items()},
        "rejected": {u: v["messages"]["rejected"] for u, v in s["uavs"].items()},
        "steady_error_m": s["formation"]["max_distance_error_steady_m"],
    }


async def fly(sc: Scenario, out: Path, attack: str, rate: float) -> dict[str, Any]:
    run_id = f"attack-{attack}"
    task = asyncio.create_task(run_single_process(sc, out, EXAMPLE1, run_id=run_id))
    endpoint = loopback_endpoint(sc.transport.base_port)
    extra: dict[str, Any] = {}
    if attack == "forger":
        intruder = await open_client([endpoint], 30.0)
        forger = Forger(intruder)
        await forger.start()
        await task
        await intruder.close()
        extra = {"forged_published": forger.published}
    elif attack == "flood":
        proc = subprocess.Popen(
            [sys.executable, "-m", "tests.security.intruder", "flood", "--connect", endpoint,
             "--key", prediction_key(run_id, 1), "--seconds", str(sc.run.duration_s / sc.clock.speed + 30),
             "--rate", str(rate)], stdout=subprocess.PIPE, text=True, cwd=ROOT)
        await task
        proc.kill()
        proc.wait()
    else:
        await task
    return {**figures(out), **extra}


async def main_async(args: argparse.Namespace) -> dict[str, Any]:
    result: dict[str, Any] = {"duration_s": args.duration, "speed": args.speed, "rate": args.rate}
    with tempfile.TemporaryDirectory() as tmp:
        for attack in ("clean", "forger", "flood"):
            sc = scenario(args.duration, args.speed)
            result[attack] = await fly(sc, Path(tmp) / attack, attack, args.rate)
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated s")
    p.add_argument("--speed", type=float, default=2.0, help="realtime speed")
    p.add_argument("--rate", type=float, default=20000.0, help="flood messages a second")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    result = asyncio.run(main_async(args))
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"Example I, run --transport zenoh, realtime x{args.speed:g}, {args.duration:g} s")
    for attack in ("clean", "forger", "flood"):
        r = result[attack]
        print(f"{attack:7} missed ticks {r['missed_ticks']}, rejected {r['rejected']}, "
              f"steady-state error {r['steady_error_m']} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
