"""Inside the kernel-tier guest: reports per second through hidraw, ours beside bare os.read.

A forked writer sends numbered 6-byte mouse reports through /dev/uhid as fast as it can;
the reader takes them from the device's hidraw node, first with a bare `os.read` loop,
then through trackballd's `hid://` backend (hidapi's hidraw module, decode, coalesce),
then bare again, on the same device in the same run. What the reader misses was dropped
by hidraw's 64-slot buffer, so "kept" is the share of sent reports a reader saw.
Run by `python -m bench kernel` (bench/bench_kernel.py); TCG makes every figure slow, so
only the ratio says anything.
"""

from __future__ import annotations

import os
import select
import signal
import statistics
import sys
import time

from tests.kernel.test_overflow import DESC, numbered
from tests.kernel.uhid import UhidDevice

from trackballd.devices.hid import backend as B
from trackballd.devices.urls import parse_device_url

SECONDS = 3.0


def writer(dev: UhidDevice) -> int:
    pid = os.fork()
    if pid == 0:
        i = 0
        try:
            while True:
                dev.send(numbered(i & 0xFFFF))
                i += 1
        finally:
            os._exit(0)
    return pid


def bare(node: str) -> tuple[int, int]:
    fd = os.open(node, os.O_RDONLY)
    n = first = last = -1
    try:
        end = time.monotonic() + SECONDS
        n = 0
        while time.monotonic() < end:
            if not select.select([fd], [], [], 0.5)[0]:
                continue
            data = os.read(fd, 64)
            seq = int.from_bytes(data[4:6], "little")
            first = seq if first < 0 else first
            last = seq
            n += 1
    finally:
        os.close(fd)
    return n, (last - first) % 65536 + 1


def ours(node: str) -> tuple[int, int]:
    url = f"hid://{node}"
    dev = B.device_from_url(parse_device_url(url), "bench")
    moved = 0
    with dev:
        end = time.monotonic() + SECONDS
        while time.monotonic() < end:
            moved += sum(r.dx for r in dev.read(0.5))
        return dev.reports, 0


def main() -> int:
    dev = UhidDevice(DESC, vid=0x1209, pid=0x0B00)
    nodes = dev.create()
    node = nodes.hidraw[0]
    rows = []
    for name, fn in (("bare os.read", bare), ("trackballd hid://", ours), ("bare os.read", bare)):
        pid = writer(dev)
        try:
            t0 = time.monotonic()
            got, span = fn(node)
            took = time.monotonic() - t0
        finally:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        rows.append((name, got / took, got / span if span else float("nan")))
    dev.destroy()
    bare_rate = statistics.median([r[1] for r in rows if r[0].startswith("bare")])
    print("| reader | reports/s read | ratio to bare | kept of sent (bare only) |")
    print("|---|---|---|---|")
    for name, rate, kept in rows:
        k = f"{kept:.0%}" if kept == kept else "-"
        print(f"| {name} | {rate:,.0f} | {rate / bare_rate:.2f}x | {k} |")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
