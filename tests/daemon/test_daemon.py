"""The daemon as a user runs it: a subprocess on the simulated device, real socket clients."""

from __future__ import annotations

import itertools
import re
import signal
import socket

import pytest

from trackballd.devices.formats.logfile import PoseRecord, iter_log
from trackballd.devices.readings import RelativeMotion
from trackballd.errors import ProtocolError
from trackballd.stream import protocol as P
from trackballd.stream.client import PoseClient

SIM = '[[devices]]\nurl = "sim://circle?rate=500"\nid = "sim"\n'


def _collect(client: PoseClient, n: int, timeout: float = 10.0) -> list:
    out = []
    while len(out) < n:
        p = client.recv(timeout=timeout)
        assert p is not None, f"only {len(out)} of {n} poses arrived within {timeout}s"
        out.append(p)
    return out


def test_poses_arrive_in_order(daemon_factory) -> None:
    d = daemon_factory(SIM)
    with PoseClient(d.socket, reconnect=False) as c:
        c.connect(timeout=5)
        poses = _collect(c, 200)
    seqs = [p.seq for p in poses]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert {p.device_id for p in poses} == {"sim"}
    # unit quaternions, as streamed
    for p in poses:
        assert abs(sum(c * c for c in p.rbt.r) - 1.0) < 1e-12


def _raw_hello(path) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(str(path))
    s.sendall(P.encode_hello())
    return s


def test_stalled_and_dead_clients_do_not_affect_others(daemon_factory) -> None:
    d = daemon_factory(SIM)
    stalled = []
    for _ in range(20):
        s = _raw_hello(d.socket)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.append(s)  # never read from
    dead = _raw_hello(d.socket)
    dead.close()
    with PoseClient(d.socket, reconnect=False) as c:
        c.connect(timeout=5)
        poses = _collect(c, 500)
    gaps = [b.seq - a.seq for a, b in itertools.pairwise(poses)]
    assert all(g >= 1 for g in gaps)
    assert d.proc.poll() is None
    for s in stalled:
        s.close()


def test_control_messages_and_bad_ones(daemon_factory) -> None:
    d = daemon_factory(SIM)
    with PoseClient(d.socket, reconnect=False) as c:
        c.connect(timeout=5)
        c.select_target(0, wait=True)
        # the eye is now the target: the circle drag moves target 0
        assert any(p.target == 0 for p in _collect(c, 300))
        c.set_mode("trackball", wait=True)
        c.reset(wait=True)
        with pytest.raises(ProtocolError, match="target"):
            c.select_target(99, wait=True)
        # still streaming after the rejected request
        assert len(_collect(c, 50)) == 50
    # garbage framing: that client is dropped, the daemon keeps serving others
    g = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    g.connect(str(d.socket))
    g.sendall(b"\xff" * 64)
    g.settimeout(5)
    while g.recv(4096):
        pass
    g.close()
    with PoseClient(d.socket, reconnect=False) as c:
        c.connect(timeout=5)
        assert len(_collect(c, 20)) == 20
    assert d.proc.poll() is None


def test_sighup_reopens_only_changed_devices(daemon_factory) -> None:
    two = SIM + '[[devices]]\nurl = "sim://spin?rate=200"\nid = "spin"\n'
    d = daemon_factory(two)
    d.wait_log("spin: opened")
    changed = SIM + '[[devices]]\nurl = "sim://figure8?rate=200"\nid = "spin"\n'
    d.config.write_text(changed)
    d.signal(signal.SIGHUP)
    line = d.wait_log("SIGHUP: reloaded")
    assert "0 added, 0 removed, 1 changed, 1 unchanged" in line
    assert not any("SIGHUP: closing sim" in x for x in d.log_lines)
    d.wait_log("SIGHUP: opening spin (sim://figure8")
    # a broken config keeps the running one
    d.config.write_text("[daemon]\nbogus = 1\n")
    d.signal(signal.SIGHUP)
    d.wait_log("configuration not reloaded")
    with PoseClient(d.socket, reconnect=False) as c:
        c.connect(timeout=5)
        assert len(_collect(c, 20)) == 20


def test_sigterm_flushes_the_recording_and_tells_clients(daemon_factory) -> None:
    d = daemon_factory(SIM, record=True)
    with PoseClient(d.socket, reconnect=False) as c:
        c.connect(timeout=5)
        last = _collect(c, 100)[-1]
        d.signal(signal.SIGTERM)
        assert d.proc.wait(10) == 0
    d.wait_log("recording closed")
    assert not d.socket.exists()
    with open(d.record) as f:
        header, recs = iter_log(f, str(d.record))
        records = [r for _, r in recs]  # every line parses: nothing half-written
    poses = [r for r in records if isinstance(r, PoseRecord)]
    assert poses and poses[-1].seq >= last.seq
    assert header["meta"]["devices"] == [{"id": "sim", "url": "sim://circle?rate=500"}]
    # The exit summary counts what the pipeline took: every reading the recording holds.
    m = re.search(r"sim: (\d+) readings in [\d.]+ s", d.wait_log("readings in"))
    assert m is not None
    readings = [r for r in records if isinstance(r, RelativeMotion)]
    assert int(m.group(1)) == len(readings) > 0
