"""A real `trackballd run --web ... --osc ...` on the simulated device: both outputs wired."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

from pythonosc.dispatcher import Dispatcher
from pythonosc.osc_server import BlockingOSCUDPServer
from websockets.sync.client import connect


def _recv(c: Any) -> dict[str, Any]:
    obj = json.loads(c.recv(timeout=10))
    assert isinstance(obj, dict)
    return obj


def test_daemon_serves_web_and_osc(tmp_path: Path) -> None:
    got: list[tuple[str, tuple[Any, ...]]] = []
    d = Dispatcher()
    d.set_default_handler(lambda address, *args: got.append((address, args)))
    osc = BlockingOSCUDPServer(("127.0.0.1", 0), d)
    osc.socket.settimeout(10)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[outputs.osc]\nbridge_quat = true\n")
    sock = tempfile.mktemp(prefix="tbwd", suffix=".sock", dir="/tmp")
    env = dict(os.environ, HOME=str(tmp_path), XDG_CONFIG_HOME=str(tmp_path / "xdg"))
    cmd = [sys.executable, "-m", "trackballd", "run", "--config", str(cfg), "--socket", sock]
    cmd += ["--device", "sim://spin?rate=250", "--web", "127.0.0.1:0"]
    cmd += ["--osc", str(osc.server_address[1])]
    proc = subprocess.Popen(
        cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env
    )
    lines: list[str] = []
    ready = threading.Event()
    port: list[int] = []

    def pump() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)
            m = re.search(r"web output on 127\.0\.0\.1:(\d+)", line)
            if m:
                port.append(int(m.group(1)))
            if "running:" in line:
                ready.set()
        ready.set()

    threading.Thread(target=pump, daemon=True).start()
    try:
        assert ready.wait(15) and port, "".join(lines)
        with connect(f"ws://127.0.0.1:{port[0]}/ws", open_timeout=10) as c:
            w = _recv(c)
            assert w["type"] == "welcome"
            assert w["state"]["mode"] == "arcball" and w["state"]["target"] == 1
            assert w["state"]["scene"]["eye"] == {"t": [0.0, 0.0, 4.0], "q": [1.0, 0.0, 0.0, 0.0]}
            seqs = []
            while len(seqs) < 20:
                m = _recv(c)
                if m["type"] == "pose":
                    seqs.append(m["seq"])
            assert seqs == sorted(seqs)
            c.send(json.dumps({"type": "mode", "mode": "trackball", "id": 3}))
            msgs = [_recv(c) for _ in range(400)]
            kinds = [(m["type"], m.get("mode")) for m in msgs if m["type"] in ("state", "ack")]
            assert ("state", "trackball") in kinds and ("ack", None) in kinds
        while len(got) < 10:
            osc.handle_request()
        addresses = {a for a, _ in got}
        assert addresses == {"/trackballd/pose", "/bridge/quat"}
        pose_args = next(args for a, args in got if a == "/trackballd/pose")
        assert pose_args[0] == "sim://spin" and pose_args[1] == 1
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
        osc.server_close()
    assert proc.returncode == 0, "".join(lines)
