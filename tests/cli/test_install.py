"""`trackballd install` into a temporary root: the packaged files land where the system
reads them, the unit starts this trackballd, a user's config is never replaced."""

from __future__ import annotations

import configparser
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_install_everything_into_a_root(cli, tmp_path) -> None:
    root = tmp_path / "root"
    root.mkdir()
    r = cli("install", "--udev", "--systemd", "--config", "--root", str(root))
    assert r.returncode == 0, r.stderr
    xdg = root / str(tmp_path / "xdg").lstrip("/")  # the cli fixture's XDG_CONFIG_HOME
    rule = root / "etc/udev/rules.d/70-trackballd.rules"
    unit = xdg / "systemd/user/trackballd.service"
    conf = xdg / "trackballd/config.toml"
    assert rule.read_text() == (REPO / "config/70-trackballd.rules").read_text()
    assert conf.read_text() == (REPO / "config/trackballd.toml").read_text()
    assert oct(rule.stat().st_mode & 0o777) == "0o644"
    # The unit starts the trackballd that installed it, by absolute path.
    p = configparser.ConfigParser(strict=False, interpolation=None)
    p.read(unit)
    exe, arg = p["Service"]["ExecStart"].split()
    assert arg == "run" and os.path.isabs(exe) and os.access(exe, os.X_OK)
    # Every step and what to run next is printed.
    for what in (str(rule), str(unit), str(conf), "udevadm control --reload-rules",
                 "systemctl --user enable --now trackballd.service"):  # fmt: skip
        assert what in r.stdout, r.stdout
    assert not (tmp_path / "xdg").exists()  # everything went under --root

    # Again: up to date; a config the user edited stays theirs.
    conf.write_text("[daemon]\nlog_level = 'debug'\n")
    r = cli("install", "--root", str(root))
    assert r.returncode == 0
    assert "is up to date" in r.stdout and "left as it is (yours)" in r.stdout
    assert conf.read_text() == "[daemon]\nlog_level = 'debug'\n"


def test_dry_run_writes_nothing(cli, tmp_path) -> None:
    root = tmp_path / "root"
    root.mkdir()
    r = cli("install", "--udev", "--root", str(root), "--dry-run")
    assert r.returncode == 0 and "would install" in r.stdout
    assert list(root.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere: cannot lack permission")
def test_what_needs_root_is_printed_not_failed(cli, tmp_path) -> None:
    root = tmp_path / "root"
    (root / "etc").mkdir(parents=True)
    (root / "etc").chmod(0o555)
    r = cli("install", "--udev", "--root", str(root))
    assert r.returncode == 1
    assert "needs root" in r.stdout and "sudo " in r.stdout and "install --udev" in r.stdout


def test_the_package_ships_one_copy_of_each_file() -> None:
    """One source for each: config/ for the unit and the example (the package's
    install/ files point to it; a wheel holds their contents), the generator for the rule."""
    inst = REPO / "src/trackballd/data/install"
    for name in ("trackballd.service", "trackballd.toml"):
        assert (inst / name).resolve() == (REPO / "config" / name).resolve()
    # The rule is generated (trackballd devices --udev-rules); config/ holds the same text.
    from trackballd.devices.hid.backend import udev_rules_text

    assert (REPO / "config/70-trackballd.rules").read_text() == udev_rules_text()


def test_licence_is_an_spdx_string() -> None:
    """A table is deprecated by setuptools and warns on every install."""
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
