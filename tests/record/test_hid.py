"""hid-recorder files: real recordings from other tools replay directly; our raw capture
writes files that hid-tools' format readers (and ours) take back unchanged."""

from __future__ import annotations

import re

import pytest

from trackballd.cli.main import main
from trackballd.devices.formats.hidrecorder import parse_hid_recording
from trackballd.devices.formats.replay import detect_format, open_recording
from trackballd.devices.readings import Contacts, RelativeMotion
from trackballd.devices.sim.device import VirtualClock
from trackballd.errors import LogFormatError
from trackballd.record.capture import Capture

from .helpers import HID_RECORDINGS, FakeHidDevice, strip

ALL = sorted(HID_RECORDINGS.glob("*.hid"))


def _readings(path, **kw):
    return [r for _, r in open_recording(path, **kw).records()]


@pytest.mark.parametrize("path", ALL, ids=lambda p: p.name)
def test_every_real_recording_replays(path, tmp_path, capsys) -> None:
    assert detect_format(path) == "hid"
    out = tmp_path / "p.jsonl"
    assert main(["-q", "replay", str(path), "--out", str(out)]) == 0
    assert "replayed" in capsys.readouterr().err


def test_synaptics_first_report_is_the_documented_contact() -> None:
    # the file says: decoding gives X=401 Y=201 ... ContactCount=1 for the first line
    rs = _readings(HID_RECORDINGS / "synaptics_touchpad_06cb_7f28_lenovo_legion5.hid")
    first = rs[0]
    assert isinstance(first, Contacts)
    assert [(c.x, c.y) for c in first.contacts] == [(401, 201)]
    # the E: timestamps, exactly (the second report repeats the first: no reading)
    assert [r.t_ns for r in rs][:2] == [0, 249_932_000]


def test_rollermouse_buttons_follow_hid_recorders_own_decode() -> None:
    path = HID_RECORDINGS / "contour_rollermouse_red_0b33_1004.doubleclick.hid"
    # hid-recorder printed its decode of each report as '# ReportID: 1 / Button: b1 b2 ...'
    expected = [
        int(m.group(1))
        for m in re.finditer(r"^# ReportID: 1 / Button: (\d)", path.read_text(), re.M)
    ]
    rs = _readings(path)
    assert [r.buttons & 1 for r in rs] == expected and len(expected) == 6


def test_anton_motion_matches_hid_tools() -> None:
    hidtools = pytest.importorskip("hidtools.hid", reason="hid-tools (test-only oracle) missing")
    path = HID_RECORDINGS / "anton_touchpad_1130_3101.hid"
    dev = parse_hid_recording(path.read_text()).device
    ht = hidtools.ReportDescriptor.from_bytes(dev.descriptor)
    expected = []
    for e in dev.events:
        report = ht.get(e.data[0], len(e.data))
        vals = {f.usage: f.get_values(list(e.data))[0] for f in report.fields}
        expected.append((vals[0x10030], vals[0x10031], e.t_ns))
    got = [(r.dx, r.dy, r.t_ns) for r in _readings(path)]
    assert got == expected and any(dy for _, dy, _ in got)


def _mangle(tmp_path, name, fn):
    lines = (HID_RECORDINGS / name).read_text().splitlines(keepends=True)
    p = tmp_path / name
    p.write_text("".join(fn(lines)))
    return p


def _e_lines(lines):
    return [i for i, x in enumerate(lines) if x.startswith("E:")]


def test_truncated_last_event_is_named(tmp_path, capsys) -> None:
    def cut(lines):
        return [*lines[:-1], lines[-1][: len(lines[-1]) // 2]]

    p = _mangle(tmp_path, "anton_touchpad_1130_3101.hid", cut)
    n = len(p.read_text().splitlines())
    assert main(["-q", "replay", str(p), "--out", str(tmp_path / "o.jsonl")]) == 2
    err = capsys.readouterr().err
    assert f"{p}:{n}: truncated last line" in err
    assert main(["-q", "replay", str(p), "--out", str(tmp_path / "o.jsonl"), "--skip-bad"]) == 0
    assert f"skipped 1 bad line(s) of {p}: line {n}" in capsys.readouterr().err
    assert len(_readings(p, skip_bad=True)) == 123


def test_corrupt_event_is_named(tmp_path) -> None:
    bad = {}

    def corrupt(lines):
        i = _e_lines(lines)[5]
        bad["line"] = i + 1
        lines[i] = lines[i].replace(" 05 ", " zz ", 1)
        return lines

    p = _mangle(tmp_path, "anton_touchpad_1130_3101.hid", corrupt)
    with pytest.raises(LogFormatError, match=rf"{p.name}:{bad['line']}: not a hex byte"):
        _readings(p)
    assert len(_readings(p, skip_bad=True)) == 123


def test_raw_capture_writes_hid_recorder_text(tmp_path) -> None:
    """`record --format hid` with a device whose backend has the raw tap (here a fake at
    the hardware boundary playing a real device's reports)."""
    src = "contour_rollermouse_red_0b33_1004.doubleclick.hid"
    clock = VirtualClock(FakeHidDevice.T0)
    fake = FakeHidDevice(src, clock=clock)
    out = tmp_path / "cap.hid"
    cap = Capture("hid://0b33:1004", out, "auto", device_factory=lambda: fake, clock=clock,
                  autoflush=False)  # fmt: skip
    st = cap.run(1.0)
    assert st.raw == 6
    text = out.read_text()
    assert re.search(r"^R: 220 05 01 09 02", text, re.M) and "\nI: 3 0b33 1004\n" in text
    ours = parse_hid_recording(text).device
    orig = parse_hid_recording((HID_RECORDINGS / src).read_text()).device
    assert ours.descriptor == orig.descriptor and ours.name == orig.name
    assert [e.data for e in ours.events] == [e.data for e in orig.events]
    assert [e.t_ns for e in ours.events] == [e.t_ns for e in orig.events]  # microseconds kept
    # and it replays to what the original file gives
    assert [strip(r) for r in _readings(out)] == [strip(r) for r in _readings(HID_RECORDINGS / src)]


def test_format_hid_needs_a_hid_device(tmp_path, capsys) -> None:
    rc = main(["-q", "record", "sim://circle", "-o", str(tmp_path / "x.hid"), "--duration", "0.1"])
    assert rc == 2 and "--format hid records the raw bytes of a hid:// device" in (
        capsys.readouterr().err
    )


def test_hid_backend_without_the_tap_is_a_clear_error(tmp_path) -> None:
    from trackballd.errors import DeviceError

    class NoTap(FakeHidDevice):
        def __getattribute__(self, name):
            if name == "raw_sink":
                raise AttributeError(name)
            return super().__getattribute__(name)

    fake = NoTap("anton_touchpad_1130_3101.hid")
    cap = Capture("hid://1130:3101", tmp_path / "x.hid", device_factory=lambda: fake)
    with pytest.raises(DeviceError, match="no raw tap"):
        cap.run(0.1)


def test_relative_readings_of_the_hid_replay_feed_the_pipeline(tmp_path) -> None:
    rs = _readings(HID_RECORDINGS / "anton_touchpad_1130_3101.hid")
    assert all(isinstance(r, RelativeMotion) for r in rs)
