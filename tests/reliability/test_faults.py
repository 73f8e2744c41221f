"""Faults with the real daemon: unplugs mid-drag, line noise, kill -9 while recording,
100 stalled clients, malformed control messages, a full disk.

Each test runs `trackballd run` as a subprocess (tests/daemon/conftest.py's
`start_daemon`) and watches it the way users do: through real stream clients, its
log, its recording and /proc. Times come from the status and pose messages
(the daemon's monotonic clock, the same clock as this process's).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import resource
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

from trackballd.controller import Pipeline, Pose
from trackballd.devices.formats.logfile import ControlRecord, PoseRecord
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import DeviceStatus, Reading, RelativeMotion
from trackballd.devices.serial.decoders import PROTOCOLS, decoder_for
from trackballd.devices.serial.virtual import VirtualSerialTrackball
from trackballd.stream import protocol as P

from . import strategies as S
from .conftest import DaemonFactory, tracebacks, wait_log_count
from .helpers import (
    RawClient,
    angle_between,
    drain_until_closed,
    record_result,
    rss_kb,
    stalled_client,
)

HOME = (1.0, 0.0, 0.0, 0.0)  # object 1's default rotation (config: [[scene.objects]] = identity)
DEG = math.pi / 180


def statuses(c: RawClient, device: str) -> list[P.StatusEvent]:
    return [s for _rx, s in c.statuses() if s.device == device]


def transitions(c: RawClient, device: str) -> list[str]:
    out: list[str] = []
    for s in statuses(c, device):
        if s.status in ("lost", "connected") and (not out or out[-1] != s.status):
            out.append(s.status)
    return out


def seen_seq(c: RawClient, n: int, timeout: float = 5.0) -> Pose:
    c.wait(
        lambda evs: any(isinstance(e.ev, Pose) and e.ev.seq >= n for e in evs), timeout, f"seq {n}"
    )
    return next(p for _rx, p in c.poses() if p.seq >= n)


# ----- unplug mid-drag: the simulated device -------------------------------------------
# One long drag (the button held for 20 s), unplugged for 300 ms every second.
LONG_DRAG = """
name = "long-drag"
[[step]]
type = "circle"
radius = 150
turns = 10
duration = 20.0
"""


def _rotation_per_pose(poses: list[Pose]) -> float:
    """Median rotation (rad) from one computed pose to the next (the drag's speed)."""
    steps = [
        angle_between(p.rbt.r, q.rbt.r) / (q.seq - p.seq)
        for p, q in itertools.pairwise(poses)
        if q.seq > p.seq
    ]
    return statistics.median(steps) if steps else 0.0


def test_sim_unplug_mid_drag_reconnects_and_keeps_the_pose(
    daemon: DaemonFactory, short_dir: Path
) -> None:
    script = short_dir / "long-drag.toml"
    script.write_text(LONG_DRAG)
    url = f"sim://script/{script}?rate=1000&unplug_every_ms=1000&unplug_ms=300"
    d = daemon(f'[[devices]]\nurl = "{url}"\nid = "sim"\n')
    cycles = 3
    with RawClient(str(d.socket)) as c:

        def done(evs: list) -> bool:
            # `cycles` reconnects, and poses after the last one
            k = [i for i, e in enumerate(evs) if getattr(e.ev, "status", "") == "connected"]
            return len(k) > cycles and any(isinstance(e.ev, Pose) for e in evs[k[cycles] :])

        c.wait(done, cycles * 1.5 + 5, f"{cycles} unplug cycles")
        events = c.snapshot()
    assert transitions(c, "sim")[: 2 * cycles + 1] == ["connected", *["lost", "connected"] * cycles]
    # indices in stream order: a pose computed just before the unplug may be sent right
    # after the `lost` status (status frames go first in a write), never after `connected`
    st = [i for i, e in enumerate(events) if getattr(e.ev, "status", "") in ("lost", "connected")]
    reconnect_ms, kept = [], []
    for i_lost, i_back in itertools.pairwise(st):
        lost, back = events[i_lost], events[i_back]
        if not (lost.ev.status == "lost" and back.ev.status == "connected"):
            continue
        # The device is back 300 ms after it went; the daemon must see it within 1 s.
        gone_ms = (back.ev.t_ns - lost.ev.t_ns) / 1e6
        reconnect_ms.append(gone_ms - 300)
        assert gone_ms - 300 < 1000, f"reconnected {gone_ms - 300:.0f} ms after the device returned"
        before = [e.ev for e in events[:i_back] if isinstance(e.ev, Pose)]
        after = [e.ev for e in events[i_back:] if isinstance(e.ev, Pose)]
        assert before and after
        b, a = before[-1], after[0]
        # Mid-drag: poses right up to the unplug and soon after the reconnect (this VM
        # stalls a process for up to ~100 ms now and then; the unplug itself is 300).
        assert lost.ev.t_ns - b.t_ns < 200e6 and a.t_ns - back.ev.t_ns < 200e6
        jump = angle_between(b.rbt.r, a.rbt.r)
        away = angle_between(HOME, b.rbt.r)
        kept.append((away / DEG, jump / DEG))
        # Continues from where it was, not from home and not with the motion while
        # away (300 ms of it): at most the drag's own rotation over the poses computed
        # in between (after a stall a client gets only a batch's newest pose), measured
        # per pose from the poses just before the unplug.
        per_pose = _rotation_per_pose(before[-60:])
        allowed = 2 * DEG + 2 * per_pose * (a.seq - b.seq)
        assert jump < allowed, (
            f"pose jumped {jump / DEG:.2f} deg over {a.seq - b.seq} poses "
            f"(allowed {allowed / DEG:.2f})"
        )
        assert abs(angle_between(HOME, a.rbt.r) - away) < allowed + 2 * DEG
    assert len(reconnect_ms) >= cycles
    assert any(away > 10 for away, _ in kept), "no unplug happened far from home"
    assert tracebacks(d) == []
    record_result(
        "sim unplug mid-drag",
        faults=len(reconnect_ms),
        reconnect_ms=[round(x, 1) for x in reconnect_ms],
        away_deg_jump_deg=[(round(a, 1), round(j, 4)) for a, j in kept],
    )


# ----- unplug mid-drag: a serial trackball on a pty ---------------------------------------
def drag(m: VirtualSerialTrackball, n: int, dx: int = 5, dy: int = 2) -> None:
    for _ in range(n):
        m.send(RelativeMotion(dx, dy, buttons=1))


def test_pty_unplug_mid_drag_reconnects_and_keeps_the_pose(
    daemon: DaemonFactory, short_dir: Path
) -> None:
    link = str(short_dir / "ttyTB")
    m = VirtualSerialTrackball("microsoft", link=link, answer_id=False).start()
    try:
        d = daemon(f'[[devices]]\nurl = "serial://{link}?protocol=microsoft"\nid = "tb"\n')
        d.wait_log("tb: opened")
        reconnect_ms, kept = [], []
        with RawClient(str(d.socket)) as c:
            c.wait(lambda _e: transitions(c, "tb") == ["connected"], 5, "connected")
            m.send(RelativeMotion(0, 0, buttons=1))  # press: the drag starts
            seq = 0
            for cycle in range(3):
                drag(m, 10)
                seq += 10
                before = seen_seq(c, seq)
                # The cable comes out mid-drag (button held) and goes back in.
                failed = sum("tb: cannot open" in ln for ln in d.log_lines)
                m.unplug()
                c.wait(lambda _e, k=cycle: transitions(c, "tb").count("lost") > k, 5, "lost")
                wait_log_count(d, "tb: cannot open", failed + 1)  # one reopen failed meanwhile
                replug_ns = time.monotonic_ns()
                m.start()
                c.wait(
                    lambda _e, k=cycle: transitions(c, "tb").count("connected") > k + 1,
                    5,
                    "connected again",
                )
                back = statuses(c, "tb")[-1]
                assert back.status == "connected"
                reconnect_ms.append((back.t_ns - replug_ns) / 1e6)
                # The hand still holds the button; the next packet continues the drag.
                m.send(RelativeMotion(0, 0, buttons=1))
                drag(m, 1)
                seq += 1
                after = seen_seq(c, seq)
                step = angle_between(before.rbt.r, after.rbt.r)
                away = angle_between(HOME, before.rbt.r)
                kept.append((away / DEG, step / DEG))
                assert away > 20 * DEG
                assert step < 15 * DEG, f"pose jumped {step / DEG:.1f} deg across the reconnect"
                assert abs(angle_between(HOME, after.rbt.r) - away) < 15 * DEG
            assert transitions(c, "tb") == ["connected", *["lost", "connected"] * 3]
        assert all(ms < 1000 for ms in reconnect_ms), reconnect_ms
        assert tracebacks(d) == []
    finally:
        m.close()
    record_result(
        "pty unplug mid-drag",
        faults=len(reconnect_ms),
        reconnect_ms=[round(x, 1) for x in reconnect_ms],
        away_deg_step_deg=[(round(a, 1), round(s, 2)) for a, s in kept],
    )


# ----- garbage on serial, every protocol -----------------------------------------------------
def _noise(protocol: str, rng) -> tuple[bytes, int]:
    """Line noise that fits no packet of `protocol`, and how many bytes of it must be dropped."""
    if protocol in ("microsoft", "intellimouse", "logitech"):
        data = bytes(rng.choice([b for b in range(256) if not b & 0x40]) for _ in range(37))
        noise = data + b"\x60\x01"  # then a torn packet: a header and one data byte
        if protocol == "logitech":
            # right after a packet a data byte is Logitech's optional 4th byte: 0x00 says
            # "middle and 4th up" (no change), so it is taken, not dropped
            return b"\x00" + noise, len(noise)
        return noise, len(noise)
    if protocol in ("mousesystems", "sun"):
        noise = bytes(rng.choice([b for b in range(256) if b & 0xF8 != 0x80]) for _ in range(37))
        return noise, len(noise)
    noise = b"garbage\n1 2 3 4 5 6 7\n\x00\xff\x10\n" + b"9" * 300 + b"\n"
    return noise, len(noise)


def test_serial_garbage_is_resynchronised_and_counted(
    daemon: DaemonFactory, short_dir: Path
) -> None:
    """One daemon, one virtual trackball per protocol: valid packets, noise that fits no
    packet, valid packets. The recording holds exactly the valid packets' readings (none
    lost: resynchronised at the very next packet) and the log counts exactly the noise."""
    import random

    rng = random.Random(9)
    mice = {
        p: VirtualSerialTrackball(p, link=str(short_dir / f"tty-{p}"), answer_id=False)
        for p in PROTOCOLS
    }
    plan: dict[str, tuple[bytes, bytes, bytes, int]] = {}
    for p in PROTOCOLS:
        before = [(rng.randint(-90, 90), rng.randint(-90, 90), 1, 0) for _ in range(20)]
        after = [(rng.randint(-90, 90), rng.randint(-90, 90), 1, 0) for _ in range(20)]
        noise, dropped = _noise(p, rng)
        a, b = (b"".join(S.encode_motions(p, ms)) for ms in (before, after))
        plan[p] = (a, noise, b, dropped)
    for m in mice.values():
        m.start()
    try:
        devices = "".join(
            f'[[devices]]\nurl = "serial://{m.link}?protocol={p}"\nid = "tb-{p}"\n'
            for p, m in mice.items()
        )
        d = daemon('[daemon]\nlog_level = "debug"\n' + devices, record=True)
        for p in PROTOCOLS:
            d.wait_log(f"tb-{p}: opened")
        for p, m in mice.items():
            for part in plan[p][:3]:
                m.write(part)
        for p in PROTOCOLS:
            # the transport logs each read's skipped bytes and the device's running total
            wait_log_count(d, f"tb-{p}: ", 1, also=f"({plan[p][3]} in all)")
        d.signal(signal.SIGTERM)
        assert d.proc.wait(10) == 0
    finally:
        for m in mice.values():
            m.close()
    assert d.record is not None
    got: dict[str, list[tuple[int, ...]]] = {p: [] for p in PROTOCOLS}
    for _line, r in open_recording(d.record).records():
        if isinstance(r, RelativeMotion):
            got[r.device_id.removeprefix("tb-")].append((r.dx, r.dy, r.buttons, r.wheel))
    for p in PROTOCOLS:
        a, _noise_bytes, b, _n = plan[p]
        ref = decoder_for(p)
        want = [(r.dx, r.dy, r.buttons, r.wheel) for r in ref.feed(a, 0) + ref.feed(b, 0)]
        assert got[p] == want, f"{p}: {len(got[p])} readings recorded, want {len(want)}"
    assert tracebacks(d) == []
    record_result(
        "serial garbage through the daemon",
        faults=len(PROTOCOLS),
        garbage_bytes_counted={p: plan[p][3] for p in PROTOCOLS},
        packets_lost=0,
    )


# ----- kill -9 while recording --------------------------------------------------------------
SIM = '[[devices]]\nurl = "sim://circle?rate=1000"\nid = "sim"\n'


def replay_poses(path: Path) -> tuple[list[Reading], list[PoseRecord], list[Pose]]:
    """Read a recording with the project's reader and run its inputs through a fresh
    pipeline built from the configuration the header records."""
    from trackballd.record.configjson import pipeline_config_from_json
    from trackballd.record.recorder import apply_control

    rec = open_recording(path)  # no skip_bad: every line must parse
    pipeline = Pipeline(pipeline_config_from_json(rec.meta["pipeline_config"], str(path)))
    readings, recorded, replayed = [], [], []
    for _line, r in rec.records():
        if isinstance(r, PoseRecord):
            recorded.append(r)
        elif isinstance(r, ControlRecord):
            pipeline, poses = apply_control(pipeline, r)
            replayed += poses
        else:
            readings.append(r)
            replayed += pipeline.feed(r)
    return readings, recorded, replayed


def test_kill_9_while_recording_loses_at_most_100_ms(daemon: DaemonFactory) -> None:
    lost_ms, kill_gap_ms, sizes = [], [], []
    for _ in range(3):
        d = daemon(SIM, record=True)
        with RawClient(str(d.socket)) as c:
            c.wait(lambda evs: sum(isinstance(e.ev, Pose) for e in evs) >= 300, 10, "poses")
            last = c.poses()[-1][1]
            kill_ns = time.monotonic_ns()
            d.proc.send_signal(signal.SIGKILL)
            assert d.proc.wait(10) == -signal.SIGKILL
        assert d.record is not None
        readings, recorded, replayed = replay_poses(d.record)
        motion = [r for r in readings if not isinstance(r, DeviceStatus)]
        assert motion and recorded
        # What the client had already seen was computed from readings the file must hold,
        # but for at most the last 100 ms.
        lost = (last.t_ns - motion[-1].t_ns) / 1e6
        lost_ms.append(lost)
        kill_gap_ms.append((kill_ns - motion[-1].t_ns) / 1e6)
        sizes.append(d.record.stat().st_size)
        assert lost <= 100, f"the recording ends {lost:.0f} ms before the last streamed pose"
        # ... and it replays: the same poses, bit for bit, in the same order.
        assert len(replayed) >= len(recorded)
        for want, got in zip(recorded, replayed, strict=False):
            assert (want.seq, want.t_ns, want.target) == (got.seq, got.t_ns, got.target)
            assert want.t == tuple(got.rbt.t) and want.q == tuple(got.rbt.r)
    record_result(
        "kill -9 while recording",
        faults=len(lost_ms),
        lost_before_last_streamed_ms=[round(x, 1) for x in lost_ms],
        recording_end_to_kill_ms=[round(x, 1) for x in kill_gap_ms],
        file_bytes=sizes,
    )


# ----- 100 slow or stalled clients ------------------------------------------------------
def _latency_stats(poses: list[tuple[int, Pose]]) -> tuple[float, float, float]:
    lat = sorted((rx - p.t_ns) / 1e6 for rx, p in poses)
    span = (poses[-1][1].t_ns - poses[0][1].t_ns) / 1e9
    return statistics.median(lat), lat[int(0.99 * (len(lat) - 1))], len(poses) / max(span, 1e-9)


# A drag fast enough (1900 px/s) that every 1 kHz reading moves: 1000 poses/s.
FAST_DRAG = """
name = "fast-drag"
[[step]]
type = "circle"
radius = 300
turns = 30
duration = 30.0
"""


def test_100_stalled_and_slow_clients(daemon: DaemonFactory, short_dir: Path) -> None:
    script = short_dir / "fast-drag.toml"
    script.write_text(FAST_DRAG)
    d = daemon(f'[[devices]]\nurl = "sim://script/{script}?rate=1000"\nid = "sim"\n')
    pid = d.proc.pid
    path = str(d.socket)
    with RawClient(path) as good:
        good.wait_poses(500)
        n0 = good.pose_count
        good.wait_poses(n0 + 1500)
        base = good.poses()[n0:]
        rss0 = rss_kb(pid)
        stalled = [stalled_client(path) for _ in range(70)]
        slow = [stalled_client(path, rcvbuf=8192) for _ in range(30)]
        slow_read = 0
        n1 = good.pose_count
        # Let every stalled socket fill up; the slow ones read a little now and then,
        # paced by the good client's progress (no sleeps).
        for k in range(1, 31):
            good.wait_poses(n1 + 100 * k)
            for s in slow:
                with contextlib.suppress(BlockingIOError):
                    slow_read += len(s.recv(512, socket.MSG_DONTWAIT))
            if k == 10:
                rss1 = rss_kb(pid)
        rss2 = rss_kb(pid)
        loaded = good.poses()[n1 + 1000 :]
        assert good.error is None and not good.closed
    base_p50, base_p99, base_rate = _latency_stats(base)
    p50, p99, rate = _latency_stats(loaded)
    assert d.proc.poll() is None
    # Unaffected: the same rate and no worse a typical latency. The margins allow for
    # this 2-core VM's stalls (a whole suite running), not for a client that waits on
    # the stalled ones: that would halve the rate and add the stall timeout.
    assert rate > 0.8 * base_rate, (rate, base_rate)
    assert p50 < base_p50 + 10.0, (p50, base_p50)
    # Flat: nothing accumulates for clients that do not read.
    assert rss2 - rss1 < 1024, (rss1, rss2)
    assert rss1 - rss0 < 8 * 1024, (rss0, rss1)
    assert slow_read > 0
    for s in stalled + slow:
        s.close()
    # the daemon is fine afterwards, and it logged no traceback
    with RawClient(path) as again:
        again.wait_poses(50)
    assert tracebacks(d) == []
    record_result(
        "100 stalled/slow clients",
        clients=len(stalled) + len(slow),
        rss_kb={"before": rss0, "after_1000_poses": rss1, "after_3000_poses": rss2},
        good_client={
            "alone": {
                "p50_ms": round(base_p50, 2),
                "p99_ms": round(base_p99, 2),
                "poses_per_s": round(base_rate),
            },
            "with_100": {
                "p50_ms": round(p50, 2),
                "p99_ms": round(p99, 2),
                "poses_per_s": round(rate),
            },
        },
    )


# ----- malformed control messages -----------------------------------------------------------
def _frame(mtype: int, payload: bytes) -> bytes:
    return P.HEADER.pack(P.SYNC, mtype, len(payload)) + payload


MALFORMED = [
    ("unknown type", _frame(0x8F, P._REQ.pack(11)), P.ErrorCode.UNKNOWN_TYPE, 11),
    ("bad size", _frame(P.MsgType.RESET, P._REQ.pack(12) + b"x"), P.ErrorCode.BAD_SIZE, 12),
    ("bad mode", _frame(P.MsgType.SET_MODE, P._SET_MODE.pack(13, 9)), P.ErrorCode.BAD_VALUE, 13),
    (
        "NaN viewport",
        _frame(
            P.MsgType.SET_VIEWPORT,
            P._SET_VIEWPORT.pack(14, 640, 480, 0, math.nan, 0, 0, 0, 1, 0, 0, 0),
        ),
        P.ErrorCode.BAD_VALUE,
        14,
    ),
    (
        "non-unit eye",
        _frame(
            P.MsgType.SET_VIEWPORT, P._SET_VIEWPORT.pack(15, 640, 480, 1, 45.0, 0, 0, 4, 2, 0, 0, 0)
        ),
        P.ErrorCode.BAD_VALUE,
        15,
    ),
    ("no such target", P.encode_select_target(16, 999), P.ErrorCode.REJECTED, 16),
    (
        "over the cap",
        _frame(P.MsgType.RESET, P._REQ.pack(17) + b"\0" * 60000),
        P.ErrorCode.OVER_CAP,
        17,
    ),
    ("second HELLO", P.encode_hello(), P.ErrorCode.BAD_VALUE, 0),
]


def test_malformed_control_messages_get_error_replies(daemon: DaemonFactory) -> None:
    d = daemon(SIM)
    with RawClient(str(d.socket)) as c:
        c.wait_poses(20)
        for _name, frame, _code, _rid in MALFORMED:
            c.send(frame)
        c.send(P.encode_set_mode(99, "trackball"))  # a good one after all that
        c.wait(lambda _e: any(a.request_id == 99 for a in c.of_type(P.Ack)), 5, "ACK #99")
        errors = c.of_type(P.ErrorReply)
        assert [(e.code, e.request_id) for e in errors] == [
            (code, rid) for _n, _f, code, rid in MALFORMED
        ]
        assert all(not e.fatal and e.message for e in errors)
        n = c.pose_count
        c.wait_poses(n + 100)  # still streaming, on the same connection
        assert not c.closed
    # a stream that is not ours at all: that client is told and dropped, nobody else
    with RawClient(str(d.socket)) as other:
        g = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        g.connect(str(d.socket))
        g.sendall(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
        (reply,) = P.ClientConnection().receive_data(drain_until_closed(g))
        g.close()
        assert isinstance(reply, P.ErrorReply) and reply.code == P.ErrorCode.BAD_FRAMING
        n = other.pose_count
        other.wait_poses(n + 100)
    assert d.proc.poll() is None and tracebacks(d) == []
    record_result(
        "malformed control messages", cases=len(MALFORMED) + 1, error_replies=len(errors) + 1
    )


# ----- disk full while recording ---------------------------------------------------------------
def test_disk_full_while_recording(daemon: DaemonFactory) -> None:
    """The recording's file hits RLIMIT_FSIZE mid-run (what a full disk looks like to
    write(2), with EFBIG instead of ENOSPC): a clear error, and streaming goes on."""
    d = daemon(SIM, record=True)
    assert d.record is not None
    with RawClient(str(d.socket)) as c:
        c.wait_poses(100)
        limit = d.record.stat().st_size + 32 * 1024
        _soft, hard = resource.prlimit(d.proc.pid, resource.RLIMIT_FSIZE)
        resource.prlimit(d.proc.pid, resource.RLIMIT_FSIZE, (limit, hard))
        line = d.wait_log("streaming goes on without recording", timeout=20)
        assert str(d.record) in line and "File too large" in line
        n = c.pose_count
        c.wait_poses(n + 300)  # streaming goes on
        assert not c.closed
    assert d.proc.poll() is None and tracebacks(d) == []
    size = d.record.stat().st_size
    assert size <= limit
    record_result(
        "disk full while recording (RLIMIT_FSIZE)", faults=1, file_bytes=size, limit=limit
    )


def test_recording_to_a_full_device(short_dir: Path) -> None:
    """`--record /dev/full`: every write fails with ENOSPC from the start, so the daemon
    refuses to start (asked to record, it must not run without the recording)."""
    env = dict(os.environ, HOME=str(short_dir), XDG_CONFIG_HOME=str(short_dir / "xdg"))
    sock = short_dir / "tb.sock"
    r = subprocess.run(
        [sys.executable, "-m", "trackballd", "run", "--device", "sim://demo",
         "--socket", str(sock), "--record", "/dev/full"],
        capture_output=True, text=True, env=env, timeout=60,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert "/dev/full" in r.stderr and "No space left on device" in r.stderr
    assert "Traceback" not in r.stderr and not sock.exists()
    record_result("disk full from the start (/dev/full)", faults=1)
