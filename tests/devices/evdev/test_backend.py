"""The evdev:// backend and the node listing, on this machine's lack of /dev/input.

The device is a stand-in for python-evdev's `InputDevice` (a real pipe for its fd, so the
backend's select() is real); sysfs is a directory tree written in the kernel's formats.
What the kernel itself does (grab semantics, SYN_DROPPED from a real buffer overflow,
hotplug) is for the kernel tier: see docs/devices.md.
"""

from __future__ import annotations

import errno
import os
from collections import namedtuple
from dataclasses import replace
from pathlib import Path
from typing import ClassVar

import pytest

from trackballd.devices.evdev import listing
from trackballd.devices.evdev.backend import (
    RAW_EVENT,
    EvdevDevice,
    EvdevSelector,
    caps_from_device,
    parse_evdev_url,
)
from trackballd.devices.formats.evemu import parse_evemu
from trackballd.devices.readings import MultiAxis, RelativeMotion
from trackballd.devices.urls import open_url, parse_device_url
from trackballd.errors import DeviceError, DeviceLost, UnsupportedDevice

Info = namedtuple("Info", "bustype vendor product version")
Abs = namedtuple("Abs", "value min max fuzz flat resolution")
Ev = namedtuple("Ev", "sec usec type code value")


class FakeInputDevice:
    """The part of python-evdev's InputDevice the backend uses."""

    grabs: ClassVar[dict[str, FakeInputDevice]] = {}

    def __init__(
        self, path: str, caps: dict, *, name: str = "Fake Mouse", ids=(3, 0x46D, 0xC52B, 0x111)
    ):
        self.path = path
        self.name = name
        self.phys = "usb-0000:00:14.0-1/input0"
        self.info = Info(*ids)
        self._caps = caps
        self._r, self._w = os.pipe()
        self.fd = self._r
        self.queue: list[Ev] = []
        self.keys: set[int] = set()
        self.absvals: dict[int, int] = {}
        self.unplugged = False
        self.closed = False
        self.state_reads = 0

    def push(self, *events: tuple[int, int, int], t: float = 1.5) -> None:
        sec, usec = int(t), round((t - int(t)) * 1e6)
        self.queue += [Ev(sec, usec, *e) for e in events]
        os.write(self._w, b"x")

    def capabilities(self, verbose: bool = False, absinfo: bool = True) -> dict:
        return self._caps

    def absinfo(self, code: int) -> Abs:
        self.state_reads += 1
        a = dict(self._caps.get(3, []))[code]
        return a._replace(value=self.absvals.get(code, a.value))

    def active_keys(self, verbose: bool = False) -> list[int]:
        self.state_reads += 1
        if self.unplugged:
            raise OSError(errno.ENODEV, "No such device")
        return sorted(self.keys)

    def grab(self) -> None:
        holder = self.grabs.get(self.path)
        if holder is not None and holder is not self:
            raise OSError(errno.EBUSY, "Device or resource busy")
        self.grabs[self.path] = self

    def ungrab(self) -> None:
        if self.grabs.get(self.path) is not self:
            raise OSError(errno.EINVAL, "Invalid argument")
        del self.grabs[self.path]

    def read(self):
        if self.unplugged:
            raise OSError(errno.ENODEV, "No such device")
        if not self.queue:
            raise BlockingIOError
        os.read(self._r, 4096)
        q, self.queue = self.queue, []
        yield from q

    def close(self) -> None:
        if self.grabs.get(self.path) is self:  # the kernel drops a grab when the fd closes
            del self.grabs[self.path]
        if not self.closed:
            os.close(self._r)
            os.close(self._w)
        self.closed = True


MOUSE_CAPS = {0: [0, 1, 4], 1: [272, 273, 274], 2: [0, 1, 8, 11], 4: [4]}
SPACEMOUSE_CAPS = {1: [256, 257], 3: [(a, Abs(0, -350, 350, 0, 0, 0)) for a in range(6)]}


@pytest.fixture(autouse=True)
def _no_grabs():
    FakeInputDevice.grabs.clear()
    yield
    FakeInputDevice.grabs.clear()


def make(url: str, devices: dict[str, FakeInputDevice], nodes=()) -> EvdevDevice:
    from trackballd.devices.evdev.backend import device_from_url

    def opener(path: str) -> FakeInputDevice:
        if path not in devices:
            raise FileNotFoundError(errno.ENOENT, "No such file", path)
        return devices[path]

    return device_from_url(parse_device_url(url), "dev", opener=opener, nodes=lambda: list(nodes))


def test_url_forms() -> None:
    def sel(u: str):
        return parse_evdev_url(parse_device_url(u))

    assert sel("evdev:///dev/input/event5") == (EvdevSelector(path="/dev/input/event5"), False)
    assert sel("evdev://046d:C52B?grab=1") == (EvdevSelector(vid=0x46D, pid=0xC52B), True)
    assert sel("evdev://name/Kensington%20Expert?index=1") == (
        EvdevSelector(name="Kensington Expert", index=1),
        False,
    )
    for bad, why in [
        ("evdev://046d", "VID:PID"),
        ("evdev://zz:c52b", "VID:PID"),
        ("evdev://name/", "names no device"),
        ("evdev:///dev/input/event5?grab=maybe", "use 1 or 0"),
        ("evdev:///dev/input/event5?index=-1", "index"),
        ("evdev:///dev/input/event5?rate=5", "known: index, grab"),
        ("evdev://dev/input/event5", "VID:PID"),
    ]:
        with pytest.raises(DeviceError, match=why):
            sel(bad)


def test_registered_in_urls() -> None:
    dev = open_url("evdev:///dev/input/event99?grab=1")
    assert isinstance(dev, EvdevDevice) and dev.grab


def test_open_read_close() -> None:
    fake = FakeInputDevice("/dev/input/event3", MOUSE_CAPS)
    fake.keys = {273}  # the right button is held when we open
    dev = make("evdev:///dev/input/event3", {fake.path: fake})
    dev.open()
    assert dev.info.kind == "relative" and dev.info.vid == 0x46D and dev.info.name == "Fake Mouse"
    assert dev.read(0.0) == []
    fake.push((2, 0, 4), (2, 1, -1), (2, 8, -1), (2, 11, -120), (0, 0, 0))
    raw: list[tuple[int, bytes]] = []
    dev.raw_sink = lambda t, d: raw.append((t, d))
    [r] = dev.read(1.0)
    assert isinstance(r, RelativeMotion)
    assert (r.dx, r.dy, r.wheel, r.buttons, r.seq) == (4, -1, -1, 0b10, 1)
    assert [RAW_EVENT.unpack(d) for _, d in raw][:2] == [(2, 0, 4), (2, 1, -1)]
    dev.close()
    assert fake.closed
    dev.close()  # idempotent


def test_grab_is_held_until_close_and_a_second_grab_is_refused() -> None:
    fake = FakeInputDevice("/dev/input/event3", MOUSE_CAPS)
    other = FakeInputDevice("/dev/input/event3", MOUSE_CAPS)
    first = make("evdev:///dev/input/event3?grab=1", {fake.path: fake})
    first.open()
    assert first.grabbed and FakeInputDevice.grabs[fake.path] is fake
    second = make("evdev:///dev/input/event3?grab=1", {other.path: other})
    with pytest.raises(DeviceError, match="grabbed by another program"):
        second.open()
    assert other.closed  # the failed open does not leak its fd
    first.close()
    assert fake.path not in FakeInputDevice.grabs
    third = FakeInputDevice("/dev/input/event3", MOUSE_CAPS)
    make("evdev:///dev/input/event3?grab=1", {third.path: third}).open()
    assert FakeInputDevice.grabs[fake.path] is third


def test_syn_dropped_resyncs_from_the_device_state() -> None:
    fake = FakeInputDevice("/dev/input/event3", MOUSE_CAPS)
    dev = make("evdev:///dev/input/event3", {fake.path: fake})
    dev.open()
    fake.keys = {272}
    fake.push((1, 272, 1), (0, 0, 0))
    assert [r.buttons for r in dev.read(1.0)] == [1]
    reads = fake.state_reads
    fake.keys = set()  # released while the buffer overflowed
    fake.push((0, 3, 0), (2, 0, 9), (0, 0, 0))
    assert [(r.dx, r.buttons) for r in dev.read(1.0)] == [(0, 0)]
    assert fake.state_reads > reads and dev.decoder is not None and dev.decoder.dropped == 1


def test_multiaxis_absinfo_from_the_device() -> None:
    fake = FakeInputDevice("/dev/input/event7", SPACEMOUSE_CAPS, name="SpaceNavigator")
    caps = caps_from_device(fake)  # type: ignore[arg-type]
    assert caps.kind == "multiaxis" and caps.absinfo[5].minimum == -350
    dev = make("evdev:///dev/input/event7", {fake.path: fake})
    dev.open()
    fake.push((3, 0, 20), (3, 5, -30), (1, 257, 1), (0, 0, 0))
    [r] = dev.read(1.0)
    assert isinstance(r, MultiAxis) and (r.tx, r.rz, r.buttons) == (20, -30, 0b10)


def test_unplug_is_device_lost_and_not_a_pointer_is_unsupported() -> None:
    fake = FakeInputDevice("/dev/input/event3", MOUSE_CAPS)
    dev = make("evdev:///dev/input/event3", {fake.path: fake})
    dev.open()
    fake.unplugged = True
    fake.push()
    with pytest.raises(DeviceLost, match="unplugged"):
        dev.read(1.0)
    kbd = FakeInputDevice("/dev/input/event0", {1: list(range(1, 100))}, name="AT keyboard")
    with pytest.raises(UnsupportedDevice, match="not a pointing device"):
        make("evdev:///dev/input/event0", {kbd.path: kbd}).open()
    assert kbd.closed
    with pytest.raises(DeviceError, match="no such device node"):
        make("evdev:///dev/input/event42", {}).open()


# ----- sysfs ------------------------------------------------------------------------------


def write_node(
    root: Path,
    n: int,
    name: str,
    ids: tuple[str, ...],
    caps: dict[str, str],
    *,
    driver: str = "",
    udev: str = "",
) -> None:
    d = root / "sys" / f"event{n}" / "device"
    (d / "id").mkdir(parents=True)
    (d / "capabilities").mkdir()
    (d / "name").write_text(name + "\n")
    (d / "phys").write_text("usb-0000:00:14.0-1/input0\n")
    for k, v in zip(("bustype", "vendor", "product", "version"), ids, strict=True):
        (d / "id" / k).write_text(v + "\n")
    for k, v in caps.items():
        (d / "capabilities" / k).write_text(v + "\n")
    (d / "properties").write_text("0\n")
    if driver:
        (root / "drivers" / driver).mkdir(parents=True, exist_ok=True)
        (d / "device").mkdir()
        (d / "device" / "driver").symlink_to(root / "drivers" / driver)
    if udev:
        (root / "udev").mkdir(exist_ok=True)
        (root / "udev" / f"c13:{64 + n}").write_text(udev)
    (root / "dev").mkdir(exist_ok=True)
    (root / "dev" / f"event{n}").write_text("")


@pytest.fixture
def sysfs(tmp_path: Path) -> Path:
    # what a 64-bit kernel prints for a Logitech mouse with hi-res wheels, a keyboard and an
    # A4Tech mouse bound to hid-a4tech
    write_node(
        tmp_path,
        2,
        "Logitech USB Receiver",
        ("0003", "046d", "c52b", "0111"),
        {"ev": "17", "key": "ffff0000 0 0 0 0", "rel": "1943", "abs": "0", "msc": "10"},
        driver="logitech-djreceiver",
        udev="I:1\nE:ID_INPUT=1\nE:ID_INPUT_MOUSE=1\n",
    )
    write_node(
        tmp_path,
        0,
        "AT Translated Set 2 keyboard",
        ("0011", "0001", "0001", "ab41"),
        {"ev": "120013", "key": "402000000 3803078f800d001 feffffdfffefffff fffffffffffffffe"},
    )
    write_node(
        tmp_path,
        10,
        "A4Tech PS/2+USB Mouse",
        ("0003", "09da", "0006", "0110"),
        {"ev": "17", "key": "1f0000 0 0 0 0", "rel": "143"},
        driver="a4tech",
    )
    return tmp_path


def nodes(root: Path, **kw):
    return listing.enumerate_nodes(
        sysfs_root=str(root / "sys"), dev_root=str(root / "dev"), udev_root=str(root / "udev"), **kw
    )


def test_parse_bitmap_kernel_format() -> None:
    assert listing.parse_bitmap("1943") == {0, 1, 6, 8, 11, 12}
    assert listing.parse_bitmap("ffff0000 0 0 0 0", 64) == set(range(0x110, 0x120))
    assert listing.parse_bitmap("ffff0000 0 0 0 0 0 0 0 0", 32) == set(range(0x110, 0x120))
    assert listing.parse_bitmap("") == set()


def test_enumerate_from_sysfs(sysfs: Path) -> None:
    found = nodes(sysfs)
    assert [n.event for n in found] == ["event2", "event10"]  # number order, pointers only
    logi, a4 = found
    assert (logi.vidpid, logi.caps.name, logi.caps.bus) == ("046d:c52b", "Logitech USB Receiver", 3)
    assert logi.caps.kind == "relative" and "wheel (hi-res)" in logi.caps.summary()
    assert logi.udev_kinds == ["ID_INPUT_MOUSE"]
    assert a4.driver == "a4tech" and a4.has_fixup_driver and logi.has_fixup_driver
    assert [n.event for n in nodes(sysfs, pointing_only=False)] == ["event0", "event2", "event10"]
    assert "uaccess" in listing.udev_rule_line(logi) and '"046d"' in listing.udev_rule_line(logi)


def test_url_selection_by_id_name_and_index(sysfs: Path) -> None:
    found = nodes(sysfs)
    fakes = {n.path: FakeInputDevice(n.path, MOUSE_CAPS, name=n.caps.name) for n in found}
    assert make("evdev://09da:0006", fakes, found)._resolve().endswith("event10")
    assert make("evdev://name/logitech", fakes, found)._resolve().endswith("event2")
    assert make("evdev://name/mouse?index=0", fakes, found)._resolve().endswith("event10")
    with pytest.raises(
        DeviceError,
        match=r"no evdev pointing device name containing 'mouse' \(index 1\) \(1 match\)",
    ):
        make("evdev://name/mouse?index=1", fakes, found)._resolve()


def test_recording_an_evdev_device_writes_evemu(tmp_path: Path) -> None:
    from trackballd.record.capture import Capture

    fake = FakeInputDevice("/dev/input/event3", MOUSE_CAPS)
    out = tmp_path / "x.evemu"

    def factory():
        return make("evdev:///dev/input/event3", {fake.path: fake})

    cap = Capture("evdev:///dev/input/event3", out, device_factory=factory, autoflush=False)
    assert cap.format == "evemu"
    fake.push((2, 0, 4), (2, 11, 120), (0, 0, 0), t=10.25)
    fake.push((1, 272, 1), (0, 0, 0), t=10.5)
    seen = []

    def status(st) -> None:
        seen.append(st.readings)
        if st.readings >= 2:
            cap.stop()

    cap.run(on_status=status, status_every_s=0.0)
    rec = parse_evemu(out.read_text(), str(out))
    want = caps_from_device(fake)  # type: ignore[arg-type]
    # evemu writes EV_SYN's bits as a constant ("B: 00 0b ..."): everything else survives
    assert rec.caps == replace(want, codes={t: c for t, c in want.codes.items() if t != 0})
    got = [(e.type, e.code, e.value) for e in rec.events]
    assert got == [(2, 0, 4), (2, 11, 120), (0, 0, 0), (1, 272, 1), (0, 0, 0)]
    assert out.read_text().startswith(
        "# EVEMU 1.3\n# recorded by trackballd from evdev:///dev/input/event3\n"
    )


def test_read_drains_more_than_one_kernel_read() -> None:
    class Chunked(FakeInputDevice):
        def read(self):  # 64 events a call, as python-evdev's device_read_many
            if not self.queue:
                raise BlockingIOError
            q, self.queue = self.queue[:64], self.queue[64:]
            yield from q

    fake = Chunked("/dev/input/event3", MOUSE_CAPS)
    dev = make("evdev:///dev/input/event3", {fake.path: fake})
    dev.open()
    fake.push(*[(2, 0, 1), (0, 0, 0)] * 500)
    assert sum(r.dx for r in dev.read(1.0)) == 500


PAD_CAPS = {
    1: [272, 325, 330],
    3: [
        (0, Abs(0, 0, 1228, 0, 0, 12)),
        (1, Abs(0, 0, 928, 0, 0, 12)),
        (0x2F, Abs(0, 0, 4, 0, 0, 0)),
        (0x35, Abs(0, 0, 1228, 0, 0, 12)),
        (0x36, Abs(0, 0, 928, 0, 0, 12)),
        (0x39, Abs(0, 0, 65535, 0, 0, 0)),
    ],
}


def test_touchpad_contacts_and_slot_state(monkeypatch: pytest.MonkeyPatch) -> None:
    from trackballd.devices.evdev import backend as B
    from trackballd.devices.readings import AbsolutePosition, Contacts

    slots = {0x39: (-1, 7, -1, -1, -1), 0x35: (0, 500, 0, 0, 0), 0x36: (0, 400, 0, 0, 0)}
    calls: list[int] = []

    def gmtslots(fd: int, code: int, n: int) -> tuple[int, ...]:  # EVIOCGMTSLOTS's answer
        calls.append(code)
        return slots[code] if code in slots else (0,) * n

    monkeypatch.setattr(B, "read_mt_slots", gmtslots)
    fake = FakeInputDevice("/dev/input/event7", PAD_CAPS, name="Fake Touchpad")
    dev = make("evdev:///dev/input/event7", {fake.path: fake})
    dev.open()
    assert dev.info.kind == "contacts" and set(calls) == {0x39, 0x35, 0x36}
    # the finger already down at open (slot 1) moves: a Contacts, not the ABS_X/ABS_Y reading
    fake.push((3, 0x2F, 1), (3, 0x35, 510), (3, 0, 510), (0, 0, 0))
    [r] = dev.read(1.0)
    assert isinstance(r, Contacts) and [(c.slot, c.tracking_id, c.x, c.y) for c in r.contacts] == [
        (1, 7, 510, 400)
    ]
    assert (r.x_max, r.y_max, r.seq) == (1228, 928, 1)
    # SYN_DROPPED: the slots are read again (the finger lifted, another landed in slot 0)
    slots = {0x39: (8, -1, -1, -1, -1), 0x35: (20, 0, 0, 0, 0), 0x36: (30, 0, 0, 0, 0)}
    fake.push((0, 3, 0), (3, 0x35, 1), (0, 0, 0))
    [r] = dev.read(1.0)
    assert [(c.slot, c.tracking_id, c.x, c.y) for c in r.contacts] == [(0, 8, 20, 30)]
    dev.close()
    # ?multitouch=0: the single-touch reading instead
    fake = FakeInputDevice("/dev/input/event7", PAD_CAPS, name="Fake Touchpad")
    dev = make("evdev:///dev/input/event7?multitouch=0", {fake.path: fake})
    dev.open()
    fake.push((1, 330, 1), (3, 0x35, 5), (3, 0, 5), (3, 1, 6), (0, 0, 0))
    [r] = dev.read(1.0)
    assert isinstance(r, AbsolutePosition) and (r.x, r.y, r.touching) == (5, 6, True)
    dev.close()
    with pytest.raises(DeviceError, match="multitouch='maybe': use 1 or 0"):
        make("evdev:///dev/input/event7?multitouch=maybe", {})


def test_a_kernel_refusing_eviocgmtslots_drops_the_contacts_until_they_move() -> None:
    # the fake's fd is a pipe: the real ioctl fails (ENOTTY) as on a kernel without it
    fake = FakeInputDevice("/dev/input/event7", PAD_CAPS, name="Fake Touchpad")
    dev = make("evdev:///dev/input/event7", {fake.path: fake})
    dev.open()
    fake.push((3, 0x2F, 0), (3, 0x39, 3), (3, 0x35, 100), (3, 0x36, 50), (0, 0, 0))
    assert [c.tracking_id for r in dev.read(1.0) for c in r.contacts] == [3]
    fake.push((0, 3, 0), (0, 0, 0))
    [gone] = dev.read(1.0)
    assert gone.contacts == () and dev.decoder is not None and dev.decoder.resyncs == 1
    fake.push((3, 0x35, 101), (0, 0, 0))
    [back] = dev.read(1.0)
    assert [(c.tracking_id, c.x, c.y) for c in back.contacts] == [(3, 101, 50)]
    dev.close()
