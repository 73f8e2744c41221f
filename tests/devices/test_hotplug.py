"""Hotplug: uevent parsing on real kernel bytes, and a reconnect woken by an event.

The bytes in tests/data/uevents were captured from the kernel tier's guest kernel while
a uhid mouse was created and destroyed. `ReconnectingSource` is driven here through a
socketpair standing in for the netlink socket, carrying those same bytes; the real
netlink socket and the real daemon are in tests/kernel/test_hotplug.py.
"""

from __future__ import annotations

import base64
import logging
import queue
import select
import socket
import threading
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from trackballd.devices.base import ReconnectingSource
from trackballd.devices.hotplug import (
    DROPPED,
    HotplugWatcher,
    KernelUevents,
    Uevent,
    parse_uevent,
)
from trackballd.devices.readings import DeviceInfo, Reading, Status
from trackballd.errors import DeviceError, DeviceLost

DATA = Path(__file__).resolve().parent.parent / "data" / "uevents" / "m90-create-destroy.b64"
MESSAGES = [
    base64.b64decode(line)
    for line in DATA.read_text().splitlines()
    if line.strip() and not line.startswith("#")
]


def _by_node(devname: str) -> bytes:
    return next(m for m in MESSAGES if f"\0DEVNAME={devname}\0".encode() in m)


def test_parses_every_captured_message() -> None:
    evs = [parse_uevent(m) for m in MESSAGES]
    assert all(e is not None for e in evs)
    got = [(e.action, e.subsystem, e.devname) for e in evs if e is not None]
    assert ("add", "hidraw", "hidraw0") in got
    assert ("add", "input", "input/event1") in got
    assert ("add", "input", "") in got  # the inputN parent has no node
    assert ("remove", "hidraw", "hidraw0") in got
    hidraw = parse_uevent(_by_node("hidraw0"))
    assert hidraw is not None
    assert hidraw.devpath == "/devices/virtual/misc/uhid/0003:046D:C05A.0001/hidraw/hidraw0"
    assert hidraw.seqnum > 0
    seqs = [e.seqnum for e in evs if e is not None]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)


def test_watcher_wakes_only_on_node_adds_in_its_subsystems() -> None:
    w = HotplugWatcher(_Pair(), ("input",))
    evs = [e for m in MESSAGES if (e := parse_uevent(m)) is not None]
    assert [e.devname for e in evs if w.matches(e)] == ["input/event1"]  # not mouse0
    assert w.matches(DROPPED)
    w.close()


@pytest.mark.parametrize("cut", range(0, 120, 7))
def test_truncated_message_is_none_or_consistent(cut: int) -> None:
    msg = _by_node("hidraw0")[:cut]
    ev = parse_uevent(msg)
    if ev is not None:
        assert ev.action == "add" and ev.devpath.startswith("/devices/")


@given(st.binary(max_size=300))
def test_garbage_never_raises(data: bytes) -> None:
    ev = parse_uevent(data)
    assert ev is None or isinstance(ev, Uevent)


def test_libudev_format_and_mismatched_header_are_not_kernel_events() -> None:
    assert parse_uevent(b"libudev\0" + _by_node("hidraw0")) is None
    forged = _by_node("hidraw0").replace(b"add@", b"remove@", 1)
    assert parse_uevent(forged) is None


def test_a_message_from_a_process_is_not_believed() -> None:
    """Only the kernel (netlink port 0) sends uevents; anyone may address the group."""
    try:
        src = KernelUevents()
        tx = socket.socket(socket.AF_NETLINK, socket.SOCK_DGRAM, 15)
    except OSError as e:
        pytest.skip(f"no uevent netlink socket here: {e}")
    with tx:
        try:
            tx.sendto(_by_node("hidraw0"), (0, 1))
        except PermissionError as e:
            pytest.skip(f"cannot send to the uevent group: {e}")
        w = HotplugWatcher(src, ("hidraw",))
        try:
            forged = parse_uevent(_by_node("hidraw0"))
            assert forged is not None
            for _ in range(100):  # until it has come (real events may come first)
                for ev in w.wait(0.1):
                    assert ev.devpath != forged.devpath, "a forged uevent woke it"
                if src.skipped:
                    break
            assert src.skipped == 1
        finally:
            w.close()


class _Pair:
    """A datagram socketpair in the netlink socket's place: the test writes real uevent
    bytes into one end, the watcher parses what comes out of the other."""

    name = "test uevents"

    def __init__(self) -> None:
        self.rx, self.tx = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.rx.setblocking(False)

    def fileno(self) -> int:
        return self.rx.fileno()

    def receive(self) -> list[Uevent]:
        out = []
        while True:
            try:
                data = self.rx.recv(16384)
            except BlockingIOError:
                return out
            if (ev := parse_uevent(data)) is not None:
                out.append(ev)

    def close(self) -> None:
        self.rx.close()
        self.tx.close()


class _Dev:
    hotplug_subsystems = ("hidraw",)

    def __init__(self, present: threading.Event) -> None:
        self.present = present
        self.info = DeviceInfo("hid://test", "test mouse", "relative")
        self.done = threading.Event()

    def open(self) -> None:
        if not self.present.is_set():
            raise DeviceError("no such device")

    def read(self, timeout_s: float) -> list[Reading]:
        if self.done.wait(timeout_s):
            raise DeviceLost("gone")
        return []

    def close(self) -> None:
        pass


class _Rig:
    """A source whose device is absent, watched through a `_Pair`; its batches go to a
    queue from the source's own thread."""

    def __init__(self) -> None:
        self.pair = _Pair()
        self.present = threading.Event()
        self.attempts = 0
        self.first_try = threading.Event()
        self.out: queue.Queue[list[Reading] | None] = queue.Queue()

        def factory() -> _Dev:
            self.attempts += 1
            self.first_try.set()
            return _Dev(self.present)

        self.src = ReconnectingSource(
            factory,
            "hid://test",
            hotplug=lambda subs: HotplugWatcher(self.pair, subs),
            hotplug_poll_s=600.0,  # only an event can wake it within the test
        )
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        for batch in self.src.readings():
            self.out.put(batch)
        self.out.put(None)

    def status(self) -> Status:
        while True:
            batch = self.out.get(timeout=30)
            assert batch is not None, "the source ended"
            for r in batch:
                if hasattr(r, "status"):
                    return r.status  # type: ignore[no-any-return]

    def finish(self) -> None:
        self.src.stop()
        self.thread.join(30)
        assert not self.thread.is_alive(), "stop() did not end the hotplug wait"


def test_an_add_event_reopens_at_once(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="trackballd.devices.base")
    rig = _Rig()
    try:
        assert rig.first_try.wait(30)
        # Unrelated first: an input node and a module load do not wake a hidraw wait.
        # (They did: the select woke, nothing matched, and that counted as the poll, so
        # every other device's uevent was an open attempt.)
        rig.pair.tx.send(_by_node("input/event1"))
        rig.pair.tx.send(next(m for m in MESSAGES if m.startswith(b"add@/module/")))
        pause = threading.Event()
        while select.select([rig.pair.rx], [], [], 0)[0]:  # until the watcher read them
            pause.wait(0.01)
        pause.wait(0.3)  # an attempt they started would have been made by now
        assert rig.attempts == 1
        rig.present.set()
        rig.pair.tx.send(_by_node("hidraw0"))
        assert rig.status() is Status.CONNECTED
        assert rig.attempts == 2
        assert rig.src.hotplug_wakeups == 1
        text = caplog.text
        assert "waiting for the device (hotplug: test uevents" in text
        assert "on hotplug event add hidraw0 (hidraw)" in text
        assert rig.src.watcher is None  # closed while the device is open
    finally:
        rig.finish()


def test_a_burst_of_events_does_not_spin() -> None:
    rig = _Rig()
    try:
        assert rig.first_try.wait(30)
        # 100 events over ~0.5 s: a watcher that tried on each would try ~100 times.
        idle = threading.Event()
        for _ in range(100):
            rig.pair.tx.send(_by_node("hidraw0"))
            idle.wait(0.005)
        # The device is still absent: each wake is an attempt that fails. Once the source
        # has read the whole burst, the device comes and one more event brings it in.
        while select.select([rig.pair.rx], [], [], 0)[0]:
            idle.wait(0.02)  # the source drains on its own schedule (the backoff)
        rig.present.set()
        rig.pair.tx.send(_by_node("hidraw0"))
        assert rig.status() is Status.CONNECTED
        # 101 events; attempts no closer than the backoff (50 ms doubling) while the
        # events come and for HOTPLUG_SETTLE_S (2 s) after: about ten, not a hundred.
        assert 3 <= rig.attempts <= 16, rig.attempts
    finally:
        rig.finish()


def test_stop_ends_a_hotplug_wait() -> None:
    rig = _Rig()
    assert rig.first_try.wait(30)
    rig.finish()
    assert rig.out.get(timeout=30) is None


@pytest.mark.parametrize(("env", "watched"), [("0", False), ("", True)])
def test_poll_setting_zero_turns_the_watcher_off(
    monkeypatch: pytest.MonkeyPatch, env: str, watched: bool
) -> None:
    """TRACKBALLD_HOTPLUG_POLL_S=0: the source polls with the backoff, as before."""
    try:
        KernelUevents().close()
    except OSError as e:
        pytest.skip(f"no uevent netlink socket here: {e}")
    monkeypatch.setenv("TRACKBALLD_HOTPLUG_POLL_S", env)
    tried = threading.Event()
    present = threading.Event()

    class Dev(_Dev):
        def open(self) -> None:  # after the source chose whether to watch
            tried.set()
            super().open()

    def factory() -> _Dev:
        return Dev(present)

    src = ReconnectingSource(factory, "hid://test")
    it = src.readings()
    t = threading.Thread(target=lambda: next(it, None), daemon=True)
    t.start()
    assert tried.wait(30)
    assert (src.watcher is not None) is watched
    assert src.hotplug_poll_s == (2.0 if watched else 0.0)
    src.stop()
    t.join(30)
    assert not t.is_alive()
