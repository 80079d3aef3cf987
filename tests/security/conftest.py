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
# Since the receipt hub a lockstep flight of Example I takes ~1.7 s, and the forger answers
# its 15 rounds within ~0.6 s of it: on a loaded machine its copies can lag that long, and
# two clean-clone CI runs counted 0 and 16 of ~60 at one receiver though the flight was
# clean. Over several hosts the bound takes the rounds answered this long before the world
# ended (and a second flight if the first still falls short: a miscount fails both).
TRANSIT_S = 0.3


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
