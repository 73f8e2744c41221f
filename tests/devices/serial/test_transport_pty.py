"""The real transport (pyserial) reading a virtual serial trackball on a real pseudo-terminal.

The mouse side writes the data files' bytes into the pty master; pyserial
opens the slave path through `device_from_url`. Split packets are made to
arrive in separate reads by writing the first part, reading it, then
writing the rest. No sleeps: reads wait with timeouts, threads hand over
through queues and events.
"""

from __future__ import annotations

import itertools
import queue
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from trackballd.devices.base import Backoff, Device, ReconnectingSource
from trackballd.devices.readings import DeviceStatus, RelativeMotion, Status
from trackballd.devices.serial import device_from_url
from trackballd.devices.serial.transport import SerialDevice
from trackballd.devices.serial.virtual import VirtualSerialTrackball
from trackballd.devices.urls import parse_device_url
from trackballd.errors import DeviceError, DeviceLost

from . import vectors as v

TIMEOUT = 5.0


def open_serial(url: str, device_id: str = "tb") -> SerialDevice:
    return device_from_url(parse_device_url(url), device_id)


@pytest.fixture
def mouse() -> Iterator[VirtualSerialTrackball]:
    with VirtualSerialTrackball("microsoft", answer_id=False) as m:
        yield m


def read_n(dev: Device, n: int, timeout_s: float = TIMEOUT) -> list[RelativeMotion]:
    got: list[RelativeMotion] = []
    deadline = threading.Event()
    timer = threading.Timer(timeout_s, deadline.set)
    timer.start()
    try:
        while len(got) < n and not deadline.is_set():
            got += [r for r in dev.read(0.2) if isinstance(r, RelativeMotion)]
    finally:
        timer.cancel()
    return got


def test_worked_examples_through_a_real_pty(mouse: VirtualSerialTrackball) -> None:
    vecs = v.microsoft()
    dev = open_serial(f"serial://{mouse.tty_path}?protocol=microsoft")
    assert isinstance(dev, Device)
    with dev:
        for vec in vecs:
            mouse.write(vec.data)
        got = read_n(dev, len(vecs))
    assert [(r.dx, r.dy, r.buttons) for r in got] == [(x.dx, x.dy, x.buttons) for x in vecs]
    assert all(r.device_id == "tb" for r in got)
    assert [r.seq for r in got] == list(range(1, len(vecs) + 1))
    assert all(b.t_ns >= a.t_ns > 0 for a, b in itertools.pairwise(got))


def test_packets_split_at_every_byte_boundary_across_reads(mouse: VirtualSerialTrackball) -> None:
    vecs = v.microsoft()
    with open_serial(f"serial://{mouse.tty_path}?protocol=microsoft") as dev:
        for vec in vecs:
            for k in range(1, len(vec.data)):
                mouse.write(vec.data[:k])
                # The head arrives alone: a read takes it and emits nothing yet.
                assert dev.read(TIMEOUT) == []
                assert mouse.pending() == 0
                mouse.write(vec.data[k:])
                (r,) = read_n(dev, 1)
                assert (r.dx, r.dy, r.buttons) == (vec.dx, vec.dy, vec.buttons), (vec.text, k)
        assert dev.decoder is not None and dev.decoder.dropped == 0


def test_garbage_between_packets_is_skipped_and_counted(mouse: VirtualSerialTrackball) -> None:
    vecs = v.microsoft()
    garbage = [b"\x00", b"\x3f\x12", b"\x05\x05\x05", b"", b"\x2a", b"\x11\x13", b"\x01"]
    torn = v.microsoft()[3].data[:2]  # a header and one byte, then a new header
    with open_serial(f"serial://{mouse.tty_path}?protocol=microsoft") as dev:
        for g, vec in zip(garbage, vecs, strict=True):
            mouse.write(g + vec.data)
        mouse.write(torn + vecs[0].data)
        got = read_n(dev, len(vecs) + 1)
        assert dev.decoder is not None
        assert dev.decoder.dropped == sum(map(len, garbage)) + len(torn)
    assert [(r.dx, r.dy, r.buttons) for r in got] == [
        (x.dx, x.dy, x.buttons) for x in [*vecs, vecs[0]]
    ]


def test_a_burst_of_packets_in_one_write(mouse: VirtualSerialTrackball) -> None:
    vecs = v.microsoft()
    burst = [vecs[i % len(vecs)] for i in range(700)]
    with open_serial(f"serial://{mouse.tty_path}?protocol=microsoft") as dev:
        writer = threading.Thread(target=mouse.write, args=(b"".join(x.data for x in burst),))
        writer.start()  # 2100 bytes may exceed what the pty buffers before a read
        got = read_n(dev, len(burst))
        writer.join(TIMEOUT)
    assert [(r.dx, r.dy, r.buttons) for r in got] == [(x.dx, x.dy, x.buttons) for x in burst]


def test_kensington_capture_through_a_pty_as_8n1() -> None:
    lines = v.capture()
    finals = []
    with VirtualSerialTrackball("logitech", answer_id=False) as mouse:
        dev = open_serial(f"serial://{mouse.tty_path}?protocol=logitech&bits=8")
        with dev:
            for cl in lines:
                mouse.write(cl.data)
                out = dev.read(TIMEOUT)
                while mouse.pending() or not out:
                    out += dev.read(TIMEOUT)
                finals.append(out[-1].buttons)
    assert finals == [cl.buttons for cl in lines]


@pytest.mark.parametrize("protocol", ["microsoft", "logitech", "intellimouse", "mousesystems"])
def test_auto_detection_from_the_identification(protocol: str) -> None:
    with VirtualSerialTrackball(protocol, answer_id=True) as mouse:
        dev = open_serial(f"serial://{mouse.tty_path}?protocol=auto&detect_ms=100")
        with dev:
            assert dev.protocol == protocol
            assert protocol in dev.info.name
            # Both resets (pyserial's open, the detection's) were answered before we go on.
            assert mouse.wait_flushes(2, TIMEOUT)
            mouse.write(mouse.encoder.encode_values(0, 0, 0))  # in sync (Mouse Systems)
            sent = [(5, -3, 1), (-40, 70, 3), (127, -128, 0)]
            for dx, dy, b in sent:
                mouse.write(mouse.encoder.encode_values(dx, dy, b))
            got = read_n(dev, 1 + len(sent) + (3 if protocol == "mousesystems" else 0))
        summed = [(r.dx, r.dy, r.buttons) for r in got if r.dx or r.dy or r.buttons]
        if protocol == "mousesystems":  # two deltas per packet: compare the sums
            assert sum(r.dx for r in got) == sum(s[0] for s in sent)
            assert sum(r.dy for r in got) == sum(s[1] for s in sent)
        else:
            assert summed == sent


def test_unplug_and_replug_with_reconnecting_source(tmp_path: Path) -> None:
    link = str(tmp_path / "ttyTrackball")
    mouse = VirtualSerialTrackball("microsoft", link=link, answer_id=False).start()
    url = f"serial://{link}?protocol=microsoft"
    source = ReconnectingSource(
        lambda: open_serial(url, "tb"), "tb", backoff=Backoff(0.01, 0.05), read_timeout_s=0.05
    )
    batches: queue.Queue = queue.Queue()

    def consume() -> None:
        for batch in source.readings():
            batches.put(batch)

    reader = threading.Thread(target=consume, daemon=True)
    reader.start()

    def next_status() -> DeviceStatus:
        while True:
            for r in batches.get(timeout=TIMEOUT):
                if isinstance(r, DeviceStatus):
                    return r

    def motions(n: int) -> list[RelativeMotion]:
        got: list[RelativeMotion] = []
        while len(got) < n:
            for r in batches.get(timeout=TIMEOUT):
                assert not isinstance(r, DeviceStatus), r
                got.append(r)
        return got

    vecs = v.microsoft()
    try:
        assert next_status().status is Status.CONNECTED
        for vec in vecs:
            mouse.write(vec.data)
        before = motions(len(vecs))
        mouse.unplug()
        lost = next_status()
        assert lost.status is Status.LOST
        mouse.replug()
        assert next_status().status is Status.CONNECTED
        for vec in reversed(vecs):
            mouse.write(vec.data)
        after = motions(len(vecs))
    finally:
        source.stop()
        reader.join(TIMEOUT)
        mouse.close()
    assert not reader.is_alive()
    expect = [(x.dx, x.dy, x.buttons) for x in vecs]
    assert [(r.dx, r.dy, r.buttons) for r in before] == expect
    assert [(r.dx, r.dy, r.buttons) for r in after] == expect[::-1]
    assert source.reconnects == 1


def test_socket_url_reads_a_tcp_serial_server() -> None:
    """serial+socket:// goes through pyserial's socket:// handler (ser2net and friends)."""
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    vecs = v.microsoft()
    opened = threading.Event()

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            # pyserial's socket handler discards what is pending when it opens.
            opened.wait(TIMEOUT)
            conn.sendall(b"".join(x.data for x in vecs))
            conn.recv(1)  # hold the connection until the client closes

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        with open_serial(f"serial+socket://127.0.0.1:{port}?protocol=microsoft") as dev:
            opened.set()
            got = read_n(dev, len(vecs))
    finally:
        t.join(TIMEOUT)
        server.close()
    assert [(r.dx, r.dy, r.buttons) for r in got] == [(x.dx, x.dy, x.buttons) for x in vecs]


def test_socket_peer_closing_is_device_lost() -> None:
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    accepted = threading.Event()

    def serve() -> None:
        conn, _ = server.accept()
        accepted.set()
        conn.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        with open_serial(f"serial+socket://127.0.0.1:{port}?protocol=microsoft") as dev:
            assert accepted.wait(TIMEOUT)
            with pytest.raises(DeviceLost):
                for _ in range(50):
                    dev.read(0.2)
    finally:
        t.join(TIMEOUT)
        server.close()


def test_missing_port_is_a_device_error_with_a_hint(tmp_path: Path) -> None:
    dev = open_serial(f"serial://{tmp_path}/nothing?protocol=microsoft")
    with pytest.raises(DeviceError, match="plugged in"):
        dev.open()
    with pytest.raises(DeviceError, match="not open"):
        dev.read(0.01)
    dev.close()  # idempotent, never raises


@pytest.mark.parametrize("protocol", ["text", "sun"])
def test_auto_that_assumed_wrong_warns_once_with_the_likely_protocol(protocol, caplog) -> None:
    """`protocol=auto` on a device that gives no identification assumes mousesystems; a
    `text` or `sun` device then decodes to nothing, which must not stay silent."""
    from trackballd.devices.sim.device import VirtualClock

    clock = VirtualClock(10**9)
    with VirtualSerialTrackball(protocol, answer_id=False) as m:
        dev = SerialDevice(m.tty_path, device_id="tb", detect_ms=20, clock=clock)
        with dev, caplog.at_level("WARNING", logger="trackballd"):
            assert dev.protocol == "mousesystems"  # the assumption
            for step in range(3):
                m.send(RelativeMotion(5, -3, buttons=1, device_id="tb"))
                batches = [dev.read(TIMEOUT)]
                while m.pending():
                    batches.append(dev.read(TIMEOUT))
                assert not any(batches), f"step {step}: decoded {batches}"
                clock.advance(600_000_000)  # 0.6 s of virtual time per packet
            warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1, warnings
    assert "none decode as mousesystems" in warnings[0]
    assert f"?protocol={protocol}" in warnings[0]
