"""Formation blocks for scaling runs: N UAVs in rows behind an apex, joined by a tree of edges.

:func:`block_scenario` builds a validated :class:`~swarm_async.scenario.Scenario` with ``n``
UAVs on the path of ``scenarios/wedge5.toml`` (line 1500 m, arc r = 800 m over 90 deg, line
1200 m, arc r = 800 m over -90 deg, line 1500 m) and its MPC, PSO and trigger settings.

Layout (formation frame: x along the reference heading, y to its left, metres):

* ``columns`` UAVs side by side per row (default 5), rows one behind the other, ``spacing_m``
  apart both ways (default 150 m); the last row may be partial (its UAVs take the central
  columns). Ids run row by row, left to right, from 1.
* The apex is the front row's central column (column ``columns // 2``); it is the default
  tracker and starts on the path start, heading along the path. Every UAV starts on its slot
  at the cruise speed and the path heading (the block starts in formation).
* Edges form a tree rooted at the apex (``n - 1`` edges): a front-row UAV is joined to its
  neighbour on the apex side (``angle_deg`` = +90 left, -90 right), every other UAV to the
  one in front of it in its column (``angle_deg`` = 180), all at ``spacing_m``.

Why 5 columns by default: on a turn of radius r a UAV w metres off the path flies at
v (r + w) / r; with the cruise 25 m/s and the band [15, 35] m/s, |w| <= 0.4 r = 320 m on
the r = 800 m arcs. Five columns at 150 m put the outer wings 300 m off the path; ten
columns (675 m) would leave the speed band on every turn.
"""

from __future__ import annotations

import json
import math
from typing import Any, Literal

from swarm_async.scenario import Scenario, ScenarioError, parse_scenario

__all__ = ["BlockLayout", "block_layout", "block_scenario", "block_data", "scenario_toml"]

TriggerChoice = Literal["event", "E1"]

EVENT_TRIGGER: dict[str, Any] = {
    # wedge5's {E2, E4, E5} (tuned there with the reference loop; see scenarios/wedge5.toml)
    "conditions": ["E2", "E4", "E5"],
    "eps_x_m": 8.0,
    "state_error_speed_weight_s": 1.0,
    "state_error_heading_weight_m": 25.0,
    "rho": 1.2,
    "cost_floor": 50.0,
    "n_max": 6,
}

WEDGE5_PATH: dict[str, Any] = {
    "start_m": [0.0, 0.0],
    "start_heading_deg": 0.0,
    "segments": [
        {"kind": "line", "length_m": 1500.0},
        {"kind": "arc", "radius_m": 800.0, "angle_deg": 90.0},
        {"kind": "line", "length_m": 1200.0},
        {"kind": "arc", "radius_m": 800.0, "angle_deg": -90.0},
        {"kind": "line", "length_m": 1500.0},
    ],
    "t_h_line_s": 1.0,
    "t_h_arc_s": 2.0,
    "k_v": 0.2,
}

WEDGE5_MPC: dict[str, Any] = {
    "horizon": 10,
    "v_cruise_mps": 25.0,
    "separation_m": 60.0,
    "limits": {"a_max": 2.0, "omega_max": 0.25, "v_min": 15.0, "v_max": 35.0},
    "weights": {
        "distance": 1.0, "angle": 30000.0, "tracking": 5.0, "speed": 2.0, "heading": 200.0,
        "effort": 5.0, "smoothness": 20.0, "speed_band": 1000.0, "separation": 100.0,
        "obstacle": 1000.0,
    },
}

WEDGE5_PSO: dict[str, Any] = {
    "particles": 40, "iterations": 40, "inertia_start": 0.9, "inertia_end": 0.4,
    "c1": 1.8, "c2": 1.8,
}


class BlockLayout:
    """Slots and tree edges of a block of ``n`` UAVs (pure geometry, formation frame, m).

    Attributes:
        n, columns, rows, spacing_m: the block's size and spacing.
        apex: id of the front-row central UAV (the tree's root).
        slots: ``id -> (x, y)``; x <= 0 behind the apex, y > 0 to its left.
        edges: ``(a, b, angle_deg)``, ``b`` joined to ``a`` (``a`` nearer the apex).
    """

    def __init__(self, n: int, columns: int, spacing_m: float) -> None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ValueError(f"n must be an int >= 2 (UAVs), got {n!r}")
        if isinstance(columns, bool) or not isinstance(columns, int) or columns < 1:
            raise ValueError(f"columns must be an int >= 1, got {columns!r}")
        if not (isinstance(spacing_m, (int, float)) and math.isfinite(spacing_m) and spacing_m > 0):
            raise ValueError(f"spacing_m must be a positive number (m), got {spacing_m!r}")
        self.n = n
        self.columns = min(columns, n)
        self.rows = math.ceil(n / self.columns)
        self.spacing_m = float(spacing_m)
        centre = self.columns // 2
        cells: list[tuple[int, int]] = []  # (row, column) in id order
        for r in range(self.rows):
            count = min(self.columns, n - r * self.columns)
            first = centre - count // 2 if count < self.columns else 0
            first = max(0, min(first, self.columns - count))
            cells += [(r, first + c) for c in range(count)]
        self.cell_of = {k + 1: rc for k, rc in enumerate(cells)}
        id_of = {rc: i for i, rc in self.cell_of.items()}
        self.apex = id_of[(0, centre)]
        self.slots = {
            i: (-r * self.spacing_m, (centre - c) * self.spacing_m) for i, (r, c) in self.cell_of.items()
        }
        edges: list[tuple[int, int, float]] = []
        for i, (r, c) in self.cell_of.items():
            if i == self.apex:
                continue
            if r == 0:
                toward = c + 1 if c < centre else c - 1
                # b left of a (smaller column = larger y) is a CCW bearing of +90 deg
                edges.append((id_of[(0, toward)], i, 90.0 if c < centre else -90.0))
            else:
                edges.append((id_of[(r - 1, c)], i, 180.0))
        self.edges = edges


def block_layout(n: int, *, columns: int = 5, spacing_m: float = 150.0) -> BlockLayout:
    """The slots and tree edges of a block of ``n`` UAVs (see the module docstring)."""
    return BlockLayout(n, columns, spacing_m)


def block_data(
    n: int,
    *,
    trigger: TriggerChoice = "event",
    columns: int = 5,
    spacing_m: float = 150.0,
    seed: int = 1,
    duration_s: float = 240.0,
    name: str | None = None,
) -> dict[str, Any]:
    """The scenario mapping (as a TOML file would parse) of a block of ``n`` UAVs."""
    if trigger not in ("event", "E1"):
        raise ValueError(f"trigger must be 'event' ({{E2, E4, E5}}) or 'E1', got {trigger!r}")
    layout = block_layout(n, columns=columns, spacing_m=spacing_m)
    heading = math.radians(WEDGE5_PATH["start_heading_deg"])
    x0, y0 = WEDGE5_PATH["start_m"]
    cos_h, sin_h = math.cos(heading), math.sin(heading)
    uavs = [
        {
            "id": i,
            "position_m": [x0 + x * cos_h - y * sin_h, y0 + x * sin_h + y * cos_h],
            "speed_mps": WEDGE5_MPC["v_cruise_mps"],
            "heading_deg": WEDGE5_PATH["start_heading_deg"],
        }
        for i, (x, y) in sorted(layout.slots.items())
    ]
    edges = [
        {"a": a, "b": b, "distance_m": layout.spacing_m, "angle_deg": angle}
        for a, b, angle in layout.edges
    ]
    trig = dict(EVENT_TRIGGER) if trigger == "event" else {"conditions": ["E1"]}
    label = "event" if trigger == "event" else "e1"
    return {
        "run": {
            "name": name or f"block{n}-{label}",
            "seed": seed,
            "duration_s": duration_s,
            "ts_s": 0.5,
        },
        "uavs": uavs,
        "formation": {"edges": edges},
        "mpc": json.loads(json.dumps(WEDGE5_MPC)),
        "pso": dict(WEDGE5_PSO),
        "vtg": {**json.loads(json.dumps(WEDGE5_PATH)), "default_tracker": layout.apex},
        "trigger": trig,
        "world": {"integrator": "rk4"},
    }


def block_scenario(n: int, **options: Any) -> Scenario:
    """:func:`block_data` validated (the same ``options``; ScenarioError if it does not
    validate). ``trigger``: ``"event"`` for wedge5's {E2, E4, E5}, ``"E1"`` for
    time-triggered."""
    return parse_scenario(block_data(n, **options), f"<block of {n}>")


# --------------------------------------------------------------------------- TOML


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _table(name: str, table: dict[str, Any], lines: list[str]) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, dict)}
    lines.append(f"[{name}]")
    for k, v in plain.items():
        if k in ("edges", "segments"):
            lines.append(f"{k} = [")
            lines += [f"  {_value(x)}," for x in v]
            lines.append("]")
        else:
            lines.append(f"{k} = {_value(v)}")
    lines.append("")
    for k, v in table.items():
        if isinstance(v, dict):
            _table(f"{name}.{k}", v, lines)


def scenario_toml(data: dict[str, Any], header: str = "") -> str:
    """A scenario mapping from :func:`block_data` as TOML text (``header``: comment lines)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    if lines:
        lines.append("")
    _table("run", data["run"], lines)
    for u in data["uavs"]:
        lines.append("[[uavs]]")
        lines += [f"{k} = {_value(v)}" for k, v in u.items()]
        lines.append("")
    for name in ("formation", "mpc", "pso", "vtg", "trigger", "world"):
        _table(name, data[name], lines)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m swarm_async.formations N [--trigger event|E1] [--columns C]``: print TOML."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m swarm_async.formations", description=__doc__.split("\n")[0])
    p.add_argument("n", type=int, help="number of UAVs (>= 2)")
    p.add_argument("--trigger", choices=["event", "E1"], default="event")
    p.add_argument("--columns", type=int, default=5)
    p.add_argument("--spacing", type=float, default=150.0, help="m")
    p.add_argument("--duration", type=float, default=240.0, help="simulated s")
    p.add_argument("--name", default=None)
    a = p.parse_args(argv)
    try:
        data = block_data(a.n, trigger=a.trigger, columns=a.columns, spacing_m=a.spacing,
                          duration_s=a.duration, name=a.name)
        sc = parse_scenario(data, "<command line>")
    except (ValueError, ScenarioError) as exc:
        p.exit(2, f"error: {exc}\n")
    layout = block_layout(a.n, columns=a.columns, spacing_m=a.spacing)
    header = (
        f"Generated by: python -m swarm_async.formations {a.n} --trigger {a.trigger} "
        f"--columns {a.columns}\n"
        f"A block of {a.n} UAVs, {layout.rows} rows x {layout.columns} columns, "
        f"{a.spacing:g} m apart, behind the apex UAV {layout.apex}\n"
        f"(front row, central column, the default tracker), on wedge5's path (arcs r = 800 m).\n"
        f"Edges: a tree rooted at the apex ({a.n - 1} edges): each front-row UAV is joined to\n"
        f"its neighbour on the apex side, every other UAV to the one in front of it.\n"
        f"Starts in formation. Trigger: {{{', '.join(sc.trigger.conditions)}}} as wedge5."
    )
    print(scenario_toml(data, header))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
