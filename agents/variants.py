"""Side by side: the same sweep or comparison for several solvers or controllers, on the same
seeds (``swarm-async sweep --solver pso,sqp``, ``--controller vtg_dmpc,consensus_pd``).

Each variant is the scenario with ``[mpc] solver`` and/or ``[controller] kind`` replaced; it
is flown whole, in a subfolder named for it, by the ordinary engine (agents/sweep.py,
agents/compare.py), so each variant's result is exactly what a single-variant command gives.
The side-by-side table (``side_by_side.md``/``.json`` in the parent folder) puts, per grid
cell, each variant's survival count and figures next to each other.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from swarm_async.formatting import number
from swarm_async.scenario import Scenario


def variants(scenario: Scenario, solvers: Sequence[str] | None = None,
             controllers: Sequence[str] | None = None) -> list[tuple[str, Scenario]]:
    """The (label, scenario) of every solver x controller asked for (the label names what
    was replaced: ``sqp``, ``consensus_pd``, ``consensus_pd-sqp``); the scenario itself,
    labelled by its solver, when neither is given."""
    return [(label or scenario.mpc.solver, scenario.with_patch(patch) if patch else scenario)
            for label, patch in variant_patches(solvers, controllers)]


def side_by_side(
    scenario: Scenario, out_dir: Path, flights: list[tuple[str, Scenario]],
    fly: Callable[[Scenario, Path], dict[str, Any]],
) -> dict[str, Any]:
    """Fly ``fly(variant, out_dir / label)`` for each variant; the results by label, also
    written to ``out_dir/side_by_side.json``."""
    results = {label: fly(variant, out_dir / label) for label, variant in flights}
    out_dir.mkdir(parents=True, exist_ok=True)
    combined = {"scenario": scenario.run.name, "variants": results}
    (out_dir / "side_by_side.json").write_text(json.dumps(combined, indent=2), encoding="utf-8")
    return combined


def render_sweeps(combined: dict[str, Any]) -> str:
    """Per grid cell, each variant's survival and figures (``side_by_side.md``)."""
    results: dict[str, dict[str, Any]] = combined["variants"]
    labels = list(results)
    first = results[labels[0]]
    lines = [
        f"# {combined['scenario']}: {' vs '.join(labels)} on the same seeds",
        "",
        f"Seeds {', '.join(map(str, first['seeds']))} per cell; loss {first['loss_model']}; a "
        "run survives when it completes, settles, keeps the separation, enters no obstacle and "
        "has one tracker at every tick (each variant's own sweep.md has the full table).",
        "",
        "| loss | delay ticks | variant | survived | settle time s (mean / worst) "
        "| steady max distance error m (mean / worst) | min separation m | solves per UAV |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for index, cell in enumerate(first["cells"]):
        for label in labels:
            c = results[label]["cells"][index]
            settle, steady = c["settle_time_s"], c["steady_max_distance_error_m"]
            lines.append(
                f"| {cell['loss']:g} | {cell['delay_ticks']} | {label} | "
                f"{c['survived']}/{c['runs']} | {number(settle['mean'])} / "
                f"{number(settle['worst'])} | {number(steady['mean'])} / "
                f"{number(steady['worst'])} | {number(c['min_separation_m'])} | "
                f"{c['solves_per_uav']:.0f} |")
    lines.append("")
    return "\n".join(lines)


def write_sweeps_markdown(combined: dict[str, Any], out_dir: Path) -> str:
    text = render_sweeps(combined)
    (out_dir / "side_by_side.md").write_text(text, encoding="utf-8")
    return text


def render_compares(combined: dict[str, Any]) -> str:
    """Each variant's ``compare`` (event-triggered vs E1) on one row per arm."""
    from swarm_async.formatting import mean_std

    results: dict[str, dict[str, Any]] = combined["variants"]
    labels = list(results)
    first = results[labels[0]]
    lines = [
        f"# {combined['scenario']}: {' vs '.join(labels)}, event-triggered "
        f"{{{', '.join(first['event_trigger'])}}} and time-triggered E1, on the same seeds",
        "",
        f"Seeds: {', '.join(map(str, first['seeds']))} (mean ± standard deviation over seeds; "
        "each variant's own compare.md has the full table).",
        "",
        "| variant | scheme | total solves | settle time s | max distance error after settle m "
        "| steady max distance error m | min separation m | solve ratio event/time |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label in labels:
        r = results[label]
        for arm, name in (("event", "event-triggered"), ("time", "time-triggered (E1)")):
            row = r[arm]
            ratio = f"{r['ratio']:.3f} ± {r['ratio_std']:.3f}" if arm == "event" else ""
            lines.append(
                f"| {label} | {name} | {mean_std(row['solves_total'], 0)} | "
                f"{mean_std(row['settle_time_s'])} | "
                f"{mean_std(row['max_distance_error_after_settle_m'])} | "
                f"{mean_std(row['max_distance_error_steady_m'])} | "
                f"{mean_std(row['min_separation_m'])} | {ratio} |")
    lines.append("")
    return "\n".join(lines)


def variant_patches(solvers: Sequence[str] | None,
                    controllers: Sequence[str] | None) -> list[tuple[str, dict[str, Any]]]:
    """The (label, scenario patch) of each variant, labelled as :func:`variants` does."""
    kinds: list[str | None] = list(controllers) if controllers else [None]
    names: list[str | None] = list(solvers) if solvers else [None]
    out: list[tuple[str, dict[str, Any]]] = []
    for kind in kinds:
        for solver in names:
            patch: dict[str, Any] = {}
            if kind is not None:
                patch["controller"] = {"kind": kind}
            if solver is not None:
                patch["mpc"] = {"solver": solver}
            out.append(("-".join(n for n in (kind, solver) if n is not None), patch))
    labels = [label for label, _ in out]
    if len(set(labels)) != len(labels):
        raise ValueError(f"a solver or controller is given twice: {labels}")
    return out


def variants_command(args: argparse.Namespace, command: str,
                     run_one: Callable[[argparse.Namespace], int],
                     check: Callable[[dict[str, Any]], None]) -> int:
    """``swarm-async sweep|compare ... --solver A,B --controller C,D``: ``run_one`` once per
    variant (its scenario patched, its results in ``OUT/<variant>``), then the side-by-side
    table ``OUT/side_by_side.md``/``.json``. ``check(patch)`` refuses a bad variant before
    the first run (a ScenarioError naming the field)."""
    patches = variant_patches(args.solver, args.controller)
    for _, patch in patches:
        check(patch)
    name = Path(args.scenario).stem if getattr(args, "scenario", None) else "random"
    out_dir = args.out or Path("runs") / f"{command}-side-by-side-{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    results: dict[str, dict[str, Any]] = {}
    for label, patch in patches:
        one = copy.copy(args)
        one.variant_patch, one.out = patch, out_dir / label
        print(f"== {label}")
        code = run_one(one)
        if code != 0:
            return code
        results[label] = json.loads((out_dir / label / f"{command}.json").read_text("utf-8"))
    combined = {"scenario": name, "variants": results}
    (out_dir / "side_by_side.json").write_text(json.dumps(combined, indent=2), encoding="utf-8")
    text = render_sweeps(combined) if command == "sweep" else render_compares(combined)
    (out_dir / "side_by_side.md").write_text(text, encoding="utf-8")
    print(text)
    print(f"written: {out_dir / 'side_by_side.md'}, {out_dir / 'side_by_side.json'}")
    return 0
