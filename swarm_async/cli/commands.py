"""``swarm-async``'s commands: parse the arguments, load the scenario with the command
line's overrides, build the view, and hand each command to the layer that runs it.

The front layer: the one place (with ``swarm_async/api.py``) that imports ``agents/``,
``transport/`` and the view; each such import is inside the command that needs it, so
``validate`` loads no agent code."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_async.cli.options import faults_of
from swarm_async.cli.parser import build_parser
from swarm_async.scenario import Scenario, ScenarioError, load_scenario, with_overrides

if TYPE_CHECKING:
    from swarm_async.view.run_view import ViewOptions

__all__ = ["EXIT_BAD_INPUT", "main"]

EXIT_BAD_INPUT = 2


def _view(args: argparse.Namespace) -> ViewOptions:
    """The view the command line asks for (dashboard on a terminal, progress lines, live
    Foxglove stream)."""
    from swarm_async.view.run_view import ViewOptions

    return ViewOptions.of_args(args)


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


def _checked(scenario: Scenario, file: Path) -> Scenario:
    """``scenario`` once its controller and solver are known here (ScenarioError naming
    ``controller.kind``/``mpc.solver`` and what is registered otherwise)."""
    from swarm_async.controllers import check_controller

    check_controller(scenario, file)
    return scenario


def _load(args: argparse.Namespace, transport: str | None = None) -> Scenario:
    scenario = _checked(load_scenario(args.scenario), args.scenario)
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


def _side_by_side(args: argparse.Namespace, command: str,
                  run_one: Callable[[argparse.Namespace], int]) -> int:
    """``compare``/``sweep`` with ``--solver``/``--controller``: once per variant, side by side."""
    from agents.variants import variants_command

    def check(patch: dict[str, Any]) -> None:
        if args.scenario is not None:
            _checked(load_scenario(args.scenario).with_patch(patch), args.scenario)

    try:
        return variants_command(args, command, run_one, check)
    except ValueError as exc:  # a variant named twice
        print(f"error: --solver/--controller: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def main(argv: list[str] | None = None) -> int:
    """``swarm-async ARGS``: parse, dispatch to the command, return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "validate":
            scenario = _checked(load_scenario(args.scenario), args.scenario)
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

            return run_command(_load(args, args.transport), args, _view(args))
        if args.command == "launch":
            from agents.launcher import launch_command

            return launch_command(_load(args, "zenoh"), args, _view(args))
        if args.command in ("router", "world", "uav"):
            from agents import hosts

            if args.command == "router":
                return hosts.router_command(args)
            if args.command == "world":
                return hosts.world_command(_load(args, "zenoh"), args, _view(args))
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

            if args.solver or args.controller:
                return _side_by_side(args, "compare", compare_command)
            _checked(load_scenario(args.scenario), args.scenario)
            return compare_command(args)
        if args.command == "generate":
            return generate_command(args)
        if args.command == "sweep":
            from agents.sweep import sweep_command

            faults = faults_of(args)
            if args.solver or args.controller:
                return _side_by_side(args, "sweep", lambda one: sweep_command(one, faults))
            if args.scenario is not None:
                _checked(load_scenario(args.scenario), args.scenario)
            return sweep_command(args, faults)
        if args.command == "sweep-merge":
            from agents.sweep import merge_command

            return merge_command(args)
    except ScenarioError as exc:
        print(exc.render(), file=sys.stderr)
        return EXIT_BAD_INPUT
    parser.error(f"unknown command {args.command}")
    return EXIT_BAD_INPUT
