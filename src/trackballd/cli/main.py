"""`trackballd` entry point: one sub-command per entry in `COMMANDS`.

Each command's module defines `register(subparsers)`, which adds its parser(s) and sets
`func` (called with the parsed namespace, returning an exit code). A module is imported
only when its command is on the command line: `trackballd --help` lists the commands
from `COMMANDS` alone, and `trackballd replay ...` imports the replay code, not the
daemon's or the viewer's. The modules import what a command runs inside the function
that runs it, so a command's --help costs little more than argparse.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import TrackballdError

# Not `typing.TYPE_CHECKING`: type checkers treat any constant of that name alike, and
# `trackballd --help` then imports nothing but argparse (typing is ~4 ms to import).
TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any

# command -> (the modules whose register() build its parser, in order; its line in
# `trackballd --help`), in the order the help lists them.
COMMANDS: dict[str, tuple[tuple[str, ...], str]] = {
    "demo": (
        ("demo",),
        "the daemon on the simulated device, with the viewer (what 'make run' runs)",
    ),
    "run": (("daemon_cmds",), "run the daemon: read devices, stream poses"),
    "view": (
        ("view_cmds",),
        "show the poses in a 3D window (or drive a local controller with the mouse)",
    ),
    "render": (
        ("view_cmds",),
        "render a pose recording to an animated GIF or PNG frames (headless)",
    ),
    "tail": (("stream_cmds",), "print the poses a running daemon streams"),
    # evdev_cmds adds its backend to the parsers hid_cmds made
    "devices": (
        ("hid_cmds", "evdev_cmds"),
        "list HID pointing devices and whether trackballd may open them",
    ),
    "decode": (("hid_cmds", "evdev_cmds"), "decode a hid-recorder file into JSON readings"),
    "simulate-serial": (
        ("sim_cmds",),
        "play a gesture as a virtual serial trackball on a pty (prints the tty path)",
    ),
    "record": (
        ("record_cmds",),
        "record a device to a trackballd log, a hid-recorder or a serialrec file",
    ),
    "replay": (
        ("record_cmds",),
        "replay a recording through the pipeline (paced, or offline to a pose file)",
    ),
    "install": (
        ("install_cmds",),
        "install the udev rule, the systemd user unit, the example config",
    ),
}

if TYPE_CHECKING:
    _SubParsers = argparse._SubParsersAction[argparse.ArgumentParser]
else:
    _SubParsers = argparse._SubParsersAction


class _Commands(_SubParsers):
    """The sub-command action: each command starts as an empty parser holding its help
    line, and its modules' register() replace it with the real one when it is chosen."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._placeholders: set[str] = set()
        self._registered: set[str] = set()
        self._finished: set[str] = set()

    def declare(self, name: str, help: str) -> None:
        super().add_parser(name, help=help, add_help=False)
        self._placeholders.add(name)

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        if name in self._placeholders:  # a module's register() building a declared command
            self._placeholders.discard(name)
            del self._name_parser_map[name]
            kwargs.pop("help", None)  # COMMANDS has its help line
        return super().add_parser(name, **kwargs)

    def build(self, name: str) -> argparse.ArgumentParser:
        """The parser of command `name`, its modules registered first."""
        for module in COMMANDS[name][0]:
            if module not in self._registered:
                self._registered.add(module)
                importlib.import_module(f"{__package__}.{module}").register(self)
        for built, p in self._name_parser_map.items():
            if built in self._placeholders or built in self._finished:
                continue
            self._finished.add(built)
            # `trackballd run -v` as well as `trackballd -v run`; SUPPRESS keeps the value
            # given before the command when none comes after it.
            p.add_argument(
                "-v", "--verbose", action="count", default=argparse.SUPPRESS,
                help=argparse.SUPPRESS,
            )  # fmt: skip
            p.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                           help=argparse.SUPPRESS)  # fmt: skip
        return self._name_parser_map[name]

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        self.build(values[0])  # argparse has checked that it is one of COMMANDS
        super().__call__(parser, namespace, values, option_string)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="trackballd",
        description=(
            "Turn trackballs, mice, tablets and 3D mice into 3D rotations "
            "(arcball / trackball / rolling ball) and stream the poses."
        ),
        epilog="Run 'trackballd COMMAND --help' for a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"trackballd {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-vv: debug)"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", action=_Commands)
    assert isinstance(sub, _Commands)
    for name, (_modules, help_line) in COMMANDS.items():
        sub.declare(name, help_line)
    return parser


def _setup_logging(verbose: int, quiet: bool) -> None:
    import logging  # here: `--help` exits before it is needed

    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def _exit_now(code: int) -> None:
    """End the process without the interpreter's teardown, for a command that has closed
    what it wrote (`args.exit_now`; the real program only, `argv` None: an in-process
    caller gets its return). The teardown frees every object one by one, ~30 ms after an
    hour's replay (its poses, numpy); logging, stdout and stderr are flushed first, and a
    failing flush raises here as at any exit (a closed pipe: handled as in `_main`)."""
    import logging

    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:
        # Ctrl-C at any point, a command's imports at start-up included: no traceback.
        print("trackballd: interrupted", file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(args.verbose, args.quiet)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        code = int(func(args) or 0)
        if argv is None and getattr(args, "exit_now", False):
            _exit_now(code)
        return code
    except TrackballdError as e:
        print(f"trackballd {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `trackballd tail | head`: the reader left; not an error.
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
