"""The evdev decoder: frames, buttons, hi-res wheels, absinfo scaling, tools, 3D mice, SYN_DROPPED.

Event numbers are written out as the kernel's (input-event-codes.h) where it matters, so a
wrong constant in `codes` fails here, not only in a comparison of the module with itself.
"""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from trackballd.devices.evdev import codes as C
from trackballd.devices.evdev.caps import AbsInfo, Capabilities, KernelState, button_bit
from trackballd.devices.evdev.decoder import EvdevDecoder
from trackballd.devices.readings import (
    AbsolutePosition,
    Contact,
    Contacts,
    MultiAxis,
    RelativeMotion,
)

EV_SYN, EV_KEY, EV_REL, EV_ABS, EV_MSC = 0, 1, 2, 3, 4
SYN = (EV_SYN, 0, 0)
DROPPED = (EV_SYN, 3, 0)
BTN_LEFT, BTN_RIGHT, BTN_MIDDLE, BTN_SIDE = 0x110, 0x111, 0x112, 0x113


def caps(
    rel: set[int] = frozenset(),  # type: ignore[assignment]
    keys: set[int] = frozenset(),  # type: ignore[assignment]
    absinfo: dict[int, AbsInfo] | None = None,
) -> Capabilities:
    codes = {EV_SYN: frozenset({0})}
    if rel:
        codes[EV_REL] = frozenset(rel)
    if keys:
        codes[EV_KEY] = frozenset(keys)
    if absinfo:
        codes[EV_ABS] = frozenset(absinfo)
    return Capabilities("test", codes=codes, absinfo=absinfo or {})


MOUSE = caps({0, 1, 8, 6}, {BTN_LEFT, BTN_RIGHT, BTN_MIDDLE, BTN_SIDE})
HIRES_MOUSE = caps({0, 1, 8, 6, 11, 12}, {BTN_LEFT, BTN_RIGHT, BTN_MIDDLE})
TABLET = caps(
    {8},
    {0x140, 0x141, 0x14A, 0x14B, 0x14C},  # pen, rubber, touch, stylus, stylus2
    {0: AbsInfo(0, 21600), 1: AbsInfo(-100, 13500), 24: AbsInfo(0, 1023)},
)


def run(dec: EvdevDecoder, events: list[tuple[int, int, int]], t0: int = 1000) -> list:
    out = []
    for i, (t, c, v) in enumerate(events):
        out.extend(dec.feed(t, c, v, t0 + i))
    return out


def test_kernel_numbers() -> None:
    assert (C.REL_WHEEL, C.REL_HWHEEL, C.REL_WHEEL_HI_RES, C.REL_HWHEEL_HI_RES) == (8, 6, 11, 12)
    assert (C.ABS_PRESSURE, C.ABS_MT_SLOT, C.ABS_MT_TRACKING_ID) == (0x18, 0x2F, 0x39)
    assert (C.BTN_TOUCH, C.BTN_TOOL_PEN, C.BTN_TOOL_FINGER, C.BTN_STYLUS) == (330, 320, 325, 331)
    assert C.code_name(EV_REL, 11) == "REL_WHEEL_HI_RES"
    assert C.code_name(EV_KEY, 30) == "KEY_0x1e"


def test_kernel_numbers_match_python_evdev() -> None:
    ecodes = pytest.importorskip("evdev.ecodes")
    names = [n for n in dir(C) if n[:4] in ("EV_S", "EV_K", "EV_R", "EV_A", "SYN_", "REL_", "ABS_")]
    names += [n for n in dir(C) if n.startswith("BTN_")]
    for n in names:
        if hasattr(ecodes, n):
            assert getattr(C, n) == getattr(ecodes, n), n


def test_relative_frame_and_buttons() -> None:
    dec = EvdevDecoder(MOUSE, device_id="m")
    out = run(
        dec,
        [
            *[(EV_REL, 0, 5), (EV_REL, 1, -3), (EV_REL, 0, 2), SYN],  # two REL_X in a frame add
            *[(EV_MSC, 4, 0x90001), (EV_KEY, BTN_LEFT, 1), SYN],
            *[(EV_KEY, BTN_SIDE, 1), (EV_REL, 8, -1), SYN],
            *[(EV_KEY, BTN_LEFT, 0), (EV_KEY, BTN_SIDE, 0), SYN],
        ],
    )
    assert [(r.dx, r.dy, r.wheel, r.buttons) for r in out] == [
        (7, -3, 0, 0),
        (0, 0, 0, 0b1),
        (0, 0, -1, 0b1001),
        (0, 0, 0, 0),
    ]
    assert all(isinstance(r, RelativeMotion) and r.device_id == "m" for r in out)
    assert out[0].t_ns == 1003  # stamped with the SYN_REPORT's time


def test_no_reading_without_change() -> None:
    dec = EvdevDecoder(MOUSE)
    assert run(dec, [(EV_MSC, 4, 1), SYN, SYN, (EV_KEY, 30, 1), SYN]) == []  # KEY_A: no button


def test_buttons_follow_hid_numbering() -> None:
    # hid-input: HID button N of a mouse -> BTN_MOUSE + N - 1; the hidraw decoder: bit N - 1
    for n in range(1, 9):
        assert button_bit(0x110 + n - 1) == n - 1
    # a 3D mouse's HID button N -> BTN_MISC + N - 1 (BTN_0, ...), also past BTN_9
    assert button_bit(0x100, multiaxis=True) == 0
    assert button_bit(0x110, multiaxis=True) == 16
    assert button_bit(0x100) is None
    assert (button_bit(0x14B), button_bit(0x14C)) == (1, 2)  # barrel buttons as hidraw's
    assert button_bit(0x14A) is None and button_bit(0x140) is None  # touch and tools: not buttons
    assert button_bit(30) is None


def test_hires_wheel_counts_once() -> None:
    dec = EvdevDecoder(HIRES_MOUSE)
    # the kernel sends REL_WHEEL -1 with REL_WHEEL_HI_RES -120 for each notch
    out = run(dec, [(EV_REL, 8, -1), (EV_REL, 11, -120), SYN] * 3)
    assert [r.wheel for r in out] == [-1, -1, -1]
    # a hi-res wheel in eighths: a notch every 8 events, the legacy event ignored
    out = run(dec, [(EV_REL, 11, 15), SYN] * 7 + [(EV_REL, 11, 15), (EV_REL, 8, 1), SYN])
    assert [r.wheel for r in out] == [1]
    out = run(dec, [(EV_REL, 12, 60), SYN, (EV_REL, 12, 60), (EV_REL, 6, 1), SYN])
    assert [r.hwheel for r in out] == [1]


def test_hires_seen_without_capability_bits() -> None:
    dec = EvdevDecoder(caps({0, 1}, {BTN_LEFT}))  # the bits say nothing of the wheels
    out = run(dec, [(EV_REL, 8, 1), (EV_REL, 11, 120), SYN, (EV_REL, 8, 1), SYN])
    assert [r.wheel for r in out] == [1]  # once hi-res was seen, legacy events are ignored


@given(st.lists(st.integers(-240, 240), max_size=60))
def test_hires_notches_lose_nothing(steps: list[int]) -> None:
    dec = EvdevDecoder(HIRES_MOUSE)
    total = 0
    for s in steps:
        for r in dec.feed_many([(2, 11, s, 0), (0, 0, 0, 0)]):
            total += r.wheel
    acc = sum(steps)
    # what is sent plus what is carried is exactly what came; the carry is under a notch
    assert total * 120 + dec._acc_v == acc
    assert abs(dec._acc_v) < 120


def test_tablet_absinfo_pressure_and_tools() -> None:
    dec = EvdevDecoder(TABLET, device_id="pen")
    out = run(
        dec,
        [
            *[(EV_ABS, 0, 10800), (EV_ABS, 1, 6700), (EV_KEY, 0x140, 1), SYN],  # hover
            *[(EV_KEY, 0x14A, 1), (EV_ABS, 24, 1023), (EV_KEY, 0x14B, 1), SYN],  # tip down
            *[(EV_KEY, 0x14A, 0), (EV_ABS, 24, 0), (EV_KEY, 0x14B, 0), SYN],  # tip up
            *[(EV_KEY, 0x140, 0), SYN],  # out of range: one last reading
            *[(EV_ABS, 0, 5), SYN],  # nothing while away
            *[(EV_REL, 8, 1), SYN],  # the wheel still counts
        ],
    )
    abs_ = [r for r in out if isinstance(r, AbsolutePosition)]
    assert [(r.touching, r.pressure, r.buttons) for r in abs_] == [
        (False, 0.0, 0),
        (True, 1.0, 0b10),
        (False, 0.0, 0),
        (False, 0.0, 0),
    ]
    r = abs_[0]
    assert (r.x, r.y, r.x_min, r.x_max, r.y_min, r.y_max) == (10800, 6700, 0, 21600, -100, 13500)
    assert r.normalized() == (0.5, pytest.approx(6800 / 13600))
    wheels = [r for r in out if isinstance(r, RelativeMotion)]
    assert [(w.wheel, w.dx) for w in wheels] == [(1, 0)]


def test_touchpad_single_touch_emulation_ignores_mt_only_frames() -> None:
    pad = caps(
        None,  # type: ignore[arg-type]
        {BTN_LEFT, 0x145, 0x14A},
        {0: AbsInfo(0, 1280), 1: AbsInfo(0, 800), 0x2F: AbsInfo(0, 4), 0x35: AbsInfo(0, 1280)},
    )
    dec = EvdevDecoder(pad)
    out = run(dec, [(EV_ABS, 0x35, 100), (EV_KEY, 0x145, 1), (EV_KEY, 0x14A, 1), (EV_ABS, 0, 100)])
    out += run(dec, [SYN, (EV_ABS, 0x35, 101), SYN, (EV_KEY, BTN_LEFT, 1), SYN])
    assert [(r.x, r.touching, r.buttons) for r in out] == [(100, True, 0), (100, True, 1)]


SPACEMOUSE_ABS = caps(
    None,  # type: ignore[arg-type]
    {0x100, 0x101},
    {a: AbsInfo(-350, 350) for a in range(6)},
)
SPACEMOUSE_REL = caps(set(range(6)), {0x100, 0x101})


def test_multiaxis_absolute_axes_keep_their_value() -> None:
    dec = EvdevDecoder(SPACEMOUSE_ABS)
    assert SPACEMOUSE_ABS.kind == "multiaxis"
    out = run(dec, [(EV_ABS, 0, 10), (EV_ABS, 1, -20), (EV_ABS, 2, 30), SYN])
    out += run(dec, [(EV_ABS, 3, 1), (EV_ABS, 4, 2), (EV_ABS, 5, -350), SYN])
    out += run(dec, [(EV_KEY, 0x101, 1), SYN])
    assert [(r.tx, r.ty, r.tz, r.rx, r.ry, r.rz, r.buttons) for r in out] == [
        (10, -20, 30, 0, 0, 0, 0),
        (10, -20, 30, 1, 2, -350, 0),
        (10, -20, 30, 1, 2, -350, 0b10),
    ]
    assert all(isinstance(r, MultiAxis) for r in out)
    assert not dec.multiaxis_relative


def test_multiaxis_relative_axes_count_in_their_frame() -> None:
    dec = EvdevDecoder(SPACEMOUSE_REL)
    out = run(dec, [(EV_REL, 0, 5), (EV_REL, 5, -7), SYN, (EV_REL, 1, 3), SYN])
    assert [(r.tx, r.ty, r.rz) for r in out] == [(5, 0, -7), (0, 3, 0)]
    assert dec.multiaxis_relative


def test_kinds() -> None:
    assert MOUSE.kind == "relative"
    assert TABLET.kind == "absolute"
    gamepad = caps(None, {0x130, 0x131}, {a: AbsInfo(-32768, 32767) for a in range(6)})  # type: ignore[arg-type]
    assert gamepad.kind == "none"
    assert caps(None, {30, 31}).kind == "none"  # type: ignore[arg-type]


def test_syn_dropped_drops_to_the_next_report_and_resyncs() -> None:
    kernel = KernelState(keys=frozenset(), abs={})
    dec = EvdevDecoder(MOUSE, state=lambda: kernel)
    out = run(dec, [(EV_KEY, BTN_LEFT, 1), SYN])
    assert [r.buttons for r in out] == [1]
    # the buffer overflowed: the release was lost; what follows up to SYN_REPORT is partial
    out = run(dec, [DROPPED, (EV_REL, 0, 50), (EV_KEY, BTN_RIGHT, 1), SYN])
    assert dec.dropped == 1 and dec.resyncs == 1
    assert [(r.dx, r.buttons) for r in out] == [(0, 0)]  # the kernel says nothing is held
    out = run(dec, [(EV_REL, 0, 1), SYN])
    assert [(r.dx, r.buttons) for r in out] == [(1, 0)]


def test_syn_dropped_resync_restores_absolute_state() -> None:
    kernel = KernelState(keys=frozenset({0x140}), abs={0: 2000, 1: 3000, 24: 0})
    dec = EvdevDecoder(TABLET, state=lambda: kernel)
    run(dec, [(EV_KEY, 0x140, 1), (EV_KEY, 0x14A, 1), (EV_ABS, 0, 10), (EV_ABS, 24, 500), SYN])
    out = run(dec, [DROPPED, (EV_ABS, 0, 99), SYN])
    assert [(r.x, r.y, r.touching, r.pressure) for r in out] == [(2000, 3000, False, 0.0)]
    # nothing changed since: a second drop sends nothing
    assert run(dec, [DROPPED, SYN]) == []
    assert dec.dropped == 2 and dec.resyncs == 2


def test_syn_dropped_without_state_keeps_state_and_counts() -> None:
    dec = EvdevDecoder(MOUSE)
    run(dec, [(EV_KEY, BTN_LEFT, 1), SYN])
    assert run(dec, [DROPPED, (EV_REL, 0, 9), DROPPED, SYN]) == []
    assert dec.dropped == 1 and dec.resyncs == 0  # one stretch, however many markers
    assert [(r.dx, r.buttons) for r in run(dec, [(EV_REL, 0, 1), SYN])] == [(1, 1)]


def test_set_state_at_open() -> None:
    dec = EvdevDecoder(MOUSE)
    dec.set_state(KernelState(keys=frozenset({BTN_MIDDLE})))
    assert [r.buttons for r in run(dec, [(EV_REL, 0, 1), SYN])] == [0b100]


@given(
    st.lists(
        st.tuples(st.integers(0, 5), st.integers(0, 0x2FF), st.integers(-(2**31), 2**31 - 1)),
        max_size=200,
    )
)
def test_any_event_stream_decodes(events: list[tuple[int, int, int]]) -> None:
    for c in (MOUSE, HIRES_MOUSE, TABLET, SPACEMOUSE_ABS, SPACEMOUSE_REL):
        dec = EvdevDecoder(c, state=lambda: KernelState())
        for r in run(dec, events):
            assert isinstance(r, RelativeMotion | AbsolutePosition | MultiAxis)
            if isinstance(r, AbsolutePosition):
                assert 0.0 <= r.pressure <= 1.0


# ----- multitouch (protocol B) ------------------------------------------------------------

PAD = caps(
    None,  # type: ignore[arg-type]
    {BTN_LEFT, 0x145, 0x14A, 0x14D},
    {
        0: AbsInfo(0, 4089),
        1: AbsInfo(0, 2811),
        0x2F: AbsInfo(0, 4),  # ABS_MT_SLOT: 5 slots
        0x35: AbsInfo(0, 4089),
        0x36: AbsInfo(0, 2811),
        0x39: AbsInfo(0, 65535),
        0x3A: AbsInfo(0, 255),
    },
)
SLOT, TID, MX, MY, MP = 0x2F, 0x39, 0x35, 0x36, 0x3A


SYN_MT = (EV_SYN, 2, 0)


def frames_of(out: list) -> list[list[tuple[int, int, int, int]]]:
    return [[(c.slot, c.tracking_id, c.x, c.y) for c in r.contacts] for r in out]


def test_protocol_b_slots() -> None:
    # the sequence of Documentation/input/multi-touch-protocol.rst, "Protocol Example B"
    dec = EvdevDecoder(PAD, device_id="pad")
    out = run(dec, [(EV_ABS, SLOT, 0), (EV_ABS, TID, 45), (EV_ABS, MX, 100), (EV_ABS, MY, 200)])
    out += run(dec, [(EV_ABS, SLOT, 1), (EV_ABS, TID, 46), (EV_ABS, MX, 300), (EV_ABS, MY, 400)])
    out += run(dec, [SYN])
    out += run(dec, [(EV_ABS, SLOT, 0), (EV_ABS, MX, 110), SYN])  # slot 0 moves: 1 unchanged
    out += run(dec, [(EV_ABS, SLOT, 1), (EV_ABS, TID, -1), SYN])  # slot 1 lifts
    out += run(dec, [(EV_ABS, MX, 999), SYN])  # values of an empty slot: not a contact
    out += run(dec, [(EV_ABS, SLOT, 0), (EV_ABS, TID, -1), SYN])
    assert all(isinstance(r, Contacts) for r in out)
    assert frames_of(out) == [
        [(0, 45, 100, 200), (1, 46, 300, 400)],
        [(0, 45, 110, 200), (1, 46, 300, 400)],
        [(0, 45, 110, 200)],
        [],
    ]  # (the frame that moved only an empty slot changed nothing: no reading)
    f = out[0]
    assert (f.x_min, f.x_max, f.y_min, f.y_max) == (0, 4089, 0, 2811)
    assert f.normalized()[1] == (300 / 4089, 400 / 2811)
    assert f.kind == "contacts" and f.device_id == "pad" and f.t_ns == 1000


def test_a_touchpad_gives_contacts_not_its_single_touch_position() -> None:
    touch = [(EV_KEY, 0x14A, 1), (EV_KEY, 0x145, 1), (EV_ABS, 0, 7), (EV_ABS, 1, 8)]
    mt = [(EV_ABS, SLOT, 0), (EV_ABS, TID, 3), (EV_ABS, MX, 7), (EV_ABS, MY, 8), (EV_ABS, MP, 255)]
    click = [(EV_KEY, BTN_LEFT, 1), SYN]
    out = run(EvdevDecoder(PAD), [*touch, *mt, SYN, *click])
    assert [type(r) for r in out] == [Contacts, Contacts]
    assert out[0].contacts == (Contact(0, 3, 7, 8, 1.0),) and out[0].buttons == 0
    assert out[1].contacts == out[0].contacts and out[1].buttons == 1  # the clickpad's button
    # single_touch: the old reading, the kernel's ABS_X/ABS_Y of the first finger
    old = run(EvdevDecoder(PAD, single_touch=True), [*touch, *mt, SYN, *click])
    assert [(type(r), r.x, r.y, r.touching, r.buttons) for r in old] == [
        (AbsolutePosition, 7, 8, True, 0),
        (AbsolutePosition, 7, 8, True, 1),
    ]
    # what the backend's DeviceInfo.kind says (the daemon: a pad's silence is idle)
    assert EvdevDecoder(PAD).yields_contacts
    assert not EvdevDecoder(PAD, single_touch=True).yields_contacts


def test_mt_slot_values_do_not_leak_into_single_touch_axes() -> None:
    dec = EvdevDecoder(PAD, single_touch=True)
    out = run(dec, [(EV_KEY, 0x14A, 1), (EV_KEY, 0x145, 1), (EV_ABS, 0, 7), (EV_ABS, MX, 7), SYN])
    out += run(dec, [(EV_ABS, SLOT, 1), (EV_ABS, MX, 7), SYN])  # same value, another slot
    assert [(r.x, r.touching) for r in out] == [(7, True)]


def test_a_tablet_pen_stays_absolute() -> None:
    assert TABLET.mt_protocol == "" and PAD.mt_protocol == "B"
    out = run(EvdevDecoder(TABLET), [(EV_KEY, 0x140, 1), (EV_ABS, 0, 5), SYN])
    assert [type(r) for r in out] == [AbsolutePosition]


def test_mt_resync_after_syn_dropped() -> None:
    kernel = KernelState(
        keys=frozenset({0x14A, 0x14D, BTN_LEFT}),
        abs={SLOT: 1, 0: 50},
        slots={TID: (7, 8, -1, -1, -1), MX: (10, 20, 0, 0, 0), MY: (1, 2, 0, 0, 0)},
    )
    dec = EvdevDecoder(PAD, state=lambda: kernel)
    run(dec, [(EV_ABS, SLOT, 0), (EV_ABS, TID, 5), (EV_ABS, MX, 1), SYN])
    (r,) = run(dec, [DROPPED, (EV_ABS, TID, 99), SYN])
    assert [(c.tracking_id, c.x, c.y) for c in r.contacts] == [(7, 10, 1), (8, 20, 2)]
    assert r.buttons == 1 and dec.dropped == dec.resyncs == 1
    (r,) = run(dec, [(EV_ABS, MX, 25), SYN])  # the current slot came from the kernel too (1)
    assert [c.x for c in r.contacts] == [10, 25]


def test_mt_without_slot_state_drops_contacts_until_they_report() -> None:
    # a recording (no kernel to ask): every contact goes, then comes back as it moves
    dec = EvdevDecoder(PAD)
    run(dec, [(EV_ABS, SLOT, 0), (EV_ABS, TID, 5), (EV_ABS, MX, 1), (EV_ABS, SLOT, 1)])
    run(dec, [(EV_ABS, TID, 6), (EV_ABS, MX, 2), SYN])
    (gone,) = run(dec, [DROPPED, (EV_ABS, MX, 50), SYN])
    assert gone.contacts == () and dec.dropped == 1 and dec.resyncs == 0
    (back,) = run(dec, [(EV_ABS, SLOT, 1), (EV_ABS, MX, 3), SYN])  # slot 1 moves: its old id
    assert frames_of([back]) == [[(1, 6, 3, 0)]]
    (new,) = run(dec, [(EV_ABS, SLOT, 0), (EV_ABS, TID, 9), (EV_ABS, MY, 4), SYN])  # a new touch
    assert frames_of([new]) == [[(0, 9, 1, 4), (1, 6, 3, 0)]]
    # a kernel that refuses EVIOCGMTSLOTS gives a state without slots: the same
    dec = EvdevDecoder(PAD, state=lambda: KernelState(keys=frozenset()))
    run(dec, [(EV_ABS, TID, 5), (EV_ABS, MX, 1), SYN])
    (gone,) = run(dec, [DROPPED, SYN])
    assert gone.contacts == () and dec.resyncs == 1


def test_fingers_down_at_open_come_from_the_kernel_state() -> None:
    dec = EvdevDecoder(PAD)
    dec.set_state(KernelState(slots={TID: (-1, 4, -1, -1, -1), MX: (0, 9, 0, 0, 0)}))
    (r,) = run(dec, [(EV_ABS, SLOT, 1), (EV_ABS, MY, 5), SYN])
    assert frames_of([r]) == [[(1, 4, 9, 5)]]


@given(
    st.lists(
        st.tuples(st.sampled_from([SLOT, TID, MX, MY, MP, 0, 1]), st.integers(-3, 9)), max_size=80
    )
)
def test_contacts_are_the_occupied_slots(events: list[tuple[int, int]]) -> None:
    dec = EvdevDecoder(PAD)
    slot, tids = 0, [-1] * 5  # an independent model of protocol B's slot state
    out = []
    for code, v in events:
        out += dec.feed(EV_ABS, code, v, 0)
        if code == SLOT:
            slot = v
        elif code == TID and 0 <= slot < 5:
            tids[slot] = v
    dec.feed(EV_ABS, MX, 12345, 0)  # make the frame dirty if a slot is selected
    out += dec.feed(0, 0, 0, 0)
    want = [(s, t) for s, t in enumerate(tids) if t >= 0]
    assert [(c.slot, c.tracking_id) for c in dec.contacts().contacts] == want
    if out:
        assert [(c.slot, c.tracking_id) for c in out[-1].contacts] == want


# ----- multitouch (protocol A) ------------------------------------------------------------

PAD_A = caps(
    None,  # type: ignore[arg-type]
    {BTN_LEFT, 0x14A},
    {0: AbsInfo(0, 1280), 1: AbsInfo(0, 800), MX: AbsInfo(-4824, 5342), MY: AbsInfo(-172, 5820)},
)
PAD_A_IDS = caps(
    None,  # type: ignore[arg-type]
    {BTN_LEFT},
    {MX: AbsInfo(0, 1000), MY: AbsInfo(0, 1000), TID: AbsInfo(0, 65535)},
)


def a_frame(*pts: tuple[int, ...]) -> list[tuple[int, int, int]]:
    """One protocol-A frame: each contact's events then SYN_MT_REPORT; SYN_REPORT."""
    ev: list[tuple[int, int, int]] = []
    for p in pts:
        if len(p) == 3:
            ev.append((EV_ABS, TID, p[2]))
        ev += [(EV_ABS, MX, p[0]), (EV_ABS, MY, p[1]), SYN_MT]
    return [*ev, SYN] if pts else [SYN_MT, SYN]


def test_protocol_a_contacts_get_stable_ids_by_nearness() -> None:
    assert PAD_A.mt_protocol == "A" and PAD_A.kind == "absolute"
    assert PAD_A_IDS.kind == "absolute"  # ABS_MT_POSITION only: still a pointer
    dec = EvdevDecoder(PAD_A)
    out = run(dec, a_frame((100, 100)))
    out += run(dec, a_frame((900, 900), (110, 100)))  # a second finger, listed first
    out += run(dec, a_frame((120, 100), (905, 900)))  # listed in the other order now
    out += run(dec, a_frame((120, 100), (905, 900)))  # unchanged: nothing
    out += run(dec, a_frame((906, 901)))  # the first finger lifts
    out += run(dec, a_frame((50, 50), (907, 901)))  # a new one: a new id, the free slot 0
    out += run(dec, a_frame())  # all up
    assert frames_of(out) == [
        [(0, 0, 100, 100)],
        [(0, 0, 110, 100), (1, 1, 900, 900)],
        [(0, 0, 120, 100), (1, 1, 905, 900)],
        [(1, 1, 906, 901)],
        [(0, 2, 50, 50), (1, 1, 907, 901)],
        [],
    ]
    assert (out[0].x_min, out[0].x_max, out[0].y_min, out[0].y_max) == (-4824, 5342, -172, 5820)


def test_protocol_a_with_tracking_ids_keeps_them() -> None:
    dec = EvdevDecoder(PAD_A_IDS)
    out = run(dec, a_frame((100, 100, 40), (900, 900, 41)))
    out += run(dec, a_frame((890, 890, 41), (110, 110, 40)))  # the kernel's order changes
    out += run(dec, a_frame((880, 880, 41)))
    out += run(dec, a_frame((100, 100, 42), (870, 870, 41)))
    assert frames_of(out) == [
        [(0, 40, 100, 100), (1, 41, 900, 900)],
        [(0, 40, 110, 110), (1, 41, 890, 890)],
        [(1, 41, 880, 880)],
        [(0, 42, 100, 100), (1, 41, 870, 870)],
    ]


def test_protocol_a_after_syn_dropped_the_next_frame_is_whole() -> None:
    dec = EvdevDecoder(PAD_A, state=lambda: KernelState())
    run(dec, a_frame((100, 100), (500, 500)))
    # the drop cuts a frame: its contacts are discarded, the resync is not a lift
    assert run(dec, [(EV_ABS, MX, 1), SYN_MT, DROPPED, (EV_ABS, MX, 2), SYN_MT, SYN]) == []
    (r,) = run(dec, a_frame((101, 100), (501, 500)))
    assert frames_of([r]) == [[(0, 0, 101, 100), (1, 1, 501, 500)]]


@given(
    st.lists(
        st.lists(st.tuples(st.integers(0, 1000), st.integers(0, 1000)), max_size=6), max_size=30
    )
)
def test_protocol_a_frames_keep_every_contact(frames: list[list[tuple[int, int]]]) -> None:
    dec = EvdevDecoder(PAD_A)
    for pts in frames:
        run(dec, a_frame(*pts))
        got = dec.contacts().contacts
        # every listed contact, each once, on distinct slots with distinct ids
        assert sorted((c.x, c.y) for c in got) == sorted(pts)
        assert len({c.slot for c in got}) == len({c.tracking_id for c in got}) == len(pts)
        assert [c.slot for c in got] == sorted(c.slot for c in got)


_MT_EVENTS = st.one_of(
    st.tuples(
        st.just(EV_ABS), st.sampled_from([SLOT, TID, MX, MY, MP, 0x30, 0, 1]), st.integers(-5, 70)
    ),
    st.tuples(st.just(EV_ABS), st.sampled_from([MX, MY, MP]), st.integers(-(2**31), 2**31 - 1)),
    st.tuples(st.just(EV_KEY), st.sampled_from([BTN_LEFT, 0x14A, 0x145]), st.integers(0, 2)),
    st.sampled_from([SYN, SYN_MT, DROPPED, (EV_REL, 8, 1)]),
)


@given(st.lists(_MT_EVENTS, max_size=150), st.booleans())
def test_any_multitouch_stream_gives_sane_contacts(events: list, with_state: bool) -> None:
    state = (lambda: KernelState(slots={TID: (1, -1, 2)})) if with_state else None
    for c in (PAD, PAD_A, PAD_A_IDS):
        dec = EvdevDecoder(c, state=state)
        for r in run(dec, events):
            assert isinstance(r, Contacts | RelativeMotion)
            if isinstance(r, Contacts):
                slots = [k.slot for k in r.contacts]
                assert slots == sorted(set(slots)) and len(slots) <= 64
                assert all(0.0 <= k.pressure <= 1.0 for k in r.contacts)
                if c is PAD_A:  # ids of our own making: distinct
                    assert len({k.tracking_id for k in r.contacts}) == len(slots)


@pytest.mark.parametrize("pad", ["PAD_A", "PAD_A_IDS"])
def test_protocol_a_ids_stay_distinct_when_the_driver_names_them_alike(pad: str) -> None:
    """Hypothesis found a frame whose second contact named id 0, the id we had just given
    its first (unnamed) one; and a driver may name two contacts alike. Each contact of a
    frame keeps an id of its own."""
    dec = EvdevDecoder(globals()[pad])
    # an unnamed contact, then one named 0 (hypothesis' case), then two both named 7
    run(dec, [(EV_ABS, MX, 0), SYN_MT, (EV_ABS, TID, 0), (EV_ABS, MX, 0), SYN_MT, SYN])
    got = dec.contacts().contacts
    assert len(got) == 2 and len({c.tracking_id for c in got}) == 2
    run(dec, a_frame((1, 1, 7), (900, 900, 7)))
    got = dec.contacts().contacts
    assert sorted((c.x, c.y) for c in got) == [(1, 1), (900, 900)]
    assert len({c.tracking_id for c in got}) == 2 and 7 in {c.tracking_id for c in got}
