"""`trackballd decode` of evemu / libinput-record files, `trackballd devices`' evdev section,
and `trackballd replay` of an evemu file, through main() and once as a real process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from trackballd.cli.main import main
from trackballd.devices.evdev import listing

from .test_backend import write_node

DATA = Path(__file__).resolve().parents[2] / "data" / "evdev"


def test_decode_libinput_record(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["decode", str(DATA / "g903-wheel.libinput.yaml")]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [(o["kind"], o["wheel"]) for o in lines] == [("relative", -1)] * 8
    assert lines[0]["t_ns"] == 3_063_476_000


def test_decode_evemu_as_a_process() -> None:
    p = subprocess.run(
        [sys.executable, "-m", "trackballd", "decode", str(DATA / "bcm5974-touch.evemu")],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert p.returncode == 0, p.stderr
    first = json.loads(p.stdout.splitlines()[0])
    # a protocol-A touchpad: its MT contact, in the ABS_MT_POSITION range (not ABS_X's)
    assert first["kind"] == "contacts" and first["contacts"] == [
        {"slot": 0, "id": 0, "x": 1613, "y": 3628, "pressure": 0.0}
    ]
    assert (first["x_min"], first["x_max"], first["y_min"], first["y_max"]) == (
        -4824,
        5342,
        -172,
        5820,
    )
    assert len(p.stdout.splitlines()) == 29


def test_decode_bad_evemu_names_the_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "bad.evemu"
    f.write_text("# EVEMU 1.3\nN: x\nB: 02 03 00 00 00 00 00 00 00\nE: 0.1 0002 0000\n")
    assert main(["decode", str(f)]) != 0
    err = capsys.readouterr().err
    assert f"{f}:4: E: needs" in err and "Traceback" not in err


def test_decode_still_reads_hid_recorder_files(capsys: pytest.CaptureFixture[str]) -> None:
    hid = next(p for p in sorted((DATA.parent / "hid" / "recordings").rglob("*")) if p.is_file())
    main(["decode", str(hid)])
    out = capsys.readouterr().out
    assert out.startswith('{"t_ns"')


def test_replay_evemu_offline(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "poses.jsonl"
    assert main(["replay", str(DATA / "bcm5974-touch.evemu"), "--out", str(out)]) == 0
    poses = [json.loads(x) for x in out.read_text().splitlines()]
    assert poses and {p["device"] for p in poses} == {"evdev://05ac:0223"}


def test_devices_lists_evdev_nodes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    write_node(
        tmp_path,
        4,
        "Kensington Expert Mouse",
        ("0003", "047d", "1020", "0110"),
        {"ev": "17", "key": "f0000 0 0 0 0", "rel": "143"},
        driver="hid-generic",
        udev="E:ID_INPUT_MOUSE=1\n",
    )
    write_node(
        tmp_path,
        9,
        "A4Tech PS/2+USB Mouse",
        ("0003", "09da", "0006", "0110"),
        {"ev": "17", "key": "1f0000 0 0 0 0", "rel": "143"},
        driver="a4tech",
    )
    (tmp_path / "dev" / "event9").chmod(0)
    monkeypatch.setattr(listing, "SYSFS_INPUT", str(tmp_path / "sys"))
    monkeypatch.setattr(listing, "DEV_INPUT", str(tmp_path / "dev"))
    monkeypatch.setattr(listing, "UDEV_DATA", str(tmp_path / "udev"))
    assert main(["devices"]) == 0
    out = capsys.readouterr().out
    assert "2 evdev nodes:" in out
    assert "url:    evdev://047d:1020" in out
    assert "kind:   relative, wheel, hwheel, 4 buttons  [udev: ID_INPUT_MOUSE]" in out
    assert "the kernel's a4tech driver fixes this device's reports" in out
    import os

    if os.geteuid() != 0:  # root reads a mode-0 file anyway
        assert 'fix:    SUBSYSTEM=="input", KERNEL=="event*", ATTRS{id/vendor}=="09da"' in out
    assert main(["devices", "--json"]) == 0
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines() if '"evdev"' in x]
    assert [r["path"].rsplit("/", 1)[1] for r in rows] == ["event4", "event9"]
    assert rows[1]["driver"] == "a4tech"
