"""hid-core → hidraw → hidapi's hidraw module → our backend, on a real kernel.

Every report descriptor in tests/data/hid becomes a virtual device through /dev/uhid,
all at once (several devices at a time is the normal case). What the kernel makes of
each is compared with what our offline code says of the same bytes.
"""

from __future__ import annotations

import json
import os

import pytest

from trackballd.cli.main import main
from trackballd.devices.hid import backend as B
from trackballd.devices.urls import parse_device_url
from trackballd.errors import DeviceError, UnsupportedDevice

from .conftest import DataFile, data_files, special_drivers, uhid_for
from .uhid import BUS_BLUETOOTH, BUS_I2C, Nodes, UhidDevice, create_many

FILES = data_files("descriptors", "recordings", "spacemouse")


@pytest.fixture(scope="module")
def coldplug() -> dict[str, tuple[DataFile, UhidDevice, Nodes | None]]:
    devs = [uhid_for(f) for f in FILES]
    try:
        nodes = create_many(devs)
        yield {f.id: (f, d, n) for f, d, n in zip(FILES, devs, nodes, strict=True)}
    finally:
        for d in devs:
            d.destroy()


def offline_kind(f: DataFile, vid: int, pid: int) -> str:
    entry = B.HidEntry(path="", vid=vid, pid=pid)
    return B._classify_bytes(f.device.descriptor, entry).kind


def test_every_descriptor_gets_a_driver_and_a_hidraw_node(coldplug) -> None:
    drivers = {}
    for f, dev, nodes in coldplug.values():
        assert nodes is not None, f"{f.id}: no driver bound ({dev.nodes()})"
        drivers[f.id] = nodes.driver
    print("drivers:", drivers)
    # The kernel's own drivers take what they claim: hid-multitouch the touchpads (by
    # descriptor group), wacom the Wacom tablets; everything else is hid-generic.
    assert drivers["elan_i2c_touchpad_04f3_3052.rdesc"] == "hid-multitouch"
    assert drivers["wacom_intuos_s_ctl4100_056a_0374.rdesc"] == "wacom"


def test_devices_lists_each_with_its_kind_and_opens(coldplug, capsys) -> None:
    """`trackballd devices --all --json`, the command a user runs, on the real nodes.
    In-process (the CLI's `main`): a new interpreter costs ~15 s under TCG and proves
    nothing about the listing; test_evdev.py runs the real command as a subprocess."""
    capsys.readouterr()
    assert main(["devices", "--all", "--json"]) == 0
    out = capsys.readouterr().out
    listed = {d["path"]: d for d in map(json.loads, out.splitlines())}
    checked = 0
    for f, _dev, nodes in coldplug.values():
        if nodes is None:
            continue
        (node,) = nodes.hidraw
        assert node in listed, f"{f.id}: {node} not listed by trackballd devices"
        got = listed[node]
        assert (got["vid"], got["pid"]) == (f"{_dev.vid:04x}", f"{_dev.pid:04x}")
        assert got["kind"] == offline_kind(f, _dev.vid, _dev.pid), f"{f.id}: {got}"
        assert got["can_open"], f"{f.id}: {got['problem']}"
        assert got["descriptor"] == "hidapi", f"{f.id}: descriptor from {got['descriptor']}"
        checked += 1
        # The printed URL names this very node, however many share its VID:PID.
        url = got["url"]
        dev = B.device_from_url(parse_device_url(url), url)
        if got["kind"] in ("none", "unsupported"):
            continue
        try:
            dev.open()
            assert dev.entry is not None and dev.entry.path == node, (url, dev.entry)
        finally:
            dev.close()
    assert checked == len(FILES)


def test_descriptor_read_through_hidapi_is_byte_exact(coldplug) -> None:
    api = B.load_hidapi()
    for f, _dev, nodes in coldplug.values():
        if nodes is None:
            continue
        h = api.device()
        h.open_path(nodes.hidraw[0].encode())
        try:
            assert B.handle_descriptor(h) == f.device.descriptor, f.id
        finally:
            h.close()
        assert B.sysfs_descriptor(nodes.hidraw[0]) == f.device.descriptor, f.id


@pytest.mark.parametrize("bus", [BUS_BLUETOOTH, BUS_I2C], ids=["bluetooth", "i2c"])
def test_bluetooth_and_i2c_devices_work_like_usb(make_uhid, bus: int) -> None:
    (f,) = [f for f in FILES if f.id.startswith("logitech_m90_")]
    # Its own VID:PID: the coldplugged USB M90 is still there (index order is tested apart).
    dev = make_uhid(f.device.descriptor, vid=0x1209, pid=0xB000 + bus, bus=bus)
    nodes = dev.create()
    url = f"hid://1209:{0xB000 + bus:04x}"
    hd = B.device_from_url(parse_device_url(url), url)
    with hd:
        assert hd.entry is not None and hd.entry.path == nodes.hidraw[0]
        dev.send(bytes([0x00, 0x05, 0xFB, 0x00]))  # M90: buttons, X=5, Y=-5, wheel
        got = []
        for _ in range(20):
            got += hd.read(0.5)
            if got:
                break
    assert [(r.dx, r.dy) for r in got] == [(5, -5)], got


@pytest.mark.parametrize("size", [4095, 4096])
def test_four_kilobyte_descriptor(make_uhid, size: int) -> None:
    """HID_MAX_DESCRIPTOR_SIZE: a descriptor of up to 4096 bytes is read whole and decoded.

    Measured here: hidraw's HIDIOCGRDESC refuses a length above 4095
    (drivers/hid/hidraw.c: `len > HID_MAX_DESCRIPTOR_SIZE - 1` gives -EINVAL), so hidapi
    cannot read a descriptor of exactly 4096 bytes; the sysfs copy has it whole."""
    mouse = bytes.fromhex(
        "05010902a10185010901a100050919012903150025019503750181029501750581030501"
        "093009311581257f750895028106c0c0"
    )
    # A vendor collection of feature-report usages fills the rest: 4096 bytes in all.
    body = bytearray(mouse + bytes.fromhex("0600ff0901a1018502150026ff0075089501"))
    while size - len(body) - 1 >= 4:
        body += bytes.fromhex("0901b102")  # Usage 1, Feature (Data,Var,Abs)
    body += {0: b"", 1: b"\xb0", 2: b"\x09\x01", 3: b"\x26\xff\x00"}[size - len(body) - 1]
    desc = bytes(body + b"\xc0")
    assert len(desc) == size
    dev = make_uhid(desc, vid=0x1209, pid=size)
    nodes = dev.create()
    url = f"hid://1209:{size:04x}"
    with B.device_from_url(parse_device_url(url), url) as hd:
        assert hd.decoder is not None
        assert hd.descriptor_source == ("hidapi" if size < 4096 else "sysfs")
        assert B.sysfs_descriptor(nodes.hidraw[0]) == desc
        dev.send(bytes([0x01, 0x01, 0x03, 0xFD]))  # report 1: left button, X=3, Y=-3
        got = []
        for _ in range(20):
            got += hd.read(0.5)
            if got:
                break
    assert [(r.buttons, r.dx, r.dy) for r in got] == [(1, 3, -3)], got
    assert os.path.exists(nodes.hidraw[0])


def test_special_driver_is_loaded_from_the_modalias(make_uhid) -> None:
    """An A4Tech WOP-35 (09da:0006) is hid-a4tech's, loaded from its modalias as udev
    would; our backend reads it through that driver's hidraw node."""
    (f,) = [f for f in FILES if f.id.startswith("a4tech_mouse_")]
    dev = make_uhid(f.device.descriptor, vid=0x09DA, pid=0x0006)
    nodes = dev.create()
    assert nodes.driver == "a4tech", nodes
    assert special_drivers(3, 0x09DA, 0x0006) == ["hid_a4tech"]
    with B.device_from_url(parse_device_url("hid://09da:0006"), "a4") as hd:
        assert hd.entry is not None and hd.entry.path == nodes.hidraw[0]


def test_a_device_unplugged_while_it_opens_is_retried_not_refused(make_uhid, monkeypatch) -> None:
    """A mouse pulled out between the open of its node and the read of its descriptor
    (test_hotplug's burst of plugs caught that once, and the daemon gave the device up for
    good) fails that open as any unplug does, to be retried, not as a device whose
    descriptor cannot be read. The unplug is timed here by running it just before the
    real hidapi reads the descriptor; the failure that follows is the kernel's own."""
    (m90,) = [f for f in FILES if f.id.startswith("logitech_m90_")]
    # its own vid:pid: this module's other tests keep a real M90 (046d:c05a) plugged in
    dev = make_uhid(m90.device.descriptor, vid=0x1209, pid=0x0DE1, name="trackballd unplug")
    nodes = dev.create()
    fd = os.open(nodes.hidraw[0], os.O_RDWR)
    try:
        assert not B._unplugged(fd)  # a live device answers
        real = B.handle_descriptor

        def unplug_first(handle: object) -> bytes | None:
            dev.destroy()
            return real(handle)

        monkeypatch.setattr(B, "handle_descriptor", unplug_first)
        hd = B.device_from_url(parse_device_url("hid://1209:0de1"), "m90")
        with pytest.raises(DeviceError, match="unplugged while opening") as got:
            hd.open()
        assert not isinstance(got.value, UnsupportedDevice)
        assert B._unplugged(fd)  # and the node we still hold says so too
    finally:
        os.close(fd)


def test_an_open_in_the_middle_of_an_unplug_waits_for_the_device_to_go(
    make_uhid, monkeypatch
) -> None:
    """A device being destroyed loses its input nodes and sysfs before its hidraw node;
    an open landing in between reads no descriptor from either while the hidraw fd still
    answers (the kernel tier's hotplug burst did that). The open waits to see the device
    go and fails as an unplug, to be retried. The reads are made to fail as they do in
    that window; the destroy and the ENODEV that ends the wait are the kernel's."""
    import threading

    (m90,) = [f for f in FILES if f.id.startswith("logitech_m90_")]
    dev = make_uhid(m90.device.descriptor, vid=0x1209, pid=0x0DE2, name="trackballd unplug 2")
    dev.create()
    timer = threading.Timer(0.3, dev.destroy)

    def unreadable(*_args: object) -> None:
        if not timer.is_alive():
            timer.start()  # the device is still there now, and goes in 0.3 s
        return None

    monkeypatch.setattr(B, "handle_descriptor", unreadable)
    monkeypatch.setattr(B, "sysfs_descriptor", unreadable)
    hd = B.device_from_url(parse_device_url("hid://1209:0de2"), "m90")
    try:
        with pytest.raises(DeviceError, match="unplugged while opening") as got:
            hd.open()
        assert not isinstance(got.value, UnsupportedDevice)
    finally:
        timer.join()


def test_a_descriptor_unreadable_once_is_read_again_on_a_device_that_stays(
    make_uhid, monkeypatch
) -> None:
    """The other way out of that wait: the device is still there, so its descriptor is
    read once more (here the real read), and the open goes on."""
    (m90,) = [f for f in FILES if f.id.startswith("logitech_m90_")]
    dev = make_uhid(m90.device.descriptor, vid=0x1209, pid=0x0DE3, name="trackballd stays")
    dev.create()
    real, calls = B.handle_descriptor, []

    def fails_once(handle: object) -> bytes | None:
        calls.append(1)
        return None if len(calls) == 1 else real(handle)

    monkeypatch.setattr(B, "handle_descriptor", fails_once)
    monkeypatch.setattr(B, "sysfs_descriptor", lambda *a: None)
    monkeypatch.setattr(B, "UNPLUG_SETTLE_S", 0.2)
    with B.device_from_url(parse_device_url("hid://1209:0de3"), "m90") as hd:
        assert hd.decoder is not None and hd.descriptor_source == "hidapi"
        assert len(calls) == 2
