"""Bugs this suite found in code it does not own, one test each (docs/reliability.md).

All eight are fixed; each test stays as a regression test. A new bug found here gets
`xfail(strict=True)` until it is fixed (the suite turns red on XPASS, so the marker
cannot outlive the fix). docs/reliability.md lists each bug and its fix.
"""

from __future__ import annotations

import contextlib
import json
import resource
import time
import tracemalloc
from pathlib import Path

import pytest

from trackballd.config import load_config
from trackballd.devices.formats.logfile import decode_line
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import AbsolutePosition, RelativeMotion
from trackballd.devices.serial.virtual import VirtualSerialTrackball
from trackballd.errors import ConfigError, LogFormatError
from trackballd.stream import protocol as P
from trackballd.stream.server import PoseServer

from .conftest import DaemonFactory, wait_log_count
from .helpers import RawClient, record_result


def _block(n: int, raw: bytes) -> str:
    import base64
    import zlib

    z = base64.b64encode(zlib.compress(raw, 9)).decode()
    return json.dumps({"k": "rels", "d": "a", "n": n, "z": z})


@pytest.mark.parametrize("n", [2**31, 2**62])
def test_log_block_count_is_bounded(n: int, tmp_path: Path) -> None:
    """A block's `n` went to zlib.decompress(bufsize=n * itemsize) unchecked: MemoryError or
    OverflowError, not a ValueError, so one corrupt line crashed iter_log and replay.
    Found by this suite; fixed (logfile._unpack caps n at MAX_BLOCK)."""
    line = _block(n, b"\0" * 56)
    with pytest.raises(ValueError):
        decode_line(line)
    f = tmp_path / "bad.jsonl"
    f.write_text('{"format":"trackballd-log","version":1,"meta":{}}\n' + line + "\n")
    with pytest.raises(LogFormatError, match=r"bad\.jsonl:2"):
        list(open_recording(f).records())


def test_log_block_decompression_is_bounded() -> None:
    """A block was inflated in full before its size was checked against `n` (a 64 kB line
    took 141 MB). Found by this suite; fixed (logfile._unpack inflates at most n rows)."""
    line = _block(1, b"\0" * (64 << 20))  # says 1 row (56 bytes), inflates to 64 MB
    assert len(line) < 200_000
    tracemalloc.start()
    try:
        with pytest.raises(ValueError):
            decode_line(line)
        _cur, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20, f"decoding one line took {peak >> 20} MB"


SIM = '[[devices]]\nurl = "sim://circle?rate=1000"\nid = "sim"\n'


def test_recording_cut_by_a_full_disk_still_replays(daemon: DaemonFactory) -> None:
    """On ENOSPC / EFBIG the part of a flush that fit stayed in the file: the recording ended
    in half a line and did not replay without --skip-bad. Found by this suite; fixed
    (logfile.BufferedFileWriter._write)."""
    d = daemon(SIM, record=True)
    assert d.record is not None
    with RawClient(str(d.socket)) as c:
        c.wait_poses(100)
        limit = d.record.stat().st_size + 32 * 1024
        _soft, hard = resource.prlimit(d.proc.pid, resource.RLIMIT_FSIZE)
        resource.prlimit(d.proc.pid, resource.RLIMIT_FSIZE, (limit, hard))
        d.wait_log("streaming goes on without recording", timeout=20)
    assert d.record.read_bytes().endswith(b"\n")
    assert sum(1 for _ in open_recording(d.record).records()) > 0


def test_a_full_disk_mid_batch_loses_no_reading(daemon: DaemonFactory) -> None:
    """At 8 kHz a drain holds several readings, and the write that fails is made while
    recording the first of them. The daemon then recorded the next one into the
    recorder it had already dropped: an assertion, a traceback and the rest of the
    batch lost. Found in review; fixed (the drain checks the recorder per reading)."""
    from .conftest import tracebacks

    d = daemon('[[devices]]\nurl = "sim://circle?rate=8000"\nid = "sim"\n', record=True)
    assert d.record is not None
    with RawClient(str(d.socket)) as c:
        c.wait_poses(100)
        limit = d.record.stat().st_size + 32 * 1024
        _soft, hard = resource.prlimit(d.proc.pid, resource.RLIMIT_FSIZE)
        resource.prlimit(d.proc.pid, resource.RLIMIT_FSIZE, (limit, hard))
        d.wait_log("streaming goes on without recording", timeout=20)
        n = c.pose_count
        c.wait_poses(n + 300)  # streaming goes on
    assert d.proc.poll() is None and tracebacks(d) == []


@pytest.mark.parametrize("token", ["t" * 129, "é" * 70], ids=["129-ascii", "70-accented"])
def test_config_token_limit_matches_the_server(token: str, short_dir: Path) -> None:
    cfg = short_dir / "c.toml"
    cfg.write_text(f'[outputs.stream]\ntcp = "127.0.0.1:0"\ntoken = "{token}"\n')
    none = short_dir / "none"
    try:
        config = load_config(cfg, system_path=none, user_path=none)
    except ConfigError as e:
        assert "outputs.stream.token" in str(e) and str(cfg) in str(e)
        return
    # what the daemon does with it next
    s = config.outputs.stream
    PoseServer(unix_path=short_dir / "s.sock", tcp=s.tcp_address, token=s.token)
    assert len(token.encode()) <= P.MAX_TOKEN_BYTES


def test_reconnect_within_1s_after_a_long_unplug(daemon: DaemonFactory, short_dir: Path) -> None:
    link = str(short_dir / "ttyTB")
    m = VirtualSerialTrackball("microsoft", link=link, answer_id=False).start()
    try:
        d = daemon(f'[[devices]]\nurl = "serial://{link}?protocol=microsoft"\nid = "tb"\n')
        d.wait_log("tb: opened")
        with RawClient(str(d.socket)) as c:
            c.wait(
                lambda evs: any(getattr(e.ev, "status", "") == "connected" for e in evs), 5, "up"
            )
            m.unplug()
            # away long enough for the backoff to reach its cap
            wait_log_count(d, "tb: cannot open", 1, also="retrying in 0.50s", timeout=15)
            back_ns = time.monotonic_ns()
            m.start()
            c.wait(
                lambda evs: sum(getattr(e.ev, "status", "") == "connected" for e in evs) >= 2,
                5,
                "connected again",
            )
            up = [e.ev for e in c.snapshot() if getattr(e.ev, "status", "") == "connected"][-1]
        ms = (up.t_ns - back_ns) / 1e6
        record_result("reconnect after a long unplug (pty)", faults=1, reconnect_ms=round(ms, 1))
        assert ms < 1000, f"reconnected {ms:.0f} ms after the device came back"
    finally:
        m.close()


def test_one_device_with_two_kinds_of_reading() -> None:
    from trackballd.config import config_from_toml
    from trackballd.controller import Pipeline

    from .test_fuzz import MIXED_KIND_REPRO

    p = Pipeline(config_from_toml("").pipeline_config())
    for r in MIXED_KIND_REPRO:
        with contextlib.suppress(ValueError):  # a documented skip would be fine
            p.feed(r)


def test_a_device_whose_first_reading_is_absolute_then_relative() -> None:
    """Found by the pipeline fuzz: a first absolute reading with a button down began a
    drag before the device had a kind, so the relative readings after it took the
    relative fast path with the absolute drag (no step) and crashed (TypeError)."""
    from trackballd.config import config_from_toml
    from trackballd.controller import Pipeline

    p = Pipeline(config_from_toml("").pipeline_config())
    p.feed(AbsolutePosition(0, 0, 0, 0, 0, 0, 0.5, False, 1, device_id="a"))
    p.feed(RelativeMotion(0, 0, 0, 0, 1, device_id="a"))
    poses = p.feed(RelativeMotion(0, 1, 0, 0, 1, device_id="a"))
    assert all(abs(sum(c * c for c in q.rbt.r) - 1) < 1e-12 for q in poses)


MIXED_LOG = """{"format":"trackballd-log","version":1,"created_ns":0,"meta":{}}
{"k":"rel","t":1000000,"s":1,"d":"pad","dx":0,"dy":0,"b":1}
{"k":"abs","t":2000000,"s":2,"d":"pad","x":0,"y":0,"x0":0,"x1":100,"y0":0,"y1":100,"p":0.5,"touch":false,"b":2}
{"k":"rel","t":3000000,"s":3,"d":"pad","dx":0,"dy":1,"b":0}
{"k":"rel","t":4000000,"s":4,"d":"pad","dx":3,"dy":1,"b":1}
"""


def test_daemon_survives_a_pipeline_bug_without_a_traceback(
    daemon: DaemonFactory, short_dir: Path
) -> None:
    from .conftest import tracebacks

    log = short_dir / "mixed.jsonl"
    log.write_text(MIXED_LOG)
    d = daemon(f'[[devices]]\nurl = "replay://{log}?speed=max"\nid = "pad"\n')
    with RawClient(str(d.socket)) as c:
        # the replay's end is reported as `stale`: every reading has been processed
        c.wait(lambda evs: any(getattr(e.ev, "status", "") == "stale" for e in evs), 10, "end")
    assert tracebacks(d) == []
