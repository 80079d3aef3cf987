"""docs/benchmarks.md is what docs/bench/*.json say (written by bench/make_benchmarks_md.py,
never by hand), and a bench's real ``--json`` output goes into it unchanged."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]


def _maker() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_benchmarks_md", ROOT / "bench" / "make_benchmarks_md.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_benchmarks_md_is_written_from_the_bench_json() -> None:
    maker = _maker()
    assert (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8") == maker.render(), (
        "docs/benchmarks.md differs from docs/bench/*.json: run python bench/make_benchmarks_md.py")


def test_every_section_has_its_bench_and_every_kept_json_a_section() -> None:
    maker = _maker()
    assert set(maker.SECTIONS) == set(maker.COMMANDS)
    for name, cmd in maker.COMMANDS.items():
        script = ROOT / next(part for part in cmd if part.startswith("bench/"))
        assert script.exists(), script
        assert '"--json"' in script.read_text(encoding="utf-8"), f"{script} has no --json"
    kept = {p.stem for p in (ROOT / "docs" / "bench").glob("*.json")}
    assert kept <= set(maker.SECTIONS), kept - set(maker.SECTIONS)  # no JSON left unread


def test_a_measured_run_goes_into_the_page(tmp_path: Path) -> None:
    """bench_runs.py --json on a short run, kept as the maker keeps it, rendered."""
    done = subprocess.run(
        [sys.executable, "bench/bench_runs.py", "scenarios/paper_example1.toml", "--duration", "5",
         "--json"], cwd=ROOT, capture_output=True, text=True, timeout=300, check=True)
    result = json.loads(done.stdout)
    row = result["rows"][0]
    assert (row["scenario"], row["sim_s"], row["complete"]) == ("paper_example1", 5.0, True)
    (tmp_path / "runs.json").write_text(json.dumps(
        {"command": "python bench/bench_runs.py --json", "measured": "now", "result": result}))
    text = _maker().render(tmp_path)
    assert f"| paper_example1 | {row['trigger']} | 5 | {row['wall_s']:.1f} |" in text
    assert "## One solve" not in text  # only the sections whose JSON is there
