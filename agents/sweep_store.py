"""Where a sweep keeps its rows as they come: a Parquet dataset (``DIR/rows/``, with the
optional extra ``parquet``: pyarrow) or, without pyarrow, a JSON-lines file
(``DIR/rows.jsonl``). Either is written so that a sweep killed at any instant loses no
finished run and never holds a run twice:

* Parquet: each finished run is one file ``rows/run-<name>.parquet``, written to a temporary
  name and renamed (atomic); at the end of a complete sweep the files are compacted into
  ``rows/part-0.parquet`` (written first, then the run files removed: a reader keeps the
  first copy of a run, so a crash in between only leaves a duplicate that is ignored).
* JSON lines: one line per run, flushed and fsynced; a torn last line (a crash mid-write)
  is ignored on reading and cut before the next append.

``plan.json`` next to them records what the sweep flies (the grid, the base scenario's
digest, the shard), so ``--resume`` and ``sweep-merge`` can check they continue or join the
same sweep.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

__all__ = ["RowStore", "RowStoreError", "parquet_available"]

PARQUET_DIR = "rows"
JSONL_FILE = "rows.jsonl"
PLAN_FILE = "plan.json"


class RowStoreError(ValueError):
    """A rows folder that cannot be read or continued (the message names it)."""


def parquet_available() -> bool:
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def _arrow_schema(columns: Sequence[tuple[str, str]]) -> Any:
    import pyarrow as pa

    types = {"string": pa.string(), "float64": pa.float64(), "int64": pa.int64(),
             "bool": pa.bool_(), "list<string>": pa.list_(pa.string())}
    return pa.schema([(name, types[kind]) for name, kind in columns])


class RowStore:
    """The rows of one sweep folder. ``columns``: (name, type) of a row, in order;
    ``fmt``: ``"parquet"`` or ``"jsonl"`` (default: Parquet when pyarrow is there)."""

    def __init__(self, folder: Path, columns: Sequence[tuple[str, str]],
                 fmt: str | None = None) -> None:
        self.folder = folder
        self.columns = list(columns)
        if fmt is None:
            fmt = "parquet" if parquet_available() else "jsonl"
        if fmt not in ("parquet", "jsonl"):
            raise ValueError(f"rows format must be parquet or jsonl, got {fmt!r}")
        if fmt == "parquet" and not parquet_available():
            raise RowStoreError("Parquet rows need pyarrow: pip install 'swarm-async[parquet]'")
        self.fmt = fmt
        self._done: set[str] | None = None

    @property
    def where(self) -> Path:
        return self.folder / (PARQUET_DIR if self.fmt == "parquet" else JSONL_FILE)

    # -- reading -----------------------------------------------------------------------
    @staticmethod
    def has_rows(folder: Path) -> bool:
        d = folder / PARQUET_DIR
        return (d.is_dir() and any(d.glob("*.parquet"))) or (folder / JSONL_FILE).exists()

    @staticmethod
    def read_folder(folder: Path) -> list[dict[str, Any]]:
        """Every row of ``folder`` (Parquet and JSON lines alike), each run once (the first
        copy), sorted by grid position."""
        rows: list[dict[str, Any]] = []
        d = folder / PARQUET_DIR
        files = sorted(d.glob("*.parquet")) if d.is_dir() else []
        if files:
            if not parquet_available():
                raise RowStoreError(f"{d} holds Parquet rows: reading them needs pyarrow "
                                    "(pip install 'swarm-async[parquet]')")
            import pyarrow.parquet as pq

            for f in files:
                try:
                    rows += pq.read_table(f).to_pylist()
                except Exception as exc:  # a foreign or broken file: name it
                    raise RowStoreError(f"{f}: not a rows file ({exc})") from exc
        jsonl = folder / JSONL_FILE
        if jsonl.exists():
            rows += _read_jsonl(jsonl)
        seen: set[str] = set()
        unique = []
        for r in rows:
            if r.get("run") in seen:
                continue
            seen.add(r["run"])
            unique.append(r)
        return sorted(unique, key=lambda r: r["run_index"])

    def read(self) -> list[dict[str, Any]]:
        return self.read_folder(self.folder)

    def done(self) -> set[str]:
        """The names of the runs recorded so far."""
        if self._done is None:
            self._done = {r["run"] for r in self.read()}
        return self._done

    # -- writing -----------------------------------------------------------------------
    def append(self, row: dict[str, Any]) -> bool:
        """Record one finished run; False (and nothing written) if it is recorded already."""
        done = self.done()
        if row["run"] in done:
            return False
        self.folder.mkdir(parents=True, exist_ok=True)
        if self.fmt == "parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            d = self.where
            d.mkdir(exist_ok=True)
            table = pa.Table.from_pylist([row], schema=_arrow_schema(self.columns))
            final = d / f"run-{row['run']}.parquet"
            tmp = d / f".{final.name}.tmp"
            pq.write_table(table, tmp)
            os.replace(tmp, final)
        else:
            _append_jsonl(self.where, row)
        done.add(row["run"])
        return True

    def compact(self) -> None:
        """Parquet: every row of the folder into one file ``rows/part-0.parquet``, in grid
        order (JSON lines: nothing to do)."""
        if self.fmt != "parquet":
            return
        write_rows(self.folder, self.read(), self.columns, "parquet")
        for f in self.where.glob("run-*.parquet"):
            f.unlink()

    def clear(self) -> None:
        """Remove this folder's rows (a fresh sweep over an old folder's leftovers)."""
        d = self.folder / PARQUET_DIR
        if d.is_dir():
            for f in d.glob("*.parquet"):
                f.unlink()
        (self.folder / JSONL_FILE).unlink(missing_ok=True)
        self._done = None


def write_rows(folder: Path, rows: Iterable[dict[str, Any]], columns: Sequence[tuple[str, str]],
               fmt: str) -> None:
    """Write ``rows`` as the folder's whole dataset (``sweep-merge``, compaction)."""
    rows = list(rows)
    folder.mkdir(parents=True, exist_ok=True)
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        d = folder / PARQUET_DIR
        d.mkdir(exist_ok=True)
        table = pa.Table.from_pylist(rows, schema=_arrow_schema(columns))
        tmp = d / ".part-0.parquet.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, d / "part-0.parquet")
    else:
        path = folder / JSONL_FILE
        tmp = folder / f".{JSONL_FILE}.tmp"
        tmp.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
        os.replace(tmp, path)


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    rows = []
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            if n == len(lines):  # a torn last line: the run is not recorded
                break
            raise RowStoreError(f"{path}: line {n} is not a row ({exc})") from exc
        if not isinstance(row, dict) or "run" not in row or "run_index" not in row:
            raise RowStoreError(f"{path}: line {n} is not a row (no 'run'/'run_index')")
        rows.append(row)
    return rows


def _append_jsonl(path: Path, row: dict[str, Any]) -> None:
    if path.exists():
        text = path.read_bytes()
        if text and not text.endswith(b"\n"):  # cut a torn last line
            with path.open("r+b") as f:
                f.truncate(text.rfind(b"\n") + 1)
    with path.open("a", encoding="utf-8") as f:
        f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


def write_plan(folder: Path, plan: dict[str, Any]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{PLAN_FILE}.tmp"
    tmp.write_text(json.dumps(plan, indent=2), encoding="utf-8")
    os.replace(tmp, folder / PLAN_FILE)


def read_plan(folder: Path) -> dict[str, Any]:
    path = folder / PLAN_FILE
    if not path.exists():
        raise RowStoreError(f"{folder} holds no sweep ({PLAN_FILE} is missing)")
    try:
        plan = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise RowStoreError(f"{path} is not valid JSON: {exc}") from exc
    if not isinstance(plan, dict) or "digest" not in plan or "grid" not in plan:
        raise RowStoreError(f"{path} is not a sweep plan")
    return plan
