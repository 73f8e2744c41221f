"""Recorded reports through the real kernel come out as `trackballd decode` says.

Each recording's `E:` reports are sent through /dev/uhid, read back by the real
`hid://` backend on the device's hidraw node, and compared with what the offline
`trackballd decode` prints for the same file: the same readings in the same order.
Read one report at a time, nothing is merged; sent in one burst and read once, the
motion is merged exactly as `decoder.coalesce` documents.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from trackballd.cli.hid_cmds import reading_json
from trackballd.cli.main import main as cli
from trackballd.devices.hid import backend as B
from trackballd.devices.hid.decoder import HidDecoder, coalesce
from trackballd.devices.hid.descriptor import ReportDescriptor
from trackballd.devices.urls import parse_device_url

from .conftest import DATA, DataFile, data_files

RECORDINGS = [f for f in data_files("recordings", suffixes=(".hid",)) if f.device.events]
SPACEMOUSE = DATA / "spacemouse"


def offline(path: Path, capsys: pytest.CaptureFixture[str]) -> list[dict]:
    """`trackballd decode FILE`, in process: the JSON objects, timestamps dropped."""
    capsys.readouterr()
    rc = cli(["decode", str(path)])
    out = capsys.readouterr().out
    assert rc == 0 or (rc == 1 and not out)  # 1: no readings, and it said why
    return [_untimed(json.loads(line)) for line in out.splitlines()]


def _untimed(obj: dict) -> dict:
    obj = dict(obj)
    obj.pop("t_ns", None)
    obj.pop("device", None)
    return obj


def open_node(node: str) -> B.HidDevice:
    # quirks=none: values as the device declares them, as `decode` prints them;
    # partial=1: the standard reports of a device with vendor ones too, as `decode` does.
    url = f"hid://{node}?quirks=none&partial=1"
    dev = B.device_from_url(parse_device_url(url), "rec")
    dev.open()
    return dev


def read_reports(dev: B.HidDevice, n: int) -> list:
    """Read until the backend has taken `n` more reports from the node."""
    want, got = dev.reports + n, []
    for _ in range(400):
        got += dev.read(0.2)
        if dev.reports >= want:
            return got
    raise AssertionError(f"only {dev.reports - want + n} of {n} report(s) came through hidraw")


@pytest.mark.parametrize("f", RECORDINGS, ids=lambda f: f.id)
def test_reports_one_by_one_match_decode(make_uhid, capsys, f: DataFile) -> None:
    expected = offline(f.path, capsys)
    uh = make_uhid(f)
    nodes = uh.create()
    dev = open_node(nodes.hidraw[0])
    try:
        got = []
        for ev in f.device.events:
            uh.send(ev.data + bytes(ev.declared_len - len(ev.data)))
            got += read_reports(dev, 1)
    finally:
        dev.close()
    assert [_untimed(reading_json(r)) for r in got] == expected
    assert dev.bad_reports == 0 or not expected


@pytest.mark.parametrize("f", RECORDINGS, ids=lambda f: f.id)
def test_a_burst_read_at_once_is_coalesced(make_uhid, f: DataFile) -> None:
    """Up to 60 reports pending at one read: merged as `coalesce` says, nothing lost."""
    desc = ReportDescriptor.from_bytes(f.device.descriptor)
    reports = [ev.data + bytes(ev.declared_len - len(ev.data)) for ev in f.device.events][:60]
    ref = HidDecoder(desc)
    flat = [r for i, rep in enumerate(reports) for r in _feed(ref, rep, i)]
    uh = make_uhid(f)
    nodes = uh.create()
    dev = open_node(nodes.hidraw[0])
    try:
        for rep in reports:
            uh.send(rep)
        got = read_reports(dev, len(reports))
    finally:
        dev.close()
    key = [_untimed(reading_json(r)) for r in coalesce(flat)]
    assert [_untimed(reading_json(r)) for r in got] == key


def _feed(dec: HidDecoder, report: bytes, i: int) -> list:
    try:
        return dec.feed(report, i)
    except Exception:  # an undeclared report ID: ignored, as the backend counts it
        return []


def test_spacemouse_reports_give_six_dof_readings(make_uhid) -> None:
    """The SpaceMouse Compact's own reports, on its split-layout descriptor, end to end."""
    (f,) = [f for f in data_files("spacemouse") if "split_layout_abs" in f.id]
    rows = [
        bytes.fromhex(line[:20])
        for line in (SPACEMOUSE / "3dconnexion_spacemouse_compact_256f_c635.reports.txt")
        .read_text()
        .splitlines()
        if line[:2] in ("01", "02")
    ]
    uh = make_uhid(f)
    nodes = uh.create()
    url = f"hid://{nodes.hidraw[0]}"
    with B.device_from_url(parse_device_url(url), "sm") as dev:
        assert dev.info.kind == "multiaxis", dev.info
        got = []
        for rep in rows:
            uh.send(rep)
            got += read_reports(dev, 1)
    last = got[-1]
    # The newest values of both halves: X=13 Y=0 Z=293 and Rx=29 Ry=0 Rz=27 (device units,
    # mapped by the profile's axis convention; compared against the decoder offline).
    ref = HidDecoder(
        ReportDescriptor.from_bytes(f.device.descriptor), profile=dev._resolve_profile(dev.entry)
    )
    want = [r for rep in rows for r in ref.feed(rep, 0)][-1]
    assert (last.tx, last.ty, last.tz, last.rx, last.ry, last.rz) == (
        want.tx, want.ty, want.tz, want.rx, want.ry, want.rz,
    )  # fmt: skip
    assert any(r.tz for r in got) and any(r.rz for r in got)
