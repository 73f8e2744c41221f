"""Where the pose socket lives, and parsing of `HOST:PORT`."""

from __future__ import annotations

import os
import stat

from ..errors import ProtocolError

SOCKET_NAME = "trackballd.sock"


def fallback_dir() -> str:
    """Where sockets go without XDG_RUNTIME_DIR: `/tmp/trackballd-UID`."""
    return f"/tmp/trackballd-{os.getuid()}"


def _ensure_private_dir(d: str) -> None:
    uid = os.getuid()
    try:
        os.mkdir(d, 0o700)
    except FileExistsError:
        pass
    except OSError as e:
        raise ProtocolError(f"cannot create {d} for the socket ({e}); set XDG_RUNTIME_DIR") from e
    st = os.lstat(d)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid or st.st_mode & 0o077:
        raise ProtocolError(
            f"{d} is not a private directory of uid {uid}; remove it or set XDG_RUNTIME_DIR"
        )


def default_socket_path(create: bool = True) -> str:
    """`$XDG_RUNTIME_DIR/trackballd.sock`; without XDG_RUNTIME_DIR, `/tmp/trackballd-UID/`.

    The fallback directory is created 0700 (with `create`, as the server does)
    and must belong to us: a directory someone else made in /tmp could let
    them replace the socket.
    """
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime:
        return os.path.join(runtime, SOCKET_NAME)
    d = fallback_dir()
    if create:
        _ensure_private_dir(d)
    return os.path.join(d, SOCKET_NAME)


def prepare_socket_dir(path: str) -> None:
    """Before a server binds `path`: the fallback directory is created and checked
    (a config names it without creating it: loading one has no side effects); any
    other directory must exist, and saying so beats bind()'s bare ENOENT."""
    parent = os.path.dirname(os.path.abspath(path))
    if parent == fallback_dir():
        _ensure_private_dir(parent)
    elif not os.path.isdir(parent):
        raise ProtocolError(f"socket {path}: directory {parent} does not exist")


def parse_hostport(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """`HOST:PORT`, `[v6]:PORT` or `:PORT` -> (host, port)."""
    host, sep, port_s = text.rpartition(":")
    if not sep:
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"port must be a number in 0..65535, got {port_s!r}") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"port must be in 0..65535, got {port}")
    return (host or default_host, port)
