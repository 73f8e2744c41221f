"""`evdev://` devices: any pointing device the kernel drives, read from /dev/input/eventN
through python-evdev (imported at open, so machines without it still run the rest).

    evdev:///dev/input/event5            a node
    evdev:///dev/input/by-id/usb-Logitech_USB_Receiver-if01-event-mouse
    evdev://046d:c52b                    by VID:PID (hex), the first pointer node
    evdev://name/Trackball               the first pointer whose name contains this (any case)
    ...?index=1                          the second match instead
    ...?grab=1                           exclusive (EVIOCGRAB): the desktop stops seeing it
    ...?multitouch=0                     a touchpad as a single-touch absolute pointer (its
                                         ABS_X/ABS_Y), not `Contacts` (decoder.py)

At open: the capability bits and absinfo (ranges for scaling), the key and axis state
(EVIOCGKEY / EVIOCGABS, so a button held at open is known), the event clock set to
CLOCK_MONOTONIC (EVIOCSCLOCKID: readings are stamped on the clock the daemon uses), and the
grab if asked. The grab is released by `close()`; the kernel releases it when the fd closes,
so a SIGTERM or a crash releases it too. After SYN_DROPPED the decoder re-reads the state
with the same ioctls, and a multitouch device's slots with EVIOCGMTSLOTS (python-evdev has
no call for it; the ioctl is made here on its fd): all of them or, if the kernel refuses one,
none (the decoder then drops the contacts until they report again). An unplugged device
(ENODEV) raises `DeviceLost`.
"""

from __future__ import annotations

import errno
import fcntl
import logging
import os
import select
import struct
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import Any, Protocol
from urllib.parse import unquote

from ...errors import DeviceError, DeviceLost, UnsupportedDevice
from ..readings import DeviceInfo, Reading
from ..urls import DeviceURL, url_flag
from . import codes as C
from .caps import KIND_NONE, AbsInfo, Capabilities, KernelState
from .decoder import MAX_SLOTS, MT_AXES, EvdevDecoder
from .listing import EvdevNode, enumerate_nodes, udev_rule_line

log = logging.getLogger(__name__)

URL_OPTIONS = ("index", "grab", "multitouch")
# <linux/input.h>: _IOW('E', 0x90, int) and _IOW('E', 0xa0, int)
EVIOCGRAB = 0x40044590
EVIOCSCLOCKID = 0x400445A0
CLOCK_MONOTONIC = 1
MAX_READS = 256  # x 64 events: what one read() drains at most
RAW_EVENT = struct.Struct("<HHi")  # what the raw tap hands on: type, code, value


def eviocgmtslots(length: int) -> int:
    """EVIOCGMTSLOTS(len): _IOC(_IOC_READ, 'E', 0x0a, len)."""
    return (2 << 30) | (length << 16) | (ord("E") << 8) | 0x0A


def read_mt_slots(fd: int, code: int, n_slots: int) -> tuple[int, ...]:
    """One multitouch axis's value in every slot (struct input_mt_request_layout)."""
    buf = bytearray(struct.pack("I", code) + bytes(4 * n_slots))
    fcntl.ioctl(fd, eviocgmtslots(len(buf)), buf)
    return struct.unpack_from(f"{n_slots}i", buf, 4)


def ioctl_int(fd: int, request: int, value: int) -> None:
    fcntl.ioctl(fd, request, struct.pack("i", value))


class InputDeviceLike(Protocol):
    """The part of `evdev.InputDevice` used here."""

    fd: int
    name: str
    phys: str
    path: Any
    info: Any

    def capabilities(self, verbose: bool = ..., absinfo: bool = ...) -> Any: ...
    def absinfo(self, axis_num: int) -> Any: ...
    def active_keys(self, verbose: bool = ...) -> Any: ...
    def grab(self) -> None: ...
    def ungrab(self) -> None: ...
    def read(self) -> Iterable[Any]: ...
    def close(self) -> None: ...


def _open_input_device(path: str) -> InputDeviceLike:
    try:
        import evdev
    except ImportError as e:
        raise DeviceError(
            f"evdev:// needs python-evdev (pip install evdev; it builds against the kernel "
            f"headers, Debian's linux-libc-dev): {e}"
        ) from None
    dev: Any = evdev.InputDevice(path)
    return dev


@dataclass(frozen=True, slots=True)
class EvdevSelector:
    path: str | None = None
    vid: int | None = None
    pid: int | None = None
    name: str | None = None
    index: int = 0

    def describe(self) -> str:
        if self.path:
            return self.path
        what = (
            f"{self.vid:04x}:{self.pid:04x}"
            if self.vid is not None and self.pid is not None
            else f"name containing {self.name!r}"
        )
        return what + (f" (index {self.index})" if self.index else "")

    def matches(self, n: EvdevNode) -> bool:
        if self.vid is not None and (n.caps.vid, n.caps.pid) != (self.vid, self.pid):
            return False
        return self.name is None or self.name.casefold() in n.caps.name.casefold()


def parse_evdev_url(parsed: DeviceURL) -> tuple[EvdevSelector, bool]:
    """(which device, grab) from an evdev:// URL; `DeviceError` says what is wrong.
    (`?multitouch=` is read by `device_from_url`.)"""
    opts = dict(parsed.options)
    unknown = sorted(set(opts) - set(URL_OPTIONS))
    if unknown:
        raise DeviceError(
            f"unknown evdev option(s) {', '.join(unknown)} in {parsed.raw!r}; "
            f"known: {', '.join(URL_OPTIONS)}"
        )
    try:
        index = int(opts.get("index", "0"))
    except ValueError:
        index = -1
    if index < 0:
        raise DeviceError(f"evdev option index={opts['index']!r}: use 0, 1, ...")
    grab = url_flag("evdev", "grab", opts.get("grab", "0"))
    net, path = parsed.netloc, unquote(parsed.path)
    if not net:
        if not path.startswith("/"):
            raise DeviceError(f"{parsed.raw!r}: use evdev:///dev/input/eventN (three slashes)")
        return EvdevSelector(path=path, index=index), grab
    if net.lower() == "name":
        name = path.lstrip("/")
        if not name:
            raise DeviceError(f"{parsed.raw!r} names no device; e.g. evdev://name/Trackball")
        return EvdevSelector(name=name, index=index), grab
    vid, sep, pid = net.partition(":")
    try:
        if not sep or path:
            raise ValueError
        v, p = int(vid, 16), int(pid, 16)
        if not (0 <= v <= 0xFFFF and 0 <= p <= 0xFFFF):
            raise ValueError
    except ValueError:
        raise DeviceError(
            f"{parsed.raw!r}: use evdev:///dev/input/eventN, evdev://VID:PID (hex, e.g. "
            "evdev://046d:c52b) or evdev://name/<part of the name>"
        ) from None
    return EvdevSelector(vid=v, pid=p, index=index), grab


def caps_from_device(dev: InputDeviceLike) -> Capabilities:
    raw = dev.capabilities(absinfo=True)
    codes: dict[int, frozenset[int]] = {}
    absinfo: dict[int, AbsInfo] = {}
    for t, items in raw.items():
        cs = set()
        for it in items:
            if isinstance(it, tuple):
                code, a = it
                # python-evdev's AbsInfo: value, min, max, fuzz, flat, resolution
                absinfo[code] = AbsInfo(a[1], a[2], a[3], a[4], a[5], a[0])
                cs.add(code)
            else:
                cs.add(it)
        codes[int(t)] = frozenset(cs)
    i = dev.info
    return Capabilities(
        str(dev.name), int(i.bustype), int(i.vendor), int(i.product), int(i.version), codes, absinfo
    )


class EvdevDevice:
    """An evdev node as a `Device` (see the module docstring). One thread."""

    # Where its nodes appear: a reconnect waits for an add here (devices/hotplug.py).
    hotplug_subsystems = ("input",)

    def __init__(
        self,
        selector: EvdevSelector,
        device_id: str,
        *,
        grab: bool = False,
        single_touch: bool = False,
        url: str = "",
        opener: Callable[[str], InputDeviceLike] = _open_input_device,
        nodes: Callable[[], list[EvdevNode]] = enumerate_nodes,
    ) -> None:
        self.selector = selector
        self.device_id = device_id
        self.grab = grab
        self.single_touch = single_touch
        self.url = url or f"evdev://{selector.describe()}"
        self._opener = opener
        self._nodes = nodes
        self.dev: InputDeviceLike | None = None
        self.decoder: EvdevDecoder | None = None
        self.caps: Capabilities | None = None
        self.grabbed = False
        self.raw_sink: Callable[[int, bytes], None] | None = None
        self._seq = 0
        self._restamp = False
        self._info = DeviceInfo(device_id, self.selector.describe(), "unknown", url=self.url)

    @property
    def info(self) -> DeviceInfo:
        return self._info

    def _resolve(self) -> str:
        sel = self.selector
        if sel.path is not None:
            if sel.index:
                raise DeviceError(f"{self.url}: index= selects among matches; a path is one node")
            return sel.path
        found = [n for n in self._nodes() if sel.matches(n)]
        if len(found) <= sel.index:
            have = f"{len(found)} match" + ("" if len(found) == 1 else "es")
            raise DeviceError(
                f"no evdev pointing device {sel.describe()} ({have}); 'trackballd devices' "
                "lists them"
            )
        return found[sel.index].path

    def open(self) -> None:
        if self.dev is not None:
            return
        path = self._resolve()
        try:
            dev = self._opener(path)
        except PermissionError:
            hint = ""
            node = next(
                (n for n in self._nodes() if os.path.realpath(n.path) == os.path.realpath(path)),
                None,
            )
            if node is not None:
                hint = f"; a udev rule grants it: {udev_rule_line(node)}"
            raise DeviceError(
                f"permission denied on {path}: add your user to the 'input' group or install "
                f"a uaccess rule (docs/devices.md){hint}"
            ) from None
        except FileNotFoundError:
            raise DeviceError(f"{path}: no such device node") from None
        except OSError as e:
            raise DeviceError(f"cannot open {path}: {e.strerror or e}") from None
        try:
            caps = self.caps = caps_from_device(dev)
            if caps.kind == KIND_NONE:
                raise UnsupportedDevice(
                    f"{path} ({caps.name}) is not a pointing device (no REL_X/REL_Y, ABS_X/ABS_Y "
                    "or 6 axes)"
                )
            try:
                ioctl_int(dev.fd, EVIOCSCLOCKID, CLOCK_MONOTONIC)
            except OSError as e:  # a kernel before 3.4: realtime stamps, so stamp on read
                log.info("%s: EVIOCSCLOCKID: %s; readings stamped when read", path, e.strerror)
                self._restamp = True
            if self.grab:
                try:
                    dev.grab()
                except OSError as e:
                    if e.errno == errno.EBUSY:
                        raise DeviceError(
                            f"{path} is grabbed by another program (spacenavd? a remapper?); "
                            "stop it, or open without ?grab=1"
                        ) from None
                    raise DeviceError(f"cannot grab {path}: {e.strerror}") from None
                self.grabbed = True
            decoder = EvdevDecoder(
                caps,
                device_id=self.device_id,
                state=self._kernel_state,
                single_touch=self.single_touch,
            )
            self.dev = dev
            decoder.set_state(self._kernel_state())
        except BaseException:
            self.dev = self.caps = None
            dev.close()  # closing the fd also ends a grab
            self.grabbed = False
            raise
        self.decoder = decoder
        self._info = DeviceInfo(
            self.device_id,
            caps.name,
            "contacts" if decoder.yields_contacts else caps.kind,
            vid=caps.vid,
            pid=caps.pid,
            path=path,
            url=self.url,
        )
        log.info(
            "%s: opened %s (%s, %s)%s",
            self.device_id,
            path,
            caps.name,
            caps.summary(),
            ", grabbed" if self.grabbed else "",
        )

    def _kernel_state(self) -> KernelState:
        dev = self.dev
        if dev is None:
            return KernelState()
        caps = self.caps
        axes = caps.absinfo if caps is not None else {}
        try:
            keys = frozenset(int(k) for k in dev.active_keys())
            ab = {c: int(dev.absinfo(c)[0]) for c in axes}
        except OSError as e:
            raise DeviceLost(f"{self.device_id}: {e.strerror or e}") from None
        slots: dict[int, tuple[int, ...]] = {}
        if caps is not None and caps.mt_protocol == "B":
            n = min(MAX_SLOTS, max(1, caps.absinfo[C.ABS_MT_SLOT].maximum + 1))
            try:
                for a in MT_AXES:
                    if a in axes:
                        slots[a] = read_mt_slots(dev.fd, a, n)
            except OSError as e:  # not fatal: the decoder drops the contacts until they move
                log.info("%s: EVIOCGMTSLOTS: %s; contacts resync as they move", self.device_id, e)
                slots = {}
        return KernelState(keys, ab, slots)

    def read(self, timeout_s: float) -> list[Reading]:
        dev, decoder = self.dev, self.decoder
        if dev is None or decoder is None:
            raise DeviceError(f"{self.device_id}: read() before open()")
        try:
            ready, _, _ = select.select([dev.fd], [], [], max(0.0, timeout_s))
        except (OSError, ValueError) as e:
            raise DeviceLost(f"{self.device_id}: {e}") from None
        if not ready:
            return []
        out: list[Reading] = []
        sink = self.raw_sink
        try:
            now = time.monotonic_ns() if self._restamp else 0
            # python-evdev reads 64 events a call: drain what is pending (a fast device
            # must not fall behind, PySpaceMouse #57), up to MAX_READS calls
            for _ in range(MAX_READS):
                for ev in dev.read():
                    t_ns = now or ev.sec * 1_000_000_000 + ev.usec * 1000
                    if sink is not None:
                        sink(t_ns, RAW_EVENT.pack(ev.type, ev.code, ev.value))
                    for r in decoder.feed(ev.type, ev.code, ev.value, t_ns):
                        self._seq += 1
                        out.append(replace(r, seq=self._seq))
        except BlockingIOError:
            pass
        except OSError as e:
            if e.errno in (errno.ENODEV, errno.EIO, errno.EBADF):
                raise DeviceLost(f"{self.device_id}: {e.strerror or e} (unplugged?)") from None
            raise DeviceLost(f"{self.device_id}: read failed: {e.strerror or e}") from None
        return out

    def close(self) -> None:
        dev, self.dev = self.dev, None
        if dev is None:
            return
        if self.grabbed:
            try:
                dev.ungrab()
            except OSError as e:  # unplugged: the kernel dropped the grab with the device
                log.debug("%s: ungrab: %s", self.device_id, e)
            self.grabbed = False
        try:
            dev.close()
        except OSError as e:
            log.debug("%s: close: %s", self.device_id, e)

    def __enter__(self) -> EvdevDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def device_from_url(parsed: DeviceURL, device_id: str, **kw: Any) -> EvdevDevice:
    """The `urls.open_url` hook for evdev:// URLs (built, not yet opened)."""
    sel, grab = parse_evdev_url(parsed)
    mt = url_flag("evdev", "multitouch", dict(parsed.options).get("multitouch", "1"))
    return EvdevDevice(sel, device_id, grab=grab, single_touch=not mt, url=parsed.raw, **kw)


__all__ = [
    "EVIOCGRAB",
    "EvdevDevice",
    "EvdevSelector",
    "caps_from_device",
    "device_from_url",
    "ioctl_int",
    "parse_evdev_url",
]
