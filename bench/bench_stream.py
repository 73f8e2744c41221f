"""Pose stream latency: PoseServer -> PoseClient beside a bare blocking-socket relay.

A producer thread ticks at 1 kHz or 8 kHz (sleeping between ticks; every
tick that is due when it wakes is produced, as a device thread drains every
pending report). Each tick is stamped with `time.monotonic_ns()`.

* bare relay: the producer thread `sendall`s each tick's 80-byte frame on a
  blocking Unix stream socket; the client process does blocking `recv` +
  `struct.unpack`.
* PoseServer: the producer hands each wakeup's ticks to the event loop with
  `call_soon_threadsafe`; the loop `publish`es them (latest wins per target)
  and `flush`es, as the daemon's loop path does; the client process iterates a
  `PoseClient`.
* PoseServer direct: the producer thread itself builds each Pose and calls
  `publish_pose_now` (one write to the client from this thread, no hand-off),
  then yields the CPU, as the daemon's device thread does.

The client runs in its own process (no GIL sharing with the server) and
records, per pose, its receive time on the same monotonic clock. Reported:
publish -> receive (stamped on the loop just before `publish`), tick ->
receive (including the thread hand-off), and the bare relay's tick ->
receive, with p50 / p99 and the ratio to the bare relay. This VM stalls now
and then, so only the ratio is comparable across runs.

Then the direct path again: runs again (each beside its own relay run), and pooled
slices (every peer set up once and driven in short slices in turn, their samples
pooled), where a second relay joins, one that yields after its `sendall`s as ours does
after its write, and our direct path with its producer's steps in Python (the C's A/B).
"""

from __future__ import annotations

import asyncio
import math
import os
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from bench.common import table
from trackballd.controller import Pose
from trackballd.controller.pose import new_pose, py_new_pose
from trackballd.geometry import RigTForm
from trackballd.stream import server as srv_mod
from trackballd.stream.client import PoseClient
from trackballd.stream.server import PoseServer

DURATION_S = 2.0
WARMUP_S = 0.3
STOP_TARGET = 0xFFFF
RATES = (1000, 8000)
ROOT = Path(__file__).resolve().parent.parent
_FRAME = struct.Struct("<BBHQqHH7d")
_yield = getattr(os, "sched_yield", lambda: None)


# ----- client process -----------------------------------------------------------------
def _client_main(mode: str, path: str, out: str) -> None:
    rows: list[tuple[int, int, int]] = []
    now = time.monotonic_ns
    if mode == "bare":
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(path)
        buf = b""
        size = _FRAME.size
        while True:
            data = s.recv(1 << 16)
            if not data:
                break
            t = now()
            buf += data
            n = len(buf) // size
            stop = False
            for i in range(n):
                _, _, _, seq, t_ns, _, target, *_ = _FRAME.unpack_from(buf, i * size)
                if target == STOP_TARGET:
                    stop = True
                    break
                rows.append((seq, t_ns, t))
            buf = buf[n * size :]
            if stop:
                break
    else:
        with PoseClient(path, reconnect=False) as c:
            for p in c:
                if p.target == STOP_TARGET:
                    break
                # _last_rx: when the read holding this pose returned (CLOCK_MONOTONIC, s);
                # the breakdown splits the kernel's delivery from the client's decoding.
                rows.append((p.seq, p.t_ns, now(), int(c._last_rx * 1e9)))
    width = 3 if mode == "bare" else 4
    np.save(out, np.array(rows, dtype=np.int64).reshape(-1, width))


# ----- producer ---------------------------------------------------------------------------
def _produce(rate: int, emit, stop_at: float, seq: int = 0) -> int:
    """Tick at `rate` until `stop_at`; `emit(list of (seq, tick_ns))` per wakeup. The
    ticks are numbered on from `seq`; the last one's number is returned."""
    period = 1.0 / rate
    nxt = time.monotonic()
    while True:
        now = time.monotonic()
        if now >= stop_at:
            return seq
        if now < nxt:
            time.sleep(nxt - now)
            continue
        batch = []
        while nxt <= now:
            seq += 1
            batch.append((seq, time.monotonic_ns()))
            nxt += period
        emit(batch)


def _spawn_client(mode: str, path: str, out: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "bench.bench_stream", "--client", mode, path, out],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
    )


def _run_bare(rate: int, d: str) -> np.ndarray:
    """One run of the bare relay: (seq, tick ns, receive ns) per message."""
    peer = _bare_peer(rate, d, "bare", yield_after=False)
    peer.seq = _produce(rate, peer.emit, time.monotonic() + DURATION_S)
    return peer.finish()


def _direct_emit(
    server: PoseServer, ident: RigTForm, python: bool = False
) -> Callable[[list[tuple[int, int]]], None]:
    """As the daemon's device thread publishes: one pose (the usual wakeup) with
    `publish_pose_now`, several with `publish_now`; poses built as the pipeline builds
    them (`new_pose`, not the dataclass __init__), then `os.sched_yield()`, as the daemon
    does after its write (the write's sync wakeup puts the client on this CPU, to run when
    the writer sleeps, as the bare relay's producer does right after its `sendall`). The
    producer calls this directly, as the relay's calls its `sendall` loop: no wrapper of
    the bench's in between. `python`: `publish_pose_now` and `new_pose` as their Python
    (server.PY_PUBLISH_POSE_NOW, pose.py_new_pose), for the C's A/B."""
    publish_pose_now = (
        partial(srv_mod.PY_PUBLISH_POSE_NOW, server) if python else server.publish_pose_now
    )
    make = py_new_pose if python else new_pose

    def emit(batch: list[tuple[int, int]]) -> None:
        if len(batch) == 1:
            seq, tick_ns = batch[0]
            publish_pose_now(make(seq, tick_ns, "bench", 1, ident))
        else:
            server.publish_now(
                [(make(seq, tick_ns, "bench", 1, ident), 0) for seq, tick_ns in batch]
            )
        _yield()

    return emit


_Served = tuple[asyncio.AbstractEventLoop, PoseServer, threading.Thread, subprocess.Popen[bytes]]


def _serve(path: str, out: str) -> _Served:
    """A PoseServer on a loop thread of its own, one PoseClient process connected."""
    loop = asyncio.new_event_loop()
    server = PoseServer(unix_path=path)
    t = threading.Thread(target=lambda: (asyncio.set_event_loop(loop), loop.run_forever()))
    t.start()
    asyncio.run_coroutine_threadsafe(server.start(), loop).result(10)
    proc = _spawn_client("server", path, out)
    asyncio.run_coroutine_threadsafe(server.wait_clients(1, 30), loop).result(35)
    return loop, server, t, proc


def _unserve(served: _Served, n: int) -> None:
    """The STOP pose after seq n, the client's exit, then the server and its loop closed."""
    loop, server, t, proc = served
    loop.call_soon_threadsafe(server.publish, Pose(n + 1, 0, "bench", STOP_TARGET, RigTForm()))
    proc.wait(30)
    asyncio.run_coroutine_threadsafe(server.close(), loop).result(10)
    loop.call_soon_threadsafe(loop.stop)
    t.join(10)
    loop.close()


def _run_server(rate: int, d: str, direct: bool = False) -> tuple[np.ndarray, dict[int, int], int]:
    path = os.path.join(d, f"srv{rate}{direct}.sock")
    out = os.path.join(d, f"srv{rate}{direct}.npy")
    served = _serve(path, out)
    loop, server = served[0], served[1]
    published: dict[int, int] = {}  # seq -> publish ns
    ident = RigTForm()

    def publish_batch(batch: list[tuple[int, int]]) -> None:
        for seq, tick_ns in batch:
            published[seq] = time.monotonic_ns()
            server.publish(new_pose(seq, tick_ns, "bench", 1, ident))
        server.flush()  # as the daemon's drain does: written now, not a loop turn later

    # The direct row stamps nothing per pose (tick -> receive, as the bare relay's): a
    # dict store a pose would count the bench's bookkeeping as the server's.
    n = _produce(
        rate,
        _direct_emit(server, ident)
        if direct
        else (lambda b: loop.call_soon_threadsafe(publish_batch, b)),
        time.monotonic() + DURATION_S,
    )
    _unserve(served, n)
    return np.load(out), published, n


def _run_instrumented(rate: int, d: str) -> list[list[str]]:
    """The PoseServer path again with a stamp at each stage, per pose (bench-only: the
    stamps cost ~1 us each, so these rows are a breakdown, not the headline figures)."""

    stamps: dict[int, list[int]] = {}  # seq -> [tick, publish start, publish end, write s, e]
    orig_flush = srv_mod._Client._flush
    now = time.monotonic_ns

    def flush(self: srv_mod._Client) -> None:
        seqs = [struct.unpack_from("<Q", f, 4)[0] for f in self.pending.values() if len(f) == 80]
        t0 = now()
        orig_flush(self)
        t1 = now()
        for sq in seqs:
            st = stamps.get(sq)
            if st is not None and len(st) == 3:
                st += [t0, t1]

    path = os.path.join(d, f"ins{rate}.sock")
    out = os.path.join(d, f"ins{rate}.npy")
    served = _serve(path, out)
    loop, server = served[0], served[1]
    srv_mod._Client._flush = flush  # type: ignore[method-assign]
    n = 0
    try:
        ident = RigTForm()

        def publish_batch(batch: list[tuple[int, int]]) -> None:
            for seq, tick_ns in batch:
                a = now()
                server.publish(new_pose(seq, tick_ns, "bench", 1, ident))
                stamps[seq] = [tick_ns, a, now()]
            server.flush()

        n = _produce(
            rate,
            lambda b: loop.call_soon_threadsafe(publish_batch, b),
            time.monotonic() + DURATION_S,
        )
    finally:
        _unserve(served, n)
        srv_mod._Client._flush = orig_flush  # type: ignore[method-assign]
    rows = _trim(np.load(out), n, rate)
    full = [(r, stamps[int(r[0])]) for r in rows if len(stamps.get(int(r[0]), ())) == 5]
    if not full:
        return []
    a = np.array([[*st, int(r[3]), int(r[2])] for r, st in full], dtype=np.int64)
    stages = [
        ("device thread -> loop callback (call_soon_threadsafe, loop wakeup)", 0, 1),
        ("publish(): encode the frame, offer it to each client", 1, 2),
        ("publish -> write: the rest of the batch until the flush", 2, 3),
        ("flush: join + transport.write (the send syscall; may include the client's wakeup)", 3, 4),
        ("write called -> client's recv returned (send, kernel, client wakeup)", 3, 5),
        ("client: decode the frame, hand the pose out", 5, 6),
        ("total, tick -> pose in the client's hand", 0, 6),
    ]
    out_rows = []
    for name, i, j in stages:
        p50, p99 = _pcts(a[:, j] - a[:, i])
        out_rows.append([f"{rate} Hz", name, f"{p50:.1f}", f"{p99:.1f}"])
    return out_rows


def _run_instrumented_direct(rate: int, d: str) -> list[list[str]]:
    """The publish_now path (the daemon's direct one) again, stamped at each stage."""

    stamps: dict[int, list[int]] = {}  # seq -> [tick, publish_now in, write in, write out]
    orig_write = srv_mod._write
    now = time.monotonic_ns

    def write(fd: int, data: bytes) -> int:
        t0 = now()
        n = orig_write(fd, data)
        t1 = now()
        for off in range(0, len(data) - 79, 80):
            if data[off + 1] == 2:  # a POSE frame (the stream here is poses only)
                st = stamps.get(struct.unpack_from("<Q", data, off + 4)[0])
                if st is not None and len(st) == 2:
                    st += [t0, t1]
        return n

    path = os.path.join(d, f"insd{rate}.sock")
    out = os.path.join(d, f"insd{rate}.npy")
    served = _serve(path, out)
    server = served[1]
    srv_mod._write = write  # type: ignore[assignment]
    n = 0
    try:
        ident = RigTForm()
        if srv_mod.PUBLISH_IN_C:
            # publish_pose_now's usual case (encode, checks, the write) is one C method
            # call: stamped around, as the write is otherwise.
            c_method = PoseServer.publish_pose_now

            def publish(pose: Pose, superseded: int = 0) -> None:
                t0 = now()
                c_method(server, pose, superseded)
                t1 = now()
                st = stamps.get(pose.seq)
                if st is not None and len(st) == 2:
                    st += [t0, t1]

            server.publish_pose_now = publish  # type: ignore[method-assign]
        emit = _direct_emit(server, ident)

        def publish_now(batch: list[tuple[int, int]]) -> None:
            a = now()
            for seq, tick_ns in batch:
                stamps[seq] = [tick_ns, a]
            emit(batch)

        n = _produce(rate, publish_now, time.monotonic() + DURATION_S)
    finally:
        _unserve(served, n)
        srv_mod._write = orig_write
    rows = _trim(np.load(out), n, rate)
    full = [(r, stamps[int(r[0])]) for r in rows if len(stamps.get(int(r[0]), ())) == 4]
    if not full:
        return []
    a = np.array([[*st, int(r[3]), int(r[2])] for r, st in full], dtype=np.int64)
    stages = [
        ("direct: tick -> the publisher called (the bench stamps the batch)", 0, 1),
        *(
            [
                ("direct: the bench builds the Pose", 1, 2),
                ("direct: publish_pose_now in C: lock, encode, checks, os.write", 2, 3),
                ("direct: C returned -> client's recv returned (kernel, client wakeup)", 3, 4),
            ]
            if srv_mod.PUBLISH_IN_C
            else [
                ("direct: the bench builds the Pose; publish_now: lock, encode, checks", 1, 2),
                ("direct: os.write (may include the client's wakeup)", 2, 3),
                ("direct: os.write returned -> client's recv returned (kernel, wakeup)", 3, 4),
            ]
        ),
        ("direct: client: decode the frame, hand the pose out", 4, 5),
        ("direct: total, tick -> pose in the client's hand", 0, 5),
    ]
    out_rows = []
    for name, i, j in stages:
        p50, p99 = _pcts(a[:, j] - a[:, i])
        out_rows.append([f"{rate} Hz", name, f"{p50:.1f}", f"{p99:.1f}"])
    return out_rows


def _pcts(lat_ns: np.ndarray) -> tuple[float, float]:
    p50, p99 = np.percentile(lat_ns, [50, 99])
    return float(p50) / 1e3, float(p99) / 1e3


def _thread_wake(rate: int) -> tuple[float, float]:
    """The floor under any thread -> thread hand-off here: the producer's ticks as 8-byte
    stamps through a pipe to a thread blocked in `os.read`, same process (so the GIL
    changes hands too, as it must for the loop). p50 / p99 us."""
    r, w = os.pipe()
    lat: list[int] = []

    def reader() -> None:
        while True:
            data = os.read(r, 8)
            t = time.monotonic_ns()
            (t0,) = struct.unpack("<q", data)
            if t0 == 0:
                return
            lat.append(t - t0)

    th = threading.Thread(target=reader)
    th.start()

    def emit(batch: list[tuple[int, int]]) -> None:
        os.write(w, struct.pack("<q", batch[-1][1]))

    _produce(rate, emit, time.monotonic() + DURATION_S)
    os.write(w, struct.pack("<q", 0))
    th.join(10)
    os.close(r)
    os.close(w)
    return _pcts(np.array(lat[int(WARMUP_S * rate) :], dtype=np.int64))


def _lock_wake(rate: int) -> tuple[float, float]:
    """The same floor through the cheapest wakeup Python has: a thread blocked in a
    `threading.Lock`'s acquire (a futex wait), released by the producer at each wakeup
    (which then waits for the stamp, so every release wakes a sleeping thread). p50 /
    p99 us."""
    go, done = threading.Lock(), threading.Lock()
    go.acquire()
    done.acquire()
    sent = [0, 1]  # [tick ns, running]
    lat: list[int] = []

    def waiter() -> None:
        while True:
            go.acquire()
            t = time.monotonic_ns()
            if not sent[1]:
                return
            lat.append(t - sent[0])
            done.release()

    th = threading.Thread(target=waiter)
    th.start()

    def emit(batch: list[tuple[int, int]]) -> None:
        sent[0] = batch[-1][1]
        go.release()
        done.acquire()

    _produce(rate, emit, time.monotonic() + DURATION_S)
    sent[1] = 0
    go.release()
    th.join(10)
    return _pcts(np.array(lat[int(WARMUP_S * rate) :], dtype=np.int64))


def _trim(rows: np.ndarray, n: int, rate: int) -> np.ndarray:
    skip = int(WARMUP_S * rate)
    return rows[(rows[:, 0] > skip) & (rows[:, 0] <= n)]


REPEATS = 5

# Pooled slices, as bench_daemon's: each peer set up once, then driven in short slices
# taken in turn, many times over, every slice's samples pooled per peer. A VM stall or a
# slow minute then falls on a slice of each peer alike, where a whole run of one peer
# takes it alone (the relay's own p50 moves 13-25 us run to run here).
POOL_S = 0.25
POOL_ROUNDS = 16  # after one round left out (warm-up)
POOL_SETTLE_S = 0.02  # each slice's first ticks, left out alike


class _Peer:
    """One side of the pooled comparison: its client process and its producer's emit."""

    def __init__(self, name: str, emit: Callable[[list[tuple[int, int]]], None]) -> None:
        self.name = name
        self.emit = emit
        self.seq = 0
        self.windows: list[tuple[int, int]] = []  # counted ticks: [start, end) ns
        self.finish: Callable[[], np.ndarray] = lambda: np.zeros((0, 3), np.int64)

    def slice(self, rate: int, counted: bool) -> None:
        start = time.monotonic_ns()
        self.seq = _produce(rate, self.emit, time.monotonic() + POOL_S, self.seq)
        if counted:
            self.windows.append((start + int(POOL_SETTLE_S * 1e9), time.monotonic_ns()))

    def latencies(self) -> np.ndarray:
        """tick -> pose in the client's hand (ns), for the ticks of the counted windows."""
        rows = self.finish()
        keep = np.zeros(len(rows), dtype=bool)
        for a, b in self.windows:
            keep |= (rows[:, 1] >= a) & (rows[:, 1] < b)
        return (rows[keep, 2] - rows[keep, 1]).astype(np.int64)


def _bare_peer(rate: int, d: str, name: str, yield_after: bool) -> _Peer:
    """The bare relay, its client connected; `yield_after`: `os.sched_yield()` after each
    wakeup's `sendall`s, as our direct path yields after its write."""
    path = os.path.join(d, f"{name}{rate}.sock")
    out = os.path.join(d, f"{name}{rate}.npy")
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    srv.bind(path)
    srv.listen(1)
    proc = _spawn_client("bare", path, out)
    conn, _ = srv.accept()
    pack = _FRAME.pack

    def emit(batch: list[tuple[int, int]]) -> None:
        for seq, t_ns in batch:
            conn.sendall(pack(0xB7, 2, 76, seq, t_ns, 0, 1, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
        if yield_after:
            _yield()

    peer = _Peer(name, emit)

    def finish() -> np.ndarray:
        conn.sendall(pack(0xB7, 2, 76, 0, 0, 0, STOP_TARGET, 0, 0, 0, 1, 0, 0, 0))
        proc.wait(30)
        conn.close()
        srv.close()
        os.unlink(path)  # the next peer of this name binds it again
        return np.load(out)

    peer.finish = finish
    return peer


def _direct_peer(rate: int, d: str, python: bool = False) -> _Peer:
    """PoseServer's direct path (the daemon's), its PoseClient connected; `python`: its
    producer's steps in Python (`_direct_emit`)."""
    name = "direct-python" if python else "direct"
    path = os.path.join(d, f"pool-{name}{rate}.sock")
    out = os.path.join(d, f"pool-{name}{rate}.npy")
    served = _serve(path, out)
    peer = _Peer(name, _direct_emit(served[1], RigTForm(), python))

    def finish() -> np.ndarray:
        _unserve(served, peer.seq)
        return np.load(out)[:, :3]

    peer.finish = finish
    return peer


def pooled(d: str) -> list[list[str]]:
    """The direct path against the bare relay, and against the relay that yields after
    its write as ours does, in pooled slices (POOL_ROUNDS rounds, the order turning)."""
    out = []
    for rate in RATES:
        peers = [
            _bare_peer(rate, d, "bare", False),
            _bare_peer(rate, d, "bare-yield", True),
            _direct_peer(rate, d),
        ]
        if srv_mod.PUBLISH_IN_C:  # else "direct" is the Python already
            peers.append(_direct_peer(rate, d, python=True))
        for r in range(POOL_ROUNDS + 1):
            for p in peers if r % 2 == 0 else peers[::-1]:
                p.slice(rate, counted=r > 0)
        lat = {p.name: p.latencies() for p in peers}
        b50, b99 = _pcts(lat["bare"])
        y50, y99 = _pcts(lat["bare-yield"])
        d50, d99 = _pcts(lat["direct"])
        py = lat.get("direct-python")
        p50, p99 = _pcts(py) if py is not None else (math.nan, math.nan)
        out.append(
            [
                f"{rate} Hz",
                f"{b50:.1f} / {b99:.1f} ({len(lat['bare'])})",
                f"{y50:.1f} / {y99:.1f} ({len(lat['bare-yield'])})",
                f"{d50:.1f} / {d99:.1f} ({len(lat['direct'])})",
                f"{d50 / b50:.2f}x / {d99 / b99:.2f}x",
                f"{d50 / y50:.2f}x / {d99 / y99:.2f}x",
                "-" if py is None else f"{p50:.1f} / {p99:.1f}: {p50 / b50:.2f}x, {p50 / y50:.2f}x",
            ]
        )
    return out


def repeats(d: str) -> list[list[str]]:
    """The direct path (the daemon's) again, `REPEATS` runs a rate, each right after its
    own bare relay run: one run's ratio moves with the VM (idle vCPUs wake slowly), the
    median over runs less."""
    out = []
    for rate in RATES:
        got = []
        pool_bare: list[np.ndarray] = []
        pool_direct: list[np.ndarray] = []
        for i in range(REPEATS):
            sub = os.path.join(d, f"again{rate}-{i}")  # fresh socket and output paths
            os.mkdir(sub)
            bare = _trim(_run_bare(rate, sub), int(rate * DURATION_S * 2), rate)
            b50, b99 = _pcts(bare[:, 2] - bare[:, 1])
            rows, _, n = _run_server(rate, sub, direct=True)
            rows = _trim(rows, n, rate)
            d50, d99 = _pcts(rows[:, 2] - rows[:, 1])
            got.append((d50, d99, b50, b99, os.getloadavg()[0]))
            pool_bare.append(bare[:, 2] - bare[:, 1])
            pool_direct.append(rows[:, 2] - rows[:, 1])
        pb50, pb99 = _pcts(np.concatenate(pool_bare))
        pd50, pd99 = _pcts(np.concatenate(pool_direct))
        out.append(
            [
                f"{rate} Hz",
                ", ".join(
                    f"{a:.1f} / {c:.1f} us: {a / c:.2f}x ({b / e:.2f}x) @ {ld:.1f}"
                    for a, b, c, e, ld in got
                ),
                f"{np.median([g[0] / g[2] for g in got]):.2f}x",
                f"{np.median([g[1] / g[3] for g in got]):.2f}x",
                f"{pd50:.1f} / {pd99:.1f} against {pb50:.1f} / {pb99:.1f} us: "
                f"{pd50 / pb50:.2f}x / {pd99 / pb99:.2f}x",
            ]
        )
    return out


def run() -> str:
    lines = []
    out_rows = []
    with tempfile.TemporaryDirectory(prefix="tbbench", dir="/tmp") as d:
        for rate in RATES:
            bare = _run_bare(rate, d)
            bare = _trim(bare, int(rate * DURATION_S * 2), rate)
            b50, b99 = _pcts(bare[:, 2] - bare[:, 1])
            rows, published, n = _run_server(rate, d)
            rows = _trim(rows, n, rate)
            pub = np.array([published[int(s)] for s in rows[:, 0]], dtype=np.int64)
            s50, s99 = _pcts(rows[:, 2] - pub)  # publish -> receive
            e50, e99 = _pcts(rows[:, 2] - rows[:, 1])  # tick -> receive
            h50, h99 = _pcts(pub - rows[:, 1])  # tick -> publish (thread hand-off)
            got = len(rows) / max(1, n - int(WARMUP_S * rate))
            drows, _, dn = _run_server(rate, d, direct=True)
            drows = _trim(drows, dn, rate)
            d50, d99 = _pcts(drows[:, 2] - drows[:, 1])  # tick -> receive, all in-thread
            dgot = len(drows) / max(1, dn - int(WARMUP_S * rate))
            out_rows += [
                [
                    f"{rate} Hz",
                    "bare blocking relay, tick -> recv",
                    f"{b50:.1f}",
                    f"{b99:.1f}",
                    "1.00",
                    f"{len(bare)}",
                ],
                [
                    f"{rate} Hz",
                    "PoseServer publish -> PoseClient",
                    f"{s50:.1f}",
                    f"{s99:.1f}",
                    f"{s50 / b50:.2f} (p99 {s99 / b99:.2f})",
                    f"{len(rows)} ({got:.0%} of published)",
                ],
                [
                    f"{rate} Hz",
                    "PoseServer tick -> PoseClient (incl. hand-off)",
                    f"{e50:.1f}",
                    f"{e99:.1f}",
                    f"{e50 / b50:.2f} (p99 {e99 / b99:.2f})",
                    "",
                ],
                [
                    f"{rate} Hz",
                    "PoseServer.publish_now in the producer thread -> PoseClient (no hand-off)",
                    f"{d50:.1f}",
                    f"{d99:.1f}",
                    f"{d50 / b50:.2f} (p99 {d99 / b99:.2f})",
                    f"{len(drows)} ({dgot:.0%} of published)",
                ],
                [
                    f"{rate} Hz",
                    "  of which thread -> loop hand-off",
                    f"{h50:.1f}",
                    f"{h99:.1f}",
                    "",
                    "",
                ],
                [
                    f"{rate} Hz",
                    "  floor: thread -> thread wakeup (pipe os.write -> blocked os.read)",
                    *(f"{x:.1f}" for x in _thread_wake(rate)),
                    "",
                    "",
                ],
                [
                    f"{rate} Hz",
                    "  floor: thread -> thread wakeup (a lock's release -> blocked acquire)",
                    *(f"{x:.1f}" for x in _lock_wake(rate)),
                    "",
                    "",
                ],
            ]
        again = repeats(d)
        pool = pooled(d)
        breakdown = [
            row
            for rate in RATES
            for row in (*_run_instrumented(rate, d), *_run_instrumented_direct(rate, d))
        ]
    lines.append(
        table(["rate", "path", "p50 us", "p99 us", "ratio p50 vs bare", "poses received"], out_rows)
    )
    lines.append(
        "\nLatest pose wins: when several ticks reach the loop in one wakeup only the "
        "newest is sent, so PoseServer delivers fewer poses than the bare relay at 8 kHz; "
        "each delivered pose's latency is counted. The direct path's producer builds each "
        "Pose (`new_pose`, as the pipeline does), calls `publish_pose_now` and then "
        "`os.sched_yield()`, as the daemon's device thread does (bench/results/daemon.md). "
        "Client in a separate process; "
        f"{DURATION_S:g} s per run after {WARMUP_S:g} s warm-up, "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the end."
    )
    lines += [
        "\n### Runs again\n",
        "`PoseServer.publish_now` in the producer thread -> `PoseClient` (the daemon's path), "
        f"{REPEATS} more runs a rate, each right after its own bare relay run: p50 ours / "
        "the relay's, the ratio (p99 ratio) and the load average at the run's end; then the "
        "medians over the runs; and every run's samples pooled, ours against the "
        "relay's (a stall in one run weighs as much as in any other).\n",
        table(
            ["rate", "runs", "median p50 ratio", "median p99 ratio", "pooled p50 / p99"],
            again,
        ),
    ]
    lines += [
        "\n### Pooled slices\n",
        "The direct path (the daemon's) against the bare relay, and against the relay "
        "that calls `os.sched_yield()` after its `sendall`s as ours does after its write "
        "(a stronger peer: the yield lets the client, woken onto this CPU, run at once). "
        f"Each peer set up once, then driven in {POOL_S:g} s slices taken in turn, "
        f"{POOL_ROUNDS} rounds after one left out (the order turning each round), each "
        f"slice's first {POOL_SETTLE_S * 1e3:.0f} ms left out alike, every slice's samples "
        "pooled per peer: a slow minute of the VM falls on each peer alike. p50 / p99 us "
        "(samples). The last column is our direct path again with its producer's two steps "
        "in their Python (`PY_PUBLISH_POSE_NOW`, `py_new_pose`), as without stream/_wire.c "
        "and controller/_native.c (the client's decode stays in C).\n",
        table(
            [
                "rate",
                "bare relay",
                "relay + sched_yield",
                "ours, direct",
                "ours / relay p50 / p99",
                "ours / yielding relay p50 / p99",
                "ours, producer in Python: p50 / p99, p50 / each relay's",
            ],
            pool,
        ),
    ]
    lines += [
        "\n### Breakdown\n",
        "Where one pose's time goes, PoseServer path, a separate run with a "
        "`perf_counter`-style `monotonic_ns` stamp at each stage (bench-only wrappers around "
        "the server's flush and the publisher; the client's stamp is when its `recv` "
        "returned). Per-stage medians do not add up to the total's median.\n",
        table(["rate", "stage", "p50 us", "p99 us"], breakdown),
    ]
    return "\n".join(lines)


def _pooled_again(times: int) -> None:
    """`--pooled N`: the pooled slices alone, N times, one line a rate and run."""
    for _ in range(times):
        with tempfile.TemporaryDirectory(prefix="tbbench", dir="/tmp") as d:
            for row in pooled(d):
                print(" | ".join(row), flush=True)


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--client":
        _client_main(sys.argv[2], sys.argv[3], sys.argv[4])
    elif len(sys.argv) == 3 and sys.argv[1] == "--pooled":
        _pooled_again(int(sys.argv[2]))
    else:
        print(run())
