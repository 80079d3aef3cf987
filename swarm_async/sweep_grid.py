"""The grid of a sweep: which runs it has, in which order, how each one's scenario is made
and how a grid is cut into shards. Pure: no I/O, no asyncio.

:data:`DIMENSIONS` is the one list of grid dimensions (outermost first; the seed is always
innermost). A new dimension is one :class:`Dimension` there plus its field on
:class:`SweepGrid`: the run names, the rows' columns, ``sweep.json``'s cells and
``sweep.md``'s columns follow from it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from swarm_async.obstacle_fields import with_random_obstacles
from swarm_async.scenario import Scenario, with_overrides
from swarm_async.shards import BACKENDS as BACKENDS
from swarm_async.shards import WHOLE as WHOLE
from swarm_async.shards import Shard as Shard
from swarm_async.shards import parse_shard as parse_shard

__all__ = ["DIMENSIONS", "Dimension", "GridRun", "Shard", "SweepGrid", "grid_runs",
           "parse_shard", "partition_fault", "plan_digest", "run_scenario"]


class SweepGrid(BaseModel):
    """What a sweep flies over its base scenario (the ``grid`` of ``plan.json``): every
    dimension's values (None: not a dimension of this sweep) and what applies to every run."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    seeds: list[int] = Field(min_length=1)
    losses: list[float] = Field(min_length=1)
    delays: list[int] = Field(min_length=1)
    safety_modes: list[str] | None = None
    partitions_s: list[float] | None = None
    ranges_m: list[float] | None = None
    winds_mps: list[float] | None = None
    burst_length: float | None = None
    random_obstacles: int | None = None
    partition_uavs: list[int] | None = None
    partition_at_s: float = 30.0
    faults: list[dict[str, Any]] = []
    #: how each run's agents talk: the in-memory bus, or real Zenoh sessions on loopback in
    #: the run's one process (lockstep: the same log either way)
    transport: Literal["memory", "zenoh"] = "memory"


#: a cell: the values of the sweep's dimensions, by dimension key, in DIMENSIONS order
Cell = dict[str, Any]


@dataclass(frozen=True)
class Dimension:
    """One grid dimension. ``key``: its name in a cell, a row and sweep.json; ``header``:
    its sweep.md column; ``column_type``: its Parquet type; ``values``: its values in a grid
    (None when the sweep does not vary it); ``slug``: its part of a run's folder name;
    ``overrides``: the :func:`with_overrides` keywords of one value (``faults`` are added
    to the grid's; ``radio`` and ``wind`` are patches of ``[network.radio]`` and
    ``[world.wind]``, applied with ``Scenario.with_radio`` / ``with_wind``)."""

    key: str
    header: str
    column_type: str
    values: Callable[[SweepGrid], Sequence[Any] | None]
    slug: Callable[[Any], str]
    overrides: Callable[[Any, SweepGrid, Scenario], dict[str, Any]]
    #: shown in sweep.md (as "scenario") even when the sweep does not vary it
    always_shown: bool = False


def partition_fault(scenario: Scenario, length: float | None, uavs: Sequence[int] | None,
                    at_s: float) -> list[dict[str, Any]]:
    """The ``[[faults]]`` entry of one partition length (none for None or 0)."""
    if not length:
        return []
    side = list(uavs or scenario.uav_ids[:1])
    return [{"kind": "partition", "uavs": side, "at_s": at_s, "duration_s": length}]


DIMENSIONS: tuple[Dimension, ...] = (
    Dimension("safety", "safety", "string", lambda g: g.safety_modes, lambda v: str(v),
              lambda v, g, base: {"safety_mode": v}, always_shown=True),
    Dimension("loss", "loss", "float64", lambda g: g.losses, lambda v: f"loss{v:g}",
              lambda v, g, base: {"loss": v, "burst_length": g.burst_length}),
    Dimension("delay_ticks", "delay ticks", "int64", lambda g: g.delays, lambda v: f"delay{v}",
              lambda v, g, base: {"delay_ticks": v}),
    Dimension("partition_s", "partition s", "float64", lambda g: g.partitions_s,
              lambda v: f"partition{v:g}",
              lambda v, g, base: {"faults": partition_fault(base, v, g.partition_uavs,
                                                            g.partition_at_s)}),
    # [network.radio] range_m (a radio with its defaults if the scenario has none) and
    # [world.wind] speed_mps (the file's direction and turbulence, else still air): the
    # scenario edits of swarm_async/scenario_edits.py, applied by run_scenario
    Dimension("range_m", "range m", "float64", lambda g: g.ranges_m, lambda v: f"range{v:g}",
              lambda v, g, base: {"radio": {"range_m": v}}),
    Dimension("wind_mps", "wind m/s", "float64", lambda g: g.winds_mps, lambda v: f"wind{v:g}",
              lambda v, g, base: {"wind": {"speed_mps": v}}),
)


def active_dimensions(grid: SweepGrid) -> list[Dimension]:
    """The dimensions this grid varies (a given list, even of one value)."""
    return [d for d in DIMENSIONS if d.values(grid) is not None]


@dataclass(frozen=True)
class GridRun:
    """One run of the grid: its place in the grid's order, its cell and seed, its name
    (the results folder under the sweep's folder, unique in the grid)."""

    index: int
    cell: tuple[tuple[str, Any], ...]
    seed: int
    name: str

    @property
    def cell_dict(self) -> Cell:
        return dict(self.cell)


def grid_cells(grid: SweepGrid) -> list[tuple[tuple[str, Any], ...]]:
    """Every cell, outermost dimension first (the order of sweep.json's cells)."""
    cells: list[tuple[tuple[str, Any], ...]] = [()]
    for dim in active_dimensions(grid):
        cells = [(*c, (dim.key, v)) for c in cells for v in (dim.values(grid) or [])]
    return cells


def grid_runs(grid: SweepGrid) -> list[GridRun]:
    """Every run of the grid in its canonical order: cell by cell, seeds innermost."""
    by_key = {d.key: d for d in DIMENSIONS}
    runs: list[GridRun] = []
    for cell in grid_cells(grid):
        stem = "-".join(by_key[k].slug(v) for k, v in cell)
        for seed in grid.seeds:
            runs.append(GridRun(len(runs), cell, seed, f"{stem}-seed{seed}"))
    return runs


def run_scenario(base: Scenario, grid: SweepGrid, run: GridRun) -> Scenario:
    """The scenario of one grid run: lockstep on the grid's transport (memory by default),
    the cell's values, the grid's faults and (with ``random_obstacles``) the run seed's
    obstacle field."""
    by_key = {d.key: d for d in DIMENSIONS}
    kwargs: dict[str, Any] = {}
    faults = list(grid.faults)
    radio: dict[str, Any] = {}
    wind: dict[str, Any] = {}
    for key, value in run.cell:
        extra = dict(by_key[key].overrides(value, grid, base))
        faults += extra.pop("faults", [])
        radio.update(extra.pop("radio", {}))
        wind.update(extra.pop("wind", {}))
        kwargs.update(extra)
    sc = with_overrides(base, seed=run.seed, transport=grid.transport, clock="lockstep",
                        faults=faults or None, **kwargs)
    if radio:
        sc = sc.with_radio(**radio)
    if wind:
        sc = sc.with_wind(**wind)
    if grid.random_obstacles is not None:
        sc = with_random_obstacles(sc, grid.random_obstacles)
    return sc


def plan_digest(bases: Sequence[Scenario], grid: SweepGrid) -> str:
    """A digest of what a sweep flies (its base scenario, or each seed's with
    ``--random-scenario``, and its grid): two shards or two sessions of one sweep have the
    same digest."""
    text = json.dumps({"scenarios": [b.model_dump(mode="json") for b in bases],
                       "grid": grid.model_dump(mode="json")}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()
