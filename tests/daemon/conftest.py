"""A real `trackballd run` subprocess on the simulated device, with temporary paths."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest


@dataclass
class DaemonProc:
    proc: subprocess.Popen[str]
    socket: Path
    config: Path
    record: Path | None
    log_lines: list[str] = field(default_factory=list)
    _log_cv: threading.Condition = field(default_factory=threading.Condition)

    def wait_log(self, needle: str, timeout: float = 10.0) -> str:
        """Block until a stderr line containing `needle` appears (the daemon logs what it did)."""
        with self._log_cv:
            ok = self._log_cv.wait_for(
                lambda: (
                    any(needle in line for line in self.log_lines) or self.proc.poll() is not None
                ),
                timeout,
            )
            hit = [line for line in self.log_lines if needle in line]
        if not ok or not hit:
            raise AssertionError(
                f"daemon never logged {needle!r}; log:\n" + "".join(self.log_lines)
            )
        return hit[-1]

    def signal(self, sig: int) -> None:
        self.proc.send_signal(sig)


def _pump(d: DaemonProc) -> None:
    assert d.proc.stderr is not None
    for line in d.proc.stderr:
        with d._log_cv:
            d.log_lines.append(line)
            d._log_cv.notify_all()
    with d._log_cv:
        d._log_cv.notify_all()


def start_daemon(
    tmp_path: Path,
    config_text: str,
    *args: str,
    record: bool = False,
    start_timeout: float = 10.0,
) -> DaemonProc:
    cfg = tmp_path / "config.toml"
    cfg.write_text(config_text)
    sock = tmp_path / "tb.sock"
    rec = tmp_path / "rec.jsonl" if record else None
    env = dict(os.environ)
    env["HOME"] = str(tmp_path)  # no user config leaks in
    env["XDG_CONFIG_HOME"] = str(tmp_path / "xdg")
    cmd = [sys.executable, "-m", "trackballd", "run", "--config", str(cfg), "--socket", str(sock)]
    if rec is not None:
        cmd += ["--record", str(rec)]
    cmd += list(args)
    proc = subprocess.Popen(
        cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env
    )
    d = DaemonProc(proc, sock, cfg, rec)
    threading.Thread(target=_pump, args=(d,), daemon=True).start()
    try:
        d.wait_log("running:", start_timeout)
    except BaseException:
        proc.kill()  # a daemon that never came up must not outlive the test
        proc.wait(10)
        raise
    return d


@pytest.fixture
def daemon_factory(tmp_path: Path) -> Iterator:
    started: list[DaemonProc] = []

    def make(config_text: str = "", *args: str, record: bool = False) -> DaemonProc:
        d = start_daemon(tmp_path, config_text, *args, record=record)
        started.append(d)
        return d

    yield make
    for d in started:
        if d.proc.poll() is None:
            d.proc.send_signal(signal.SIGKILL)
        d.proc.wait(10)
