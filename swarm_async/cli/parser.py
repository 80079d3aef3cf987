"""``swarm-async``'s argument parser: one sub-command per job, options from
:mod:`swarm_async.cli.options`. Building it loads no agent code."""

from __future__ import annotations

import argparse
from pathlib import Path

from swarm_async.cli.options import (
    add_generate_arguments,
    add_host_arguments,
    add_publish_option,
    add_router_arguments,
    add_run_options,
    add_security_options,
    add_sweep_arguments,
    add_sweep_merge_arguments,
    add_variant_options,
)

DESCRIPTION = """Command line: ``swarm-async validate | generate | run | launch | report | export | compare | sweep |
sweep-merge | router | world | uav``.

Exit codes: 0 success, 2 bad input (scenario file, arguments), 1 run failure, 130 Ctrl-C
(the results folder is still complete up to the last simulated tick).
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarm-async", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    v = sub.add_parser("validate", help="check a scenario file")
    v.add_argument("scenario", type=Path)
    r = sub.add_parser("run", help="run a scenario in one process")
    add_run_options(r)
    add_security_options(r)
    r.add_argument("--transport", choices=["memory", "zenoh"], default=None)
    la = sub.add_parser("launch", help="run with the world and every UAV in its own process")
    add_run_options(la)
    add_security_options(la)
    rep = sub.add_parser("report", help="figures and report.md from a results folder")
    rep.add_argument("run_dir", type=Path)
    c = sub.add_parser("compare", help="event-triggered vs time-triggered over seeds")
    c.add_argument("scenario", type=Path)
    c.add_argument("--seeds", type=int, default=5)
    c.add_argument("--first-seed", type=int, default=1)
    c.add_argument("--out", type=Path, default=None)
    c.add_argument("--duration", type=float, default=None)
    c.add_argument("--safety", choices=["hard", "soft"], default=None,
                   help="override safety.mode for both arms")
    c.add_argument("--jobs", type=int, default=1,
                   help="worker processes flying the runs (default 1; the result does not "
                        "depend on it)")
    add_publish_option(c)
    add_variant_options(c)
    ex = sub.add_parser("export", help="a results folder as one MCAP file (Foxglove)")
    ex.add_argument("run_dir", type=Path)
    ex.add_argument("--mcap", nargs="?", const="", default="", metavar="OUT",
                    help="MCAP file to write (default RUN_DIR/run.mcap)")
    add_generate_arguments(sub.add_parser(
        "generate", help="draw a scenario (formation, path, starts, obstacles) from a seed"))
    sw = sub.add_parser("sweep", help="survival over a grid of loss rates and delays")
    add_sweep_arguments(sw)
    add_variant_options(sw)
    add_sweep_merge_arguments(sub.add_parser(
        "sweep-merge", help="join the folders of a sweep's shards (--shard I/N) into one"))
    la.add_argument("--ids-per-process", type=int, default=None, metavar="M",
                    help="UAV agents per process (default: one UAV process per CPU, a UAV "
                         "that a kill/pause/restart fault names in its own)")
    ro = sub.add_parser("router", help="a Zenoh router for runs over several hosts")
    add_router_arguments(ro)
    add_security_options(ro, run_key=False)
    wo = sub.add_parser("world", help="the world of a run over several hosts")
    add_run_options(wo)
    add_host_arguments(wo, world=True)
    add_security_options(wo)
    ua = sub.add_parser("uav", help="UAV agents of a run over several hosts")
    add_run_options(ua)
    add_host_arguments(ua, world=False)
    add_security_options(ua)
    return parser
