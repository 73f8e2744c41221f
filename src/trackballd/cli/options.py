"""Options more than one command takes: the TCP token and HOST:PORT addresses.

One parser for each, so `tail`, `view` and `run` accept the same spellings
(`[::1]:7878` included) and read the token from the same places.
"""

from __future__ import annotations

import argparse
import os

from ..errors import ConfigError
from ..stream.paths import parse_hostport

TOKEN_ENV = "TRACKBALLD_TOKEN"


def add_token_options(p: argparse.ArgumentParser, *, allow_inline: bool = False) -> None:
    """`--token-file FILE` (and, for old scripts, `--token`); the default is $TRACKBALLD_TOKEN.

    A token on the command line is visible to every user in `ps`: the file or the
    environment is the way to pass it."""
    p.add_argument(
        "--token-file",
        metavar="FILE",
        help=f"file holding the TCP token (default: ${TOKEN_ENV}, if set)",
    )
    if allow_inline:
        p.add_argument(
            "--token",
            help=f"the TCP token itself (visible in ps: prefer --token-file or ${TOKEN_ENV})",
        )


def read_token(args: argparse.Namespace) -> str | None:
    """The token from --token, --token-file or $TRACKBALLD_TOKEN, in that order."""
    inline = getattr(args, "token", None)
    if inline:
        return str(inline)
    if args.token_file:
        try:
            with open(args.token_file, encoding="utf-8") as f:
                token = f.read().strip()
        except OSError as e:
            raise ConfigError(
                f"--token-file {args.token_file}: cannot read it ({e.strerror or e})"
            ) from None
        if not token:
            raise ConfigError(f"--token-file {args.token_file}: the file is empty")
        return token
    return os.environ.get(TOKEN_ENV) or None


def host_port(text: str, option: str, *, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """`HOST:PORT`, `[v6]:PORT` or `:PORT` for `option` -> (host, port); a ConfigError
    naming the option otherwise."""
    try:
        host, port = parse_hostport(text, default_host)
    except ValueError as e:
        raise ConfigError(f"{option} {text}: {e}") from None
    if port == 0:
        raise ConfigError(f"{option} {text}: port must be in 1..65535")
    return host, port


def tcp_arg(text: str) -> tuple[str, int]:
    """argparse `type=` for a client's `--tcp HOST:PORT`."""
    try:
        return host_port(text, "--tcp")
    except ConfigError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
