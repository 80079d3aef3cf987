"""Scenarios nobody chose: a formation, a path, starts and obstacles drawn from one seed.

:func:`generate_data` draws, from ``seed`` alone (its own stream of the seed,
``GENERATOR_STREAM``), a complete scenario mapping (as a TOML file would parse) and
:func:`generate` validates it into a :class:`~swarm_async.scenario.Scenario`:

* **formation** (formation frame: x along the reference heading, y to its left, m): one of
  ``v``, ``arrowhead`` (a V with a tail behind the apex), ``line_abreast``, ``column``,
  ``block`` (rows of up to 5), ``ring`` (the apex at the front of a circle) or ``tree``
  (slots on a lattice, each UAV joined to a random nearby UAV already placed), with N
  UAVs (``n_min`` .. ``n_max``, default 3..50) ``spacing`` 130-190 m apart. A kind whose
  width would leave the speed band on the drawn arcs, or whose depth would need arcs wider
  than :data:`MAX_ARC_RADIUS_M`, is not drawn for that N (:data:`MAX_HALF_WIDTH_M`). Edges form a spanning tree rooted at the apex (the ring also
  closes its circle), each with the distance and bearing of its two slots. The apex is the
  default tracker.
* **path**: a first line of 1500-2200 m (the formation forms before anything happens), then
  1-3 arcs (radius ``ARC_RADIUS_RANGE_M`` scaled up with the formation's half-width, turn
  30-150 deg either way) joined by lines of 600-1500 m, then a last line of 1200-1800 m.
* **starts**: every UAV on its slot moved by up to ``START_JITTER_M`` (in a disc), at the
  cruise speed +-3 m/s and the path heading +-8 deg; slots are at least ``MIN_SLOT_GAP_M``
  apart (a kind that packs tighter is not drawn), so no two UAVs start closer than 80 m
  (above the 65 m hard keep-out) and no formation asks two UAVs to fly closer than 110 m.
* **obstacles**: 0-3 (or ``obstacles`` given) from :func:`swarm_async.obstacle_fields.random_obstacles`
  with the scenario's seed, as many as the path has room for.
* **duration**: the time the virtual target needs to fly the path less 700 m, at cruise.

Flyable by construction: every arc has radius r >= v_cruise / (0.5 omega_max), and the
formation, which turns on it as one body about its tracker, keeps every slot within
(1 +- ARC_WIDTH_SHARE) v_cruise: a slot w to the side and l ahead or behind flies
hypot(1 -+ w / r, l / r) v_cruise (:func:`slot_speed_ratio`, :func:`arc_radius_floor`; a
formation that would need an arc wider than MAX_ARC_RADIUS_M is not drawn), inside
[v_min, v_max] with room to correct (:func:`flyable_problems` checks it and the tests check
it on every draw). Pure: same seed,
same scenario. MPC, PSO and trigger settings are wedge5's; safety is hard mode with
``separation_tightening_mps`` = :data:`SEPARATION_TIGHTENING_MPS` (since the sixth session: the
keep-outs from other UAVs have a floor 4 m wider per second of lookahead, which kept apart the
squeezes of every generated breach examined, seeds 76, 152, 44, 234 and 242), and the formation
translates round an obstacle with its tracker instead of turning with the detour arc
(``formation.heading_on_detour`` = :data:`HEADING_ON_DETOUR`, since the seventh session: seed
169's squeeze, left by the tightening).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from swarm_async.formations import (
    EVENT_TRIGGER,
    WEDGE5_MPC,
    WEDGE5_PSO,
    block_layout,
    scenario_toml,
)
from swarm_async.obstacle_fields import ObstacleFieldError, random_obstacles
from swarm_async.scenario import Scenario, parse_scenario

__all__ = [
    "FORMATION_KINDS", "GeneratorError", "arc_radius_floor", "generate", "generate_data",
    "generated_toml", "flyable_problems", "slot_speed_ratio",
]

#: spawn key of the generator's stream of the seed (3 is the obstacle field's)
GENERATOR_STREAM = 4
FORMATION_KINDS = ("v", "arrowhead", "line_abreast", "column", "block", "ring", "tree")
SPACING_RANGE_M = (130.0, 190.0)
START_JITTER_M = 15.0
#: no two slots closer (so starts are >= MIN_SLOT_GAP_M - 2 START_JITTER_M = 80 m apart)
MIN_SLOT_GAP_M = 110.0
#: no slot further than this off the formation's axis (so the arcs can stay moderate)
MAX_HALF_WIDTH_M = 450.0
#: a UAV at most this share of the arc radius off the path: 25 (1 +- 0.25) in [15, 35] m/s
ARC_WIDTH_SHARE = 0.25
ARC_RADIUS_RANGE_M = (600.0, 1500.0)
#: no arc wider than this: a formation too deep to turn on it inside the speed band is not
#: drawn for that N (as one too wide is not)
MAX_ARC_RADIUS_M = 3000.0
ARC_TURN_RANGE_DEG = (30.0, 150.0)
#: the hard layer's constraint tightening on every draw, m/s (swarm_async.safety.step_floors)
SEPARATION_TIGHTENING_MPS = 4.0
#: the formation's reference heading on a detour arc on every draw (formation.heading_on_detour)
HEADING_ON_DETOUR = "nominal"
MAX_OBSTACLES = 3


class GeneratorError(ValueError):
    """Bad generator arguments (the message names the argument)."""


Slots = dict[int, tuple[float, float]]
Edges = list[tuple[int, int]]


def _chain(ids: list[int]) -> Edges:
    return [(a, b) for a, b in zip(ids, ids[1:])]


def _v_slots(n: int, spacing: float, arm_deg: float, tail: int) -> tuple[Slots, Edges, int]:
    """Apex 1 at the origin; arms alternate left/right back at ``arm_deg`` off the backward
    axis; ``tail`` UAVs in a column behind the apex."""
    slots: Slots = {1: (0.0, 0.0)}
    edges: Edges = []
    arm = n - 1 - tail
    last = {1.0: 1, -1.0: 1}
    depth = {1.0: 0, -1.0: 0}
    a = math.radians(arm_deg)
    uid = 2
    for k in range(arm):
        side = 1.0 if k % 2 == 0 else -1.0
        depth[side] += 1
        d = depth[side] * spacing
        slots[uid] = (-d * math.cos(a), side * d * math.sin(a))
        edges.append((last[side], uid))
        last[side] = uid
        uid += 1
    prev = 1
    for k in range(tail):
        slots[uid] = (-(k + 1) * spacing, 0.0)
        edges.append((prev, uid))
        prev = uid
        uid += 1
    return slots, edges, 1


def _line_abreast(n: int, spacing: float) -> tuple[Slots, Edges, int]:
    centre = n // 2
    slots = {i + 1: (0.0, (centre - i) * spacing) for i in range(n)}
    ids = list(range(1, n + 1))
    apex = centre + 1
    edges = _chain(ids[: apex][::-1]) + _chain(ids[apex - 1 :])
    return slots, edges, apex


def _column(n: int, spacing: float) -> tuple[Slots, Edges, int]:
    slots = {i + 1: (-i * spacing, 0.0) for i in range(n)}
    return slots, _chain(list(range(1, n + 1))), 1


def _block(n: int, spacing: float, columns: int) -> tuple[Slots, Edges, int]:
    layout = block_layout(n, columns=columns, spacing_m=spacing)
    return dict(layout.slots), [(a, b) for a, b, _ in layout.edges], layout.apex


def _ring(n: int, spacing: float) -> tuple[Slots, Edges, int]:
    radius = spacing / (2.0 * math.sin(math.pi / n))
    slots = {
        i + 1: (radius * (math.cos(2 * math.pi * i / n) - 1.0), radius * math.sin(2 * math.pi * i / n))
        for i in range(n)
    }
    ids = list(range(1, n + 1))
    return slots, _chain(ids) + [(n, 1)], 1


def _tree(n: int, spacing: float, rng: np.random.Generator) -> tuple[Slots, Edges, int]:
    """Lattice cells grown from the apex: each new UAV on a free cell next to a random
    placed one (behind or beside it, never ahead of the apex), joined to it."""
    half = int(MAX_HALF_WIDTH_M // spacing)
    cells: dict[int, tuple[int, int]] = {1: (0, 0)}
    taken = {(0, 0)}
    edges: Edges = []
    for uid in range(2, n + 1):
        while True:
            parent = int(rng.integers(1, uid))
            r, c = cells[parent]
            options = [(r + 1, c), (r, c - 1), (r, c + 1), (r + 1, c - 1), (r + 1, c + 1)]
            free = [o for o in options if o not in taken and abs(o[1]) <= half]
            if free:
                cell = free[int(rng.integers(len(free)))]
                break
        cells[uid] = cell
        taken.add(cell)
        edges.append((parent, uid))
    slots = {i: (-r * spacing, c * spacing) for i, (r, c) in cells.items()}
    return slots, edges, 1


def slot_speed_ratio(along_m: float, left_m: float, radius_m: float) -> float:
    """How fast a slot must fly, as a share of the formation's speed, while the formation
    turns on an arc of ``radius_m`` (either way) as one rigid body about its tracker: the
    slot ``along_m`` ahead of the tracker and ``left_m`` to its left (formation frame, m)
    moves at v t + omega z x r, omega = v / r, so |v_slot| / v = hypot(1 -+ left / r,
    along / r). The larger of the two turns; depth (``along_m``) counts as well as width:
    the tail of a column 2 km long swings around the arc at three times the cruise speed on a
    600 m arc."""
    return math.hypot(1.0 + abs(left_m) / radius_m, along_m / radius_m)


def arc_radius_floor(offsets: Sequence[tuple[float, float]], floor_m: float) -> float:
    """The smallest arc radius, m (at least ``floor_m``), on which every slot of
    ``offsets`` (along, left of the tracker, m) keeps ``slot_speed_ratio`` within
    1 + ARC_WIDTH_SHARE (and, with r >= width / ARC_WIDTH_SHARE, above 1 - ARC_WIDTH_SHARE)."""
    def fits(r: float) -> bool:
        return all(slot_speed_ratio(x, y, r) <= 1.0 + ARC_WIDTH_SHARE + 1e-12 for x, y in offsets)

    low = max(floor_m, max((abs(y) for _, y in offsets), default=0.0) / ARC_WIDTH_SHARE)
    if fits(low):  # the width's floor already holds: the draw of a formation that is not deep
        return low
    high = 2.0 * low
    while not fits(high):
        high *= 2.0
    for _ in range(60):  # the ratio falls as r grows: bisect to a metre
        mid = 0.5 * (low + high)
        low, high = (low, mid) if fits(mid) else (mid, high)
        if high - low < 0.5:
            break
    return high


def _offsets(slots: Slots, apex: int) -> list[tuple[float, float]]:
    """Each slot's offset from the apex (along, left; m)."""
    ax, ay = slots[apex]
    return [(x - ax, y - ay) for x, y in slots.values()]


def _min_gap(slots: Slots) -> float:
    xy = np.array(list(slots.values()), dtype=float)
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def _half_width(slots: Slots) -> float:
    return max(abs(y) for _, y in slots.values())


def _build(kind: str, n: int, spacing: float, rng: np.random.Generator) -> tuple[Slots, Edges, int]:
    if kind == "v":
        return _v_slots(n, spacing, float(rng.uniform(30.0, 60.0)), 0)
    if kind == "arrowhead":
        tail = int(rng.integers(1, max(2, (n - 1) // 3 + 1))) if n >= 4 else 0
        return _v_slots(n, spacing, float(rng.uniform(45.0, 65.0)), tail)
    if kind == "line_abreast":
        return _line_abreast(n, spacing)
    if kind == "column":
        return _column(n, spacing)
    if kind == "block":
        return _block(n, spacing, int(rng.integers(2, 6)))
    if kind == "ring":
        return _ring(n, spacing)
    return _tree(n, spacing, rng)


#: draws of spacing (and shape) per kind before a kind is given up for this N
TRIES_PER_KIND = 6


def _formation(
    n: int, rng: np.random.Generator, only: str | None
) -> tuple[str, float, Slots, Edges, int]:
    kinds = [only] if only is not None else list(FORMATION_KINDS)
    while kinds:
        kind = kinds[int(rng.integers(len(kinds)))]
        for _ in range(TRIES_PER_KIND):
            spacing = float(rng.uniform(*SPACING_RANGE_M))
            slots, edges, apex = _build(kind, n, spacing, rng)
            if (_half_width(slots) <= MAX_HALF_WIDTH_M and _min_gap(slots) >= MIN_SLOT_GAP_M
                    and arc_radius_floor(_offsets(slots, apex), ARC_RADIUS_RANGE_M[0])
                    <= MAX_ARC_RADIUS_M):
                return kind, spacing, slots, edges, apex
        kinds.remove(kind)  # too wide, deep (or tight) for this N: draw another kind
    raise GeneratorError(
        f"formation: no {only} of {n} UAVs fits {MAX_HALF_WIDTH_M:g} m either side of its axis "
        f"and turns inside the speed band on an arc of {MAX_ARC_RADIUS_M:g} m"
    )


def _edge_tables(slots: Slots, edges: Edges) -> list[dict[str, Any]]:
    out = []
    for a, b in edges:
        dx, dy = slots[b][0] - slots[a][0], slots[b][1] - slots[a][1]
        out.append({"a": a, "b": b, "distance_m": round(math.hypot(dx, dy), 3),
                    "angle_deg": round(math.degrees(math.atan2(dy, dx)), 4)})
    return out


def _segments(rng: np.random.Generator, offsets: Sequence[tuple[float, float]],
              omega_max: float, v_cruise: float, arcs: int | None) -> list[dict[str, Any]]:
    r_floor = arc_radius_floor(offsets, max(ARC_RADIUS_RANGE_M[0], v_cruise / (0.5 * omega_max)))
    segs: list[dict[str, Any]] = [{"kind": "line", "length_m": round(float(rng.uniform(1500.0, 2200.0)), 1)}]
    drawn = int(rng.integers(1, 4))
    arcs = drawn if arcs is None else arcs
    for k in range(arcs):
        radius = float(rng.uniform(r_floor, max(r_floor, ARC_RADIUS_RANGE_M[1]) * 1.2))
        turn = float(rng.uniform(*ARC_TURN_RANGE_DEG)) * (1.0 if rng.random() < 0.5 else -1.0)
        segs.append({"kind": "arc", "radius_m": round(radius, 1), "angle_deg": round(turn, 2)})
        last = k == arcs - 1
        length = rng.uniform(1200.0, 1800.0) if last else rng.uniform(600.0, 1500.0)
        segs.append({"kind": "line", "length_m": round(float(length), 1)})
    if arcs == 0:
        segs.append({"kind": "line", "length_m": round(float(rng.uniform(1200.0, 1800.0)), 1)})
    return segs


def _path_length(segments: list[dict[str, Any]]) -> float:
    return sum(
        float(s["length_m"]) if s["kind"] == "line"
        else float(s["radius_m"]) * math.radians(abs(float(s["angle_deg"])))
        for s in segments
    )


def _check_range(n_min: int, n_max: int) -> None:
    for name, v in (("n_min", n_min), ("n_max", n_max)):
        if isinstance(v, bool) or not isinstance(v, int) or not 2 <= v <= 200:
            raise GeneratorError(f"{name} must be an int in 2..200 (UAVs), got {v!r}")
    if n_min > n_max:
        raise GeneratorError(f"n_min ({n_min}) must not exceed n_max ({n_max})")


def generate_data(
    seed: int,
    *,
    n_min: int = 3,
    n_max: int = 50,
    obstacles: int | None = None,
    formation: str | None = None,
    arcs: int | None = None,
) -> dict[str, Any]:
    """The scenario mapping drawn from ``seed`` (see the module docstring).

    ``obstacles``: that many obstacles (``GeneratorError`` if the path has no room for
    them); None: 0..``MAX_OBSTACLES`` drawn, as many as fit. ``formation``: only that kind
    (one of :data:`FORMATION_KINDS`; ``GeneratorError`` if it is too wide for the drawn N).
    ``arcs``: that many arcs (0..6) instead of 1..3 drawn.
    """
    if arcs is not None and (isinstance(arcs, bool) or not isinstance(arcs, int) or not 0 <= arcs <= 6):
        raise GeneratorError(f"arcs must be an int in 0..6, got {arcs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise GeneratorError(f"seed must be an int >= 0, got {seed!r}")
    _check_range(n_min, n_max)
    if obstacles is not None and (isinstance(obstacles, bool) or not isinstance(obstacles, int)
                                  or obstacles < 0):
        raise GeneratorError(f"obstacles must be an int >= 0, got {obstacles!r}")
    if formation is not None and formation not in FORMATION_KINDS:
        raise GeneratorError(f"formation must be one of {', '.join(FORMATION_KINDS)}, got {formation!r}")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(GENERATOR_STREAM,)))
    n = int(rng.integers(n_min, n_max + 1))
    kind, spacing, slots, edges, apex = _formation(n, rng, formation)
    mpc = json.loads(json.dumps(WEDGE5_MPC))
    limits = mpc["limits"]
    v_cruise = float(mpc["v_cruise_mps"])
    segments = _segments(rng, _offsets(slots, apex), float(limits["omega_max"]), v_cruise, arcs)
    uavs = []
    for i in sorted(slots):
        x, y = slots[i]
        jr, ja = START_JITTER_M * math.sqrt(float(rng.random())), 2 * math.pi * float(rng.random())
        uavs.append({
            "id": i,
            "position_m": [round(x + jr * math.cos(ja), 2), round(y + jr * math.sin(ja), 2)],
            "speed_mps": round(v_cruise + float(rng.uniform(-3.0, 3.0)), 2),
            "heading_deg": round(float(rng.uniform(-8.0, 8.0)), 2),
        })
    wanted = int(rng.integers(0, MAX_OBSTACLES + 1)) if obstacles is None else obstacles
    length = _path_length(segments)
    data: dict[str, Any] = {
        "run": {
            "name": f"gen{seed}-{kind}{n}",
            "seed": seed,
            "duration_s": round(max(60.0, (length - 700.0) / v_cruise), 1),
            "ts_s": 0.5,
        },
        "uavs": uavs,
        "formation": {"edges": _edge_tables(slots, edges), "heading_on_detour": HEADING_ON_DETOUR},
        "mpc": mpc,
        "pso": dict(WEDGE5_PSO),
        "vtg": {
            "start_m": [0.0, 0.0], "start_heading_deg": 0.0, "segments": segments,
            "t_h_line_s": 1.0, "t_h_arc_s": 2.0, "k_v": 0.2, "default_tracker": apex,
        },
        "trigger": dict(EVENT_TRIGGER),
        "world": {"integrator": "rk4"},
        "safety": {"mode": "hard", "separation_tightening_mps": SEPARATION_TIGHTENING_MPS},
        "obstacles": {"items": []},
    }
    base = parse_scenario(data, f"<generated seed {seed}>")
    count = wanted
    while True:
        try:
            items = random_obstacles(base, count)
            break
        except ObstacleFieldError:
            if obstacles is not None:
                raise GeneratorError(
                    f"obstacles: the drawn path ({length:.0f} m) has no room for {obstacles}"
                ) from None
            count -= 1
    data["obstacles"]["items"] = [
        {"id": o.id, "center_m": [round(o.center_m[0], 3), round(o.center_m[1], 3)],
         "radius_m": round(o.radius_m, 3), "safe_distance_m": o.safe_distance_m}
        for o in items
    ]
    data["generated"] = {"kind": kind, "n": n, "spacing_m": round(spacing, 3)}
    return data


def _scenario_part(data: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in data.items() if k != "generated"}


def generate(seed: int, **options: Any) -> Scenario:
    """:func:`generate_data` validated into a Scenario (same options)."""
    data = _scenario_part(generate_data(seed, **options))
    return parse_scenario(data, f"<generated seed {seed}>")


def flyable_problems(scenario: Scenario) -> list[str]:
    """Why a scenario is not flyable by the generator's rules (empty: it is): starts apart
    and clear of obstacles, arcs inside the turn-rate and speed limits for the formation's
    width."""
    problems = []
    lim = scenario.mpc.limits
    v = scenario.mpc.v_cruise_mps
    starts = {u.id: np.asarray(u.position_m, dtype=float) for u in scenario.uavs}
    ids = sorted(starts)
    floor = MIN_SLOT_GAP_M - 2 * START_JITTER_M - 0.1
    for k, i in enumerate(ids):
        for j in ids[k + 1:]:
            d = float(np.hypot(*(starts[i] - starts[j])))
            if d < floor:
                problems.append(f"UAVs {i} and {j} start {d:.0f} m apart (< {floor:.0f} m)")
    for o in scenario.obstacles.items:
        for i in ids:
            gap = float(np.hypot(*(starts[i] - np.asarray(o.center_m)))) - (o.radius_m + o.safe_distance_m)
            if gap < 0:
                problems.append(f"UAV {i} starts inside obstacle {o.id}'s avoidance circle")
    tracker = starts[scenario.vtg.default_tracker]
    heading = math.radians(scenario.vtg.start_heading_deg)
    along_axis = np.array([math.cos(heading), math.sin(heading)])
    left_axis = np.array([-math.sin(heading), math.cos(heading)])
    offsets = [(abs(float((p - tracker) @ along_axis)) + START_JITTER_M,
                abs(float((p - tracker) @ left_axis)) + START_JITTER_M) for p in starts.values()]
    half = max(y for _, y in offsets)
    for seg in scenario.vtg.segments:
        if seg.kind != "arc":
            continue
        r = float(seg.radius_m)
        if v / r > 0.5 * lim.omega_max:
            problems.append(f"arc r = {r:.0f} m needs {v / r:.3f} rad/s at cruise")
        if v * (r + half) / r > lim.v_max or v * (r - half) / r < lim.v_min:
            problems.append(f"arc r = {r:.0f} m: a UAV {half:.0f} m off the path leaves the speed band")
        fastest = max(slot_speed_ratio(x, y, r) for x, y in offsets) * v
        if fastest > lim.v_max:
            problems.append(f"arc r = {r:.0f} m: turning as one formation, a slot must fly "
                            f"{fastest:.0f} m/s (v_max {lim.v_max:g})")
    return problems


def generated_toml(seed: int, **options: Any) -> str:
    """The TOML text of the scenario drawn from ``seed``, with a header saying how to draw
    it again (``swarm-async run`` replays it exactly)."""
    data = generate_data(seed, **options)
    info = data["generated"]
    args = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in options.items() if v is not None)
    header = (
        f"Generated by: swarm-async generate --seed {seed}{' ' + args if args else ''}\n"
        f"A {info['kind']} of {info['n']} UAVs, {info['spacing_m']:g} m apart, apex UAV "
        f"{data['vtg']['default_tracker']} (the default tracker); "
        f"{len(data['vtg']['segments'])} path segments; "
        f"{len(data['obstacles']['items'])} obstacle(s). swarm_async/scenario_gen.py."
    )
    body = _scenario_part(data)
    text = scenario_toml(body, header)
    safety = data["safety"]
    lines = [text.rstrip("\n"), "", "[safety]", f'mode = "{safety["mode"]}"',
             f"separation_tightening_mps = {safety['separation_tightening_mps']!r}", "",
             "[obstacles]", "items = ["]
    lines += [
        f"  {{ id = {o['id']}, center_m = [{o['center_m'][0]!r}, {o['center_m'][1]!r}], "
        f"radius_m = {o['radius_m']!r}, safe_distance_m = {o['safe_distance_m']!r} }},"
        for o in body["obstacles"]["items"]
    ]
    lines += ["]", ""]
    return "\n".join(lines)
