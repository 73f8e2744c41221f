"""The WebSocket output: the built-in page, the ES module and the `/ws` pose stream.

One `websockets` server in the daemon's event loop serves

* `GET /` -- the live page (package data `trackballd/data/web/`, no CDN),
* `GET /viewer.js`, `GET /trackballd.js` -- its WebGL2 script and the ES module,
* `GET /ws` -- the pose stream as JSON text messages (`webproto.py`, docs/web.md).

Security, as browsers need it (docs/web.md): loopback only unless a token is
set; every request's `Host` must be one of this server's names (DNS
rebinding); every WebSocket handshake's `Origin`, when present, must be one
of the page's own origins or the configured ones (cross-site WebSocket
hijacking); with a token, `/ws` needs `?token=` or `Authorization: Bearer`.
Client messages are capped at 4 KiB by the library (larger: close 1009) and
at 1 KiB by the decoder (larger: an error, the connection goes on).

Latest pose wins per (client, target), as on the Unix stream: `publish`
replaces the client's unsent pose of that target; each client's sender task
writes what is pending when the connection can take it. `websockets` pauses
a send while more than `write_limit` bytes wait in its transport, so a slow
client holds at most one message per target, the replies it has not read
(capped: 1024, then it is dropped) and that buffer; one that cannot take a
message for `stall_timeout_s` is aborted. Neither delays the others.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import inspect
import logging
import socket
import time
from collections import deque
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass
from importlib import resources
from typing import Any

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response
from websockets.protocol import State

from ..controller import Pose
from ..errors import ConfigError, ProtocolError, TrackballdError
from . import protocol as P
from . import webproto as W
from .server import _is_loopback  # one loopback rule for the TCP and web listeners

log = logging.getLogger(__name__)
# The library logs every HTTP response and close at INFO; ours say what matters.
_lib_log = logging.getLogger("trackballd.stream.websockets")
if _lib_log.level == logging.NOTSET:
    _lib_log.setLevel(logging.WARNING)

ControlHandler = Callable[[P.ControlMessage], Awaitable[None] | None]

DEFAULT_PORT = 8765
MAX_FRAME = 4096  # bytes: the library closes (1009) on a longer client message
_RELIABLE_CAP = 1024
_WRITE_LIMIT = 16 * 1024
_GOODBYE_GRACE_S = 0.5

# path -> (package data file, content type)
_FILES: dict[str, tuple[str, str]] = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
    "/trackballd.js": ("trackballd.js", "text/javascript; charset=utf-8"),
}


def read_asset(name: str) -> bytes:
    """A file of the built-in page, from package data."""
    return resources.files("trackballd").joinpath("data", "web", name).read_bytes()


def _host_port(host: str, port: int) -> str:
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


@dataclass(frozen=True, slots=True)
class WebClientInfo:
    peer: str
    origin: str
    format: str
    max_rate_hz: int
    sent: int
    superseded: int
    pending: int
    buffered_bytes: int


class _WebClient:
    """One open `/ws` connection; all methods run on the server's loop."""

    def __init__(self, server: WebServer, ws: ServerConnection, opts: W.ConnectOptions) -> None:
        self.server = server
        self.ws = ws
        self.fmt = opts.fmt
        self.sub = P.Subscribe(0, opts.max_rate_hz, opts.target_mask)
        self.min_interval = 1.0 / opts.max_rate_hz if opts.max_rate_hz else 0.0
        self.next_send = 0.0
        addr = ws.remote_address
        self.peer = f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) else str(addr)
        self.origin = ws.request.headers.get("Origin", "") if ws.request else ""
        self.pending: dict[int, str | bytes] = {}
        self.reliable: deque[str] = deque()
        self.heartbeat: str | None = None
        self.wake = asyncio.Event()
        self.timer: asyncio.TimerHandle | None = None
        self.sent = 0
        self.superseded = 0
        self.closing = False
        self.sending = False

    def offer(self, target: int, text: str, binary: bytes | None, superseded: int) -> None:
        """Latest wins: replace this target's unsent pose; keep publish order across targets."""
        if not self.sub.wants(target):
            return
        if self.pending.pop(target, None) is not None:
            superseded += 1
        self.superseded += superseded
        self.pending[target] = binary if self.fmt == "binary" and binary is not None else text
        self.server._dirty()

    def send_reliable(self, text: str) -> None:
        if self.closing:
            return
        if len(self.reliable) >= _RELIABLE_CAP:
            log.info("web %s: dropped (not reading its replies)", self.peer)
            self.abort()
            return
        self.reliable.append(text)
        self.server._dirty()

    def subscribe(self, sub: P.Subscribe) -> None:
        self.sub = sub
        self.min_interval = 1.0 / sub.max_rate_hz if sub.max_rate_hz else 0.0
        self.next_send = 0.0
        for t in [t for t in self.pending if not sub.wants(t)]:
            del self.pending[t]

    def abort(self) -> None:
        self.closing = True
        self.wake.set()
        t = self.ws.transport
        if t is not None:
            t.abort()

    def _timer_fired(self) -> None:
        self.timer = None
        self.flush()

    def _take(self) -> list[str | bytes]:
        """Everything due now, in order: replies and statuses, the heartbeat, then the
        poses unless the rate cap holds them back (then a timer is armed for them)."""
        out: list[str | bytes] = []
        if self.reliable:
            out.extend(self.reliable)
            self.reliable.clear()
        if self.heartbeat is not None:
            out.append(self.heartbeat)
            self.heartbeat = None
        if self.pending:
            loop = self.server._loop
            now = loop.time() if self.min_interval else 0.0
            if now < self.next_send:
                if self.timer is None:
                    self.timer = loop.call_at(self.next_send, self._timer_fired)
            else:
                if self.min_interval:
                    self.next_send = now + self.min_interval
                out.extend(self.pending.values())
                self.pending.clear()
        return out

    def flush(self) -> None:
        """Write what is due now, in this loop turn, if the connection can take it; else
        leave it to the sender task, which waits for the connection to drain."""
        if self.closing:
            return
        t = self.ws.transport
        proto = self.ws.protocol
        if (
            self.sending
            or t is None
            or proto.state is not State.OPEN
            or t.get_write_buffer_size() > _WRITE_LIMIT
        ):
            self.wake.set()
            return
        msgs = self._take()
        if not msgs:
            return
        # The library's own sans-I/O protocol frames them; written straight to the transport
        # as its send() would, minus a task switch per message.
        for m in msgs:
            if isinstance(m, str):
                proto.send_text(m.encode("utf-8"))
            else:
                proto.send_binary(m)
        for data in proto.data_to_send():
            if data:
                t.write(data)
        self.sent += len(msgs)

    async def _send(self, msg: str | bytes) -> None:
        # A client whose connection takes nothing for stall_timeout_s is gone.
        async with asyncio.timeout(self.server.stall_timeout_s):
            await self.ws.send(msg)
        self.sent += 1

    async def sender(self) -> None:
        """Sends while the connection is slow: each send waits for it to drain."""
        try:
            while not self.closing:
                await self.wake.wait()
                self.wake.clear()
                self.sending = True
                try:
                    while not self.closing:
                        msgs = self._take()
                        if not msgs:
                            break
                        for m in msgs:
                            await self._send(m)
                finally:
                    self.sending = False
        except TimeoutError:
            log.info(
                "web %s: dropped (not reading for %g s)", self.peer, self.server.stall_timeout_s
            )
            self.abort()
        except ConnectionClosed:
            pass
        finally:
            if self.timer is not None:
                self.timer.cancel()


class WebServer:
    """Serves the page, the ES module and the `/ws` pose stream on (host, port).

    `token`: required for a non-loopback host; when set, every `/ws` client must
    present it. `origins`: extra allowed `Origin`s (e.g. "http://localhost:5173"
    for your own dev server); the page's own origins are always allowed.
    `allowed_hosts`: extra names the server may be reached by (`Host` header),
    besides the loopback names and the bound address. All methods run on the
    server's event loop.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        *,
        token: str | None = None,
        origins: Iterable[str] = (),
        allowed_hosts: Iterable[str] = (),
        control_handler: ControlHandler | None = None,
        heartbeat_s: float = 1.0,
        stall_timeout_s: float = 10.0,
        max_clients: int = 64,
        send_buffer: int = 65536,
    ) -> None:
        if not 0 <= port <= 65535:
            raise ConfigError(f"web port must be in 0..65535, got {port}")
        if not _is_loopback(host) and token is None:
            raise ConfigError(
                f"the web output on non-loopback host {host!r} would expose poses and control "
                "to the network; configure outputs.websocket.token (or bind 127.0.0.1)"
            )
        if token is not None and not token:
            raise ConfigError("the web token must not be empty")
        if heartbeat_s <= 0 or stall_timeout_s <= 0:
            raise ConfigError("heartbeat and stall timeouts must be positive")
        self.host = host
        self._port = port
        self._token = token.encode("utf-8") if token is not None else None
        self._extra_origins = {o.rstrip("/").lower() for o in origins}
        self._extra_hosts = {h.lower() for h in allowed_hosts}
        self.control_handler = control_handler
        self.heartbeat_s = heartbeat_s
        self.stall_timeout_s = stall_timeout_s
        self.max_clients = max_clients
        self.send_buffer = send_buffer
        self._server: Server | None = None
        self._loop: asyncio.AbstractEventLoop = None  # type: ignore[assignment]  # start()
        self._flush_handle: asyncio.Handle | None = None
        self._clients: dict[_WebClient, None] = {}
        self._hb_task: asyncio.Task[None] | None = None
        self._changed = asyncio.Event()
        self._closed = False
        self._assets: dict[str, bytes] = {}
        # Published state, replayed to each new client.
        self._devices: dict[str, int] = {}
        self._status: dict[str, dict[str, Any]] = {}
        self._state: dict[str, Any] = {}
        self._last: dict[int, tuple[str, bytes]] = {}
        self._last_seq = 0
        self.published = 0
        self.refused = 0
        self.unencodable = 0

    # ----- lifecycle ---------------------------------------------------------------
    async def start(self) -> None:
        if self._server is not None:
            raise ProtocolError("WebServer.start() called twice")
        self._loop = asyncio.get_running_loop()
        for name, _ctype in _FILES.values():
            self._assets[name] = read_asset(name)
        try:
            self._server = await serve(
                self._handler,
                self.host,
                self._port,
                process_request=self._process_request,
                compression=None,  # poses are small; deflate would cost CPU and memory per client
                max_size=MAX_FRAME,
                max_queue=16,
                write_limit=_WRITE_LIMIT,
                server_header=None,
                ping_interval=20,
                ping_timeout=20,
                open_timeout=10,
                close_timeout=2,
                logger=logging.getLogger("trackballd.stream.websockets"),
            )
        except OSError as e:
            raise ProtocolError(f"cannot listen on {_host_port(self.host, self._port)}: {e}") from e
        self._port = self._server.sockets[0].getsockname()[1]
        self._hb_task = asyncio.get_running_loop().create_task(
            self._housekeeping(), name="trackballd-web-heartbeat"
        )
        log.info(
            "web output on %s (page %s)%s",
            _host_port(self.host, self._port),
            self.url,
            " (token required)" if self._token else "",
        )

    async def close(self) -> None:
        """GOODBYE to every client, then close. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._hb_task is not None:
            self._hb_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._hb_task
        bye = W.goodbye_json("server shutting down")
        for c in list(self._clients):
            c.closing = True
            with contextlib.suppress(Exception):
                async with asyncio.timeout(_GOODBYE_GRACE_S):
                    await c.ws.send(bye)
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                async with asyncio.timeout(3.0):
                    await self._server.wait_closed()

    async def __aenter__(self) -> WebServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def port(self) -> int:
        return self._port

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{_host_port(host, self._port)}/"

    @property
    def clients(self) -> int:
        return len(self._clients)

    async def wait_clients(self, count: int, timeout: float = 5.0) -> None:
        async def until() -> None:
            while len(self._clients) != count:
                self._changed.clear()
                await self._changed.wait()

        await asyncio.wait_for(until(), timeout)

    def client_info(self) -> list[WebClientInfo]:
        out = []
        for c in self._clients:
            t = c.ws.transport
            out.append(
                WebClientInfo(
                    c.peer,
                    c.origin,
                    c.fmt,
                    c.sub.max_rate_hz,
                    c.sent,
                    c.superseded,
                    len(c.pending) + len(c.reliable),
                    t.get_write_buffer_size() if t is not None else 0,
                )
            )
        return out

    # ----- publishing ----------------------------------------------------------------
    def publish(self, pose: Pose, *, superseded: int = 0) -> None:
        """Offer `pose` to every client; never blocks. Latest wins per (client, target)."""
        if self._closed:
            return
        try:
            text = W.pose_json(pose)
        except ValueError as e:  # NaN or infinity: JSON cannot carry it
            self.unencodable += 1
            if self.unencodable == 1 or self.unencodable % 1000 == 0:
                log.warning("web: pose not sent (%d so far): %s", self.unencodable, e)
            return
        idx = self._devices.get(pose.device_id)
        if idx is None:
            idx = self._add_device(pose.device_id)
        binary = W.pose_binary(pose, idx)
        self._last[pose.target] = (text, binary)
        self._last_seq = pose.seq
        self.published += 1
        for c in self._clients:
            c.offer(pose.target, text, binary, superseded)

    def publish_status(
        self, device_id: str, status: str, detail: str = "", t_ns: int | None = None
    ) -> None:
        if self._closed:
            return
        if device_id not in self._devices:
            self._add_device(device_id)
        t = time.monotonic_ns() if t_ns is None else t_ns
        text = W.status_json(device_id, str(status), detail, t)
        self._status[device_id] = {"status": str(status), "detail": detail, "t_ns": t}
        for c in self._clients:
            c.send_reliable(text)

    def publish_state(self, **fields: Any) -> None:
        """Daemon state the page shows or needs (mode, target, scene); sent when it changes."""
        if not W.finite_state(fields):
            raise ValueError(f"state values must be finite: {fields!r}")
        changed = {k: v for k, v in fields.items() if self._state.get(k) != v}
        if not changed or self._closed:
            return
        self._state.update(changed)
        text = W.state_json(changed)
        for c in self._clients:
            c.send_reliable(text)

    def _add_device(self, device_id: str) -> int:
        idx = len(self._devices)
        self._devices[device_id] = idx
        text = W.device_json(idx, device_id)
        for c in self._clients:
            c.send_reliable(text)
        return idx

    def _dirty(self) -> None:
        if self._flush_handle is None and not self._closed:
            self._flush_handle = self._loop.call_soon(self._flush_all)

    def _flush_all(self) -> None:
        self._flush_handle = None
        for c in list(self._clients):
            c.flush()

    def flush(self) -> None:
        """Write what is pending now rather than at the end of this loop iteration
        (the daemon calls it once per drain, as it does PoseServer's)."""
        h = self._flush_handle
        if h is not None:
            h.cancel()
            self._flush_all()

    # ----- HTTP ----------------------------------------------------------------------
    def _allowed_hosts(self) -> set[str]:
        p = self._port
        names = {"127.0.0.1", "localhost", "::1", self.host.lower(), *self._extra_hosts}
        names.discard("0.0.0.0")
        names.discard("::")
        out = {_host_port(n, p) for n in names} | {n for n in self._extra_hosts if ":" in n}
        if p == 80:  # browsers leave the default port out of Host and Origin
            out |= {f"[{n}]" if ":" in n else n for n in names}
        return out

    def _allowed_origins(self) -> set[str]:
        return {f"http://{h}" for h in self._allowed_hosts()} | self._extra_origins

    def _refuse(self, conn: ServerConnection, status: int, why: str, req: Request) -> Response:
        self.refused += 1
        # A hostile page may retry forever: the first refusals are logged, then every 1000th.
        if self.refused <= 20 or self.refused % 1000 == 0:
            path = req.path.partition("?")[0][:80]  # never the query: it may hold a token
            log.warning(
                "web: refused GET %s from %s (%d so far): %s", path, _peer(conn), self.refused, why
            )
        return conn.respond(status, why + "\n")

    def _process_request(self, conn: ServerConnection, req: Request) -> Response | None:
        sock = conn.transport.get_extra_info("socket") if conn.transport is not None else None
        if sock is not None:
            # As on the Unix stream: a stalled client is at most this far behind in the
            # kernel (Linux doubles it), not the megabytes loopback autotuning allows.
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.send_buffer)
        host = req.headers.get("Host", "").lower()
        if host not in self._allowed_hosts():
            # DNS rebinding: a page of evil.example whose name now resolves to 127.0.0.1
            # still sends Host: evil.example.
            return self._refuse(conn, 421, f"Host {host!r} is not a name of this server", req)
        path, _, query = req.path.partition("?")
        if path == "/favicon.ico":
            return Response(204, "No Content", Headers([("Content-Length", "0")]))
        if path == "/ws":
            return self._check_ws(conn, req, query)
        f = _FILES.get(path)
        if f is None:
            return self._refuse(conn, 404, f"no such page {path[:80]!r}; try / or /ws", req)
        if "upgrade" in req.headers.get("Connection", "").lower():
            return self._refuse(conn, 400, f"{path} is not a WebSocket endpoint; use /ws", req)
        name, ctype = f
        body = self._assets[name]
        headers = Headers(
            [
                ("Content-Type", ctype),
                ("Content-Length", str(len(body))),
                ("Cache-Control", "no-cache"),
                ("X-Content-Type-Options", "nosniff"),
                ("Referrer-Policy", "no-referrer"),
                (
                    "Content-Security-Policy",
                    f"default-src 'self'; connect-src 'self' ws://{host}; "
                    "style-src 'self' 'unsafe-inline'; "
                    "frame-ancestors 'none'; base-uri 'none'",
                ),
                ("Connection", "close"),
            ]
        )
        if name == "trackballd.js":
            # The module is public code for other pages to import (a cross-origin module
            # script needs CORS); what it connects to is still guarded by the Origin check.
            headers["Access-Control-Allow-Origin"] = "*"
        return Response(200, "OK", headers, body)

    def _check_ws(self, conn: ServerConnection, req: Request, query: str) -> Response | None:
        origin = req.headers.get("Origin")
        # Browsers always send Origin on a WebSocket handshake; programs need not. A missing
        # Origin is therefore not a browser page, and cannot be a cross-site hijack.
        if origin is not None and origin.rstrip("/").lower() not in self._allowed_origins():
            return self._refuse(
                conn,
                403,
                f"Origin {origin!r} may not use this stream; add it to "
                "outputs.websocket.origins to allow it",
                req,
            )
        try:
            opts = W.parse_query(query)
        except ValueError as e:
            return self._refuse(conn, 400, str(e), req)
        if self._token is not None:
            given = opts.token
            auth = req.headers.get("Authorization", "")
            if given is None and auth.startswith("Bearer "):
                given = auth[len("Bearer ") :]
            if given is None or not hmac.compare_digest(given.encode("utf-8"), self._token):
                return self._refuse(conn, 401, "missing or wrong token", req)
        if len(self._clients) >= self.max_clients or self._closed:
            return self._refuse(conn, 503, "too many clients; try again later", req)
        return None

    # ----- connections ---------------------------------------------------------------
    async def _handler(self, ws: ServerConnection) -> None:
        assert ws.request is not None
        opts = W.parse_query(ws.request.path.partition("?")[2])  # checked in _check_ws
        c = _WebClient(self, ws, opts)
        c.send_reliable(
            W.welcome_json(
                heartbeat_ms=round(self.heartbeat_s * 1000),
                t_ns=time.monotonic_ns(),
                fmt=c.fmt,
                max_rate_hz=opts.max_rate_hz,
                devices=list(self._devices),
                status=self._status,
                state=self._state,
            )
        )
        for target, (text, binary) in self._last.items():
            c.offer(target, text, binary, 0)
        self._clients[c] = None
        self._changed.set()
        log.info("web %s: connected (origin %s, %d clients)", c.peer, c.origin or "-", self.clients)
        sender = asyncio.get_running_loop().create_task(c.sender())
        try:
            await self._receive(c)
        finally:
            c.closing = True
            c.wake.set()
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender
            del self._clients[c]
            self._changed.set()
            log.info("web %s: gone (%s)", c.peer, ws.close_reason or ws.close_code or "closed")

    async def _receive(self, c: _WebClient) -> None:
        with contextlib.suppress(ConnectionClosed):
            async for data in c.ws:
                ev = W.parse_client_message(data)
                if isinstance(ev, W.WebError):
                    log.debug("web %s: %s", c.peer, ev.message)
                    c.send_reliable(ev.text)
                elif isinstance(ev, P.Subscribe):
                    c.subscribe(ev)
                    c.send_reliable(W.ack_json(ev.request_id, "subscribe"))
                else:
                    await self._control(c, ev)
                if c.closing:
                    return

    async def _control(self, c: _WebClient, msg: P.ControlMessage) -> None:
        """One request at a time per client, in order (the next is read after this one)."""
        name = W.control_name(msg)
        handler = self.control_handler
        if handler is None:
            c.send_reliable(
                W.error_json(
                    P.ErrorCode.REJECTED, "this server takes no control", msg.request_id, name
                )
            )
            return
        try:
            result = handler(msg)
            if inspect.isawaitable(result):
                await result
        except (TrackballdError, ValueError) as e:
            c.send_reliable(
                W.error_json(P.ErrorCode.REJECTED, str(e) or type(e).__name__, msg.request_id, name)
            )
        except Exception as e:
            log.exception("control handler failed on %r", msg)
            c.send_reliable(
                W.error_json(
                    P.ErrorCode.INTERNAL,
                    f"internal error ({type(e).__name__})",
                    msg.request_id,
                    name,
                )
            )
        else:
            c.send_reliable(W.ack_json(msg.request_id, name))

    async def _housekeeping(self) -> None:
        while True:
            await asyncio.sleep(self.heartbeat_s)
            t_ns = time.monotonic_ns()
            devices = {d: s["status"] for d, s in self._status.items()}
            for c in self._clients:
                c.heartbeat = W.heartbeat_json(t_ns, self._last_seq, c.superseded, devices)
            self._dirty()


def _peer(conn: ServerConnection) -> str:
    addr = conn.remote_address
    return f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) else "?"
