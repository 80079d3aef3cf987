"""Scenario validation never crashes: any value anywhere in a good scenario either validates
or gives ScenarioError problems that each start with the path of a scenario field, and the
input is left as it was."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_async.scenario import Scenario, ScenarioError, parse_scenario

SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "scenarios").glob("*.toml"))
GOOD = {p.stem: tomllib.loads(p.read_text(encoding="utf-8")) for p in SCENARIOS}

values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)


def paths_of(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a table, array or value in a parsed TOML document."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += paths_of(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += paths_of(v, prefix + (i,))
    return out


PATHS = [(name, path) for name, doc in GOOD.items() for path in paths_of(doc)]


def replaced(doc: dict, path: tuple, value: Any) -> dict:
    data = copy.deepcopy(doc)
    node = data
    for step in path[:-1]:
        node = node[step]
    node[path[-1]] = value
    return data


def check(data: dict) -> None:
    before = copy.deepcopy(data)
    try:
        parse_scenario(data, "fuzz.toml")
    except ScenarioError as exc:
        assert exc.problems, "a ScenarioError must list its problems"
        for problem in exc.problems:
            head = problem.split(":", 1)[0].split(".", 1)[0].strip()
            assert head in Scenario.model_fields, problem
        assert all("fuzz.toml" in line for line in exc.render().splitlines())
    assert repr(data) == repr(before), "validation changed its input"  # repr: NaN == NaN


@given(target=st.sampled_from(PATHS), value=values)
@settings(max_examples=400, deadline=None)
def test_any_value_anywhere_validates_or_names_its_field(target, value):
    name, path = target
    check(replaced(GOOD[name], path, value))


@given(target=st.sampled_from(PATHS), key=st.text(min_size=1, max_size=8))
@settings(max_examples=150, deadline=None)
def test_an_extra_key_in_any_table_is_an_error_naming_it(target, key):
    name, path = target
    parent = GOOD[name]
    for step in path:
        parent = parent[step]
    if not isinstance(parent, dict) or key in parent:
        return
    data = replaced(GOOD[name], path, {**parent, key: 1})
    try:
        parse_scenario(data, "fuzz.toml")
    except ScenarioError as exc:
        shown = key if key.isprintable() else repr(key)  # control characters: as a repr
        assert any(shown in p and "Extra inputs are not permitted" in p for p in exc.problems), exc.problems
    else:  # only a table whose keys are free-form could take it; the schema has none
        raise AssertionError(f"extra key {key!r} under {path} was accepted")


# -- arbitrary bytes (issue 11): decoding and TOML parsing never crash either -----------------

from swarm_async.scenario import scenario_from_bytes  # noqa: E402

GOOD_BYTES = [p.read_bytes() for p in SCENARIOS]


def check_bytes(raw: bytes) -> None:
    try:
        scenario_from_bytes(raw, "fuzz.toml")
    except ScenarioError as exc:
        assert exc.problems
        assert all("fuzz.toml" in line for line in exc.render().splitlines())
        assert all("\n" not in p for p in exc.problems)


@given(raw=st.binary(max_size=2048))
@settings(max_examples=300, deadline=None)
def test_arbitrary_bytes_validate_or_give_a_scenario_error(raw):
    check_bytes(raw)


@given(base=st.sampled_from(GOOD_BYTES), data=st.data())
@settings(max_examples=300, deadline=None)
def test_a_good_file_with_bytes_flipped_cut_or_inserted_never_crashes(base, data):
    at = data.draw(st.integers(0, len(base)))
    how = data.draw(st.sampled_from(["flip", "cut", "insert", "encode"]))
    if how == "flip" and at < len(base):
        raw = base[:at] + bytes([base[at] ^ data.draw(st.integers(1, 255))]) + base[at + 1:]
    elif how == "cut":
        raw = base[:at]
    elif how == "insert":
        raw = base[:at] + data.draw(st.binary(min_size=1, max_size=16)) + base[at:]
    else:  # the same text in another encoding
        raw = base.decode("utf-8").encode(data.draw(st.sampled_from(
            ["utf-16", "utf-16-le", "utf-32", "latin-1", "utf-8-sig"])), errors="replace")
    check_bytes(raw)


def test_non_utf8_is_named_as_such():
    raw = SCENARIOS[0].read_text(encoding="utf-8").encode("utf-16")
    try:
        scenario_from_bytes(raw, "x.toml")
    except ScenarioError as exc:
        assert exc.problems[0].startswith("not a UTF-8 TOML file")
    else:
        raise AssertionError("UTF-16 accepted")
    assert scenario_from_bytes(b"\xef\xbb\xbf" + SCENARIOS[0].read_bytes(), "bom.toml")
