"""Key builders/parsers and the pure key matcher, checked against zenoh.KeyExpr.intersects."""

from __future__ import annotations

import itertools

import pytest
import zenoh

from transport.keys import (
    control_key,
    key_matches,
    liveliness_key,
    prediction_key,
    prediction_keys,
    run_id_of,
    run_wildcard,
    sender_of,
    uav_key,
    validate_key,
    validate_key_expr,
    world_key,
    world_state_key,
)

MATCH_CASES: list[tuple[str, str, bool]] = [
    ("a", "a", True),
    ("a", "b", False),
    ("a/b", "a/b", True),
    ("a/b", "a", False),
    ("a", "a/b", False),
    ("*", "a", True),
    ("*", "a/b", False),
    ("a/*", "a/b", True),
    ("a/*", "a", False),
    ("a/*", "a/b/c", False),
    ("a/*/c", "a/b/c", True),
    ("a/*/c", "a/b/d", False),
    ("**", "a", True),
    ("**", "a/b/c", True),
    ("a/**", "a", True),  # '**' matches zero chunks
    ("a/**", "a/b", True),
    ("a/**", "a/b/c/d", True),
    ("a/**", "b/a", False),
    ("a/**/c", "a/c", True),
    ("a/**/c", "a/b/c", True),
    ("a/**/c", "a/b/x/c", True),
    ("a/**/c", "a/b/x/d", False),
    ("**/c", "c", True),
    ("**/c", "a/b/c", True),
    ("**/c", "a/b/c/d", False),
    ("a/*/**", "a", False),
    ("a/*/**", "a/b", True),
    ("a/*/**", "a/b/c", True),
    ("swarm/r1/uav/*/prediction", "swarm/r1/uav/3/prediction", True),
    ("swarm/r1/uav/*/prediction", "swarm/r2/uav/3/prediction", False),
    ("swarm/r1/uav/*/prediction", "swarm/r1/uav/3/control", False),
    ("swarm/r1/**", "swarm/r1/world/state/0", True),
    ("swarm/r1/**", "swarm/r10/world/state/0", False),
    ("swarm/*/alive/**", "swarm/r1/alive/uav-2", True),
    # both sides with wildcards
    ("a/*/b", "a/**/b", True),
    ("a/*", "*/b", True),
    ("a/**", "**/z", True),
    ("a/*/c", "*/*/d", False),
    ("a/b/**", "a/*", True),
    # verbatim chunks ('@...') are never matched by wildcards
    ("a/*", "a/@b", False),
    ("a/**", "a/@b", False),
    ("**", "@a", False),
    ("a/@b", "a/@b", True),
    ("a/@b/**", "a/@b", True),
    ("a/@b/**", "a/@b/c", True),
    ("a/*/c", "a/@b/c", False),
]


@pytest.mark.parametrize(("expr", "key", "expected"), MATCH_CASES)
def test_key_matches_table(expr: str, key: str, expected: bool) -> None:
    assert key_matches(expr, key) is expected
    assert key_matches(key, expr) is expected  # intersection is symmetric
    assert zenoh.KeyExpr(expr).intersects(zenoh.KeyExpr(key)) is expected


def test_key_matches_agrees_with_zenoh_exhaustively() -> None:
    """All canonical expressions of up to 3 chunks over a small alphabet."""
    alphabet = ["a", "b", "*", "**", "@v"]
    exprs: list[str] = []
    for n in range(1, 4):
        for chunks in itertools.product(alphabet, repeat=n):
            e = "/".join(chunks)
            try:
                validate_key_expr(e)
            except ValueError:
                continue
            exprs.append(e)
    zk = {e: zenoh.KeyExpr(e) for e in exprs}
    mismatches = [
        (x, y)
        for x in exprs
        for y in exprs
        if key_matches(x, y) != zk[x].intersects(zk[y])
    ]
    assert len(exprs) > 100
    assert mismatches == []


@pytest.mark.parametrize(
    "bad",
    ["", "/a", "a/", "a//b", "a#b", "a?b", "a/$*", "a$*", "a*", "a/b*", "a/**/**", "a/**/*"],
)
def test_invalid_key_expressions_rejected_like_zenoh(bad: str) -> None:
    with pytest.raises(ValueError):
        validate_key_expr(bad)
    with pytest.raises(ValueError):
        key_matches(bad, "a")
    if bad not in ("a$*",):  # zenoh accepts the '$*' DSL, which we deliberately do not
        with pytest.raises(zenoh.ZError):
            zenoh.KeyExpr(bad)


def test_validate_key_rejects_wildcards() -> None:
    assert validate_key("swarm/r/uav/1/prediction") == "swarm/r/uav/1/prediction"
    for bad in ("swarm/*/x", "swarm/**"):
        with pytest.raises(ValueError, match="wildcards"):
            validate_key(bad)


def test_builders() -> None:
    assert prediction_key("run-1", 3) == "swarm/run-1/uav/3/prediction"
    assert control_key("run_1", 0) == "swarm/run_1/uav/0/control"
    assert uav_key("R", 7, "handover") == "swarm/R/uav/7/handover"
    assert world_state_key("R", 2) == "swarm/R/world/state/2"
    assert world_key("R", "tick") == "swarm/R/world/tick"
    assert liveliness_key("R", "uav-4") == "swarm/R/alive/uav-4"
    assert run_wildcard("R") == "swarm/R/**"
    for k in (prediction_key("R", 1), world_state_key("R", 1), liveliness_key("R", "w")):
        zenoh.KeyExpr(k)  # every built key is a valid Zenoh key


@pytest.mark.parametrize("bad", ["", "a/b", "a b", "a*", "ü", "a.b", "**", None, 3])
def test_bad_run_ids_rejected(bad: object) -> None:
    with pytest.raises(ValueError, match="run id"):
        prediction_key(bad, 0)  # type: ignore[arg-type]


def test_bad_uav_and_topic_rejected() -> None:
    with pytest.raises(ValueError, match="UAV id"):
        prediction_key("r", -1)
    with pytest.raises(ValueError, match="UAV id"):
        world_state_key("r", True)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="topic"):
        uav_key("r", 1, "a/b")
    with pytest.raises(ValueError, match="role"):
        liveliness_key("r", "")


def test_prediction_keys_are_the_builders_keys_in_order_and_still_validated() -> None:
    assert prediction_keys("pk-run", [3, 1, 2]) == [prediction_key("pk-run", j) for j in (3, 1, 2)]
    assert prediction_keys("pk-run", [1, 3]) == [prediction_key("pk-run", j) for j in (1, 3)]
    assert prediction_keys("pk-other", [1]) == ["swarm/pk-other/uav/1/prediction"]
    with pytest.raises(ValueError, match="UAV id"):  # a bool equals 1, but is no UAV id
        prediction_keys("pk-run", [True])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="UAV id"):
        prediction_keys("pk-run", [-1])
    with pytest.raises(ValueError, match="run id"):
        prediction_keys("a b", [1])


def test_parsers() -> None:
    assert sender_of(prediction_key("r1", 12)) == 12
    assert sender_of(control_key("r1", 0)) == 0
    assert sender_of(uav_key("r1", 5, "x")) == 5
    assert sender_of(world_state_key("r1", 3)) is None
    assert sender_of(world_key("r1", "tick")) is None
    assert sender_of(liveliness_key("r1", "uav-1")) is None
    assert sender_of("swarm/r1/uav/x/prediction") is None
    assert sender_of("swarm/r1/uav/3") is None
    assert sender_of("other/r1/uav/3/prediction") is None
    assert run_id_of(prediction_key("abc_D-9", 1)) == "abc_D-9"
    assert run_id_of(world_key("r", "tick")) == "r"
    assert run_id_of("other/r/x") is None
    assert run_id_of("swarm") is None
