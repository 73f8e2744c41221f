"""`kill -9` during a real `trackballd record` subprocess: the file still replays and misses
at most the last 100 ms of readings (the writer flushes every 50 ms, complete lines only).
SIGTERM ends it cleanly with everything written."""

from __future__ import annotations

import contextlib
import os
import random
import select
import signal
import subprocess
import sys
import time

import numpy as np

from trackballd.devices.formats.logfile import PoseRecord
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import RelativeMotion
from trackballd.record.configjson import pipeline_config_from_json
from trackballd.record.replayer import MemorySink, Replayer

from .helpers import recorded_poses

DEADLINE_S = 60.0


def _start(path, *extra):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "trackballd", "-q", "record", "sim://demo?rate=1000", "-o",
         str(path), "--status-every", "0.1", *extra],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
    )  # fmt: skip


def _wait_status_lines(proc, n: int) -> list[str]:
    """Read stderr until `n` status lines arrived (select with a deadline, no sleeping)."""
    assert proc.stderr is not None
    fd = proc.stderr.fileno()
    buf = b""
    deadline = time.monotonic() + DEADLINE_S
    while buf.count(b"readings") < n:
        left = deadline - time.monotonic()
        assert left > 0, f"no status from the recorder: {buf!r}"
        ready, _, _ = select.select([fd], [], [], left)
        if ready:
            chunk = os.read(fd, 4096)
            assert chunk, f"the recorder exited: {buf!r}"
            buf += chunk
    return buf.decode().splitlines()


def test_kill_9_loses_at_most_100_ms_and_the_file_replays(tmp_path) -> None:
    path = tmp_path / "killed.jsonl"
    proc = _start(path)
    try:
        _wait_status_lines(proc, 6)  # ~0.6 s of recording
        # kill at a moment unrelated to the recorder's status lines (and so to its flushes)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=random.uniform(0.0, 0.15))
        t_kill = time.monotonic_ns()  # the sim stamps readings with the same clock
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert path.read_bytes().endswith(b"\n")  # only complete lines were ever written

    rec = open_recording(path)  # no --skip-bad needed: nothing is half-written
    readings = [r for _, r in rec.records() if isinstance(r, RelativeMotion)]
    assert len(readings) > 300
    lost_ms = (t_kill - readings[-1].t_ns) / 1e6
    print(f"kill -9: the last {lost_ms:.1f} ms of readings were lost")
    assert 0 <= lost_ms <= 100, f"the last {lost_ms:.1f} ms of readings were lost"

    # ... and it replays to the poses that were recorded (a prefix: the poses of the very
    # last readings may have been waiting for the next flush)
    sink = MemorySink()
    Replayer(rec, pipeline_config_from_json(rec.meta["pipeline_config"])).run_offline(sink)
    got, want = sink.columns.arrays(), recorded_poses(path).arrays()
    n = len(want["seq"])
    assert n > 50 and len(got["seq"]) >= n
    assert (got["q"][:n].view(np.int64) == want["q"].view(np.int64)).all()
    assert (got["seq"][:n] == want["seq"]).all()


def test_sigterm_stops_cleanly_with_everything_written(tmp_path) -> None:
    path = tmp_path / "term.jsonl"
    proc = _start(path)
    try:
        _wait_status_lines(proc, 3)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    summary = err.decode().strip().splitlines()[-1]
    assert summary.startswith("recorded ")
    n = int(summary.split()[1])
    rec = open_recording(path)
    assert sum(1 for _, r in rec.records() if not isinstance(r, PoseRecord)) == n
