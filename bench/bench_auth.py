"""The cost of authenticated messages (transport/auth.py), per message and per UAV-tick.

Three measurements, each with and without authentication in the same invocation:

* ``seal_us`` / ``check_us``: one message sealed / checked (size, tag, freshness, rate), for
  the payload sizes this run's messages have (median over ``--repeats`` of each size);
* ``memory``: a block of ``--n`` UAVs in memory, lockstep, ``--duration`` simulated s, flown
  ``--runs`` times alternately with and without authentication (``run_single_process(...,
  authenticate=True)`` seals and checks on the memory bus too): CPU of the event-loop
  thread (where every seal and check runs) and of the whole process, per UAV-tick;
* ``zenoh``: the same over Zenoh sessions on loopback (the default, authenticated, against
  ``--no-auth``), wall time per UAV-tick (Zenoh's own threads make CPU figures meaningless
  per thread; the machine's load moves these most).

Reports ratios (authenticated / plain) measured in this run and the extra us per UAV-tick.
Asserts nothing. Run: ``python bench/bench_auth.py [--json] [--n 16] [--duration 10]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.runner import run_single_process  # noqa: E402
from swarm_async.formations import block_data  # noqa: E402
from swarm_async.scenario import Scenario, parse_scenario  # noqa: E402
from transport.auth import AuthenticatedTransport, RunKey, Signer  # noqa: E402
from transport.keys import prediction_key  # noqa: E402
from transport.memory import MemoryBus, MemoryTransport  # noqa: E402


def block(n: int, duration: float, transport: str) -> Scenario:
    data = block_data(n)
    data["run"]["duration_s"] = duration
    data["transport"] = {**data.get("transport", {}), "kind": transport}
    data.setdefault("clock", {})["mode"] = "lockstep"
    return parse_scenario(data, f"<block {n}>")


def per_message_us(sizes: list[int], repeats: int) -> dict[str, float]:
    """Median us to seal and to check one message of each size (then their mean)."""
    signer = Signer(RunKey.generate())
    checker = AuthenticatedTransport(MemoryTransport(MemoryBus()), signer)
    key = prediction_key("bench", 1)
    seal, check = [], []
    for size in sizes:
        payload = bytes(size)
        sealed = [signer.seal(key, payload, tick) for tick in range(repeats)]
        t0 = time.perf_counter()
        for tick in range(repeats):
            signer.seal(key, payload, tick)
        seal.append((time.perf_counter() - t0) / repeats * 1e6)
        seen: dict[str, Any] = {}
        t0 = time.perf_counter()
        for tick, data in enumerate(sealed):
            checker.check(key, data, tick, seen)
        check.append((time.perf_counter() - t0) / repeats * 1e6)
    assert not checker.rejected, checker.rejected  # every one passed every check
    return {"seal_us": round(statistics.mean(seal), 2), "check_us": round(statistics.mean(check), 2)}


def fly(sc: Scenario, authenticate: bool) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        wall0, loop0, cpu0 = time.perf_counter(), time.thread_time(), time.process_time()
        outcome = asyncio.run(run_single_process(sc, Path(tmp) / "run", authenticate=authenticate))
        wall, loop, cpu = (time.perf_counter() - wall0, time.thread_time() - loop0,
                           time.process_time() - cpu0)
        traffic = json.loads((Path(tmp) / "run" / "summary.json").read_text())["uavs"]
    assert outcome.summary.complete
    uav_ticks = sc.run.ticks * len(sc.uav_ids)
    sizes = [round(u["traffic"]["prediction_bytes_sent"] / max(1, u["traffic"]["predictions_sent"]))
             for u in traffic.values()]
    return {"wall_us": wall / uav_ticks * 1e6, "loop_cpu_us": loop / uav_ticks * 1e6,
            "process_cpu_us": cpu / uav_ticks * 1e6, "prediction_bytes": statistics.median(sizes)}


def compare(sc: Scenario, runs: int, zenoh: bool) -> dict[str, Any]:
    """``runs`` flights each way, alternating; medians and ratios."""
    on: list[dict[str, float]] = []
    off: list[dict[str, float]] = []
    for _ in range(runs):
        on.append(fly(sc, True))
        off.append(fly(sc, False))
    out: dict[str, Any] = {}
    for name in ("wall_us", "loop_cpu_us", "process_cpu_us"):
        a = statistics.median(r[name] for r in on)
        b = statistics.median(r[name] for r in off)
        out[name] = {"auth": round(a, 1), "plain": round(b, 1), "extra": round(a - b, 1),
                     "ratio": round(a / b, 3)}
    if zenoh:  # per-thread CPU is not the run's over Zenoh (its own threads)
        out = {"wall_us": out["wall_us"]}
    out["prediction_bytes"] = on[0]["prediction_bytes"]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=16, help="UAVs in the block")
    p.add_argument("--duration", type=float, default=10.0, help="simulated s per flight")
    p.add_argument("--runs", type=int, default=3, help="flights each way")
    p.add_argument("--repeats", type=int, default=20000, help="messages per size (per message)")
    p.add_argument("--no-zenoh", action="store_true", help="skip the flights over Zenoh")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    memory = compare(block(args.n, args.duration, "memory"), args.runs, zenoh=False)
    size = int(memory["prediction_bytes"])
    result: dict[str, Any] = {
        "n": args.n, "duration_s": args.duration, "runs": args.runs,
        "python": platform.python_version(),
        "per_message": {**per_message_us([200, size, 4 * size], args.repeats),
                        "sizes_bytes": [200, size, 4 * size]},
        "memory": memory,
    }
    if not args.no_zenoh:
        result["zenoh"] = compare(block(args.n, args.duration, "zenoh"), args.runs, zenoh=True)
    if args.json:
        print(json.dumps(result))
        return 0
    pm = result["per_message"]
    print(f"block of {args.n} UAVs, lockstep, {args.duration:g} s, {args.runs} flights each way")
    print(f"per message ({pm['sizes_bytes']} bytes): seal {pm['seal_us']} us, check "
          f"{pm['check_us']} us")
    for where in ("memory", "zenoh"):
        if where not in result:
            continue
        for name, r in result[where].items():
            if isinstance(r, dict):
                print(f"{where:6} {name:15} auth {r['auth']:8} plain {r['plain']:8} us per "
                      f"UAV-tick: +{r['extra']} us, ratio {r['ratio']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
