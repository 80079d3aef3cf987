"""Controller plug-ins (swarm_async.controllers): a plug-in defined here, not in the package,
flies Example I through the Python registry (memory, Zenoh) and through a real entry point
(``launch``: separate OS processes), and is judged by the same survival verdict; the
shipped baseline flies; unknown names are refused naming the field and the registered names."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import swarm_async as s
from agents.sweep import verdict
from swarm_async.controllers import (
    ControlInput,
    ControlOutput,
    ControllerSetup,
    controller_names,
    register_controller,
    unregister_controller,
)
from swarm_async.controllers.registry import UnknownControllerError, make_controller
from swarm_async.scenario import Scenario, ScenarioError
from swarm_async.summary import RunSummary

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE1 = ROOT / "scenarios" / "paper_example1.toml"
#: long enough to settle (about 8.5 s) and hold the settle threshold for settle_hold_s (10 s)
DURATION_S = 25.0

# The plug-in: the VTG-DMPC's FHOCP solved by the PSO through the protocol only (the
# problem, the warm start and the seeded generator it is handed), without the escape
# manoeuvres of the built-in controller, searching as the built-in does in hard mode
# (swarm_async.kernel.solve_fhocp_in_speed_band: the plain model first, saturated when the
# best plan leaves [v_min, v_max]). The same source is installed as a module with an entry
# point for the launch test.
PLUGIN_SOURCE = '''
from swarm_async.controllers import ControlInput, ControlOutput, ControllerSetup
from swarm_async.kernel import solve_fhocp_in_speed_band


class ProtocolPso:
    """The FHOCP by the PSO, seen through the plug-in protocol."""

    triggers = None  # the scenario's [trigger] conditions

    def __init__(self, setup: ControllerSetup) -> None:
        self.pso = setup.scenario.pso
        self.calls = 0

    def plan(self, inp: ControlInput) -> ControlOutput:
        self.calls += 1
        result = solve_fhocp_in_speed_band(inp.problem, self.pso, inp.rng, inp.previous_plan,
                                           inp.ts_s, inp.limits.v_min, inp.limits.v_max)
        return ControlOutput(result.best)
'''
namespace: dict[str, object] = {}
exec(compile(PLUGIN_SOURCE, __file__ + ":PLUGIN_SOURCE", "exec"), namespace)
ProtocolPso = namespace["ProtocolPso"]


def _env(*extra: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(str(p) for p in (ROOT, *extra))}


@pytest.fixture
def protocol_pso() -> Iterator[str]:
    register_controller("test_protocol_pso", ProtocolPso)  # type: ignore[arg-type]
    yield "test_protocol_pso"
    unregister_controller("test_protocol_pso")


def _example1(kind: str) -> Scenario:
    return s.load(EXAMPLE1).with_duration(DURATION_S).with_patch({"controller": {"kind": kind}})


def _survives(summary: RunSummary, scenario: Scenario) -> None:
    assert verdict(summary, scenario) == []
    assert summary.complete and summary.ticks == scenario.run.ticks


@pytest.mark.zenoh
def test_a_plugin_registered_in_python_flies_example1_over_memory_and_zenoh(
    protocol_pso: str,
) -> None:
    scenario = _example1(protocol_pso)
    native = s.simulate(_example1("vtg_dmpc"), transport="memory")
    over_memory = s.simulate(scenario, transport="memory")
    over_zenoh = s.simulate(scenario, transport="zenoh")
    for run in (over_memory, over_zenoh):
        _survives(run.summary, run.scenario)
    log = "trajectory.csv"
    # lockstep: the same log over both transports, and (no plan of Example I is infeasible,
    # so the built-in never escapes) the same as the built-in VTG-DMPC's, solve for solve
    assert (over_memory.out_dir / log).read_bytes() == (over_zenoh.out_dir / log).read_bytes()
    assert (over_memory.out_dir / log).read_bytes() == (native.out_dir / log).read_bytes()


def test_the_plugin_gets_aligned_neighbours_the_target_and_the_constraints(
    protocol_pso: str,
) -> None:
    seen: list[ControlInput] = []

    class Recording:
        triggers = ("E1",)

        def __init__(self, setup: ControllerSetup) -> None:
            self.inner = ProtocolPso(setup)  # type: ignore[operator]

        def plan(self, inp: ControlInput) -> ControlOutput:
            seen.append(inp)
            out: ControlOutput = self.inner.plan(inp)
            return out

    register_controller("test_recording", Recording)  # type: ignore[arg-type]
    try:
        run = s.simulate(_example1("test_recording").with_duration(5.0).with_network(delay_ticks=2))
    finally:
        unregister_controller("test_recording")
    ticks = run.scenario.run.ticks
    assert len(seen) == 3 * ticks  # E1: asked every tick
    later = [i for i in seen if i.tick >= 4]
    assert later and all(n.age_ticks == 3 for i in later for n in i.neighbours.values())
    apex = [i for i in seen if i.uav == 2]
    assert all(i.target.is_tracker and i.target.tracking_points is not None for i in apex)
    wing = next(i for i in seen if i.uav == 1 and i.tick == 6)
    assert set(wing.neighbours) == {2} and wing.neighbours[2].distance_m == 150.0
    assert wing.neighbours[2].states.shape == (run.scenario.mpc.horizon + 1, 4)
    assert wing.fired == ("E1",)
    crash = np.tile([0.0, 0.0], (run.scenario.mpc.horizon, 1))
    here = wing.state[:2]
    towards = wing.neighbours[2].states[0, :2] - here
    assert wing.violation(crash) >= 0.0 and wing.cost(crash) > 0.0
    assert wing.rollout(crash).shape == (run.scenario.mpc.horizon + 1, 4)
    assert np.hypot(*towards) > 0.0


@pytest.mark.multiprocess
@pytest.mark.zenoh
def test_a_plugin_installed_as_an_entry_point_flies_under_launch(tmp_path: Path) -> None:
    site = tmp_path / "site"
    site.mkdir()
    (site / "swarm_test_plugin.py").write_text(PLUGIN_SOURCE)
    info = site / "swarm_test_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: swarm-test-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[swarm_async.controllers]\ntest_entry_pso = swarm_test_plugin:ProtocolPso\n")
    scenario = _example1("vtg_dmpc").with_patch({"controller": {"kind": "test_entry_pso"}})
    file = tmp_path / "example1_plugin.toml"
    file.write_text(EXAMPLE1.read_text().replace("duration_s = 205.0", f"duration_s = {DURATION_S}")
                    + '\n[controller]\nkind = "test_entry_pso"\n')
    out = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-m", "swarm_async.cli", "launch", str(file), "--no-dashboard",
         "--out", str(out)],
        cwd=tmp_path, env=_env(site), capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    summary = RunSummary.read(out / "summary.json")
    assert summary.deployment == "multi-process"
    _survives(summary, scenario)
    assert '"kind": "test_entry_pso"' in (out / "scenario.json").read_text()
    # lockstep: one OS process per UAV flies the log the built-in flies in one process
    native = s.simulate(_example1("vtg_dmpc"), transport="memory")
    log = "trajectory.csv"
    assert (out / log).read_bytes() == (native.out_dir / log).read_bytes()
    # found in a fresh interpreter through the entry point alone
    probe = subprocess.run(
        [sys.executable, "-c", "from swarm_async.controllers import controller_names; "
         "print(controller_names())"], env=_env(site), capture_output=True, text=True, timeout=60)
    assert "test_entry_pso" in probe.stdout


def test_the_shipped_baseline_flies_example1_and_survives() -> None:
    run = s.simulate(_example1("consensus_pd").with_duration(40.0))  # settles in ~18 s
    _survives(run.summary, run.scenario)
    assert "consensus_pd" in controller_names()


def test_an_unknown_controller_names_the_field_and_the_registered_names() -> None:
    scenario = _example1("no_such_controller")
    with pytest.raises(ScenarioError) as caught:
        s.simulate(scenario)
    (problem,) = caught.value.problems
    assert problem.startswith("controller.kind: unknown controller 'no_such_controller'")
    assert "vtg_dmpc" in problem and "consensus_pd" in problem
    with pytest.raises(UnknownControllerError):
        make_controller(1, scenario, np.random.default_rng(0))


def test_a_controller_path_is_not_a_name() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.kind"):
        _example1("tests/evil.py:Controller")


def test_a_plugin_returning_no_plan_is_an_error_naming_it() -> None:
    class Broken:
        triggers = None

        def __init__(self, setup: ControllerSetup) -> None:
            pass

        def plan(self, inp: ControlInput) -> ControlOutput:
            return ControlOutput(np.zeros((3, 2)))

    register_controller("test_broken", Broken)  # type: ignore[arg-type]
    try:
        with pytest.raises(Exception, match="controller 'test_broken' of UAV"):
            s.simulate(_example1("test_broken").with_duration(2.0))
    finally:
        unregister_controller("test_broken")
