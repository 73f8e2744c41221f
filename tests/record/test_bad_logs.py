"""Bad logs: a clear error naming the file and the line and a non-zero exit; with
--skip-bad the bad lines are counted and reported and the rest is replayed."""

from __future__ import annotations

import re

import pytest

from trackballd.cli.main import main

from .helpers import capture_sim


def _lines(tmp_path):
    log = capture_sim(tmp_path, "sim://demo?rate=1000", 2.0, compact=False)
    return log, log.read_text().splitlines(keepends=True)


def _replay(path, *extra) -> int:
    return main(["-q", "replay", str(path), "--out", str(path) + ".poses.jsonl", *extra])


def test_unknown_version(tmp_path, capsys) -> None:
    p = tmp_path / "v.jsonl"
    p.write_text('{"format":"trackballd-log","version":7,"meta":{}}\n')
    assert _replay(p) == 2
    err = capsys.readouterr().err
    assert f"{p}:1: unsupported log version 7; this trackballd reads version(s) 1" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("skip", [False, True])
def test_truncated_last_line(tmp_path, capsys, skip) -> None:
    log, lines = _lines(tmp_path)
    lines[-1] = lines[-1][: len(lines[-1]) // 2]  # what a crash mid-write would leave
    log.write_text("".join(lines))
    n = len(lines)
    rc = _replay(log, *(["--skip-bad"] if skip else []))
    err = capsys.readouterr().err
    if not skip:
        assert rc == 2 and f"{log}:{n}: truncated last line" in err
    else:
        assert rc == 0 and f"skipped 1 bad line(s) of {log}: line {n}" in err


def test_corrupt_lines_skip_bad_counts_and_replays_the_rest(tmp_path, capsys) -> None:
    log, lines = _lines(tmp_path)
    kept = [x for i, x in enumerate(lines) if i not in (10, 20)]
    lines[10] = '{"k":"rel","t":12,"dx":"three"}\n'
    lines[20] = "\x00\x01garbage\n"
    log.write_text("".join(lines))
    assert _replay(log) == 2
    assert f"{log}:11: field 'dx' must be an integer" in capsys.readouterr().err
    assert _replay(log, "--skip-bad") == 0
    err = capsys.readouterr().err
    assert f"skipped 2 bad line(s) of {log}: line 11, 21" in err
    good = sum('"k":"rel"' in x or '"k":"status"' in x for x in kept)
    assert f"replayed {good} readings" in err  # every good one


def test_not_a_recording(tmp_path, capsys) -> None:
    p = tmp_path / "x.txt"
    p.write_text("hello\n")
    assert _replay(p) == 2
    assert "not a recording" in capsys.readouterr().err
    assert main(["-q", "replay", str(tmp_path / "missing.jsonl")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_bad_recorded_config_names_the_setting(tmp_path, capsys) -> None:
    log, lines = _lines(tmp_path)
    log.write_text(lines[0].replace('"gain":1.0', '"gain":"fast"') + "".join(lines[1:]))
    assert _replay(log) == 2
    assert f"{log}:1: header meta: pipeline_config.mapping.gain: want a number" in (
        capsys.readouterr().err
    )


def test_binary_garbage_file(tmp_path, capsys) -> None:
    p = tmp_path / "g.jsonl"
    p.write_bytes(b'{"format":"trackballd-log","version":1,"meta":{}}\n' + bytes(range(256)) * 4)
    assert _replay(p) == 2
    err = capsys.readouterr().err
    assert f"{p}:2:" in err and "Traceback" not in err


def test_corrupt_blocks_named_or_skipped_and_counted(tmp_path, capsys) -> None:
    """The same for the compact form's blocks (the replay's fast path reads those)."""
    log = capture_sim(tmp_path, "sim://demo?rate=1000", 3.0)
    lines = log.read_text().splitlines(keepends=True)
    blocks = [i for i, x in enumerate(lines) if x.startswith('{"k":"rels"')]
    assert len(blocks) > 20
    a, b = blocks[5], blocks[12]
    lost = sum(int(lines[i].split('"n":')[1].split(",")[0]) for i in (a, b))
    lines[a] = lines[a].replace('"z":"', '"z":"AAAA')  # no longer a zlib stream
    lines[b] = lines[b].replace('"n":', '"n":1')  # says more readings than it holds
    log.write_text("".join(lines))
    assert _replay(log) == 2
    err = capsys.readouterr().err
    assert f"{log}:{a + 1}: corrupt block data" in err and "Traceback" not in err
    assert _replay(log, "--skip-bad") == 0
    err = capsys.readouterr().err
    assert f"skipped 2 bad line(s) of {log}: line {a + 1}, {b + 1}" in err
    m = re.search(r"replayed (\d+) readings", err)
    assert m is not None
    whole = capture_sim(tmp_path, "sim://demo?rate=1000", 3.0, name="whole.jsonl")
    assert _replay(whole) == 0
    m_whole = re.search(r"replayed (\d+) readings", capsys.readouterr().err)
    assert m_whole is not None and int(m.group(1)) == int(m_whole.group(1)) - lost
