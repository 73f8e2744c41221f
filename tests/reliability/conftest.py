"""The reliability tier: fault, fuzz and soak tests (docs/reliability.md).

`make test` runs the normal tier (bounded to about a minute); `make soak`
(`TRACKBALLD_SOAK=1 pytest tests/reliability -m soak`) runs the long one.
Tests marked `soak` are skipped unless TRACKBALLD_SOAK=1.
"""

from __future__ import annotations

import shutil
import signal
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.daemon.conftest import DaemonProc, start_daemon

from .helpers import SOAK


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if SOAK:
        return
    skip = pytest.mark.skip(reason="soak test: run with `make soak` (TRACKBALLD_SOAK=1)")
    for item in items:
        if "soak" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def short_dir() -> Iterator[Path]:
    # AF_UNIX paths are capped at 108 bytes; pytest's tmp_path can be longer.
    d = Path(tempfile.mkdtemp(prefix="tbr", dir="/tmp"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


DaemonFactory = Callable[..., DaemonProc]


@pytest.fixture
def daemon(short_dir: Path) -> Iterator[DaemonFactory]:
    """`daemon(config_text, *args, record=False)`: a real `trackballd run` subprocess
    (tests/daemon/conftest.py's `start_daemon`), each in its own short directory."""
    started: list[DaemonProc] = []

    def make(config_text: str = "", *args: str, record: bool = False) -> DaemonProc:
        d = short_dir / f"d{len(started)}"
        d.mkdir()
        proc = start_daemon(d, config_text, *args, record=record)
        started.append(proc)
        return proc

    yield make
    for p in started:
        if p.proc.poll() is None:
            p.proc.send_signal(signal.SIGKILL)
        p.proc.wait(10)


def tracebacks(d: DaemonProc) -> list[str]:
    """Log lines that show an unhandled exception (a bug, whatever the input)."""
    return [ln for ln in d.log_lines if "Traceback" in ln or "crashed" in ln]


def wait_log_count(
    d: DaemonProc, needle: str, count: int, *, also: str = "", timeout: float = 10.0
) -> None:
    """Until at least `count` log lines contain `needle` (and `also`)."""

    def n() -> int:
        return sum(needle in ln and also in ln for ln in d.log_lines)

    with d._log_cv:  # DaemonProc's own condition: notified on every new log line
        ok = d._log_cv.wait_for(lambda: n() >= count or d.proc.poll() is not None, timeout)
        ok = ok and n() >= count
    if not ok:
        raise AssertionError(
            f"daemon logged {needle!r}{f' with {also!r}' if also else ''} {n()} time(s), "
            f"wanted {count}; log tail:\n" + "".join(d.log_lines[-20:])
        )
