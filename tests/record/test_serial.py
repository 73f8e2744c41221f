"""serialrec: the raw-bytes format of serial mice, written by `record --format serial`,
replayed through the protocol decoders; expected values from the data files' own text."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.devices.serial import vectors
from trackballd.cli.main import main
from trackballd.devices.formats.replay import detect_format, open_recording
from trackballd.devices.formats.serialrec import (
    SerialLine,
    format_chunk,
    format_header,
    is_serial_recording,
    parse_serial_recording,
)
from trackballd.devices.readings import RelativeMotion
from trackballd.devices.sim.device import VirtualClock
from trackballd.errors import LogFormatError
from trackballd.record.capture import Capture

from .helpers import FakeSerialDevice

chunks = st.lists(
    st.tuples(st.integers(0, 10**12), st.binary(min_size=1, max_size=40)), max_size=30
).map(lambda cs: sorted(cs))


@given(chunks)
def test_round_trip(cs) -> None:
    text = format_header("logitech", SerialLine(1200, 7, "N", 1), url="serial:///dev/ttyS0",
                         name="x", options={"mask7": True, "resync_ms": 100.0})  # fmt: skip
    text += "".join(format_chunk(t, d) for t, d in cs)
    assert is_serial_recording(text)
    rec = parse_serial_recording(text)
    assert rec.protocol == "logitech" and rec.line_settings == SerialLine(1200, 7, "N", 1)
    assert rec.options == {"mask7": "1", "resync_ms": "100.0"}
    assert [c.data for c in rec.chunks] == [d for _, d in cs]
    assert [c.t_ns for c in rec.chunks] == [t // 1000 * 1000 for t, _ in cs]  # microseconds


def _header() -> str:
    return format_header("microsoft", SerialLine(1200, 7, "N", 1))


@pytest.mark.parametrize(("text", "match"), [
    ("P: microsoft\n", "first line must be 'F: trackballd-serialrec 1'"),
    ("F: trackballd-serialrec 9\nP: microsoft\n", "unsupported serialrec version '9'"),
    ("F: trackballd-serialrec 1\nS: 0.000001 1 40\n", "no 'P: <protocol>' line"),
    (_header() + "S: 0.000001 2 40\n", "x.serialrec:4: S: declares 2 bytes but has 1"),
    (_header() + "S: 0.000001 1 4g\n", "not a hex byte"),
    (_header() + "L: 1200 9 N 1\n", "bad baud rate or data bits"),
])  # fmt: skip
def test_bad_files_name_the_line(text, match) -> None:
    with pytest.raises(LogFormatError, match=match):
        parse_serial_recording(text, "x.serialrec")


def test_truncated_last_chunk(tmp_path) -> None:
    text = _header() + format_chunk(0, b"\x40\x00\x00") + format_chunk(10, b"\x60\x00\x00")
    p = tmp_path / "t.serialrec"
    p.write_text(text[:-4])
    with pytest.raises(LogFormatError, match=r"t.serialrec:5: truncated last line"):
        open_recording(p)
    rec = open_recording(p, skip_bad=True)
    assert len(list(rec.records())) == 1 and rec.stats.skipped[0][0] == 5


def test_capture_and_replay_decode_the_worked_examples(tmp_path) -> None:
    vs = vectors.microsoft()
    t0 = 1_000_000_000
    # one packet per chunk, 10 ms apart; the middle one split in two chunks as ports do
    chunks = []
    for i, v in enumerate(vs):
        t = t0 + i * 10_000_000
        chunks += [(t, v.data)] if i != 3 else [(t, v.data[:1]), (t + 1000, v.data[1:])]
    clock = VirtualClock(t0)
    fake = FakeSerialDevice("microsoft", chunks, clock=clock)
    out = tmp_path / "cap.serialrec"
    Capture("serial:///dev/ttyS9", out, device_factory=lambda: fake, clock=clock,
            autoflush=False).run(1.0)  # fmt: skip
    text = out.read_text()
    assert (
        text.startswith("F: trackballd-serialrec 1\n") and "\nP: microsoft\nL: 1200 7 N 1\n" in text
    )
    assert detect_format(out) == "serial"
    rs = [r for _, r in open_recording(out).records()]
    assert all(isinstance(r, RelativeMotion) for r in rs)
    assert [(r.dx, r.dy, r.buttons) for r in rs] == [(v.dx, v.dy, v.buttons) for v in vs]
    assert rs[1].t_ns - rs[0].t_ns == 10_000_000  # the chunks' times, re-based to the first


def test_cli_replays_a_serial_recording(tmp_path, capsys) -> None:
    p = tmp_path / "s.serialrec"
    p.write_text(
        _header()
        + "".join(
            format_chunk(i * 8_000_000, b"\x60\x05\x00" if i else b"\x60\x00\x00")
            for i in range(50)
        )
    )  # fmt: skip  (left held, moving right: a rotate drag)
    out = tmp_path / "p.jsonl"
    assert main(["-q", "replay", str(p), "--out", str(out)]) == 0
    assert "replayed 50 readings" in capsys.readouterr().err
    assert len(out.read_text().splitlines()) == 49


def test_format_serial_needs_a_serial_device(tmp_path, capsys) -> None:
    rc = main(["-q", "record", "sim://circle", "-o", str(tmp_path / "x.serialrec"),
               "--duration", "0.1"])  # fmt: skip
    assert rc == 2 and "--format serial" in capsys.readouterr().err
