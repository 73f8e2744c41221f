"""A Logitech Unifying receiver (046d:c52b) under the real hid-logitech-dj driver.

With hid-logitech-dj bound (the default on desktop distributions), a paired mouse's
input arrives on a *child* HID device the driver creates (product = the device's
wireless id), not on the receiver's own mouse interface, which stays silent. We
emulate the receiver's interface 2 (the HID++ and DJ collections) as a uhid device,
and a stand-in for its firmware
that answers the driver's "get paired devices" with a pairing notification for an
M570 (wireless id 0x1028) in slot 1, then sends the M570's motion as DJ reports.
Interfaces 0 and 1 (keyboard, mouse) are not emulated: for a Unifying receiver the
driver refuses every interface without the HID++ collection (-ENODEV, "they will not
carry any data"), so they get no hidraw node at all once hid-logitech-dj is loaded.
Report layouts: drivers/hid/hid-logitech-dj.c (REPORT_ID_DJ_SHORT 0x20, 15 bytes;
REPORT_TYPE_NOTIF_DEVICE_PAIRED 0x41; REPORT_TYPE_MOUSE 0x02; STD_MOUSE = bit 2).
"""

from __future__ import annotations

import json

from trackballd.cli.main import main
from trackballd.devices.hid import backend as B
from trackballd.devices.urls import parse_device_url

from .uhid import UhidDevice, load_modalias, wait_until

# Interface 2: HID++ short (0x10) and long (0x11), DJ short (0x20) and long (0x21).
IFACE2 = bytes.fromhex(
    "0600ff0901a1018510750895061500 26ff0009018100 09019100c0"
    "0600ff0902a1018511750895131500 26ff0009028100 09029100c0"
    "0600ff0904a10185207508950e1500 26ff0009418100 09419100"
    "8521951f150026ff0009428100 09429100c0".replace(" ", "")
)
SLOT, WPID = 1, 0x1028


def dj_short(device: int, report_type: int, params: bytes = b"") -> bytes:
    return bytes([0x20, device, report_type]) + params.ljust(12, b"\0")


def dj_mouse(dx: int, dy: int, buttons: int = 0) -> bytes:
    x, y = dx & 0xFFF, dy & 0xFFF
    xy = bytes([x & 0xFF, (x >> 8) | ((y & 0x0F) << 4), y >> 4])
    return dj_short(SLOT, 0x02, buttons.to_bytes(2, "little") + xy + b"\0\0")


def test_receiver_child_is_listed_and_opened_by_the_receiver_url(make_uhid, capsys) -> None:
    iface2: UhidDevice = make_uhid(IFACE2, name="Logitech USB Receiver", vid=0x046D, pid=0xC52B)

    def firmware(data: bytes) -> None:
        if data[:3] == bytes([0x20, 0xFF, 0x81]):  # CMD_GET_PAIRED_DEVICES
            params = bytes([0x00, WPID & 0xFF, WPID >> 8]) + (1 << 2).to_bytes(4, "little")
            iface2.send(dj_short(SLOT, 0x41, params))

    iface2.on_request = firmware
    load_modalias(iface2.start_create())
    assert iface2.wait_nodes().driver == "logitech-djreceiver"

    def child_with_hidraw():
        child = iface2.nodes(phys_suffix=f":{SLOT}")
        return child if child is not None and child.hidraw else None

    def nudge() -> None:  # no uevent for a while and no child yet
        if iface2.nodes(phys_suffix=f":{SLOT}") is None:
            iface2.send(dj_mouse(0, 0))  # unknown slot: the driver asks for the list again

    # The child device, its driver and its hidraw node each announce themselves by uevent.
    child = wait_until(
        child_with_hidraw, 30, "hid-logitech-dj made no child device", quiet_s=0.5, on_quiet=nudge
    )
    # udev would also load hid-logitech-hidpp for the child; it wants HID++ answers this
    # stand-in does not give, so the child is left to hid-generic (loaded above).
    assert child.sysfs.name.startswith(f"0003:046D:{WPID:04X}."), child

    # `trackballd devices`, in-process: the listing's code, not the command line, is the
    # point here (tests/kernel/test_evdev.py runs the real command in a subprocess).
    capsys.readouterr()
    assert main(["devices", "--json"]) == 0
    out = capsys.readouterr().out
    listed = {d["path"]: d for d in map(json.loads, out.splitlines())}
    assert child.hidraw[0] in listed, listed.keys()
    assert listed[child.hidraw[0]]["kind"] == "relative", listed[child.hidraw[0]]

    url = "hid://046d:c52b"
    with B.device_from_url(parse_device_url(url), url) as dev:
        assert dev.entry is not None and dev.entry.path == child.hidraw[0], dev.entry
        moved = []
        for _ in range(50):
            iface2.send(dj_mouse(5, -3))
            moved += dev.read(0.2)
            if moved:
                break
    assert [(r.dx, r.dy) for r in moved][:1] == [(5, -3)], moved
