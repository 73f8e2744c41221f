"""`trackballd decode` and `trackballd devices`, through main() and once as a real process."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys

import pytest

from trackballd.cli.main import main
from trackballd.devices.hid import backend as B

from .fakehid import DATA, FakeApi, from_recording
from .test_descriptor import load

REC = DATA / "recordings"


def decode(capsys, *args):
    rc = main(["decode", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, [json.loads(line) for line in out.splitlines()], err


def test_decode_relative_recording(capsys):
    path = REC / "anton_touchpad_1130_3101.hid"
    rc, rows, _ = decode(capsys, path)
    assert rc == 0
    events = load(path).events
    assert len(rows) == len(events)
    for row, ev in zip(rows, events, strict=True):
        buttons, x, y, w = struct.unpack("<Bbbb", ev.data[1:5])
        assert row == {
            "t_ns": ev.t_ns,
            "kind": "relative",
            "dx": x,
            "dy": y,
            "wheel": w,
            "hwheel": 0,
            "buttons": buttons & 0x1F,
        }


def test_decode_touchpad_recording(capsys):
    rc, rows, _ = decode(capsys, REC / "synaptics_touchpad_06cb_7f28_lenovo_legion5.hid")
    # five reports of one finger; the second repeats the first (a new scan time only)
    assert rc == 0 and len(rows) == 4
    assert rows[0] == {
        "t_ns": 0,
        "kind": "contacts",
        "contacts": [{"slot": 0, "id": 0, "x": 401, "y": 201, "pressure": 0.0}],
        "x_min": 0,
        "x_max": 1224,
        "y_min": 0,
        "y_max": 804,
        "buttons": 0,
    }
    assert rows[1]["t_ns"] == 249_932_000  # E: 000000.249932
    assert [r["contacts"][0]["x"] for r in rows] == [0x191, 0x196, 0x1A8, 0x1C1]


def test_decode_multiaxis_and_vendor_reports(capsys, tmp_path):
    rec = tmp_path / "sm.hid"
    header = (DATA / "spacemouse/3dconnexion_split_layout_abs_synthesized.rdesc").read_text()
    rec.write_text(
        header + "E: 0.000000 7 01 12 00 00 00 f8 00\nE: 0.008000 7 02 20 00 00 00 17 00\n"
    )
    rc, rows, _ = decode(capsys, rec)
    assert rc == 0
    assert rows[1] == {
        "t_ns": 8_000_000, "kind": "multiaxis",
        "tx": 18, "ty": 0, "tz": 248, "rx": 32, "ry": 0, "rz": 23, "buttons": 0,
    }  # fmt: skip
    # The PenPartner's pen reports are vendor-defined: no readings, exit 1, and why.
    rc, rows, err = decode(capsys, REC / "wacom_penpartner_056a_0061.hid")
    assert rc == 1 and rows == [] and "vendor-defined report" in err


def test_decode_pads_a_truncated_line_like_the_kernel(capsys, tmp_path):
    src = (REC / "contour_rollermouse_red_0b33_1004.leftclick.hid").read_text()
    lines = src.splitlines()
    cut = [
        ln if not ln.startswith("E: 000000.129961") else "E: 000000.129961 16 01" for ln in lines
    ]
    rec = tmp_path / "cut.hid"
    rec.write_text("\n".join(cut) + "\n")
    rc, rows, err = decode(capsys, rec)
    assert rc == 0 and [r["buttons"] for r in rows] == [1, 0]  # the header's decode
    assert "zero-padded" in err
    rc = main(["decode", "--strict", str(rec)])
    err = capsys.readouterr().err
    assert rc == 2 and f"{rec}:" in err and "declares 16 bytes but has only 1" in err


@pytest.mark.parametrize(
    ("body", "line", "what"),
    [
        ("E: 0.000000 3 01 02\nE: x 1 00\n", 5, "bad timestamp"),
        ("E: 0.000000 4 05 00 zz 00\n", 4, "not a hex byte"),
        ("E: 0.000000 2 05 00 00 00 00\n", 4, "declares 2 bytes but has 5"),
        ("Q\n", 4, "not a hid-recorder line"),
    ],
)
def test_decode_bad_file_names_the_line(capsys, tmp_path, body, line, what):
    rec = tmp_path / "bad.hid"
    rec.write_text(anton_header() + body)
    rc = main(["decode", str(rec)])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"{rec}:{line}:" in err and what in err
    assert "Traceback" not in err


def anton_header():
    """The R:, N: and I: lines of the Anton recording: three lines."""
    text = (REC / "anton_touchpad_1130_3101.hid").read_text()
    return "".join(ln + "\n" for ln in text.splitlines() if ln[:2] in ("R:", "N:", "I:"))


def test_decode_skip_bad_keeps_going(capsys, tmp_path):
    rec = tmp_path / "mixed.hid"
    rec.write_text(anton_header() + "E: 0.1 5 05 00 01 02 00\nE: nope\nE: 0.2 5 05 00 03 04 00\n")
    rc, rows, err = decode(capsys, "--skip-bad", rec)
    assert rc == 0 and [(r["dx"], r["dy"]) for r in rows] == [(1, 2), (3, 4)]
    assert "skipped 1 bad line" in err


def test_decode_errors_for_missing_file_descriptor_and_malformed_descriptor(capsys, tmp_path):
    rc = main(["decode", str(tmp_path / "none.hid")])
    assert rc == 2 and "cannot read" in capsys.readouterr().err
    noR = tmp_path / "nor.hid"
    noR.write_text("N: x\nE: 0.0 3 01 02 03\n")
    rc = main(["decode", str(noR)])
    assert rc == 2 and f"{noR}:2: no R:" in capsys.readouterr().err
    rc, rows, _ = decode(capsys, "--boot", noR)
    assert rc == 0 and rows[0]["dx"] == 2 and rows[0]["buttons"] == 1
    bad = tmp_path / "bad.hid"
    bad.write_text("# c\nR: 3 05 01 b4\nE: 0.0 1 00\n")
    rc = main(["decode", str(bad)])
    err = capsys.readouterr().err
    assert rc == 2 and f"{bad}:2: report descriptor: at byte 2: Pop without" in err
    binary = tmp_path / "bin.hid"
    binary.write_bytes(b"\xff\xfe\x00")
    assert main(["decode", str(binary)]) == 2
    assert "not a text file" in capsys.readouterr().err


def test_decode_as_a_subprocess():
    env = {**os.environ, "PYTHONPATH": str(DATA.parents[2] / "src")}
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "trackballd",
            "decode",
            str(REC / "contour_rollermouse_red_0b33_1004.leftclick.hid"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert p.returncode == 0, p.stderr
    rows = [json.loads(line) for line in p.stdout.splitlines()]
    assert [(r["kind"], r["buttons"], r["t_ns"]) for r in rows] == [
        ("relative", 1, 0),
        ("relative", 0, 129_961_000),
    ]
    bad = subprocess.run(
        [sys.executable, "-m", "trackballd", "decode", "/nonexistent/x.hid"],
        capture_output=True, text=True, timeout=60, env=env,
    )  # fmt: skip
    assert bad.returncode == 2 and "error:" in bad.stderr and "Traceback" not in bad.stderr


def test_devices_with_the_real_hidapi_and_no_devices(capsys):
    # This machine has no HID devices: the real hidapi module enumerates nothing.
    if B.enumerate_devices(B.load_hidapi()):
        pytest.skip("this machine has HID pointing devices")
    assert main(["devices"]) == 0
    assert "No HID pointing devices found" in capsys.readouterr().out


def test_devices_lists_kind_fields_and_the_fix(capsys, monkeypatch, tmp_path):
    node = tmp_path / "hidraw2"
    node.write_bytes(b"")
    usages = [(1, 7), (1, 0x80), (0x0C, 1), (1, 2), (0x0D, 4), (0x0D, 0x0E)]
    ok = from_recording("recordings/anton_touchpad_1130_3101.hid", "/dev/hidraw3", usages)
    syn = "recordings/synaptics_touchpad_06cb_7f28_lenovo_legion5.hid"
    denied = from_recording(syn, str(node), [(1, 2), (0x0D, 5)], openable=False)
    api = FakeApi([ok, denied])
    monkeypatch.setattr(B, "load_hidapi", lambda backend="hidraw": api)
    real_access = os.access
    monkeypatch.setattr(B.os, "access", lambda p, m: False if p == str(node) else real_access(p, m))
    assert main(["devices"]) == 0
    out = capsys.readouterr().out
    assert "1130:3101  Maker Anton Touch Pad" in out
    assert "kind:   absolute" in out and "Tip Switch" in out
    assert "url:    hid://1130:3101" in out
    assert "open:   yes" in out
    assert f"open:   no: permission denied on {node}" in out
    assert 'DEVPATH=="*.0/????:06CB:7F28.????/hidraw/hidraw*", TAG+="uaccess"' in out
    assert "trackballd devices --udev-rules | sudo tee /etc/udev/rules.d/70-trackballd.rules" in out
    assert "[hidraw]" in out and "hidraw backend" in out
    assert "join" not in out and "group that owns" not in out
    assert main(["devices", "--udev-rules"]) == 0
    assert capsys.readouterr().out == B.udev_rules_text()
    assert main(["devices", "--json"]) == 0
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [(r["vid"], r["kind"], r["can_open"]) for r in rows] == [
        ("06cb", "unknown", False),
        ("1130", "absolute", True),
    ]


def test_decode_multi_device_recording_in_file_order(capsys, tmp_path):
    contour = (REC / "contour_rollermouse_red_0b33_1004.leftclick.hid").read_text()
    contour_header = "".join(
        ln + "\n" for ln in contour.splitlines() if ln[:2] in ("R:", "N:", "I:")
    )
    rec = tmp_path / "two.hid"
    rec.write_text(
        "D: 0\n" + anton_header() + "D: 1\n" + contour_header
        + "D: 0\nE: 0.1 5 05 00 01 02 00\n"
        + "D: 1\nE: 0.2 16 01 01 00 00 00 00 00 00 01 01 00 00 00 00 00 00\n"
        + "D: 0\nE: 0.3 5 05 00 03 04 00\n"
    )  # fmt: skip
    rc, rows, _ = decode(capsys, rec)
    assert rc == 0
    assert [(r["device"], r["t_ns"], r["buttons"]) for r in rows] == [
        (0, 100_000_000, 0),
        (1, 200_000_000, 1),
        (0, 300_000_000, 0),
    ]
