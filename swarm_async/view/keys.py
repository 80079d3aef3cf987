"""Single key presses from a terminal, read by the event loop without blocking it (the
dashboard's ``q`` ``p`` ``m`` ``w``)."""

from __future__ import annotations

import asyncio
import os
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["KeyReader"]


class KeyReader:
    """Single keys from a terminal stdin, read by the event loop when they come (cbreak
    mode: Ctrl-C still raises SIGINT); does nothing when stdin is not a terminal."""

    def __init__(self, on_key: Callable[[str], None]) -> None:
        self.on_key = on_key
        self._fd: int | None = None
        self._saved: Any = None

    def start(self) -> bool:
        try:
            if not sys.stdin.isatty():
                return False
            import termios
            import tty

            fd = sys.stdin.fileno()
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
            asyncio.get_running_loop().add_reader(fd, self._readable)
            self._fd = fd
            return True
        except (OSError, ValueError, ImportError, NotImplementedError, AttributeError):
            return False

    def _readable(self) -> None:
        assert self._fd is not None
        try:
            data = os.read(self._fd, 64)
        except OSError:
            return
        for ch in data.decode(errors="ignore"):
            self.on_key(ch)

    def stop(self) -> None:
        if self._fd is None:
            return
        import termios

        try:
            asyncio.get_running_loop().remove_reader(self._fd)
        except RuntimeError:
            pass
        termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
        self._fd = None
