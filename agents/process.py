"""Entry point of one child process of ``swarm-async launch``: the world or one UAV.

    python -m agents.process world --scenario S.json --run-id R --out DIR --listen E --connect E...
    python -m agents.process uav --id 2 --scenario S.json --run-id R --listen E --connect E...

The scenario is the launcher's validated JSON (CLI overrides applied). SIGINT/SIGTERM stop
the world cleanly (it keeps every simulated tick); a UAV just leaves.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
from pathlib import Path

from agents.fault_injector import agent_transport
from agents.recorder import Recorder
from agents.runner import impairment_policy
from agents.uav import UavAgent
from agents.world import World
from swarm_async.faults import FaultSchedule
from swarm_async.scenario import parse_scenario
from transport.impairments import ImpairedTransport
from transport.keys import world_key
from transport.zenoh_transport import ZenohTransport


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m agents.process")
    p.add_argument("role", choices=["world", "uav"])
    p.add_argument("--id", type=int, default=None)
    p.add_argument("--scenario", type=Path, required=True)
    p.add_argument("--scenario-file", type=Path, default=None)
    p.add_argument("--run-id", required=True)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--listen", action="append", default=[])
    p.add_argument("--connect", action="append", default=[])
    return p.parse_args(argv)


async def serve(args: argparse.Namespace) -> int:
    scenario = parse_scenario(json.loads(args.scenario.read_text()), args.scenario)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    transport = await ZenohTransport.open(listen=args.listen, connect=args.connect)
    async with transport:
        if args.role == "world":
            recorder = Recorder(args.out, scenario, args.scenario_file)
            world = World(
                scenario, transport, args.run_id, recorder, transport_name="zenoh",
                deployment="multi-process", settle_s=0.5, startup_timeout_s=60.0,
            )
            world.snapshot_key = world_key(args.run_id, "snapshot")
            loop.add_signal_handler(signal.SIGUSR1, world.set_paused, True)  # launcher's 'p'
            loop.add_signal_handler(signal.SIGUSR2, world.set_paused, False)
            task = asyncio.create_task(world.run())
            stopper = asyncio.create_task(stop.wait())
            done, _ = await asyncio.wait({task, stopper}, return_when=asyncio.FIRST_COMPLETED)
            if stopper in done:
                world.request_stop()
            summary = await task
            stopper.cancel()
            return 0 if summary["complete"] else 130
        impaired = agent_transport(transport, impairment_policy(scenario), args.id,
                                   FaultSchedule.of(scenario), args.run_id, close_inner=False)
        agent = UavAgent(scenario, args.id, impaired, args.run_id)
        task = asyncio.create_task(agent.run())
        stopper = asyncio.create_task(stop.wait())
        done, _ = await asyncio.wait({task, stopper}, return_when=asyncio.FIRST_COMPLETED)
        if task in done:
            stopper.cancel()
            task.result()
            return 0
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        return 0


def main(argv: list[str] | None = None) -> int:
    return asyncio.run(serve(parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
