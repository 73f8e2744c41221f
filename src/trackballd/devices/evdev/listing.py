"""The evdev nodes of this machine, from sysfs and udev's database (no device is opened):
what `trackballd devices` lists and what `evdev://` URLs are matched against.

Per /sys/class/input/eventN: `device/name`, `device/id/{bustype,vendor,product,version}`,
`device/phys`, `device/capabilities/{ev,key,rel,abs}` (bitmaps as the kernel prints them:
hex words, most significant first), `device/properties`, the driver bound to the device
behind the input device (`device/device/driver`: hid-generic, hid-a4tech, psmouse, ...),
and udev's properties (ID_INPUT_MOUSE, ...) from /run/udev/data/c13:<minor>.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from . import codes as C
from .caps import KIND_NONE, Capabilities

DEV_INPUT = "/dev/input"
SYSFS_INPUT = "/sys/class/input"
UDEV_DATA = "/run/udev/data"
UDEV_RULE_PATH = "config/71-trackballd-evdev.rules"
HID_BUSES = (0x03, 0x05, 0x18)  # USB, Bluetooth, I2C: the buses hidraw nodes come from

# HID drivers that change what a pointing device sends before evdev sees it (hidraw sees
# it unfixed), by their sysfs names (the `name` of their struct hid_driver): hid-a4tech,
# hid-kye, hid-logitech-dj, hid-logitech-hidpp, hid-apple, hid-magicmouse, hid-microsoft,
# hid-lenovo (the TrackPoint keyboards' middle-button scrolling, seen on a real kernel:
# tests/kernel/test_evdev.py), hid-multitouch (touchpads: contacts come as MT slots)
FIXUP_DRIVERS = frozenset(
    {
        "a4tech",
        "kye",
        "logitech-djreceiver",
        "logitech-djdevice",
        "logitech-hidpp-device",
        "apple",
        "magicmouse",
        "microsoft",
        "lenovo",
        "hid-multitouch",
    }
)
_EVENT = re.compile(r"^event(\d+)$")
_UDEV_KINDS = (
    "ID_INPUT_MOUSE",
    "ID_INPUT_TOUCHPAD",
    "ID_INPUT_TABLET",
    "ID_INPUT_TOUCHSCREEN",
    "ID_INPUT_POINTINGSTICK",
    "ID_INPUT_TRACKBALL",
    "ID_INPUT_JOYSTICK",
    "ID_INPUT_KEY",
)


@dataclass(frozen=True)
class EvdevNode:
    """One /dev/input/eventN as sysfs and udev describe it."""

    path: str
    caps: Capabilities
    phys: str = ""
    driver: str = ""
    udev: dict[str, str] = field(default_factory=dict)
    by_id: tuple[str, ...] = ()

    @property
    def event(self) -> str:
        return os.path.basename(self.path)

    @property
    def vidpid(self) -> str:
        return f"{self.caps.vid:04x}:{self.caps.pid:04x}"

    @property
    def is_pointer(self) -> bool:
        return self.caps.kind != KIND_NONE

    @property
    def udev_kinds(self) -> list[str]:
        return [k for k in _UDEV_KINDS if self.udev.get(k) == "1"]

    @property
    def has_fixup_driver(self) -> bool:
        return self.driver in FIXUP_DRIVERS


LONG_BITS = struct.calcsize("l") * 8


def parse_bitmap(text: str, long_bits: int = LONG_BITS) -> set[int]:
    """A sysfs capability bitmap ('120013', '3 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0', ...): hex
    words, the most significant first, leading empty ones left out (the kernel's
    input_print_bitmap). A word is a `long` of the reader: the kernel prints 32-bit words to
    a 32-bit process."""
    words = text.split()
    width = long_bits
    out: set[int] = set()
    for i, w in enumerate(reversed(words)):
        v = int(w, 16)
        b = 0
        while v:
            if v & 1:
                out.add(i * width + b)
            v >>= 1
            b += 1
    return out


def _read(p: Path) -> str:
    try:
        return p.read_text(errors="replace").strip()
    except OSError:
        return ""


def _hexint(s: str) -> int:
    try:
        return int(s, 16)
    except ValueError:
        return 0


def read_udev(minor: int, udev_root: str = UDEV_DATA) -> dict[str, str]:
    out: dict[str, str] = {}
    for line in _read(Path(udev_root) / f"c13:{minor}").splitlines():
        if line.startswith("E:"):
            k, _, v = line[2:].partition("=")
            out[k] = v
    return out


def node_from_sysfs(
    event: str, sysfs_root: str = SYSFS_INPUT, dev_root: str = DEV_INPUT, udev_root: str = UDEV_DATA
) -> EvdevNode | None:
    base = Path(sysfs_root) / event
    dev = base / "device"
    if not dev.is_dir():
        return None
    capd = dev / "capabilities"
    codes: dict[int, frozenset[int]] = {}
    for t, name in ((C.EV_KEY, "key"), (C.EV_REL, "rel"), (C.EV_ABS, "abs"), (C.EV_MSC, "msc")):
        try:
            bits = parse_bitmap(_read(capd / name))
        except ValueError:
            bits = set()
        if bits:
            codes[t] = frozenset(bits)
    bus, vid, pid, version = (
        _hexint(_read(dev / "id" / k)) for k in ("bustype", "vendor", "product", "version")
    )
    try:
        props = frozenset(parse_bitmap(_read(dev / "properties")))
    except ValueError:
        props = frozenset()
    caps = Capabilities(_read(dev / "name"), bus, vid, pid, version, codes, {}, props)
    try:
        driver = os.path.basename(os.readlink(dev / "device" / "driver"))
    except OSError:  # no driver bound, or the device went while we read it
        driver = ""
    m = _EVENT.match(event)
    minor = 64 + int(m.group(1)) if m else -1
    return EvdevNode(
        os.path.join(dev_root, event),
        caps,
        phys=_read(dev / "phys"),
        driver=driver,
        udev=read_udev(minor, udev_root) if minor >= 0 else {},
    )


def enumerate_nodes(
    *,
    sysfs_root: str | None = None,
    dev_root: str | None = None,
    udev_root: str | None = None,
    pointing_only: bool = True,
) -> list[EvdevNode]:
    """Every eventN node sysfs knows, in number order (pointers only unless told). The roots
    default to the module's SYSFS_INPUT, DEV_INPUT, UDEV_DATA (read at call time)."""
    sysfs_root = sysfs_root or SYSFS_INPUT
    dev_root = dev_root or DEV_INPUT
    udev_root = udev_root or UDEV_DATA
    try:
        names = [n for n in os.listdir(sysfs_root) if _EVENT.match(n)]
    except OSError:
        return []
    names.sort(key=lambda n: int(n[5:]))
    links = _by_id_links(dev_root)
    out = []
    for n in names:
        node = node_from_sysfs(n, sysfs_root, dev_root, udev_root)
        if node is None or (pointing_only and not node.is_pointer):
            continue
        real = os.path.realpath(node.path)
        out.append(
            EvdevNode(
                node.path,
                node.caps,
                node.phys,
                node.driver,
                node.udev,
                tuple(sorted(p for p, tgt in links.items() if tgt == real)),
            )
        )
    return out


def count_event_nodes(sysfs_root: str | None = None) -> int | None:
    """How many eventN nodes sysfs has (None: no /sys/class/input at all)."""
    try:
        return sum(1 for n in os.listdir(sysfs_root or SYSFS_INPUT) if _EVENT.match(n))
    except OSError:
        return None


def _by_id_links(dev_root: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for sub in ("by-id", "by-path"):
        d = os.path.join(dev_root, sub)
        try:
            entries = os.listdir(d)
        except OSError:
            continue
        for e in entries:
            p = os.path.join(d, e)
            out[p] = os.path.realpath(p)
    return out


def udev_rule_line(node: EvdevNode) -> str:
    """A udev rule giving the seat's user this device (uaccess: must sort before 73-seat-late)."""
    return (
        f'SUBSYSTEM=="input", KERNEL=="event*", ATTRS{{id/vendor}}=="{node.caps.vid:04x}", '
        f'ATTRS{{id/product}}=="{node.caps.pid:04x}", TAG+="uaccess"'
    )


UDEV_CLASS_RULE = 'SUBSYSTEM=="input", KERNEL=="event*", ENV{ID_INPUT_MOUSE}=="1", TAG+="uaccess"'


def access(node: EvdevNode) -> tuple[bool, str]:
    """(readable, why not)."""
    if os.access(node.path, os.R_OK):
        return True, ""
    if not os.path.exists(node.path):
        return False, f"{node.path} does not exist (no devtmpfs here, or the device went away)"
    return False, f"permission denied on {node.path}"


def probe_grab(path: str, grab: Callable[[int], None] | None = None) -> str:
    """'yes', 'held by another program' or why not: EVIOCGRAB then release at once (a grab
    lasts microseconds: the desktop loses nothing)."""
    from .backend import EVIOCGRAB, ioctl_int

    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        return f"cannot open: {e.strerror}"
    try:
        (grab or (lambda f: ioctl_int(f, EVIOCGRAB, 1)))(fd)
    except OSError as e:
        return "held by another program" if e.errno == errno.EBUSY else f"no: {e.strerror}"
    finally:
        with contextlib.suppress(OSError):
            ioctl_int(fd, EVIOCGRAB, 0)
        os.close(fd)
    return "yes"


def recommend(node: EvdevNode) -> str:
    """Which backend suits this device, and why."""
    if node.has_fixup_driver:
        return (
            f"evdev: the kernel's {node.driver} driver fixes this device's reports; hidraw "
            "would see them unfixed"
        )
    if node.caps.bus not in HID_BUSES:
        return "evdev: not a HID device (no hidraw node): PS/2, serio, a platform driver"
    return "evdev or hid (evdev can grab it; hidraw reads a copy)"


__all__ = [
    "UDEV_CLASS_RULE",
    "EvdevNode",
    "access",
    "enumerate_nodes",
    "node_from_sysfs",
    "parse_bitmap",
    "probe_grab",
    "recommend",
    "udev_rule_line",
]
