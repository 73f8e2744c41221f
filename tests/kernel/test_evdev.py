"""The evdev backend on a real kernel: hid-core -> hid-input -> evdev -> python-evdev -> ours.

A uhid boot mouse with a wheel gets an /dev/input/eventN node from hid-input. Through it:
the readings are what the hidraw decoder makes of the same reports (hi-res wheel events
counted once); `?grab=1` hides the device from a second reader while held and gives it
everything after (also when the holder is killed with SIGKILL: the kernel drops a grab
with its fd); an overflowed evdev buffer (SYN_DROPPED) loses the motion but not the
release of a button, which the backend re-reads with EVIOCGKEY; `trackballd devices`
lists the node.
"""

from __future__ import annotations

import json
import os
import select
import signal
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from trackballd.devices.evdev.backend import EvdevDevice
from trackballd.devices.hid.decoder import BOOT_MOUSE_DESCRIPTOR, HidDecoder
from trackballd.devices.readings import RelativeMotion
from trackballd.devices.urls import open_url
from trackballd.errors import DeviceError

TRACKBALLD = str(Path(sys.executable).with_name("trackballd"))
INPUT_EVENT = struct.Struct("llHHi")  # struct input_event on this ABI
EV_SYN, EV_KEY, EV_REL, SYN_DROPPED = 0, 1, 2, 3


def report(buttons: int = 0, dx: int = 0, dy: int = 0, wheel: int = 0) -> bytes:
    return bytes([buttons, dx & 0xFF, dy & 0xFF, wheel & 0xFF])


def mouse(make_uhid, pid: int):
    dev = make_uhid(BOOT_MOUSE_DESCRIPTOR, vid=0x1209, pid=pid, name=f"trackballd evdev {pid:04x}")
    nodes = dev.create()
    assert nodes.events, f"hid-input made no event node ({nodes})"
    return dev, nodes.events[0]


def read_until(d: EvdevDevice, n: int, tries: int = 200) -> list[RelativeMotion]:
    out: list[RelativeMotion] = []
    for _ in range(tries):
        out += [r for r in d.read(0.2) if isinstance(r, RelativeMotion)]
        if len(out) >= n:
            break
    return out


def pending(fd: int) -> list[tuple[int, int, int]]:
    """(type, code, value) of every event a plain reader of the node has waiting."""
    out = []
    while select.select([fd], [], [], 0)[0]:
        data = os.read(fd, INPUT_EVENT.size * 64)
        for i in range(0, len(data), INPUT_EVENT.size):
            _s, _us, t, c, v = INPUT_EVENT.unpack_from(data, i)
            out.append((t, c, v))
    return out


def test_readings_agree_with_the_hidraw_decoder(make_uhid) -> None:
    dev, node = mouse(make_uhid, 0x0E01)
    sent = [
        report(dx=5, dy=-3),
        report(buttons=1, dx=1),
        report(buttons=1 | 4, wheel=1),
        report(buttons=4, wheel=-2, dy=7),
        report(buttons=0b10000),  # button 5: BTN_EXTRA, bit 4
        report(),
    ]
    hid = HidDecoder.boot_mouse()
    want = [(r.dx, r.dy, r.wheel, r.buttons) for rep in sent for r in hid.feed(rep, 0)]
    with open_url(f"evdev://{node}") as d:
        assert isinstance(d, EvdevDevice) and d.caps is not None
        # hid-input gives a generic wheel REL_WHEEL_HI_RES too: both are there
        assert {8, 11} <= d.caps.codes[EV_REL]
        for rep in sent:
            dev.send(rep)
        got = [(r.dx, r.dy, r.wheel, r.buttons) for r in read_until(d, len(want))]
    assert got == want


def test_grab_hides_the_device_until_released(make_uhid) -> None:
    dev, node = mouse(make_uhid, 0x0E02)
    other = os.open(node, os.O_RDONLY | os.O_NONBLOCK)  # the desktop, say
    try:
        grabbed = open_url(f"evdev://{node}?grab=1")
        assert isinstance(grabbed, EvdevDevice)
        grabbed.open()
        assert grabbed.grabbed
        # a second grab is refused with a clear message
        second = open_url(f"evdev://{node}?grab=1")
        with pytest.raises(DeviceError, match="grabbed by another program"):
            second.open()
        dev.send(report(dx=9))
        assert [r.dx for r in read_until(grabbed, 1)] == [9]
        assert pending(other) == []  # delivered to the grabber only
        grabbed.close()
        dev.send(report(dx=4))
        events = []
        for _ in range(50):
            events += pending(other)
            if (EV_SYN, 0, 0) in events:
                break
            select.select([other], [], [], 0.2)
        assert (EV_REL, 0, 4) in events
    finally:
        os.close(other)


def test_sigkill_releases_the_grab(make_uhid) -> None:
    dev, node = mouse(make_uhid, 0x0E03)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from trackballd.devices.urls import open_url\n"
            f"d = open_url('evdev://{node}?grab=1'); d.open(); print('grabbed', flush=True)\n"
            "sys.stdin.read()",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    other = os.open(node, os.O_RDONLY | os.O_NONBLOCK)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "grabbed"
        dev.send(report(dx=3))
        assert select.select([other], [], [], 1.0)[0] == []  # held: nothing for us
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=60)
        dev.send(report(dx=6))
        assert select.select([other], [], [], 10.0)[0], "no events after the holder died"
        assert (EV_REL, 0, 6) in pending(other)
    finally:
        os.close(other)
        if holder.poll() is None:
            holder.kill()


def test_syn_dropped_resyncs_a_button_released_in_the_gap(make_uhid) -> None:
    dev, node = mouse(make_uhid, 0x0E04)
    with open_url(f"evdev://{node}") as d:
        assert isinstance(d, EvdevDevice) and d.decoder is not None
        dev.send(report(buttons=1))
        assert [r.buttons for r in read_until(d, 1)] == [1]
        # nobody reads: the release, then far more motion than evdev's client buffer holds
        dev.send(report(buttons=0))
        for _ in range(600):
            dev.send(report(dx=1))
        readings = read_until(d, 10**9, tries=20)
        assert d.decoder.dropped >= 1
        # the release itself was thrown away by the kernel; EVIOCGKEY says it is up
        assert readings and readings[-1].buttons == 0
        assert d.decoder.resyncs >= 1
        assert sum(r.dx for r in readings) < 600  # motion in the gap is lost
        dev.send(report(dx=2))
        assert [(r.dx, r.buttons) for r in read_until(d, 1)] == [(2, 0)]


def test_devices_lists_the_evdev_node(make_uhid) -> None:
    """The real `trackballd devices` command, a new process as a user runs it (the tier's
    other listings call the CLI's `main` in-process: each interpreter costs ~15 s here)."""
    _dev, node = mouse(make_uhid, 0x0E05)
    out = subprocess.run(
        [TRACKBALLD, "devices", "--json", "--probe-grab"],
        capture_output=True, text=True, timeout=300, check=True,
    ).stdout  # fmt: skip
    rows = [json.loads(x) for x in out.splitlines() if '"backend": "evdev"' in x]
    row = next(r for r in rows if r["path"] == node)
    assert (row["vid"], row["pid"], row["kind"]) == ("1209", "0e05", "relative")
    assert row["url"] == "evdev://1209:0e05" and row["can_open"] and row["grab"] == "yes"
    assert row["driver"] == "hid-generic"


# ----- the same device through hidraw's decoder and through evdev ---------------------------


def _pack(report, values: dict[int, int]) -> bytes:
    """One input report with the given usage values (others 0): the bits hid-core reads."""
    from trackballd.devices.hid import usages as U

    bits = 0
    for f in report.fields:
        if f.is_constant or not f.is_variable:
            continue
        for i in range(f.count):
            u = f.usage_at(i)
            v = values.get(u, 0)
            if U.page_of(u) == U.PAGE_BUTTON:
                v = values.get(U.PAGE_BUTTON << 16, 0) >> (U.id_of(u) - 1) & 1
            v = max(f.logical_min, min(f.logical_max, v))
            bits |= (v & ((1 << f.size) - 1)) << (f.bit_offset + i * f.size)
    payload = bits.to_bytes(report.byte_size, "little")
    return (bytes([report.report_id]) + payload) if report.report_id else payload


def _relative_mice():
    from trackballd.devices.hid import backend as B

    from .conftest import data_files, kernel_ids

    out = []
    for f in data_files("descriptors", "recordings"):
        vid, pid = kernel_ids(f)
        if (
            B._classify_bytes(f.device.descriptor, B.HidEntry(path="", vid=vid, pid=pid)).kind
            == "relative"
        ):
            out.append(f)
    return out


MOTION = [  # (buttons, dx, dy, wheel, pan)
    (0, 5, -3, 0, 0),
    (1, 1, 0, 0, 0),
    (1, 0, 0, 1, 0),
    (0b101, -7, 2, 0, 0),
    (0b100, 0, 0, -1, 0),
    (0, 0, 0, 0, 1),
    (0b10, 3, 3, 0, -1),
    (0, 0, 0, 0, 0),
]


# Where a kernel driver other than hid-generic binds, evdev shows its fixes and hidraw does
# not: seen here, hid-lenovo keeps the ThinkPad Compact keyboard's middle button to itself
# and turns middle-button + TrackPoint motion into scrolling.
DIVERGES = {"lenovo_thinkpad_compact_usb_kbd_trackpoint_17ef_6047.rdesc": "lenovo"}


@pytest.mark.parametrize("f", _relative_mice(), ids=lambda f: f.id)
def test_hidraw_and_evdev_agree(make_uhid, f) -> None:
    from trackballd.devices.hid import usages as U
    from trackballd.devices.hid.descriptor import ReportDescriptor

    desc = ReportDescriptor.from_bytes(f.device.descriptor)
    mouse_reports = [
        r
        for r in desc.input_reports.values()
        if any(fl.is_relative and U.GD_X in fl.usages for fl in r.fields)
    ]
    assert mouse_reports, f"{f.id}: no relative X report"
    rep = mouse_reports[0]
    reports = [
        _pack(
            rep,
            {U.PAGE_BUTTON << 16: b, U.GD_X: dx, U.GD_Y: dy, U.GD_WHEEL: w, U.CONSUMER_AC_PAN: p},
        )
        for b, dx, dy, w, p in MOTION
    ]
    ref = HidDecoder(desc)
    offline, last = [], None
    for r in reports:
        for x in ref.feed(r, 0):
            key = (x.dx, x.dy, x.wheel, x.hwheel, x.buttons)
            # evdev sends nothing for a report that changes nothing
            if key[:4] != (0, 0, 0, 0) or last is None or key[4] != last:
                offline.append(key)
            last = key[4]
    uh = make_uhid(f)
    nodes = uh.create()
    event_nodes = [n for n in nodes.events]
    got: list = []
    for node in event_nodes:
        d = open_url(f"evdev://{node}")
        try:
            d.open()
        except Exception:  # a keyboard or consumer-control node of the same device
            continue
        with d:
            for r in reports:
                uh.send(r)
            got = [
                (x.dx, x.dy, x.wheel, x.hwheel, x.buttons)
                for x in read_until(d, len(offline), tries=30)
            ]
        if got:
            break
    print(f"{f.id}: driver {nodes.driver}; hidraw {offline}; evdev {got}")
    if f.id in DIVERGES:
        assert nodes.driver == DIVERGES[f.id] and got and got != offline
        assert all(b & 0b100 == 0 for *_, b in got)  # the middle button stays in the driver
        return
    assert nodes.driver == "hid-generic", f"{f.id}: a new special driver, {nodes.driver}"
    assert got == offline, f"{f.id} (driver {nodes.driver})"


# ----- multitouch: hid-multitouch's slots ---------------------------------------------------

# (the Anton touchpad's recording is all relative-mode reports: no contacts to compare)
TOUCHPADS = ["synaptics_touchpad_06cb_7f28_lenovo_legion5.hid"]


@pytest.mark.parametrize("name", TOUCHPADS)
def test_touchpad_reports_become_contacts(make_uhid, name: str) -> None:
    """A precision touchpad's recorded reports through hid-multitouch: protocol-B slots, read
    into `Contacts`, the same the hidraw decoder makes of the reports (tests/kernel/
    test_multitouch.py plays fingers of its own through both paths at once)."""
    from trackballd.devices.hid.descriptor import ReportDescriptor
    from trackballd.devices.readings import Contacts

    from .conftest import data_files

    (f,) = [x for x in data_files("recordings", suffixes=(".hid",)) if x.id == name]
    reports = [ev.data + bytes(ev.declared_len - len(ev.data)) for ev in f.device.events]
    ref = HidDecoder(ReportDescriptor.from_bytes(f.device.descriptor))
    touches = []
    for r in reports:
        try:
            out = ref.feed(r, 0)
        except Exception:
            continue
        touches += [[(c.x, c.y) for c in x.contacts] for x in out if isinstance(x, Contacts)]
    uh = make_uhid(f)
    nodes = uh.create()
    assert nodes.driver == "hid-multitouch", nodes
    frames: list = []
    for node in nodes.events:
        d = open_url(f"evdev://{node}")
        try:
            d.open()
        except Exception:
            continue
        assert isinstance(d, EvdevDevice) and d.caps is not None and d.decoder is not None
        if not d.caps.multitouch:
            d.close()
            continue
        with d:
            for r in reports:
                uh.send(r)
                frames += [x for x in d.read(0.05) if isinstance(x, Contacts)]
            for _ in range(20):
                got = [x for x in d.read(0.2) if isinstance(x, Contacts)]
                frames += got
                if not got and len(frames) >= len(touches):
                    break
        break
    print(f"{name}: {len(frames)} frames, {len(touches)} hidraw frames")
    assert touches, "the hidraw decoder found no contacts"
    # (hid-multitouch may release the finger after 100 ms of silence: compare the touches)
    got = [[(c.x, c.y) for c in fr.contacts] for fr in frames if fr.contacts]
    assert got == touches


# ----- the evdev udev rule, through udev's own rules engine (as tests/kernel/test_udev.py) --


def test_evdev_rule_grants_a_mouse_node_and_never_a_keyboard(make_uhid) -> None:
    import shutil

    from .conftest import data_files
    from .test_udev import tags

    if shutil.which("udevadm") is None:
        pytest.skip("no udevadm on this machine (Debian package udev)")
    src = Path(__file__).resolve().parents[2] / "config" / "71-trackballd-evdev.rules"
    installed = Path("/etc/udev/rules.d") / src.name
    installed.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, installed)
    nodes: list[str] = []
    try:
        files = {f.id: f for f in data_files("descriptors")}
        mouse = make_uhid(files["logitech_m90_046d_c05a.rdesc"]).create()
        keyboard = make_uhid(files["logitech_g502_hero_kbd_iface_046d_c08b.rdesc"]).create()
        nodes = [*mouse.events, *keyboard.events]
        assert mouse.events and all("uaccess" in tags(n) for n in mouse.events), mouse
        for node in keyboard.events:
            assert "uaccess" not in tags(node), f"{src.name} grants the keyboard's {node}"
    finally:
        installed.unlink()
        # `udevadm test` leaves the tags it found in udev's database under the node's
        # device number, where the next device given that number would inherit them
        for n in nodes:
            rdev = os.stat(n).st_rdev
            dev = f"c{os.major(rdev)}:{os.minor(rdev)}"
            for stale in [Path("/run/udev/data") / dev, *Path("/run/udev/tags").glob(f"*/{dev}")]:
                stale.unlink(missing_ok=True)
