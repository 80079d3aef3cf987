"""Suite-wide collection rules.

The default ``pytest`` runs on one worker process per core (pytest-xdist, ``-n auto`` in
pyproject.toml). What may not share the machine with another test of its kind goes to one
worker, one test after another (``xdist_group("serial")``): everything that opens real
Zenoh sessions or starts OS processes (ports, namespaces, process lists, lockstep
deadlines in wall time) and every realtime flight (missed-tick bounds). The in-memory tests
spread over both workers. Without xdist (``-p no:xdist`` or ``-n 0``) the rules do nothing.
"""

from __future__ import annotations

import pytest

#: folders whose every test stays on the serial worker
SERIAL_FOLDERS = ("hosts", "security", "clock")
#: markers that put a test on the serial worker
SERIAL_MARKERS = ("zenoh", "multiprocess")


def is_serial(item: pytest.Item) -> bool:
    """Whether ``item`` must not run beside another process-starting or realtime test."""
    parts = item.path.parts
    in_folder = "tests" in parts and any(
        parts[parts.index("tests") + 1:][:1] == (folder,) for folder in SERIAL_FOLDERS)
    marked = any(item.get_closest_marker(name) is not None for name in SERIAL_MARKERS)
    return in_folder or marked or "realtime" in item.nodeid


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if is_serial(item):
            item.add_marker(pytest.mark.xdist_group("serial"))
