"""Seeds per cell of the ``slow`` sweeps: ``SWARM_SLOW_SEEDS`` when set, else the short form
(:data:`SHORT_SEEDS`), so a bare ``pytest`` is the fast form CI runs. The full form is an
explicit opt-in: ``SWARM_SLOW_SEEDS=10 pytest -m slow``."""

from __future__ import annotations

import os

#: seeds per cell unless ``SWARM_SLOW_SEEDS`` says otherwise
SHORT_SEEDS = 1


def slow_seeds() -> int:
    """Seeds per cell for a slow sweep (``SWARM_SLOW_SEEDS``, default :data:`SHORT_SEEDS`)."""
    return int(os.environ.get("SWARM_SLOW_SEEDS", str(SHORT_SEEDS)))
