"""A device faster than its reader: hidraw's per-open-file buffer, measured.

drivers/hid/hidraw.c keeps HIDRAW_BUFFER_SIZE = 64 slots per open file as a ring with
one slot always free, and when the ring is full it drops the NEW report (the older
ones stay). So up to 63 reports wait for a reader losslessly; past that, motion is
lost before we can see it. These tests send numbered reports through uhid while
nobody reads, then read, and check exactly which ones the kernel kept.
"""

from __future__ import annotations

import os
import select

import pytest

from trackballd.devices.hid import backend as B
from trackballd.devices.urls import parse_device_url

# Report 1 of a mouse with a 16-bit vendor counter after the motion: the counter numbers
# the reports, so a gap shows exactly which ones were dropped.
DESC = bytes.fromhex(
    "05010902a10185010901a100050919012903150025019503750181029501750581030501"
    "093009311581257f750895028106c0"  # end of the pointer collection
    "0600ff0901150027ffff0000751095018102c0"  # vendor 16-bit counter, end of application
)


def numbered(i: int) -> bytes:
    return bytes([0x01, 0x00, 0x01, 0x00]) + i.to_bytes(2, "little")  # dx = +1 each


def drain(fd: int) -> list[int]:
    got = []
    while select.select([fd], [], [], 0.2)[0]:
        data = os.read(fd, 64)
        got.append(int.from_bytes(data[4:6], "little"))
    return got


@pytest.mark.parametrize("burst", [50, 63, 64, 200])
def test_hidraw_keeps_the_oldest_63_reports(make_uhid, burst: int) -> None:
    dev = make_uhid(DESC, vid=0x1209, pid=0x0063)
    nodes = dev.create()
    fd = os.open(nodes.hidraw[0], os.O_RDONLY | os.O_NONBLOCK)
    try:
        for i in range(burst):
            dev.send(numbered(i))
        got = drain(fd)
    finally:
        os.close(fd)
    assert got == list(range(min(burst, 63))), (burst, got[:3], got[-3:], len(got))


def test_backend_loses_nothing_the_kernel_delivered(make_uhid) -> None:
    """Bursts of up to 63 between reads: every count arrives, summed, in the readings."""
    dev = make_uhid(DESC, vid=0x1209, pid=0x0064)
    dev.create()
    url = "hid://1209:0064"
    sent = 0
    with B.device_from_url(parse_device_url(url), url) as hd:
        moved = 0
        for burst in (1, 10, 63, 40, 63):
            for _ in range(burst):
                dev.send(numbered(sent))
                sent += 1
            want = hd.reports + burst
            for _ in range(100):
                moved += sum(r.dx for r in hd.read(0.2))
                if hd.reports >= want:
                    break
        assert hd.reports == sent
    assert moved == sent
