"""Windows Precision Touchpads on a real kernel: hid-multitouch -> MT slots -> our `Contacts`,
and the same device's raw reports through hidraw -> our HID decoder -> `Contacts`.

A uhid touchpad from a descriptor in tests/data/hid plays the firmware: it answers
hid-multitouch's SET_REPORT of the Input Mode feature (3: multi-input, the mode in which a
PTP sends its touch reports) and only then reports fingers: one, two, then three moving,
then lifting (each lifted finger reported once with the tip up, as the PTP spec asks).
While a finger is down it repeats its last frame every 20 ms (a new scan time): the spec
wants 60 Hz or more, and hid-multitouch releases the contacts of a Win8 touchpad that
stays silent for 100 ms (MT_QUIRK_STICKY_FINGERS), which a slow test would trip.
The Elan sends one finger a report (hybrid mode: Contact Count in the frame's first
report, 0 in the others), the Synaptics up to five. Through evdev (python-evdev on its
/dev/input/eventN, our backend) and through hidraw (hidapi, our backend) the frames must
agree: the same fingers at the same positions (both are the descriptor's logical units),
in the same slots, with the same tracking-id grouping (a finger keeps its id on both paths
while it stays down; the ids themselves are each path's own count). SYN_DROPPED on the MT
node: the backend re-reads the slots (EVIOCGMTSLOTS) and the contacts are right again.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import pytest

from trackballd.devices.evdev.backend import EvdevDevice
from trackballd.devices.hid import usages as U
from trackballd.devices.hid.backend import HidDevice
from trackballd.devices.hid.descriptor import Field, Report, ReportDescriptor
from trackballd.devices.readings import Contacts
from trackballd.devices.urls import open_url

from .conftest import data_files
from .uhid import UhidDevice

# pid.codes' test vendor: hid-multitouch binds a Win8 touchpad by its descriptor (the
# HID_GROUP_MULTITOUCH_WIN_8 group hid-core finds), not by its ids
PADS = {
    "elan_i2c_touchpad_04f3_3052.rdesc": 0xA0E1,
    "synaptics_i2c_touchpad_06cb_7a13.rdesc": 0xA0E2,
}


@dataclass
class Layout:
    """Where a PTP descriptor puts things (found here with the descriptor parser alone)."""

    report: Report  # the touch input report
    fingers: list[list[Field]]  # the fields of each Finger collection, in report order
    app: list[Field]  # the report's other fields (Contact Count, Scan Time, Button 1)
    input_mode_id: int  # the feature report carrying Input Mode
    x_max: int
    y_max: int


def layout(desc: ReportDescriptor) -> Layout:
    report = next(
        r
        for r in desc.input_reports.values()
        if any(U.DIG_CONTACT_COUNT in f.usages for f in r.fields)
    )
    groups: dict[int, list[Field]] = {}
    app = []
    for f in report.fields:
        k = desc.field_in(f, U.DIG_FINGER)
        if k >= 0:
            groups.setdefault(k, []).append(f)
        else:
            app.append(f)
    mode = next(
        f for f in desc.fields if f.report_kind == "feature" and U.DIG_INPUT_MODE in f.usages
    )
    x = next(f for g in groups.values() for f in g if U.GD_X in f.usages)
    y = next(f for g in groups.values() for f in g if U.GD_Y in f.usages)
    return Layout(report, list(groups.values()), app, mode.report_id, x.logical_max, y.logical_max)


def _put(bits: int, fields: list[Field], values: dict[int, int]) -> int:
    for f in fields:
        if f.is_constant or not f.is_variable:
            continue
        for i in range(f.count):
            u = f.usage_at(i)
            if u in values:
                v = values[u] & ((1 << f.size) - 1)
                bits |= v << (f.bit_offset + i * f.size)
    return bits


Finger = tuple[int, int, int, int]  # contact id, x, y, tip


def frame_reports(lay: Layout, fingers: list[Finger], scan: int, button: int = 0) -> list[bytes]:
    """The reports of one frame: as many as the fingers need, the count in the first."""
    per = len(lay.fingers)
    chunks = [fingers[i : i + per] for i in range(0, len(fingers), per)] or [[]]
    out = []
    for n, chunk in enumerate(chunks):
        bits = _put(
            0,
            lay.app,
            {
                U.DIG_CONTACT_COUNT: len(fingers) if n == 0 else 0,
                U.DIG_SCAN_TIME: scan,
                U.PAGE_BUTTON << 16 | 1: button,
            },
        )
        for fields, (cid, x, y, tip) in zip(lay.fingers, chunk, strict=False):
            vals = {U.DIG_CONTACT_ID: cid, U.GD_X: x, U.GD_Y: y}
            vals |= {U.DIG_TIP_SWITCH: tip, U.DIG_CONFIDENCE: 1}
            bits = _put(bits, fields, vals)
        out.append(bytes([lay.report.report_id]) + bits.to_bytes(lay.report.byte_size, "little"))
    return out


def script(lay: Layout) -> list[list[Finger]]:
    """One, two, three fingers moving, then lifting: each frame changes every contact."""

    def at(cid: int, u: float, v: float, k: int, tip: int = 1) -> Finger:
        return (cid, round((u + 0.01 * k) * lay.x_max), round((v + 0.01 * k) * lay.y_max), tip)

    frames: list[list[Finger]] = []
    for k in range(3):
        frames.append([at(2, 0.2, 0.3, k)])
    for k in range(3, 6):
        frames.append([at(2, 0.2, 0.3, k), at(5, 0.6, 0.5, k)])
    for k in range(6, 9):
        frames.append([at(2, 0.2, 0.3, k), at(5, 0.6, 0.5, k), at(1, 0.4, 0.7, k)])
    # the first finger lifts as a fourth lands (a slot freed in a frame is not reused in it)
    frames.append(
        [at(2, 0.2, 0.3, 8, tip=0), at(5, 0.6, 0.5, 9), at(1, 0.4, 0.7, 9), at(7, 0.1, 0.1, 9)]
    )
    frames.append([at(5, 0.6, 0.5, 10), at(1, 0.4, 0.7, 10), at(7, 0.1, 0.1, 10)])
    frames.append([at(5, 0.6, 0.5, 10, 0), at(1, 0.4, 0.7, 10, 0), at(7, 0.1, 0.1, 10, 0)])
    return frames


class Firmware:
    """The touchpad's side: frames sent on request, the last one repeated while a finger
    is down (see the module docstring)."""

    def __init__(self, dev: UhidDevice, lay: Layout) -> None:
        self.dev, self.lay = dev, lay
        self.multi_input = threading.Event()
        self.scan = 0
        self._held: list[Finger] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._repeat, daemon=True, name="ptp")
        dev.on_request = self._request

    def _request(self, data: bytes) -> None:  # SET_REPORT(Input Mode = 3): touch reports
        if len(data) >= 2 and data[0] == self.lay.input_mode_id and data[1] == 3:
            self.multi_input.set()

    def start(self) -> None:
        assert self.multi_input.wait(10), f"hid-multitouch never set Input Mode 3 ({self.dev})"
        self._thread.start()

    def frame(self, fingers: list[Finger]) -> None:
        with self._lock:
            self._send(fingers)
            self._held = [f for f in fingers if f[3]]

    def _send(self, fingers: list[Finger]) -> None:
        self.scan = (self.scan + 100) & 0xFFFF
        for rep in frame_reports(self.lay, fingers, self.scan):
            self.dev.send(rep)

    def _repeat(self) -> None:
        while not self._stop.wait(0.02):
            with self._lock:
                if self._held:
                    self._send(self._held)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5)


@pytest.fixture
def touchpad(make_uhid):
    made: list[Firmware] = []

    def make(name: str) -> tuple[UhidDevice, Firmware]:
        (f,) = [x for x in data_files("descriptors") if x.id == name]
        desc = f.device.descriptor
        dev = make_uhid(desc, vid=0x1209, pid=PADS[name], bus=f.device.bus, name=name[:60])
        fw = Firmware(dev, layout(ReportDescriptor.from_bytes(desc)))
        made.append(fw)
        return dev, fw

    yield make
    for fw in made:
        fw.stop()


def mt_node(events: tuple[str, ...], **kw: object) -> EvdevDevice:
    for node in events:
        d = open_url(f"evdev://{node}")
        assert isinstance(d, EvdevDevice)
        try:
            d.open()
        except Exception:  # hid-multitouch's other nodes (none here; a keyboard elsewhere)
            continue
        if d.caps is not None and d.caps.mt_protocol == "B":
            return d
        d.close()
    raise AssertionError(f"no multitouch node among {events}")


def read_contacts(dev: EvdevDevice | HidDevice, n: int, tries: int = 50) -> list[Contacts]:
    out: list[Contacts] = []
    for _ in range(tries):
        out += [r for r in dev.read(0.1) if isinstance(r, Contacts)]
        if len(out) >= n:
            break
    return out


@pytest.mark.parametrize("name", sorted(PADS))
def test_evdev_and_hidraw_give_the_same_contacts(touchpad, name: str) -> None:
    dev, fw = touchpad(name)
    lay = fw.lay
    nodes = dev.create()
    assert nodes.driver == "hid-multitouch", nodes
    fw.start()
    assert nodes.hidraw, "hid-multitouch leaves the device its hidraw node"
    frames = script(lay)
    ev = mt_node(nodes.events)
    hid = open_url(f"hid://1209:{PADS[name]:04x}")
    assert isinstance(hid, HidDevice)
    got_ev: list[Contacts] = []
    got_hid: list[Contacts] = []
    with ev, hid:
        assert hid.entry is not None and hid.entry.path == nodes.hidraw[0]
        # both say they give Contacts, so the daemon counts a pad's silence as idle
        assert ev.info.kind == hid.info.kind == "contacts"
        for fingers in frames:
            fw.frame(fingers)
            # one reading a frame on each path (every frame changes every contact)
            got_ev += read_contacts(ev, 1)
            got_hid += read_contacts(hid, 1)
    want = [sorted((x, y) for _c, x, y, tip in f if tip) for f in frames]
    print(f"{name}: {len(frames)} frames; evdev {len(got_ev)}, hidraw {len(got_hid)}")
    assert [sorted((c.x, c.y) for c in r.contacts) for r in got_ev] == want
    assert [sorted((c.x, c.y) for c in r.contacts) for r in got_hid] == want
    assert [len(r.contacts) for r in got_ev] == [1, 1, 1, 2, 2, 2, 3, 3, 3, 3, 3, 0]
    for a, b in zip(got_ev, got_hid, strict=True):
        assert (a.x_min, a.x_max, a.y_min, a.y_max) == (b.x_min, b.x_max, b.y_min, b.y_max)
        assert (a.x_max, a.y_max) == (lay.x_max, lay.y_max)
        # hid-multitouch's slots are what our decoder assigns
        assert [(c.slot, c.x, c.y) for c in a.contacts] == [(c.slot, c.x, c.y) for c in b.contacts]
    # the tracking ids group the same fingers: one evdev id <-> one hidraw id, throughout
    pairs = {
        (c.tracking_id, d.tracking_id)
        for a, b in zip(got_ev, got_hid, strict=True)
        for c, d in zip(a.contacts, b.contacts, strict=True)
    }
    assert len(pairs) == len({p[0] for p in pairs}) == len({p[1] for p in pairs}) == 4
    assert [c.slot for c in got_ev[9].contacts] == [1, 2, 3]


def test_syn_dropped_on_a_touchpad_resyncs_its_slots(touchpad) -> None:
    dev, fw = touchpad("synaptics_i2c_touchpad_06cb_7a13.rdesc")
    nodes = dev.create()
    fw.start()
    xm, ym = fw.lay.x_max, fw.lay.y_max
    with mt_node(nodes.events) as ev:
        assert ev.decoder is not None
        fw.frame([(1, 100, 100, 1), (2, 900, 800, 1)])
        (before,) = read_contacts(ev, 1)
        ids = {(c.x, c.y): c.tracking_id for c in before.contacts}
        # nobody reads: finger 1 moves on, finger 2 lifts, finger 3 lands, far more events
        # than the evdev client buffer holds
        for k in range(300):
            fingers = [(1, 100 + k % 200, 100 + k % 100, 1)]
            if k < 100:
                fingers.append((2, 900, 800, 1))
            elif k == 100:
                fingers.append((2, 900, 800, 0))
            if k > 200:
                fingers.append((3, xm // 2, ym // 2, 1))
            fw.frame(fingers)
        last = (100 + 299 % 200, 100 + 299 % 100)
        got = read_contacts(ev, 10**9, tries=15)
        assert ev.decoder.dropped >= 1 and ev.decoder.resyncs >= 1
        final = got[-1]
        assert sorted((c.x, c.y) for c in final.contacts) == sorted([last, (xm // 2, ym // 2)])
        tid = {(c.x, c.y): c.tracking_id for c in final.contacts}
        assert tid[last] == ids[(100, 100)]  # the finger that stayed down keeps its id
        assert tid[(xm // 2, ym // 2)] not in ids.values()  # the new one has a new id
        # and the contacts go on from the resynced state
        fw.frame([(1, 50, 60, 1), (3, xm // 2, ym // 2, 1)])
        (after,) = read_contacts(ev, 1)
        assert sorted((c.x, c.y) for c in after.contacts) == sorted([(50, 60), (xm // 2, ym // 2)])
