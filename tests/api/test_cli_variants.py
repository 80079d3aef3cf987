"""The command line's side of plug-ins and solvers: an unknown controller or solver is exit 2
naming the field and the registered names; ``sweep``/``compare --controller/--solver`` fly
each variant on the same seeds and put them side by side."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm_async.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"


def _with(tmp_path: Path, extra: str, replace: tuple[str, str] = ("", "")) -> Path:
    text = EXAMPLE1.read_text()
    if replace[0]:
        text = text.replace(*replace)
    path = tmp_path / "scenario.toml"
    path.write_text(text + extra)
    return path


@pytest.mark.parametrize("command", ["validate", "run"])
def test_an_unknown_controller_is_exit_2_naming_the_field_and_the_names(
    tmp_path: Path, command: str, capsys: pytest.CaptureFixture[str],
) -> None:
    file = _with(tmp_path, '\n[controller]\nkind = "no_such_law"\n')
    args = [command, str(file)] + (["--no-dashboard", "--out", str(tmp_path / "run")]
                                   if command == "run" else [])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "controller.kind: unknown controller 'no_such_law'" in err
    assert "consensus_pd" in err and "vtg_dmpc" in err
    assert not (tmp_path / "run").exists()


def test_an_unknown_solver_is_exit_2_naming_the_field_and_the_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    file = _with(tmp_path, "", ("[mpc]\n", '[mpc]\nsolver = "newton"\n'))
    assert main(["validate", str(file)]) == 2
    assert "mpc.solver: Input should be 'pso' or 'sqp'" in capsys.readouterr().err


def test_sweep_puts_two_controllers_side_by_side_on_the_same_seeds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "sweep"
    code = main(["sweep", str(EXAMPLE1), "--controller", "vtg_dmpc,consensus_pd", "--loss", "0.2",
                 "--delay-ticks", "1", "--seeds", "1", "--first-seed", "4", "--duration", "6",
                 "--jobs", "1", "--out", str(out)])
    assert code == 0
    combined = json.loads((out / "side_by_side.json").read_text())
    assert list(combined["variants"]) == ["vtg_dmpc", "consensus_pd"]
    for label, result in combined["variants"].items():
        assert result["seeds"] == [4]
        flown = json.loads((out / label / "loss0.2-delay1-seed4" / "scenario.json").read_text())
        assert flown["controller"]["kind"] == label
    assert "| 0.2 | 1 | consensus_pd |" in (out / "side_by_side.md").read_text()


def test_compare_puts_two_controllers_side_by_side(tmp_path: Path) -> None:
    out = tmp_path / "compare"
    code = main(["compare", str(EXAMPLE1), "--controller", "vtg_dmpc,consensus_pd", "--seeds", "1",
                 "--duration", "4", "--out", str(out)])
    assert code == 0
    text = (out / "side_by_side.md").read_text()
    assert "| consensus_pd | time-triggered (E1) |" in text
    assert (out / "vtg_dmpc" / "compare.json").exists()


def test_a_variant_named_twice_is_exit_2(tmp_path: Path) -> None:
    assert main(["sweep", str(EXAMPLE1), "--solver", "pso,pso", "--out", str(tmp_path)]) == 2
