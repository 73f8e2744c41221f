"""The generic decoder against the documented values of real devices' reports."""

from __future__ import annotations

import re
import struct
import tomllib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from trackballd.devices.hid.decoder import HidDecoder, coalesce
from trackballd.devices.hid.descriptor import ReportDescriptor
from trackballd.devices.hid.profiles import BUILTIN_PROFILES, get_profile, profile_for
from trackballd.devices.readings import (
    AbsolutePosition,
    Contacts,
    MultiAxis,
    RelativeMotion,
)
from trackballd.errors import DeviceError, ReportError

from .fakehid import DATA
from .test_descriptor import ALL_FILES, load


def decoder_for(rel: str, **kw) -> tuple[HidDecoder, object]:
    dev = load(DATA / rel)
    return HidDecoder(ReportDescriptor.from_bytes(dev.descriptor), **kw), dev


# -- classification, from each file's own header comments --------------------------


def expected_kind(comments: list[str]) -> str:
    """The kind a file's header states, in this project's terms.

    Headers say 'kind: mouse', 'kind: touchpad (Windows PTP)', 'kind: drawing tablet
    (Wacom vendor page ...)' or describe the device in their first line; a pointer
    whose data is vendor-defined ("vendor reports", "VENDOR-DEFINED", "vendor page")
    is unsupported, an interface with "no pointer collection" is none."""
    text = " ".join(comments)
    kind_line = next((c for c in comments if c.startswith("kind:")), comments[0])
    low = text.lower()
    if "no pointer collection" in low:
        return "none"
    if re.search(r"vendor reports|vendor-defined report|vendor page 0xff0d", low):
        return "unsupported"
    k = kind_line.lower()
    if "3d mouse" in k or "6-dof" in k:
        return "multiaxis"
    if "touchpad" in k or "touch pad" in k or "tablet" in k:
        return "absolute"
    if any(w in k for w in ("mouse", "trackball", "pointing stick", "rollermouse")):
        return "relative"
    raise AssertionError(f"header states no kind: {kind_line!r}")


@pytest.mark.parametrize("path", ALL_FILES, ids=lambda p: p.name)
def test_every_device_is_classified_as_its_header_says(path):
    dev = load(path)
    cls = HidDecoder(ReportDescriptor.from_bytes(dev.descriptor)).classification
    assert cls.kind == expected_kind(dev.comments), cls.summary()


def test_unsupported_devices_still_decode_their_standard_reports():
    dec, _ = decoder_for("recordings/wacom_penpartner_056a_0061.hid")
    cls = dec.classification
    assert cls.kind == "unsupported" and cls.decodable_kind == "relative"
    assert "vendor page 0xff00" in cls.unsupported[0].reason
    # Report 1 is the boot mouse (buttons, X, Y, wheel per the header): it decodes.
    (r,) = dec.feed(bytes([1, 0b010, 3, 0xFE, 0, 0, 0, 0]), 5)
    assert (r.dx, r.dy, r.buttons, r.t_ns) == (3, -2, 0b010, 5)


# -- recordings decode to the values their headers give ---------------------------


def test_anton_touchpad_relative_mode():
    # "all 124 reports are report 5 (relative mouse mode)": buttons, X, Y, wheel int8.
    dec, dev = decoder_for("recordings/anton_touchpad_1130_3101.hid")
    assert len(dev.events) == 124
    for ev in dev.events:
        assert ev.data[0] == 5
        buttons, x, y, w = struct.unpack("<Bbbb", ev.data[1:5])
        (r,) = dec.feed(ev.data, ev.t_ns)
        assert isinstance(r, RelativeMotion)
        assert (r.dx, r.dy, r.wheel, r.hwheel, r.buttons) == (x, y, w, 0, buttons & 0x1F)
        assert r.t_ns == ev.t_ns


CONTOUR = re.compile(r"ReportID: 1 / Button: ([01 ]+)\| X: (-?\d+) \| Y: (-?\d+) \| Wheel: (-?\d+)")


@pytest.mark.parametrize("name", ["leftclick", "doubleclick"])
def test_contour_rollermouse_values_from_header(name):
    dec, dev = decoder_for(f"recordings/contour_rollermouse_red_0b33_1004.{name}.hid")
    expected = [m.groups() for c in dev.comments if (m := CONTOUR.search(c))]
    assert len(expected) == len(dev.events) > 0
    for ev, (btns, x, y, wheel) in zip(dev.events, expected, strict=True):
        mask = sum(1 << i for i, b in enumerate(btns.split()) if b == "1")
        (r,) = dec.feed(ev.data, ev.t_ns)
        assert (r.buttons, r.dx, r.dy, r.wheel) == (mask, int(x), int(y), int(wheel))


def test_synaptics_touchpad_recording_gives_its_contact():
    dec, dev = decoder_for("recordings/synaptics_touchpad_06cb_7f28_lenovo_legion5.hid")
    # Header: "decoding gives X=401 Y=201 ... for the first line"; layout: 03 | {conf/tip
    # byte, X u16 (0..1224), Y u16 (0..804)} x 5 | scan time u16 | count u8 | button
    (first,) = dec.feed(dev.events[0].data, 0)
    assert isinstance(first, Contacts) and [(c.x, c.y) for c in first.contacts] == [(401, 201)]
    assert (first.x_min, first.x_max, first.y_min, first.y_max) == (0, 1224, 0, 804)
    for ev in dev.events[1:]:
        x, y = struct.unpack("<HH", ev.data[2:6])
        for r in dec.feed(ev.data, ev.t_ns):
            assert [(c.slot, c.tracking_id, c.x, c.y) for c in r.contacts] == [(0, 0, x, y)]


def test_wacom_penpartner_pen_reports_decode_to_nothing():
    # "pen data is VENDOR-DEFINED report 2 ... descriptor does NOT describe X/Y"
    dec, dev = decoder_for("recordings/wacom_penpartner_056a_0061.hid")
    assert all(dec.feed(ev.data, ev.t_ns) == [] for ev in dev.events)
    assert dec.ignored == len(dev.events)


# -- 3D mice ------------------------------------------------------------------------

REPORT_LINE = re.compile(r"^((?:[0-9a-f]{2} ){6}[0-9a-f]{2})\s+(.*)$")


def compact_reports():
    out = []
    for line in (
        (DATA / "spacemouse/3dconnexion_spacemouse_compact_256f_c635.reports.txt")
        .read_text()
        .splitlines()
    ):
        m = REPORT_LINE.match(line)
        if m:
            values = {k: int(v) for k, v in re.findall(r"(\w+)=(-?\d+)", m.group(2))}
            out.append((bytes.fromhex(m.group(1)), values))
    assert len(out) == 6
    return out


def test_spacemouse_compact_split_reports_merge_into_current_displacement():
    dec, _ = decoder_for("spacemouse/3dconnexion_split_layout_abs_synthesized.rdesc")
    assert dec.classification.kind == "multiaxis"
    state = dict.fromkeys(("X", "Y", "Z", "Rx", "Ry", "Rz"), 0)
    for data, values in compact_reports():
        state.update(values)  # the collector's int16 LE decode of this report
        (r,) = dec.feed(data, 0)
        assert isinstance(r, MultiAxis)
        assert (r.tx, r.ty, r.tz, r.rx, r.ry, r.rz) == tuple(state.values())


def test_spacenavigator_relative_flags_and_the_profile_override():
    rel = "spacemouse/3dconnexion_split_layout_rel_synthesized.rdesc"
    reports = compact_reports()
    # As declared (Rel): each report carries only its own axes.
    dec, _ = decoder_for(rel)
    assert dec.multiaxis_relative
    r1, r2 = dec.feed(reports[0][0], 0)[0], dec.feed(reports[1][0], 0)[0]
    assert (r1.rx, r1.rz, r1.tx) == (32, 23, 0)
    assert (r2.tx, r2.tz, r2.rx, r2.rz) == (18, 248, 0, 0)
    # The SpaceNavigator profile: absolute displacement, merged like the Abs devices.
    dec, dev = decoder_for(rel, profile=profile_for(0x046D, 0xC626))
    assert (dev.vid, dev.pid) == (0x046D, 0xC626) and not dec.multiaxis_relative
    dec.feed(reports[0][0], 0)
    (r,) = dec.feed(reports[1][0], 0)
    assert (r.tx, r.tz, r.rx, r.rz) == (18, 248, 32, 23)


def test_spacemouse_buttons_and_combined_layout():
    dec, _ = decoder_for("spacemouse/3dconnexion_split_layout_abs_synthesized.rdesc")
    dec.feed(bytes.fromhex("01 12 00 00 00 f8 00"), 0)
    # SPACEMOUSE_LAYOUT.md: "03 01 00" = button 1, "03 02 00" = button 2, "03 03 00" = both.
    assert [
        dec.feed(bytes.fromhex(s), 0)[0].buttons
        for s in ("03 01 00", "03 02 00", "03 03 00", "03 00 00")
    ] == [1, 2, 3, 0]
    r = dec.feed(bytes.fromhex("03 01 00"), 0)[0]
    assert (r.tx, r.tz) == (18, 248)  # the axes persist through a button report
    dec, _ = decoder_for("spacemouse/3dconnexion_combined_layout_synthesized.rdesc")
    data = bytes([1]) + struct.pack("<6h", 350, -350, 12, -400, 7, 0)
    (r,) = dec.feed(data, 0)
    assert (r.tx, r.ty, r.tz, r.rx, r.ry, r.rz) == (350, -350, 12, -400, 7, 0)  # beyond range kept


def test_builtin_profiles_cover_every_pyspacemouse_device():
    toml = tomllib.loads((DATA / "spacemouse/pyspacemouse_devices.toml").read_text())
    ids = {tuple(v["hid_id"]) for v in toml.values() if isinstance(v, dict) and "hid_id" in v}
    assert len(ids) == 13
    for vid, pid in ids:
        p = profile_for(vid, pid)
        assert p is not None and p.axes == "absolute"
    assert get_profile("SpaceNavigator").ids == ((0x046D, 0xC626),)
    assert len({p.name for p in BUILTIN_PROFILES}) == len(BUILTIN_PROFILES)
    with pytest.raises(DeviceError, match="unknown HID quirks"):
        get_profile("nope")


# -- digitizers: pens and multi-touch ------------------------------------------------


def pen(tip=0, barrel=0, in_range=1, x=0, y=0, pressure=0):
    # XP-Pen report 7 as its descriptor lays it out: tip, barrel, eraser, 2 pad,
    # in range, 2 pad | X u16 | Y u16 | pressure u16 | x tilt | y tilt
    b = tip | barrel << 1 | in_range << 5
    return bytes([7, b]) + struct.pack("<HHHbb", x, y, pressure, 0, 0)


def test_pen_hover_touch_pressure_and_leaving_range():
    dec, _ = decoder_for("descriptors/xppen_tablet_28bd_0905.rdesc")
    assert dec.feed(pen(in_range=0), 0) == []  # never in range: nothing
    (hover,) = dec.feed(pen(x=100, y=200), 1)
    assert (hover.x, hover.y, hover.touching, hover.pressure) == (100, 200, False, 0.0)
    assert (hover.x_max, hover.y_max) == (32767, 32767)
    (down,) = dec.feed(pen(tip=1, barrel=1, x=101, y=201, pressure=4096), 2)
    assert down.touching and down.buttons == 0b10
    assert down.pressure == pytest.approx(4096 / 8191)
    # Pressure is a Null-state field: out of range means "no value", not a pressure.
    (odd,) = dec.feed(pen(tip=1, x=102, y=202, pressure=9000), 3)
    assert odd.pressure == 0.0 and odd.touching
    (leave,) = dec.feed(pen(in_range=0, x=0, y=0), 4)
    assert not leave.touching and (leave.x, leave.y) == (0, 0)
    assert dec.feed(pen(in_range=0), 5) == []  # then quiet until back in range


def elan(tip, x, y, count, button=0, cid=0, conf=1):
    # Elan report 4: conf/tip/2 pad/contact id(4) | X u16 | Y u16 | scan time u16 |
    # contact count u8 | button bit + 7 pad | 2 const bytes
    b = conf | tip << 1 | cid << 4
    return bytes([4, b]) + struct.pack("<HHHBBH", x, y, 0, count, button, 0)


def ids(rs):
    return [[(c.slot, c.tracking_id, c.x, c.y) for c in r.contacts] for r in rs]


def test_only_multitouch_surfaces_yield_contacts():
    # the backend's DeviceInfo.kind is "contacts" for these (the daemon: silence is idle)
    assert decoder_for("descriptors/elan_i2c_touchpad_04f3_3052.rdesc")[0].yields_contacts
    pad = "recordings/synaptics_touchpad_06cb_7f28_lenovo_legion5.hid"
    assert decoder_for(pad)[0].yields_contacts
    mouse = [p for p in (DATA / "descriptors").iterdir() if "m90" in p.name.lower()]
    assert mouse and not decoder_for(f"descriptors/{mouse[0].name}")[0].yields_contacts


def test_elan_hybrid_mode_accumulates_a_frame_over_reports():
    dec, _ = decoder_for("descriptors/elan_i2c_touchpad_04f3_3052.rdesc")
    # one finger: a frame per report
    (a,) = dec.feed(elan(1, 1000, 500, count=1, cid=3), 0)
    assert isinstance(a, Contacts) and ids([a]) == [[(0, 0, 1000, 500)]]
    assert (a.x_min, a.x_max, a.y_min, a.y_max, a.buttons) == (0, 3209, 0, 2097, 0)
    # two fingers: count 2 then a continuation report (count 0) with the second contact
    assert dec.feed(elan(1, 1010, 500, count=2, cid=3), 1) == []  # the frame is not whole yet
    (b,) = dec.feed(elan(1, 2000, 900, count=0, cid=5), 2)
    assert ids([b]) == [[(0, 0, 1010, 500), (1, 1, 2000, 900)]] and b.t_ns == 2
    # three: count 3 and two continuations
    assert dec.feed(elan(1, 1020, 500, count=3, cid=3), 3) == []
    assert dec.feed(elan(1, 2010, 900, count=0, cid=5), 4) == []
    (c,) = dec.feed(elan(1, 300, 300, count=0, cid=7), 5)
    assert ids([c]) == [[(0, 0, 1020, 500), (1, 1, 2010, 900), (2, 2, 300, 300)]]
    # the first finger lifts (reported once with the tip up), a click with the others
    dec.feed(elan(0, 1020, 500, count=3, cid=3, button=1), 6)
    dec.feed(elan(1, 2010, 900, count=0, cid=5), 7)
    (d,) = dec.feed(elan(1, 300, 300, count=0, cid=7), 8)
    assert ids([d]) == [[(1, 1, 2010, 900), (2, 2, 300, 300)]] and d.buttons == 1
    # a new finger with a reused contact id: the free slot 0 and a new tracking id
    dec.feed(elan(1, 50, 60, count=3, cid=3, button=1), 9)
    dec.feed(elan(1, 2010, 900, count=0, cid=5, button=0), 10)  # (not the frame's button)
    (e,) = dec.feed(elan(1, 300, 300, count=0, cid=7), 11)
    assert ids([e]) == [[(0, 3, 50, 60), (1, 1, 2010, 900), (2, 2, 300, 300)]]
    assert e.buttons == 1
    # a palm (confidence 0) is not a contact; a count-0 report with no frame open: all up
    (f,) = dec.feed(elan(1, 50, 60, count=1, cid=3, conf=0), 12)
    assert ids([f]) == [[]]
    assert dec.incomplete_frames == 0
    dec.feed(elan(1, 1, 1, count=1, cid=1), 13)
    (g,) = dec.feed(elan(0, 0, 0, count=0), 14)
    assert ids([g]) == [[]] and g.buttons == 0


def test_a_lost_continuation_report_drops_the_frame_and_is_counted():
    dec, _ = decoder_for("descriptors/elan_i2c_touchpad_04f3_3052.rdesc")
    assert dec.feed(elan(1, 10, 10, count=2, cid=1), 0) == []
    (r,) = dec.feed(elan(1, 11, 11, count=1, cid=1), 1)  # a new frame before the 2nd contact
    assert ids([r]) == [[(0, 0, 11, 11)]] and dec.incomplete_frames == 1


def synaptics(*fingers, count=None, button=0):
    """Synaptics 06cb:7a13 report 3: five {conf/tip/id(3)/pad, X u16, Y u16} | scan | count."""
    body = b""
    for k in range(5):
        if k < len(fingers):
            cid, x, y, *tip = fingers[k]
            b = 1 | (tip[0] if tip else 1) << 1 | cid << 2
            body += bytes([b]) + struct.pack("<HH", x, y)
        else:
            body += bytes(5)
    n = len(fingers) if count is None else count
    return bytes([3]) + body + struct.pack("<HBB", 0, n, button)


def test_synaptics_reads_every_finger_up_to_the_contact_count():
    dec, _ = decoder_for("descriptors/synaptics_i2c_touchpad_06cb_7a13.rdesc")
    (a,) = dec.feed(synaptics((0, 100, 200)), 0)
    (b,) = dec.feed(synaptics((0, 101, 200), (1, 900, 800), (2, 500, 400)), 1)
    assert ids([a, b]) == [
        [(0, 0, 100, 200)],
        [(0, 0, 101, 200), (1, 1, 900, 800), (2, 2, 500, 400)],
    ]
    assert (b.x_max, b.y_max) == (1228, 928)
    # groups past the count are stale: not read
    (c,) = dec.feed(synaptics((0, 102, 200), (1, 901, 800), (2, 501, 400), count=2), 2)
    assert ids([c]) == [[(0, 0, 102, 200), (1, 1, 901, 800)]]
    # the device lists the contacts in another order: the ids follow the contact ids
    (d,) = dec.feed(synaptics((1, 902, 800), (0, 103, 200)), 3)
    assert ids([d]) == [[(0, 0, 103, 200), (1, 1, 902, 800)]]
    assert dec.feed(synaptics((1, 902, 800), (0, 103, 200)), 4) == []  # nothing changed
    (e,) = dec.feed(synaptics((1, 902, 800), (0, 103, 200), button=1), 5)  # a click
    assert e.buttons == 1 and ids([e]) == ids([d])
    # contact 0 lifts as contact 4 lands: slot 0 is not reused within the frame (the kernel's
    # rule, so both paths agree); the next new contact takes it
    (f,) = dec.feed(synaptics((0, 103, 200, 0), (1, 902, 800), (4, 10, 20)), 6)
    assert ids([f]) == [[(1, 1, 902, 800), (2, 3, 10, 20)]]
    (g,) = dec.feed(synaptics((1, 902, 800), (4, 10, 20), (5, 30, 40)), 7)
    assert ids([g]) == [[(0, 4, 30, 40), (1, 1, 902, 800), (2, 3, 10, 20)]]


def test_a_touch_screen_without_finger_collections_is_split_where_usages_repeat():
    # the Anton touch screen: the second contact's fields sit in an unnamed collection
    dec, _ = decoder_for("recordings/anton_touchpad_1130_3101.hid")
    # report 2: tip/in range/conf | id u8 | X u16 | Y u16, twice, then count u8
    rep = bytes([2, 0b111, 0]) + struct.pack("<HH", 10, 20) + bytes([0b111, 1])
    (r,) = dec.feed(rep + struct.pack("<HH", 30, 40) + bytes([2]), 0)
    assert ids([r]) == [[(0, 0, 10, 20), (1, 1, 30, 40)]] and (r.x_max, r.y_max) == (511, 511)


def test_a_pen_stays_an_absolute_position():
    dec, _ = decoder_for("descriptors/xppen_tablet_28bd_0905.rdesc")
    (r,) = dec.feed(pen(tip=1, x=5, y=6), 0)
    assert isinstance(r, AbsolutePosition)


@given(
    st.lists(
        st.lists(
            st.tuples(st.integers(0, 5), st.integers(0, 1228), st.integers(0, 928)),
            max_size=5,
            unique_by=(lambda f: f[0], lambda f: (f[1], f[2])),
        ),
        max_size=25,
    )
)
def test_synaptics_contacts_are_the_listed_fingers(frames):
    # an independent model: the contacts down are the distinct contact ids of each frame,
    # a tracking id is kept while its contact id stays listed frame after frame
    dec, _ = decoder_for("descriptors/synaptics_i2c_touchpad_06cb_7a13.rdesc")
    prev: dict[int, int] = {}
    last = None
    for fingers in frames:
        out = dec.feed(synaptics(*fingers), 0)
        want = {cid: (x, y) for cid, x, y in fingers}
        if out:
            (r,) = out
            last = r
        if last is None:
            assert not want
            continue
        got = {c.tracking_id: (c.x, c.y) for c in last.contacts}
        assert sorted(got.values()) == sorted(want.values())
        cur = {}
        for c in last.contacts:
            cid = next(k for k, v in want.items() if v == (c.x, c.y))
            cur[cid] = c.tracking_id
        for cid, tid in cur.items():
            if cid in prev:
                assert prev[cid] == tid
        assert len({c.slot for c in last.contacts}) == len(last.contacts)
        prev = cur


# -- boot fallback, padding, errors ---------------------------------------------------


def test_boot_mouse_fallback():
    dec = HidDecoder.boot_mouse(device_id="m")
    (r,) = dec.feed(bytes([0b101, 0x05, 0xFB]), 7)  # a 3-byte boot report
    assert (r.dx, r.dy, r.wheel, r.buttons, r.device_id, r.t_ns) == (5, -5, 0, 0b101, "m", 7)
    (r,) = dec.feed(bytes([0, 1, 2, 0xFF, 0x55, 0x66]), 8)  # wheel byte, then extras ignored
    assert (r.dx, r.dy, r.wheel) == (1, 2, -1)


def test_short_reports_are_zero_padded_like_hid_core():
    dec, _ = decoder_for("recordings/contour_rollermouse_red_0b33_1004.leftclick.hid")
    (r,) = dec.feed(b"\x01", 0)  # "E: 000000.129961 16 01"
    assert (r.buttons, r.dx, r.dy) == (0, 0, 0) and dec.padded == 1
    strict = HidDecoder(dec.descriptor, pad_short=False)
    with pytest.raises(ReportError, match="has 0 data bytes"):
        strict.feed(b"\x01", 0)
    with pytest.raises(ReportError, match="not an input report"):
        dec.feed(b"\x07\x00", 0)


def test_seq_and_device_id_are_stamped():
    dec = HidDecoder.boot_mouse(device_id="dev-1")
    rs = [dec.feed(bytes([0, i, 0]), i)[0] for i in range(1, 4)]
    assert [r.seq for r in rs] == [1, 2, 3] and {r.device_id for r in rs} == {"dev-1"}


# -- coalescing ----------------------------------------------------------------------


def test_coalescing_sums_relative_motion_and_keeps_button_changes():
    rs = [
        RelativeMotion(1, 2, t_ns=1, seq=1),
        RelativeMotion(3, -1, wheel=1, t_ns=2, seq=2),
        RelativeMotion(0, 0, buttons=1, t_ns=3, seq=3),
        RelativeMotion(5, 5, buttons=1, t_ns=4, seq=4),
        RelativeMotion(0, 0, t_ns=5, seq=5),
    ]
    out = coalesce(rs)
    assert [(r.dx, r.dy, r.wheel, r.buttons, r.t_ns) for r in out] == [
        (4, 1, 1, 0, 2),
        (5, 5, 0, 1, 4),
        (0, 0, 0, 0, 5),
    ]
    assert sum(r.dx for r in out) == sum(r.dx for r in rs)


def test_coalescing_absolute_and_multiaxis_keep_the_newest():
    a = [
        AbsolutePosition(1, 1, touching=True, t_ns=1),
        AbsolutePosition(2, 2, touching=True, t_ns=2),
        AbsolutePosition(3, 3, touching=False, t_ns=3),
    ]
    assert [(r.x, r.touching) for r in coalesce(a)] == [(2, True), (3, False)]
    m = [MultiAxis(1, 0, 0, 0, 0, 9), MultiAxis(2, 0, 0, 0, 0, 8)]
    assert [(r.tx, r.rz) for r in coalesce(m)] == [(2, 8)]
    assert [(r.tx, r.rz) for r in coalesce(m, sum_multiaxis=True)] == [(3, 17)]
    mixed = [RelativeMotion(1), AbsolutePosition(1, 1), RelativeMotion(1)]
    assert len(coalesce(mixed)) == 3


def h(s: str) -> bytes:
    return bytes.fromhex(re.sub(r"#[^\n]*", "", s))


QEMU_TABLET = h(
    """
    05 01 09 02 a1 01 09 01 a1 00
    05 09 19 01 29 03 15 00 25 01 95 03 75 01 81 02 95 01 75 05 81 01
    05 01 09 30 09 31 15 00 26 ff 7f 35 00 46 ff 7f 75 10 95 02 81 02   # absolute X/Y
    05 01 09 38 15 81 25 7f 35 00 45 00 75 08 95 01 81 06               # relative wheel
    c0 c0
    """
)


def test_absolute_mouse_with_relative_wheel():
    # A virtual-machine tablet: a Mouse application whose X/Y are absolute.
    dec = HidDecoder(ReportDescriptor.from_bytes(QEMU_TABLET))
    assert dec.classification.kind == "absolute"
    out = dec.feed(bytes([0b001]) + struct.pack("<HHb", 16384, 100, -1), 0)
    a, w = out
    assert (a.x, a.y, a.x_max, a.y_max, a.buttons, a.touching) == (
        16384,
        100,
        32767,
        32767,
        1,
        False,
    )
    assert isinstance(w, RelativeMotion) and w.wheel == -1
    assert len(dec.feed(bytes([0]) + struct.pack("<HHb", 1, 2, 0), 0)) == 1


def test_vendor_side_channel_beside_a_decodable_collection_is_ignored():
    touch = h(
        """
        05 0d 09 05 a1 01 85 01 09 22 a1 02 09 42 15 00 25 01 75 01 95 01 81 02 75 07 81 03
          05 01 09 30 09 31 26 ff 0f 75 10 95 02 81 02 c0 c0
        05 0d 09 05 a1 01 85 02 06 00 ff 09 01 15 00 26 ff 00 75 08 95 04 81 02 c0
        """
    )
    cls = HidDecoder(ReportDescriptor.from_bytes(touch)).classification
    assert cls.kind == "absolute"
    assert [a.kind for a in cls.applications] == ["absolute", "none"]


def _coalesce_model(readings, sum_multiaxis):
    """The rule as docs/devices.md states it, one pair at a time (slow and plain)."""
    from dataclasses import replace as _replace

    out = []
    for r in readings:
        last = out[-1] if out else None
        if last is None or type(last) is not type(r) or last.buttons != r.buttons:
            out.append(r)
        elif isinstance(r, RelativeMotion):
            out[-1] = _replace(
                r,
                dx=last.dx + r.dx,
                dy=last.dy + r.dy,
                wheel=last.wheel + r.wheel,
                hwheel=last.hwheel + r.hwheel,
            )
        elif isinstance(r, AbsolutePosition):
            keys = ("touching", "x_min", "x_max", "y_min", "y_max")
            same = all(getattr(last, k) == getattr(r, k) for k in keys)
            out[-1:] = [r] if same else [last, r]
        elif sum_multiaxis:
            out[-1] = _replace(
                r,
                **{
                    a: getattr(last, a) + getattr(r, a)
                    for a in ("tx", "ty", "tz", "rx", "ry", "rz")
                },
            )
        else:
            out[-1] = r
    return out


_small = st.integers(-3, 3)
_btn = st.sampled_from([0, 0, 1])
_readings = st.lists(
    st.one_of(
        st.builds(RelativeMotion, _small, _small, _small, _small, _btn, t_ns=st.integers(0, 9)),
        st.builds(
            AbsolutePosition, _small, _small, st.just(0), st.sampled_from([5, 6]), st.just(0),
            st.just(5), st.just(0.5), st.booleans(), _btn,
        ),
        st.builds(MultiAxis, _small, _small, _small, _small, _small, _small, _btn),
    ),
    max_size=12,
)  # fmt: skip


@given(_readings, st.booleans())
def test_coalesce_follows_the_pairwise_rule(readings, sum_multiaxis) -> None:
    """The fast coalesce (runs summed in locals) gives what the pairwise rule gives."""
    assert coalesce(readings, sum_multiaxis=sum_multiaxis) == _coalesce_model(
        readings, sum_multiaxis
    )


# ----- hid-a4tech's two-wheel quirks, learned by the hidraw decoder ---------------------
# A 3-button mouse with X, Y, wheel, then (for B8) a 1-bit Generic Desktop usage 0xB8.
_A4_B8 = bytes.fromhex(
    "05010902a1010901a100050919012903150025019503750181029501750581030501"
    "0930093109381581257f750895038106"
    "09b81500250175019501810275078103c0c0"
)


def test_a4tech_button7_wheel_is_the_horizontal_wheel() -> None:
    rec_desc = load(DATA / "descriptors" / "a4tech_mouse_09da_9090.rdesc").descriptor
    quirky = HidDecoder(
        ReportDescriptor.from_bytes(rec_desc), profile=get_profile("a4tech-wcp32pu")
    )
    plain = HidDecoder(ReportDescriptor.from_bytes(rec_desc))
    held = bytes([0x40, 0, 0, 0, 0, 0, 1, 0])  # button 7 + wheel +1
    assert [(r.wheel, r.hwheel, r.buttons) for r in plain.feed(held)] == [(1, 0, 0x40)]
    assert [(r.wheel, r.hwheel, r.buttons) for r in quirky.feed(held)] == [(0, 1, 0)]
    free = bytes([0x01, 0, 0, 0, 0, 0, 0xFF, 0])  # left + wheel -1: unchanged
    assert [(r.wheel, r.hwheel, r.buttons) for r in quirky.feed(free)] == [(-1, 0, 1)]
    assert profile_for(0x09DA, 0x0006) is get_profile("a4tech-wcp32pu")


def test_a4tech_b8_orientation_picks_the_wheel() -> None:
    desc = ReportDescriptor.from_bytes(_A4_B8)
    quirky = HidDecoder(desc, profile=get_profile("a4tech-x5"))
    plain = HidDecoder(desc)
    horiz = bytes([0, 0, 0, 2, 1])  # wheel +2, orientation bit set
    vert = bytes([0, 0, 0, 2, 0])
    assert [(r.wheel, r.hwheel) for r in quirky.feed(horiz)] == [(0, 2)]
    assert [(r.wheel, r.hwheel) for r in quirky.feed(vert)] == [(2, 0)]
    assert [(r.wheel, r.hwheel) for r in plain.feed(horiz)] == [(2, 0)]
    assert profile_for(0x09DA, 0x001A) is get_profile("a4tech-x5")
