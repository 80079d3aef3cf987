"""The sweep's radio-range and wind-speed dimensions (swarm_async/sweep_grid.py): run names,
and each run's scenario carries its cell's [network.radio] range and [world.wind] speed."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_async.scenario import ScenarioError, load_scenario
from swarm_async.sweep_grid import SweepGrid, grid_runs, run_scenario

ROOT = Path(__file__).resolve().parents[2]
WEDGE = load_scenario(ROOT / "scenarios" / "wedge5.toml")
WINDY = load_scenario(ROOT / "scenarios" / "windy_wedge.toml")


def test_range_and_wind_are_grid_dimensions_outside_the_seeds():
    grid = SweepGrid(seeds=[1, 2], losses=[0.0], delays=[0], ranges_m=[200.0, 400.0],
                     winds_mps=[0.0, 6.0])
    names = [r.name for r in grid_runs(grid)]
    assert names[:3] == ["loss0-delay0-range200-wind0-seed1", "loss0-delay0-range200-wind0-seed2",
                         "loss0-delay0-range200-wind6-seed1"]
    assert len(names) == 8 == len(set(names))


def test_a_run_gets_its_cells_radio_range_and_wind_speed():
    grid = SweepGrid(seeds=[3], losses=[0.1], delays=[0], ranges_m=[250.0], winds_mps=[4.0])
    (run,) = grid_runs(grid)
    sc = run_scenario(WEDGE, grid, run)  # no radio, no wind in the file: their defaults
    assert sc.network.radio is not None and sc.network.radio.range_m == 250.0
    assert sc.network.radio.tx_power_dbm == 16.0206
    assert sc.world.wind is not None and sc.world.wind.speed_mps == 4.0
    assert sc.world.wind.turbulence_w20_mps == 0.0
    assert sc.run.seed == 3 and sc.network.default.loss.probability == 0.1
    windy = run_scenario(WINDY, grid, run)  # the file's direction and turbulence are kept
    assert windy.world.wind.speed_mps == 4.0 and windy.world.wind.direction_deg == 90.0
    assert windy.world.wind.turbulence_w20_mps == 7.7


def test_a_sweep_without_those_dimensions_leaves_the_scenario_alone():
    grid = SweepGrid(seeds=[1], losses=[0.0], delays=[0])
    sc = run_scenario(WEDGE, grid, grid_runs(grid)[0])
    assert sc.network.radio is None and sc.world.wind is None


def test_a_bad_range_names_the_field():
    grid = SweepGrid(seeds=[1], losses=[0.0], delays=[0], ranges_m=[-5.0])
    with pytest.raises(ScenarioError, match="range_m"):
        run_scenario(WEDGE, grid, grid_runs(grid)[0])


def test_a_sweep_over_range_and_wind_flies_and_tabulates_its_cells(tmp_path):
    """Example I for 3 s: a 60 m range cuts every link (its UAVs start ~180 m apart), 1000 m
    leaves the path loss alone (at ~180 m, 2.7 dB of margin: about a fifth lost); the wind
    reaches the runs; sweep.md has a column per dimension."""
    from agents.sweep import sweep
    from swarm_async.scenario import with_overrides

    sc = with_overrides(load_scenario(ROOT / "scenarios" / "paper_example1.toml"), duration_s=3.0)
    sc = sc.with_patch({"clock": {"deadline_s": 120.0}})  # no loaded machine misses a tick
    result = sweep(sc, [0.0], [0], [1], tmp_path, ranges_m=[60.0, 1000.0], winds_mps=[5.0])
    cells = {(c["range_m"], c["wind_mps"]): c for c in result["cells"]}
    assert sorted(cells) == [(60.0, 5.0), (1000.0, 5.0)]
    # all lost but those sent at tick 0, which meet no link-loss table yet (one tick of six)
    assert cells[(60.0, 5.0)]["dropped_share"] == pytest.approx(5 / 6, abs=0.04)
    assert 0.05 < cells[(1000.0, 5.0)]["dropped_share"] < 0.5
    copy = (tmp_path / "loss0-delay0-range60-wind5-seed1" / "scenario.json").read_text()
    assert '"range_m": 60.0' in copy and '"speed_mps": 5.0' in copy
    table = (tmp_path / "sweep.md").read_text()
    assert "| range m | wind m/s |" in table
    assert sum(1 for line in table.splitlines() if line.startswith("| scenario | 0 | 0 | 60 | 5 |")) == 1


def test_sweep_command_names_a_bad_range_or_wind_before_running(tmp_path):
    import subprocess
    import sys

    cli = Path(sys.executable).with_name("swarm-async")
    for option, values, field in (("--range-m", "200,-3", "network.radio.range_m"),
                                  ("--wind-mps", "5,-1", "world.wind.speed_mps")):
        out = tmp_path / option.strip("-")
        r = subprocess.run([str(cli), "sweep", str(ROOT / "scenarios" / "wedge5.toml"), "--loss", "0",
                            "--delay-ticks", "0", option, values, "--seeds", "1", "--out", str(out)],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        assert f"{option} -" in r.stderr and field in r.stderr
        assert not out.exists()
