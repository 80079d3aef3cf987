"""Entry point of one child process of ``swarm-async launch``: the world or some UAV agents.

    python -m agents.process world --scenario S.json --run-id R --out DIR --connect E
    python -m agents.process uav --ids 2,3 --scenario S.json --run-id R --connect E

The scenario is the launcher's validated JSON (CLI overrides applied); ``--connect`` is the
launcher's Zenoh router, to which every child is a client (as ``swarm-async world`` and
``swarm-async uav`` are on several hosts: the same code, :mod:`agents.hosts`). The run key,
when the run is authenticated, comes in the environment (:data:`transport.auth.RUN_KEY_ENV`);
``--zenoh-config`` is the launcher's Zenoh configuration file. SIGINT/SIGTERM
stop the world cleanly (it keeps every simulated tick); UAV agents just leave. Starting a
``uav`` child again for a UAV whose process died rejoins it (next incarnation).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path

from agents.hosts import (
    DEFAULT_STARTUP_TIMEOUT_S,
    EXIT_BAD_INPUT,
    WorldGone,
    open_client,
    parse_ids,
    serve_uavs,
    serve_world,
)
from agents.join import JoinError
from agents.wiring import stop_on_signals
from swarm_async.scenario import parse_scenario
from transport.auth import Signer, load_run_key
from transport.zenoh_transport import read_zenoh_config


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m agents.process")
    p.add_argument("role", choices=["world", "uav"])
    p.add_argument("--ids", type=parse_ids, default=None, help="uav: e.g. 1,2,5-9")
    p.add_argument("--id", type=int, default=None, help="uav: one id (same as --ids N)")
    p.add_argument("--scenario", type=Path, required=True)
    p.add_argument("--scenario-file", type=Path, default=None)
    p.add_argument("--run-id", required=True)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--startup-timeout", type=float, default=DEFAULT_STARTUP_TIMEOUT_S)
    p.add_argument("--zenoh-config", type=Path, default=None)
    args = p.parse_args(argv)
    if args.role == "uav" and args.ids is None:
        if args.id is None:
            p.error("uav needs --ids")
        args.ids = [args.id]
    return args


async def serve(args: argparse.Namespace) -> int:
    scenario = parse_scenario(json.loads(args.scenario.read_text()), args.scenario)
    stop = stop_on_signals()
    key = load_run_key()  # the launcher's, in the environment; none: not authenticated
    signer = Signer(key) if key is not None else None
    config = read_zenoh_config(args.zenoh_config) if args.zenoh_config else None
    session = await open_client(args.connect, args.startup_timeout, zenoh_config=config)
    async with session:
        if args.role == "world":
            summary = await serve_world(
                scenario, session, args.out, run_id=args.run_id,
                scenario_file=args.scenario_file, startup_timeout_s=args.startup_timeout,
                deployment="multi-process", stop=stop, signer=signer,
                launcher_faults=True,  # the launcher signals the UAV processes
            )
            return 0 if summary.complete else 130
        try:
            await serve_uavs(scenario, args.ids, session, run_id=args.run_id,
                             startup_timeout_s=args.startup_timeout, stop=stop, signer=signer)
        except JoinError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return EXIT_BAD_INPUT
        except WorldGone as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 1
        return 0


def main(argv: list[str] | None = None) -> int:
    return asyncio.run(serve(parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
