"""The daemon end to end: device thread -> pipeline -> pose stream -> client.

Runs the real `trackballd run` in a subprocess at 1 kHz and 8 kHz input and
reads with the real `PoseClient`. Latency is the client's receive time minus
the reading's timestamp (both CLOCK_MONOTONIC, one machine). Devices: the
simulator stamping readings when its thread takes them (as the HID and serial
backends stamp real hardware's, and as the peer's producer stamps), the
simulator stamping its schedule (so its own sleep overshoot counts too), and a
writer process on a real pty read by the real pyserial transport. The peer is
a bare relay: a producer process writes 8-byte timestamps at the same rate
into a blocking Unix datagram socket, a relay process forwards each to the
receiver, which measures the same one-way latency. Dropped readings: what the
writer wrote (or the simulator generated) minus what the daemon's pipeline
took, from the daemon's own log. This VM stalls now and then, so the ratio is
the number to compare.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import table

ROOT = Path(__file__).resolve().parent.parent

DURATION_S = 6.0

_PRODUCER = r"""
import socket, struct, sys, time
rate, n, dst = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
tx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
period = 1.0 / rate
t0 = time.monotonic()
for i in range(n):
    delay = t0 + i * period - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    tx.sendto(struct.pack("<q", time.monotonic_ns()), dst)
tx.sendto(b"stop", dst)
"""

# A circle big and fast enough that every reading at 8 kHz moves the cursor
# (the built-in circle moves ~380 px/s, so most 8 kHz readings would be zero).
_SCRIPT = """
name = "bench"
loop = true
[[step]]
type = "circle"
radius = 3000
turns = 1
duration = 1.0
"""

# A serial trackball on a real pty writing the `text` protocol at a fixed rate, so the
# daemon's readings are stamped when its transport reads them, as a real device's are.
_PTY_TRACKBALL = r"""
import os, sys, time
rate, duration, link = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
master, slave = os.openpty()
os.symlink(os.ttyname(slave), link)
print("ready", flush=True)
sys.stdin.readline()  # wait for the daemon to open the port
period = 1.0 / rate
n = int(rate * duration)
t0 = time.monotonic()
for i in range(n):
    delay = t0 + i * period - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    os.write(master, b"3 0 1\n")
print(n, flush=True)
sys.stdin.readline()  # keep the pty open until the daemon has read it all
"""

# The simulator's own timer: how late a 200 us sleep ends here, at the daemon's slack.
_OVERSHOOT = r"""
import statistics, sys, time
from trackballd.daemon.service import tighten_timer_slack
tighten_timer_slack()
xs = []
for _ in range(3000):
    due = time.monotonic_ns() + 200_000
    time.sleep((due - time.monotonic_ns()) / 1e9)
    xs.append(time.monotonic_ns() - due)
print(statistics.median(xs) / 1e3)
"""

_TOTALS = re.compile(r"dev: (\d+) readings in")
_SKIPPED = re.compile(r"~(\d+) readings \(\d+ ms\) skipped")

_RELAY = r"""
import socket, sys
src = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM); src.bind(sys.argv[1])
dst = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
print("ready", flush=True)
while True:
    data = src.recv(64)
    if data == b"stop":
        break
    dst.sendto(data, sys.argv[2])
"""


def _pct(xs: list[float], p: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p / 100.0 * len(xs)))]


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds of the main (event loop) thread and of all other threads (the device
    reader; Python does not name OS threads, and the others are idle)."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        key = "loop" if int(task.name) == pid else "device"
        out[key] = out.get(key, 0.0) + cpu
    return out


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def bare_relay(rate_hz: int, duration_s: float) -> tuple[list[float], float]:
    """One-way latencies (us) and the producer's plus the relay's CPU (% of one core):
    the peer for CPU too, since it wakes once per message in each process."""
    with tempfile.TemporaryDirectory() as d:
        a, b = os.path.join(d, "a"), os.path.join(d, "b")
        rx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        rx.bind(b)
        relay = subprocess.Popen(
            [sys.executable, "-c", _RELAY, a, b], stdout=subprocess.PIPE, text=True
        )
        assert relay.stdout is not None
        relay.stdout.readline()
        n = int(rate_hz * duration_s)
        lat: list[float] = []
        # The producer is its own process, like a device thread is not our GIL's.
        prod = subprocess.Popen([sys.executable, "-c", _PRODUCER, str(rate_hz), str(n), a])
        rx.settimeout(2.0)
        cpu = float("nan")
        try:
            data = rx.recv(64)  # the first: both processes are past their start-up
            cpu0, w0 = _cpu_s(prod.pid) + _cpu_s(relay.pid), time.monotonic()
            while len(lat) < n - 1:
                data = rx.recv(64)
                lat.append((time.monotonic_ns() - struct.unpack("<q", data)[0]) / 1e3)
            with contextlib.suppress(OSError):  # the producer may be gone already
                cpu = (_cpu_s(prod.pid) + _cpu_s(relay.pid) - cpu0) / (time.monotonic() - w0)
        except TimeoutError:
            pass
        prod.wait(10)
        relay.wait(5)
        return lat, cpu * 100


DEVICES = {
    "sim": "simulated, read-stamped",
    "sim-schedule": "simulated, schedule-stamped",
    "pty": "serial pty (text)",
}


def sleep_overshoot_us() -> float:
    out = subprocess.run(
        [sys.executable, "-c", _OVERSHOOT], capture_output=True, text=True, check=True
    )
    return float(out.stdout)


def _connect(sock: str) -> Any:
    """A PoseClient on a daemon that is starting: retried for up to 10 s."""
    from trackballd.stream.client import PoseClient

    c = PoseClient(sock, reconnect=False)
    deadline = time.monotonic() + 10
    while True:
        try:
            c.connect(timeout=1)
            return c
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def daemon_run(
    rate_hz: int,
    duration_s: float,
    device: str = "sim",
    *,
    daemon_toml: str = "",
    env_extra: dict[str, str] | None = None,
    probe: str | None = None,
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as d:
        sock = os.path.join(d, "tb.sock")
        cfg = os.path.join(d, "c.toml")
        script = os.path.join(d, "bench.toml")
        Path(script).write_text(_SCRIPT)
        tty = None
        if device.startswith("sim"):
            stamp = "schedule" if device == "sim-schedule" else "read"
            url = f"sim://script/{script}?rate={rate_hz}&stamp={stamp}"
        else:
            link = os.path.join(d, "ttyTB")
            tty = subprocess.Popen(
                [sys.executable, "-c", _PTY_TRACKBALL, str(rate_hz), str(duration_s + 1.5), link],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
            assert tty.stdout is not None
            tty.stdout.readline()
            url = f"serial://{link}?protocol=text"
        Path(cfg).write_text(
            f'[[devices]]\nurl = "{url}"\nid = "dev"\n[scene]\nsphere_radius = 1.0\n'
            + (f"[daemon]\n{daemon_toml}\n" if daemon_toml else "")
        )
        env = dict(os.environ, HOME=d, XDG_CONFIG_HOME=d, **(env_extra or {}))
        log_path = os.path.join(d, "daemon.log")
        # With `probe`: the same daemon under bench/daemon_probe.py's stage stamps.
        main = ["-m", "bench.daemon_probe", probe] if probe else ["-m", "trackballd"]
        if probe:
            env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "src")])
        with open(log_path, "w") as log_file:
            proc = subprocess.Popen(
                [sys.executable, *main, "run", "--config", cfg, "--socket", sock],
                env=env,
                stderr=log_file,
            )
        written = 0
        try:
            c = _connect(sock)
            if tty is not None:
                assert tty.stdin is not None
                tty.stdin.write("go\n")
                tty.stdin.flush()
            # warm-up, then measure
            t_end = time.monotonic() + 1.0
            while time.monotonic() < t_end:
                c.recv(timeout=1)
            cpu0, w0 = _cpu_s(proc.pid), time.monotonic()
            th0 = _thread_cpu_s(proc.pid)
            lat: list[float] = []
            client_rows: list[tuple[int, int, int]] = []  # pose t_ns, recv returned, pose out
            gaps = 0
            last = None
            t_end = time.monotonic() + duration_s
            while time.monotonic() < t_end:
                p = c.recv(timeout=1)
                if p is None:
                    continue
                t_out = time.monotonic_ns()
                lat.append((t_out - p.t_ns) / 1e3)
                if probe:
                    client_rows.append((p.t_ns, int(c._last_rx * 1e9), t_out))
                if last is not None and p.seq != last + 1:
                    gaps += 1
                last = p.seq
            wall = time.monotonic() - w0
            cpu = (_cpu_s(proc.pid) - cpu0) / wall
            th1 = _thread_cpu_s(proc.pid)
            split = {k: (th1.get(k, 0.0) - th0.get(k, 0.0)) / wall * 100 for k in th1}
            rss = _rss_mb(proc.pid)
            if tty is not None:
                assert tty.stdout is not None and tty.stdin is not None
                written = int(tty.stdout.readline())  # the writer is done
                while c.recv(timeout=0.3) is not None:  # until the daemon has sent it all
                    pass
            c.close()
        finally:
            proc.terminate()
            proc.wait(10)
            if tty is not None:
                tty.kill()
                tty.wait(10)
        log_text = Path(log_path).read_text()
    m = _TOTALS.search(log_text)
    taken = int(m.group(1)) if m else -1
    # The simulator generates what it is read for, and logs what it had to skip.
    skipped = sum(int(n) for n in _SKIPPED.findall(log_text))
    dropped = written - taken if tty is not None else skipped
    return {
        "n": len(lat),
        "p50": statistics.median(lat),
        "p99": _pct(lat, 99),
        "cpu": cpu * 100,
        "rss": rss,
        "gaps": gaps,
        "loop_cpu": split.get("loop", 0.0),
        "dev_cpu": split.get("device", 0.0),
        "rate": len(lat) / duration_s,
        "taken": taken,
        "dropped": dropped if taken >= 0 else -1,
        "client_rows": client_rows,
        "lat": lat,
    }


# Our own peers, same run: the path before the direct one (every batch through the
# event loop), and the direct path with other coalescing windows (0: every read at once):
# the trade-off the default `daemon.coalesce_us` is chosen from.
SWEEP_US = (0, 250, 500, 1000)


def peers() -> list[tuple[str, str, dict[str, Any]]]:
    out: list[tuple[str, str, dict[str, Any]]] = [
        (
            "simulated, read-stamped, fed first (TRACKBALLD_NEWEST_FIRST=0)",
            "sim",
            {"env_extra": {"TRACKBALLD_NEWEST_FIRST": "0"}},
        ),
        (
            "simulated, read-stamped, loop path (TRACKBALLD_DIRECT_PATH=0)",
            "sim",
            {"env_extra": {"TRACKBALLD_DIRECT_PATH": "0"}},
        ),
    ]
    out.append(
        (
            # The web page's code is loop-only: its poses wait for the loop, the stream's
            # clients' do not (docs/architecture.md). No browser connected.
            "simulated, read-stamped, web page on",
            "sim",
            {"daemon_toml": '[outputs.websocket]\nenabled = true\nlisten = "127.0.0.1:0"'},
        )
    )
    for us in SWEEP_US:
        if us != _default_coalesce_us():
            label = f"simulated, read-stamped, coalesce_us = {us}"
            out.append((label, "sim", {"daemon_toml": f"coalesce_us = {us}"}))
    return out


def run() -> str:
    overshoot = sleep_overshoot_us()
    rows = []
    for rate in (1000, 8000):
        for label, device, kw in [
            *((lbl, dev, {}) for dev, lbl in DEVICES.items()),
            *peers(),
        ]:
            # The peer right before each row: on a shared VM the load drifts within a
            # minute, and a relay measured once per rate flattered or blamed later rows.
            bare, bare_cpu = bare_relay(rate, DURATION_S)
            b50, b99 = statistics.median(bare), _pct(bare, 99)
            dm = daemon_run(rate, DURATION_S, device, **kw)
            rows.append(
                [
                    label,
                    f"{rate} Hz",
                    f"{dm['p50']:.0f} us",
                    f"{dm['p99']:.0f} us",
                    f"{b50:.0f} us",
                    f"{b99:.0f} us",
                    f"{dm['p50'] / b50:.1f}x / {dm['p99'] / b99:.1f}x",
                    f"{dm['rate']:.0f}/s",
                    f"{dm['taken']} / {dm['dropped']}",
                    f"{dm['cpu']:.1f} % (loop {dm['loop_cpu']:.1f} %, device thread "
                    f"{dm['dev_cpu']:.1f} %)",
                    f"{bare_cpu:.1f} %",
                    f"{dm['cpu'] / bare_cpu:.2f}x",
                    f"{dm['rss']:.0f} MB",
                    f"{os.getloadavg()[0]:.1f}",
                ]
            )
    again = repeats()
    windows = tuple(sorted({*SWEEP_US, _default_coalesce_us()}))
    pool = pooled(1000, (_default_coalesce_us(),)) + pooled(8000, windows)
    with tempfile.TemporaryDirectory() as d:
        stages = [row for rate in (1000, 8000) for row in breakdown(rate, DURATION_S, d)]
    return (
        "Device thread -> pipeline -> Unix socket -> PoseClient, real daemon "
        f"subprocess with its default configuration (coalescing window "
        f"{_default_coalesce_us()} us; the direct path: the device thread computes the "
        "poses and writes them to the client itself, the event loop is not woken; a batch's "
        "newest pose goes out before the batch is fed when `Pipeline.newest` knows it), "
        f"{DURATION_S:.0f} s per row after 1 s warm-up, "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the end. "
        "Latency = client receive time - reading timestamp. *Read-stamped*: the "
        "simulator stamps readings when its thread takes them, as the HID and serial "
        "backends stamp real hardware's and as the bare relay's producer stamps its "
        "messages. *Schedule-stamped* (the simulator's default, deterministic): stamped "
        "with their scheduled time, so the simulator's own sleep overshoot counts too: "
        f"a 200 us sleep ends a median {overshoot:.0f} us late on this VM (1 us timer "
        "slack). *Serial pty*: a writer process on a real pty, read by the real pyserial "
        "transport. Bare relay = producer process -> blocking Unix datagram -> relay process ->"
        " receiver, same rate, measured right before each row; bare CPU is the producer's and "
        "the relay's, each waking once per message. The simulator generates its readings in the"
        " device thread, so that thread's CPU is the simulator's, not a real device's read "
        "loop. Poses at the client: the newest per coalescing window (latest wins; the rest are"
        " counted as superseded). Readings taken / dropped: what the daemon's pipeline took, "
        "from its log at exit, and what the writer "
        "wrote (or the simulator skipped) beyond that.\n\n"
        + table(
            [
                "device",
                "input rate",
                "daemon p50",
                "daemon p99",
                "bare p50",
                "bare p99",
                "ratio p50 / p99",
                "poses at client",
                "readings taken / dropped",
                "daemon CPU (one core)",
                "bare CPU",
                "CPU ratio",
                "daemon RSS",
                "load (1 min)",
            ],
            rows,
        )
        + "\n\n### Runs again\n\n"
        f"The default configuration and its fed-first peer, read-stamped, {REPEATS} more runs "
        f"each, alternating, {REPEAT_S:.0f} s a run, each beside its own bare relay run: "
        "p50 ratio to the relay (p99 ratio), the daemon's CPU / the relay's, the load "
        "average at the run's end; then the median over the runs, and the ratio of every "
        "run's samples pooled, the daemon's against the relay's.\n\n"
        + table(
            [
                "input rate",
                "path",
                "runs: p50 ratio (p99 ratio), CPU ratio @ load",
                "median p50 ratio",
                "median p99 ratio",
                "median CPU ratio",
                "pooled p50 / p99 ratio",
            ],
            again,
        )
        + "\n\n### Pooled\n\n"
        f"The relay and the daemon at each window, read-stamped, in {POOL_S:.0f} s slices "
        f"taken in turn, {POOL_ROUNDS} rounds (the order turning each round), every "
        "slice's samples pooled per peer: a daemon started once per window and held with "
        f"SIGSTOP while the others run, measured {POOL_SETTLE_S:.1f} s after its SIGCONT; "
        "the relay started for each slice, its first "
        f"{POOL_SETTLE_S:.1f} s left out alike. A VM stall then lands in a slice of each "
        "peer alike, where the single runs above can catch it in the daemon's run and not "
        "the relay's or the other way round (their p99 ratios moved 0.4-2.1x from run to "
        "run). CPU: all the process's threads, from /proc's schedstat, over the measured "
        "slices; the relay's is its two processes'. Samples: one per pose the client got "
        "(the newest of each window) against one per message.\n\n"
        + table(
            [
                "input rate",
                "coalesce_us",
                "daemon p50 / p99",
                "relay p50 / p99",
                "ratio p50 / p99",
                "CPU daemon / relay",
                "samples daemon / relay",
            ],
            pool,
        )
        + "\n\n### Breakdown\n\n"
        "Where one pose's time goes on the direct path, default configuration, the "
        "read-stamped simulator, a separate run of the same daemon under "
        "`bench/daemon_probe.py` (a `monotonic_ns` stamp as each stage begins and ends; "
        "the wrappers cost ~1 us each, so these rows are a breakdown, not the figures "
        "above). One row per pose the client received, joined to the batch that made it "
        "by its `t_ns`; the batches whose newest pose went out before they were fed, then "
        "(*fed first*) those `Pipeline.newest` could not answer for (a button edge, a rim "
        "crossing). After the write the device thread yields (`os.sched_yield`): the "
        "write woke the client onto this CPU, and it reads before the feeding, which is "
        "why the time after the write is longer than the feeding. Per-stage medians do "
        "not add up to the total's median.\n\n"
        + table(["rate", "stage", "p50 us", "p99 us"], stages)
    )


REPEATS = 3
REPEAT_S = 4.0


def repeats() -> list[list[str]]:
    """The headline row and its fed-first peer, several runs each, alternating."""
    paths = [
        ("newest first (default)", {}),
        ("fed first (TRACKBALLD_NEWEST_FIRST=0)", {"TRACKBALLD_NEWEST_FIRST": "0"}),
    ]
    out = []
    for rate in (1000, 8000):
        got: dict[str, list[tuple[float, float, float, float]]] = {p: [] for p, _ in paths}
        pool: dict[str, tuple[list[float], list[float]]] = {p: ([], []) for p, _ in paths}
        for _ in range(REPEATS):
            for name, env in paths:
                bare, bare_cpu = bare_relay(rate, REPEAT_S)
                dm = daemon_run(rate, REPEAT_S, "sim", env_extra=env)
                pool[name][0].extend(dm["lat"])
                pool[name][1].extend(bare)
                got[name].append(
                    (
                        dm["p50"] / statistics.median(bare),
                        dm["p99"] / _pct(bare, 99),
                        dm["cpu"] / bare_cpu,
                        os.getloadavg()[0],
                    )
                )
        for name, _ in paths:
            xs = got[name]
            ours, theirs = pool[name]
            out.append(
                [
                    f"{rate} Hz",
                    name,
                    ", ".join(f"{a:.2f}x ({b:.2f}x), {c:.2f}x @ {ld:.1f}" for a, b, c, ld in xs),
                    f"{statistics.median(x[0] for x in xs):.2f}x",
                    f"{statistics.median(x[1] for x in xs):.2f}x",
                    f"{statistics.median(x[2] for x in xs):.2f}x",
                    f"{statistics.median(ours) / statistics.median(theirs):.2f}x / "
                    f"{_pct(ours, 99) / _pct(theirs, 99):.2f}x",
                ]
            )
    return out


# Pooled: the relay and the daemon (at each window) measured in short slices taken in
# turn, many times over, and each one's samples pooled. A VM stall then falls on a slice
# of each alike, where a single run of each (the table above) can catch it in one and
# not the other: that is what moved the 8 kHz p99 ratio by 2x from run to run.
POOL_ROUNDS = 8
POOL_S = 1.0
POOL_SETTLE_S = 0.3  # after SIGCONT: the simulator skips what it missed, then runs on


def _sched_cpu_ns(pid: int) -> int:
    """CPU time of all the process's threads, ns (/proc's schedstat: finer than ticks)."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError, ValueError, IndexError):
            total += int((task / "schedstat").read_text().split()[0])
    return total


@contextlib.contextmanager
def _stopped_daemon(rate_hz: int, daemon_toml: str, d: str) -> Any:
    """A daemon on the read-stamped simulator with a connected client, SIGSTOPped: the
    caller SIGCONTs it for each slice it measures."""

    tag = str(abs(hash(daemon_toml)))
    sock, cfg, script = (os.path.join(d, f"{tag}.{x}") for x in ("sock", "toml", "gesture"))
    Path(script).write_text(_SCRIPT)
    Path(cfg).write_text(
        f'[[devices]]\nurl = "sim://script/{script}?rate={rate_hz}&stamp=read"\nid = "dev"\n'
        f"[scene]\nsphere_radius = 1.0\n[daemon]\n{daemon_toml}\n"
    )
    env = dict(os.environ, HOME=d, XDG_CONFIG_HOME=d)
    with open(os.path.join(d, f"{tag}.log"), "w") as log_file:
        proc = subprocess.Popen(
            [sys.executable, "-m", "trackballd", "run", "--config", cfg, "--socket", sock],
            env=env,
            stderr=log_file,
        )
    try:
        c = _connect(sock)
        # Stopped on purpose between slices: no heartbeat is missed (the client's check
        # would end the connection after 3 s of silence).
        c._hb_timeout = None
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:  # warm-up
            c.recv(timeout=1)
        os.kill(proc.pid, signal.SIGSTOP)
        yield proc, c
        c.close()
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGCONT)
        proc.terminate()
        proc.wait(10)


def _slice(proc: subprocess.Popen[bytes], c: Any) -> tuple[list[float], float]:
    """One slice of a stopped daemon: its latencies (us) and its CPU (% of one core)."""
    os.kill(proc.pid, signal.SIGCONT)
    try:
        t_end = time.monotonic() + POOL_SETTLE_S
        while time.monotonic() < t_end:
            c.recv(timeout=0.5)
        lat: list[float] = []
        cpu0, w0 = _sched_cpu_ns(proc.pid), time.monotonic_ns()
        t_end = time.monotonic() + POOL_S
        while time.monotonic() < t_end:
            p = c.recv(timeout=0.5)
            if p is not None:
                lat.append((time.monotonic_ns() - p.t_ns) / 1e3)
        cpu = (_sched_cpu_ns(proc.pid) - cpu0) / (time.monotonic_ns() - w0) * 100
    finally:
        os.kill(proc.pid, signal.SIGSTOP)
    return lat, cpu


def pooled(rate_hz: int, windows_us: tuple[int, ...]) -> list[list[str]]:
    """The relay and a daemon at each window, POOL_ROUNDS rounds of a POOL_S slice each
    (the order turning round by round), every slice's samples pooled per peer."""
    lat: dict[int, list[float]] = {us: [] for us in windows_us}
    cpu: dict[int, list[float]] = {us: [] for us in windows_us}
    bare: list[float] = []
    bare_cpu: list[float] = []
    with tempfile.TemporaryDirectory() as d, contextlib.ExitStack() as stack:
        daemons = {
            us: stack.enter_context(_stopped_daemon(rate_hz, f"coalesce_us = {us}", d))
            for us in windows_us
        }
        peers: list[int | None] = [None, *windows_us]  # None: the relay
        for k in range(POOL_ROUNDS):
            for who in peers[k % len(peers) :] + peers[: k % len(peers)]:
                if who is None:  # settled as the daemon is: its start-up left out too
                    b, bc = bare_relay(rate_hz, POOL_SETTLE_S + POOL_S)
                    bare += b[round(POOL_SETTLE_S * rate_hz) :]
                    bare_cpu.append(bc)
                else:
                    got, gc = _slice(*daemons[who])
                    lat[who] += got
                    cpu[who].append(gc)
    b50, b99 = statistics.median(bare), _pct(bare, 99)
    bc = statistics.fmean(bare_cpu)
    rows = []
    for us in windows_us:
        xs = lat[us]
        p50, p99, c = statistics.median(xs), _pct(xs, 99), statistics.fmean(cpu[us])
        mark = " (the default)" if us == _default_coalesce_us() else ""
        rows.append(
            [
                f"{rate_hz} Hz",
                f"{us} us{mark}",
                f"{p50:.0f} / {p99:.0f} us",
                f"{b50:.0f} / {b99:.0f} us",
                f"{p50 / b50:.2f}x / {p99 / b99:.2f}x",
                f"{c:.1f} % / {bc:.1f} % = {c / bc:.2f}x",
                f"{len(xs)} / {len(bare)}",
            ]
        )
    return rows


def _default_coalesce_us() -> int:
    from trackballd.config.schema import DaemonSection

    return DaemonSection().coalesce_us


# (name, from column, to column) of the probe's rows (bench/daemon_probe.py's COLUMNS);
# "client_rx" / "client_out" are the client's: its recv returned, the pose in the
# caller's hand. "per reading" divides by the batch's readings.
STAGES = [
    ("device read: wakeup + the read itself (the simulator generates the batch)",
     "reading_t_ns", "read_ret"),
    ("ReconnectingSource: coalescing bookkeeping, the batch handed on",
     "read_ret", "coalesced_ret"),
    ("the device thread to `_push_direct` (the generator, the loop in the thread)",
     "coalesced_ret", "push_in"),
    ("`_push_direct`: lock, checks", "push_in", "newest_in"),
    ("`Pipeline.newest`: the newest pose from the summed counts, before feeding",
     "newest_in", "newest_out"),
    ("to `publish_pose_now`", "newest_out", "publish_in"),
    ("`publish_pose_now`: lock, encode the pose, check the client can take it now",
     "publish_in", "write_in"),
    ("os.write: the frame to the client's socket (the syscall wakes the client)",
     "write_in", "write_out"),
    ("os.write returned -> the client's recv returned (kernel, client wakeup)",
     "write_out", "client_rx"),
    ("client: decode, the pose in the caller's hand (PoseClient)", "client_rx", "client_out"),
    ("total, reading stamped -> pose in the client's hand", "reading_t_ns", "client_out"),
    ("after the write (off the path): `_process`, feed + bookkeeping, every reading "
     "(when recording or inertia need the poses)", "process_in", "process_out"),
    ("  the same, per reading", "process_in", "process_out"),
    ("after the write (off the path): all of it (feed, state, recorder, ticks)",
     "write_out", "push_out"),
]  # fmt: skip

# A batch whose newest pose is not known before feeding (a button edge, a rim crossing):
# fed first, as before `Pipeline.newest`.
STAGES_FED_FIRST = [
    ("`_push_direct` to `_process` (lock, checks, `newest` says no)", "push_in", "process_in"),
    ("`_process`: feed + bookkeeping, every reading of the batch", "process_in", "process_out"),
    ("newest poses to `publish_now` / `publish_pose_now`", "process_out", "publish_in"),
    ("total, reading stamped -> pose in the client's hand", "reading_t_ns", "client_out"),
]


def breakdown(rate_hz: int, duration_s: float, d: str) -> list[list[str]]:
    """The default configuration's direct path, read-stamped, under the stage probe."""
    from bench.daemon_probe import COLUMNS

    out = os.path.join(d, f"probe{rate_hz}.npy")
    dm = daemon_run(rate_hz, duration_s, "sim", probe=out)
    stamps = np.load(out)
    col = {c: i for i, c in enumerate((*COLUMNS, "client_rx", "client_out"))}
    timed = [c for c in COLUMNS if c not in ("readings", "ahead", "advanced")]
    optional = ("newest_in", "newest_out", "process_in", "process_out")
    by_t = {int(r[0]): r for r in stamps}
    joined = []
    for t_ns, rx, t_out in dm["client_rows"]:
        r = by_t.get(t_ns)
        if r is None or r[col["readings"]] <= 0:
            continue
        if all(r[col[c]] for c in timed if c not in optional):
            joined.append([*r, rx, t_out])
    rows: list[list[str]] = []
    if not joined:
        return rows
    a = np.array(joined, dtype=np.int64)
    ahead = a[a[:, col["ahead"]] == 1]
    fed = a[a[:, col["ahead"]] == 0]
    for sel, stages, tag in ((ahead, STAGES, ""), (fed, STAGES_FED_FIRST, "fed first: ")):
        if not len(sel):
            continue
        n = sel[:, col["readings"]]
        for name, i, j in stages:
            has = (sel[:, col[i]] > 0) & (sel[:, col[j]] > 0)  # fed, or not (advanced)
            if not has.any():
                continue
            xs = (sel[has, col[j]] - sel[has, col[i]]) / 1e3
            if name.strip().startswith("the same, per reading"):
                xs = xs / n[has]
            p50, p99 = np.percentile(xs, [50, 99])
            rows.append([f"{rate_hz} Hz", tag + name, f"{p50:.1f}", f"{p99:.1f}"])
    n = a[:, col["readings"]]
    rows.append([f"{rate_hz} Hz", "readings per batch (median)", f"{np.median(n):.0f}", ""])
    rows.append(
        [
            f"{rate_hz} Hz",
            "poses sent before their batch was fed (`Pipeline.newest`)",
            f"{len(ahead) / len(a) * 100:.0f} %",
            "",
        ]
    )
    rows.append(
        [
            f"{rate_hz} Hz",
            "batches fed without making their superseded poses (`newest(advance=True)`)",
            f"{a[:, col['advanced']].sum() / len(a) * 100:.0f} %",
            "",
        ]
    )
    return rows
