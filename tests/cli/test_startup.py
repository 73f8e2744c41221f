"""What starting `trackballd` imports (#18): a command's module only when it is chosen, and
no pydantic, asyncio, HID or GL code where the command does not use them.

Asserted on `sys.modules` of a fresh interpreter, never on time: `python -m bench startup`
measures the time.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from trackballd.cli.main import COMMANDS, main

from ..record.helpers import capture_sim
from .conftest import cli_env

# Runs `trackballd ARGS...` in-process, then writes the names of every module loaded.
_PROBE = """
import sys
from trackballd.cli.main import main
out = sys.argv[1]
try:
    rc = main(sys.argv[2:])
except SystemExit as e:
    rc = e.code
import os
with open(out, "w") as f:
    f.write("\\n".join(sorted(sys.modules)))
    f.write("\\nOPENBLAS_NUM_THREADS=" + os.environ.get("OPENBLAS_NUM_THREADS", "unset"))
raise SystemExit(rc)
"""

# Third-party and stdlib modules no --help needs (hid/hidraw: hidapi; serial: pyserial).
HEAVY = {"numpy", "pydantic", "asyncio", "hid", "hidraw", "serial", "moderngl", "glfw", "PIL"}


def _modules(
    tmp_path: Path, *args: str, env: dict[str, str] | None = None
) -> tuple[set[str], subprocess.CompletedProcess[str]]:
    """The modules loaded by `trackballd ARGS...`, and one more line: the value of
    OPENBLAS_NUM_THREADS in its environment at the end ("OPENBLAS_NUM_THREADS=...")."""
    out = tmp_path / "modules.txt"
    full = cli_env(tmp_path)
    full.pop("OPENBLAS_NUM_THREADS", None)
    p = subprocess.run(
        [sys.executable, "-c", _PROBE, str(out), *args],
        capture_output=True,
        text=True,
        env={**full, **(env or {})},
        cwd=tmp_path,
        timeout=120,
    )
    assert out.exists(), p.stderr
    return set(out.read_text().split("\n")), p


def _ours(mods: set[str]) -> set[str]:
    return {m for m in mods if m == "trackballd" or m.startswith("trackballd.")}


def test_top_level_help_imports_only_the_entry_point(tmp_path) -> None:
    mods, p = _modules(tmp_path, "--help")
    assert p.returncode == 0 and "replay" in p.stdout
    assert _ours(mods) == {
        "trackballd",
        "trackballd.cli",
        "trackballd.cli.main",
        "trackballd.errors",
    }
    assert not mods & HEAVY


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_commands_help_imports_its_own_module_only(tmp_path, command) -> None:
    mods, p = _modules(tmp_path, command, "--help")
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(f"usage: trackballd {command} ")
    cli = {m.rpartition(".")[2] for m in _ours(mods) if m.startswith("trackballd.cli.")}
    assert cli <= {"main", "options", *COMMANDS[command][0]}, cli
    assert set(COMMANDS[command][0]) <= cli
    assert not mods & HEAVY, sorted(mods & HEAVY)
    assert not {"trackballd.config", "trackballd.controller", "trackballd.daemon"} & mods


def test_replay_to_npz_imports_what_replay_needs(tmp_path) -> None:
    log = capture_sim(tmp_path, "sim://demo?rate=1000", seconds=0.3)
    out = tmp_path / "poses.npz"
    mods, p = _modules(tmp_path, "replay", str(log), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "config from the recording's header" in p.stderr and out.stat().st_size > 0
    assert "numpy" in mods and "trackballd.record.replayer" in mods
    # The header's config is read by record.configjson: no pydantic schema, and nothing
    # of the daemon, the stream server, HID, serial or the viewer.
    assert not mods & HEAVY - {"numpy"}, sorted(mods & HEAVY)
    unused = ("config", "daemon", "stream", "viewer", "devices.hid", "devices.serial")
    assert not [m for m in _ours(mods) for u in unused if m.startswith(f"trackballd.{u}")]
    # nor the other formats' parsers, the hotplug watcher's sockets, the recorder (a log
    # without controls) or pathlib: what a log's replay does not run is not imported
    assert (
        not {
            "trackballd.devices.formats.hidrecorder",
            "trackballd.devices.formats.serialrec",
            "trackballd.devices.hotplug",
            "trackballd.devices.urls",
            "trackballd.record.recorder",
            "socket",
            "pathlib",
            "queue",
        }
        & mods
    ), sorted(mods)
    # and numpy's OpenBLAS starts one thread, not one a core: the replay calls no BLAS
    assert "OPENBLAS_NUM_THREADS=1" in mods


def test_replay_keeps_the_users_openblas_threads(tmp_path) -> None:
    log = capture_sim(tmp_path, "sim://demo?rate=1000", seconds=0.3)
    mods, p = _modules(
        tmp_path, "replay", str(log), "--out", "p.npz", env={"OPENBLAS_NUM_THREADS": "3"}
    )
    assert p.returncode == 0, p.stderr
    assert "OPENBLAS_NUM_THREADS=3" in mods


def test_replay_with_a_config_file_loads_the_schema(tmp_path) -> None:
    # The other side of the test above: --config is validated by the pydantic schema.
    log = capture_sim(tmp_path, "sim://demo?rate=1000", seconds=0.3)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[profiles.default]\nmode = "trackball"\n')
    mods, p = _modules(tmp_path, "replay", str(log), "--config", str(cfg), "--out", "p.npz")
    assert p.returncode == 0, p.stderr
    assert f"config from --config {cfg}" in p.stderr
    assert {"pydantic", "trackballd.config.schema"} <= mods


def test_every_command_is_built_by_the_modules_it_names(capsys) -> None:
    # COMMANDS and the modules' register() must agree: a command whose modules did not
    # build it would parse as an empty placeholder (no options, no func).
    for command in COMMANDS:
        with pytest.raises(SystemExit) as e:
            main([command, "--help"])
        assert e.value.code == 0
        usage = " ".join(capsys.readouterr().out.split("\n\n")[0].split())
        assert usage.startswith(f"usage: trackballd {command} [-h] "), usage


def test_top_level_help_lists_every_command_with_its_line(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    for command, (_modules, line) in COMMANDS.items():
        assert f"{command} {line}" in out, command
