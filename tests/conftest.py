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

import signal
import threading
import warnings

import pytest

#: folders whose every test stays on the serial worker
SERIAL_FOLDERS = ("hosts", "security", "clock")
#: test files whose every test stays on the serial worker
SERIAL_FILES = ("test_interrupt.py",)


def is_serial(item: pytest.Item) -> bool:
    """Whether ``item`` must not run beside another process-starting or realtime test."""
    parts = item.path.parts
    in_folder = "tests" in parts and any(
        parts[parts.index("tests") + 1:][:1] == (folder,) for folder in SERIAL_FOLDERS)
    return in_folder or item.path.name in SERIAL_FILES or "realtime" in item.nodeid


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if is_serial(item):
            item.add_marker(pytest.mark.xdist_group("serial"))


@pytest.fixture(autouse=True)
def sigint_handler_kept(request: pytest.FixtureRequest) -> object:
    """A test that leaves SIGINT handled otherwise than it found it (once: ignored, in an
    xdist worker) makes every later Ctrl-C test of its process a no-op: put the handler
    back, and name the test in a warning."""
    before = signal.getsignal(signal.SIGINT)
    yield
    after = signal.getsignal(signal.SIGINT)
    if after is not before and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, before)
        warnings.warn(f"{request.node.nodeid} left SIGINT handled by {after!r} (restored)",
                      stacklevel=1)
