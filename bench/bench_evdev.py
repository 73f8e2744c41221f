"""The evdev path: decoding events into readings, and reading the two recording formats.

Rows:
- the evdev decoder on a 1 kHz mouse's stream (REL_X, REL_Y, MSC_SCAN now and then,
  SYN_REPORT; a hi-res wheel notch every 50 frames), beside the hidraw decoder on the
  same motion as 5-byte boot-mouse reports (the other way the same mouse is read);
- evemu parsing (lines/s) and libinput-record parsing (our YAML-subset reader), beside
  PyYAML's C loader on the same libinput file (the peer: what a YAML library costs).
"""

from __future__ import annotations

import random

from bench.common import fmt_rate, median_time, table
from trackballd.devices.evdev.caps import Capabilities
from trackballd.devices.evdev.decoder import EvdevDecoder
from trackballd.devices.formats.evemu import format_event, format_header, parse_evemu
from trackballd.devices.formats.librecord import parse_libinput_record
from trackballd.devices.hid.decoder import HidDecoder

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
    return table(["what", "rate", "note"], rows)
