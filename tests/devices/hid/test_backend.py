"""The hidapi backend, driven through a fake `hid` module that replays real devices' reports."""

from __future__ import annotations

import struct
import threading

import pytest

from trackballd.devices.base import Backoff, ReconnectingSource
from trackballd.devices.hid import backend as B
from trackballd.devices.readings import DeviceStatus, MultiAxis, RelativeMotion, Status
from trackballd.devices.urls import open_url, parse_device_url
from trackballd.errors import DeviceError, DeviceLost, UnsupportedDevice

from .fakehid import FakeApi, FakeClock, FakeDevice, from_recording

MOUSE_USAGES = [(0x01, 0x02)]


def anton(path="/dev/hidraw3", **kw) -> FakeDevice:
    # hidapi lists one entry per top-level collection: keyboard, system control,
    # consumer, mouse, touch screen, configuration.
    usages = [(1, 7), (1, 0x80), (0x0C, 1), (1, 2), (0x0D, 4), (0x0D, 0x0E)]
    return from_recording("recordings/anton_touchpad_1130_3101.hid", path, usages, **kw)


def g502(path="/dev/hidraw9") -> FakeDevice:
    usages = [(1, 6), (0x0C, 1), (1, 0x80), (0xFF00, 1), (0xFF00, 2)]
    return from_recording("descriptors/logitech_g502_hero_kbd_iface_046d_c08b.rdesc", path, usages)


def penpartner(path="/dev/hidraw5") -> FakeDevice:
    return from_recording("recordings/wacom_penpartner_056a_0061.hid", path, [(1, 2), (0x0D, 1)])


def spacemouse(path="/dev/hidraw7", serial="") -> FakeDevice:
    d = from_recording(
        "spacemouse/3dconnexion_split_layout_abs_synthesized.rdesc", path, [(1, 8)], serial=serial
    )
    return d


def anton_oracle(reports):
    """Sum of X, Y and the buttons of Anton report 5 (buttons, X, Y, wheel int8)."""
    xs = [struct.unpack("<Bbbb", r[1:5]) for r in reports]
    return sum(x for _, x, _, _ in xs), sum(y for _, _, y, _ in xs)


def test_enumerate_lists_pointing_devices_once_per_path():
    api = FakeApi([anton(), g502(), spacemouse()])
    entries = B.enumerate_devices(api)
    assert [(e.path, e.vidpid) for e in entries] == [
        ("/dev/hidraw3", "1130:3101"),
        ("/dev/hidraw7", "256f:c635"),
    ]
    assert entries[0].usages[:2] == ((1, 7), (1, 0x80)) and entries[0].is_mouse
    assert len(B.enumerate_devices(api, pointing_only=False)) == 3


def test_open_by_vid_pid_drains_and_sums_all_pending_reports():
    dev = anton()
    api = FakeApi([dev])
    d = B.device_from_url(parse_device_url("hid://1130:3101"), "anton", api=api, clock=FakeClock())
    d.open()
    assert (
        d.info.name == "Maker Anton Touch Pad" and d.info.kind == "contacts"
    )  # its readings are Contacts
    assert d.descriptor_source == "hidapi"
    dev.queue_all()  # a slow reader: all 124 reports are waiting
    out = d.read(0.1)
    assert not dev.pending  # drained in one call
    assert all(isinstance(r, RelativeMotion) for r in out)
    assert (sum(r.dx for r in out), sum(r.dy for r in out)) == anton_oracle(dev.reports)
    assert len(out) < len(dev.reports)  # coalesced
    assert [r.seq for r in out] == list(range(1, len(out) + 1))
    assert {r.device_id for r in out} == {"anton"}
    assert d.read(0.01) == []
    # Every read asks for at least the largest report (PySpaceMouse #6).
    assert min(dev.reads) >= d.decoder.descriptor.max_input_size
    d.close()
    d.close()  # idempotent


def test_button_changes_survive_coalescing():
    dev = from_recording(
        "recordings/contour_rollermouse_red_0b33_1004.doubleclick.hid", "/dev/hidraw1", MOUSE_USAGES
    )
    api = FakeApi([dev])
    with B.device_from_url(parse_device_url("hid:///dev/hidraw1"), "rm", api=api) as d:
        dev.queue_all()
        out = d.read(0)
    # press, release, press, release: each transition kept (header: 1 0 1 0 0 0)
    assert [r.buttons for r in out] == [0, 1, 0, 1, 0]


def test_open_by_path_serial_index_and_profile():
    a = spacemouse("/dev/hidraw7", serial="AAA")
    b = spacemouse("/dev/hidraw8", serial="BBB")
    api = FakeApi([a, b, anton()])

    def opened(url):
        d = B.device_from_url(parse_device_url(url), url, api=api)
        d.open()
        path = d.info.path
        d.close()
        return path

    assert opened("hid://256f:c635:BBB") == "/dev/hidraw8"
    assert opened("hid://256f:c635") == "/dev/hidraw7"
    assert opened("hid://256f:c635?index=1") == "/dev/hidraw8"
    assert opened("hid://quirks/spacemouse-compact?index=1") == "/dev/hidraw8"
    assert opened("hid://profile/spacemouse-compact?index=1") == "/dev/hidraw8"  # old name
    assert opened("hid://path/dev/hidraw3") == "/dev/hidraw3"
    assert opened("hid:///dev/hidraw3") == "/dev/hidraw3"
    with pytest.raises(DeviceError, match="only 2"):
        opened("hid://256f:c635?index=2")
    with pytest.raises(DeviceError, match="no HID device 256f:c635:CCC"):
        opened("hid://256f:c635:CCC")
    entries = B.enumerate_devices(api)
    assert [B.entry_url(e, entries) for e in entries] == [
        "hid://1130:3101",
        "hid://256f:c635:AAA",
        "hid://256f:c635:BBB",
    ]


def test_open_url_goes_through_the_url_registry(monkeypatch):
    api = FakeApi([anton()])
    monkeypatch.setattr(B, "load_hidapi", lambda backend="hidraw": api)
    d = open_url("hid://1130:3101")
    assert isinstance(d, B.HidDevice) and d.info.device_id == "hid://1130:3101"
    d.open()
    assert d.info.url == "hid://1130:3101"
    d.close()


@pytest.mark.parametrize(
    ("url", "msg"),
    [
        ("hid://1130:3101?speed=2", "unknown hid:// option"),
        ("hid://xyz:3101", "bad vendor id"),
        ("hid://1130", "want hid://VID:PID"),
        ("hid://1130:3101?index=a", "index="),
        ("hid://quirks/nothing", "unknown HID quirks"),
        ("hid://profile/nothing", "unknown HID quirks"),
        ("hid://1130:3101?partial=maybe", "partial="),
        ("hid://1130:3101/extra", "unexpected path"),
    ],
)
def test_bad_urls_are_rejected_clearly(url, msg):
    with pytest.raises(DeviceError, match=msg):
        B.device_from_url(parse_device_url(url), url, api=FakeApi([]))


def test_several_devices_at_once_keep_their_ids():
    a, m = anton(), spacemouse()
    api = FakeApi([a, m])
    da = B.device_from_url(parse_device_url("hid://1130:3101"), "left", api=api)
    dm = B.device_from_url(parse_device_url("hid://256f:c635"), "right", api=api)
    da.open()
    dm.open()
    a.queue_all()
    m.pending.extend(bytes.fromhex(s) for s in ("01 12 00 00 00 f8 00", "02 20 00 00 00 17 00"))
    ra, rm = da.read(0), dm.read(0)
    assert {r.device_id for r in ra} == {"left"} and {r.device_id for r in rm} == {"right"}
    (last,) = rm  # absolute displacement: coalesced to the newest, merged state
    assert isinstance(last, MultiAxis) and (last.tx, last.tz, last.rx, last.rz) == (18, 248, 32, 23)
    da.close()
    dm.close()


def test_unplug_lost_reconnect_connected():
    dev = anton()
    api = FakeApi([dev])
    clock = FakeClock()
    holder: dict[str, ReconnectingSource] = {}

    def on_sleep(n):
        # The device comes back after three failed attempts; stop after reconnecting.
        if n == 3:
            dev.plugged = True
        if n > 20:
            holder["src"].stop()

    clock.on_sleep = on_sleep
    src = ReconnectingSource(
        B.factory_for("hid://1130:3101", "tb0", api=api, clock=clock),
        "tb0",
        backoff=Backoff(0.05, 1.0),
        clock=clock,
        read_timeout_s=0,
    )
    holder["src"] = src
    it = src.readings()
    (first,) = next(it)
    assert isinstance(first, DeviceStatus) and first.status is Status.CONNECTED
    dev.pending.extend(dev.reports[:10])
    moved = next(it)
    assert sum(r.dy for r in moved) == anton_oracle(dev.reports[:10])[1]
    dev.plugged = False  # unplug: the next read fails
    (lost,) = next(it)
    assert lost.status is Status.LOST and lost.device_id == "tb0"
    assert "unplugged" in lost.detail
    (back,) = next(it)
    assert back.status is Status.CONNECTED and src.reconnects == 1
    assert clock.sleeps == [0.05, 0.1, 0.2]  # backoff while it was away
    dev.pending.extend(dev.reports[10:20])
    again = next(it)
    assert {r.device_id for r in again} == {"tb0"}
    src.stop()


def test_read_after_unplug_raises_device_lost():
    dev = anton()
    d = B.HidDevice(B.Selector(vid=0x1130, pid=0x3101), "x", api=FakeApi([dev]))
    d.open()
    dev.plugged = False
    with pytest.raises(DeviceLost, match="read failed"):
        d.read(0)
    d.close()


def test_descriptor_from_sysfs_then_boot_fallback(tmp_path):
    dev = anton(descriptor_via_hidapi=False)
    node = tmp_path / "hidraw3" / "device"
    node.mkdir(parents=True)
    (node / "report_descriptor").write_bytes(dev.descriptor)
    api = FakeApi([dev])
    d = B.HidDevice(B.Selector(path="/dev/hidraw3"), "s", api=api, sysfs_root=str(tmp_path))
    d.open()
    assert d.descriptor_source == "sysfs" and d.info.kind == "contacts"
    d.close()
    # No descriptor anywhere: even a mouse is refused (it is in report protocol) ...
    sel = B.Selector(path="/dev/hidraw3")
    with pytest.raises(UnsupportedDevice, match="boot=1"):
        B.HidDevice(sel, "s", api=api, sysfs_root=str(tmp_path / "no")).open()
    # ... unless ?boot=1 says it sends the boot layout.
    d = B.HidDevice(sel, "s", api=api, sysfs_root=str(tmp_path / "no"), boot=True)
    d.open()
    assert d.descriptor_source == "boot"
    dev.pending.append(bytes([0b1, 3, 0xFD]))
    (r,) = d.read(0)
    assert (r.buttons, r.dx, r.dy) == (1, 3, -3)
    d.close()
    dev.usages = [(0x0D, 4)]  # not a mouse: refuse rather than misread
    with pytest.raises(UnsupportedDevice, match="boot=1"):
        B.HidDevice(B.Selector(path="/dev/hidraw3"), "s", api=api, sysfs_root="/nonexistent").open()


def test_unsupported_and_non_pointer_devices():
    api = FakeApi([penpartner(), g502()])
    with pytest.raises(UnsupportedDevice, match=r"WACOM FT-0203.*vendor page 0xff00.*partial=1"):
        B.device_from_url(parse_device_url("hid://056a:0061"), "w", api=api).open()
    d = B.device_from_url(parse_device_url("hid://056a:0061?partial=1"), "w", api=api)
    d.open()
    assert d.info.kind == "relative"
    d.close()
    with pytest.raises(UnsupportedDevice, match="no pointer"):
        B.device_from_url(parse_device_url("hid:///dev/hidraw9"), "k", api=api).open()
    assert api.opened.count("/dev/hidraw9") == 1  # opened, found wanting, closed


def test_open_failure_names_the_udev_rule(monkeypatch, tmp_path):
    node = tmp_path / "hidraw4"
    node.write_bytes(b"")
    dev = anton(path=str(node), openable=False)
    # As root every node is accessible; pretend to be a user without the udev rule.
    monkeypatch.setattr(B.os, "access", lambda p, m: False)
    with pytest.raises(DeviceError, match=r"permission denied on .*root:root 0600.*udev-rules"):
        B.HidDevice(B.Selector(path=str(node)), "p", api=FakeApi([dev])).open()


def test_access_problem_messages(monkeypatch):
    assert (
        B.access_problem("/dev/hidraw-does-not-exist")
        == "/dev/hidraw-does-not-exist does not exist"
    )
    assert B.access_problem("1-2:1.0") == ""  # libusb-style paths: nothing to check
    monkeypatch.setattr(B.os, "access", lambda p, m: False)
    monkeypatch.setattr(B.os.path, "exists", lambda p: True)
    assert "70-trackballd.rules" in B.access_problem("/dev/hidraw0")


def test_inspect_devices_reports_kind_fields_and_access():
    api = FakeApi([anton(), penpartner(), spacemouse()])
    api.devices[1].openable = False
    found = {i.entry.vidpid: i for i in B.inspect_devices(api, sysfs_root="/nonexistent")}
    a = found["1130:3101"]
    assert a.openable and a.classification.kind == "absolute" and a.descriptor_source == "hidapi"
    assert "Tip Switch" in a.classification.fields()
    w = found["056a:0061"]
    assert not w.openable and w.classification is None and w.descriptor_source == ""
    assert found["256f:c635"].classification.label == "6-DOF"


def test_real_hidapi_module_enumerates_without_devices():
    hid = B.load_hidapi()  # the real hidapi package, as a user has it
    assert B.enumerate_devices(hid) == [] or all(e.path for e in B.enumerate_devices(hid))


def test_reader_thread_stops_promptly():
    dev = anton()
    api = FakeApi([dev])
    src = ReconnectingSource(
        B.factory_for("hid://1130:3101", "t", api=api), "t", read_timeout_s=0.01
    )
    got = threading.Event()

    def run():
        for batch in src.readings():
            if batch:
                got.set()

    t = threading.Thread(target=run)
    t.start()
    assert got.wait(5)
    src.stop()
    t.join(5)
    assert not t.is_alive()


def test_quirks_is_the_url_word_and_profile_still_reads(caplog):
    """One "profile" namespace: the configuration's [profiles] tables. A device's decoding
    fixes are its quirks in URLs; the old ?profile= spelling still works, with a warning."""
    B._warned_renames.clear()
    api = FakeApi([spacemouse("/dev/hidraw7")])
    for url in ("hid://256f:c635?quirks=none", "hid://256f:c635?profile=none"):
        d = B.device_from_url(parse_device_url(url), url, api=api)
        assert d._profile_opt == "none"
    assert "?profile= is now ?quirks=" in caplog.text
    with pytest.raises(DeviceError, match="unknown HID quirks 'trackball'"):
        B.device_from_url(parse_device_url("hid://256f:c635?quirks=trackball"), "x", api=api)


def test_goes_away_sees_a_node_unlinked_while_it_waits(tmp_path) -> None:
    """`_goes_away` is the wait of an open whose descriptor could not be read: a node
    that loses its last link (as devtmpfs unlinks a gone device's) ends it with True;
    one that stays ends it with False when the time is up; no fd has nothing to ask."""
    import os

    from trackballd.devices.hid import backend as B

    node = tmp_path / "hidraw9"
    node.write_bytes(b"")
    fd = os.open(node, os.O_RDONLY)
    try:
        assert B._goes_away(fd, within=0.05) is False
        threading.Timer(0.1, node.unlink).start()
        assert B._goes_away(fd, within=5.0) is True
    finally:
        os.close(fd)
    assert B._goes_away(None, within=5.0) is False


def test_the_fd_of_a_node_unlinked_after_its_open_is_still_found(tmp_path) -> None:
    """`_fds_on` finds the fd hidapi opened by its /proc link; when the device goes
    between the open and that look, devtmpfs has unlinked the node and the link reads
    "PATH (deleted)" (the kernel tier's hotplug burst caught the fd lost so, and with it
    the means to tell an unplug from an unreadable descriptor)."""
    import os

    from trackballd.devices.hid import backend as B

    node = tmp_path / "hidraw9"
    node.write_bytes(b"")
    before = B._fds_on(str(node))
    fd = os.open(node, os.O_RDONLY)
    try:
        node.unlink()
        after = B._fds_on(str(node))
        assert before is not None and after is not None
        assert after - before == {fd}
        assert B._goes_away(fd, within=0.0) is True
    finally:
        os.close(fd)
