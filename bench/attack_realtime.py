"""The issue-24 attack in realtime: missed ticks and steady-state error with and without an
intruder, as the issue measured them (Paper Example I, ``run --transport zenoh``, realtime
clock at speed 2).

Flies the run once per flight of ``--flights``, in this order: ``clean``; ``forger``, the
forging client (:class:`tests.security.intruder.Forger`: UAV 1's predictions, seq and
incarnation raised, every state moved onto UAV 2) connected to the world's router;
``unsubscribed``, the baseline of a flood: the highest ``--rates`` on a key nobody
subscribes to (what the flooder process and the router cost the run on this machine, which
no receiver can change); ``flood``, one flight per rate of ``--rates`` on UAV 1's prediction
key from another process (zeros: dropped at the version byte); ``envelope``, the highest
rate of well-formed envelopes under another key (each costs every receiver one MAC).
Prints, per flight, the missed ticks of each UAV, the messages the UAVs rejected, the
steady-state distance error and the load average before and after. Asserts nothing
(realtime runs depend on the machine's load).

Run: ``python bench/attack_realtime.py [--duration 60] [--speed 2] [--rates 10000,20000]
[--flights clean,forger,unsubscribed,flood,envelope] [--json]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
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


FLIGHTS = ("clean", "forger", "unsubscribed", "flood", "envelope")


def flight_names(kinds: list[str], rates: list[float]) -> list[tuple[str, str, float]]:
    """``(name, kind, rate)`` of each flight: one per flood rate for ``flood``; the
    ``unsubscribed`` baseline and the ``envelope`` flood at the highest rate."""
    out: list[tuple[str, str, float]] = []
    for kind in kinds:
        if kind == "flood":
            out += [(f"flood-{r:g}", kind, r) for r in rates]
        elif kind in ("unsubscribed", "envelope"):
            out.append((f"{kind}-{max(rates):g}", kind, max(rates)))
        else:
            out.append((kind, kind, 0.0))
    return out


async def fly(sc: Scenario, out: Path, attack: str, rate: float) -> dict[str, Any]:
    run_id = f"attack-{attack}"
    load_before = os.getloadavg()[0]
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
    elif attack in ("flood", "unsubscribed", "envelope"):
        # unsubscribed: the same flood on a key no participant subscribes to (UAV 99's):
        # the router takes every message and forwards none -- what is left is the CPU the
        # flooder and the router take from the run on this machine, not the receivers' cost
        victim = 99 if attack == "unsubscribed" else 1
        proc = subprocess.Popen(
            [sys.executable, "-m", "tests.security.intruder", "flood", "--connect", endpoint,
             "--key", prediction_key(run_id, victim),
             "--seconds", str(sc.run.duration_s / sc.clock.speed + 30), "--rate", str(rate),
             *(["--envelope"] if attack == "envelope" else [])],
            stdout=subprocess.PIPE, text=True, cwd=ROOT)
        await task
        proc.kill()
        proc.wait()
    else:
        await task
    return {**figures(out), **extra, "load_average_1min": [round(load_before, 2),
                                                           round(os.getloadavg()[0], 2)]}


async def main_async(args: argparse.Namespace) -> dict[str, Any]:
    rates = [float(r) for r in args.rates.split(",")]
    kinds = args.flights.split(",")
    unknown = sorted(set(kinds) - set(FLIGHTS))
    if unknown:
        raise SystemExit(f"error: --flights: unknown {unknown} (choose from {FLIGHTS})")
    result: dict[str, Any] = {"duration_s": args.duration, "speed": args.speed,
                              "rates": rates, "flights": []}
    with tempfile.TemporaryDirectory() as tmp:
        for name, kind, rate in flight_names(kinds, rates):
            sc = scenario(args.duration, args.speed)
            result[name] = await fly(sc, Path(tmp) / name, kind, rate)
            result["flights"].append(name)
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated s")
    p.add_argument("--speed", type=float, default=2.0, help="realtime speed")
    p.add_argument("--rates", default="10000,20000",
                   help="flood messages a second, comma-separated (one flood flight each)")
    p.add_argument("--flights", default=",".join(FLIGHTS),
                   help=f"comma-separated, in order, from {','.join(FLIGHTS)}")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    result = asyncio.run(main_async(args))
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"Example I, run --transport zenoh, realtime x{args.speed:g}, {args.duration:g} s; "
          f"python {platform.python_version()}, {os.cpu_count()} CPUs")
    for name in result["flights"]:
        r = result[name]
        print(f"{name:14} missed ticks {r['missed_ticks']}, rejected {r['rejected']}, "
              f"steady-state error {r['steady_error_m']} m, load average "
              f"{r['load_average_1min'][0]} -> {r['load_average_1min'][1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
