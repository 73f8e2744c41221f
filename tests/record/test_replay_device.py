"""`replay://` as a device source, with an injected clock (nothing sleeps)."""

from __future__ import annotations

import pytest

from trackballd.devices.base import ReconnectingSource
from trackballd.devices.formats.logfile import ControlRecord, LogWriter, PoseRecord
from trackballd.devices.formats.replay import Pacer, ReplayDevice, device_from_url, parse_speed
from trackballd.devices.readings import DeviceStatus, RelativeMotion, Status
from trackballd.devices.sim.device import VirtualClock
from trackballd.devices.urls import open_url, parse_device_url
from trackballd.errors import DeviceError, UnsupportedDevice

from .helpers import HID_RECORDINGS

T0 = 7_000_000_000


def _log(tmp_path, times_ms, name="r.jsonl", devices=("m",)):
    path = tmp_path / name
    with LogWriter(path, {}) as w:
        for i, ms in enumerate(times_ms):
            w.append(RelativeMotion(i + 1, -i, buttons=1, t_ns=T0 + ms * 1_000_000, seq=i + 1,
                                    device_id=devices[i % len(devices)]))  # fmt: skip
            if i == 1:
                w.append(ControlRecord(T0, "reset"))  # not input: the device skips it
                w.append(PoseRecord(1, T0, "m", 1, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    return path


def _dev(path, clock, query=""):
    return device_from_url(parse_device_url(f"replay://{path}{query}"), "rep", clock=clock)


def _drain(dev, clock, limit=1000):
    """Read until the end-of-recording status; (reading, clock time when handed out)."""
    got = []
    for _ in range(limit):
        for r in dev.read(0.05):
            got.append((r, clock.monotonic_ns()))
            if isinstance(r, DeviceStatus) and r.status is Status.STALE:
                return got
    raise AssertionError("the replay did not end")


def test_real_time_rebases_and_never_hands_out_early(tmp_path) -> None:
    clock = VirtualClock(100)
    dev = _dev(_log(tmp_path, [0, 10, 25, 2025]), clock)
    dev.open()
    got = _drain(dev, clock)
    readings = [r for r, _ in got if isinstance(r, RelativeMotion)]
    assert [r.dx for r in readings] == [1, 2, 3, 4]
    # stamps: now at open, then the recorded gaps; the 2 s pause is capped at 1 s
    assert [r.t_ns - 100 for r in readings] == [0, 10_000_000, 25_000_000, 1_025_000_000]
    assert all(at >= r.t_ns for r, at in got if isinstance(r, RelativeMotion))
    assert all(r.device_id == "rep" for r in readings)
    assert [r.seq for r in readings] == [1, 2, 3, 4]
    assert dev.finished and "end of recording" in got[-1][0].detail
    assert dev.read(0.05) == []  # the end is reported once, then the device idles


@pytest.mark.parametrize(("query", "gaps"), [
    ("?speed=2", [0, 5_000_000, 12_500_000, 512_500_000]),
    ("?speed=0.5&max_pause_ms=0", [0, 20_000_000, 50_000_000, 4_050_000_000]),
    ("?max_pause_ms=100", [0, 10_000_000, 25_000_000, 125_000_000]),
])  # fmt: skip
def test_speed_and_pause_cap(tmp_path, query, gaps) -> None:
    clock = VirtualClock(0)
    dev = _dev(_log(tmp_path, [0, 10, 25, 2025]), clock, query)
    dev.open()
    got = _drain(dev, clock)
    assert [r.t_ns for r, _ in got if isinstance(r, RelativeMotion)] == gaps
    assert all(at >= r.t_ns for r, at in got)


def test_speed_max_does_not_wait(tmp_path) -> None:
    clock = VirtualClock(0)
    dev = _dev(_log(tmp_path, [0, 10, 25, 2025]), clock, "?speed=max")
    dev.open()
    first = dev.read(1.0)
    assert [r.dx for r in first] == [1, 2, 3, 4] and clock.monotonic_ns() == 0
    assert [r.t_ns for r in first] == [0, 10_000_000, 25_000_000, 1_025_000_000]


def test_loop_starts_over_with_a_connected_status(tmp_path) -> None:
    clock = VirtualClock(0)
    dev = _dev(_log(tmp_path, [0, 10]), clock, "?loop=1&speed=max")
    dev.open()
    got = []
    while len(got) < 7:
        got += dev.read(0.01)
    kinds = [r.dx if isinstance(r, RelativeMotion) else r.status.value for r in got[:7]]
    assert kinds == [1, 2, "connected", 1, 2, "connected", 1]
    stamps = [r.t_ns for r in got]
    assert stamps == sorted(stamps)
    assert dev.passes >= 3


def test_a_recording_without_readings_is_not_looped(tmp_path) -> None:
    path = tmp_path / "empty.jsonl"
    LogWriter(path, {}).close()
    dev = _dev(path, VirtualClock(0), "?loop=1&speed=max")
    dev.open()
    assert [r.status for r in dev.read(0)] == [Status.STALE]


def test_several_source_devices_keep_apart(tmp_path) -> None:
    clock = VirtualClock(0)
    path = _log(tmp_path, [0, 1, 2, 3], devices=("a", "b"))
    dev = _dev(path, clock, "?speed=max")
    dev.open()
    assert [r.device_id for r in dev.read(0)] == ["rep", "rep/b", "rep", "rep/b"]
    only_b = _dev(path, clock, "?speed=max&device=b")
    only_b.open()
    assert [(r.dx, r.device_id) for r in only_b.read(0)] == [(2, "rep"), (4, "rep")]


def test_hid_recording_as_a_device(tmp_path) -> None:
    clock = VirtualClock(0)
    path = HID_RECORDINGS / "anton_touchpad_1130_3101.hid"
    dev = _dev(path, clock, "?speed=max")
    dev.open()
    rs = dev.read(0)
    assert len(rs) == 124 and all(isinstance(r, RelativeMotion) for r in rs)
    assert dev.info.kind in ("relative", "absolute")


def test_reconnecting_source_runs_it_as_the_daemon_does(tmp_path) -> None:
    clock = VirtualClock(0)
    path = _log(tmp_path, [0, 10, 20])
    src = ReconnectingSource(lambda: _dev(path, clock), "rep", clock=clock, read_timeout_s=0.05)
    seen = []
    for batch in src.readings():
        seen += batch
        if any(isinstance(r, DeviceStatus) and r.status is Status.STALE for r in batch):
            src.stop()
    assert [r.dx for r in seen if isinstance(r, RelativeMotion)] == [1, 2, 3]
    assert isinstance(seen[0], DeviceStatus) and seen[0].status is Status.CONNECTED


def test_bad_urls_and_files(tmp_path) -> None:
    with pytest.raises(DeviceError, match="unknown replay option"):
        open_url("replay:///x.jsonl?sped=2")
    with pytest.raises(DeviceError, match="speed"):
        open_url("replay:///x.jsonl?speed=-1")
    # A missing file is an error when the URL is opened (a daemon refuses it at start),
    # not a device to wait for.
    with pytest.raises(DeviceError, match="no such file"):
        open_url(f"replay://{tmp_path}/missing.jsonl")
    with pytest.raises(DeviceError, match=r"relative to /"):
        open_url("replay://surely-missing-here.jsonl")
    path = _log(tmp_path, [0, 10])
    assert isinstance(open_url(f"replay://{path}"), ReplayDevice)


def test_unknown_source_device_is_refused_not_replayed_as_nothing(tmp_path) -> None:
    path = tmp_path / "two.jsonl"
    with LogWriter(path, {"devices": [{"id": "m", "url": "sim://demo"}, {"id": "n"}]}) as w:
        w.append(RelativeMotion(1, 1, t_ns=T0, seq=1, device_id="m"))
    dev = _dev(path, VirtualClock(T0), "?device=nosuch")
    with pytest.raises(UnsupportedDevice, match="has no device 'nosuch'; it holds"):
        dev.open()
    assert parse_speed("max") is None and parse_speed("2.5") == 2.5


def test_pacer_never_goes_backwards() -> None:
    p = Pacer(1000, 1.0, 50)
    assert [p.stamp(t) for t in (10, 20, 5, 500, 510)] == [1000, 1010, 1010, 1060, 1070]


def test_a_filter_that_matches_nothing_says_so_at_the_end(tmp_path, caplog) -> None:
    path = _log(tmp_path, [0, 10])  # no device list in its header: found out by reading
    clock = VirtualClock(T0)
    dev = _dev(path, clock, "?device=nosuch")
    dev.open()
    with caplog.at_level("WARNING"):
        got = [r for r, _ in _drain(dev, clock)]
    end = [r for r in got if isinstance(r, DeviceStatus) and r.status is Status.STALE]
    assert [r for r in got if isinstance(r, RelativeMotion)] == []
    assert "no reading of device 'nosuch'" in end[0].detail
    assert "no reading of device 'nosuch'" in caplog.text
