"""A recording is work: the daemon and `record` never wipe one, and never run without it."""

from __future__ import annotations

import pytest

from trackballd.errors import RecordingError
from trackballd.record.recorder import recording_path


def test_existing_recording_is_refused_and_kept(cli, tmp_path) -> None:
    old = tmp_path / "session.jsonl"
    old.write_text('{"format":"trackballd-log"}\nprevious session\n')
    before = old.read_bytes()
    for args in (
        ("run", "--device", "sim://demo", "--record", str(old)),
        ("record", "sim://demo", "-o", str(old), "--duration", "0.1"),
    ):
        r = cli(*args)
        assert r.returncode == 2, r.stderr
        assert "already exists" in r.stderr and "--overwrite" in r.stderr
        assert "Traceback" not in r.stderr
        assert old.read_bytes() == before


def test_record_overwrite_replaces(cli, tmp_path) -> None:
    old = tmp_path / "session.jsonl"
    old.write_text("previous session\n")
    r = cli("record", "sim://demo", "-o", str(old), "--duration", "0.2", "--overwrite")
    assert r.returncode == 0, r.stderr
    assert old.read_text().startswith('{"format":"trackballd-log"')


@pytest.mark.parametrize("target", ["/nonexistent/dir/x.jsonl", "/dev/full"])
def test_daemon_refuses_to_start_without_its_recording(cli, tmp_path, target) -> None:
    sock = tmp_path / "tb.sock"
    r = cli("run", "--device", "sim://demo", "--socket", str(sock), "--record", target)
    assert r.returncode == 2, r.stderr
    assert f"recording {target}" in r.stderr
    assert "running:" not in r.stderr and not sock.exists()


def test_placeholders_give_each_run_its_own_file(tmp_path) -> None:
    when = 1_700_000_000.0  # 2023-11-14, whatever the zone
    p = recording_path(tmp_path / "s-%Y%m%d.jsonl", now=lambda: when)
    assert p.endswith("s-202311" + p[-8:-6] + ".jsonl") and "%" not in p
    (tmp_path / "plain.jsonl").write_text("")  # empty: nothing to lose
    assert recording_path(tmp_path / "plain.jsonl") == str(tmp_path / "plain.jsonl")
    (tmp_path / "plain.jsonl").write_text("x\n")
    with pytest.raises(RecordingError, match="already exists"):
        recording_path(tmp_path / "plain.jsonl")
    assert recording_path(tmp_path / "plain.jsonl", overwrite=True)
