"""The WebSocket output beside the Unix-socket PoseServer, in the same daemon, same run.

* Latency: a real `trackballd run --web` on the simulator at 1 kHz (read-stamped, as real
  hardware is); a PoseClient on the Unix socket and a `websockets` asyncio client on /ws,
  each in its own process, connected at the same time to the same daemon, record
  receive time - reading time for every pose. Goal: WebSocket p50/p99 within 2x the Unix
  stream's.
* CPU: the same daemon's CPU (one core) with no clients, with 10 Unix clients at 60 Hz
  (PoseClient max_rate_hz=60) and with 10 WebSocket clients at 60 Hz (?max_rate_hz=60).
* The built-in page's frame rate in headless Debian chromium (SwiftShader, software GL),
  when chromium and Playwright are installed.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.bench_daemon import _SCRIPT, _cpu_s
from bench.common import table

ROOT = Path(__file__).resolve().parent.parent
RATE_HZ = 1000
LAT_S = 5.0
CPU_S = 5.0
WARMUP_S = 1.0
ROUNDS = 3
CHROMIUM = "/usr/bin/chromium"


# ----- client processes -------------------------------------------------------------------
def _unix_client(path: str, out: str, seconds: float, n: int, rate: int) -> None:
    from trackballd.stream.client import PoseClient

    clients = [PoseClient(path, reconnect=False, max_rate_hz=rate) for _ in range(n)]
    for c in clients:
        c.connect(timeout=10)
    rows = []
    end = time.monotonic() + seconds
    c0 = clients[0]
    while time.monotonic() < end:
        if n == 1:
            p = c0.recv(timeout=0.5)
            if p is not None:
                rows.append((time.monotonic_ns() - p.t_ns) / 1e3)
        else:
            for c in clients:
                c.latest()  # drain without blocking; the count is what matters
            time.sleep(0.005)
    np.save(out, np.array(rows, dtype=np.float64))
    for c in clients:
        c.close()


def _ws_client(url: str, out: str, seconds: float, n: int, rate: int) -> None:
    from websockets.asyncio.client import connect

    lat: list[float] = []
    counts = [0] * n

    async def one(i: int) -> None:
        q = f"?max_rate_hz={rate}" if rate else ""
        async with connect(url + q, compression=None) as ws:
            end = time.monotonic() + seconds
            while True:
                left = end - time.monotonic()
                if left <= 0:
                    return
                try:
                    msg = await asyncio.wait_for(ws.recv(), left)
                except TimeoutError:
                    return
                now = time.monotonic_ns()
                m = json.loads(msg)
                if m.get("type") == "pose":
                    counts[i] += 1
                    if i == 0:
                        lat.append((now - m["t_ns"]) / 1e3)

    async def main() -> None:
        await asyncio.gather(*(one(i) for i in range(n)))

    asyncio.run(main())
    np.save(out, np.array(lat if n == 1 else counts, dtype=np.float64))


def _spawn(kind: str, addr: str, out: str, seconds: float, n: int = 1, rate: int = 0):
    args = ["--client", kind, addr, out, str(seconds), str(n), str(rate)]
    return subprocess.Popen(
        [sys.executable, "-m", "bench.bench_web", *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
    )


# ----- the daemon ---------------------------------------------------------------------------
class Daemon:
    def __init__(self, d: str) -> None:
        self.sock = os.path.join(d, "tb.sock")
        cfg = os.path.join(d, "c.toml")
        Path(cfg).write_text("[scene]\nsphere_radius = 1.0\n")
        self.log_path = os.path.join(d, "daemon.log")
        env = dict(os.environ, HOME=d, XDG_CONFIG_HOME=d)
        script = os.path.join(d, "bench.toml")
        Path(script).write_text(_SCRIPT)  # bench_daemon's: one pose per reading
        url = f"sim://script/{script}?rate={RATE_HZ}&stamp=read"
        cmd = [sys.executable, "-m", "trackballd", "run", "--config", cfg, "--socket", self.sock]
        cmd += ["--device", url, "--web", "127.0.0.1:0"]
        with open(self.log_path, "w") as log_file:
            self.proc = subprocess.Popen(cmd, env=env, stderr=log_file)
        deadline = time.monotonic() + 15
        while True:
            text = Path(self.log_path).read_text()
            m = re.search(r"web output on 127\.0\.0\.1:(\d+)", text)
            if m and "running:" in text:
                self.port = int(m.group(1))
                break
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("daemon did not start:\n" + text)
            time.sleep(0.05)

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/ws"

    @property
    def page_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    def cpu_during(self, seconds: float) -> float:
        c0, w0 = _cpu_s(self.proc.pid), time.monotonic()
        time.sleep(seconds)
        return (_cpu_s(self.proc.pid) - c0) / (time.monotonic() - w0) * 100

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)


def _pcts(xs: np.ndarray) -> tuple[float, float]:
    return float(np.percentile(xs, 50)), float(np.percentile(xs, 99))


def _latency_round(d: str, daemon: Daemon, k: int) -> tuple[np.ndarray, np.ndarray]:
    secs = WARMUP_S + LAT_S
    u_out, w_out = os.path.join(d, f"u{k}.npy"), os.path.join(d, f"w{k}.npy")
    u = _spawn("unix", daemon.sock, u_out, secs)
    w = _spawn("ws", daemon.ws_url, w_out, secs)
    u.wait(secs + 30)
    w.wait(secs + 30)
    # drop the warm-up: the first second's worth of poses
    return np.load(u_out)[RATE_HZ:], np.load(w_out)[RATE_HZ:]


def _latency(d: str, daemon: Daemon) -> list[list[str]]:
    """ROUNDS rounds; the medians over rounds (this VM stalls now and then, so one round's
    p99 says more about its neighbours than about us)."""
    rounds = [_latency_round(d, daemon, k) for k in range(ROUNDS)]
    u = np.array([_pcts(lu) for lu, _ in rounds])  # (round, [p50, p99])
    w = np.array([_pcts(lw) for _, lw in rounds])
    ratio = w / u
    (u50, u99), (w50, w99) = np.median(u, axis=0), np.median(w, axis=0)
    r50, r99 = np.median(ratio, axis=0)
    per_round = ", ".join(f"{a:.2f}x / {b:.2f}x" for a, b in ratio)
    n_u = np.mean([len(lu) for lu, _ in rounds]) / LAT_S
    n_w = np.mean([len(lw) for _, lw in rounds]) / LAT_S
    return [
        [
            "Unix socket, PoseClient",
            f"{u50:.0f} us",
            f"{u99:.0f} us",
            "1.00x / 1.00x",
            "",
            f"{n_u:.0f}/s",
        ],
        [
            "WebSocket /ws, websockets client (JSON)",
            f"{w50:.0f} us",
            f"{w99:.0f} us",
            f"{r50:.2f}x / {r99:.2f}x",
            per_round,
            f"{n_w:.0f}/s",
        ],
    ]


def _cpu(d: str, daemon: Daemon) -> list[list[str]]:
    rows = [["no clients", f"{daemon.cpu_during(CPU_S):.1f} %", "-"]]
    for kind, addr in (("unix", daemon.sock), ("ws", daemon.ws_url)):
        out = os.path.join(d, f"cpu-{kind}.npy")
        p = _spawn(kind, addr, out, WARMUP_S + CPU_S + 0.5, n=10, rate=60)
        time.sleep(WARMUP_S)
        cpu = daemon.cpu_during(CPU_S)
        p.wait(60)
        got = np.load(out)
        per = f"{got.mean() / (CPU_S + 0.5 + WARMUP_S):.0f}/s each" if kind == "ws" else "-"
        name = "10 Unix clients at 60 Hz" if kind == "unix" else "10 WebSocket clients at 60 Hz"
        rows.append([name, f"{cpu:.1f} %", per])
    return rows


def _page_fps(daemon: Daemon) -> list[list[str]]:
    if not os.access(CHROMIUM, os.X_OK):
        return [["-", f"skipped: {CHROMIUM} not installed"]]
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return [["-", "skipped: playwright not installed"]]
    rows = []
    profile = tempfile.mkdtemp(prefix="tb-bench-chromium-")
    with sync_playwright() as p:
        for w, h in ((640, 480), (1280, 720)):
            ctx = p.chromium.launch_persistent_context(
                profile,
                executable_path=CHROMIUM,
                headless=True,
                viewport={"width": w, "height": h},
                bypass_csp=True,
                args=[
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    "--no-first-run",
                    "--use-angle=swiftshader",
                    "--enable-unsafe-swiftshader",
                ],
            )
            page = ctx.new_page()
            page.goto(daemon.page_url)
            page.wait_for_function("window.trackballdView && window.trackballdView.connected")
            time.sleep(1.0)
            f0, t0 = page.evaluate("window.trackballdView.frames"), time.monotonic()
            time.sleep(3.0)
            f1, t1 = page.evaluate("window.trackballdView.frames"), time.monotonic()
            rows.append([f"{w}x{h}", f"{(f1 - f0) / (t1 - t0):.1f} fps"])
            ctx.close()
    return rows


def run() -> str:
    with tempfile.TemporaryDirectory() as d:
        daemon = Daemon(d)
        try:
            lat = _latency(d, daemon)
            cpu = _cpu(d, daemon)
            fps = _page_fps(daemon)
        finally:
            daemon.stop()
    load = os.getloadavg()[0]
    return "\n\n".join(
        [
            f"Real `trackballd run --web` on the simulator at {RATE_HZ} Hz, read-stamped, with "
            "bench_daemon's circle script (a pose per reading). Latency: "
            "receive time - reading time, both clients connected to the same daemon at the "
            f"same time, each in its own process, {LAT_S:g} s after {WARMUP_S:g} s warm-up, "
            f"{ROUNDS} rounds (medians of the rounds' percentiles and ratios). "
            "Goal: the WebSocket within 2x the Unix stream. The coalescing window (1000 us) "
            "gives ~1000 poses/s to a client that keeps up. Load average at the end: "
            f"{load:.1f} on {os.cpu_count()} cores (p99 is this shared VM's stalls).",
            table(["path", "p50", "p99", "ratio p50 / p99", "each round", "poses at client"], lat),
            f"Daemon CPU (one core) over {CPU_S:g} s, {RATE_HZ} Hz input, clients in one "
            "other process:",
            table(["clients", "daemon CPU", "WebSocket poses"], cpu),
            "The built-in page in headless Debian chromium (SwiftShader, software WebGL2), "
            "the same daemon streaming:",
            table(["canvas", "page frame rate"], fps),
        ]
    )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        kind, addr, out, secs, n, rate = sys.argv[2:8]
        fn = _unix_client if kind == "unix" else _ws_client
        fn(addr, out, float(secs), int(n), int(rate))
    else:
        print(run())
