"""The README is a front page that cannot rot: short, the two quick-start commands as they
are, every command of its table a real sub-command (and every sub-command in the table),
every shipped scenario listed and valid, every link and picture present, every test path
it names a file."""

from __future__ import annotations

import re
from pathlib import Path

from swarm_async.cli import build_parser
from swarm_async.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _section(title: str) -> str:
    return README.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]


def test_the_readme_is_short() -> None:
    assert len(README.splitlines()) <= 150


def test_the_quick_start_is_the_two_commands() -> None:
    block = re.search(r"```bash\n(.*?)```", _section("Quick start"), re.S)
    assert block is not None
    assert block.group(1).splitlines() == [
        "pip install . && swarm-async run scenarios/paper_example1.toml",
        "pip install -e '.[test]' && pytest",
    ]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "pip install -e '.[test]' && pytest\n" in ci  # CI runs exactly the README's command
    assert "SWARM_SLOW_SEEDS=10 pytest -m slow" in README  # the full form, named


def test_the_commands_table_is_the_parsers_sub_commands() -> None:
    rows = [line for line in _section("Commands").splitlines() if line.startswith("| `swarm-async ")]
    named = {re.match(r"\| `swarm-async ([a-z-]+)", line).group(1) for line in rows}  # type: ignore[union-attr]
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert named == set(sub.choices), (named ^ set(sub.choices))


def test_every_shipped_scenario_is_listed_and_valid() -> None:
    table = _section("Shipped scenarios")
    listed = set(re.findall(r"`scenarios/([a-z0-9_]+\.toml)`", table))
    listed |= {f"paper_example2_case_{c}.toml" for c in "abcd"} if "case_a" in table else set()
    shipped = {p.name for p in (ROOT / "scenarios").glob("*.toml")}
    assert listed == shipped, listed ^ shipped
    for name in sorted(shipped):
        load_scenario(ROOT / "scenarios" / name)


def test_every_link_picture_and_test_path_exists() -> None:
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        assert (ROOT / target).exists(), target
    for path in re.findall(r"(tests/[\w/]+\.py)", README):
        assert (ROOT / path).exists(), path
    for path in re.findall(r"(bench/[\w/]+\.(?:py|sh))", README):
        assert (ROOT / path).exists(), path
