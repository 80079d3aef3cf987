"""bench/arc_shape.py runs end to end: every variant of a seed flown, the edge errors on the
arcs and on the lines read from its runs (the figures are not checked)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_arc_shape_reports_each_variant_on_arcs_and_lines() -> None:
    # seed 23 draws a block of 3 whose first line is 1506 m: on its first arc from about 60 s
    done = subprocess.run([sys.executable, "bench/arc_shape.py", "--seeds", "23",
                           "--duration", "75", "--json"], capture_output=True, text=True,
                          cwd=ROOT, timeout=300, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)["23"]
    assert set(result) == {"as drawn", "speed weight / 100", "bearing weight / 10",
                           "E1 (every tick)"}
    for figures in result.values():
        assert figures["arc_median_m"] is not None and figures["line_median_m"] is not None
        assert 0 <= figures["arc_median_m"] <= figures["arc_worst_m"]
