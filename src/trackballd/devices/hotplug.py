"""Hotplug events: wake a waiting reconnect when the kernel adds a device node.

`ReconnectingSource` (devices/base.py) waits on a `HotplugWatcher` instead of polling
with backoff: an `add` of a node in a subsystem the device lives in (`hidraw` for hid://,
`input` for evdev://) makes the reopen happen at once.

Two event sources, chosen by `open_watcher`:

- udev (`pyudev.Monitor`, source "udev"), when udevd runs (`/run/udev/control` exists,
  the check libudev itself makes): events come after udev's rules ran, so the node's
  permissions (`TAG+="uaccess"`) and `/dev/input/by-id` links are already in place.
  pyudev is pure Python over libudev through ctypes.
- the kernel's own uevents on a `NETLINK_KOBJECT_UEVENT` socket (multicast group 1,
  readable without privileges), when there is no udevd (containers, initramfs, the
  kernel test tier's guest) or no libudev. devtmpfs creates the node before the kernel
  sends its `add` (drivers/base/core.c: device_add), so the node is there to open.
  Only messages from the kernel (netlink sender pid 0) are believed: any process may
  send to the group's address otherwise.

`parse_uevent` is the sans-I/O part: bytes of one kernel message in, a `Uevent` out.
A message that overflowed the socket (`ENOBUFS`) is reported as `DROPPED`: something
happened, the waiter should look.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import select
import socket
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol

log = logging.getLogger(__name__)

NETLINK_KOBJECT_UEVENT = 15
KERNEL_GROUP = 1  # the kernel's uevents; libudev's "udev" group is 2
UDEV_CONTROL = "/run/udev/control"
RCVBUF = 1 << 20  # a burst of plugs must not overflow before the waiter reads


@dataclass(frozen=True, slots=True)
class Uevent:
    """One kernel uevent: what happened to which device node."""

    action: str  # add, remove, change, bind, unbind, ...
    devpath: str  # /devices/... under /sys
    subsystem: str
    devname: str = ""  # the node under /dev (hidraw0, input/event3), "" for none
    seqnum: int = 0

    def describe(self) -> str:
        return f"{self.action} {self.devname or self.devpath} ({self.subsystem})"


NODE_PREFIX = {"input": "input/event"}
"""The nodes worth waking for, where a subsystem has several kinds: evdev reads
/dev/input/eventN, not the mouseN / jsN nodes the same device also gets (first)."""

DROPPED = Uevent("dropped", "", "", "")
"""Stands for events the socket lost (ENOBUFS): one of them may have been ours."""


def parse_uevent(data: bytes) -> Uevent | None:
    """A kernel uevent message ("ACTION@DEVPATH\\0KEY=VALUE\\0..."), or None for anything
    else (libudev's own format, which starts "libudev\\0", or garbage)."""
    if data.startswith(b"libudev\0"):
        return None
    parts = data.split(b"\0")
    head = parts[0]
    if b"@" not in head:
        return None
    env: dict[str, str] = {}
    for p in parts[1:]:
        k, eq, v = p.partition(b"=")
        if eq:
            env[k.decode("ascii", "replace")] = v.decode("utf-8", "replace")
    action, devpath = env.get("ACTION"), env.get("DEVPATH")
    if not action or not devpath or head.decode("utf-8", "replace") != f"{action}@{devpath}":
        return None
    seq = env.get("SEQNUM", "")
    return Uevent(
        action, devpath, env.get("SUBSYSTEM", ""), env.get("DEVNAME", ""),
        int(seq) if seq.isdigit() else 0,
    )  # fmt: skip


class EventSource(Protocol):
    """Where uevents come from: a readable fd and a non-blocking drain."""

    name: str

    def fileno(self) -> int: ...
    def receive(self) -> list[Uevent]: ...
    def close(self) -> None: ...


class KernelUevents:
    """The kernel's uevent netlink socket (no udevd needed)."""

    name = "kernel uevents"

    def __init__(self) -> None:
        s = socket.socket(
            socket.AF_NETLINK,
            socket.SOCK_DGRAM | socket.SOCK_NONBLOCK | socket.SOCK_CLOEXEC,
            NETLINK_KOBJECT_UEVENT,
        )
        try:
            with contextlib.suppress(OSError):  # else the default, ~200 kB: hundreds
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
            s.bind((0, KERNEL_GROUP))  # port 0: the kernel picks a unique one
        except BaseException:
            s.close()
            raise
        self._sock = s
        self.skipped = 0  # messages that were not kernel uevents

    def fileno(self) -> int:
        return self._sock.fileno()

    def receive(self) -> list[Uevent]:
        out: list[Uevent] = []
        while True:
            try:
                data, addr = self._sock.recvfrom(16384)
            except BlockingIOError:
                return out
            except OSError as e:
                if e.errno == errno.ENOBUFS:
                    out.append(DROPPED)
                    continue
                raise
            ev = parse_uevent(data) if addr[0] == 0 else None
            if ev is None:
                self.skipped += 1
                log.debug("hotplug: skipped a netlink message of %d bytes", len(data))
            else:
                out.append(ev)

    def close(self) -> None:
        self._sock.close()


class UdevMonitor:
    """pyudev's monitor on udevd's events (after rules), filtered to `subsystems`."""

    name = "udev"

    def __init__(self, subsystems: Iterable[str], *, source: str = "udev") -> None:
        import pyudev

        self.name = "udev" if source == "udev" else f"udev ({source})"
        self._mon: Any = pyudev.Monitor.from_netlink(pyudev.Context(), source=source)
        for sub in subsystems:
            self._mon.filter_by(sub)
        self._mon.start()

    def fileno(self) -> int:
        return int(self._mon.fileno())

    def receive(self) -> list[Uevent]:
        out: list[Uevent] = []
        while True:
            try:
                dev = self._mon.poll(timeout=0)
            except OSError as e:  # pyudev raises ENOBUFS from udev_monitor_receive_device
                if e.errno == errno.ENOBUFS:
                    out.append(DROPPED)
                    continue
                raise
            if dev is None:
                return out
            out.append(
                Uevent(
                    str(dev.action or ""),
                    str(dev.device_path),
                    str(dev.subsystem or ""),
                    # libudev gives the absolute /dev path; the kernel, one relative to /dev
                    str(dev.device_node or "").removeprefix("/dev/"),
                    int(dev.sequence_number or 0),
                )
            )

    def close(self) -> None:
        self._mon = None  # pyudev closes the monitor's socket when it is collected


class HotplugWatcher:
    """Waits for an `add` of a device node in one of `subsystems`; `wake()` ends a wait."""

    def __init__(self, source: EventSource, subsystems: Iterable[str]) -> None:
        self.source = source
        self.subsystems = frozenset(subsystems)
        self._r, self._w = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
        self.events = 0  # matching add events seen

    @property
    def name(self) -> str:
        return self.source.name

    def matches(self, ev: Uevent) -> bool:
        # A node only: "input" also announces the inputN parent, which has none.
        if ev is DROPPED:
            return True
        if ev.action != "add" or ev.subsystem not in self.subsystems or not ev.devname:
            return False
        return ev.devname.startswith(NODE_PREFIX.get(ev.subsystem, ""))

    def wait(self, timeout_s: float) -> list[Uevent]:
        """The matching events that came within `timeout_s`: all pending ones are read, so
        a burst wakes once; [] on timeout or `wake()`."""
        try:
            src = self.source.fileno()
            ready, _, _ = select.select([src, self._r], [], [], max(0.0, timeout_s))
        except InterruptedError:  # PEP 475 retries; this is for a signal handler raising
            return []
        hits: list[Uevent] = []
        if src in ready:
            for ev in self.source.receive():
                log.debug("hotplug: %s", ev.describe())
                if self.matches(ev):
                    hits.append(ev)
                    self.events += 1
        if self._r in ready:
            with contextlib.suppress(BlockingIOError):
                os.read(self._r, 64)
        return hits

    def wake(self) -> None:
        with contextlib.suppress(OSError):  # full (a wake is pending anyway) or closed
            os.write(self._w, b"x")

    def close(self) -> None:
        self.source.close()
        for fd in (self._r, self._w):
            with contextlib.suppress(OSError):
                os.close(fd)


def udev_running() -> bool:
    return os.path.exists(UDEV_CONTROL)


def open_watcher(subsystems: Iterable[str]) -> HotplugWatcher | None:
    """A watcher on udev's events when udevd runs, else on the kernel's; None when
    neither can be had (not Linux, a sandbox without netlink): then callers poll."""
    subs = tuple(subsystems)
    if not subs:
        return None
    src: EventSource | None = None
    if udev_running():
        try:
            src = UdevMonitor(subs)
        except Exception as e:  # ImportError, no libudev (ImportError/OSError), ...
            log.debug("hotplug: no udev monitor (%s); using kernel uevents", e)
    if src is None:
        try:
            src = KernelUevents()
        except (OSError, AttributeError) as e:  # AttributeError: no AF_NETLINK here
            log.debug("hotplug: no uevent socket (%s); polling", e)
            return None
    return HotplugWatcher(src, subs)
