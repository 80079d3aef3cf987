"""The scenario reference cannot rot: every field of every scenario model is documented in
docs/scenario.md, and the minimal file shown there validates and flies."""

from __future__ import annotations

import asyncio
import re
import tomllib
from pathlib import Path

import pytest
from pydantic import BaseModel

from swarm_async import scenario as schema
from swarm_async.scenario import parse_scenario, with_overrides

DOC = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"


def models() -> list[type[BaseModel]]:
    return [
        obj for obj in vars(schema).values()
        if isinstance(obj, type) and issubclass(obj, schema.Strict) and obj is not schema.Strict
    ]


@pytest.mark.parametrize("model", models(), ids=lambda m: m.__name__)
def test_every_field_of_every_model_is_in_a_docs_table(model):
    documented = set()
    for line in DOC.read_text(encoding="utf-8").splitlines():
        if line.startswith("|"):  # a table row: the key is in one of its first two cells
            documented |= set(re.findall(r"`([a-z_0-9]+)`", "|".join(line.split("|")[1:3])))
    missing = sorted(set(model.model_fields) - documented)
    assert not missing, f"{model.__name__}: fields not in a table of docs/scenario.md: {missing}"


def minimal_file() -> str:
    text = DOC.read_text(encoding="utf-8")
    section = text.split("## A minimal complete file", 1)[1]
    return re.search(r"```toml\n(.*?)```", section, re.S).group(1)


async def test_the_minimal_file_in_the_docs_validates_and_flies(tmp_path):
    from agents.runner import run_single_process

    sc = parse_scenario(tomllib.loads(minimal_file()), "docs/scenario.md")
    assert sc.transport.kind == "zenoh" and sc.clock.mode == "lockstep"  # the stated defaults
    sc = with_overrides(sc, transport="memory")
    async with asyncio.timeout(60):
        outcome = await run_single_process(sc, tmp_path / "run")
    s = outcome.summary
    assert s.complete and s.ticks == sc.run.ticks
    assert s.formation.settle_time_s is not None
