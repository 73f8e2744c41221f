"""The kernel tier: tests that run inside a QEMU guest on the distribution's kernel.

`make test-kernel` boots the guest (scripts/kernel_vm.py) and runs `pytest tests/kernel`
there; on the host (no /dev/uhid) every test here is skipped with that reason, so the
ordinary `make test` stays fast. Virtual HID devices come from /dev/uhid
(tests/kernel/uhid.py); the kernel's hid-core gives them hidraw and evdev nodes.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

from trackballd.devices.formats.hidrecorder import HidRecordingDevice, parse_hid_recording

from .uhid import BUS_USB, UhidDevice, resolve_modalias

IN_GUEST = os.environ.get("TRACKBALLD_KERNEL_GUEST") == "1" and os.path.exists("/dev/uhid")
DATA = Path(__file__).resolve().parent.parent / "data" / "hid"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if IN_GUEST:
        return
    skip = pytest.mark.skip(reason="kernel tier: runs inside the QEMU guest (make test-kernel)")
    here = Path(__file__).resolve().parent
    for item in items:
        if here in Path(str(item.fspath)).resolve().parents:
            item.add_marker(skip)


@dataclass(frozen=True)
class DataFile:
    path: Path
    device: HidRecordingDevice

    @property
    def id(self) -> str:
        return self.path.name


def data_files(*subdirs: str, suffixes: tuple[str, ...] = (".rdesc", ".hid")) -> list[DataFile]:
    """Every hid-recorder file with a report descriptor under tests/data/hid/<subdirs>."""
    return [f for sub in subdirs for f in _data_files(sub, suffixes)]


@cache  # most test files want these at collection: parse each one once (Python is slow here)
def _data_files(sub: str, suffixes: tuple[str, ...]) -> tuple[DataFile, ...]:
    out = []
    for p in sorted((DATA / sub).glob("*")):
        if p.suffix not in suffixes:
            continue
        rec = parse_hid_recording(p.read_text(encoding="utf-8"), str(p))
        for dev in rec.devices:
            if dev.descriptor:
                out.append(DataFile(p, dev))
                break
    return tuple(out)


# Kernel drivers that refuse a uhid device: hid-uclogic and hid-lg check hid_is_usb()
# (-EINVAL, seen here: "uclogic: probe ... failed with error -22"), hid-logitech-hidpp
# waits ~35 s for HID++ answers and then gives up ("Device not connected"). Once such a
# driver is loaded, hid-generic leaves the device alone too, so it gets no hidraw node.
# On real USB / Bluetooth hardware they bind; here the descriptor is tested under a
# VID:PID that no special driver claims (pid.codes' test vendor), see `kernel_ids`.
REFUSE_UHID = frozenset({"hid_uclogic", "hid_logitech", "hid_logitech_hidpp"})
TEST_VID = 0x1209


def special_drivers(bus: int, vid: int, pid: int) -> list[str]:
    """The modules other than hid-generic that udev would load for these ids."""
    alias = f"hid:b{bus:04X}g0001v{vid:08X}p{pid:08X}"
    return [m for m in resolve_modalias(alias) if m != "hid_generic"]


def kernel_ids(f: DataFile) -> tuple[int, int]:
    """The VID:PID to create `f`'s device with (its own unless its driver refuses uhid)."""
    d = f.device
    vid, pid = d.vid or 0x1234, d.pid or 0x5678
    if REFUSE_UHID & set(special_drivers(d.bus or BUS_USB, vid, pid)):
        return TEST_VID, 0xA000 + (zlib.crc32(f.id.encode()) & 0xFFF)
    return vid, pid


def uhid_for(f: DataFile, **kw: object) -> UhidDevice:
    d = f.device
    vid, pid = kernel_ids(f)
    return UhidDevice(
        d.descriptor,
        name=(d.name or f.path.stem)[:120],
        vid=vid,
        pid=pid,
        bus=d.bus or BUS_USB,
        **kw,  # type: ignore[arg-type]
    )


@pytest.fixture
def make_uhid() -> Iterator[Callable[..., UhidDevice]]:
    """Virtual devices destroyed when the test ends."""
    made: list[UhidDevice] = []

    def make(*args: object, **kw: object) -> UhidDevice:
        if args and isinstance(args[0], DataFile):
            dev = uhid_for(args[0], **kw)
        else:
            dev = UhidDevice(*args, **kw)  # type: ignore[arg-type]
        made.append(dev)
        return dev

    yield make
    for d in made:
        d.destroy()
