"""Command line: ``swarm-async validate | generate | run | launch | report | export | compare | sweep |
router | world | uav``.

Exit codes: 0 success, 2 bad input (scenario file, arguments), 1 run failure, 130 Ctrl-C
(the results folder is still complete up to the last simulated tick).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from swarm_async.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    parse_fault,
    with_overrides,
)

EXIT_BAD_INPUT = 2


def _trigger_list(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, help="scenario TOML file")
    p.add_argument("--out", type=Path, default=None, help="results folder (default runs/<name>-<time>)")
    p.add_argument("--seed", type=int, default=None, help="override run.seed")
    p.add_argument("--clock", choices=["lockstep", "realtime"], default=None)
    p.add_argument("--speed", type=float, default=None, help="realtime: simulated s per wall s")
    p.add_argument("--no-dashboard", action="store_true", help="plain progress lines")
    p.add_argument("--trigger", type=_trigger_list, default=None, help="e.g. E2,E4,E5")
    p.add_argument("--loss", type=float, default=None, help="Bernoulli loss on every link, [0, 1]")
    p.add_argument("--delay-ticks", type=int, default=None, help="delay on every link, ticks")
    p.add_argument("--burst-length", type=float, default=None,
                   help="with --loss: Gilbert-Elliott bursts of this mean length (messages) "
                        "at the same mean loss rate")
    p.add_argument("--duration", type=float, default=None, help="override run.duration_s, s")
    p.add_argument("--safety", choices=["hard", "soft"], default=None,
                   help="override safety.mode: hard constraints or the paper's penalties")
    p.add_argument("--mcap", nargs="?", const="", default=None, metavar="OUT",
                   help="at the end, export the results folder as MCAP (default RUN_DIR/run.mcap)")
    p.add_argument("--foxglove", nargs="?", const=8765, default=None, type=int, metavar="PORT",
                   help="stream the run live to Foxglove on ws://127.0.0.1:PORT (default 8765)")
    add_fault_option(p)
    _add_publish_option(p)


def add_fault_option(p: argparse.ArgumentParser) -> None:
    """``--fault "kind=kill,uav=3,at_s=40"`` (repeatable): appended to ``[[faults]]``."""
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help='a fault, e.g. "kind=kill,uav=3,at_s=40" or '
                        '"kind=partition,uavs=1+2,at_s=30,duration_s=10" (repeatable)')


def faults_of(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The ``--fault`` options as ``[[faults]]`` entries (ScenarioError when malformed)."""
    return [parse_fault(text) for text in getattr(args, "fault", None) or []]


def _add_publish_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--publish", choices=["every_tick", "on_event"], default=None,
                   help="override network.publish: a prediction every tick, or only when it "
                        "changed (plus heartbeats)")


def add_generate_arguments(p: argparse.ArgumentParser) -> None:
    """``swarm-async generate --seed S [--n-min A --n-max B] [--formation K] [--arcs A]
    [--obstacles K] [--out FILE]``."""
    p.add_argument("--seed", type=int, required=True, help="the draw's seed (also run.seed)")
    p.add_argument("--n-min", type=int, default=3, help="fewest UAVs (default 3)")
    p.add_argument("--n-max", type=int, default=50, help="most UAVs (default 50)")
    p.add_argument("--formation", default=None,
                   help="only this kind: v, arrowhead, line_abreast, column, block, ring, tree")
    p.add_argument("--arcs", type=int, default=None, help="arcs on the path (default 1-3 drawn)")
    p.add_argument("--obstacles", type=int, default=None,
                   help="obstacles (default 0-3 drawn, as many as the path has room for)")
    p.add_argument("--out", type=Path, default=None, help="TOML file to write (default: stdout)")


def generate_command(args: argparse.Namespace) -> int:
    """Write the drawn scenario's TOML (``swarm-async run FILE`` replays it exactly)."""
    from swarm_async.scenario_gen import GeneratorError, generated_toml

    options = {"n_min": args.n_min, "n_max": args.n_max, "formation": args.formation,
               "arcs": args.arcs, "obstacles": args.obstacles}
    try:
        text = generated_toml(args.seed, **{k: v for k, v in options.items() if v is not None})
    except GeneratorError as exc:
        print(f"error: generate: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text, encoding="utf-8")
        print(f"written: {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarm-async", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    v = sub.add_parser("validate", help="check a scenario file")
    v.add_argument("scenario", type=Path)
    r = sub.add_parser("run", help="run a scenario in one process")
    _add_run_options(r)
    r.add_argument("--transport", choices=["memory", "zenoh"], default=None)
    la = sub.add_parser("launch", help="run with the world and every UAV in its own process")
    _add_run_options(la)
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
    _add_publish_option(c)
    ex = sub.add_parser("export", help="a results folder as one MCAP file (Foxglove)")
    ex.add_argument("run_dir", type=Path)
    ex.add_argument("--mcap", nargs="?", const="", default="", metavar="OUT",
                    help="MCAP file to write (default RUN_DIR/run.mcap)")
    add_generate_arguments(sub.add_parser(
        "generate", help="draw a scenario (formation, path, starts, obstacles) from a seed"))
    sw = sub.add_parser("sweep", help="survival over a grid of loss rates and delays")
    from agents.sweep import add_arguments

    add_arguments(sw)
    from agents import hosts

    la.add_argument("--ids-per-process", type=int, default=None, metavar="M",
                    help="UAV agents per process (default: one UAV process per CPU, a UAV "
                         "that a kill/pause/restart fault names in its own)")
    hosts.add_router_arguments(sub.add_parser("router", help="a Zenoh router for runs over several hosts"))
    wo = sub.add_parser("world", help="the world of a run over several hosts")
    _add_run_options(wo)
    hosts.add_host_arguments(wo, world=True)
    ua = sub.add_parser("uav", help="UAV agents of a run over several hosts")
    _add_run_options(ua)
    hosts.add_host_arguments(ua, world=False)
    return parser


def _load(args: argparse.Namespace, transport: str | None = None) -> Scenario:
    scenario = load_scenario(args.scenario)
    return with_overrides(
        scenario,
        seed=args.seed,
        trigger=args.trigger,
        loss=args.loss,
        delay_ticks=args.delay_ticks,
        transport=transport,
        clock=args.clock,
        speed=args.speed,
        duration_s=args.duration,
        burst_length=args.burst_length,
        safety_mode=args.safety,
        faults=faults_of(args),
        publish=args.publish,
    )


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "validate":
            scenario = load_scenario(args.scenario)
            print(f"OK: {args.scenario}: {scenario.summary_line()}")
            return 0
        if getattr(args, "mcap", None) is not None or getattr(args, "foxglove", None) is not None:
            from swarm_async.export import VizUnavailable, require_foxglove

            try:
                require_foxglove()
            except VizUnavailable as exc:
                print(f"error: {exc}", file=sys.stderr)
                return EXIT_BAD_INPUT
            if getattr(args, "foxglove", None):
                import socket

                with socket.socket() as probe:
                    try:
                        probe.bind(("127.0.0.1", args.foxglove))
                    except OSError as exc:
                        print(f"error: --foxglove: cannot listen on 127.0.0.1:{args.foxglove}: "
                              f"{exc.strerror or exc}", file=sys.stderr)
                        return EXIT_BAD_INPUT
        if args.command == "export":
            from swarm_async.export.mcap_export import ExportError, export_after_run

            try:
                export_after_run(args.run_dir, args.mcap)
            except ExportError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return EXIT_BAD_INPUT
            return 0
        if args.command == "run":
            from agents.runner import run_command

            return run_command(_load(args, args.transport), args)
        if args.command == "launch":
            from agents.launcher import launch_command

            return launch_command(_load(args, "zenoh"), args)
        if args.command in ("router", "world", "uav"):
            from agents import hosts

            if args.command == "router":
                return hosts.router_command(args)
            if args.command == "world":
                return hosts.world_command(_load(args, "zenoh"), args)
            return hosts.uav_command(_load(args, "zenoh"), args)
        if args.command == "report":
            from swarm_async.report import ReportError, write_report

            try:
                result = write_report(args.run_dir)
            except ReportError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return EXIT_BAD_INPUT
            print(f"report: {result.markdown} ({len(result.figures)} figures)")
            for w in result.warnings:
                print(f"warning: {w}")
            return 0
        if args.command == "compare":
            from agents.compare import compare_command

            return compare_command(args)
        if args.command == "generate":
            return generate_command(args)
        if args.command == "sweep":
            from agents.sweep import sweep_command

            return sweep_command(args)
    except ScenarioError as exc:
        print(exc.render(), file=sys.stderr)
        return EXIT_BAD_INPUT
    parser.error(f"unknown command {args.command}")
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
