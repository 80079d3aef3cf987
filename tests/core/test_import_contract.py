"""The layers' import contract (tests/import_contract.py, docs/architecture.md): the tree
keeps it, and a copy of the tree with an upward import, a results model on the wire or a
cycle breaks it, named in the checker's output."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.import_contract import PACKAGES, cycles, report, violations

ROOT = Path(__file__).resolve().parents[2]


def test_the_tree_keeps_the_import_contract() -> None:
    holds, text = report(ROOT)
    assert holds, text
    assert "0 layer violations, 0 import cycles" in text


@pytest.fixture
def tree_copy(tmp_path: Path) -> Path:
    """The three packages' sources copied under ``tmp_path``."""
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    assert report(tmp_path)[0]
    return tmp_path


def _append(file: Path, text: str) -> None:
    file.write_text(file.read_text(encoding="utf-8") + "\n\n" + text, encoding="utf-8")


def _run(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tests.import_contract", "--root", str(root)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)


def test_the_contract_fails_on_upward_imports_and_names_them(tree_copy: Path) -> None:
    # a lazy import inside a function counts: the scheme reaching up into the agents
    _append(tree_copy / "swarm_async" / "metrics.py",
            "def _sneak() -> None:\n    from agents import runner  # noqa: F401\n")
    # TYPE_CHECKING imports count: the wire naming a results-file model
    _append(tree_copy / "transport" / "keys.py",
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
            "    from swarm_async.summary import RunSummary  # noqa: F401\n")
    # the agents importing the view
    _append(tree_copy / "agents" / "uav.py", "import swarm_async.view.dashboard  # noqa: F401\n")
    # importlib with a literal name counts too
    _append(tree_copy / "swarm_async" / "scene.py",
            "import importlib\n_t = importlib.import_module('transport.memory')\n")
    result = _run(tree_copy)
    assert result.returncode == 1, result.stdout
    out = result.stdout
    assert "swarm_async/metrics.py" in out and "swarm_async.metrics (scheme) imports agents.runner" in out
    assert "transport.keys (transport) imports swarm_async.summary" in out
    assert "agents.uav (agents) imports swarm_async.view.dashboard (view)" in out
    assert "swarm_async.scene (scheme) imports transport.memory (transport)" in out
    assert out.count("layer violation:") == 4
    assert "import cycle: " in out  # metrics -> agents.runner -> ... -> metrics


def test_the_contract_lists_an_import_cycle(tree_copy: Path) -> None:
    # agents.join imports agents.roles; the other way round closes a loop
    _append(tree_copy / "agents" / "roles.py",
            "def _back() -> None:\n    import agents.join  # noqa: F401\n")
    assert cycles(tree_copy) == [["agents.join", "agents.roles", "agents.join"]]
    result = _run(tree_copy)
    assert result.returncode == 1
    assert "import cycle: agents.join -> agents.roles -> agents.join" in result.stdout


def test_only_the_lazy_api_re_export_of_the_package_is_allowed(tree_copy: Path) -> None:
    api = tree_copy / "swarm_async" / "api.py"
    api.write_text("from agents.runner import run_single_process  # noqa: F401\n", encoding="utf-8")
    init = tree_copy / "swarm_async" / "__init__.py"
    _append(init, "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                  "    from swarm_async.api import run_single_process  # noqa: F401\n"
                  "def __getattr__(name: str) -> object:\n"
                  "    from swarm_async import api\n    return getattr(api, name)\n")
    assert violations(tree_copy) == [] and cycles(tree_copy) == []
    _append(init, "from swarm_async.api import run_single_process  # noqa: F401,E402\n")
    assert [v.split(": ", 1)[1] for v in violations(tree_copy)] == [
        "swarm_async (scheme) imports swarm_async.api (front)"]


def test_validate_loads_no_agent_transport_or_view() -> None:
    """The command line imports the layers below it inside the commands that need them:
    ``validate`` runs on the scheme alone (no agents, transport, Zenoh or view; the
    controller registry it checks ``[controller] kind`` against loads the kernel)."""
    code = ("import sys; from swarm_async.cli import main; "
            "code = main(['validate', 'scenarios/paper_example1.toml']); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'agents', 'transport', 'zenoh', 'rich'} | "
            "{m for m in sys.modules if m.startswith('swarm_async.view')})); sys.exit(code)")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]", result.stdout
