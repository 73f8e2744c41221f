"""The backend against what a real Linux machine has: hidapi's two modules, the real
signatures, the hidraw ordering, sysfs for hid-logitech-dj children, and one lock for
every hidapi call."""

from __future__ import annotations

import fnmatch
import importlib
import inspect
import logging
import os
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path
from unittest import mock

import pytest

from trackballd.devices.hid import backend as B
from trackballd.devices.readings import RelativeMotion
from trackballd.devices.urls import parse_device_url
from trackballd.errors import DeviceError, UnsupportedDevice

from .fakehid import DATA, FakeApi, FakeClock, FakeHandle, FifoApi, from_recording

hidraw = pytest.importorskip("hidraw")
MOUSE = [(0x01, 0x02)]


def m105(path: str, **kw) -> object:
    return from_recording(
        "descriptors/logitech_m105_usb_optical_mouse_046d_c077.rdesc", path, MOUSE, **kw
    )


def anton(path: str, **kw):
    return from_recording("recordings/anton_touchpad_1130_3101.hid", path, MOUSE, **kw)


def hid_device(url: str, api, **kw) -> B.HidDevice:
    return B.device_from_url(parse_device_url(url), url, api=api, clock=FakeClock(), **kw)


# -- 1. the backend -------------------------------------------------------------


@pytest.mark.skipif(not B.LINUX, reason="the hidraw module is Linux-only")
def test_the_default_backend_is_hidapis_hidraw_module_and_libusb_is_the_other():
    assert B.load_hidapi().__name__ == "hidraw"
    assert B.load_hidapi("libusb").__name__ == "hid"
    assert B.HidDevice(B.Selector(vid=1, pid=2), "x").backend == "hidraw"
    # Why hidraw: the `hid` module of the wheel is hidapi's libusb backend.
    if shutil.which("ldd"):
        so = lambda m: importlib.import_module(m).__file__  # noqa: E731
        assert "libusb" in subprocess.run(["ldd", so("hid")], capture_output=True, text=True).stdout
        assert (
            "libusb"
            not in subprocess.run(["ldd", so("hidraw")], capture_output=True, text=True).stdout
        )


def test_a_missing_module_is_named_in_the_error(monkeypatch):
    # None in sys.modules makes `import` raise ImportError, as a broken wheel would.
    monkeypatch.setitem(sys.modules, "hidraw", None)
    monkeypatch.setitem(sys.modules, "hid", None)
    with pytest.raises(DeviceError, match=r"hidapi's hidraw backend \(Python module 'hidraw'"):
        B.load_hidapi("hidraw")
    with pytest.raises(DeviceError, match=r"libusb backend \(Python module 'hid'"):
        B.load_hidapi("libusb")
    with pytest.raises(DeviceError, match="unknown HID backend 'usb'"):
        B.load_hidapi("usb")


def test_backend_option_and_the_url_that_keeps_it():
    api = FakeApi([m105("1-2:1.0")])
    d = hid_device("hid://046d:c077?backend=libusb", api)
    assert d.backend == "libusb" and d.report_buffer == 30
    d.open()
    assert d.entry.backend == "libusb"
    d.close()
    [i] = B.inspect_devices(api, backend="libusb")
    assert i.url == "hid://046d:c077?backend=libusb"
    assert B.udev_rule_line(i.entry) == (
        'SUBSYSTEM=="usb", ENV{DEVTYPE}=="usb_device", ATTR{idVendor}=="046d", '
        'ATTR{idProduct}=="c077", TAG+="uaccess"'
    )
    with pytest.raises(DeviceError, match="backend='usb'"):
        hid_device("hid://046d:c077?backend=usb", api)


# -- 2. the real signatures -------------------------------------------------------


def _params(f):
    return [(p.name, p.default, p.kind) for p in inspect.signature(f).parameters.values()]


def test_the_fake_has_the_real_modules_signatures():
    for name, f in vars(FakeHandle).items():
        if name.startswith("_") or not callable(f):
            continue
        real = getattr(hidraw.device, name)
        assert _params(f) == _params(real), name
    assert _params(FakeApi.enumerate)[1:] == _params(hidraw.enumerate)


def test_the_descriptor_is_asked_for_as_cython_hidapi_takes_it():
    h = mock.create_autospec(hidraw.device, instance=True)
    h.get_report_descriptor.return_value = [0x05, 0x01, 0x09, 0x02]
    assert B.handle_descriptor(h) == b"\x05\x01\x09\x02"
    h.get_report_descriptor.side_effect = OSError("read error")
    assert B.handle_descriptor(h) is None


# -- 3. no descriptor: no boot layout unless asked --------------------------------


def test_without_a_descriptor_the_boot_layout_needs_boot_1(tmp_path):
    api = FakeApi([m105("/dev/hidraw0", descriptor_via_hidapi=False)])
    d = hid_device("hid://046d:c077", api, sysfs_root=str(tmp_path))
    with pytest.raises(
        UnsupportedDevice, match=r"report protocol \(HID 1.11 section 7.2.6\).*\?boot=1"
    ):
        d.open()
    d = hid_device("hid://046d:c077?boot=1", api, sysfs_root=str(tmp_path))
    d.open()
    assert d.descriptor_source == "boot"
    d.close()


# -- 6. several nodes of one device -------------------------------------------------


def test_index_follows_interface_then_the_numeric_minor():
    api = FakeApi(
        [
            m105("/dev/hidraw10", interface=0, product="ten"),
            m105("/dev/hidraw9", interface=0, product="nine"),
            m105("/dev/hidraw2", interface=1, product="two"),
        ]
    )
    order = [e.path for e in B.enumerate_devices(api)]
    assert order == ["/dev/hidraw9", "/dev/hidraw10", "/dev/hidraw2"]
    for url, path in [
        ("hid://046d:c077", "/dev/hidraw9"),
        ("hid://046d:c077?index=1", "/dev/hidraw10"),
        ("hid://046d:c077?index=2", "/dev/hidraw2"),
        ("hid://046d:c077?interface=1", "/dev/hidraw2"),
        ("hid://046d:c077?interface=0&index=1", "/dev/hidraw10"),
    ]:
        d = hid_device(url, api)
        d.open()
        assert d.entry.path == path, url
        d.close()
    urls = {i.entry.path: i.url for i in B.inspect_devices(api)}
    assert urls["/dev/hidraw2"] == "hid://046d:c077?interface=1"
    assert urls["/dev/hidraw10"] == "hid://046d:c077?index=1"
    with pytest.raises(DeviceError, match=r"interface=.x.: want 0, 1, 2"):
        hid_device("hid://046d:c077?interface=x", api)


# -- 11. printed URLs and udev lines ------------------------------------------------


@pytest.mark.parametrize("serial", ["A/B", "x#1", "what?", "100%", "plain", "a b:c"])
def test_serial_numbers_round_trip_through_the_printed_url(serial):
    api = FakeApi([m105("/dev/hidraw0", serial=serial), m105("/dev/hidraw1", serial="other")])
    url = next(i.url for i in B.inspect_devices(api) if i.entry.serial == serial)
    assert not any(c in url.split("://", 1)[1] for c in "/#?") or url.startswith("hid://046d:c077:")
    d = hid_device(url, api)
    d.open()
    assert d.entry.serial == serial and d.entry.path == "/dev/hidraw0"
    d.close()


def _matches(rule: str, devpath: str) -> bool:
    """udev's DEVPATH match: fnmatch without FNM_PATHNAME (`*` crosses '/')."""
    pattern = rule.split('DEVPATH=="', 1)[1].split('"', 1)[0]
    return fnmatch.fnmatchcase(devpath, pattern)


RECEIVER = "/devices/pci0000:00/0000:00:14.0/usb1/1-2"
RX_MOUSE = f"{RECEIVER}/1-2:1.1/0003:046D:C52B.0002/hidraw/hidraw1"
RX_KBD = f"{RECEIVER}/1-2:1.0/0003:046D:C52B.0001/hidraw/hidraw0"
RX_DJ = f"{RECEIVER}/1-2:1.2/0003:046D:C52B.0003"
M570 = f"{RX_DJ}/0003:046D:1028.0004/hidraw/hidraw5"
PAIRED_KBD = f"{RX_DJ}/0003:046D:4075.0005/hidraw/hidraw6"


def test_printed_udev_lines_grant_the_pointer_node_and_not_the_keyboards():
    rx = B.HidEntry(path="/dev/hidraw1", vid=0x046D, pid=0xC52B, interface=1, usages=tuple(MOUSE))
    line = B.udev_rule_line(rx)
    assert _matches(line, RX_MOUSE)
    assert not _matches(line, RX_KBD) and not _matches(line, PAIRED_KBD)
    child = B.HidEntry(path="/dev/hidraw5", vid=0x046D, pid=0x1028, interface=2, parent="046d:c52b")
    line = B.udev_rule_line(child)
    assert _matches(line, M570) and not _matches(line, PAIRED_KBD)
    bt = B.HidEntry(path="/dev/hidraw3", vid=0x046D, pid=0xB034)
    assert _matches(
        B.udev_rule_line(bt), "/devices/virtual/misc/uhid/0005:046D:B034.0007/hidraw/hidraw3"
    )


def test_the_rule_file_is_the_generated_one_and_grants_only_pointers():
    rules = (DATA.parents[2] / B.UDEV_RULE_PATH).read_text()
    assert rules == B.udev_rules_text()
    from trackballd.devices.hid.profiles import BUILTIN_PROFILES

    body = [ln for ln in rules.splitlines() if ln.startswith('SUBSYSTEM=="hidraw", DEVPATH')]
    for vid, pid in {i for p in BUILTIN_PROFILES if p.axes != "flags" for i in p.ids}:  # 3D mice
        assert any(
            _matches(ln, f"/x/1-1:1.0/0003:{vid:04X}:{pid:04X}.0001/hidraw/hidraw0") for ln in body
        )
    assert any(_matches(ln, M570) for ln in body)
    assert not any(_matches(ln, p) for ln in body for p in (PAIRED_KBD, RX_KBD))
    assert "KERNELS==" not in "\n".join(body)
    # every GOTO has its LABEL, and the examples sit after theirs (where added lines run)
    gotos = set(re.findall(r'GOTO="(\w+)"', rules))
    assert gotos <= set(re.findall(r'LABEL="(\w+)"', rules))
    assert rules.index('LABEL="trackballd_libusb"') < rules.index("ATTR{idVendor}")
    assert rules.index('LABEL="trackballd_serial"') < rules.index("ENV{ID_SERIAL}")


# -- 11. hid-logitech-dj children ------------------------------------------------------


def fake_sysfs(root: Path, nodes: dict[str, tuple[str, str]]) -> str:
    """/sys/class/hidraw/<node>/device -> a HID device dir (devpath, HID_NAME)."""
    cls = root / "class" / "hidraw"
    cls.mkdir(parents=True)
    for node, (devpath, name) in nodes.items():
        hid_dir = root / devpath.lstrip("/").rsplit("/hidraw/", 1)[0]
        hid_dir.mkdir(parents=True, exist_ok=True)
        (hid_dir / "uevent").write_text(f"DRIVER=hid-generic\nHID_NAME={name}\n")
        (cls / node).mkdir()
        (cls / node / "device").symlink_to(hid_dir)
    return str(cls)


def test_a_receiver_opens_its_paired_pointer_and_lists_it(tmp_path, caplog):
    sysfs = fake_sysfs(
        tmp_path,
        {"hidraw1": (RX_MOUSE, "Logitech USB Receiver"), "hidraw5": (M570, "Logitech M570")},
    )
    receiver = m105("/dev/hidraw1", interface=1, product="USB Receiver", manufacturer="Logitech")
    receiver.vid, receiver.pid = 0x046D, 0xC52B
    child = from_recording(
        "descriptors/logitech_m570_trackball_unifying_046d_1028.rdesc",
        "/dev/hidraw5",
        MOUSE,
        interface=2,
        product="USB Receiver",  # hidapi takes the USB device's strings: the receiver's
        manufacturer="Logitech",
    )
    child.reports = [bytes([0x02, 0, 0, 0x05, 0x30, 0x00, 0, 0])]  # report 2: X=5, Y=3
    api = FakeApi([receiver, child])
    with caplog.at_level(logging.INFO, logger=B.__name__):
        d = hid_device("hid://046d:c52b", api, sysfs_root=sysfs)
        d.open()
    assert d.entry.path == "/dev/hidraw5" and d.info.name == "Logitech M570"
    assert "hid-logitech-dj" in caplog.text and "/dev/hidraw5" in caplog.text
    child.queue_all()
    [r] = d.read(0.1)
    assert isinstance(r, RelativeMotion) and (r.dx, r.dy) == (5, 3)
    d.close()
    found = {i.entry.path: i for i in B.inspect_devices(api, sysfs_root=sysfs)}
    assert found["/dev/hidraw5"].entry.parent == "046d:c52b"
    assert found["/dev/hidraw5"].url == "hid://046d:1028"
    assert "/dev/hidraw5" in found["/dev/hidraw1"].note


# -- 4. one lock for every hidapi call, and waits that do not hold it ---------------------


class RecordingApi(FakeApi):
    """Counts how many threads are inside hidapi at once; enumerate() blocks until told."""

    def __init__(self, devices):
        super().__init__(devices)
        self.inside = 0
        self.most = 0
        self.entered = threading.Event()
        self.release = threading.Event()
        self._m = threading.Lock()

    def _in(self):
        with self._m:
            self.inside += 1
            self.most = max(self.most, self.inside)

    def _out(self):
        with self._m:
            self.inside -= 1

    def enumerate(self, vendor_id=0, product_id=0):
        self._in()
        try:
            if not self.entered.is_set():
                self.entered.set()
                self.release.wait(5)
            return super().enumerate(vendor_id, product_id)
        finally:
            self._out()


def test_no_two_threads_are_inside_hidapi_at_once():
    api = RecordingApi([m105("/dev/hidraw0")])
    first = threading.Thread(target=B.enumerate_devices, args=(api,))
    first.start()
    assert api.entered.wait(5)
    second_done = threading.Event()

    def second():
        d = hid_device("hid://046d:c077", api)
        d.open()
        d.close()
        second_done.set()

    t = threading.Thread(target=second)
    t.start()
    # With the lock the second thread's enumeration waits for the first one to leave.
    assert not second_done.wait(0.3)
    api.release.set()
    first.join(5)
    t.join(5)
    assert second_done.is_set() and api.most == 1


@pytest.mark.parametrize("fifo", [True, False], ids=["poll-fd", "slices"])
def test_a_waiting_read_lets_other_devices_use_hidapi(tmp_path, monkeypatch, fifo):
    node = tmp_path / "hidraw0"
    os.mkfifo(node)
    dev = anton(str(node))
    api = (FifoApi if fifo else FakeApi)([dev])
    d = hid_device(f"hid://path/{node}", api)
    d.open()
    assert (d._fd is not None) == fifo  # the fifo's fd was found in /proc/self/fd
    waiting = threading.Event()
    if fifo:
        real_poll = B.select.poll

        class Poll:
            def __init__(self):
                self.p = real_poll()

            def register(self, *a):
                self.p.register(*a)

            def poll(self, ms):
                waiting.set()
                return self.p.poll(ms)

        monkeypatch.setattr(B.select, "poll", Poll)
    else:
        real_read = FakeHandle.read

        def read(self, n, timeout_ms=0):
            if timeout_ms:
                waiting.set()
            return real_read(self, n, timeout_ms)

        monkeypatch.setattr(FakeHandle, "read", read)
    got: list = []
    t = threading.Thread(target=lambda: got.extend(d.read(5.0)))
    t.start()
    assert waiting.wait(5)
    # Another device enumerates while the read waits: it must not wait out those 5 s.
    B.enumerate_devices(api)
    report = dev.reports[0]
    if fifo:
        os.write(d._handle.fd, report)
    else:
        dev.pending.append(report)
        dev.arrived.set()
    t.join(5)
    assert got, "the read timed out: the enumeration waited for it"
    d.close()


class EintrHandle(FakeHandle):
    def __init__(self, api):
        super().__init__(api)
        self.eintr = 2

    def read(self, max_length, timeout_ms=0):
        if self.eintr:
            self.eintr -= 1
            raise InterruptedError(4, "Interrupted system call")
        return super().read(max_length, timeout_ms)


def test_eintr_from_a_read_is_retried_not_a_loss():
    dev = anton("/dev/hidraw0")
    api = FakeApi([dev])
    api.device = lambda: EintrHandle(api)
    d = hid_device("hid://1130:3101", api)
    d.open()
    dev.queue_all()
    out = d.read(0.0)
    assert out and d.interrupted == 2
    d.close()


def test_a_drain_as_large_as_the_kernel_buffer_is_counted(caplog):
    dev = anton("/dev/hidraw0")
    api = FakeApi([dev])
    d = hid_device("hid://1130:3101", api)
    d.open()
    assert d.report_buffer == 63  # drivers/hid/hidraw.c: 64 slots, one kept empty
    dev.pending.extend(dev.reports[:62])
    d.read(0.0)
    assert d.full_drains == 0
    dev.pending.extend(dev.reports[:70])
    with caplog.at_level(logging.WARNING):
        d.read(0.0)
    assert d.full_drains == 1 and "may have been dropped" in caplog.text
    d.close()
