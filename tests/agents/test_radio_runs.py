"""A run on a radio network with a transmit capacity, in wind, with noisy sensing: still one
log per seed -- twice in memory, over Zenoh in one process and as separate processes under
``launch`` -- because the radio's link-loss input a UAV meets is the one its world told it
for the tick before the send tick, each sender's queue is computed from its own messages in
order, and the wind and the sensing noise are drawn by the world from their own streams."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_async.scenario import load_scenario
from tests.agents.conftest import ROOT, events_of, run_cli, summary_of
from tests.agents.test_same_log_everywhere import PER_RUN, timing_fallbacks
from tests.core._toml import dump

EXAMPLE3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"


def rough_sky(tmp_path: Path) -> Path:
    """Example III with 20 s of radio (capacity below a prediction per tick: ~1250 B/s in
    the compact wire format), wind and sensing noise."""
    data = load_scenario(EXAMPLE3).model_dump(mode="json")
    data["run"]["duration_s"] = 20.0
    data["clock"]["deadline_s"] = 120.0  # a lockstep wait no loaded machine runs out of
    data["network"]["radio"] = {"shadowing_std_db": 6.0, "range_m": 300.0,
                                "capacity_bps": 1100.0, "queue_messages": 3}
    data["world"]["wind"] = {"speed_mps": 5.0, "direction_deg": 120.0,
                             "turbulence_w20_mps": 15.4}
    data["world"]["sensing"] = {"position_std_m": 1.0, "speed_std_mps": 0.2,
                                "heading_std_deg": 0.5}
    return dump(data, tmp_path / "rough_sky.toml")


@pytest.mark.zenoh
@pytest.mark.multiprocess
def test_radio_wind_and_noise_write_the_same_log_everywhere_and_twice(tmp_path: Path) -> None:
    scenario = rough_sky(tmp_path)
    runs = {"memory": ["run", str(scenario), "--transport", "memory"],
            "again": ["run", str(scenario), "--transport", "memory"],
            "zenoh": ["run", str(scenario), "--transport", "zenoh"],
            "launch": ["launch", str(scenario)]}
    for name, args in runs.items():
        r = run_cli([*args, "--no-dashboard", "--out", str(tmp_path / name)], timeout=240,
                    cwd=tmp_path)
        assert r.returncode == 0, (name, r.stderr)
    ref = tmp_path / "memory"
    s_ref = summary_of(ref)
    assert s_ref.network is not None
    net = s_ref.network.values()
    assert sum(u.radio_lost for u in net) > 0
    assert sum(u.queued for u in net) > 0 and sum(u.queue_full for u in net) > 0
    assert all(u.bytes_sent > 0 for u in net)
    quality = [e for e in events_of(ref) if e["type"] == "link_quality"]
    assert quality and set(quality[0]["loss"]) == {"2>1", "1>2", "2>3", "3>2"}
    assert set(quality[0]["wind_mps"]) == {"1", "2", "3"}
    for name in ("again", "zenoh", "launch"):
        out = tmp_path / name
        assert (out / "trajectory.csv").read_bytes() == (ref / "trajectory.csv").read_bytes(), \
            (name, timing_fallbacks(out))
        assert summary_of(out).model_dump(exclude=PER_RUN) == s_ref.model_dump(exclude=PER_RUN)
