"""`[outputs.websocket]` / `[outputs.osc]` and the `run --web` / `--osc` flags."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from trackballd.cli import daemon_cmds
from trackballd.config import config_from_toml, load_config
from trackballd.errors import ConfigError


def _run_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    daemon_cmds.register(sub)
    return parser.parse_args(["run", *argv])


def _load(tmp_path: Path, *argv: str):
    missing = tmp_path / "none.toml"
    args = _run_args(*argv)
    return load_config(None, daemon_cmds._overrides(args), system_path=missing, user_path=missing)


def test_defaults_are_off() -> None:
    c = config_from_toml("", "empty")
    assert not c.outputs.websocket.enabled and c.outputs.websocket.address == ("127.0.0.1", 8765)
    assert not c.outputs.osc.enabled and c.outputs.osc.address == ("127.0.0.1", 9000)


def test_web_flag_without_an_address_is_the_default_one(tmp_path: Path) -> None:
    c = _load(tmp_path, "--web")
    assert c.outputs.websocket.enabled and c.outputs.websocket.listen == "127.0.0.1:8765"
    c = _load(tmp_path, "--web", "127.0.0.1:9999", "--osc", "7000")
    assert c.outputs.websocket.address == ("127.0.0.1", 9999)
    assert c.outputs.osc.enabled and c.outputs.osc.address == ("127.0.0.1", 7000)
    c = _load(tmp_path, "--osc", "10.1.2.3:7001")
    assert c.outputs.osc.address == ("10.1.2.3", 7001)


def test_non_loopback_web_needs_a_token(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"outputs\.websocket\.token is required"):
        _load(tmp_path, "--web", "0.0.0.0:8765")
    c = config_from_toml(
        '[outputs.websocket]\nenabled = true\nlisten = "0.0.0.0:8765"\n'
        'token = "0123456789abcdefXYZ"\n',
        "t",
    )
    assert c.outputs.websocket.token == "0123456789abcdefXYZ"


@pytest.mark.parametrize(
    ("toml", "needle"),
    [
        ('origins = ["evil.example"]', "an origin is http(s)://HOST[:PORT]"),
        ('origins = ["http://a.example/page"]', "no path"),
        ('token = "short"', "at least 16"),
        ('token = "has a space in it!!"', "without spaces"),
        ("max_clients = 0", "greater than or equal to 1"),
        ('listen = "8765"', "HOST:PORT"),
        ("colour = 1", "colour"),
    ],
)
def test_bad_websocket_keys_are_clear_errors(toml: str, needle: str) -> None:
    with pytest.raises(ConfigError, match=r"outputs\.websocket") as ei:
        config_from_toml(f"[outputs.websocket]\n{toml}\n", "bad.toml")
    assert needle in str(ei.value)


@pytest.mark.parametrize(
    ("toml", "needle"),
    [
        ('send_to = "host"', "HOST:PORT"),
        ("max_rate_hz = -1", "greater than or equal to 0"),
        ('bridge_quat = "yes"', "expected true or false"),
    ],
)
def test_bad_osc_keys_are_clear_errors(toml: str, needle: str) -> None:
    with pytest.raises(ConfigError, match=r"outputs\.osc") as ei:
        config_from_toml(f"[outputs.osc]\n{toml}\n", "bad.toml")
    assert needle in str(ei.value)
