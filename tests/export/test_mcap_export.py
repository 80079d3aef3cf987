"""``run --mcap`` and ``swarm-async export``: the MCAP file read back with the mcap reader
holds the documented channels, one pose per UAV per tick equal to trajectory.csv, the
events and the summary, stamped in simulated time."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.agents.conftest import CLI, EXAMPLE1, ROOT, events_of, rows_of, summary_of
from tests.export.protowire import pose_in_frame
from swarm_async.summary import RunSummary

EXAMPLE3 = ROOT / "scenarios" / "paper_example3_obstacles.toml"
DOC = (ROOT / "docs" / "results-format.md").read_text(encoding="utf-8")


def documented_channels() -> dict[str, tuple[str, str]]:
    """topic pattern -> (schema name, encoding) from docs/results-format.md's MCAP table."""
    section = DOC[DOC.index("## MCAP export"):]
    out = {}
    for m in re.finditer(r"^\| `(/[^`]+)` \| `([\w.]+)` \((\w+)\) \|", section, re.M):
        out[m.group(1)] = (m.group(2), m.group(3))
    return out


def topic_pattern(topic: str) -> str:
    return re.sub(r"/uav/\d+/", "/uav/<id>/", topic)


def read(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(ch.topic, sch, msg) for sch, ch, msg in reader.iter_messages(log_time_order=True)]
    channels = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    encodings = {ch.topic: ch.message_encoding for ch in summary.channels.values()}
    return channels, encodings, messages


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example I, 10 s, memory transport, lockstep, with --mcap (a real CLI process)."""
    out = tmp_path_factory.mktemp("mcap") / "run"
    proc = subprocess.run(
        [str(CLI), "run", str(EXAMPLE1), "--transport", "memory", "--clock", "lockstep",
         "--duration", "10", "--no-dashboard", "--out", str(out), "--mcap"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"mcap: {out / 'run.mcap'} (20 ticks, 60 poses" in proc.stdout
    return out


def test_channels_and_schemas_are_the_documented_ones(exported: Path) -> None:
    doc = documented_channels()
    assert len(doc) == 11
    channels, encodings, _ = read(exported / "run.mcap")
    seen = {topic_pattern(t) for t in channels}
    # all but the handover and link channels (no handover, radio or wind in Example I)
    assert seen == set(doc) - {"/events/handover", "/links"}, seen
    for topic, schema in channels.items():
        name, encoding = doc[topic_pattern(topic)]
        assert schema.name == name, topic
        assert encodings[topic] == encoding
        assert schema.encoding == ("protobuf" if encoding == "protobuf" else "jsonschema")
        if encoding == "json":
            assert json.loads(schema.data)["type"] == "object"


def test_one_pose_per_uav_per_tick_equal_to_the_trajectory(exported: Path) -> None:
    rows = rows_of(exported)
    _, _, messages = read(exported / "run.mcap")
    poses = defaultdict(list)
    for topic, _, msg in messages:
        if m := re.fullmatch(r"/uav/(\d+)/pose", topic):
            poses[int(m.group(1))].append((msg.log_time, pose_in_frame(msg.data)))
    assert sum(len(p) for p in poses.values()) == len(rows) == 60
    by_uav = defaultdict(list)
    for r in rows:
        by_uav[int(r["uav"])].append(r)
    assert sorted(poses) == sorted(by_uav) == [1, 2, 3]
    for uid, mine in poses.items():
        assert len(mine) == len(by_uav[uid]) == 20  # one per tick
        for (log_time, (t, frame, x, y, yaw)), r in zip(mine, by_uav[uid]):
            assert log_time == round(float(r["t"]) * 1e9)  # simulated time
            assert t == pytest.approx(float(r["t"]), abs=1e-9) and frame == "world"
            assert x == pytest.approx(float(r["px"]), abs=1e-6)
            assert y == pytest.approx(float(r["py"]), abs=1e-6)
            assert math.remainder(yaw - float(r["theta"]), 2 * math.pi) == pytest.approx(0, abs=1e-9)


def test_numbers_events_and_summary(exported: Path) -> None:
    rows = rows_of(exported)
    events = events_of(exported)
    _, _, messages = read(exported / "run.mcap")
    counts = Counter(topic_pattern(t) for t, _, _ in messages)
    ticks = 20
    assert counts["/scene/static"] == 1
    assert counts["/scene/swarm"] == counts["/tf"] == counts["/formation"] == ticks
    assert counts["/uav/<id>/numbers"] == len(rows)
    assert counts["/events/solve"] == sum(1 for e in events if e["type"] == "solve")
    assert counts["/events/log"] == sum(1 for e in events if e["type"] not in ("solve", "handover"))
    numbers = [json.loads(m.data) for t, _, m in messages if t == "/uav/2/numbers"]
    row2 = [r for r in rows if r["uav"] == "2"]
    for n, r in zip(numbers, row2):
        assert n["tick"] == int(r["tick"]) and n["px"] == pytest.approx(float(r["px"]))
        assert n["tracker"] is True and n["fired"] == r["fired"] == "E1"
    formation = [json.loads(m.data) for t, _, m in messages if t == "/formation"]
    last = formation[-1]
    assert set(last["distance_error_m"]) == {"2-1", "2-3"} and last["trackers"] == [2]
    assert last["max_abs_distance_error_m"] == max(abs(v) for v in last["distance_error_m"].values())
    (summary,) = [json.loads(m.data) for t, _, m in messages if t == "/summary"]
    assert RunSummary.model_validate(summary) == summary_of(exported)


def test_export_command_of_an_interrupted_folder(exported: Path, tmp_path: Path) -> None:
    """A folder whose last trajectory line was cut: every whole row is exported."""
    import shutil

    run = tmp_path / "cut"
    shutil.copytree(exported, run)
    text = (run / "trajectory.csv").read_text()
    (run / "trajectory.csv").write_text(text[: len(text) - 40])  # cut the last row
    proc = subprocess.run([str(CLI), "export", str(run), "--mcap", str(tmp_path / "x.mcap")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "(20 ticks, 59 poses" in proc.stdout
    _, _, messages = read(tmp_path / "x.mcap")
    assert sum(1 for t, _, _ in messages if t.endswith("/pose")) == 59


def test_obstacles_are_in_the_static_scene(tmp_path: Path) -> None:
    out = tmp_path / "ex3"
    proc = subprocess.run(
        [str(CLI), "run", str(EXAMPLE3), "--transport", "memory", "--duration", "2",
         "--no-dashboard", "--out", str(out), "--mcap"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    _, _, messages = read(out / "run.mcap")
    (static,) = [m.data for t, _, m in messages if t == "/scene/static"]
    for ident in (b"path", b"obstacle-1", b"obstacle-2", b"O1 R 80 m + 50 m"):
        assert ident in static


def test_bad_folder_is_exit_2(tmp_path: Path) -> None:
    proc = subprocess.run([str(CLI), "export", str(tmp_path / "nope")], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "not a results folder" in proc.stderr
    (tmp_path / "empty").mkdir()
    proc = subprocess.run([str(CLI), "export", str(tmp_path / "empty")], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "scenario.json" in proc.stderr


BLOCK_FOXGLOVE = "import sys; sys.modules['foxglove'] = None; from swarm_async.cli import main; sys.exit(main(sys.argv[1:]))"


def test_without_the_viz_extra(tmp_path: Path) -> None:
    """With foxglove-sdk unimportable: the quick-start run works; --mcap and export say
    which extra to install (exit 2)."""
    run = [sys.executable, "-c", BLOCK_FOXGLOVE, "run", str(EXAMPLE1), "--transport", "memory",
           "--duration", "1", "--no-dashboard", "--out", str(tmp_path / "a")]
    ok = subprocess.run(run, capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    for extra in (["--mcap"], ["--foxglove"]):
        proc = subprocess.run(run + extra, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and "pip install 'swarm-async[viz]'" in proc.stderr
    proc = subprocess.run([sys.executable, "-c", BLOCK_FOXGLOVE, "export", str(tmp_path / "a")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "swarm-async[viz]" in proc.stderr


def test_shipped_layout_is_the_generated_one_and_names_exported_topics(exported: Path) -> None:
    from swarm_async.export.layout import layout_json

    shipped = (ROOT / "docs" / "foxglove_layout.json").read_text(encoding="utf-8")
    assert json.loads(shipped) == json.loads(layout_json())
    channels, _, _ = read(exported / "run.mcap")
    named = set(re.findall(r'"(/[a-z/]+)(?:\.|")', shipped))
    assert named and named <= set(channels) | {"/events/handover"}, named - set(channels)


def test_link_quality_and_wind_are_on_the_links_channel(tmp_path: Path) -> None:
    """radio_stretch (radio) in windy_wedge's wind, 3 s: one /links message per second with
    every formation link both ways and the wind at each UAV."""
    from swarm_async.scenario import load_scenario
    from tests.core._toml import dump

    data = load_scenario(ROOT / "scenarios" / "radio_stretch.toml").model_dump(mode="json")
    data["world"]["wind"] = load_scenario(ROOT / "scenarios" / "windy_wedge.toml").world.wind.model_dump()
    scenario = dump(data, tmp_path / "sky.toml")
    out = tmp_path / "sky"
    proc = subprocess.run(
        [str(CLI), "run", str(scenario), "--transport", "memory", "--duration", "3",
         "--no-dashboard", "--out", str(out), "--mcap"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    _, _, messages = read(out / "run.mcap")
    links = [json.loads(m.data) for t, _, m in messages if t == "/links"]
    assert [m["tick"] for m in links] == [0, 2, 4]
    events = [e for e in events_of(out) if e["type"] == "link_quality"]
    for msg, event in zip(links, events, strict=True):
        assert msg["loss"] == event["loss"] and len(msg["edges"]) == 8
        assert {(e["link"], e["loss"]) for e in msg["edges"]} == set(event["loss"].items())
        for w in msg["wind"]:
            x, y = event["wind_mps"][str(w["uav"])]
            assert (w["x"], w["y"]) == (x, y) and w["speed"] == pytest.approx(math.hypot(x, y))
    assert all(0.0 <= p <= 1.0 for m in links for p in m["loss"].values())
