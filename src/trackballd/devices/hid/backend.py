"""hidapi backend: enumerate HID pointing devices, open one, drain and decode its reports.

URLs (`devices/urls.py`; options after `?`, unknown ones are rejected):

    hid://VID:PID[:SERIAL]        hex ids, e.g. hid://046d:c52b or hid://256f:c635:ABC123
    hid:///dev/hidrawN            a hidraw node (hidapi's Linux path)
    hid://path/<hidapi path>      any hidapi path, percent-encoded
    hid://quirks/NAME             the first device a built-in quirks entry names (profiles.py)

    ?index=N      the N-th (0-based) of several matching devices, by interface then hidraw minor
    ?interface=N  the one on USB interface N
    ?quirks=NAME|none             force a decoding quirks entry, or none (default: by VID:PID)

"profile" is the configuration's word ([profiles] tables: how motion maps to the scene);
the decoding fixes a device needs are its "quirks", as in the kernel. The old spellings
`?profile=` and `hid://profile/NAME` are still read, with a warning.
    ?partial=1    open a device classified unsupported and decode its standard reports
    ?boot=1       decode as a boot-protocol mouse, ignoring the descriptor
    ?backend=hidraw|libusb        which of the hidapi wheel's two Linux modules (default hidraw)

Backends. The `hidapi` wheel ships two Python modules on Linux: `hidraw`
(hidapi's linux/hid.c: /dev/hidrawN nodes, every bus the kernel's hid-core
drives: USB, Bluetooth, I2C, uhid) and `hid` (hidapi's libusb/hid.c: USB only,
paths like `1-2:1.0`, and it detaches the kernel's usbhid driver from the
interface while it holds it; `ldd hid.cpython-*.so` shows libusb). `hidraw` is
the default; `?backend=libusb` is a deliberate choice for a USB device that
should be trackballd's alone (the desktop stops seeing it while trackballd
holds it), and needs /dev/bus/usb access (docs/devices.md). Elsewhere `hid` is
the platform's native backend.

hidapi is not thread-safe (libusb/hidapi#583: its global error string is freed
and replaced by concurrent calls), so every call into it goes through
`HIDAPI_LOCK`, a FIFO lock shared by all devices. A read that waits does not
hold it: with the hidraw backend the node's fd (found in /proc/self/fd when the
handle opens it) is polled outside the lock and only the non-blocking drain
takes the lock; without an fd (libusb) the wait is cut into `READ_SLICE_MS`
slices, so another device's open or enumeration waits at most one slice.

The report descriptor comes from hidapi's `get_report_descriptor()` (no
argument: cython-hidapi reads up to HID_API_MAX_REPORT_DESCRIPTOR_SIZE), else
from `/sys/class/hidraw/hidrawN/device/report_descriptor`. Without one the
device is refused unless `?boot=1` says it is a boot-protocol mouse: devices
start in report protocol (HID 1.11 section 7.2.6) and nothing here switches
them, so a report-protocol mouse read with the boot layout is garbage.

`read()` waits up to the timeout for the first report, then drains every
pending one without blocking (PySpaceMouse #57: a reader that takes one report
per wake-up falls minutes behind) and coalesces them (`decoder.coalesce`):
relative motion is summed, absolute values keep the newest, and button or
touch changes are kept in order. A failing read means the device is gone:
`DeviceLost`, which `ReconnectingSource` turns into `lost`, re-enumeration
with backoff and `connected`. The kernel keeps at most `report_buffer` reports
per open hidraw file and drops new ones when full: `report_buffer` and the
`reports` count let `ReconnectingSource` drain often enough.

Logitech receivers driven by the kernel's hid-logitech-dj: each paired device is
a child HID device (product id = its wireless id, e.g. 046d:1028 for an M570)
whose hidraw node carries the input; the receiver's own mouse interface stays
silent. Children are found through sysfs, listed as pointers of their own, and
opening the receiver (hid://046d:c52b) opens its child pointer, saying so.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import re
import select
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import Any, Protocol, cast
from urllib.parse import quote, unquote

from ...errors import DescriptorError, DeviceError, DeviceLost, ReportError, UnsupportedDevice
from ..base import Clock, SystemClock
from ..readings import DeviceInfo, Reading
from ..urls import DeviceURL, url_flag
from . import usages as U
from .decoder import KIND_NONE, KIND_UNSUPPORTED, Classification, HidDecoder, HidReading
from .descriptor import ReportDescriptor
from .profiles import VENDOR_POINTER_PAGES, Profile, get_profile, profile_for

log = logging.getLogger(__name__)

UDEV_RULE_PATH = "config/70-trackballd.rules"
UDEV_RULE_INSTALL = (
    "trackballd devices --udev-rules | sudo tee /etc/udev/rules.d/70-trackballd.rules"
)
SYSFS_HIDRAW = "/sys/class/hidraw"
MAX_DESCRIPTOR = 4096  # HID_MAX_DESCRIPTOR_SIZE
URL_OPTIONS = ("index", "interface", "quirks", "profile", "partial", "boot", "backend")

LINUX = sys.platform.startswith("linux")
# backend name -> the hidapi wheel's Python module that implements it.
BACKEND_MODULES: dict[str, str] = (
    {"hidraw": "hidraw", "libusb": "hid"} if LINUX else {"native": "hid"}
)
DEFAULT_BACKEND = "hidraw" if LINUX else "native"
# Reports one open file can hold before new ones are dropped. hidraw: a ring of
# HIDRAW_BUFFER_SIZE = 64 slots, one kept empty (drivers/hid/hidraw.c, hidraw_report_event
# skips the reader when new_head == tail); hidapi's libusb backend queues 30 and then drops
# the oldest (libusb/hid.c, read_callback).
REPORT_BUFFER: dict[str, int] = {"hidraw": 63, "libusb": 30, "native": 30}
READ_SLICE_MS = 5  # longest hold of HIDAPI_LOCK by a waiting read without a pollable fd


class FairLock:
    """A FIFO (ticket) lock: `threading.Lock` is not fair, and a reader that releases and
    re-acquires it in a loop would otherwise keep every other device out."""

    def __init__(self) -> None:
        self._cv = threading.Condition(threading.Lock())
        self._next = 0
        self._serving = 0

    def __enter__(self) -> None:
        with self._cv:
            ticket = self._next
            self._next += 1
            while ticket != self._serving:
                self._cv.wait()

    def __exit__(self, *exc: object) -> None:
        with self._cv:
            self._serving += 1
            self._cv.notify_all()


HIDAPI_LOCK = FairLock()
"""Every call into hidapi (enumerate, open, read, get_report_descriptor, close) holds this."""


class HidHandle(Protocol):
    """The part of `hidraw.device` / `hid.device` we use (cython-hidapi's signatures)."""

    def open_path(self, path: bytes) -> None: ...
    def set_nonblocking(self, v: int) -> int: ...
    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]: ...
    def get_report_descriptor(self) -> list[int]: ...
    def close(self) -> None: ...


class HidApi(Protocol):
    """The part of the `hidraw` / `hid` module (hidapi) we use."""

    def enumerate(self, vendor_id: int = 0, product_id: int = 0) -> list[dict[str, Any]]: ...
    def device(self) -> HidHandle: ...


def load_hidapi(backend: str = DEFAULT_BACKEND) -> HidApi:
    """The hidapi module of a backend (see the module docstring)."""
    mod = BACKEND_MODULES.get(backend)
    if mod is None:
        raise DeviceError(
            f"unknown HID backend {backend!r}; this platform has {', '.join(BACKEND_MODULES)}"
        )
    try:
        # Spelled out, not import_module(): only these two modules are ever loaded.
        if mod == "hidraw":
            import hidraw as api
        else:
            import hid as api
    except ImportError as e:  # the wheel is missing, or a library it links
        raise DeviceError(
            f"hidapi's {backend} backend (Python module {mod!r} of the hidapi wheel) is not "
            f"usable ({e}); install it with 'pip install hidapi'"
        ) from e
    return cast("HidApi", api)


def hidapi_version(backend: str = DEFAULT_BACKEND) -> str:
    try:
        api: Any = load_hidapi(backend)
        return str(api.version_str())
    except (DeviceError, AttributeError):
        return "?"


def is_pointer_usage(page: int, usage: int) -> bool:
    """Top-level usages we list: mouse, pointer, multi-axis, any digitizer, and
    the vendor pages known to carry pointer data (listed as unsupported)."""
    if page == U.PAGE_GENERIC_DESKTOP:
        return usage in (0x01, 0x02, 0x08)
    return page == U.PAGE_DIGITIZER or page in VENDOR_POINTER_PAGES


_HIDRAW = re.compile(r"^/dev/(hidraw(\d+))$")
_HID_DEV = re.compile(r"^[0-9A-Fa-f]{4}:([0-9A-Fa-f]{4}):([0-9A-Fa-f]{4})\.[0-9A-Fa-f]{4}$")


def hidraw_minor(path: str) -> int | None:
    m = _HIDRAW.match(path)
    return int(m.group(2)) if m else None


@dataclass(frozen=True, slots=True)
class HidEntry:
    """One HID device (one hidraw node), merged from hidapi's per-collection entries."""

    path: str
    vid: int
    pid: int
    serial: str = ""
    manufacturer: str = ""
    product: str = ""
    interface: int = -1
    usages: tuple[tuple[int, int], ...] = ()
    backend: str = DEFAULT_BACKEND
    parent: str = ""  # "vvvv:pppp" of the HID device this one hangs off (hid-logitech-dj)
    hid_name: str = ""  # the kernel's name for it (HID_NAME), when sysfs has one

    @property
    def vidpid(self) -> str:
        return f"{self.vid:04x}:{self.pid:04x}"

    @property
    def name(self) -> str:
        if self.parent and self.hid_name:
            return self.hid_name  # hidapi names a receiver's child after the receiver
        parts = [p for p in (self.manufacturer.strip(), self.product.strip()) if p]
        if len(parts) == 2 and parts[1].startswith(parts[0]):
            parts = parts[1:]
        return " ".join(parts) or self.hid_name or f"HID device {self.vidpid}"

    @property
    def is_pointer(self) -> bool:
        return any(is_pointer_usage(p, u) for p, u in self.usages)

    @property
    def is_mouse(self) -> bool:
        return (U.PAGE_GENERIC_DESKTOP, 0x02) in self.usages

    @property
    def order(self) -> tuple[int, int, str]:
        """How several nodes of one device are numbered (?index=N): interface, then the
        hidraw minor as a number (/dev/hidraw9 before /dev/hidraw10), then the path."""
        minor = hidraw_minor(self.path)
        return (self.interface, -1 if minor is None else minor, self.path)


def _text(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return str(v)


def sysfs_hid_device(path: str, sysfs_root: str = SYSFS_HIDRAW) -> tuple[str, str]:
    """(parent "vvvv:pppp", HID_NAME) of a hidraw node, from sysfs; ("", "") when unknown.

    /sys/class/hidraw/hidrawN/device is the node's HID device; when that device's
    own parent is a HID device too (hid-logitech-dj's children hang off the
    receiver's), the node belongs to a paired device, not to the receiver."""
    m = _HIDRAW.match(path)
    if not m:
        return "", ""
    dev = os.path.join(sysfs_root, m.group(1), "device")
    name = ""
    with (
        contextlib.suppress(OSError, UnicodeDecodeError),
        open(os.path.join(dev, "uevent"), encoding="utf-8") as f,
    ):
        for line in f:
            if line.startswith("HID_NAME="):
                name = line.split("=", 1)[1].strip()
    parent = ""
    with contextlib.suppress(OSError):
        up = _HID_DEV.match(os.path.basename(os.path.dirname(os.path.realpath(dev))))
        if up:
            parent = f"{up.group(1)}:{up.group(2)}".lower()
    return parent, name


def enumerate_devices(
    api: HidApi | None = None,
    *,
    pointing_only: bool = True,
    backend: str = DEFAULT_BACKEND,
    sysfs_root: str = SYSFS_HIDRAW,
) -> list[HidEntry]:
    """HID devices, one per path, sorted by VID:PID, serial and `HidEntry.order`.

    hidapi on Linux lists each top-level collection of a device as its own entry
    with the same path; they are merged here."""
    api = api or load_hidapi(backend)
    try:
        with HIDAPI_LOCK:
            raw = api.enumerate()
    except Exception as e:  # hidapi raises plain exceptions on enumeration failures
        raise DeviceError(f"cannot enumerate HID devices: {e}") from e
    merged: dict[str, HidEntry] = {}
    for d in raw:
        path = _text(d.get("path"))
        if not path:
            continue
        usage = (int(d.get("usage_page") or 0), int(d.get("usage") or 0))
        known = merged.get(path)
        if known is None:
            iface = d.get("interface_number")
            parent, hid_name = sysfs_hid_device(path, sysfs_root)
            merged[path] = HidEntry(
                path=path,
                vid=int(d.get("vendor_id") or 0),
                pid=int(d.get("product_id") or 0),
                serial=_text(d.get("serial_number")),
                manufacturer=_text(d.get("manufacturer_string")),
                product=_text(d.get("product_string")),
                interface=int(iface) if iface is not None else -1,
                usages=(usage,),
                backend=backend,
                parent=parent,
                hid_name=hid_name,
            )
        elif usage not in known.usages:
            merged[path] = replace(known, usages=(*known.usages, usage))
    out = sorted(merged.values(), key=lambda e: (e.vid, e.pid, e.serial, e.order))
    if pointing_only:
        out = [e for e in out if e.is_pointer]
    return out


def quote_serial(serial: str) -> str:
    """A serial number as it goes into a hid:// URL (parse_hid_url decodes it again)."""
    return quote(serial, safe="")


def entry_url(entry: HidEntry, entries: Iterable[HidEntry]) -> str:
    """The URL that names this device again after a replug (its stable id)."""
    opt = "" if entry.backend == DEFAULT_BACKEND else f"backend={entry.backend}"

    def url(base: str, *more: str) -> str:
        q = "&".join(o for o in (*more, opt) if o)
        return base + (f"?{q}" if q else "")

    same = [e for e in entries if (e.vid, e.pid) == (entry.vid, entry.pid)]
    if entry.is_pointer and len(same) > 1:
        same = [e for e in same if e.is_pointer] or same  # opening by VID:PID prefers these
    if entry.serial and sum(1 for e in same if e.serial == entry.serial) == 1:
        return url(f"hid://{entry.vidpid}:{quote_serial(entry.serial)}")
    if len(same) <= 1:
        return url(f"hid://{entry.vidpid}")
    if entry.interface >= 0 and sum(1 for e in same if e.interface == entry.interface) == 1:
        return url(f"hid://{entry.vidpid}", f"interface={entry.interface}")
    return url(f"hid://{entry.vidpid}", f"index={same.index(entry)}")


def udev_rule_line(entry: HidEntry) -> str:
    """A udev rule granting the seat user this one device's node, and nothing else.

    KERNELS would match any ancestor: `KERNELS=="*:046D:C52B.*"` also grants every
    keyboard paired with that receiver (their hidraw nodes hang below it). DEVPATH
    with `?` wildcards names the node's own HID device, and for a USB device the USB
    interface it is on (a receiver's or a gaming mouse's keyboard interface is the
    same HID vendor:product on another interface). hidapi gives no interface for
    Bluetooth and I2C devices (-1), nor for a receiver's paired devices, whose node
    hangs below the receiver's HID device, not a USB interface."""
    if entry.backend == "libusb":
        return (
            f'SUBSYSTEM=="usb", ENV{{DEVTYPE}}=="usb_device", ATTR{{idVendor}}=="{entry.vid:04x}", '
            f'ATTR{{idProduct}}=="{entry.pid:04x}", TAG+="uaccess"'
        )
    hid = f"????:{entry.vid:04X}:{entry.pid:04X}.????/hidraw/hidraw*"
    if not entry.parent and entry.interface >= 0:
        return f'SUBSYSTEM=="hidraw", DEVPATH=="*.{entry.interface}/{hid}", TAG+="uaccess"'
    return f'SUBSYSTEM=="hidraw", DEVPATH=="*/{hid}", TAG+="uaccess"'


# Paired devices of Logitech receivers known to be pointers: (wireless id, name). Their
# hidraw node hangs below the receiver's HID++ interface, which is not boot-mouse class.
RECEIVER_POINTERS: tuple[tuple[int, int, str], ...] = (
    (0x046D, 0x1028, "Logitech M570 trackball (Unifying; tests/data/hid)"),
)


def udev_rules_text() -> str:
    """config/70-trackballd.rules, also printed by `trackballd devices --udev-rules` (the
    file itself is not in the installed package)."""
    from .profiles import BUILTIN_PROFILES

    def hidraw_line(vid: int, pid: int) -> str:
        return udev_rule_line(HidEntry(path="", vid=vid, pid=pid, backend="hidraw"))

    # The 3D mice's ids only: other quirks entries (the A4Tech two-wheel mice, receivers
    # among them) are ordinary mice, covered by the boot-mouse line or a `fix:` line.
    ids = sorted({i for p in BUILTIN_PROFILES if p.axes != "flags" for i in p.ids})
    lines = [
        "# trackballd: let the user at the seat open pointing devices (hidraw nodes), and",
        "# nothing else. Generated by `trackballd devices --udev-rules`; install it with",
        f"#   {UDEV_RULE_INSTALL}",
        "#   sudo udevadm control --reload-rules && sudo udevadm trigger",
        '# then replug the device. `trackballd devices` says "open: yes" when it worked.',
        "#",
        '# hidraw nodes are root:root 0600: there is no group to join. TAG+="uaccess" makes',
        "# systemd-logind give the locally logged-in user an ACL on the node;",
        "# 73-seat-late.rules acts on the tag, so this file must sort before it (hence 70-).",
        '# Without logind use GROUP="input", MODE="0660" instead of TAG+="uaccess".',
        "# Only pointing devices are matched, on purpose: a keyboard's hidraw node carries",
        '# its raw key reports. DEVPATH names the node\'s own HID device ("?" is one',
        '# character): KERNELS=="*:VVVV:PPPP.*" would match any ancestor, so a receiver\'s',
        "# line would also grant every keyboard paired with it.",
        "#",
        "# For another device `trackballd devices` prints a line to add below.",
        "",
        'ACTION=="remove", GOTO="trackballd_end"',
        'SUBSYSTEM=="tty", GOTO="trackballd_serial"',
        'SUBSYSTEM=="usb", GOTO="trackballd_libusb"',
        'SUBSYSTEM!="hidraw", GOTO="trackballd_end"',
        "",
        "# USB HID interfaces that declare the boot mouse protocol: most USB mice and trackballs.",
        'SUBSYSTEMS=="usb", ATTRS{bInterfaceClass}=="03", ATTRS{bInterfaceProtocol}=="02", '
        'TAG+="uaccess"',
        "",
        "# 3D mice (the ids of trackballd's built-in profiles). The 3Dconnexion Universal",
        "# Receiver (256F:C652) also relays the keyboards paired with it, and which of its",
        "# interfaces carries what is not known here: its line grants all of them.",
        *(hidraw_line(v, p) for v, p in ids),
        "",
        "# Pointers paired with a Logitech receiver (hid-logitech-dj makes each a HID device",
        "# of its own, product id = its wireless id).",
        *(f"# {name}\n{hidraw_line(v, p)}" for v, p, name in RECEIVER_POINTERS),
        "",
        "# Your devices (lines from `trackballd devices`):",
        "",
        'GOTO="trackballd_end"',
        "",
        'LABEL="trackballd_libusb"',
        "# ?backend=libusb opens /dev/bus/usb/BBB/DDD, not hidraw (docs/devices.md): that",
        "# node is the whole USB device, keyboards included. Add lines from",
        "# `trackballd devices --backend libusb` here, e.g.",
        '# SUBSYSTEM=="usb", ENV{DEVTYPE}=="usb_device", ATTR{idVendor}=="046d", '
        'ATTR{idProduct}=="c626", TAG+="uaccess"',
        'GOTO="trackballd_end"',
        "",
        'LABEL="trackballd_serial"',
        "# Serial mice (docs/serial.md): most distributions give ttyS*/ttyUSB* to group",
        "# dialout already. To give the seat user one port instead, by its adapter's",
        "# ID_SERIAL (udevadm info /dev/ttyUSB0), add a line here, e.g.",
        '# SUBSYSTEM=="tty", ENV{ID_SERIAL}=="FTDI_USB_Serial_Converter_A1B2C3", TAG+="uaccess"',
        "",
        'LABEL="trackballd_end"',
    ]
    return "\n".join(lines) + "\n"


def sysfs_descriptor(path: str, sysfs_root: str = SYSFS_HIDRAW) -> bytes | None:
    """The descriptor the kernel exposes for a hidraw node (readable without access
    to the node itself), or None."""
    m = _HIDRAW.match(path)
    if not m:
        return None
    try:
        with open(os.path.join(sysfs_root, m.group(1), "device", "report_descriptor"), "rb") as f:
            return f.read(MAX_DESCRIPTOR + 1)[:MAX_DESCRIPTOR] or None
    except OSError:
        return None


# HIDIOCGRDESCSIZE, _IOR('H', 0x01, int) (linux/hidraw.h)
_HIDIOCGRDESCSIZE = 0x80044801


def _unplugged(fd: int | None) -> bool:
    """Whether the hidraw node open on `fd` has lost its device. The kernel fails a gone
    device's hidraw ioctls with ENODEV (drivers/hid/hidraw.c, `hidraw_ioctl`) before
    devtmpfs unlinks the node (then st_nlink is 0; a new device may already have a node
    of the same name), so both are asked. None (a libusb path, a fake): not known."""
    if fd is None:
        return False
    try:
        if os.fstat(fd).st_nlink == 0:
            return True
        import fcntl

        fcntl.ioctl(fd, _HIDIOCGRDESCSIZE, bytearray(4))
    except OSError as e:
        return e.errno in (errno.ENODEV, errno.EBADF)
    return False


# How long an open whose descriptor could not be read waits to see the device go. A
# device being destroyed loses its input nodes and sysfs first and its hidraw node last
# (hid_disconnect: hidinput, then hidraw); in between, a descriptor read fails while
# the hidraw fd still answers. The gap is microseconds on hardware and was long enough
# under emulation for the kernel tier's hotplug burst to land an open in it.
UNPLUG_SETTLE_S = 1.5


def _goes_away(fd: int | None, within: float, step: float = 0.02) -> bool:
    """Whether the hidraw node open on `fd` loses its device within `within` seconds."""
    deadline = time.monotonic() + within
    while True:
        if _unplugged(fd):
            return True
        if fd is None or time.monotonic() >= deadline:
            return False
        time.sleep(step)


class _DescriptorUnreadable(UnsupportedDevice):
    """No descriptor from hidapi or sysfs: final only if the device is still there."""


def handle_descriptor(handle: Any) -> bytes | None:
    """hidapi >= 0.14's get_report_descriptor(), or None when missing or failing.

    cython-hidapi's method takes no argument (it reads up to hidapi's
    HID_API_MAX_REPORT_DESCRIPTOR_SIZE, 4096); a TypeError here is our bug, not the
    device's, so it is not swallowed. Call with HIDAPI_LOCK held."""
    get = getattr(handle, "get_report_descriptor", None)
    if get is None:
        return None
    try:
        data = bytes(get())
    except (OSError, ValueError) as e:
        log.debug("get_report_descriptor: %s", e)
        return None
    return data[:MAX_DESCRIPTOR] or None


def access_problem(path: str, backend: str = DEFAULT_BACKEND) -> str:
    """Why we may not open a device node, with the fix; "" if nothing is visibly wrong."""
    if not path.startswith("/"):
        if backend == "libusb":
            return (
                "libusb could not open it: is /dev/bus/usb/BBB/DDD writable by you? "
                f"install the udev rule: {UDEV_RULE_INSTALL}"
            )
        return ""  # not a device node: nothing to check
    if not os.path.exists(path):
        return f"{path} does not exist"
    if os.access(path, os.R_OK | os.W_OK):
        return ""
    return (
        f"permission denied on {path} (hidraw nodes are root:root 0600); install the udev "
        f"rule, which gives the user at the seat access to pointing devices only: "
        f"{UDEV_RULE_INSTALL} && sudo udevadm control --reload-rules && sudo udevadm trigger "
        "(docs/devices.md)"
    )


def open_handle(api: HidApi, path: str) -> tuple[HidHandle, int | None]:
    """Open a path under HIDAPI_LOCK; the handle and, for a device node, the fd hidapi
    opened on it (to poll outside the lock), or None."""
    handle = api.device()
    with HIDAPI_LOCK:
        before = _fds_on(path)
        handle.open_path(path.encode())
        after = _fds_on(path)
    new = (after or set()) - (before or set())
    return handle, (new.pop() if len(new) == 1 else None)


def _fds_on(path: str) -> set[int] | None:
    """This process's fds open on `path` (Linux /proc), or None when that cannot be told."""
    if not path.startswith("/"):  # a libusb path ("1-2:1.0") names no file
        return None
    try:
        real = os.path.realpath(path)
        # a node unlinked since it was opened (its device is going) reads "... (deleted)";
        # that fd is the one to ask whether the device has gone
        names = (real, real + " (deleted)")
        out = set()
        for name in os.listdir("/proc/self/fd"):
            with contextlib.suppress(OSError):
                if os.readlink(f"/proc/self/fd/{name}") in names:
                    out.add(int(name))
        return out
    except OSError:
        return None


def close_handle(handle: HidHandle) -> None:
    with HIDAPI_LOCK, contextlib.suppress(Exception):  # a handle that never opened
        handle.close()


@dataclass(frozen=True, slots=True)
class Selector:
    """Which device a hid:// URL names."""

    path: str | None = None
    vid: int | None = None
    pid: int | None = None
    serial: str | None = None
    profile_name: str | None = None  # hid://profile/NAME
    index: int = 0
    interface: int | None = None

    def describe(self) -> str:
        if self.path is not None:
            return self.path
        if self.profile_name is not None:
            return f"profile {self.profile_name}"
        s = f"{self.vid or 0:04x}:{self.pid or 0:04x}"
        s += f":{self.serial}" if self.serial else ""
        return s + (f" interface {self.interface}" if self.interface is not None else "")

    def matches(self, e: HidEntry, profile: Profile | None) -> bool:
        if self.interface is not None and e.interface != self.interface:
            return False
        if self.path is not None:
            return e.path == self.path
        if self.profile_name is not None:
            return profile is not None and profile.matches(e.vid, e.pid)
        if (e.vid, e.pid) != (self.vid, self.pid):
            return False
        return self.serial is None or e.serial == self.serial


def _hex_id(s: str, what: str, raw: str) -> int:
    s = s.lower().removeprefix("0x")
    if not re.fullmatch(r"[0-9a-f]{1,4}", s):
        raise DeviceError(f"bad {what} {s!r} in {raw!r}: want 1-4 hex digits (hid://046d:c52b)")
    return int(s, 16)


def _count_opt(opts: dict[str, str], key: str) -> int | None:
    if key not in opts:
        return None
    if not opts[key].isdigit():
        raise DeviceError(f"hid:// option {key}={opts[key]!r}: want 0, 1, 2, ...")
    return int(opts[key])


_warned_renames: set[str] = set()


def _renamed(url: str, old: str, new: str) -> None:
    if old not in _warned_renames:
        _warned_renames.add(old)
        log.warning(
            "%s: %s is now %s (a 'profile' is a [profiles] table of the configuration); "
            "the old spelling still works for now",
            url,
            old,
            new,
        )


def parse_hid_url(parsed: DeviceURL) -> tuple[Selector, dict[str, str]]:
    unknown = sorted(set(parsed.options) - set(URL_OPTIONS))
    if unknown:
        raise DeviceError(
            f"unknown hid:// option(s) {', '.join(unknown)} in {parsed.raw!r}; "
            f"known: {', '.join(URL_OPTIONS)}"
        )
    opts = dict(parsed.options)
    index = _count_opt(opts, "index") or 0
    iface = _count_opt(opts, "interface")
    if opts.get("backend", DEFAULT_BACKEND) not in BACKEND_MODULES:
        raise DeviceError(
            f"hid:// option backend={opts['backend']!r}: want one of {', '.join(BACKEND_MODULES)}"
        )
    # The serial may hold '/', '#', '?' or '%': split on the raw text, then decode each part.
    netloc, path = parsed.netloc, unquote(parsed.path)
    if not netloc:
        if not path:
            raise DeviceError(f"{parsed.raw!r} names no device; e.g. hid://046d:c52b")
        return Selector(path=path, index=index, interface=iface), opts
    if netloc == "path":
        p = path[1:] if path.startswith("/") else path
        if p.startswith("dev/"):
            p = "/" + p
        if not p:
            raise DeviceError(f"{parsed.raw!r}: hid://path/ needs a hidapi path after it")
        return Selector(path=p, index=index, interface=iface), opts
    if netloc in ("quirks", "profile"):
        if netloc == "profile":
            _renamed(parsed.raw, "hid://profile/NAME", "hid://quirks/NAME")
        name = path.strip("/")
        get_profile(name)  # reject unknown names now
        return Selector(profile_name=name, index=index, interface=iface), opts
    if path not in ("", "/"):
        raise DeviceError(
            f"{parsed.raw!r}: unexpected path {path!r} after VID:PID (a serial number with "
            "'/', '#', '?' or '%' must be percent-encoded, as `trackballd devices` prints it)"
        )
    parts = netloc.split(":", 2)
    if len(parts) < 2:
        raise DeviceError(
            f"{parsed.raw!r}: want hid://VID:PID[:SERIAL] (hex), e.g. hid://046d:c52b"
        )
    vid = _hex_id(unquote(parts[0]), "vendor id", parsed.raw)
    pid = _hex_id(unquote(parts[1]), "product id", parsed.raw)
    serial = unquote(parts[2]) if len(parts) == 3 and parts[2] else None
    return Selector(vid=vid, pid=pid, serial=serial, index=index, interface=iface), opts


@dataclass(frozen=True, slots=True)
class Inspection:
    """What `trackballd devices` shows about one device."""

    entry: HidEntry
    url: str
    classification: Classification | None
    descriptor_source: str  # "hidapi" | "sysfs" | ""
    openable: bool
    problem: str  # why it cannot be opened or decoded, "" if fine
    note: str = ""  # something the user should know (a receiver's paired devices)


def _classify_bytes(desc: bytes, entry: HidEntry) -> Classification:
    return HidDecoder(
        ReportDescriptor.from_bytes(desc), profile=profile_for(entry.vid, entry.pid)
    ).classification


def children_of(entry: HidEntry, entries: Iterable[HidEntry]) -> list[HidEntry]:
    """The pointer devices a receiver's kernel driver created for its paired devices."""
    return [e for e in entries if e.parent == entry.vidpid and e.is_pointer]


def inspect_devices(
    api: HidApi | None = None,
    *,
    pointing_only: bool = True,
    sysfs_root: str = SYSFS_HIDRAW,
    backend: str = DEFAULT_BACKEND,
) -> list[Inspection]:
    """Enumerate, try to open each device and classify its descriptor."""
    api = api or load_hidapi(backend)
    everything = enumerate_devices(api, pointing_only=False, backend=backend, sysfs_root=sysfs_root)
    entries = [e for e in everything if e.is_pointer or not pointing_only]
    out = []
    for e in entries:
        url = entry_url(e, entries)
        desc: bytes | None = None
        source = ""
        openable = False
        problem = ""
        try:
            handle, _fd = open_handle(api, e.path)
        except (OSError, ValueError) as ex:
            problem = access_problem(e.path, backend) or f"hidapi cannot open {e.path}: {ex}"
        else:
            openable = True
            try:
                with HIDAPI_LOCK:
                    desc = handle_descriptor(handle)
            finally:
                close_handle(handle)
            source = "hidapi" if desc else ""
        if desc is None:
            desc = sysfs_descriptor(e.path, sysfs_root)
            source = "sysfs" if desc else ""
        cls: Classification | None = None
        if desc is not None:
            try:
                cls = _classify_bytes(desc, e)
            except DescriptorError as ex:
                problem = problem or f"malformed report descriptor ({ex})"
        elif not problem:
            problem = "its report descriptor cannot be read" + (
                " (add ?boot=1 to read it as a boot-protocol mouse)" if e.is_mouse else ""
            )
        if cls is not None and cls.kind == KIND_UNSUPPORTED and not problem:
            problem = "pointer data in a vendor-defined format: " + "; ".join(
                f"{a.name} {a.reason}" for a in cls.unsupported
            )
        note = ""
        kids = children_of(e, everything)
        if kids:
            note = (
                "a receiver: its paired devices' input comes on their own nodes ("
                + ", ".join(f"{k.vidpid} {k.path}" for k in kids)
                + f"); {url} opens {kids[0].vidpid}"
            )
        elif e.parent:
            note = f"paired through receiver {e.parent}"
        out.append(Inspection(e, url, cls, source, openable, problem, note))
    return out


class HidDevice:
    """One HID pointing device read through hidapi (see the module docstring)."""

    # Where its nodes appear: a reconnect waits for an add here (devices/hotplug.py).
    hotplug_subsystems = ("hidraw",)

    def __init__(
        self,
        selector: Selector,
        device_id: str,
        *,
        api: HidApi | None = None,
        clock: Clock | None = None,
        profile: Profile | str | None = "auto",
        partial: bool = False,
        boot: bool = False,
        backend: str = DEFAULT_BACKEND,
        sysfs_root: str = SYSFS_HIDRAW,
        max_drain: int = 4096,
        url: str = "",
    ) -> None:
        self.selector = selector
        self.device_id = device_id
        self._api = api
        self.clock: Clock = clock or SystemClock()
        self._profile_opt = profile
        self.partial = partial
        self.boot = boot
        self.backend = backend
        self.sysfs_root = sysfs_root
        self.max_drain = max_drain
        self.url = url
        self._handle: HidHandle | None = None
        self._fd: int | None = None  # hidapi's fd on the node, polled outside HIDAPI_LOCK
        self.decoder: HidDecoder | None = None
        self.entry: HidEntry | None = None
        self.descriptor_source = ""
        self.read_size = 64
        self.bad_reports = 0
        self.reports = 0
        self.interrupted = 0  # reads that returned EINTR and were retried
        # Drains that found as many reports as the kernel keeps: some may have been dropped.
        # (No HID report carries a sequence number, so a drop itself is not visible.)
        self.full_drains = 0
        self.report_buffer = REPORT_BUFFER.get(backend, 30)
        self._seq = 0
        self._info = DeviceInfo(device_id, selector.describe(), "unknown", url=url)
        # Raw tap for recording (hid-recorder files): called with (t_ns, report) per report.
        self.raw_sink: Callable[[int, bytes], None] | None = None

    @property
    def info(self) -> DeviceInfo:
        return self._info

    def _resolve_profile(self, e: HidEntry) -> Profile | None:
        if isinstance(self._profile_opt, Profile) or self._profile_opt is None:
            return self._profile_opt
        if self._profile_opt == "auto":
            return profile_for(e.vid, e.pid)
        if self._profile_opt == "none":
            return None
        return get_profile(self._profile_opt)

    def _find(self, api: HidApi) -> HidEntry:
        sel = self.selector
        entries = enumerate_devices(
            api, pointing_only=False, backend=self.backend, sysfs_root=self.sysfs_root
        )
        auto = {e.path: profile_for(e.vid, e.pid) for e in entries}
        found = [e for e in entries if sel.matches(e, auto[e.path])]
        if sel.path is None and len(found) > 1:
            # One physical device can have a keyboard interface beside its mouse.
            pointing = [e for e in found if e.is_pointer]
            found = pointing or found
        if not found:
            if sel.path is not None:
                return HidEntry(path=sel.path, vid=0, pid=0, backend=self.backend)
            raise DeviceError(
                f"no HID device {sel.describe()} is connected ({self.backend} backend); "
                "'trackballd devices' lists them"
            )
        if sel.index >= len(found):
            raise DeviceError(
                f"{sel.describe()}: index={sel.index} but only {len(found)} such device(s)"
            )
        e = found[sel.index]
        if sel.path is None:
            kids = [k for k in children_of(e, entries) if (k.vid, k.pid) != (e.vid, e.pid)]
            if kids:
                k = kids[0]
                log.info(
                    "%s: %s is a receiver whose kernel driver (hid-logitech-dj) delivers its "
                    "paired devices' input on their own nodes; opening %s %s (%s)%s",
                    self.device_id,
                    e.vidpid,
                    k.vidpid,
                    k.name,
                    k.path,
                    "; others: " + ", ".join(f"hid://{o.vidpid}" for o in kids[1:])
                    if len(kids) > 1
                    else "",
                )
                return k
        return e

    def open(self) -> None:
        if self._handle is not None:
            return
        api = self._api or load_hidapi(self.backend)
        e = self._find(api)
        profile = self._resolve_profile(e)
        try:
            handle, fd = open_handle(api, e.path)
        except (OSError, ValueError) as ex:
            why = access_problem(e.path, self.backend) or str(ex) or "open failed"
            raise DeviceError(
                f"cannot open {e.name} ({e.path}, {self.backend} backend): {why}"
            ) from ex
        try:
            try:
                decoder = self._make_decoder(handle, e, profile)
            except _DescriptorUnreadable:
                if not _goes_away(fd, UNPLUG_SETTLE_S):
                    decoder = self._make_decoder(handle, e, profile)  # still there: once more
                else:
                    raise
            with HIDAPI_LOCK:
                handle.set_nonblocking(1)
        except UnsupportedDevice as ex:
            gone = _unplugged(fd)
            close_handle(handle)
            if gone:
                # Pulled out while we read its descriptor: the read failed (or came back
                # cut short) because the device went, not because we cannot decode it,
                # so this is an open to retry, not a device to give up on.
                raise DeviceError(f"{e.name} ({e.path}) was unplugged while opening") from ex
            raise
        except BaseException:
            close_handle(handle)
            raise
        self._handle, self._fd, self.decoder, self.entry = handle, fd, decoder, e
        d = decoder.descriptor
        self.read_size = max(64, d.max_input_size)
        kind = decoder.classification.decodable_kind
        if decoder.yields_contacts:
            kind = "contacts"  # its readings are Contacts (a touchpad's silence is idle)
        self._info = DeviceInfo(
            self.device_id,
            e.name,
            kind if kind != KIND_NONE else "unknown",
            vid=e.vid,
            pid=e.pid,
            serial=e.serial,
            path=e.path,
            url=self.url,
        )
        log.info(
            "%s: %s %s on %s (%s backend) via %s descriptor: %s",
            self.device_id,
            e.vidpid,
            e.name,
            e.path,
            self.backend,
            self.descriptor_source,
            decoder.classification.summary(),
        )

    def _make_decoder(self, handle: HidHandle, e: HidEntry, profile: Profile | None) -> HidDecoder:
        desc: bytes | None = None
        if self.boot:
            self.descriptor_source = "boot"
            return HidDecoder.boot_mouse(device_id=self.device_id)
        if profile is not None and profile.descriptor:
            desc, self.descriptor_source = profile.descriptor, f"profile {profile.name}"
        if desc is None:
            with HIDAPI_LOCK:
                desc, self.descriptor_source = handle_descriptor(handle), "hidapi"
        if desc is None:
            desc, self.descriptor_source = sysfs_descriptor(e.path, self.sysfs_root), "sysfs"
        if desc is None:
            raise _DescriptorUnreadable(
                f"{e.name} ({e.path}): its report descriptor cannot be read (neither hidapi "
                "nor sysfs gives it), so its report layout is unknown. A device starts in "
                "report protocol (HID 1.11 section 7.2.6), not the boot layout; if you know "
                "it sends boot-protocol mouse reports, add ?boot=1 to the URL"
            )
        try:
            decoder = HidDecoder(
                ReportDescriptor.from_bytes(desc), device_id=self.device_id, profile=profile
            )
        except DescriptorError as ex:
            raise UnsupportedDevice(
                f"{e.name} ({e.path}): malformed report descriptor ({ex}); "
                "add ?boot=1 to decode it as a boot mouse"
            ) from ex
        cls = decoder.classification
        if cls.kind == KIND_NONE:
            raise UnsupportedDevice(f"{e.name} ({e.path}) has no pointer in its report descriptor")
        if cls.kind == KIND_UNSUPPORTED:
            what = "; ".join(f"{a.name}: {a.reason}" for a in cls.unsupported)
            if not cls.decodable:
                raise UnsupportedDevice(f"{e.name} ({e.path}) is not supported: {what}")
            if not self.partial:
                std = ", ".join(f"{a.name} report {a.report_ids}" for a in cls.decodable)
                raise UnsupportedDevice(
                    f"{e.name} ({e.path}) is not supported: {what}. Its standard reports "
                    f"({std}) can be decoded: add ?partial=1 to the URL"
                )
            log.warning("%s: %s is not decoded (%s)", self.device_id, e.name, what)
        return decoder

    def _lost(self, ex: BaseException) -> DeviceLost:
        return DeviceLost(f"{self.info.name}: read failed ({ex}); unplugged?")

    def _wait_first(self, handle: HidHandle, timeout_ms: int) -> list[int] | None:
        """Wait up to timeout_ms for a report without holding HIDAPI_LOCK throughout.

        With hidapi's fd: poll it outside the lock (a report, or POLLHUP on unplug,
        wakes it; the drain under the lock then reads it or sees the error). Returns
        None to drain, [] on timeout. Without: read in READ_SLICE_MS slices under the
        lock; returns the first report (or [])."""
        if self._fd is not None:
            p = select.poll()
            p.register(self._fd, select.POLLIN)
            try:
                ready = p.poll(timeout_ms)  # PEP 475: EINTR is retried with the rest
            except OSError as ex:
                raise self._lost(ex) from ex
            return None if ready else []
        deadline = time.monotonic() + timeout_ms / 1000
        while True:
            left = round((deadline - time.monotonic()) * 1000)
            if left <= 0:
                return []
            with HIDAPI_LOCK:
                try:
                    data = handle.read(self.read_size, min(left, READ_SLICE_MS))
                except InterruptedError:
                    self.interrupted += 1
                    continue
                except (OSError, ValueError) as ex:
                    raise self._lost(ex) from ex
            if data:
                return data

    def read(self, timeout_s: float) -> list[Reading]:
        handle, decoder = self._handle, self.decoder
        if handle is None or decoder is None:
            raise DeviceError(f"{self.device_id}: read() before open()")
        timeout_ms = max(0, round(timeout_s * 1000))
        raw: list[bytes] = []
        if timeout_ms > 0:
            first = self._wait_first(handle, timeout_ms)
            if first == []:
                return []
            if first:
                raw.append(bytes(first))
        with HIDAPI_LOCK:
            tries = 0
            while len(raw) < self.max_drain:
                try:
                    data = handle.read(self.read_size, 0)
                except InterruptedError:  # a signal, not an unplug: read again
                    self.interrupted += 1
                    tries += 1
                    if tries < 100:
                        continue
                    break
                except (OSError, ValueError) as ex:
                    raise self._lost(ex) from ex
                if not data:
                    break
                raw.append(bytes(data))
        t_ns = self.clock.monotonic_ns()
        if len(raw) >= self.report_buffer:
            self.full_drains += 1
            if self.full_drains == 1 or self.full_drains % 100 == 0:
                log.warning(
                    "%s: %d reports were waiting, as many as the kernel keeps (%d): some may "
                    "have been dropped (%d such drain(s))",
                    self.device_id,
                    len(raw),
                    self.report_buffer,
                    self.full_drains,
                )
        got: list[HidReading] = []
        for report in raw:
            self.reports += 1
            if self.raw_sink is not None:
                self.raw_sink(t_ns, report)
            try:
                got.extend(decoder.feed(report, t_ns))
            except ReportError as ex:
                self.bad_reports += 1
                if self.bad_reports == 1 or self.bad_reports % 1000 == 0:
                    log.warning(
                        "%s: skipped %d bad report(s): %s", self.device_id, self.bad_reports, ex
                    )
        out: list[Reading] = []
        for r in decoder.coalesce(got):
            self._seq += 1
            out.append(replace(r, seq=self._seq))
        return out

    def close(self) -> None:
        h, self._handle, self._fd = self._handle, None, None
        if h is not None:
            try:
                with HIDAPI_LOCK:
                    h.close()
            except Exception as ex:  # an unplugged device may fail to close; nothing to do
                log.debug("%s: close: %s", self.device_id, ex)

    def __enter__(self) -> HidDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def device_from_url(
    parsed: DeviceURL,
    device_id: str,
    *,
    api: HidApi | None = None,
    clock: Clock | None = None,
    sysfs_root: str = SYSFS_HIDRAW,
) -> HidDevice:
    """The `urls.open_url` hook for hid:// URLs (built, not yet opened)."""
    sel, opts = parse_hid_url(parsed)
    profile: Profile | str | None = "auto"
    if "profile" in opts:
        _renamed(parsed.raw, "?profile=", "?quirks=")
        opts.setdefault("quirks", opts.pop("profile"))
    if "quirks" in opts:
        name = opts["quirks"]
        profile = "none" if name.lower() == "none" else get_profile(name)
    elif sel.profile_name is not None:
        profile = get_profile(sel.profile_name)
    return HidDevice(
        sel,
        device_id,
        api=api,
        clock=clock,
        profile=profile,
        partial=url_flag("hid://", "partial", opts.get("partial", "0")),
        boot=url_flag("hid://", "boot", opts.get("boot", "0")),
        backend=opts.get("backend", DEFAULT_BACKEND),
        sysfs_root=sysfs_root,
        url=parsed.raw,
    )


def factory_for(url: str, device_id: str | None = None, **kw: Any) -> Callable[[], HidDevice]:
    """A `ReconnectingSource` factory: a fresh device (and enumeration) per attempt."""
    from ..urls import parse_device_url

    parsed = parse_device_url(url)
    return lambda: device_from_url(parsed, device_id or url, **kw)
