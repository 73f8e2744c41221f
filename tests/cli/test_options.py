"""The options several commands share: one token source, one HOST:PORT parser."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from trackballd.cli.daemon_cmds import load
from trackballd.cli.main import build_parser
from trackballd.cli.options import read_token

from .conftest import cli_env


@pytest.mark.parametrize("command", ["view", "tail"])
def test_token_from_file_or_environment(tmp_path, monkeypatch, command) -> None:
    f = tmp_path / "token"
    f.write_text("s3cret-token-0123456789\n")
    parser = build_parser()
    args = parser.parse_args([command, "--tcp", "[::1]:7878", "--token-file", str(f)])
    assert args.tcp == ("::1", 7878)
    assert read_token(args) == "s3cret-token-0123456789"
    monkeypatch.setenv("TRACKBALLD_TOKEN", "from-the-environment-0001")
    assert read_token(parser.parse_args([command, "--tcp", ":7878"])) == "from-the-environment-0001"


def test_unreadable_or_empty_token_file_is_an_error(cli, tmp_path) -> None:
    empty = tmp_path / "empty"
    empty.write_text("")
    for path, why in ((tmp_path / "missing", "cannot read it"), (empty, "the file is empty")):
        r = cli("tail", "--tcp", "127.0.0.1:9", "--token-file", str(path), "--timeout", "0.1")
        assert r.returncode == 2 and why in r.stderr and "Traceback" not in r.stderr


def test_opentrack_takes_the_same_addresses_as_tcp(tmp_path) -> None:
    parser = build_parser()
    for spec, host, port in (("[::1]:4244", "::1", 4244), ("4245", "127.0.0.1", 4245)):
        cfg = load(parser.parse_args(["run", "--opentrack", spec]))
        assert (cfg.outputs.opentrack.host, cfg.outputs.opentrack.port) == (host, port)


def test_opentrack_over_ipv6_receives_poses(tmp_path) -> None:
    try:
        rx = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)
        rx.bind(("::1", 0))
    except OSError:
        pytest.skip("no IPv6 loopback here")
    rx.settimeout(20)
    port = rx.getsockname()[1]
    cmd = [sys.executable, "-m", "trackballd", "run", "--device", "sim://circle?rate=200",
           "--socket", str(tmp_path / "tb.sock"), "--opentrack", f"[::1]:{port}"]  # fmt: skip
    p = subprocess.Popen(cmd, env=cli_env(tmp_path), stderr=subprocess.PIPE, text=True)
    try:
        assert len(rx.recv(1024)) == 48
    finally:
        p.terminate()
        _out, err = p.communicate(timeout=20)
        rx.close()
    assert p.returncode == 0, err
