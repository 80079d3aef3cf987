"""Suite-wide collection rules.

The default ``pytest`` runs on one worker process per core (pytest-xdist, ``-n auto`` in
pyproject.toml). What may not share the machine with another test of its kind goes to one
worker, one test after another (``xdist_group("serial")``): the hosts (fixed ports, network
namespaces), the attacks (floods, namespaces), the realtime flights (missed-tick bounds)
and the Ctrl-C tests (exit-time bounds). Everything else -- in memory, or over real Zenoh
sessions and OS processes on free ports (a lockstep run waits for every agent, so its log
does not depend on the load) -- spreads over every worker. Without xdist (``-n 0``) the
grouping does nothing.
"""

from __future__ import annotations

import pytest

#: folders whose every test stays on the serial worker
SERIAL_FOLDERS = ("hosts", "security", "clock")
#: test files whose every test stays on the serial worker
SERIAL_FILES = ("test_interrupt.py",)


def is_serial(item: pytest.Item) -> bool:
    """Whether ``item`` must not run beside another process-starting or realtime test."""
    return (item.path.parent.name in SERIAL_FOLDERS or item.path.name in SERIAL_FILES
            or "realtime" in item.nodeid)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if is_serial(item):
            item.add_marker(pytest.mark.xdist_group("serial"))

