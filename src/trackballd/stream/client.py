"""`PoseClient`: a synchronous pose-stream client for the viewer and scripts.

Plain blocking sockets, no asyncio: a render loop calls `latest()` once a
frame (never blocks, drains everything pending, newest pose per target); a
script iterates (`for pose in client`) and gets every pose the server sent,
in order. Server errors surface as `ProtocolError`. With `reconnect=True`
(the default) a server restart is survived: the client reconnects with
backoff and re-sends its subscription and viewport. Not thread-safe, except
`close()`, which may be called from another thread to end an iteration.
"""

from __future__ import annotations

import contextlib
import os
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from types import TracebackType

from ..controller import Pose
from ..errors import ProtocolError
from ..geometry import RigTForm
from . import protocol as P
from .paths import default_socket_path, parse_hostport

# One read takes up to this much (a stalled reader catches up in few reads), into a
# buffer allocated once: `sock.recv(256 KiB)` allocates and shrinks a 256 KiB bytes
# per call: ~30 us against ~5 us for `recv_into` (80-byte reads over a socketpair, this VM).
_RECV_SIZE = 1 << 18
_MIN_SILENCE_S = 0.3
# Reads wait in one blocking recv_into bounded by SO_RCVTIMEO, not poll() then a read:
# one syscall and one wakeup per pose instead of two (or three: a Python socket timeout
# polls again inside recv), ~5-7 us a pose on this VM (bench/results/stream.md). The
# timeout is set only when the wait is under it or twice it, to the largest
# power-of-two milliseconds not above the wait: at worst a wait ends early (by less than
# half) and the caller waits again.
_TIMEVAL = struct.Struct("@ll")
_DONTWAIT: int = getattr(socket, "MSG_DONTWAIT", 0)
_monotonic = time.monotonic
_lone_pose = P.lone_pose  # (C when stream/_wire.c is built: protocol.lone_pose)


def _quantize_wait(wait_s: float) -> float:
    """The receive timeout to arm for a wait of `wait_s` (> 0): a power-of-two count of
    milliseconds not above it (the same for most waits, so the option is seldom set),
    or the wait itself under 2 ms (at least 1 us: a zero timeout would mean forever)."""
    if wait_s < 0.002:
        return max(wait_s, 1e-6)
    ms = 1 << (int(wait_s * 1000).bit_length() - 1)
    return ms / 1000.0


_NO_RETRY = frozenset(
    {P.ErrorCode.AUTH_FAILED, P.ErrorCode.UNSUPPORTED_VERSION, P.ErrorCode.BAD_HELLO}
)


@dataclass(frozen=True, slots=True)
class DeviceState:
    """The last status the server reported for a device."""

    device: str
    status: str  # "connected" | "stale" | "lost"
    detail: str
    t_ns: int


def _tcp_connect(addr: tuple[str, int], timeout: float) -> socket.socket:
    """Like socket.create_connection, with a small receive buffer set before connect.

    TCP autotunes receive buffers to megabytes; a client that stalls would then
    read seconds of old poses before the newest. 64 KiB is ~800 poses.
    """
    err: OSError | None = None
    for family, kind, proto, _, sa in socket.getaddrinfo(*addr, type=socket.SOCK_STREAM):
        sock = socket.socket(family, kind, proto)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(timeout)
            sock.connect(sa)
            return sock
        except OSError as e:
            sock.close()
            err = e
    raise err or OSError(f"cannot resolve {addr[0]}")


class _Backoff:
    def __init__(self, initial: float, maximum: float) -> None:
        self.initial, self.maximum, self.next = initial, maximum, initial

    def delay(self) -> float:
        d = self.next
        self.next = min(self.maximum, d * 2.0)
        return d

    def reset(self) -> None:
        self.next = self.initial


class PoseClient:
    """Connects to a trackballd pose server over its Unix socket or TCP.

    `socket_path`: None (and no `tcp`) for `default_socket_path()`.
    `tcp`: (host, port) or "HOST:PORT". `token`: for TCP servers that need one.
    `max_rate_hz` / `targets`: ask the server for at most that many updates a
    second / only those targets (0..63), which saves both ends work when the
    reader is a 60 Hz window.
    """

    def __init__(
        self,
        socket_path: str | os.PathLike[str] | None = None,
        *,
        tcp: tuple[str, int] | str | None = None,
        token: str | bytes | None = None,
        reconnect: bool = True,
        max_rate_hz: int = 0,
        targets: Iterable[int] | None = None,
        queue_size: int = 4096,
        backoff_s: tuple[float, float] = (0.05, 2.0),
        io_timeout_s: float = 2.0,
        on_status: Callable[[DeviceState], None] | None = None,
    ) -> None:
        if socket_path is not None and tcp is not None:
            raise ValueError("give a socket path or a TCP address, not both")
        if isinstance(tcp, str):
            tcp = parse_hostport(tcp)
        self._tcp = tcp
        self._path = (
            None if tcp is not None else os.fspath(socket_path or default_socket_path(create=False))
        )
        self._token = token.encode("utf-8") if isinstance(token, str) else (token or b"")
        self.reconnect = reconnect
        self._targets = sorted(set(targets)) if targets else []
        self._mask = P.target_mask(self._targets)
        self._max_rate = max_rate_hz
        P.encode_subscribe(0, max_rate_hz, self._mask)  # validates now, not on connect
        self._io_timeout = io_timeout_s
        self._backoff = _Backoff(*backoff_s)

        self._sock: socket.socket | None = None
        self._rcvtimeo = 0.0  # SO_RCVTIMEO armed on the socket (0: none yet)
        self._conn = P.ClientConnection()
        self._welcome: P.Welcome | None = None
        self._hb_timeout: float | None = None
        self._last_rx = 0.0
        self._next_attempt = 0.0
        self._lost_reason: str | None = None
        self._goodbye: P.Goodbye | None = None
        self._state: P.State | None = None  # kept across reconnects until a new one
        self._scene: dict[int, RigTForm] = {}
        self._fatal: ProtocolError | None = None
        self._ever_started = False
        self._welcomed_before = False
        self._closed = False
        self._closed_ev = threading.Event()
        self._busy = False  # inside recv(): close() from elsewhere must not free the socket

        self._rbuf = bytearray(_RECV_SIZE)
        self._rview = memoryview(self._rbuf)
        self._queue: deque[Pose] = deque(maxlen=queue_size)
        self._latest: dict[int, Pose] = {}
        self._status: dict[str, DeviceState] = {}
        # Called for every status message as it is read (`status` keeps only the last).
        self.on_status = on_status
        self._errors: deque[P.ErrorReply] = deque(maxlen=64)
        self._awaiting: set[int] = set()
        self._replies: dict[int, P.Ack | P.ErrorReply] = {}
        self._rid = 0
        self._viewport: tuple[int, int, float, RigTForm | None] | None = None
        self.heartbeat: P.Heartbeat | None = None
        self.received = 0
        self.overflowed = 0  # poses dropped because the iteration queue was full
        self.reconnects = 0  # successful handshakes after the first

    # ----- connection -------------------------------------------------------
    @property
    def address(self) -> str:
        if self._tcp is not None:
            return f"tcp:{self._tcp[0]}:{self._tcp[1]}"
        return f"unix:{self._path}"

    @property
    def connected(self) -> bool:
        return self._welcome is not None

    @property
    def server_version(self) -> int:
        return self._welcome.version if self._welcome else 0

    def connect(self, timeout: float = 5.0) -> None:
        """Connect and complete the handshake within `timeout` seconds.

        With `reconnect`, a missing server is retried until `timeout`; without,
        the first failure raises. Raises `ProtocolError` saying what failed.
        """
        if self._fatal is not None:
            raise self._fatal
        self._closed = False
        self._closed_ev.clear()
        deadline = time.monotonic() + timeout
        tried = False
        while self._welcome is None:
            now = time.monotonic()
            if self._sock is None:
                if tried and (not self.reconnect or now >= deadline):
                    raise ProtocolError(
                        f"cannot connect to trackballd at {self.address}: {self._lost_reason}"
                        + ("" if self._tcp else " (is 'trackballd run' running?)")
                    )
                wait = min(self._next_attempt, deadline) - now if tried else 0.0
                if wait > 0:
                    self._closed_ev.wait(wait)
                    if self._closed:
                        raise ProtocolError("client closed while connecting")
                    continue
                self._start()
                tried = True
                continue
            if now >= deadline:
                self._lost("no WELCOME from the server in time")
                raise ProtocolError(
                    f"trackballd at {self.address} did not answer the handshake "
                    f"within {timeout:g} s"
                )
            self._pump(deadline - now)

    def _start(self) -> None:
        """Open the socket and send HELLO; WELCOME is handled by `_pump`."""
        self._ever_started = True
        try:
            if self._tcp is not None:
                sock = _tcp_connect(self._tcp, self._io_timeout)
            else:
                assert self._path is not None
                sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                sock.settimeout(self._io_timeout)
                try:
                    sock.connect(self._path)
                except BaseException:
                    sock.close()
                    raise
        except OSError as e:
            self._lost(e.strerror or str(e))
            return
        try:
            sock.settimeout(self._io_timeout)
            sock.sendall(P.encode_hello(self._token))
            # From here the socket blocks: SO_SNDTIMEO bounds a send, SO_RCVTIMEO a read.
            sock.settimeout(None)
            sec = int(self._io_timeout)
            tv = _TIMEVAL.pack(sec, int((self._io_timeout - sec) * 1e6))
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO, tv)
            self._rcvtimeo = 0.0
        except OSError as e:
            sock.close()
            self._lost(e.strerror or str(e))
            return
        self._sock = sock
        self._conn = P.ClientConnection()
        self._last_rx = time.monotonic()
        self._lost_reason = None
        self._goodbye = None

    def _lost(self, reason: str) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._welcome = None
        self._lost_reason = reason
        self._next_attempt = time.monotonic() + self._backoff.delay()
        for rid in self._awaiting:
            self._replies.setdefault(
                rid, P.ErrorReply(0, 0, rid, f"connection lost before the reply ({reason})")
            )

    def close(self) -> None:
        """Disconnect. Idempotent; safe from another thread (ends a blocked iteration)."""
        self._closed = True
        self._closed_ev.set()
        sock = self._sock
        if sock is None:
            return
        with contextlib.suppress(OSError):
            sock.shutdown(socket.SHUT_RDWR)  # wakes a recv blocked in another thread
        if not self._busy:
            self._lost("closed")

    def __enter__(self) -> PoseClient:
        if self._welcome is None:
            self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ----- receiving ----------------------------------------------------------
    def _pump(self, timeout: float) -> bool:
        """Wait up to `timeout` s for data and process one read. False on no data."""
        sock = self._sock
        if sock is None:
            return False
        try:
            if timeout > 0:
                armed = self._rcvtimeo
                if timeout < armed or armed * 2.0 <= timeout:
                    self._arm(sock, timeout)
                n = sock.recv_into(self._rbuf)
            else:
                n = sock.recv_into(self._rbuf, 0, _DONTWAIT)
        except (BlockingIOError, InterruptedError, TimeoutError):
            return False  # the timeout (EAGAIN), or a signal: the caller looks again
        except OSError as e:
            self._lost(e.strerror or str(e))
            return True
        self._took(n)
        return True

    def _took(self, n: int) -> None:
        """A read of `n` bytes into the buffer: its events handled, its poses queued."""
        if not n:
            bye = self._goodbye
            self._lost(
                f"server said goodbye: {bye.text}" if bye else "server closed the connection"
            )
            return
        self._last_rx = time.monotonic()
        try:
            # The decoder copies what it keeps, so the buffer is free for the next read.
            events = self._conn.receive_data(self._rview[:n])
        except ProtocolError as e:
            self._lost(str(e))
            raise
        queue = self._queue
        latest = self._latest
        for ev in events:
            if type(ev) is Pose:  # the stream's bulk: handled here, not in _event
                self.received += 1
                latest[ev.target] = ev
                if len(queue) == queue.maxlen:
                    self.overflowed += 1
                queue.append(ev)
            else:
                self._event(ev)

    def _arm(self, sock: socket.socket, timeout: float) -> None:
        """SO_RCVTIMEO for a wait of `timeout` s (`_quantize_wait`)."""
        t = _quantize_wait(timeout)
        sec = int(t)
        sock.setsockopt(
            socket.SOL_SOCKET, socket.SO_RCVTIMEO, _TIMEVAL.pack(sec, int((t - sec) * 1e6))
        )
        self._rcvtimeo = t

    def _event(self, ev: P.ClientEvent) -> None:
        """Everything but poses (`_pump` queues those itself)."""
        if isinstance(ev, P.StatusEvent):
            st = DeviceState(ev.device, ev.status, ev.detail, ev.t_ns)
            self._status[ev.device] = st
            if self.on_status is not None:
                self.on_status(st)
        elif isinstance(ev, P.Heartbeat):
            self.heartbeat = ev
        elif isinstance(ev, P.Welcome):
            if self._welcomed_before:
                self.reconnects += 1
            self._welcomed_before = True
            self._welcome = ev
            # Three missed heartbeats, but not less than _MIN_SILENCE_S (a busy machine).
            hb = 3.0 * ev.heartbeat_ms / 1000.0
            self._hb_timeout = max(hb, _MIN_SILENCE_S) if ev.heartbeat_ms else None
            self._backoff.reset()
            self._on_open()
        elif isinstance(ev, P.Ack):
            if ev.request_id in self._awaiting:
                self._replies[ev.request_id] = ev
        elif isinstance(ev, P.ErrorReply):
            if self._welcome is None and ev.code in _NO_RETRY:
                # Retrying cannot fix a wrong token or version: stop here.
                self._fatal = ev.to_exception()
                self._lost(ev.message)
                raise self._fatal
            if ev.request_id and ev.request_id in self._awaiting:
                self._replies[ev.request_id] = ev
            else:
                self._errors.append(ev)
        elif isinstance(ev, P.Goodbye):
            self._goodbye = ev
        elif isinstance(ev, P.State):
            self._state = ev
        elif isinstance(ev, P.ScenePoses):
            if ev.first == 0:
                # A new scene (on connect, or after the daemon reloaded): it supersedes
                # every pose before it, and targets it no longer has are gone.
                self._scene.clear()
                self._latest.clear()
            for i, rbt in enumerate(ev.poses, start=ev.first):
                self._scene[i] = rbt

    def _on_open(self) -> None:
        if self._max_rate or self._mask:
            self._send(P.encode_subscribe(self._next_rid(), self._max_rate, self._mask))
        if self._viewport is not None:
            self._send(P.encode_set_viewport(self._next_rid(), *self._viewport))

    def _raise_errors(self) -> None:
        if self._errors:
            raise self._errors.popleft().to_exception()

    def _due_reconnect(self) -> None:
        if (
            self._sock is None
            and not self._closed
            and self._fatal is None
            and (self.reconnect or not self._ever_started)
            and time.monotonic() >= self._next_attempt
        ):
            self._start()

    def latest(self) -> dict[int, Pose]:
        """Never blocks: drain what has arrived; the newest pose known for each target.

        Poses drained here are not also yielded by iteration. Reconnects when due.
        """
        if self._fatal is not None:
            raise self._fatal
        self._due_reconnect()
        while self._pump(0):
            pass
        self._check_heartbeat()
        self._queue.clear()
        self._raise_errors()
        return dict(self._latest)

    def _check_heartbeat(self) -> None:
        if (
            self._sock is not None
            and self._welcome is not None
            and self._hb_timeout is not None
            and time.monotonic() - self._last_rx > self._hb_timeout
        ):
            self._lost(f"no heartbeat from the server for {self._hb_timeout:g} s")

    def recv(self, timeout: float | None = None) -> Pose | None:
        """The next pose in order, waiting up to `timeout` s (None: forever).

        None on timeout or when the stream ended (server goodbye without
        `reconnect`, or `close()`).
        """
        queue = self._queue
        if queue and not self._errors and not self._closed:
            return queue.popleft()  # what the loop below would return first, without its checks
        # One frame, not recv + a helper: each Python call costs ~1 us on the way out with
        # the caches cold, as they are after the wait (bench/results/stream.md).
        self._busy = True
        try:
            deadline = None if timeout is None else time.monotonic() + timeout
            while True:
                self._raise_errors()
                if self._queue:
                    return self._queue.popleft()
                if self._closed:
                    return None
                if self._fatal is not None:
                    raise self._fatal
                now = time.monotonic()
                if deadline is not None and now >= deadline:
                    return None
                sock = self._sock
                if sock is None:
                    if not self._ever_started:
                        self.connect(5.0 if deadline is None else max(0.0, deadline - now))
                        continue
                    if not self.reconnect:
                        if self._goodbye is not None or self._lost_reason == "closed":
                            return None
                        raise ProtocolError(
                            f"lost trackballd at {self.address}: {self._lost_reason}"
                        )
                    wait = self._next_attempt - now
                    if deadline is not None:
                        wait = min(wait, deadline - now)
                    if wait > 0:
                        self._closed_ev.wait(wait)
                        continue
                    self._start()
                    continue
                wait_for = 3600.0 if deadline is None else deadline - now
                if self._hb_timeout is not None and self._welcome is not None:
                    hb_left = self._last_rx + self._hb_timeout - now
                    if hb_left <= 0:
                        self._check_heartbeat()
                        continue
                    wait_for = min(wait_for, hb_left)
                # _pump, with the usual wakeup's pose handed straight out: one read, one whole
                # POSE frame (`lone_pose`), not queued. The time from the read's return to the
                # pose in the caller's hand is the client's share of every pose's latency.
                if wait_for < self._rcvtimeo or self._rcvtimeo * 2.0 <= wait_for:
                    self._arm(sock, wait_for)
                try:
                    n = sock.recv_into(self._rbuf)
                except (BlockingIOError, InterruptedError, TimeoutError):
                    continue  # the timeout (EAGAIN), or a signal: look again
                except OSError as e:
                    self._lost(e.strerror or str(e))
                    continue
                self._last_rx = _monotonic()
                pose = _lone_pose(self._conn, self._rbuf, n)
                if pose is not None:
                    self.received += 1
                    self._latest[pose.target] = pose
                    return pose
                self._took(n)
                if self._queue and not self._errors:
                    return self._queue.popleft()
        finally:
            self._busy = False
            if self._closed and self._sock is not None:
                self._lost("closed")

    def __iter__(self) -> Iterator[Pose]:
        return self

    def __next__(self) -> Pose:
        p = self.recv(None)
        if p is None:
            raise StopIteration
        return p

    # ----- state --------------------------------------------------------------
    @property
    def scene(self) -> dict[int, RigTForm]:
        """Every target's pose as the daemon had it when we connected (SCENE); the poses
        streamed since are newer (`latest`)."""
        return dict(self._scene)

    @property
    def state(self) -> P.State | None:
        """The daemon's last STATE (target, mode, pivot, spin), None before the first."""
        return self._state

    @property
    def status(self) -> dict[str, DeviceState]:
        """Last reported status per device name."""
        return dict(self._status)

    @property
    def devices(self) -> dict[int, str]:
        """The current connection's device table (wire index -> name)."""
        return dict(self._conn.devices)

    # ----- control ------------------------------------------------------------
    def _next_rid(self) -> int:
        self._rid = self._rid % 0xFFFFFFFF + 1
        return self._rid

    def _send(self, frame: bytes) -> None:
        sock = self._sock
        if sock is None:
            raise ProtocolError(f"not connected to trackballd at {self.address}")
        try:
            sock.sendall(frame)
        except OSError as e:
            self._lost(e.strerror or str(e))
            raise ProtocolError(f"lost trackballd at {self.address} while sending: {e}") from e

    def _request(self, frame_for: Callable[[int], bytes], wait: bool, timeout: float) -> int:
        rid = self._next_rid()
        frame = frame_for(rid)  # ValueError for bad arguments, before anything is sent
        if self._welcome is None:
            raise ProtocolError(f"not connected to trackballd at {self.address}")
        if wait:
            self._awaiting.add(rid)
        try:
            self._send(frame)
            if wait:
                self.wait_reply(rid, timeout)
        finally:
            self._awaiting.discard(rid)
            self._replies.pop(rid, None)
        return rid

    def wait_reply(self, request_id: int, timeout: float = 2.0) -> None:
        """Block until the server answers `request_id`; raise `ProtocolError` if it refused.

        Only requests sent with `wait=True` are tracked; poses that arrive
        meanwhile stay queued for iteration.
        """
        deadline = time.monotonic() + timeout
        while request_id not in self._replies:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ProtocolError(f"no reply to request #{request_id} within {timeout:g} s")
            if self._sock is None:
                raise ProtocolError(f"not connected to trackballd at {self.address}")
            self._pump(left)
        reply = self._replies.pop(request_id)
        if isinstance(reply, P.ErrorReply):
            if reply.code == 0:  # ours: the connection went away first
                raise ProtocolError(f"trackballd at {self.address}: {reply.message}")
            raise reply.to_exception()

    def reset(self, *, wait: bool = False, timeout: float = 2.0) -> int:
        """Ask the daemon to put the scene back to its configured start. Returns the request id."""
        return self._request(P.encode_reset, wait, timeout)

    def select_target(self, target: int, *, wait: bool = False, timeout: float = 2.0) -> int:
        """Make `target` (0 = eye, objects from 1) the one the devices move."""
        return self._request(lambda rid: P.encode_select_target(rid, target), wait, timeout)

    def set_mode(self, mode: str, *, wait: bool = False, timeout: float = 2.0) -> int:
        """`arcball`, `trackball`, `rolling` or `turntable`."""
        return self._request(lambda rid: P.encode_set_mode(rid, mode), wait, timeout)

    def navigate(
        self,
        action: str,
        view: str | None = None,
        pivot: Sequence[float] | None = None,
        *,
        wait: bool = False,
        timeout: float = 2.0,
    ) -> int:
        """`snap` (to `view`: front, back, left, right, top, bottom, iso, nearest), `pivot`
        (set to a world point), `clear_pivot`, `stop_spin`, `undo`, `redo`."""
        return self._request(lambda rid: P.encode_navigate(rid, action, view, pivot), wait, timeout)

    def send_viewport(
        self,
        width: int,
        height: int,
        fovy_deg: float,
        eye: RigTForm | None = None,
        *,
        wait: bool = False,
        timeout: float = 2.0,
    ) -> int:
        """Tell the daemon the window's size, field of view and eye, so its sphere matches.

        Remembered and re-sent after a reconnect. While disconnected it is only
        remembered (returns 0). Raises ValueError for invalid values (a
        minimised window's 0 x 0 included: skip those).
        """
        P.encode_set_viewport(0, width, height, fovy_deg, eye)  # validate
        self._viewport = (width, height, fovy_deg, eye)
        if self._welcome is None:
            return 0
        try:
            return self._request(
                lambda rid: P.encode_set_viewport(rid, width, height, fovy_deg, eye), wait, timeout
            )
        except ProtocolError:
            if self._sock is None and self.reconnect:
                return 0  # lost meanwhile: it goes out again on reconnect
            raise
