"""WebServer over real loopback sockets, with the `websockets` library's own client."""

from __future__ import annotations

import asyncio
import base64
import contextlib
import http.client
import json
import socket
import struct
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect

from trackballd.controller import Pose
from trackballd.errors import ConfigError
from trackballd.geometry import RigTForm
from trackballd.stream import protocol as P
from trackballd.stream.jsonfmt import pose_from_json
from trackballd.stream.webserver import WebServer, read_asset

from .streamkit import LoopThread, pose


class WebHarness:
    def __init__(self, lt: LoopThread, server: WebServer) -> None:
        self.lt = lt
        self.server = server
        self.stack = contextlib.ExitStack()

    @property
    def port(self) -> int:
        return self.server.port

    def ws_url(self, query: str = "") -> str:
        return f"ws://127.0.0.1:{self.port}/ws" + (f"?{query}" if query else "")

    def connect(self, query: str = "", **kw: Any) -> ClientConnection:
        kw.setdefault("open_timeout", 5)
        before = self.lt.call(lambda: self.server.clients)
        c = self.stack.enter_context(connect(self.ws_url(query), **kw))
        self.lt.run(self.server.wait_clients(before + 1, 5))
        return c

    def publish(self, *poses: Pose) -> None:
        def go() -> None:
            for p in poses:
                self.server.publish(p)

        self.lt.call(go)

    def call(self, fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        return self.lt.call(lambda: fn(*args, **kw))


@pytest.fixture
def make_web(loop_thread: LoopThread) -> Iterator[Callable[..., WebHarness]]:
    made: list[WebHarness] = []

    def make(**kw: Any) -> WebHarness:
        kw.setdefault("port", 0)
        server = WebServer(**kw)
        loop_thread.run(server.start())
        made.append(WebHarness(loop_thread, server))
        return made[-1]

    yield make
    for h in made:
        h.stack.close()
        loop_thread.run(h.server.close())


def recv_json(c: ClientConnection, timeout: float = 5.0) -> dict[str, Any]:
    data = c.recv(timeout=timeout)
    assert isinstance(data, str), f"expected a text message, got {data!r}"
    obj = json.loads(data)
    assert isinstance(obj, dict)
    return obj


def recv_until(c: ClientConnection, pred: Callable[[dict[str, Any]], bool], limit: int = 10_000):
    """Messages up to and including the first that satisfies `pred`."""
    out = []
    for _ in range(limit):
        m = recv_json(c)
        out.append(m)
        if pred(m):
            return out
    raise AssertionError("predicate never satisfied")


def poses_of(msgs: list[dict[str, Any]]) -> list[Pose]:
    # the pose message is the pose JSON line plus a type: the line reader parses it
    return [pose_from_json(json.dumps(m)) for m in msgs if m["type"] == "pose"]


def http_get(port: int, path: str, host: str | None = None) -> tuple[int, dict[str, str], bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    conn.putrequest("GET", path, skip_host=True)
    conn.putheader("Host", host or f"127.0.0.1:{port}")
    conn.endheaders()
    r = conn.getresponse()
    body = r.read()
    conn.close()
    return r.status, {k.lower(): v for k, v in r.getheaders()}, body


# ----- HTTP ---------------------------------------------------------------------------
def test_page_and_module_are_served_from_package_data(make_web) -> None:
    h = make_web()
    status, headers, body = http_get(h.port, "/")
    assert status == 200 and headers["content-type"].startswith("text/html")
    assert body == read_asset("index.html")
    assert "default-src 'self'" in headers["content-security-policy"]
    status, headers, body = http_get(h.port, "/trackballd.js")
    assert status == 200 and headers["content-type"].startswith("text/javascript")
    assert body == read_asset("trackballd.js")
    assert http_get(h.port, "/viewer.js")[0] == 200
    status, _, body = http_get(h.port, "/nothing-here")
    assert status == 404 and b"no such page" in body


def test_a_foreign_host_header_is_refused_dns_rebinding(make_web) -> None:
    h = make_web()
    status, _, body = http_get(h.port, "/", host=f"evil.example:{h.port}")
    assert status == 421 and b"not a name of this server" in body
    assert http_get(h.port, "/", host=f"localhost:{h.port}")[0] == 200
    # the WebSocket handshake too, even without an Origin
    sock = socket.create_connection(("127.0.0.1", h.port), timeout=5)
    with pytest.raises(InvalidStatus) as ei:
        connect(f"ws://evil.example:{h.port}/ws", sock=sock, open_timeout=5)
    assert ei.value.response.status_code == 421
    assert h.server.refused == 2


def test_allowed_hosts_adds_names(make_web) -> None:
    h = make_web(allowed_hosts=["trackball.lan"])
    assert http_get(h.port, "/", host=f"trackball.lan:{h.port}")[0] == 200
    assert http_get(h.port, "/", host=f"other.lan:{h.port}")[0] == 421


# ----- security of /ws ------------------------------------------------------------------
def test_a_page_of_another_origin_is_refused(make_web) -> None:
    h = make_web()
    with pytest.raises(InvalidStatus) as ei:
        connect(h.ws_url(), origin="http://evil.example", open_timeout=5)
    assert ei.value.response.status_code == 403
    assert b"may not use this stream" in ei.value.response.body
    assert h.server.clients == 0
    # the page's own origins are fine, and so is a program that sends none
    for origin in (f"http://127.0.0.1:{h.port}", f"http://localhost:{h.port}", None):
        with connect(h.ws_url(), origin=origin, open_timeout=5) as c:
            assert recv_json(c)["type"] == "welcome"


def test_configured_origins_are_allowed(make_web) -> None:
    h = make_web(origins=["http://localhost:5173"])
    with connect(h.ws_url(), origin="http://localhost:5173", open_timeout=5) as c:
        assert recv_json(c)["type"] == "welcome"
    with pytest.raises(InvalidStatus):
        connect(h.ws_url(), origin="http://localhost:5174", open_timeout=5)


def test_non_loopback_needs_a_token() -> None:
    with pytest.raises(ConfigError, match="token"):
        WebServer("0.0.0.0", 0)
    WebServer("0.0.0.0", 0, token="a-long-enough-token-1234")  # accepted with one


def test_token_is_required_when_configured(make_web) -> None:
    token = "s3cret-token-for-tests"
    h = make_web(token=token)
    for q in ("", "token=wrong"):
        with pytest.raises(InvalidStatus) as ei:
            connect(h.ws_url(q), open_timeout=5)
        assert ei.value.response.status_code == 401
    with connect(h.ws_url(f"token={token}"), open_timeout=5) as c:
        assert recv_json(c)["type"] == "welcome"
    with connect(
        h.ws_url(), additional_headers={"Authorization": f"Bearer {token}"}, open_timeout=5
    ) as c:
        assert recv_json(c)["type"] == "welcome"


def test_bad_query_parameters_are_refused_at_the_handshake(make_web) -> None:
    h = make_web()
    for q in ("max_rate_hz=fast", "format=xml", "targets=a", "colour=red"):
        with pytest.raises(InvalidStatus) as ei:
            connect(h.ws_url(q), open_timeout=5)
        assert ei.value.response.status_code == 400, q


def test_too_many_clients_get_503(make_web) -> None:
    h = make_web(max_clients=1)
    with h.connect():
        with pytest.raises(InvalidStatus) as ei:
            connect(h.ws_url(), open_timeout=5)
        assert ei.value.response.status_code == 503


# ----- the stream ---------------------------------------------------------------------
def test_welcome_then_poses_in_order_bit_exact(make_web) -> None:
    h = make_web()
    h.call(h.server.publish_state, mode="arcball", target=1)
    with h.connect() as c:
        w = recv_json(c)
        assert w["type"] == "welcome" and w["version"] == 1 and w["heartbeat_ms"] == 1000
        assert w["state"] == {"mode": "arcball", "target": 1}
        sent = []
        for seq in range(1, 201):
            p = pose(seq, target=1 + seq % 2)
            sent.append(p)
            h.publish(p)  # one loop turn each: nothing is superseded
        got = poses_of(recv_until(c, lambda m: m.get("seq") == 200))
    assert got == sent  # order kept, values round-trip bit for bit


def test_a_new_client_gets_the_devices_statuses_and_newest_poses(make_web) -> None:
    h = make_web()
    h.publish(pose(1, 1), pose(2, 2), pose(3, 1))
    h.call(h.server.publish_status, "sim0", "stale", "no data")
    with h.connect() as c:
        w = recv_json(c)
        assert w["devices"] == ["sim0"]
        assert w["status"]["sim0"]["status"] == "stale"
        got = {p.target: p.seq for p in poses_of([recv_json(c), recv_json(c)])}
    assert got == {1: 3, 2: 2}


def test_latest_pose_wins_per_target(make_web) -> None:
    h = make_web()
    with h.connect() as c:
        recv_json(c)
        # 1000 poses of each target within one loop turn: the client gets each target's newest
        batch = [pose(s, target=1 + s % 2) for s in range(1, 2001)]
        h.publish(*batch)
        h.publish(pose(2001, target=3))
        msgs = recv_until(c, lambda m: m.get("seq") == 2001)
        got = poses_of(msgs)
        assert [p.seq for p in got] == [1999, 2000, 2001]
        hb = recv_until(c, lambda m: m["type"] == "heartbeat")[-1]
    assert hb["superseded"] == 2000 - 2 and hb["last_seq"] == 2001


def test_status_changes_all_arrive_in_order_before_later_poses(make_web) -> None:
    h = make_web()
    with h.connect() as c:
        recv_json(c)

        def go() -> None:
            h.server.publish(pose(1))
            h.server.publish_status("sim0", "lost", "unplugged")
            h.server.publish_status("sim0", "connected", "sim0")
            h.server.publish(pose(2))

        h.lt.call(go)
        msgs = recv_until(c, lambda m: m.get("seq") == 2)
    kinds = [(m["type"], m.get("status")) for m in msgs if m["type"] != "device"]
    assert kinds == [("status", "lost"), ("status", "connected"), ("pose", None)]


def test_heartbeats_carry_device_liveness(make_web) -> None:
    h = make_web(heartbeat_s=0.05)
    h.call(h.server.publish_status, "sim0", "connected", "sim0")
    h.call(h.server.publish_status, "hid:1:2", "lost", "unplugged")
    with h.connect() as c:
        hb = recv_until(c, lambda m: m["type"] == "heartbeat")[-1]
    assert hb["devices"] == {"sim0": "connected", "hid:1:2": "lost"}


def test_rate_cap_per_client(make_web) -> None:
    h = make_web()
    slow = h.connect("max_rate_hz=20")
    fast = h.connect()
    for c in (slow, fast):
        assert recv_json(c)["type"] == "welcome"

    async def publish_for(duration: float) -> tuple[int, float]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        seq = 0
        while loop.time() - t0 < duration:
            seq += 1
            h.server.publish(pose(seq))
            await asyncio.sleep(0.001)
        return seq, loop.time() - t0

    last, elapsed = h.lt.run(publish_for(0.6))
    got_slow = poses_of(recv_until(slow, lambda m: m.get("seq") == last))
    got_fast = poses_of(recv_until(fast, lambda m: m.get("seq") == last))
    # at most one per 1/20 s (plus the first, which goes at once), and the newest always last
    assert len(got_slow) <= 20 * elapsed + 2
    assert got_slow[-1].seq == last
    assert len(got_fast) > 3 * (20 * elapsed + 2)  # the cap is per client, not global


def test_subscribe_message_changes_rate_and_targets(make_web) -> None:
    h = make_web()
    with h.connect() as c:
        recv_json(c)
        c.send(json.dumps({"type": "subscribe", "id": 5, "targets": [2]}))
        assert recv_json(c) == {"type": "ack", "id": 5, "of": "subscribe"}
        for s in range(1, 7):
            h.publish(pose(s, target=1 + s % 2))
        got = poses_of(recv_until(c, lambda m: m.get("seq") == 5))
    assert {p.target for p in got} == {2}


def test_binary_format_is_the_protocol_pose_frame(make_web) -> None:
    h = make_web()
    with h.connect("format=binary") as c:
        assert recv_json(c)["format"] == "binary"
        p = pose(7, target=2, device="mouse1")
        h.publish(p)
        dev = recv_json(c)
        assert dev == {"type": "device", "index": 0, "device": "mouse1"}
        data = c.recv(timeout=5)
    assert isinstance(data, bytes) and len(data) == 80
    sync, mtype, length = struct.unpack_from("<BBH", data)
    assert (sync, mtype, length) == (P.SYNC, P.MsgType.POSE, 76)
    seq, t_ns, device, target, *vals = struct.unpack_from("<QqHH7d", data, 4)
    assert (seq, t_ns, device, target) == (7, p.t_ns, 0, 2)
    assert vals == [*p.rbt.t, *p.rbt.r]


# ----- control ------------------------------------------------------------------------
def test_control_messages_reach_the_handler_and_are_acked(make_web) -> None:
    seen: list[P.ControlMessage] = []

    def handler(msg: P.ControlMessage) -> None:
        if isinstance(msg, P.SelectTarget) and msg.target == 9:
            raise ValueError("no object 9 in the scene")
        seen.append(msg)

    h = make_web(control_handler=handler)
    with h.connect() as c:
        recv_json(c)
        reqs = [
            {"type": "reset", "id": 1},
            {"type": "mode", "mode": "trackball", "id": 2},
            {"type": "target", "target": 2, "id": 3},
            {
                "type": "viewport",
                "id": 4,
                "width": 640,
                "height": 480,
                "fovy_deg": 45,
                "eye": {"t": [0, 0, 5], "q": [1, 0, 0, 0]},
            },
            {"type": "target", "target": 9, "id": 5},
        ]
        for r in reqs:
            c.send(json.dumps(r))
        replies = [recv_json(c) for _ in reqs]
    assert [r["type"] for r in replies] == ["ack"] * 4 + ["error"]
    assert [r["id"] for r in replies] == [1, 2, 3, 4, 5]
    assert replies[4]["code"] == "REJECTED" and "no object 9" in replies[4]["message"]
    assert seen[0] == P.Reset(1)
    assert seen[1] == P.SetMode(2, "trackball")
    assert seen[2] == P.SelectTarget(3, 2)
    vp = seen[3]
    assert isinstance(vp, P.SetViewport) and (vp.width, vp.height, vp.fovy_deg) == (640, 480, 45)
    assert vp.eye is not None and tuple(vp.eye.t) == (0.0, 0.0, 5.0)


BAD = [
    (b"\x00\x01binary", "BAD_FRAMING"),
    ("not json {", "BAD_VALUE"),
    ("[1, 2]", "BAD_VALUE"),
    ('{"type": "dance"}', "UNKNOWN_TYPE"),
    ('{"type": "mode", "mode": "spin", "id": 3}', "BAD_VALUE"),
    ('{"type": "mode", "mode": "arcball", "id": -1}', "BAD_VALUE"),
    ('{"type": "target", "target": true}', "BAD_VALUE"),
    ('{"type": "viewport", "width": 0, "height": 480, "fovy_deg": 60}', "BAD_VALUE"),
    ('{"type": "viewport", "width": 64, "height": 48, "fovy_deg": 1e999}', "BAD_VALUE"),
    ('{"type": "viewport", "width": 64, "height": 48, "fovy_deg": NaN}', "BAD_VALUE"),
    (
        '{"type": "viewport", "width": 64, "height": 48, "fovy_deg": 60, "eye": {"t": [0]}}',
        "BAD_VALUE",
    ),
    ('{"type": "viewport", "width": 64, "height": true, "fovy_deg": 60}', "BAD_VALUE"),
    (
        '{"type": "viewport", "width": 64, "height": 48, "fovy_deg": 1' + "0" * 400 + "}",
        "BAD_VALUE",
    ),
    ('{"type": "subscribe", "max_rate_hz": 1e6}', "BAD_VALUE"),
    ('{"type": "subscribe", "targets": [64]}', "BAD_VALUE"),
    ('{"type": "reset", "pad": "' + "x" * 2000 + '"}', "OVER_CAP"),
]


def test_bad_messages_get_an_error_and_nothing_else_breaks(make_web) -> None:
    seen: list[P.ControlMessage] = []
    h = make_web(control_handler=seen.append)
    other = h.connect()
    recv_json(other)
    with h.connect() as c:
        recv_json(c)
        for data, code in BAD:
            c.send(data)
            reply = recv_json(c)
            assert reply["type"] == "error" and reply["code"] == code, (data, reply)
        assert seen == []  # none of them reached the daemon
        c.send(json.dumps({"type": "mode", "mode": "rolling", "id": 77}))
        assert recv_json(c) == {"type": "ack", "id": 77, "of": "mode"}
        h.publish(pose(1))
        assert poses_of(recv_until(c, lambda m: m["type"] == "pose"))[0].seq == 1
    assert poses_of(recv_until(other, lambda m: m["type"] == "pose"))[0].seq == 1


def test_a_message_over_the_frame_cap_closes_that_client_only(make_web) -> None:
    h = make_web()
    other = h.connect()
    recv_json(other)
    c = h.connect()
    recv_json(c)
    c.send("x" * 10_000)
    with pytest.raises(ConnectionClosed) as ei:
        for _ in range(10):
            c.recv(timeout=5)
    assert ei.value.rcvd is not None and ei.value.rcvd.code == 1009  # message too big
    h.publish(pose(3))
    assert poses_of(recv_until(other, lambda m: m["type"] == "pose"))[0].seq == 3


class RawWebSocket:
    """A WebSocket client by hand, so that "not reading" really leaves the socket unread."""

    def __init__(self, port: int, rcvbuf: int = 4096) -> None:
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(5)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(b"0123456789abcdef").decode()
        self.sock.sendall(
            (
                f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self.buf += self.sock.recv(1)  # byte by byte: leave every frame in the kernel
        assert self.buf.startswith(b"HTTP/1.1 101"), self.buf
        self.buf = b""

    def _need(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def recv_json(self) -> dict[str, Any]:
        b0, b1 = self._need(2)
        n = b1 & 0x7F
        if n == 126:
            (n,) = struct.unpack(">H", self._need(2))
        elif n == 127:
            (n,) = struct.unpack(">Q", self._need(8))
        payload = self._need(n)
        assert b0 == 0x81, f"expected a text frame, got opcode byte {b0:#x}"
        return json.loads(payload)

    def close(self) -> None:
        self.sock.close()


def test_a_stalled_client_holds_one_pose_per_target(make_web) -> None:
    """A client that stops reading: the server keeps the newest pose per target, no backlog."""
    h = make_web(stall_timeout_s=30)
    c = RawWebSocket(h.port)
    h.lt.run(h.server.wait_clients(1, 5))

    async def flood(rounds: int) -> int:
        seq = 0
        for _ in range(rounds):
            for target in (1, 2):
                seq += 1
                h.server.publish(pose(seq, target=target, x=0.123456789))
            await asyncio.sleep(0)
        return seq

    try:
        last = h.lt.run(flood(20_000), timeout=60)
        info = h.call(h.server.client_info)[0]
        assert info.pending <= 2 + 1  # one pose per target (plus a heartbeat or reply)
        assert info.buffered_bytes <= 16 * 1024 + 512  # websockets' write limit, one message over
        assert info.sent < last / 4  # most were superseded, not queued
        assert info.superseded > last / 2
        seqs = []
        while not seqs or seqs[-1] != last:
            m = c.recv_json()
            if m["type"] == "pose":
                seqs.append(m["seq"])
        assert seqs == sorted(seqs)
    finally:
        c.close()


def test_a_non_finite_pose_is_skipped_and_the_stream_goes_on(make_web) -> None:
    h = make_web()
    with h.connect() as c:
        recv_json(c)
        bad = Pose(1, 1, "sim0", 1, RigTForm((float("nan"), 0.0, 0.0)))
        h.publish(bad, pose(2))
        got = poses_of(recv_until(c, lambda m: m.get("seq") == 2))
    assert [p.seq for p in got] == [2]
    assert h.server.unencodable == 1
