"""The clean reference every attack test compares with: Paper Example I, lockstep, the
attack tests' flight, in memory (memory = Zenoh = launch = hosts, tests/agents)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.agents.conftest import EXAMPLE1, example1, run_in_memory

FLIGHT_S = 8.0  # simulated seconds of every attack test (16 ticks of Example I)
# The forger is a process the lockstep run does not wait for: its copies answering the last
# few predictions can reach a receiver after the receiver's last tick, when nothing counts
# them any more. The bounds therefore take the rounds the forger had answered when the run
# ended (forger_rounds_by), less this many still on their way. Unloaded, one round of 15
# arrives late; in a loaded CI run (other tests beside it on two cores) three did. A
# receiver counts the copies of every other round.
LATE_ROUNDS = 4


def forger_rounds_by(progress: Path, end: float) -> int:
    """The rounds a forger's progress file (``--progress``) says it had answered by the
    monotonic time ``end`` (its last line before it)."""
    lines = [(float(a), int(b)) for a, b in
             (line.split() for line in progress.read_text().splitlines() if line)]
    return max((n for stamp, n in lines if stamp <= end), default=0)


@pytest.fixture(scope="session")
def clean_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("clean-flight") / "run"
    outcome = run_in_memory(example1(duration_s=FLIGHT_S), out, scenario_file=EXAMPLE1)
    assert not outcome.interrupted
    return out
