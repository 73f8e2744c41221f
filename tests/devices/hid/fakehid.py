"""A stand-in for the `hidraw` module (hidapi's Linux backend) at the hardware boundary.

Every method the fake implements has the real `hidraw.device`'s signature
(test_fake_has_the_real_signatures checks it with inspect.signature).

These machines have no HID devices and no /dev/uhid, so this fake plays the
part of the kernel + hidapi: it enumerates devices (one dict per top-level
collection, as hidapi's Linux backend does), opens them by path, hands out the
report descriptor, and serves the input reports of real hid-recorder files.
Reads truncate to `max_length` like hidraw, return [] when nothing is pending,
honour set_nonblocking, and raise OSError after `unplug()` like hidapi does
when the node goes away.
"""

from __future__ import annotations

import os
import select
import threading
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from trackballd.devices.formats.hidrecorder import parse_hid_recording

DATA = Path(__file__).resolve().parents[2] / "data" / "hid"


@dataclass
class FakeDevice:
    path: str
    vid: int
    pid: int
    descriptor: bytes
    reports: list[bytes]
    usages: list[tuple[int, int]]
    product: str = "Fake"
    manufacturer: str = "Maker"
    serial: str = ""
    interface: int = 0
    descriptor_via_hidapi: bool = True
    openable: bool = True
    pending: deque[bytes] = field(default_factory=deque)
    plugged: bool = True
    reads: list[int] = field(default_factory=list)  # max_length of each read call
    arrived: threading.Event = field(default_factory=threading.Event)

    def queue_all(self) -> None:
        self.pending.extend(self.reports)


def from_recording(rel: str, path: str, usages: list[tuple[int, int]], **kw: object) -> FakeDevice:
    text = (DATA / rel).read_text()
    rec = parse_hid_recording(text, rel)
    d = rec.device
    return FakeDevice(
        path=path,
        vid=d.vid,
        pid=d.pid,
        descriptor=d.descriptor,
        reports=[e.data for e in d.events],
        usages=usages,
        **{"product": d.name, **kw},  # type: ignore[arg-type]
    )


class FakeApi:
    """Module-like: `enumerate()` and `device()`, as `import hidraw` provides."""

    def __init__(self, devices: list[FakeDevice]) -> None:
        self.devices = devices
        self.opened: list[str] = []

    def enumerate(self, vendor_id: int = 0, product_id: int = 0) -> list[dict[str, object]]:
        out: list[dict[str, object]] = []
        for d in self.devices:
            if not d.plugged:
                continue
            for page, usage in d.usages:
                out.append(
                    {
                        "path": d.path.encode(),
                        "vendor_id": d.vid,
                        "product_id": d.pid,
                        "serial_number": d.serial,
                        "release_number": 0x100,
                        "manufacturer_string": d.manufacturer,
                        "product_string": d.product,
                        "usage_page": page,
                        "usage": usage,
                        "interface_number": d.interface,
                    }
                )
        return out

    def device(self) -> FakeHandle:
        return FakeHandle(self)

    def get(self, path: str) -> FakeDevice:
        return next(d for d in self.devices if d.path == path)


class FakeHandle:
    def __init__(self, api: FakeApi) -> None:
        self.api = api
        self.dev: FakeDevice | None = None
        self.nonblocking = False

    def open_path(self, path: bytes) -> None:
        p = path.decode()
        for d in self.api.devices:
            if d.path == p and d.plugged:
                if not d.openable:
                    raise OSError("open failed")
                self.dev = d
                self.api.opened.append(p)
                return
        raise OSError("open failed")

    def set_nonblocking(self, v: int) -> int:
        self.nonblocking = bool(v)
        return 0

    def get_report_descriptor(self) -> list[int]:
        if self.dev is None:
            raise ValueError("not open")
        if not self.dev.descriptor_via_hidapi:
            raise OSError("get_report_descriptor failed")
        return list(self.dev.descriptor[:4096])  # HID_API_MAX_REPORT_DESCRIPTOR_SIZE

    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        d = self.dev
        if d is None:
            raise ValueError("not open")
        d.reads.append(max_length)
        if not d.plugged:
            raise OSError("read error")
        if not d.pending:
            if not self.nonblocking and timeout_ms == 0:
                raise AssertionError("a blocking read with nothing pending would hang")
            if timeout_ms > 0:
                d.arrived.wait(timeout_ms / 1000)  # hid_read_timeout waits for data
                d.arrived.clear()
            if not d.pending:
                return []
        return list(d.pending.popleft()[:max_length])

    def close(self) -> None:
        self.dev = None


class FakeClock:
    """Injectable clock: sleep() advances time and never blocks."""

    def __init__(self, on_sleep=None) -> None:
        self.t = 1_000_000_000
        self.sleeps: list[float] = []
        self.on_sleep = on_sleep

    def monotonic_ns(self) -> int:
        self.t += 1000
        return self.t

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.t += int(seconds * 1e9)
        if self.on_sleep is not None:
            self.on_sleep(len(self.sleeps))


class FifoHandle(FakeHandle):
    """A handle on a real FIFO standing in for a hidraw node: the backend finds its fd in
    /proc/self/fd and polls it, as it does hidapi's fd on a real node. One write of a
    report is one read."""

    def __init__(self, api: FakeApi) -> None:
        super().__init__(api)
        self.fd: int | None = None

    def open_path(self, path: bytes) -> None:
        super().open_path(path)
        self.fd = os.open(path.decode(), os.O_RDWR | os.O_NONBLOCK)

    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        if self.fd is None:
            raise ValueError("not open")
        if timeout_ms > 0:
            select.select([self.fd], [], [], timeout_ms / 1000)
        try:
            return list(os.read(self.fd, max_length))
        except BlockingIOError:
            return []

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
        super().close()


class FifoApi(FakeApi):
    def device(self) -> FakeHandle:
        return FifoHandle(self)
