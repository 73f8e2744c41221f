"""The hidapi lock (devices/hid/backend.py): what one device's waiting read costs another.

hidapi is not thread-safe (libusb/hidapi#583), so every call holds HIDAPI_LOCK. The
question is what a read that waits does to the other devices' calls. Device A waits in
`HidDevice.read(1.0)` on an idle node; device B's thread then enumerates (a cheap call),
and we time how long B's call takes, for:

* poll-fd: the hidraw path. A's node is a real FIFO; the backend finds its fd in
  /proc/self/fd and polls it outside the lock, as with hidapi's fd on /dev/hidrawN.
* slices: no pollable fd (the libusb backend): A waits in READ_SLICE_MS slices under the lock.
* held: the naive alternative, A holding the lock for its whole hid_read_timeout.

Also the idle cost of the slice loop (lock round trips per second of an idle device),
and the lock's own cost per acquire/release beside a plain threading.Lock.
"""

from __future__ import annotations

import os
import select
import statistics
import tempfile
import threading
import time
from typing import Any

from bench.common import fmt_us, median_time, table
from trackballd.devices.hid import backend as B

DESC = bytes.fromhex(
    "05010902a1010901a100050919012903150025019503750181029501750581030501093009311581257f750895028106c0c0"
)


class _Dev:
    def __init__(self, path: str, fifo: bool) -> None:
        self.path, self.fifo, self.reads = path, fifo, 0


class _Handle:
    def __init__(self, api: _Api) -> None:
        self.api, self.fd = api, -1

    def open_path(self, path: bytes) -> None:
        if self.api.dev.fifo:
            self.fd = os.open(path.decode(), os.O_RDWR | os.O_NONBLOCK)

    def set_nonblocking(self, v: int) -> int:
        return 0

    def get_report_descriptor(self) -> list[int]:
        return list(DESC)

    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        self.api.dev.reads += 1
        if self.fd >= 0:
            if timeout_ms:
                select.select([self.fd], [], [], timeout_ms / 1000)
            try:
                return list(os.read(self.fd, max_length))
            except BlockingIOError:
                return []
        if timeout_ms:
            self.api.wake.wait(timeout_ms / 1000)
        return []

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)


class _Api:
    def __init__(self, dev: _Dev) -> None:
        self.dev, self.wake = dev, threading.Event()

    def enumerate(self, vendor_id: int = 0, product_id: int = 0) -> list[dict[str, Any]]:
        return [
            {
                "path": self.dev.path.encode(),
                "vendor_id": 1,
                "product_id": 2,
                "usage_page": 1,
                "usage": 2,
                "interface_number": 0,
            }
        ]

    def device(self) -> _Handle:
        return _Handle(self)


def _other_call_latency(mode: str, tries: int = 15) -> tuple[float, float]:
    """Median and worst seconds of B's enumerate while A waits."""
    tmp = tempfile.mkdtemp()
    node = os.path.join(tmp, "hidraw0")
    os.mkfifo(node)
    dev = _Dev(node, fifo=mode == "poll-fd")
    api = _Api(dev)
    d = B.HidDevice(B.Selector(path=node), "a", api=api)  # type: ignore[arg-type]
    d.open()
    assert (d._fd is not None) == (mode == "poll-fd")
    took = []
    for _ in range(tries):
        stop = threading.Event()

        def wait_a(stop: threading.Event = stop) -> None:
            while not stop.is_set():
                if mode == "held":
                    with B.HIDAPI_LOCK:
                        d._handle.read(64, 1000)  # type: ignore[union-attr]
                else:
                    d.read(1.0)

        t = threading.Thread(target=wait_a)
        t.start()
        time.sleep(0.05)  # A is waiting
        t0 = time.perf_counter()
        B.enumerate_devices(api)  # type: ignore[arg-type]
        took.append(time.perf_counter() - t0)
        stop.set()
        api.wake.set()
        if mode == "poll-fd":
            os.write(d._handle.fd, b"\x00\x00\x00\x00")  # type: ignore[union-attr]
        t.join()
        api.wake.clear()
        while d.read(0.0):
            pass
    d.close()
    os.unlink(node)
    os.rmdir(tmp)
    return statistics.median(took), max(took)


def _idle_slices_per_s() -> float:
    dev = _Dev("1-2:1.0", fifo=False)
    api = _Api(dev)
    d = B.HidDevice(B.Selector(path=dev.path), "a", api=api)  # type: ignore[arg-type]
    d.open()
    n0, t0 = dev.reads, time.perf_counter()
    d.read(1.0)
    rate = (dev.reads - n0) / (time.perf_counter() - t0)
    d.close()
    return rate


def run() -> str:
    rows = []
    for mode in ("poll-fd", "slices", "held"):
        med, worst = _other_call_latency(mode, tries=5 if mode == "held" else 15)
        rows.append((mode, fmt_us(med), fmt_us(worst)))
    fair = median_time(lambda: B.HIDAPI_LOCK.__enter__() or B.HIDAPI_LOCK.__exit__(), number=20000)
    plain = threading.Lock()
    base = median_time(lambda: plain.acquire() and plain.release(), number=20000)
    return "\n\n".join(
        [
            "Another device's enumerate() while device A waits in read(1.0) on an idle node:",
            table(["A waits by", "B's call, median", "worst"], rows),
            f"Idle slice loop (no pollable fd): {_idle_slices_per_s():.0f} lock round trips/s "
            f"(READ_SLICE_MS = {B.READ_SLICE_MS}); the poll-fd path makes none while idle.",
            table(
                ["lock", "acquire+release"],
                [("HIDAPI_LOCK (FIFO ticket)", fmt_us(fair)), ("threading.Lock", fmt_us(base))],
            ),
        ]
    )
