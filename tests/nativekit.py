"""What the C extensions' tests share: whether this machine builds them (a C compiler
and Python.h: then `pip install -e .` must have), and a Python run without them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest


def skip_unless_buildable(what_runs: str) -> None:
    """Skip the calling test where the extensions cannot be built (`what_runs` instead)."""
    if shutil.which(sysconfig.get_config_var("CC").split()[0] or "cc") is None:
        pytest.skip(f"no C compiler here: {what_runs} runs")
    headers = Path(sysconfig.get_paths()["include"], "Python.h")
    if not headers.exists():
        pytest.skip(f"no {headers} here: {what_runs} runs")


def without_native(code: str) -> str:
    """What `python -c code` prints with TRACKBALLD_NATIVE=0 (it must exit 0)."""
    env = {**os.environ, "TRACKBALLD_NATIVE": "0"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()
