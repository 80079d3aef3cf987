"""The security settings of a command (agents/security.py): a bad Zenoh configuration file
or an unusable run key is exit code 2 naming it, with nothing started or written; the world
creates a missing key file readable by its owner only; uav needs one."""

from __future__ import annotations

import argparse
import os
import stat
import subprocess
from pathlib import Path

import pytest

from agents.security import SettingError, run_key_of, zenoh_config_of
from tests.agents.conftest import CLI, EXAMPLE1, cli_env
from transport.auth import RUN_KEY_ENV, RunKey


def options(**given: object) -> argparse.Namespace:
    return argparse.Namespace(**{"zenoh_config": None, "run_key_file": None, "no_auth": False,
                                 **given})


def test_a_bad_zenoh_config_file_is_exit_code_2_and_nothing_is_written(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json5"
    bad.write_text('{ transport: { link: { tls: { root_ca_certificat: "x" } } } }')
    out = tmp_path / "out"
    r = subprocess.run([str(CLI), "run", str(EXAMPLE1), "--transport", "zenoh", "--zenoh-config",
                        str(bad), "--no-dashboard", "--out", str(out)], cwd=tmp_path,
                       env=cli_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--zenoh-config" in r.stderr and "root_ca_certificat" in r.stderr
    assert not out.exists() and "Traceback" not in r.stderr
    with pytest.raises(SettingError, match="missing.json5"):
        zenoh_config_of(options(zenoh_config=tmp_path / "missing.json5"))


def test_run_keys_of_each_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(RUN_KEY_ENV, raising=False)
    with pytest.raises(SettingError, match=f"--run-key-file.*{RUN_KEY_ENV}"):
        run_key_of(options(), "uav")  # the processes of a run over hosts must share one
    with pytest.raises(SettingError, match="world creates it"):
        run_key_of(options(), "world")
    assert run_key_of(options(), "run") != run_key_of(options(), "launch")  # made in-process
    assert run_key_of(options(no_auth=True), "uav") is None
    created = tmp_path / "run.key"
    with pytest.raises(SettingError, match="run.key"):
        run_key_of(options(run_key_file=created), "uav")  # uav never makes one
    key = run_key_of(options(run_key_file=created), "world")
    assert stat.S_IMODE(created.stat().st_mode) == 0o600
    assert run_key_of(options(run_key_file=created), "uav") == key
    os.chmod(created, 0o644)
    with pytest.raises(SettingError, match="readable by others"):
        run_key_of(options(run_key_file=created), "uav")
    monkeypatch.setenv(RUN_KEY_ENV, "not a key")
    with pytest.raises(SettingError, match=RUN_KEY_ENV):
        run_key_of(options(), "uav")
    shared = RunKey.generate()
    monkeypatch.setenv(RUN_KEY_ENV, shared.hex())
    assert run_key_of(options(), "uav") == shared == run_key_of(options(), "world")
