"""What a new user types, and what they must get back: a clear error, not a traceback
or a silent nothing."""

from __future__ import annotations

import pytest

from trackballd.cli.daemon_cmds import load
from trackballd.cli.main import build_parser, main

from .conftest import cli_env


def _err(r) -> str:
    assert "Traceback" not in r.stderr, r.stderr
    return r.stderr


def test_simulate_serial_refuses_what_it_cannot_do(cli, tmp_path) -> None:
    r = cli("simulate-serial", "--gesture", "sixdof", "--duration", "0.1")
    assert r.returncode == 2 and "a serial mouse sends relative motion only" in _err(r)
    r = cli("simulate-serial", "--rate", "0", "--duration", "0.1")
    assert r.returncode == 2 and "--rate 0: packets per second, > 0" in _err(r)
    r = cli("simulate-serial", "--link", "/nonexistent/dir/x", "--duration", "0.1")
    assert r.returncode == 2 and "directory /nonexistent/dir does not exist" in _err(r)
    r = cli("simulate-serial", "--link", str(tmp_path / "tb"), "--duration", "0.1", "--once")
    assert r.returncode == 0, r.stderr


def test_a_device_path_is_answered_with_its_url(cli) -> None:
    r = cli("run", "--device", "/dev/ttyUSB0")
    assert r.returncode == 2 and "serial:///dev/ttyUSB0" in _err(r)
    r = cli("run", "--device", "/dev/hidraw3")
    assert r.returncode == 2 and "hid:///dev/hidraw3" in _err(r)


def test_device_ids_on_the_command_line() -> None:
    parser = build_parser()
    cfg = load(
        parser.parse_args(["run", "--device", "sim://circle#l", "--device", "sim://circle#r"])
    )
    assert [(d.url, d.device_id) for d in cfg.devices] == [
        ("sim://circle", "l"),
        ("sim://circle", "r"),
    ]
    with pytest.raises(Exception, match="on the command line --device URL#ID"):
        load(parser.parse_args(["run", "--device", "sim://circle", "--device", "sim://circle"]))


def test_verbose_and_quiet_after_the_command() -> None:
    parser = build_parser()
    assert parser.parse_args(["run", "-v"]).verbose == 1
    assert parser.parse_args(["-vv", "run"]).verbose == 2
    assert parser.parse_args(["tail", "-q"]).quiet is True
    assert parser.parse_args(["tail"]).quiet is False


def test_run_help_lists_every_gesture(capsys) -> None:
    from trackballd.devices.sim.gestures import BUILTINS

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = capsys.readouterr().out
    assert ", ".join(BUILTINS) in out and "random" in out


def test_ctrl_c_during_start_up_is_not_a_traceback(monkeypatch, capsys) -> None:
    import trackballd.cli.main as m

    def interrupted() -> None:
        raise KeyboardInterrupt  # what Ctrl-C does during the imports of build_parser

    monkeypatch.setattr(m, "build_parser", interrupted)
    assert m.main(["run"]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_plain_words_for_bad_values(cli, tmp_path) -> None:
    r = cli("run", "--device", "replay://x.jsonl?speed=abc")
    assert r.returncode == 2
    assert "speed must be a positive number or max, got 'abc'" in _err(r)
    assert "could not convert" not in r.stderr
    log = tmp_path / "cut.jsonl"
    log.write_text('{"format":"trackballd-log","version":1,"created_ns":0,"meta":{}}\n{"k": "re')
    r = cli("replay", str(log), "--out", str(tmp_path / "p.jsonl"))
    assert r.returncode == 2 and "Unterminated string starting at column" in _err(r)
    r = cli("record", "serial:///dev/nonexistent-tty", "-o", str(tmp_path / "s.jsonl"))
    assert r.returncode == 2
    line = next(ln for ln in _err(r).splitlines() if "error:" in ln)
    assert line.count("/dev/nonexistent-tty") == 1, line
    assert "No such file or directory" in line


def test_quiet_still_says_a_device_is_awaited(tmp_path) -> None:
    import select
    import subprocess
    import sys

    from .conftest import cli_env

    url = f"serial://{tmp_path}/not-plugged-in"
    cmd = [sys.executable, "-m", "trackballd", "-q", "run", "--device", url,
           "--socket", str(tmp_path / "tb.sock")]  # fmt: skip
    p = subprocess.Popen(cmd, env=cli_env(tmp_path), stderr=subprocess.PIPE, text=True)
    try:
        assert p.stderr is not None
        # -q: the first thing it says, at once (an old daemon said nothing at all).
        ready, _, _ = select.select([p.stderr], [], [], 20)
        line = p.stderr.readline() if ready else ""
    finally:
        p.terminate()
        p.communicate(timeout=20)
    assert "WARNING" in line and "waiting for it" in line and "not-plugged-in" in line


def test_a_bad_display_is_one_clean_line(cli, tmp_path, monkeypatch) -> None:
    pytest.importorskip("glfw")
    env = {**cli_env(tmp_path), "DISPLAY": ":987"}
    env.pop("WAYLAND_DISPLAY", None)
    r = cli("view", "--local", env=env)
    assert r.returncode == 2
    assert "cannot open a window on DISPLAY=':987'" in _err(r)
    assert "GLFWError" not in r.stderr and "site-packages" not in r.stderr


def test_the_two_kinds_of_profile_point_to_each_other(cli, tmp_path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[devices]]\nurl = "sim://demo"\nprofile = "spacenavigator"\n')
    r = cli("run", "--config", str(cfg))
    assert r.returncode == 2
    assert "it goes in the URL, hid://VID:PID?quirks=spacenavigator" in _err(r)
    r = cli("run", "--device", "hid://046d:c626?quirks=trackball")
    assert r.returncode == 2
    assert 'named in the [[devices]] entry, profile = "trackball"' in _err(r)
