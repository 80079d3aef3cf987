"""A command's security settings, read once: the Zenoh configuration file and the run key.

* :func:`zenoh_config_of` -- ``--zenoh-config FILE`` (JSON5, checked by Zenoh) as text;
* :func:`run_key_of` -- the run key of ``run``, ``launch``, ``world`` or ``uav``:
  ``--no-auth`` gives none; else ``--run-key-file FILE`` (``run``, ``launch`` and ``world``
  create it, 0600, when it does not exist; ``uav`` needs it), else the environment variable
  :data:`~transport.auth.RUN_KEY_ENV`, else a new key for ``run`` and ``launch`` (theirs
  never leaves the machine) and an error naming the options for ``world`` and ``uav``
  (their processes must share one key).

Both raise :class:`SettingError` (a message naming the option) for the commands to print
with exit code 2 before anything is started or written.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Literal

from transport.auth import RUN_KEY_ENV, RunKey, RunKeyError, load_run_key

__all__ = ["SettingError", "run_key_of", "zenoh_config_of"]

Role = Literal["run", "launch", "world", "uav"]


class SettingError(ValueError):
    """A security option that cannot be used (its message names it)."""


def zenoh_config_of(args: argparse.Namespace) -> str | None:
    """The text of ``--zenoh-config FILE`` (checked by Zenoh), or None without one."""
    path: Path | None = getattr(args, "zenoh_config", None)
    if path is None:
        return None
    from transport.zenoh_transport import read_zenoh_config

    try:
        return read_zenoh_config(path)
    except ValueError as exc:
        raise SettingError(str(exc)) from None


def run_key_of(args: argparse.Namespace, role: Role) -> RunKey | None:
    """The run key of this command (module docstring); None with ``--no-auth``."""
    if getattr(args, "no_auth", False):
        return None
    path: Path | None = getattr(args, "run_key_file", None)
    try:
        if path is not None:
            if path.exists() or role == "uav":
                return RunKey.read(path)
            key = RunKey.generate()
            key.write(path)
            print(f"run key written to {path} (mode 0600): give it to every uav process "
                  f"(--run-key-file or {RUN_KEY_ENV})", flush=True)
            return key
        key_from_env = load_run_key()
    except (RunKeyError, OSError) as exc:
        raise SettingError(str(exc)) from None
    if key_from_env is not None:
        return key_from_env
    if role in ("run", "launch"):
        return RunKey.generate()
    raise SettingError(
        f"the run's messages are authenticated: give --run-key-file FILE "
        f"({'the world creates it if missing; ' if role == 'world' else ''}copy it to every "
        f"host of the run) or set {RUN_KEY_ENV}; --no-auth on a trusted network")
