"""The pose server: asyncio, Unix socket (0600) and optional loopback TCP.

Driven by the daemon from its event loop:

    server = PoseServer(unix_path=path, tcp=None, control_handler=handle)
    await server.start()
    server.publish(pose)                  # any rate; O(1) per client
    server.publish_status("mouse0", "lost", "unplugged")
    await server.close()                  # idempotent; clients get GOODBYE

Latest pose wins. `publish` encodes the pose once and drops it into each
client's slot for its target, replacing the one not yet written; one loop
callback per iteration then writes each client's slots in one `write`. A
client's transport is paused as soon as anything is left unsent (write
buffer high-water mark 0), so while it is slow nothing accumulates in user
space but one frame per target, and the kernel holds what `send_buffer`
allows (SO_SNDBUF; Linux doubles it and counts ~1 KiB of overhead per
write): a slow client gets the newest pose, never a backlog, and memory per
client is bounded. Frames that must not be dropped (device table, status,
ACK/ERROR) go into a short FIFO; a client that lets it overflow is
disconnected. A client that stays unwritable for `stall_timeout_s` is
dropped, as is one that closes; neither delays the others or the publisher.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import ipaddress
import logging
import os
import socket
import stat
import struct
import threading
import time
from collections import deque
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import Literal

from ..controller import Pose
from ..errors import ConfigError, ProtocolError, TrackballdError
from ..geometry import RigTForm
from . import protocol as P
from .paths import default_socket_path, prepare_socket_dir

log = logging.getLogger(__name__)

ControlHandler = Callable[[P.ControlMessage], Awaitable[None] | None]

# The direct path's write to a client socket (a module name, so the bench's stage probe
# can stamp it).
_write = os.write
# The per-pose path's names, bound once (protocol.py explains why).
_pack_pose = P._pack_pose_frame
_SYNC = P.SYNC
_POSE_TYPE = P._POSE_TYPE
_POSE_LEN = P._POSE_LEN
_POSE_FRAME_SIZE = P.POSE_FRAME_SIZE

_RELIABLE_CAP = 1024  # frames; device table + status + replies a client may be behind on
_CONTROL_QUEUE_CAP = 32  # control messages waiting for an async handler before reads pause
_CLOSE_GRACE_S = 0.5
_PEERCRED = struct.Struct("3i")  # pid, uid, gid


@dataclass(frozen=True, slots=True)
class ClientInfo:
    """What the server holds for one client (for logs, tests and `make soak`)."""

    peer: str
    open: bool
    frames_sent: int
    superseded: int
    pending_frames: int  # frames held in user space (one per target at most, plus reliable)
    buffered_bytes: int  # bytes the transport holds beyond the kernel
    paused: bool
    errors_sent: int


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _Client(asyncio.Protocol):
    """One connection. Server-owned state; all methods run on the server's loop."""

    # Slots: the per-pose path reads a dozen of these per client, often from cold caches.
    __slots__ = (
        "closing",
        "conn",
        "connected_at",
        "control_busy",
        "controls",
        "errors_sent",
        "fd",
        "filtered",
        "frames_sent",
        "heartbeat",
        "kind",
        "min_interval",
        "next_send",
        "open",
        "paused",
        "paused_since",
        "peer",
        "pending",
        "reading_paused",
        "reliable",
        "server",
        "spill",
        "subscription",
        "superseded",
        "timer",
        "transport",
        "was_open",
    )  # fmt: skip

    def __init__(self, server: PoseServer, kind: str) -> None:
        self.server = server
        self.kind = kind
        self.peer = kind
        self.conn = P.ServerConnection(token=server._token if kind == "tcp" else None)
        self.transport: asyncio.Transport | None = None
        self.open = False
        self.was_open = False
        self.closing = False
        self.pending: dict[int, bytes] = {}
        self.reliable: deque[bytes] = deque()
        self.heartbeat: bytes | None = None
        self.paused = False
        self.paused_since = 0.0
        self.connected_at = 0.0
        self.frames_sent = 0
        self.superseded = 0
        self.errors_sent = 0
        self.subscription = P.Subscribe(0)
        self.filtered = False  # the subscription names targets (else `wants` is always True)
        self.min_interval = 0.0
        self.next_send = 0.0
        self.timer: asyncio.TimerHandle | None = None
        self.controls: deque[P.ControlMessage] = deque()
        self.control_busy = False
        self.reading_paused = False
        self.fd = -1  # the socket's, for writes from a publisher's thread (write_now)
        self.spill = b""  # the unsent tail of a write_now: goes out first, through the loop

    # ----- asyncio.Protocol -------------------------------------------------
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        self.connected_at = self.server._loop_time()
        sock0 = transport.get_extra_info("socket")
        if sock0 is not None:
            self.fd = sock0.fileno()
        # Pause at the first unsent byte: latest-wins then happens in our slots,
        # not in an asyncio buffer of stale frames.
        transport.set_write_buffer_limits(high=0, low=0)
        sock = transport.get_extra_info("socket")
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.server.send_buffer)
        if self.kind == "unix" and sock is not None:
            try:
                pid, uid, _gid = _PEERCRED.unpack(
                    sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, _PEERCRED.size)
                )
                self.peer = f"unix pid {pid}"
                if uid not in (os.getuid(), 0):
                    self.fail(P.ErrorCode.AUTH_FAILED, f"uid {uid} may not use this socket")
                    return
            except OSError:
                pass
        else:
            addr = transport.get_extra_info("peername")
            if isinstance(addr, tuple):
                self.peer = f"tcp {addr[0]}:{addr[1]}"
        if not self.server._accept(self):
            self.fail(P.ErrorCode.TOO_MANY_CLIENTS, "too many clients; try again later")

    def data_received(self, data: bytes) -> None:
        if self.closing:
            return
        for ev in self.conn.receive_data(data):
            if isinstance(ev, P.ErrorOut):
                self.errors_sent += 1
                log.debug("%s: %s", self.peer, ev.message)
                if ev.fatal:
                    self.end(ev.frame)
                    return
                self.send_reliable(ev.frame)
            elif isinstance(ev, P.Opened):
                self.server._opened(self, ev.version)
            elif isinstance(ev, P.Subscribe):
                self.subscribe(ev)
            else:
                self.server._control(self, ev)
            if self.closing:
                return

    def eof_received(self) -> bool:
        return False  # close our side too: a client that hangs up is gone

    def connection_lost(self, exc: Exception | None) -> None:
        with self.server._lock:
            self.closing = True
            self.open = False
            if self.timer is not None:
                self.timer.cancel()
            self.pending.clear()
            self.reliable.clear()
            self.spill = b""
            self.server._forget(self, exc)

    def pause_writing(self) -> None:
        self.paused = True
        self.paused_since = self.server._loop_time()

    def resume_writing(self) -> None:
        with self.server._lock:
            self.paused = False
            self.flush()

    # ----- sending ------------------------------------------------------------
    def offer(self, target: int, frame: bytes, superseded: int = 0) -> None:
        """Latest wins: replace this target's unsent pose; keep publish order across targets.

        `superseded`: older poses of this target the publisher already dropped for it.
        """
        if self.filtered and not self.subscription.wants(target):
            return
        pending = self.pending
        if pending.pop(target, None) is not None:
            superseded += 1
        self.superseded += superseded
        pending[target] = frame

    def send_reliable(self, frame: bytes) -> None:
        with self.server._lock:
            if self.closing:
                return
            if len(self.reliable) >= _RELIABLE_CAP:
                self.fail(P.ErrorCode.TOO_SLOW, "client is not reading its replies")
                return
            self.reliable.append(frame)
            self.server._dirty()

    def write_now(self) -> None:
        """From the publisher's thread, server lock held: what is pending (replies, a new
        device, a status, a heartbeat, then the poses: `_flush`'s order) straight to the
        socket in one non-blocking write. When the loop must do it (paused, a rate limit,
        bytes already in the transport or a short write's tail waiting) it is left to the
        loop's flush, latest wins as ever. A short write's tail goes out next, via the loop."""
        t = self.transport
        if not self.pending and not self.reliable:
            return
        if (
            self.paused
            or self.closing
            or t is None
            or self.fd < 0
            or self.spill
            or self.min_interval
            or t.get_write_buffer_size()
            or t.is_closing()
        ):
            self.server._dirty()
            return
        frames = self.pending
        reliable = self.reliable
        if reliable or self.heartbeat is not None:
            parts = list(reliable)
            reliable.clear()
            if self.heartbeat is not None:
                parts.append(self.heartbeat)
                self.heartbeat = None
            parts.extend(frames.values())
            count = len(parts)
            data = b"".join(parts)
        else:  # the usual case: poses only, often one
            count = len(frames)
            data = b"".join(frames.values()) if count > 1 else next(iter(frames.values()))
        frames.clear()
        self.frames_sent += count
        try:
            n = _write(self.fd, data)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            n = 0  # a dead peer: the loop's write of the tail finds out and drops it
        if n < len(data):
            self.spill = data[n:]
            self.server._dirty()

    def flush(self) -> None:
        with self.server._lock:
            self._flush()

    def _flush(self) -> None:
        if self.paused or self.closing or self.transport is None:
            return
        parts: list[bytes] = []
        spill = self.spill
        if spill:
            parts.append(spill)  # counted in frames_sent when write_now took it
            self.spill = b""
        if self.reliable:
            parts.extend(self.reliable)
            self.reliable.clear()
        if self.heartbeat is not None:
            parts.append(self.heartbeat)
            self.heartbeat = None
        if self.pending:
            now = self.server._loop_time() if self.min_interval else 0.0
            if now < self.next_send:
                if self.timer is None:
                    self.timer = self.server._loop.call_at(self.next_send, self._timer_fired)
            else:
                if self.min_interval:
                    self.next_send = now + self.min_interval
                parts.extend(self.pending.values())
                self.pending.clear()
        if parts:
            self.frames_sent += len(parts) - (1 if parts[0] is spill else 0)
            self.transport.write(parts[0] if len(parts) == 1 else b"".join(parts))

    def _timer_fired(self) -> None:
        self.timer = None
        self.flush()

    def subscribe(self, sub: P.Subscribe) -> None:
        with self.server._lock:
            self._subscribe(sub)

    def _subscribe(self, sub: P.Subscribe) -> None:
        self.subscription = sub
        self.filtered = sub.target_mask != 0
        self.min_interval = 1.0 / sub.max_rate_hz if sub.max_rate_hz else 0.0
        self.next_send = 0.0
        for target in [t for t in self.pending if not sub.wants(t)]:
            del self.pending[target]
        self.send_reliable(P.encode_ack(sub.request_id, P.MsgType.SUBSCRIBE))

    def fail(self, code: P.ErrorCode, message: str) -> None:
        self.errors_sent += 1
        log.info("%s: dropped (%s: %s)", self.peer, code.name, message)
        self.end(P.encode_error(code, 0, 0, message))

    def end(self, frame: bytes | None) -> None:
        """Send a last frame and hang up; a client too stalled to take it is aborted."""
        with self.server._lock:
            self._end(frame)

    def _end(self, frame: bytes | None) -> None:
        if self.closing or self.transport is None:
            return
        self.closing = True
        self.open = False
        self.server._unpublish(self)
        self.pending.clear()
        t = self.transport
        if self.paused:
            t.abort()
            return
        if self.spill:
            t.write(self.spill)  # the rest of a frame already half sent
            self.spill = b""
        if self.reliable:
            t.write(b"".join(self.reliable))
            self.reliable.clear()
        if frame is not None:
            t.write(frame)
        t.close()
        # close() waits for the buffer to drain; a stalled peer would hold it forever.
        self.server._loop.call_later(_CLOSE_GRACE_S, t.abort)


class PoseServer:
    """Streams poses to clients; hands their control messages to `control_handler`.

    `unix_path`: None for `default_socket_path()`, False for no Unix socket.
    `tcp`: (host, port) or None; port 0 picks a free port (see `tcp_port`).
    A non-loopback host needs `token`; when `token` is set every TCP client
    must present it (Unix clients are authenticated by the socket's 0600 mode
    and their uid instead). All methods must be called from the server's event
    loop, except `publish_threadsafe`, `publish_now`, `publish_status` and
    `publish_state` (any thread; the server's lock orders them with the loop's work).
    """

    def __init__(
        self,
        unix_path: str | os.PathLike[str] | Literal[False] | None = None,
        tcp: tuple[str, int] | None = None,
        token: str | bytes | None = None,
        control_handler: ControlHandler | None = None,
        *,
        heartbeat_s: float = 1.0,
        stall_timeout_s: float = 30.0,
        hello_timeout_s: float = 5.0,
        max_clients: int = 256,
        send_buffer: int = 65536,
    ) -> None:
        if unix_path is False and tcp is None:
            raise ConfigError("the pose server needs a Unix socket path or a TCP address")
        self._unix_path: str | None = (
            None
            if unix_path is False
            else (os.fspath(unix_path) if unix_path is not None else default_socket_path())
        )
        if isinstance(token, str):
            token = token.encode("utf-8")
        if token is not None and not 1 <= len(token) <= P.MAX_TOKEN_BYTES:
            raise ConfigError(f"stream token must be 1..{P.MAX_TOKEN_BYTES} bytes")
        if tcp is not None:
            host, port = tcp
            if not 0 <= int(port) <= 65535:
                raise ConfigError(f"TCP port must be in 0..65535, got {port}")
            if not _is_loopback(host) and token is None:
                raise ConfigError(
                    f"TCP bind to non-loopback host {host!r} exposes poses and control "
                    "to the network; configure a token (or bind 127.0.0.1)"
                )
        if heartbeat_s <= 0 or stall_timeout_s <= 0 or hello_timeout_s <= 0:
            raise ConfigError("heartbeat, stall and hello timeouts must be positive")
        self._tcp = tcp
        self._token = token
        self.control_handler = control_handler
        self.heartbeat_s = heartbeat_s
        self.stall_timeout_s = stall_timeout_s
        self.hello_timeout_s = hello_timeout_s
        self.max_clients = max_clients
        self.send_buffer = send_buffer

        self._loop: asyncio.AbstractEventLoop = None  # type: ignore[assignment]  # set by start()
        self._servers: list[asyncio.AbstractServer] = []
        self._unix_ino: tuple[int, int] | None = None
        self._tcp_addr: tuple[str, int] | None = None
        self._all: dict[_Client, None] = {}  # in connection order
        self._open: list[_Client] = []
        self._state_frame: bytes | None = None
        # every target's pose for a client that connects (the daemon's; None: none sent)
        self.scene_provider: Callable[[], Sequence[RigTForm]] | None = None
        self._flush_handle: asyncio.Handle | None = None
        self._hb_task: asyncio.Task[None] | None = None
        self._started = False
        self._closed = False
        self._close_task: asyncio.Future[None] | None = None
        self._changed: asyncio.Event | None = None
        # Published state, replayed to each new client after WELCOME.
        self._device_index: dict[str, int] = {}
        self._device_frames: list[bytes] = []
        self._status_frames: dict[int, bytes] = {}
        self._last_pose: dict[int, bytes] = {}
        self._last_target = -1  # the newest key of _last_pose (-1: none yet)
        self._last_seq = 0
        # The device the last pose came from and its wire index (publish_pose_now's cache).
        self._dev_id: str | None = None
        self._dev_idx = 0
        self.published = 0
        self.dropped_clients = 0
        # Guards the published state and every client's slots and writes, so that a
        # publisher's thread may publish and write (`publish_now`) while the loop accepts,
        # answers and flushes. Re-entrant: publishing a new device sends its frame.
        self._lock = threading.RLock()
        self._loop_thread = -1

    # ----- lifecycle ----------------------------------------------------------
    async def start(self) -> None:
        if self._started:
            raise ProtocolError("PoseServer.start() called twice")
        self._started = True
        self._loop = asyncio.get_running_loop()
        self._loop_thread = threading.get_ident()
        self._changed = asyncio.Event()
        try:
            if self._unix_path is not None:
                await self._start_unix(self._unix_path)
            if self._tcp is not None:
                await self._start_tcp(*self._tcp)
        except BaseException:
            await self._stop_listening()
            raise
        self._hb_task = self._loop.create_task(self._housekeeping(), name="trackballd-heartbeat")

    async def _start_unix(self, path: str) -> None:
        prepare_socket_dir(path)
        _clear_stale_socket(path)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.bind(path)
            # Mode before listen(): until listen() nobody can connect, so no
            # window where the socket is reachable with the umask's mode.
            os.chmod(path, 0o600)
            st = os.stat(path)
            self._unix_ino = (st.st_dev, st.st_ino)
            sock.listen(64)
            sock.setblocking(False)
            srv = await self._loop.create_unix_server(lambda: _Client(self, "unix"), sock=sock)
        except OSError as e:
            sock.close()
            raise ProtocolError(f"cannot listen on {path}: {e}") from e
        self._servers.append(srv)
        log.info("pose stream on unix:%s", path)

    async def _start_tcp(self, host: str, port: int) -> None:
        try:
            srv = await self._loop.create_server(
                lambda: _Client(self, "tcp"), host, port, reuse_address=True
            )
        except OSError as e:
            raise ProtocolError(f"cannot listen on TCP {host}:{port}: {e}") from e
        self._servers.append(srv)
        addr = srv.sockets[0].getsockname()
        self._tcp_addr = (addr[0], addr[1])
        log.info(
            "pose stream on tcp:%s:%d%s",
            addr[0],
            addr[1],
            " (token required)" if self._token else "",
        )

    async def close(self) -> None:
        """Say GOODBYE to every client, stop listening, remove the socket file. Idempotent."""
        if self._close_task is None:
            self._close_task = asyncio.ensure_future(self._close())
        await asyncio.shield(self._close_task)

    async def _close(self) -> None:
        self._closed = True
        if self._hb_task is not None:
            self._hb_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._hb_task
        for srv in self._servers:
            srv.close()
        bye = P.encode_goodbye(P.GoodbyeCode.SHUTDOWN, "server shutting down")
        with self._lock:
            self._closed = True
            for c in list(self._all):
                c.end(bye)
        if self._all and self._changed is not None:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wait_until(lambda: not self._all), _CLOSE_GRACE_S * 2)
        for c in list(self._all):
            if c.transport is not None:
                c.transport.abort()
        await self._stop_listening()

    async def _stop_listening(self) -> None:
        for srv in self._servers:
            srv.close()
            with contextlib.suppress(Exception):
                await srv.wait_closed()
        self._servers.clear()
        path, ino = self._unix_path, self._unix_ino
        if path is not None and ino is not None:
            # Only our own file: a newer server may already have replaced it.
            with contextlib.suppress(OSError):
                st = os.lstat(path)
                if (st.st_dev, st.st_ino) == ino:
                    os.unlink(path)
            self._unix_ino = None

    async def __aenter__(self) -> PoseServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # ----- publishing ---------------------------------------------------------
    def publish(self, pose: Pose, *, superseded: int = 0) -> None:
        """Offer `pose` to every client; never blocks. Latest wins per (client, target).

        `superseded` counts the poses of this target computed since the last publish
        and never offered (the daemon publishes only each drain's newest): clients see
        them in their heartbeats' superseded count, as if this server had dropped them.
        """
        with self._lock:
            if self._closed:
                return
            self._publish(pose, superseded)
            if self._open:
                self._dirty()

    def publish_now(self, poses: list[tuple[Pose, int]]) -> None:
        """From any thread: `publish` each (pose, superseded), then write them to every
        client at once, from this thread, without waiting for the loop (`_Client.write_now`;
        a client that cannot take them now gets them from the loop, latest wins as ever).
        For a publisher that computes poses where its readings arrive (the daemon)."""
        if len(poses) == 1:
            self.publish_pose_now(*poses[0])
            return
        with self._lock:
            if self._closed:
                return
            for pose, superseded in poses:
                self._publish(pose, superseded)
            for c in self._open:
                c.write_now()

    def publish_pose_now(self, pose: Pose, superseded: int = 0) -> None:
        """`publish_now([(pose, superseded)])` without building the list (the daemon's
        per-batch call): `_publish` then each client's `write_now`, inlined for the usual
        client (nothing else pending, writable, no filter or rate limit), which gets the
        frame in one os.write of its own; any other goes through `offer` and `write_now`.
        Same frames, same order, same counts.

        Every line here runs once a pose with the caches cold (the thread slept since the
        last one): ~1 us a Python call or a dict probe at 1 kHz on this VM, so it makes
        as few of either as it can (bench/results/stream.md). Where stream/_wire.c is
        built, the class's method is its C twin, which hands any case but the usual one
        to this (`_install_publisher`)."""
        with self._lock:
            if self._closed:
                return
            dev = pose.device_id
            if dev is self._dev_id:  # the usual: one device publishes
                idx = self._dev_idx
            else:
                known = self._device_index.get(dev)
                idx = self._add_device(dev) if known is None else known
                self._dev_id = dev
                self._dev_idx = idx
            (tx, ty, tz), (w, x, y, z) = pose.rbt
            target = pose.target
            seq = pose.seq
            try:
                frame = _pack_pose(_SYNC, _POSE_TYPE, _POSE_LEN, seq, pose.t_ns, idx, target,
                                   tx, ty, tz, w, x, y, z)  # fmt: skip
            except struct.error:
                frame = P.encode_pose_of(pose, idx)  # raises the ValueError that says why
            for c in self._open:
                # Not the transport's get_write_buffer_size() or is_closing() (two Python
                # calls): `paused` says its buffer holds bytes (the high-water mark is 0, so
                # a write it cannot finish pauses us at once, under this lock), `closing`
                # that we closed it. What asyncio closes itself on a socket error we learn in
                # connection_lost, before it closes the fd: a write meanwhile fails, or
                # reaches a peer that is going away.
                if (
                    c.pending
                    or c.reliable
                    or c.heartbeat is not None
                    or c.filtered
                    or c.paused
                    or c.closing
                    or c.spill
                    or c.min_interval
                    or c.fd < 0
                ):
                    c.offer(target, frame, superseded)
                    c.write_now()
                    continue
                try:
                    n = _write(c.fd, frame)
                except (BlockingIOError, InterruptedError):
                    n = 0
                except OSError:
                    n = 0  # a dead peer: the loop's write of the tail finds out and drops it
                if superseded:
                    c.superseded += superseded
                c.frames_sent += 1
                if n < _POSE_FRAME_SIZE:
                    c.spill = frame[n:]
                    self._dirty()
            # The bookkeeping after the writes, off the pose's way to its clients (the lock
            # is held throughout: nobody sees the writes without it).
            last = self._last_pose
            if target != self._last_target:  # else it is the newest key already
                last.pop(target, None)
                self._last_target = target
            last[target] = frame
            self._last_seq = seq
            self.published += 1

    def _publish(self, pose: Pose, superseded: int) -> None:
        idx = self._device_index.get(pose.device_id)
        if idx is None:
            idx = self._add_device(pose.device_id)
        t, q = pose.rbt
        target = pose.target
        frame = P.encode_pose(pose.seq, pose.t_ns, idx, target, t, q)
        last = self._last_pose
        last.pop(target, None)
        last[target] = frame
        self._last_target = target
        self._last_seq = pose.seq
        self.published += 1
        for c in self._open:
            c.offer(target, frame, superseded)

    def publish_threadsafe(self, pose: Pose) -> None:
        """`publish` from another thread (wakes the loop; prefer batching on the loop)."""
        self._loop.call_soon_threadsafe(self.publish, pose)

    def publish_status(
        self, device_id: str, status: str, detail: str = "", t_ns: int | None = None
    ) -> None:
        """Tell clients a device is `connected`, `stale` or `lost`. Every change is delivered.
        May be called from a publisher's thread too."""
        with self._lock:
            if self._closed:
                return
            idx = self._device_index.get(device_id)
            if idx is None:
                idx = self._add_device(device_id)
            frame = P.encode_status(
                idx, str(status), detail, time.monotonic_ns() if t_ns is None else t_ns
            )
            self._status_frames[idx] = frame
            for c in self._open:
                c.send_reliable(frame)

    def publish_state(self, state: P.State) -> None:
        """The daemon's navigation state: to every client now and to each new one on
        connect (after its device table), so a viewer draws the daemon's scene and HUD.
        May be called from a publisher's thread too."""
        with self._lock:
            if self._closed:
                return
            frame = P.encode_state(state)
            if frame == self._state_frame:
                return
            self._state_frame = frame
            for c in self._open:
                c.send_reliable(frame)

    def publish_scene(self) -> None:
        """Every target's pose again (SCENE frames) to every client: after a reload that
        changed the scene, so viewers draw the new one instead of their old poses."""
        if self.scene_provider is None:
            return
        frames = P.encode_scene(self.scene_provider())
        with self._lock:
            if self._closed:
                return
            for c in self._open:
                for frame in frames:
                    c.send_reliable(frame)

    def _add_device(self, device_id: str) -> int:
        idx = len(self._device_frames)
        if idx > 0xFFFF:
            raise ValueError("more than 65536 devices")
        if len(device_id.encode("utf-8")) > P.MAX_NAME_BYTES:
            log.warning(
                "device id %r is over %d bytes; clients see it cut", device_id, P.MAX_NAME_BYTES
            )
        frame = P.encode_device(idx, device_id or "?")
        self._device_index[device_id] = idx
        self._device_frames.append(frame)
        for c in self._open:
            c.send_reliable(frame)
        return idx

    def _dirty(self) -> None:
        if self._flush_handle is None and not self._closed:
            if threading.get_ident() == self._loop_thread:
                self._flush_handle = self._loop.call_soon(self._flush_all)
            else:
                with contextlib.suppress(RuntimeError):  # the loop closed under a publisher
                    self._flush_handle = self._loop.call_soon_threadsafe(self._flush_all)

    def _flush_all(self) -> None:
        with self._lock:
            self._flush_handle = None
            for c in self._open:
                c._flush()

    def flush(self) -> None:
        """Write what is pending now rather than at the end of this loop iteration.

        For a publisher that has published a whole batch (the daemon, once per drain).
        """
        with self._lock:
            h = self._flush_handle
            if h is not None:
                h.cancel()
                self._flush_all()

    # ----- clients --------------------------------------------------------------
    def _loop_time(self) -> float:
        return self._loop.time()

    def _accept(self, c: _Client) -> bool:
        if self._closed or len(self._all) >= self.max_clients:
            return False
        self._all[c] = None
        self._notify()
        return True

    def _opened(self, c: _Client, version: int) -> None:
        with self._lock:
            self._opened_locked(c, version)

    def _opened_locked(self, c: _Client, version: int) -> None:
        c.open = c.was_open = True
        hb_ms = round(self.heartbeat_s * 1000)
        c.reliable.append(P.encode_welcome(version, hb_ms, time.monotonic_ns()))
        c.reliable.extend(self._device_frames)
        c.reliable.extend(self._status_frames.values())
        if self._state_frame is not None:
            c.reliable.append(self._state_frame)
        if self.scene_provider is not None:
            c.reliable.extend(P.encode_scene(self.scene_provider()))
        c.pending = dict(self._last_pose)  # a new viewer draws the current scene at once
        self._open.append(c)
        log.info("%s: connected (protocol v%d, %d clients)", c.peer, version, len(self._open))
        self._notify()
        self._dirty()

    def _unpublish(self, c: _Client) -> None:
        with self._lock:
            if c in self._open:
                self._open.remove(c)
                self._notify()

    def _forget(self, c: _Client, exc: Exception | None) -> None:
        self._unpublish(c)
        if c in self._all:
            del self._all[c]
            if c.was_open and not self._closed:
                self.dropped_clients += 1
                log.info("%s: gone%s", c.peer, f" ({exc})" if exc else "")
        self._notify()

    def _notify(self) -> None:
        if self._changed is not None:
            self._changed.set()

    async def _wait_until(self, cond: Callable[[], bool]) -> None:
        assert self._changed is not None
        while not cond():
            self._changed.clear()
            await self._changed.wait()

    async def wait_clients(self, count: int, timeout: float = 5.0) -> None:
        """Until exactly `count` clients have completed the handshake (tests, daemon start-up)."""
        await asyncio.wait_for(self._wait_until(lambda: len(self._open) == count), timeout)

    # ----- control ----------------------------------------------------------------
    def _control(self, c: _Client, msg: P.ControlMessage) -> None:
        if c.control_busy or c.controls:
            c.controls.append(msg)
            if len(c.controls) >= _CONTROL_QUEUE_CAP and c.transport and not c.reading_paused:
                c.reading_paused = True
                c.transport.pause_reading()
            return
        self._run_handler(c, msg)

    def _run_handler(self, c: _Client, msg: P.ControlMessage) -> None:
        mtype = _CONTROL_TYPES[type(msg)]
        handler = self.control_handler
        if handler is None:
            self._reply_error(c, msg, mtype, P.ErrorCode.REJECTED, "this server takes no control")
            return
        try:
            result = handler(msg)
        except Exception as e:
            self._handler_failed(c, msg, mtype, e)
            return
        if inspect.isawaitable(result):
            c.control_busy = True
            self._loop.create_task(self._await_handler(c, msg, mtype, result))
        else:
            c.send_reliable(P.encode_ack(msg.request_id, mtype))

    async def _await_handler(
        self, c: _Client, msg: P.ControlMessage, mtype: int, result: Awaitable[None]
    ) -> None:
        try:
            await result
        except asyncio.CancelledError:
            raise
        except Exception as e:
            self._handler_failed(c, msg, mtype, e)
        else:
            c.send_reliable(P.encode_ack(msg.request_id, mtype))
        finally:
            c.control_busy = False
        while c.controls and not c.control_busy and not c.closing:
            self._run_handler(c, c.controls.popleft())
        if c.reading_paused and len(c.controls) < _CONTROL_QUEUE_CAP // 2 and c.transport:
            c.reading_paused = False
            if not c.closing:
                c.transport.resume_reading()

    def _handler_failed(self, c: _Client, msg: P.ControlMessage, mtype: int, e: Exception) -> None:
        if isinstance(e, (TrackballdError, ValueError)):
            self._reply_error(c, msg, mtype, P.ErrorCode.REJECTED, str(e) or type(e).__name__)
        else:
            log.exception("control handler failed on %r", msg)
            self._reply_error(
                c, msg, mtype, P.ErrorCode.INTERNAL, f"internal error ({type(e).__name__})"
            )

    def _reply_error(
        self, c: _Client, msg: P.ControlMessage, mtype: int, code: P.ErrorCode, text: str
    ) -> None:
        c.errors_sent += 1
        c.send_reliable(P.encode_error(code, mtype, msg.request_id, text))

    # ----- housekeeping -----------------------------------------------------------
    async def _housekeeping(self) -> None:
        """Heartbeats, handshake timeouts, stalled clients."""
        while True:
            await asyncio.sleep(self.heartbeat_s)
            now = self._loop_time()
            t_ns = time.monotonic_ns()
            with self._lock:
                self._beat(now, t_ns)

    def _beat(self, now: float, t_ns: int) -> None:
        for c in list(self._all):
            if c.closing:
                continue
            if not c.open:
                if now - c.connected_at > self.hello_timeout_s:
                    c.fail(P.ErrorCode.TIMEOUT, "no HELLO in time")
                continue
            if c.paused and now - c.paused_since > self.stall_timeout_s:
                c.fail(P.ErrorCode.TIMEOUT, f"not reading for {self.stall_timeout_s:g} s")
                continue
            c.heartbeat = P.encode_heartbeat(t_ns, self._last_seq, c.superseded)
        self._dirty()

    # ----- introspection ------------------------------------------------------------
    @property
    def clients(self) -> int:
        """Clients past the handshake."""
        return len(self._open)

    @property
    def unix_path(self) -> str | None:
        return self._unix_path

    @property
    def tcp_address(self) -> tuple[str, int] | None:
        return self._tcp_addr

    @property
    def tcp_port(self) -> int | None:
        return self._tcp_addr[1] if self._tcp_addr else None

    @property
    def devices(self) -> dict[str, int]:
        return dict(self._device_index)

    def client_info(self) -> list[ClientInfo]:
        """One entry per connection, oldest first."""
        out = []
        for c in list(self._all):
            t = c.transport
            out.append(
                ClientInfo(
                    peer=c.peer,
                    open=c.open,
                    frames_sent=c.frames_sent,
                    superseded=c.superseded,
                    pending_frames=len(c.pending) + len(c.reliable),
                    buffered_bytes=t.get_write_buffer_size() if t is not None else 0,
                    paused=c.paused,
                    errors_sent=c.errors_sent,
                )
            )
        return out


_CONTROL_TYPES: dict[type, int] = {
    P.Reset: P.MsgType.RESET,
    P.SelectTarget: P.MsgType.SELECT_TARGET,
    P.SetMode: P.MsgType.SET_MODE,
    P.SetViewport: P.MsgType.SET_VIEWPORT,
    P.Navigate: P.MsgType.NAVIGATE,
}


def _clear_stale_socket(path: str) -> None:
    """Remove a dead server's socket file; refuse a live server's or a non-socket."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as e:
        raise ProtocolError(f"cannot use socket path {path}: {e}") from e
    if not stat.S_ISSOCK(st.st_mode):
        raise ProtocolError(f"{path} exists and is not a socket; move it away or choose --socket")
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    probe.settimeout(1.0)
    try:
        probe.connect(path)
    except (ConnectionRefusedError, FileNotFoundError):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        log.info("removed stale socket %s", path)
        return
    except OSError as e:
        raise ProtocolError(f"{path} is in use and not answering ({e}); is a server stuck?") from e
    finally:
        probe.close()
    raise ProtocolError(
        f"another trackballd server is listening on {path}; stop it or use --socket PATH"
    )


PY_PUBLISH_POSE_NOW = PoseServer.publish_pose_now  # the Python method, whichever runs


def _install_publisher() -> bool:
    """With stream/_wire.c built, `PoseServer.publish_pose_now` is its C method: the lock,
    the closed check and the usual case there (the Python's inline path, line for line),
    any other case passed on unchanged to the Python method above, which stays the
    fallback and the oracle (tests/stream/test_publish_native.py). A method, not a call
    from the Python one: at 1 kHz that frame and its `with` were ~2 us of the pose's way
    with the caches cold (docs/performance.md, the live path's eighth round)."""
    wire = P._wire
    if wire is None:
        return False
    PoseServer.publish_pose_now = wire.publisher(  # type: ignore[method-assign]
        PoseServer, _Client, PY_PUBLISH_POSE_NOW
    )
    return True


PUBLISH_IN_C = _install_publisher()
