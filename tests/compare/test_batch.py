"""The batch runner shared by compare, sweep and the bench tables: inline or in worker
processes, the same summaries in the same order."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from agents.batch import BatchRun, fly_batch, fly_batch_sync
from agents.compare import compare
from swarm_async.scenario import load_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "scenarios" / "paper_example2_case_a.toml"
#: what differs between two flights of one seed: the wall clock and the random run id
WALL_CLOCK = {"run_id", "wall_time_s", "join_wait_s", "solve_time_ms"}


def batch(out: Path) -> list[BatchRun]:
    base = with_overrides(load_scenario(CASE_A), duration_s=10.0, transport="memory",
                          clock="lockstep", loss=0.2, delay_ticks=1)
    return [BatchRun(with_overrides(base, seed=seed), out / f"seed{seed}", CASE_A)
            for seed in (1, 2, 3)]


def test_one_job_and_two_give_the_same_summaries_in_order(tmp_path: Path) -> None:
    inline = fly_batch_sync(batch(tmp_path / "inline"), jobs=1)
    pooled = fly_batch_sync(batch(tmp_path / "pooled"), jobs=2)
    assert [s.seed for s in inline] == [s.seed for s in pooled] == [1, 2, 3]
    dumps = [[{k: v for k, v in s.model_dump().items() if k not in WALL_CLOCK} for s in run]
             for run in (inline, pooled)]
    assert dumps[0] == dumps[1]
    assert dumps[0][0] != dumps[0][1]  # the seeds differ, so a mix-up would show
    for seed in (1, 2, 3):
        a = (tmp_path / "inline" / f"seed{seed}" / "trajectory.csv").read_bytes()
        assert a == (tmp_path / "pooled" / f"seed{seed}" / "trajectory.csv").read_bytes()


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True])
def test_a_bad_job_count_is_refused(tmp_path: Path, jobs: object) -> None:
    with pytest.raises(ValueError, match="jobs"):
        fly_batch_sync(batch(tmp_path), jobs=jobs)  # type: ignore[arg-type]


def test_compare_with_two_jobs_writes_the_same_comparison(tmp_path: Path) -> None:
    sc = with_overrides(load_scenario(CASE_A), duration_s=10.0)

    async def both() -> tuple[dict, dict]:
        async with asyncio.timeout(300):
            one = await compare(sc, [1, 2], tmp_path / "one", CASE_A, jobs=1)
            two = await compare(sc, [1, 2], tmp_path / "two", CASE_A, jobs=2)
        return one, two

    one, two = asyncio.run(both())
    assert one == two
    assert [p["seed"] for p in one["per_seed"]] == [1, 2]
    assert one["per_seed"][0]["event_solves"] < one["per_seed"][0]["time_solves"]
    assert (tmp_path / "one" / "compare.md").read_text() == (tmp_path / "two" / "compare.md").read_text()
