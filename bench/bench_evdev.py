"""The evdev path: decoding events into readings, and reading the two recording formats.

Rows:
- the evdev decoder on a 1 kHz mouse's stream (REL_X, REL_Y, MSC_SCAN now and then,
  SYN_REPORT; a hi-res wheel notch every 50 frames), beside the hidraw decoder on the
  same motion as 5-byte boot-mouse reports (the other way the same mouse is read);
- evemu parsing (lines/s) and libinput-record parsing (our YAML-subset reader), beside
  PyYAML's C loader on the same libinput file (the peer: what a YAML library costs);
- a touchpad: two fingers moving, as protocol-B frames into the evdev decoder and as the
  Synaptics 06cb:7a13's Precision Touchpad reports (tests/data/hid) into the hidraw
  decoder, `Contacts` readings/s (a touchpad reports at 100-250 Hz).
"""

from __future__ import annotations

import random
import struct
from pathlib import Path

from bench.common import fmt_rate, median_time, table
from trackballd.devices.evdev.caps import AbsInfo, Capabilities
from trackballd.devices.evdev.decoder import EvdevDecoder
from trackballd.devices.formats.evemu import format_event, format_header, parse_evemu
from trackballd.devices.formats.hidrecorder import parse_hid_recording
from trackballd.devices.formats.librecord import parse_libinput_record
from trackballd.devices.hid.decoder import HidDecoder
from trackballd.devices.hid.descriptor import ReportDescriptor

PTP = Path(__file__).resolve().parents[1] / "tests/data/hid/descriptors"
PTP /= "synaptics_i2c_touchpad_06cb_7a13.rdesc"
TOUCH_FRAMES = 20_000
PAD = Capabilities(
    "bench touchpad",
    0x18,
    0x6CB,
    0x7A13,
    codes={1: frozenset({272, 325, 330, 333}), 3: frozenset({0, 1, 0x2F, 0x35, 0x36, 0x39})},
    absinfo={
        0: AbsInfo(0, 1228),
        1: AbsInfo(0, 928),
        0x2F: AbsInfo(0, 4),
        0x35: AbsInfo(0, 1228),
        0x36: AbsInfo(0, 928),
        0x39: AbsInfo(0, 65535),
    },
)

FRAMES = 100_000
CAPS = Capabilities(
    "bench mouse",
    3,
    0x46D,
    0xC52B,
    codes={1: frozenset({272, 273, 274}), 2: frozenset({0, 1, 8, 11}), 4: frozenset({4})},
)


def _stream() -> tuple[list[tuple[int, int, int, int]], list[bytes], list[int]]:
    rnd = random.Random(1)
    events: list[tuple[int, int, int, int]] = []
    reports: list[bytes] = []
    times: list[int] = []
    for i in range(FRAMES):
        t = i * 1_000_000
        dx, dy = rnd.randint(-20, 20), rnd.randint(-20, 20)
        events += [(2, 0, dx, t), (2, 1, dy, t)]
        wheel = 0
        if i % 50 == 0:
            events += [(2, 8, 1, t), (2, 11, 120, t)]
            wheel = 1
        if i % 200 == 0:
            events.append((4, 4, 0x90001, t))
        events.append((0, 0, 0, t))
        reports.append(bytes([0, dx & 0xFF, dy & 0xFF, wheel, 0]))
        times.append(t)
    return events, reports, times


def _libinput_text(frames: int) -> str:
    out = ["version: 1", "ndevices: 1", "devices:", "- node: /dev/input/event5", "  evdev:"]
    out += ['    name: "bench mouse"', "    id: [3, 1133, 50475, 273]", "    codes:"]
    out += ["      1: [272, 273, 274] # EV_KEY", "      2: [0, 1, 8, 11] # EV_REL", "  events:"]
    for i in range(frames):
        s, us = divmod(i * 1000, 1_000_000)
        out += [
            "  - evdev:",
            f"    - [{s:3d}, {us:6d},   2,   0,      -1] # EV_REL / REL_X                -1",
            f"    - [{s:3d}, {us:6d},   2,   1,       2] # EV_REL / REL_Y                 2",
            f"    - [{s:3d}, {us:6d},   0,   0,       0] # ------------ SYN_REPORT (0) ------",
        ]
    return "\n".join(out) + "\n"


def _touch() -> tuple[list[tuple[int, int, int, int]], list[bytes]]:
    """Two fingers moving: evdev protocol-B events and the same frames as PTP reports."""
    events: list[tuple[int, int, int, int]] = []
    reports: list[bytes] = []
    for i in range(TOUCH_FRAMES):
        t = i * 7_000_000
        a = (100 + i % 900, 200 + i % 600)
        b = (1100 - i % 900, 700 - i % 600)
        if i == 0:
            events += [(3, 0x2F, 0, t), (3, 0x39, 1, t), (3, 0x2F, 1, t), (3, 0x39, 2, t)]
        for slot, (x, y) in enumerate((a, b)):
            events += [(3, 0x2F, slot, t), (3, 0x35, x, t), (3, 0x36, y, t)]
        events += [(3, 0, a[0], t), (3, 1, a[1], t), (0, 0, 0, t)]
        body = b"".join(
            bytes([0b11 | cid << 2]) + struct.pack("<HH", x, y) for cid, (x, y) in enumerate((a, b))
        )
        reports.append(bytes([3]) + body + bytes(15) + struct.pack("<HBB", i & 0xFFFF, 2, 0))
    return events, reports


def _touch_rows() -> list[list[str]]:
    events, reports = _touch()

    def evdev() -> int:
        dec = EvdevDecoder(PAD)
        return sum(len(dec.feed(ty, c, v, t)) for ty, c, v, t in events)

    desc = ReportDescriptor.from_bytes(parse_hid_recording(PTP.read_text()).device.descriptor)

    def hidraw() -> int:
        dec = HidDecoder(desc)
        return sum(len(dec.feed(r, 0)) for r in reports)

    assert evdev() == hidraw() == TOUCH_FRAMES
    t_ev = median_time(evdev, repeat=5)
    t_hid = median_time(hidraw, repeat=5)
    return [
        ["touchpad, 2 fingers, evdev decoder: Contacts/s", fmt_rate(TOUCH_FRAMES / t_ev), ""],
        ["same fingers, hidraw PTP reports: Contacts/s", fmt_rate(TOUCH_FRAMES / t_hid), ""],
    ]


def run() -> str:
    events, reports, times = _stream()

    def evdev() -> int:
        dec = EvdevDecoder(CAPS)
        n = 0
        for ty, code, value, t in events:
            n += len(dec.feed(ty, code, value, t))
        return n

    def hidraw() -> int:
        dec = HidDecoder.boot_mouse()
        return sum(len(dec.feed(r, t)) for r, t in zip(reports, times, strict=True))

    t_ev = median_time(evdev, repeat=5)
    t_hid = median_time(hidraw, repeat=5)
    rows = [
        [
            "evdev decoder: readings/s",
            fmt_rate(FRAMES / t_ev),
            f"{len(events) / t_ev / 1e6:.2f} M events/s",
        ],
        [
            "hidraw decoder, same motion: readings/s",
            fmt_rate(FRAMES / t_hid),
            f"{FRAMES / t_hid / 1e6:.2f} M reports/s",
        ],
    ]
    n_ev = 20_000
    evemu = format_header(CAPS) + "".join(
        format_event(t, ty, c, v) for ty, c, v, t in events[:n_ev]
    )
    lines = evemu.count("\n")
    t_evemu = median_time(lambda: parse_evemu(evemu), repeat=5)
    rows.append(["evemu parse: lines/s", fmt_rate(lines / t_evemu), ""])
    lib = _libinput_text(5_000)
    lib_lines = lib.count("\n")
    t_lib = median_time(lambda: parse_libinput_record(lib), repeat=5)
    rows.append(["libinput record parse (YAML subset): lines/s", fmt_rate(lib_lines / t_lib), ""])
    try:
        import yaml

        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
        t_yaml = median_time(lambda: yaml.load(lib, Loader=loader), repeat=5)
        rows.append(
            [
                f"peer: PyYAML {loader.__name__}, same file: lines/s",
                fmt_rate(lib_lines / t_yaml),
                f"ours is {t_yaml / t_lib:.2f}x its speed",
            ]
        )
    except ImportError:
        rows.append(["peer: PyYAML", "not installed", ""])
    rows += _touch_rows()
    return table(["what", "rate", "note"], rows)
