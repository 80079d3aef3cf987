"""Slices of a sweep's grid (``--shard I/N``) and where its runs fly (``--backend``): the
small facts the command line needs to parse a sweep's options, apart from the grid itself
(swarm_async/sweep_grid.py), so building the parser loads no solver code."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

__all__ = ["BACKENDS", "WHOLE", "Shard", "parse_shard"]

#: where a sweep's runs can fly (agents/sweep_backends.py): worker processes, Ray tasks
BACKENDS = ("processes", "ray")


class _Positioned(Protocol):
    @property
    def index(self) -> int: ...


RunT = TypeVar("RunT", bound=_Positioned)


@dataclass(frozen=True)
class Shard:
    """The ``index``-th (1-based) of ``count`` slices of a grid: every run whose canonical
    position is ``index - 1`` modulo ``count`` (so each slice has some of every cell)."""

    index: int
    count: int

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    def holds(self, run: _Positioned) -> bool:
        return run.index % self.count == self.index - 1

    def of(self, runs: Sequence[RunT]) -> list[RunT]:
        return [r for r in runs if self.holds(r)]


WHOLE = Shard(1, 1)


def parse_shard(text: str) -> Shard:
    """``"I/N"`` with 1 <= I <= N; ValueError naming ``--shard`` otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
    if not m or not 1 <= int(m.group(1)) <= int(m.group(2)):
        raise ValueError(f"--shard takes I/N with 1 <= I <= N (e.g. 2/3), got {text!r}")
    return Shard(int(m.group(1)), int(m.group(2)))
