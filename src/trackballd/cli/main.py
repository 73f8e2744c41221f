"""`trackballd` entry point: one sub-command per module in `COMMANDS`.

Each module defines `register(subparsers)`, which adds its parser and sets
`func` (called with the parsed namespace, returning an exit code).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import TrackballdError

COMMANDS = (
    "trackballd.cli.demo",
    "trackballd.cli.daemon_cmds",
    "trackballd.cli.view_cmds",
    "trackballd.cli.stream_cmds",
    "trackballd.cli.hid_cmds",
    "trackballd.cli.sim_cmds",
    "trackballd.cli.record_cmds",
    "trackballd.cli.install_cmds",
)

log = logging.getLogger("trackballd")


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
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    for p in sub.choices.values():
        # `trackballd run -v` as well as `trackballd -v run`; SUPPRESS keeps the value
        # given before the command when none comes after it.
        p.add_argument(
            "-v", "--verbose", action="count", default=argparse.SUPPRESS, help=argparse.SUPPRESS
        )
        p.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                       help=argparse.SUPPRESS)  # fmt: skip
    return parser


def _setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:
        # Ctrl-C at any point, the ~1 s of imports at start-up included: no traceback.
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
        return int(func(args) or 0)
    except TrackballdError as e:
        print(f"trackballd {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `trackballd tail | head`: the reader left; not an error.
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
