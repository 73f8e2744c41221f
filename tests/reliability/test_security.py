"""Security: who can reach the daemon, and what input it will interpret.

Listening sockets are read from the kernel (/proc/net/tcp*, the daemon's fds), not
from the daemon's own log; modes from stat(2).
"""

from __future__ import annotations

import ast
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from trackballd.stream import protocol as P

from .conftest import DaemonFactory, tracebacks
from .helpers import (
    RawClient,
    drain_until_closed,
    record_result,
    rss_kb,
    tcp_listeners,
    unix_socket_mode,
)

SIM = '[[devices]]\nurl = "sim://circle?rate=500"\nid = "sim"\n'
TOKEN = "s3cret-token-for-tests-0123456789"
SRC = Path(__file__).resolve().parents[2] / "src" / "trackballd"


def test_unix_socket_is_0600_whatever_the_umask(daemon: DaemonFactory) -> None:
    old = os.umask(0)  # the daemon inherits it: a careless bind would make the socket 0777
    try:
        d = daemon(SIM)
    finally:
        os.umask(old)
    assert unix_socket_mode(d.socket) == 0o600
    assert tcp_listeners(d.proc.pid) == []  # no TCP unless configured


def _tcp_port(d) -> int:
    line = d.wait_log("pose stream on tcp:")
    return int(re.search(r"tcp:[^:]+:(\d+)", line).group(1))  # type: ignore[union-attr]


def test_tcp_binds_loopback_only(daemon: DaemonFactory) -> None:
    d = daemon(SIM + '[outputs.stream]\ntcp = "127.0.0.1:0"\n')
    port = _tcp_port(d)
    assert tcp_listeners(d.proc.pid) == [f"127.0.0.1:{port}"]
    with RawClient(tcp=("127.0.0.1", port)) as c:
        c.wait_poses(5)


def test_tcp_flag_without_a_host_stays_on_loopback(daemon: DaemonFactory) -> None:
    d = daemon(SIM, "--tcp", "localhost:0")
    port = _tcp_port(d)
    listeners = tcp_listeners(d.proc.pid)
    assert listeners and all(a.startswith(("127.", "[::1]")) for a in listeners), listeners
    assert port > 0


def _run_failing(tmp: Path, config: str) -> subprocess.CompletedProcess[str]:
    cfg = tmp / "bad.toml"
    cfg.write_text(config)
    env = dict(os.environ, HOME=str(tmp), XDG_CONFIG_HOME=str(tmp / "xdg"))
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "trackballd",
            "run",
            "--config",
            str(cfg),
            "--socket",
            str(tmp / "s"),
        ],
        capture_output=True,
        text=True,
        timeout=30,
        env=env,
    )


def test_non_loopback_tcp_without_a_token_is_refused(short_dir: Path) -> None:
    r = _run_failing(short_dir, SIM + '[outputs.stream]\ntcp = "0.0.0.0:0"\n')
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()[-1]
    assert err.startswith("trackballd run: error:") and "outputs.stream.token" in err, r.stderr
    assert "bad.toml" in err
    assert "Traceback" not in r.stderr


def _auth(port: int, token: bytes) -> list:
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    try:
        s.sendall(P.encode_hello(token))
        conn = P.ClientConnection()
        s.settimeout(5)
        out = []
        while not out:
            data = s.recv(65536)
            if not data:
                break
            out = conn.receive_data(data)
        return out
    finally:
        s.close()


def test_non_loopback_tcp_requires_the_configured_token(daemon: DaemonFactory) -> None:
    d = daemon(SIM + f'[outputs.stream]\ntcp = "0.0.0.0:0"\ntoken = "{TOKEN}"\n')
    port = _tcp_port(d)
    assert tcp_listeners(d.proc.pid) == [f"0.0.0.0:{port}"]
    for bad in (b"", b"wrong-token-wrong-token", TOKEN.encode()[:-1], TOKEN.encode() + b"x"):
        (reply,) = _auth(port, bad)[:1]
        assert isinstance(reply, P.ErrorReply) and reply.code == P.ErrorCode.AUTH_FAILED, bad
    with RawClient(tcp=("127.0.0.1", port), token=TOKEN.encode()) as c:
        c.wait_poses(5)
    # Unix clients are vouched for by the socket's mode and their uid, not the token.
    with RawClient(str(d.socket)) as u:
        u.wait_poses(5)
    assert tracebacks(d) == []


def test_a_configured_token_is_required_on_loopback_too(daemon: DaemonFactory) -> None:
    d = daemon(SIM + f'[outputs.stream]\ntcp = "127.0.0.1:0"\ntoken = "{TOKEN}"\n')
    port = _tcp_port(d)
    (reply,) = _auth(port, b"")[:1]
    assert isinstance(reply, P.ErrorReply) and reply.code == P.ErrorCode.AUTH_FAILED


def test_control_messages_are_size_capped(daemon: DaemonFactory) -> None:
    """Oversized frames are skipped as they arrive, never buffered: 16 MB of them leave
    the daemon's memory where it was, each gets OVER_CAP, and the connection goes on."""
    d = daemon(SIM)
    with RawClient(str(d.socket)) as c:
        c.wait_poses(10)
        rss0 = rss_kb(d.proc.pid)
        frame = (
            P.HEADER.pack(P.SYNC, P.MsgType.RESET, 0xFFFF) + P._REQ.pack(7) + b"\0" * (0xFFFF - 4)
        )
        n = 256
        for _ in range(n):
            c.send(frame)
        c.send(P.encode_reset(8))
        c.wait(lambda _e: any(a.request_id == 8 for a in c.of_type(P.Ack)), 20, "ACK #8")
        over = [e for e in c.of_type(P.ErrorReply) if e.code == P.ErrorCode.OVER_CAP]
        assert len(over) == n and all(e.request_id == 7 for e in over)
        rss1 = rss_kb(d.proc.pid)
        k = c.pose_count
        c.wait_poses(k + 20)
    assert rss1 - rss0 < 2048, (rss0, rss1)
    # A frame's header may also promise more than ever comes: the server waits for at most
    # one capped frame, then the hello timeout or EOF ends it.
    g = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    g.connect(str(d.socket))
    g.sendall(P.HEADER.pack(P.SYNC, P.MsgType.HELLO, 200) + b"TKBD")
    g.shutdown(socket.SHUT_WR)
    assert drain_until_closed(g) == b""
    g.close()
    record_result(
        "control size cap",
        frames=n,
        bytes_sent=n * len(frame),
        rss_kb={"before": rss0, "after": rss1},
    )


# ----- no code from input -----------------------------------------------------------------
FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__", "input"}
FORBIDDEN_MODULES = {"pickle", "cPickle", "dill", "marshal", "shelve", "yaml", "jsonpickle"}
# importlib.import_module only where the name comes from a fixed table in the same file:
# the CLI's COMMANDS, the device URL schemes' BACKENDS, the moved modules' MOVED; and
# _lazy.py, from the table of its own submodules a package __init__ passes it.
IMPORT_MODULE_ALLOWED = {
    "_lazy.py",
    "native.py",  # only the names in native.EXTENSIONS
    "cli/main.py",
    "devices/urls.py",
    "devices/_moved.py",
}


def scan_source(code: str, rel: str) -> list[str]:
    """Calls and imports that could run code from input, as `file:line: what`."""
    found = []
    for node in ast.walk(ast.parse(code, rel)):
        where = f"{rel}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.Import):
            found += [
                f"{where}: import {a.name}"
                for a in node.names
                if a.name.split(".")[0] in FORBIDDEN_MODULES
            ]
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module.split(".")[0] in FORBIDDEN_MODULES:
                found.append(f"{where}: from {node.module} import")
        elif isinstance(node, ast.Call):
            f = node.func
            name = (
                f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            )
            if isinstance(f, ast.Name) and name in FORBIDDEN_CALLS:
                found.append(f"{where}: {name}()")
            if isinstance(f, ast.Attribute) and name in ("system", "popen"):
                found.append(f"{where}: os.{name}()")
            if name == "import_module" and rel not in IMPORT_MODULE_ALLOWED:
                found.append(f"{where}: import_module()")
            for kw in node.keywords:
                if kw.arg == "shell" and not (
                    isinstance(kw.value, ast.Constant) and kw.value.value is False
                ):
                    found.append(f"{where}: shell=...")
            if isinstance(f, ast.Attribute) and name in ("load", "loads"):
                base = f.value.id if isinstance(f.value, ast.Name) else ""
                # numpy's load() unpickles unless allow_pickle=False
                if base in FORBIDDEN_MODULES or (base in ("np", "numpy") and name == "load"):
                    found.append(f"{where}: {base}.{name}()")
    return found


def test_no_pickle_eval_exec_of_any_input() -> None:
    files = sorted(SRC.rglob("*.py"))
    assert len(files) > 20
    found = [h for f in files for h in scan_source(f.read_text(), f.relative_to(SRC).as_posix())]
    assert found == []


def test_the_scan_can_fail() -> None:
    """The scanner finds what it looks for, so its empty result above means something."""
    code = (
        "import pickle\nimport os, subprocess\nfrom yaml import load\neval('1')\n"
        "os.system('x')\nsubprocess.run('x', shell=True)\nimport importlib\n"
        "importlib.import_module(name)\nimport numpy as np\nnp.load(f)\n"
    )
    assert len(scan_source(code, "probe.py")) == 7


@pytest.mark.parametrize("pattern", [r"\bpickle\b", r"\byaml\.load\b", r"\beval\(", r"\bexec\("])
def test_grep_src_for_code_execution(pattern: str) -> None:
    """The plain-text check the issue asks for, beside the AST scan."""
    hits = [
        f"{p.relative_to(SRC)}:{i}"
        for p in SRC.rglob("*.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if re.search(pattern, line) and not line.lstrip().startswith("#")
    ]
    assert hits == []
