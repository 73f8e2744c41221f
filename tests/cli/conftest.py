"""`trackballd` as a user runs it: a subprocess with a private HOME and runtime dir."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

Cli = Callable[..., subprocess.CompletedProcess[str]]


def cli_env(tmp_path: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["HOME"] = str(tmp_path)  # no user config leaks in
    env["XDG_CONFIG_HOME"] = str(tmp_path / "xdg")
    run = tmp_path / "run"
    run.mkdir(mode=0o700, exist_ok=True)
    env["XDG_RUNTIME_DIR"] = str(run)
    env.pop("TRACKBALLD_TOKEN", None)
    return env


@pytest.fixture
def cli(tmp_path: Path) -> Cli:
    """`cli("run", "--device", ...)`: the finished process (stdout, stderr, returncode)."""
    base_env = cli_env(tmp_path)

    def run(
        *args: str, timeout: float = 60.0, env: dict[str, str] | None = None, **kw: object
    ) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "trackballd", *args],
            capture_output=True,
            text=True,
            env=base_env if env is None else env,
            timeout=timeout,
            cwd=tmp_path,
            **kw,  # type: ignore[arg-type]
        )

    return run
