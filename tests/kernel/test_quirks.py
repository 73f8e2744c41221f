"""Kernel per-device fixups, learned by the hidraw decoder: the same device through
hidraw (raw reports, before the kernel's driver) and evdev (after it) must agree.

An A4Tech WCP32PU-style mouse (09da:0006) is bound by hid-a4tech
(A4_2WHEEL_MOUSE_HACK_7): its second wheel arrives as "button 7 held + vertical wheel"
and the driver turns it into REL_HWHEEL, with no button 7. Our `a4tech-wcp32pu`
profile does the same on the raw reports.
"""

from __future__ import annotations

from trackballd.devices.hid import backend as B
from trackballd.devices.readings import RelativeMotion
from trackballd.devices.urls import open_url, parse_device_url

from .conftest import data_files

A4 = next(f for f in data_files("descriptors") if f.id.startswith("a4tech_mouse_"))
# 16 buttons (2 bytes), X and Y int16, wheel int8, AC pan int8 (the descriptor's layout)
BUTTON7 = 1 << 6


def report(buttons: int = 0, dx: int = 0, wheel: int = 0) -> bytes:
    return bytes([buttons & 0xFF, buttons >> 8, dx & 0xFF, (dx >> 8) & 0xFF, 0, 0, wheel & 0xFF, 0])


MOTION = [report(dx=3), report(BUTTON7), report(BUTTON7, wheel=1), report(BUTTON7, wheel=-1),
          report(BUTTON7), report(0), report(wheel=1), report(1, dx=2), report(0)]  # fmt: skip


def key(r: RelativeMotion) -> tuple[int, int, int, int, int]:
    return (r.dx, r.dy, r.wheel, r.hwheel, r.buttons)


def drain(dev) -> list:
    """Everything the device has, until a read finds nothing more (evdev sends nothing
    for a report that changes nothing, so how many readings come is not known)."""
    got: list = []
    for _ in range(50):
        batch = [key(r) for r in dev.read(0.3) if isinstance(r, RelativeMotion)]
        if not batch and got:
            break
        got += batch
    return got


def test_a4tech_second_wheel_agrees_through_hidraw_and_evdev(make_uhid) -> None:
    uh = make_uhid(A4.device.descriptor, vid=0x09DA, pid=0x0006, name="A4Tech WCP32PU")
    nodes = uh.create()
    assert nodes.driver == "a4tech", nodes
    hid_url = f"hid://{nodes.hidraw[0]}"  # the profile comes by VID:PID
    hd = B.device_from_url(parse_device_url(hid_url), "a4-hidraw")
    ev = open_url(f"evdev://{nodes.events[0]}", device_id="a4-evdev")
    with hd, ev:
        raw_out, ev_out = [], []
        for rep in MOTION:
            uh.send(rep)
            raw_out += [key(r) for r in _one(hd)]
        ev_out = drain(ev)
    print("hidraw:", raw_out, "evdev:", ev_out)
    assert (0, 0, 0, 1, 0) in raw_out and (0, 0, 0, -1, 0) in raw_out  # the second wheel
    assert all(b & BUTTON7 == 0 for *_, b in raw_out)  # button 7 is no button
    # evdev sends nothing for a report that changes nothing; compare what moved or clicked
    moved = [k for k in raw_out if k[:4] != (0, 0, 0, 0) or k[4]]
    assert [k for k in ev_out if k[:4] != (0, 0, 0, 0) or k[4]] == moved


def _one(dev) -> list:
    want = dev.reports + 1
    out: list = []
    for _ in range(100):
        out += dev.read(0.2)
        if dev.reports >= want:
            return out
    raise AssertionError("the report never came through hidraw")
