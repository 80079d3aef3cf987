"""Key expressions for the swarm: builders, parsers and a pure Zenoh-compatible matcher.

Every key of a run lives under ``swarm/<run_id>/``:

* ``swarm/<run_id>/uav/<i>/<topic>``   -- published by UAV ``i`` (``prediction``, ``control``, ...)
* ``swarm/<run_id>/world/state/<i>``   -- the world's state message for UAV ``i``
* ``swarm/<run_id>/world/<topic>``     -- other world topics (``tick``, ...)
* ``swarm/<run_id>/alive/<role>``      -- liveliness tokens (``world``, ``uav-3``, ...)

Key-expression semantics follow Zenoh: chunks are separated by ``/``; a ``*`` chunk matches
exactly one chunk; a ``**`` chunk matches zero or more chunks; wildcards never match a
*verbatim* chunk (one starting with ``@``). The ``$*`` sub-chunk wildcard is not supported.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import ParamSpec

_P = ParamSpec("_P")

__all__ = [
    "ROOT",
    "validate_run_id",
    "validate_key",
    "validate_key_expr",
    "key_matches",
    "parse_key",
    "parse_key_expr",
    "chunks_intersect",
    "uav_key",
    "prediction_key",
    "prediction_keys",
    "control_key",
    "world_key",
    "world_state_key",
    "liveliness_key",
    "run_prefix",
    "run_wildcard",
    "sender_of",
    "senders_of",
    "run_id_of",
]

ROOT = "swarm"
"""First chunk of every key of this project."""

_RUN_ID_RE = re.compile(r"[A-Za-z0-9_-]+")
_CHUNK_RE = re.compile(r"[A-Za-z0-9_-]+")
_FORBIDDEN = frozenset("#?$")


# --------------------------------------------------------------------------- validation


def validate_run_id(run_id: str) -> str:
    """Return ``run_id`` if it is a non-empty string of ``[A-Za-z0-9_-]``; else ValueError."""
    if not isinstance(run_id, str) or not _RUN_ID_RE.fullmatch(run_id):
        raise ValueError(
            f"invalid run id {run_id!r}: must be a non-empty string of letters, digits, '_' or '-'"
        )
    return run_id


def _validate_uav(uav: int) -> int:
    if isinstance(uav, bool) or not isinstance(uav, int) or uav < 0:
        raise ValueError(f"invalid UAV id {uav!r}: must be a non-negative int")
    return uav


def _validate_chunk(name: str, value: str) -> str:
    if not isinstance(value, str) or not _CHUNK_RE.fullmatch(value):
        raise ValueError(
            f"invalid {name} {value!r}: must be a non-empty string of letters, digits, '_' or '-'"
        )
    return value


def validate_key_expr(key_expr: str) -> str:
    """Return ``key_expr`` if it is a canonical Zenoh key expression we support; else ValueError.

    Rejected: empty chunks (leading/trailing/double ``/``), ``#``/``?``/``$`` anywhere, ``*``
    inside a chunk (``a*``), and the non-canonical forms ``**/**`` and ``**/*``.
    """
    if not isinstance(key_expr, str) or not key_expr:
        raise ValueError(f"invalid key expression {key_expr!r}: must be a non-empty string")
    chunks = key_expr.split("/")
    for i, chunk in enumerate(chunks):
        if not chunk:
            raise ValueError(
                f"invalid key expression {key_expr!r}: empty chunk (leading, trailing or double '/')"
            )
        bad = _FORBIDDEN.intersection(chunk)
        if bad:
            raise ValueError(
                f"invalid key expression {key_expr!r}: forbidden character(s) {''.join(sorted(bad))!r}"
            )
        if "*" in chunk and chunk not in ("*", "**"):
            raise ValueError(
                f"invalid key expression {key_expr!r}: '*' must be a whole chunk ('*' or '**')"
            )
        if chunk == "**" and i + 1 < len(chunks) and chunks[i + 1] in ("*", "**"):
            raise ValueError(
                f"invalid key expression {key_expr!r}: non-canonical '**/{chunks[i + 1]}' "
                f"(write '{'*/**' if chunks[i + 1] == '*' else '**'}')"
            )
    return key_expr


def validate_key(key: str) -> str:
    """Return ``key`` if it is a valid key expression *without* wildcards (a publishable key)."""
    validate_key_expr(key)
    if any(c in ("*", "**") for c in key.split("/")):
        raise ValueError(f"invalid key {key!r}: wildcards are not allowed in a published key")
    return key


# --------------------------------------------------------------------------- matching


def parse_key_expr(key_expr: str) -> tuple[str, ...]:
    """The chunks of a validated key expression (ValueError if malformed, see
    :func:`validate_key_expr`). Cached: an expression is validated once, not per message."""
    if not isinstance(key_expr, str):
        validate_key_expr(key_expr)  # raises the ValueError naming it
    return _parse_key_expr(key_expr)


def parse_key(key: str) -> tuple[str, ...]:
    """The chunks of a validated concrete key (no wildcards; ValueError otherwise). Cached."""
    if not isinstance(key, str):
        validate_key(key)
    return _parse_key(key)


@lru_cache(maxsize=8192)
def _parse_key_expr(key_expr: str) -> tuple[str, ...]:
    validate_key_expr(key_expr)
    return tuple(key_expr.split("/"))


@lru_cache(maxsize=8192)
def _parse_key(key: str) -> tuple[str, ...]:
    validate_key(key)
    return tuple(key.split("/"))


def chunks_intersect(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    """True if the (already validated) chunk sequences ``a`` and ``b`` share a concrete key.

    Linear in the chunk counts when neither side has a wildcard (chunk-wise equality),
    otherwise the dynamic programme of :func:`_intersects` (cached per pair).
    """
    if "*" not in a and "**" not in a and "*" not in b and "**" not in b:
        return a == b
    return _intersects(a, b)


@lru_cache(maxsize=4096)
def _intersects(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    """True if the chunk sequences ``a`` and ``b`` share at least one concrete key."""
    na, nb = len(a), len(b)
    # memo[i][j] == does a[i:] intersect b[j:]; filled backwards.
    memo = [[False] * (nb + 1) for _ in range(na + 1)]
    memo[na][nb] = True
    for i in range(na, -1, -1):
        for j in range(nb, -1, -1):
            if i == na and j == nb:
                continue
            ca = a[i] if i < na else None
            cb = b[j] if j < nb else None
            ok = False
            if ca == "**":
                # '**' matches zero chunks, or swallows b[j] (never a verbatim chunk).
                ok = memo[i + 1][j] or (
                    cb is not None and not cb.startswith("@") and memo[i][j + 1]
                )
            if not ok and cb == "**":
                ok = memo[i][j + 1] or (
                    ca is not None and not ca.startswith("@") and memo[i + 1][j]
                )
            if not ok and ca is not None and cb is not None and ca != "**" and cb != "**":
                if ca == cb:
                    ok = memo[i + 1][j + 1]
                elif (ca == "*" and not cb.startswith("@")) or (
                    cb == "*" and not ca.startswith("@")
                ):
                    ok = memo[i + 1][j + 1]
            memo[i][j] = ok
    return memo[0][0]


def key_matches(key_expr: str, key: str) -> bool:
    """True if ``key_expr`` and ``key`` intersect (Zenoh ``KeyExpr.intersects`` semantics).

    ``key`` is normally a concrete key, in which case this is "does the subscription
    ``key_expr`` receive a put on ``key``"; both may contain wildcards. Both are validated
    (ValueError on a malformed expression; each distinct expression is validated once).
    """
    return chunks_intersect(parse_key_expr(key_expr), parse_key_expr(key))


# --------------------------------------------------------------------------- builders


def _built_once(builder: Callable[_P, str]) -> Callable[_P, str]:
    """``builder``, each distinct key built (and validated) once: keys are asked for at every
    publish. Arguments that cannot be cached (unhashable: never valid ones) go to
    ``builder`` itself, which rejects them as always (ValueError)."""
    cached: Callable[..., str] = lru_cache(maxsize=8192, typed=True)(builder)

    @functools.wraps(builder)
    def build(*args: _P.args, **kwargs: _P.kwargs) -> str:
        try:
            return cached(*args, **kwargs)
        except TypeError:
            return builder(*args, **kwargs)

    return build


@_built_once
def run_prefix(run_id: str) -> str:
    """``swarm/<run_id>``: the prefix of every key of one run."""
    return f"{ROOT}/{validate_run_id(run_id)}"


def run_wildcard(run_id: str) -> str:
    """``swarm/<run_id>/**``: matches every key of one run."""
    return f"{run_prefix(run_id)}/**"


@_built_once
def uav_key(run_id: str, uav: int, topic: str) -> str:
    """``swarm/<run_id>/uav/<uav>/<topic>``: a key published by UAV ``uav``."""
    return f"{run_prefix(run_id)}/uav/{_validate_uav(uav)}/{_validate_chunk('topic', topic)}"


@_built_once
def prediction_key(run_id: str, uav: int) -> str:
    """``swarm/<run_id>/uav/<uav>/prediction``."""
    return uav_key(run_id, uav, "prediction")


def prediction_keys(run_id: str, uavs: Sequence[int]) -> list[str]:
    """:func:`prediction_key` of each of ``uavs``, in order (a receiver of every other UAV
    asks for N - 1 of them: one table lookup each once built)."""
    table = _prediction_key_table(run_id)
    return [table[uav] if type(uav) is int and uav in table else _new_prediction_key(
        run_id, uav, table) for uav in uavs]


def _new_prediction_key(run_id: str, uav: int, table: dict[int, str]) -> str:
    """:func:`prediction_key` (validated: ValueError), kept in ``table`` for a plain int
    (not a bool, which equals an int but is no UAV id)."""
    key = prediction_key(run_id, uav)
    if type(uav) is int:
        table[uav] = key
    return key


@lru_cache(maxsize=64)
def _prediction_key_table(run_id: str) -> dict[int, str]:
    """``uav -> prediction_key(run_id, uav)``, filled by :func:`prediction_keys`."""
    return {}


@_built_once
def control_key(run_id: str, uav: int) -> str:
    """``swarm/<run_id>/uav/<uav>/control``."""
    return uav_key(run_id, uav, "control")


@_built_once
def world_key(run_id: str, topic: str) -> str:
    """``swarm/<run_id>/world/<topic>`` (e.g. ``tick``)."""
    return f"{run_prefix(run_id)}/world/{_validate_chunk('topic', topic)}"


@_built_once
def world_state_key(run_id: str, uav: int) -> str:
    """``swarm/<run_id>/world/state/<uav>``: the world's state message for UAV ``uav``."""
    return f"{run_prefix(run_id)}/world/state/{_validate_uav(uav)}"


def liveliness_key(run_id: str, role: str) -> str:
    """``swarm/<run_id>/alive/<role>``: a liveliness token key (role e.g. ``world``, ``uav-3``)."""
    return f"{run_prefix(run_id)}/alive/{_validate_chunk('role', role)}"


# --------------------------------------------------------------------------- parsers


def run_id_of(key: str) -> str | None:
    """The run id of a ``swarm/<run_id>/...`` key, or None if the key is not of that form."""
    chunks = key.split("/")
    if len(chunks) >= 2 and chunks[0] == ROOT and _RUN_ID_RE.fullmatch(chunks[1]):
        return chunks[1]
    return None


def sender_of(key: str) -> int | None:
    """The UAV id for keys ``swarm/<run_id>/uav/<i>/...`` (at least one chunk after ``<i>``), else None.
    Cached per key (it is asked for every message received)."""
    return _sender_of(key) if isinstance(key, str) else None


def senders_of(key_exprs: Sequence[str]) -> list[int | None]:
    """:func:`sender_of` of each of ``key_exprs``, None for one with a wildcard (it names no
    one sender)."""
    return [None if type(k) is not str or "*" in k else _sender_of(k) for k in key_exprs]


@lru_cache(maxsize=8192)
def _sender_of(key: str) -> int | None:
    chunks = key.split("/")
    if (
        len(chunks) >= 5
        and chunks[0] == ROOT
        and _RUN_ID_RE.fullmatch(chunks[1])
        and chunks[2] == "uav"
        and chunks[3].isascii()
        and chunks[3].isdigit()
    ):
        return int(chunks[3])
    return None
