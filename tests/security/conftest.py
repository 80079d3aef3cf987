"""The clean reference every attack test compares with: Paper Example I, lockstep, the
attack tests' flight, in memory (memory = Zenoh = launch = hosts, tests/agents)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.agents.conftest import EXAMPLE1, example1, run_in_memory

FLIGHT_S = 8.0  # simulated seconds of every attack test (16 ticks of Example I)


@pytest.fixture(scope="session")
def clean_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("clean-flight") / "run"
    outcome = run_in_memory(example1(duration_s=FLIGHT_S), out, scenario_file=EXAMPLE1)
    assert not outcome.interrupted
    return out
