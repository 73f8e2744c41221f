"""`trackballd install`: put the udev rule, the systemd user unit and the example
configuration where the system looks for them: the rule as `trackballd devices
--udev-rules` prints it (config/70-trackballd.rules is the same text), the unit and
the example from the copies in the package (data/install/, links to config/).

    pipx install .              # or: pip install --user .
    trackballd install --udev --systemd --config

Each step prints what it does. What needs root (the udev rule) is done when the
destination is writable (as root, or into `--root DIR`); otherwise the exact
`sudo` command is printed and the step counts as not done (exit 1). Nothing is
run behind the user's back: reloading udev and enabling the unit are printed,
not executed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..errors import ConfigError

UDEV_RULES_DIR = Path("/etc/udev/rules.d")
RULE_NAME = "70-trackballd.rules"
UNIT_NAME = "trackballd.service"
EXAMPLE_NAME = "trackballd.toml"
_EXEC_START = "ExecStart=%h/.local/bin/trackballd run"


def packaged(name: str) -> str:
    """The text of one of the installable files shipped in the package."""
    res = resources.files("trackballd").joinpath("data", "install", name)
    try:
        return res.read_text(encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"{res}: missing from the package ({e}); reinstall trackballd") from None


def trackballd_command() -> str:
    """How systemd should start this trackballd: the script next to this interpreter
    (a venv's, pipx's, ~/.local/bin's), else `python -m trackballd`."""
    script = Path(sys.executable).parent / "trackballd"
    if script.is_file() and os.access(script, os.X_OK):
        return str(script)
    found = shutil.which("trackballd")
    if found:
        return str(Path(found).absolute())
    return f"{sys.executable} -m trackballd"


def unit_text(command: str) -> str:
    """The packaged unit with ExecStart pointing at `command` (the comments say why)."""
    text = packaged(UNIT_NAME)
    if _EXEC_START not in text:  # the packaged unit changed shape: keep it as it is
        return text
    return text.replace(_EXEC_START, f"ExecStart={command} run")


@dataclass(frozen=True)
class Step:
    what: str
    dest: Path
    text: str
    mode: int
    needs_root: bool
    keep_existing: bool  # a user's file (the config) is never replaced
    after: tuple[str, ...]  # commands to run afterwards, printed


def xdg_config_home() -> Path:
    """The directory `user_config_path` and systemd's user units live in."""
    from ..config import user_config_path

    user = user_config_path()
    if user is None:
        raise ConfigError("no home directory: cannot install the user's files")
    return user.parent.parent


def _under(root: Path | None, path: Path) -> Path:
    return path if root is None else root / path.relative_to(path.anchor)


def plan(
    *,
    udev: bool,
    systemd: bool,
    config: bool,
    root: Path | None = None,
    config_home: Path | None = None,
) -> list[Step]:
    """`config_home`: $XDG_CONFIG_HOME, default ~/.config (where systemd looks for user
    units and trackballd for its config)."""
    config_home = config_home or xdg_config_home()
    steps = []
    if udev:
        from ..devices.hid.backend import udev_rules_text

        steps.append(
            Step(
                "udev rule (hidraw access for the user at the seat)",
                _under(root, UDEV_RULES_DIR / RULE_NAME),
                udev_rules_text(),
                0o644,
                True,
                False,
                (
                    "sudo udevadm control --reload-rules && sudo udevadm trigger",
                    "then replug the device; 'trackballd devices' says 'open: yes'",
                ),
            )
        )
    if systemd:
        steps.append(
            Step(
                "systemd user unit",
                _under(root, config_home / "systemd" / "user" / UNIT_NAME),
                unit_text(trackballd_command()),
                0o644,
                False,
                False,
                (
                    "systemctl --user daemon-reload",
                    "systemctl --user enable --now trackballd.service",
                ),
            )
        )
    if config:
        user = config_home / "trackballd" / "config.toml"
        steps.append(
            Step(
                "example configuration",
                _under(root, user),
                packaged(EXAMPLE_NAME),
                0o644,
                False,
                True,
                (f"edit {user}; 'systemctl --user reload trackballd' applies it",),
            )
        )
    return steps


def _writable(dest: Path) -> bool:
    d = dest.parent
    while not d.exists():
        d = d.parent
    return os.access(d, os.W_OK) and (not dest.exists() or os.access(dest, os.W_OK))


def apply(steps: list[Step], *, dry_run: bool, out: object = None) -> int:
    """Do (or with `dry_run` only say) each step. 0 when all are done, 1 when some
    need root (their commands are printed)."""
    w = out or sys.stdout

    def say(msg: str) -> None:
        print(msg, file=w)  # type: ignore[arg-type]

    pending = 0
    for s in steps:
        exists = s.dest.exists()
        if exists and s.dest.is_file() and s.dest.read_text(encoding="utf-8") == s.text:
            say(f"{s.what}: {s.dest} is up to date")
            continue
        if exists and s.keep_existing:
            say(f"{s.what}: {s.dest} exists; left as it is (yours)")
            continue
        verb = "replace" if exists else "install"
        if not _writable(s.dest):
            pending += 1
            if s.needs_root:
                say(f"{s.what}: needs root to {verb} {s.dest}; run:")
                say(f"  sudo {trackballd_command()} install --udev")
                for cmd in s.after:
                    say(f"  {cmd}")
            else:
                say(f"{s.what}: cannot write {s.dest} (permission denied)")
            continue
        if dry_run:
            say(f"{s.what}: would {verb} {s.dest} (mode {s.mode:o})")
            continue
        s.dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = s.dest.with_name(f".{s.dest.name}.tmp{os.getpid()}")
        tmp.write_text(s.text, encoding="utf-8")
        tmp.chmod(s.mode)
        os.replace(tmp, s.dest)
        say(f"{s.what}: {'replaced' if exists else 'installed'} {s.dest}")
        for cmd in s.after:
            say(f"  next: {cmd}")
    return 1 if pending else 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "install",
        description=(
            "Copy the files trackballd ships in its package to where the system reads them: "
            f"--udev the rule {UDEV_RULES_DIR / RULE_NAME} (needs root: run it with sudo, or "
            "the command to run is printed), --systemd the user unit "
            f"~/.config/systemd/user/{UNIT_NAME} (as your user; ExecStart names this "
            "trackballd), --config the commented example as ~/.config/trackballd/config.toml "
            "(never over an existing one). Without a flag: all three. Prints every step and "
            "what to run next; exits 1 when a step needs root."
        ),
    )
    p.add_argument("--udev", action="store_true", help="the udev rule (hidraw access)")
    p.add_argument("--systemd", action="store_true", help="the systemd user unit")
    p.add_argument("--config", action="store_true", help="the example configuration")
    p.add_argument(
        "--root",
        type=Path,
        metavar="DIR",
        help="install under DIR instead of / (packaging, a chroot, a test)",
    )
    p.add_argument("--dry-run", action="store_true", help="say what would be done, do nothing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    udev, systemd, config = args.udev, args.systemd, args.config
    if not (udev or systemd or config):
        udev = systemd = config = True
    if args.root is not None and not args.root.is_dir():
        raise ConfigError(f"--root {args.root}: not a directory")
    if (
        (systemd or config)
        and args.root is None
        and os.geteuid() == 0
        and os.environ.get("SUDO_USER")
    ):
        raise ConfigError(
            "the unit and the config are your user's: run 'trackballd install --systemd "
            "--config' without sudo, and 'sudo trackballd install --udev' for the rule"
        )
    steps = plan(udev=udev, systemd=systemd, config=config, root=args.root)
    return apply(steps, dry_run=args.dry_run)
