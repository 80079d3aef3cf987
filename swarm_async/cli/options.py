"""The command line's options: what each command adds to its parser, and the parsing of
option values that are more than a number (``--fault`` specs, ``--ids`` sets, sweep grids).

Front layer: imports nothing of ``agents/`` (building the parser loads no agent code)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from swarm_async.deployment import DEFAULT_ROUTER_LISTEN, DEFAULT_STARTUP_TIMEOUT_S, parse_ids
from swarm_async.scenario import ScenarioError, fault_problems
from swarm_async.shards import BACKENDS, WHOLE, Shard, parse_shard

__all__ = [
    "add_fault_option",
    "add_generate_arguments",
    "add_host_arguments",
    "add_publish_option",
    "add_router_arguments",
    "add_run_options",
    "add_sweep_arguments",
    "add_sweep_merge_arguments",
    "faults_of",
    "parse_fault",
]


def _trigger_list(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options of every command that flies one scenario (run, launch, world, uav)."""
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
    add_publish_option(p)


def add_fault_option(p: argparse.ArgumentParser) -> None:
    """``--fault "kind=kill,uav=3,at_s=40"`` (repeatable): appended to ``[[faults]]``."""
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help='a fault, e.g. "kind=kill,uav=3,at_s=40" or '
                        '"kind=partition,uavs=1+2,at_s=30,duration_s=10" (repeatable)')


def faults_of(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The ``--fault`` options as ``[[faults]]`` entries (ScenarioError when malformed)."""
    return [parse_fault(text) for text in getattr(args, "fault", None) or []]


def add_publish_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--publish", choices=["every_tick", "on_event"], default=None,
                   help="override network.publish: a prediction every tick, or only when it "
                        "changed (plus heartbeats)")


def _fault_value(text: str) -> Any:
    """One ``--fault`` value: ``[1 2]``/``1+2`` lists of ints, else an int, a float or text."""
    text = text.strip()
    if text.startswith("[") and text.endswith("]"):
        return [_fault_value(x) for x in text[1:-1].replace(",", " ").split()]
    if "+" in text.lstrip("+-"):
        return [_fault_value(x) for x in text.split("+")]
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_fault(text: str) -> dict[str, Any]:
    """``--fault "kind=partition,uavs=1+2,at_s=30,duration_s=10"`` as a ``[[faults]]``
    entry, checked against the fault models; raises :class:`ScenarioError` naming the
    option and the problem (a list is written ``1+2`` or ``[1 2]``)."""
    where = Path("<command line>")
    shown = text if text.isprintable() else repr(text)
    parts, depth, current = [], 0, ""
    for ch in text:
        depth += {"[": 1, "]": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += ch
    parts.append(current)
    entry: dict[str, Any] = {}
    for part in parts:
        key, eq, value = part.partition("=")
        key = key.strip()
        if not eq or not key or not value.strip():
            raise ScenarioError(where, [f"--fault {shown}: {part.strip()!r} is not key=value"])
        if key in entry:
            raise ScenarioError(where, [f"--fault {shown}: {key} given twice"])
        entry[key] = _fault_value(value)
        if key == "uavs" and not isinstance(entry[key], list):
            entry[key] = [entry[key]]  # uavs=1: a side of one
    if "kind" not in entry:
        raise ScenarioError(where, [f"--fault {shown}: no kind= (kill, restart, pause, "
                                    "partition, stall, clock_skew)"])
    problems = fault_problems(entry)
    if problems:
        raise ScenarioError(where, [f"--fault {shown}: {p}" for p in problems])
    return entry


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


# --------------------------------------------------------------------------- several hosts


def _ids_arg(text: str) -> list[int]:
    try:
        return parse_ids(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_router_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help=f"Zenoh endpoint to listen on, repeatable (default {DEFAULT_ROUTER_LISTEN})")


def add_host_arguments(p: argparse.ArgumentParser, *, world: bool) -> None:
    """The options ``world`` and ``uav`` add to the scenario's run options."""
    p.add_argument("--connect", action="append", required=True, metavar="ENDPOINT",
                   help="the router's Zenoh endpoint, e.g. tcp/10.0.0.1:7447 (repeatable)")
    p.add_argument("--startup-timeout", type=float, default=DEFAULT_STARTUP_TIMEOUT_S,
                   metavar="S", help="wait at most S seconds for every UAV (world) or for the "
                                     "world (uav); default %(default)s")
    if world:
        p.add_argument("--allow-missing", action="store_true",
                       help="fly on when the startup timeout passes with UAVs missing (default: "
                            "exit 1 naming them and the joins refused)")
    else:
        p.add_argument("--ids", type=_ids_arg, required=True,
                       help="UAV ids flown by this process, e.g. 1,2,5-9")
        p.add_argument("--run-id", default=None,
                       help="the run to join (default: the one run of this scenario found)")


def add_security_options(p: argparse.ArgumentParser, *, run_key: bool = True) -> None:
    """``--zenoh-config`` (every command on Zenoh) and, with ``run_key``, the authenticated
    messages' ``--run-key-file`` and ``--no-auth`` (docs/security.md)."""
    p.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE",
                   help="a Zenoh JSON5 configuration (TLS, logins, access control) the "
                        "project's settings (mode, endpoints, scouting off) are applied on")
    if run_key:
        p.add_argument("--run-key-file", type=Path, default=None, metavar="FILE",
                       help="the run key (64 hex digits, mode 0600; created if missing, "
                            "except by uav); default: SWARM_RUN_KEY, else run and launch "
                            "make one")
        p.add_argument("--no-auth", action="store_true",
                       help="do not authenticate messages (a trusted network only)")


# --------------------------------------------------------------------------- sweep


def _modes(text: str) -> list[str]:
    modes = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in modes if m not in ("hard", "soft")]
    if bad or not modes:
        raise argparse.ArgumentTypeError(f"--safety takes hard, soft or hard,soft; got {text!r}")
    return modes


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def _n_range(text: str) -> tuple[int, int]:
    low, _, high = text.partition("-")
    try:
        n_min, n_max = int(low), int(high or low)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--n-range takes MIN-MAX (UAVs), e.g. 3-20; got {text!r}") from None
    return n_min, n_max


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``swarm-async sweep``."""
    p.add_argument("scenario", type=Path, nargs="?", default=None,
                   help="scenario TOML file (not with --random-scenario)")
    p.add_argument("--random-scenario", action="store_true",
                   help="each seed flies its own scenario drawn by `swarm-async generate --seed S` "
                        "(swarm_async/scenario_gen.py)")
    p.add_argument("--n-range", type=_n_range, default=(3, 20), metavar="MIN-MAX",
                   help="with --random-scenario: UAVs per drawn scenario (default 3-20)")
    p.add_argument("--formation", default=None,
                   help="with --random-scenario: only this formation kind (v, arrowhead, "
                        "line_abreast, column, block, ring, tree)")
    p.add_argument("--arcs", type=int, default=None,
                   help="with --random-scenario: arcs per path (default 1-3 drawn)")
    p.add_argument("--obstacles", type=int, default=None,
                   help="with --random-scenario: obstacles per scenario (default 0-3 drawn)")
    p.add_argument("--loss", type=_floats, default=[0.0, 0.1, 0.3, 0.5],
                   help="loss rates on every link, comma-separated (default 0,0.1,0.3,0.5)")
    p.add_argument("--delay-ticks", type=_ints, default=[0, 2, 4],
                   help="delays on every link in ticks, comma-separated (default 0,2,4)")
    p.add_argument("--burst-length", type=float, default=None,
                   help="Gilbert-Elliott bursts of this mean length (messages) instead of "
                        "independent loss")
    p.add_argument("--publish", choices=["every_tick", "on_event"], default=None,
                   help="override network.publish")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--duration", type=float, default=None, help="override run.duration_s, s")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--safety", type=_modes, default=None,
                   help="safety modes to fly side by side, e.g. hard,soft (default: the scenario's)")
    p.add_argument("--random-obstacles", type=int, default=None, metavar="K",
                   help="replace the scenario's obstacles, in each run, by K obstacles drawn "
                        "from that run's seed along the virtual trajectory")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: one per core)")
    p.add_argument("--partition-s", type=_floats, default=None,
                   help="a grid dimension: partition lengths, s, comma-separated (0: none), "
                        "of --partition-uavs from the rest at --partition-at-s")
    p.add_argument("--partition-uavs", type=_ints, default=None,
                   help="the cut-off side of --partition-s (default: the lowest UAV id)")
    p.add_argument("--partition-at-s", type=float, default=30.0,
                   help="when each --partition-s partition starts, s (default 30)")
    p.add_argument("--range-m", type=_floats, default=None,
                   help="a grid dimension: [network.radio] hard ranges, m, comma-separated "
                        "(a radio with its defaults when the scenario has none)")
    p.add_argument("--wind-mps", type=_floats, default=None,
                   help="a grid dimension: [world.wind] steady wind speeds, m/s, "
                        "comma-separated (the scenario's direction and turbulence, else still air)")
    p.add_argument("--transport", choices=["memory", "zenoh"], default="memory",
                   help="each run in one process on the in-memory bus (default) or over real "
                        "Zenoh sessions on loopback (lockstep: the same log)")
    p.add_argument("--backend", choices=BACKENDS, default="processes",
                   help="where the runs fly: worker processes on this machine (default) or "
                        "Ray tasks (extra 'ray'; a local cluster of --jobs CPUs, or the one at "
                        "--ray-address / RAY_ADDRESS)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="--backend ray: the Ray cluster to run on (default: RAY_ADDRESS, "
                        "else a local one)")
    p.add_argument("--shard", type=_shard, default=WHOLE, metavar="I/N",
                   help="fly only the I-th of N deterministic slices of the grid (join the "
                        "slices' folders with `swarm-async sweep-merge`)")
    p.add_argument("--resume", action="store_true",
                   help="finish the sweep recorded in --out: fly only the runs it has no row of")
    add_fault_option(p)


def _shard(text: str) -> Shard:
    """``--shard I/N``."""
    try:
        return parse_shard(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_sweep_merge_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``swarm-async sweep-merge``."""
    p.add_argument("folders", type=Path, nargs="+", metavar="DIR",
                   help="the folders of every shard of one sweep (--shard I/N for I = 1..N)")
    p.add_argument("--out", type=Path, required=True, help="the folder of the joined sweep")
    p.add_argument("--partial", action="store_true",
                   help="join what the folders hold so far (shards missing or interrupted): "
                        "the result is marked incomplete and `sweep --resume` on --out "
                        "finishes it")


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def add_variant_options(p: argparse.ArgumentParser) -> None:
    """``--solver pso,sqp`` and ``--controller vtg_dmpc,consensus_pd``: the command once per
    variant on the same seeds, side by side (agents/variants.py)."""
    p.add_argument("--solver", type=_names, default=None, metavar="NAMES",
                   help="[mpc] solver of each variant, comma-separated (pso, sqp): flown side "
                        "by side on the same seeds, each in OUT/<variant>")
    p.add_argument("--controller", type=_names, default=None, metavar="NAMES",
                   help="[controller] kind of each variant, comma-separated (e.g. "
                        "vtg_dmpc,consensus_pd): flown side by side on the same seeds")
