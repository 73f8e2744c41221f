"""`trackballd decode` never ends in silence: no readings, or the wrong file, says why."""

from __future__ import annotations

from pathlib import Path

DATA = Path(__file__).parent.parent / "data" / "hid" / "recordings"


def test_vendor_pen_reports_are_named_not_silently_dropped(cli) -> None:
    r = cli("decode", str(DATA / "wacom_penpartner_056a_0061.hid"))
    assert r.returncode == 1 and r.stdout == ""
    assert "no readings: its pointer data is in a vendor-defined report" in r.stderr
    assert "vendor page 0xff00" in r.stderr


def test_a_decodable_recording_still_exits_0(cli) -> None:
    r = cli("decode", str(DATA / "contour_rollermouse_red_0b33_1004.leftclick.hid"))
    assert r.returncode == 0 and r.stdout.count("\n") > 0 and "no readings" not in r.stderr


def test_other_recordings_point_to_replay(cli, tmp_path) -> None:
    ser = tmp_path / "mouse.serialrec"
    ser.write_text("F: trackballd-serialrec 1\n")
    log = tmp_path / "run.jsonl"
    log.write_text('{"format":"trackballd-log","version":1,"created_ns":0,"meta":{}}\n')
    for path, what in ((ser, "a serialrec file"), (log, "a trackballd log")):
        r = cli("decode", str(path))
        assert r.returncode == 2, r.stderr
        assert what in r.stderr and f"'trackballd replay {path}'" in r.stderr


def test_contacts_print_as_json() -> None:
    """A touchpad's `Contacts` (the hidraw decoder's precision-touchpad frames) print as one
    JSON object per frame, every finger in it, not a traceback."""
    import json

    from trackballd.cli.hid_cmds import reading_json
    from trackballd.devices.readings import Contact, Contacts

    r = Contacts((Contact(0, 3, 10, 20, 0.5), Contact(1, 4, 30, 40)), 0, 1224, 0, 804, 1, t_ns=7)
    obj = json.loads(json.dumps(reading_json(r)))
    assert obj["kind"] == "contacts" and obj["t_ns"] == 7 and obj["buttons"] == 1
    assert [(c["id"], c["x"], c["y"]) for c in obj["contacts"]] == [(3, 10, 20), (4, 30, 40)]
    assert (obj["x_max"], obj["y_max"]) == (1224, 804)
