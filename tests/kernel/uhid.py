"""A small writer for the kernel's /dev/uhid ABI (include/uapi/linux/uhid.h), test-only.

One `UhidDevice` is one virtual HID device: `create()` writes UHID_CREATE2 with a report
descriptor, `send(report)` writes UHID_INPUT2 (the bytes the device would send, report
ID first when it uses IDs), `destroy()` writes UHID_DESTROY. A thread answers the
kernel's requests (GET_REPORT / SET_REPORT from drivers such as hid-multitouch) at once,
so no driver waits out its 5 s timeout. Without udev in the guest, `load_driver()` does
what udev's `kmod load $env{MODALIAS}` would: modprobe the drivers the device's
modalias names (hid-generic, hid-a4tech, hid-kye, hid-multitouch, ...).

Waiting for what the kernel makes of a device is waiting on its uevents (`wait_until`):
each step (the HID device added, a driver bound, a hidraw or event node made) is
announced on the kernel's uevent socket after it is in sysfs and /dev, so the state is
re-read when one comes, never on a timer.

hid-tools' `hidtools.uhid.UHIDDevice` does the same (GPL-2.0, test-only would be fine);
this one is ours so the tier depends on nothing but the kernel's documented ABI.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import os
import select
import struct
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TypeVar

from trackballd.devices.hotplug import KernelUevents

T = TypeVar("T")

UHID_DESTROY = 1
UHID_START = 2
UHID_STOP = 3
UHID_OPEN = 4
UHID_CLOSE = 5
UHID_OUTPUT = 6
UHID_GET_REPORT = 9
UHID_GET_REPORT_REPLY = 10
UHID_CREATE2 = 11
UHID_INPUT2 = 12
UHID_SET_REPORT = 13
UHID_SET_REPORT_REPLY = 14

BUS_USB = 0x03
BUS_BLUETOOTH = 0x05
BUS_I2C = 0x18
EVENT_SIZE = 4 + 4372  # u32 type + the largest union member (uhid_create2_req), packed
SYS_HID = Path("/sys/bus/hid/devices")
_serial = itertools.count(1)


class UhidError(RuntimeError):
    pass


@dataclass(frozen=True)
class Nodes:
    """What the kernel made of one virtual device."""

    sysfs: Path  # /sys/bus/hid/devices/BBBB:VVVV:PPPP.NNNN
    driver: str  # the HID driver bound to it ("" if none)
    hidraw: tuple[str, ...]  # /dev/hidrawN
    events: tuple[str, ...]  # /dev/input/eventN


class UhidDevice:
    def __init__(
        self,
        descriptor: bytes,
        *,
        name: str = "trackballd test device",
        vid: int = 0x1234,
        pid: int = 0x5678,
        bus: int = BUS_USB,
        version: int = 0x0100,
        uniq: str = "",
    ) -> None:
        if len(descriptor) > 4096:
            raise UhidError(f"descriptor of {len(descriptor)} bytes: the kernel takes 4096")
        self.descriptor = descriptor
        self.name, self.vid, self.pid, self.bus, self.version = name, vid, pid, bus, version
        # A unique phys string names this device among the kernel's HID devices.
        self.phys = f"trackballd-uhid/{os.getpid()}/{next(_serial)}"
        self.uniq = uniq
        self.fd = -1
        self.started = threading.Event()
        self.opened = 0  # UHID_OPEN minus UHID_CLOSE: readers of the device's nodes
        self.outputs: list[bytes] = []
        # Called (in the answering thread, after the reply) with the bytes of each
        # SET_REPORT / OUTPUT request: a test's stand-in for the device's firmware.
        self.on_request: Callable[[bytes], None] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- kernel side ------------------------------------------------------------

    def create(self, *, load_driver: bool = True, timeout_s: float = 20.0) -> Nodes:
        """Create the device, load its driver as udev would, wait for its nodes."""
        sysfs = self.start_create(timeout_s=timeout_s)
        if load_driver:
            load_modalias(sysfs)
        return self.wait_nodes(timeout_s=timeout_s)

    def start_create(self, *, timeout_s: float = 20.0) -> Path:
        """UHID_CREATE2 and wait for the kernel's HID device; its sysfs directory."""
        self.fd = os.open("/dev/uhid", os.O_RDWR | os.O_CLOEXEC)
        body = struct.pack(
            "<128s64s64sHHIIII4096s",
            self.name.encode()[:127],
            self.phys.encode()[:63],
            self.uniq.encode()[:63],
            len(self.descriptor),
            self.bus,
            self.vid,
            self.pid,
            self.version,
            0,
            self.descriptor,
        )
        self._write(UHID_CREATE2, body)
        self._thread = threading.Thread(target=self._answer, daemon=True, name="uhid")
        self._thread.start()
        return wait_until(lambda: self._find_sysfs(), timeout_s, "uhid device: no sysfs device")

    def wait_nodes(self, *, timeout_s: float = 20.0, hidraw: bool = True) -> Nodes:
        """The device's nodes once its driver is bound and (if asked) it has a hidraw node."""

        def ready() -> Nodes | None:
            n = self.nodes()
            if n is None or not n.driver or (hidraw and not n.hidraw):
                return None
            return n if all(os.path.exists(p) for p in n.hidraw + n.events) else None

        return wait_until(ready, timeout_s, "uhid device: no bound driver and device nodes")

    def nodes(self, phys_suffix: str = "") -> Nodes | None:
        """This device's nodes; with `phys_suffix` (":1"), those of a child HID device
        a driver made for it (hid-logitech-dj names paired devices so)."""
        sysfs = self._find_sysfs(phys_suffix)
        if sysfs is None:
            return None
        drv = sysfs / "driver"
        driver = os.path.basename(os.readlink(drv)) if drv.is_symlink() else ""
        raw = tuple(sorted(f"/dev/{p.name}" for p in sysfs.glob("hidraw/hidraw*")))
        ev = tuple(sorted(f"/dev/input/{p.name}" for p in sysfs.glob("input/input*/event*")))
        return Nodes(sysfs, driver, raw, ev)

    def send(self, report: bytes) -> None:
        if len(report) > 4096:
            raise UhidError(f"report of {len(report)} bytes: uhid takes 4096")
        self._write(UHID_INPUT2, struct.pack("<H", len(report)) + report)

    def destroy(self) -> None:
        if self.fd < 0:
            return
        self._stop.set()
        with contextlib.suppress(OSError):
            self._write(UHID_DESTROY, b"")
        if self._thread is not None:
            self._thread.join(timeout=5)
        os.close(self.fd)
        self.fd = -1

    def __enter__(self) -> UhidDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.destroy()

    # -- internals --------------------------------------------------------------

    def _write(self, kind: int, body: bytes) -> None:
        data = struct.pack("<I", kind) + body
        n = os.write(self.fd, data)
        if n != len(data):
            raise UhidError(f"short write to /dev/uhid ({n} of {len(data)} bytes)")

    def _find_sysfs(self, phys_suffix: str = "") -> Path | None:
        pattern = "*" if phys_suffix else f"{self.bus:04X}:{self.vid:04X}:{self.pid:04X}.*"
        for d in SYS_HID.glob(pattern):
            with contextlib.suppress(OSError):
                if f"HID_PHYS={self.phys}{phys_suffix}\n" in (d / "uevent").read_text():
                    return d
        return None

    def _answer(self) -> None:
        """Reply to the kernel's requests; remember outputs (LED, mode switches)."""
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.fd], [], [], 0.1)
                if not ready:
                    continue
                ev = os.read(self.fd, EVENT_SIZE)
            except OSError:
                return
            if len(ev) < 4:
                continue
            (kind,) = struct.unpack_from("<I", ev)
            if kind == UHID_START:
                self.started.set()
            elif kind == UHID_OPEN:
                self.opened += 1
            elif kind == UHID_CLOSE:
                self.opened -= 1
            elif kind == UHID_OUTPUT:
                size = struct.unpack_from("<H", ev, 4 + 4096)[0]
                self.outputs.append(ev[4 : 4 + size])
                if self.on_request is not None:
                    self.on_request(ev[4 : 4 + size])
            elif kind == UHID_GET_REPORT:
                (req,) = struct.unpack_from("<I", ev, 4)
                # No feature reports here: EIO, as a device that stalls the request.
                self._write(UHID_GET_REPORT_REPLY, struct.pack("<IHH", req, errno.EIO, 0))
            elif kind == UHID_SET_REPORT:
                req, _rnum, _rtype, size = struct.unpack_from("<IBBH", ev, 4)
                self._write(UHID_SET_REPORT_REPLY, struct.pack("<IH", req, 0))
                if self.on_request is not None:
                    self.on_request(ev[12 : 12 + size])


def load_modalias(*sysfs: Path) -> list[str]:
    """modprobe the drivers HID devices' modaliases name, as udev would; the modaliases."""
    aliases = [(d / "modalias").read_text().strip() for d in sysfs]
    subprocess.run(["modprobe", "-q", "-b", "-a", *aliases], check=False, timeout=120)
    return aliases


def create_many(devices: list[UhidDevice], *, timeout_s: float = 60.0) -> list[Nodes | None]:
    """Create several devices at once (one modprobe for all, as a udev coldplug would);
    each one's nodes, or None where no driver bound it (a driver that wants a real USB
    transport refuses a uhid device: see `resolve_modalias`)."""
    dirs = [d.start_create(timeout_s=timeout_s) for d in devices]
    found: dict[int, Nodes] = {}

    def all_bound() -> bool | None:
        for i, d in enumerate(devices):
            if i in found:
                continue
            n = d.nodes()
            if n and n.driver and n.hidraw and all(os.path.exists(p) for p in n.hidraw):
                found[i] = n
        return True if len(found) == len(devices) else None

    events = KernelUevents()  # before the modprobe: none of its binds is missed
    try:
        load_modalias(*dirs)
        # modprobe has returned, so every driver it loaded has probed what it claims;
        # 3 s with no uevent at all (no bind, no node) means the rest stays unbound.
        with contextlib.suppress(UhidError):
            wait_until(all_bound, timeout_s, "", events=events, quiet_s=3.0)
    finally:
        events.close()
    return [found.get(i) for i in range(len(devices))]


def wait_until(
    probe: Callable[[], T | None],
    timeout_s: float,
    what: str,
    *,
    events: KernelUevents | None = None,
    quiet_s: float | None = None,
    on_quiet: Callable[[], None] | None = None,
) -> T:
    """`probe()`'s first result that is not None, probed again on every kernel uevent.

    The uevent socket is open before the first probe, so a change between the probe and
    the wait still wakes it. `UhidError(what)` after `timeout_s`; with `quiet_s`, also
    after that long without any uevent, unless `on_quiet` is given: then it is called
    (a nudge to the device, say) and the wait goes on.
    """
    src = KernelUevents() if events is None else events
    try:
        deadline = time.monotonic() + timeout_s
        while (got := probe()) is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise UhidError(f"{what} after {timeout_s:.0f} s")
            wait = left if quiet_s is None else min(left, quiet_s)
            if select.select([src.fileno()], [], [], wait)[0]:
                src.receive()
            elif quiet_s is not None and wait == quiet_s:
                if on_quiet is None:
                    raise UhidError(f"{what}: no uevent for {quiet_s:g} s")
                on_quiet()
        return got
    finally:
        if events is None:
            src.close()


@cache  # one kernel, one set of modules per boot: an alias resolves the same each time
def resolve_modalias(alias: str) -> tuple[str, ...]:
    """The modules udev would load for a modalias (`modprobe -R`)."""
    r = subprocess.run(["modprobe", "-R", alias], capture_output=True, text=True, check=False)
    return tuple(r.stdout.split())
