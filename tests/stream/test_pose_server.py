"""PoseServer and PoseClient over real sockets (temporary Unix paths, TCP port 0)."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import os
import socket
import stat
import struct
import threading

import pytest

from trackballd.controller import Pose
from trackballd.errors import ConfigError, ProtocolError
from trackballd.geometry import Quat, RigTForm
from trackballd.stream import protocol as P
from trackballd.stream.client import PoseClient
from trackballd.stream.server import PoseServer

from .streamkit import RawClient, pose


def _seqs(evs: list) -> list[int]:
    return [e.seq for e in evs if isinstance(e, Pose)]


# ----- the socket file ------------------------------------------------------------
def test_socket_mode_is_0600_and_removed_on_close(make_server) -> None:
    h = make_server()
    st = os.stat(h.path)
    assert stat.S_ISSOCK(st.st_mode)
    assert stat.S_IMODE(st.st_mode) == 0o600
    h.close()
    assert not os.path.exists(h.path)
    h.close()  # idempotent


def test_a_live_server_on_the_path_is_a_clear_error(make_server, loop_thread) -> None:
    h = make_server()
    second = PoseServer(unix_path=h.path)
    with pytest.raises(ProtocolError, match="another trackballd server is listening"):
        loop_thread.run(second.start())
    assert stat.S_ISSOCK(os.stat(h.path).st_mode)  # the live one's file is untouched
    with RawClient(h.path) as c:
        c.hello()


def test_a_stale_socket_file_is_replaced(make_server, sock_dir) -> None:
    path = os.path.join(sock_dir, "s.sock")
    dead = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    dead.bind(path)
    dead.close()  # the file stays, nobody listens: a crashed daemon's leftover
    h = make_server(unix_path=path)
    with RawClient(h.path) as c:
        c.hello()


def test_a_non_socket_at_the_path_is_refused(loop_thread, sock_dir) -> None:
    path = os.path.join(sock_dir, "s.sock")
    with open(path, "w") as f:
        f.write("precious")
    with pytest.raises(ProtocolError, match="not a socket"):
        loop_thread.run(PoseServer(unix_path=path).start())
    with open(path) as f:
        assert f.read() == "precious"


def test_the_fallback_directory_is_created_private_when_a_config_names_it(
    make_server, sock_dir, monkeypatch
) -> None:
    # Without XDG_RUNTIME_DIR the config names /tmp/trackballd-UID/trackballd.sock
    # without creating anything; the server must create that directory (0700) itself.
    from trackballd.stream import paths

    fallback = os.path.join(sock_dir, "tb-uid")
    monkeypatch.setattr(paths, "fallback_dir", lambda: fallback)
    h = make_server(unix_path=os.path.join(fallback, "trackballd.sock"))
    st = os.stat(fallback)
    assert stat.S_ISDIR(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o700
    with RawClient(h.path) as c:
        c.hello()


def test_a_shared_fallback_directory_is_refused(loop_thread, sock_dir, monkeypatch) -> None:
    from trackballd.stream import paths

    fallback = os.path.join(sock_dir, "tb-uid")
    os.mkdir(fallback)
    os.chmod(fallback, 0o777)  # anyone could swap the socket
    monkeypatch.setattr(paths, "fallback_dir", lambda: fallback)
    server = PoseServer(unix_path=os.path.join(fallback, "trackballd.sock"))
    with pytest.raises(ProtocolError, match="not a private directory"):
        loop_thread.run(server.start())


def test_a_missing_socket_directory_is_named(loop_thread, sock_dir) -> None:
    server = PoseServer(unix_path=os.path.join(sock_dir, "no", "such", "s.sock"))
    with pytest.raises(ProtocolError, match=r"directory .*/no/such does not exist"):
        loop_thread.run(server.start())


# ----- streaming ---------------------------------------------------------------------
def test_poses_arrive_in_order_bit_for_bit(make_server) -> None:
    h = make_server()
    with PoseClient(h.path, reconnect=False) as c:
        sent, got = [], []
        for i in range(1, 201):
            p = pose(i, target=1 + i % 3, device="sim0" if i % 2 else "hid:046d:c52b")
            sent.append(p)
            h.publish(p)
            got.append(c.recv(5))
    assert got == sent


def test_distinct_targets_are_never_coalesced(make_server) -> None:
    h = make_server(send_buffer=4096)
    with PoseClient(h.path, reconnect=False) as c:
        h.wait_clients(1)
        sent = [pose(i, target=i) for i in range(1, 1001)]
        for k in range(0, 1000, 10):
            h.publish(*sent[k : k + 10])  # the client reads nothing meanwhile
        got = [c.recv(5) for _ in sent]
    assert got == sent


def test_a_reader_that_keeps_up_gets_increasing_seqs_ending_with_the_newest(make_server) -> None:
    h = make_server()
    with PoseClient(h.path, reconnect=False) as c:
        h.wait_clients(1)
        got: list[int] = []

        def read() -> None:
            while (p := c.recv(10)) is not None:
                got.append(p.seq)
                if p.seq == 5000:
                    return

        t = threading.Thread(target=read)
        t.start()

        async def stream() -> None:
            for i in range(1, 5001):
                h.server.publish(pose(i))
                if i % 8 == 0:
                    await asyncio.sleep(0)

        h.lt.run(stream())
        t.join(20)
    assert got[-1] == 5000
    assert all(a < b for a, b in itertools.pairwise(got))


def test_new_client_gets_devices_status_and_current_poses(make_server) -> None:
    h = make_server()
    h.publish(pose(1, target=0), pose(2, target=1), pose(3, target=2), pose(4, target=1))
    h.publish_status("sim0", "stale", "no data for 1 s")
    with PoseClient(h.path, reconnect=False) as c:
        got = [c.recv(5), c.recv(5), c.recv(5)]
        assert [p.seq for p in got] == [1, 3, 4]  # newest per target, in publish order
        assert c.status["sim0"].status == "stale"
        assert c.status["sim0"].detail == "no data for 1 s"
        assert c.devices == {0: "sim0"}


def test_status_changes_all_arrive_in_order(make_server) -> None:
    h = make_server()
    with RawClient(h.path) as c:
        c.hello()
        h.wait_clients(1)
        h.publish_status("pty0", "lost", "unplugged")
        h.publish_status("pty0", "connected", "reopened")
        a = c.next_event(lambda e: isinstance(e, P.StatusEvent))
        b = c.next_event(lambda e: isinstance(e, P.StatusEvent))
    assert (a.device, a.status, a.detail) == ("pty0", "lost", "unplugged")
    assert (b.status, b.detail) == ("connected", "reopened")


def test_latest_wins_for_a_slow_client_and_its_memory_stays_bounded(make_server) -> None:
    n = 100_000
    h = make_server(send_buffer=8192)
    slow = RawClient(h.path)
    slow.hello()
    fast = PoseClient(h.path, reconnect=False)
    fast.connect(5)
    h.wait_clients(2)
    fast_got: list[int] = []
    done = threading.Event()

    def read_fast() -> None:
        while True:
            p = fast.recv(10)
            if p is None:
                break
            fast_got.append(p.seq)
            if p.seq == n:
                break
        done.set()

    t = threading.Thread(target=read_fast)
    t.start()

    async def flood() -> None:
        for start in range(1, n + 1, 250):
            for i in range(start, min(start + 250, n + 1)):
                h.server.publish(pose(i))
            await asyncio.sleep(0)  # let flushes run between bursts, as the daemon's loop does

    h.lt.run(flood(), timeout=60)
    assert done.wait(20), "the fast client never got the newest pose"
    t.join(5)
    info = h.lt.call(h.server.client_info)
    assert len(info) == 2
    s = info[0]  # oldest first: the slow one
    assert s.paused
    assert s.pending_frames <= 1  # one slot for target 1, nothing queued behind it
    assert s.buffered_bytes <= 2 * P.POSE_FRAME_SIZE
    assert fast_got[-1] == n and fast_got == sorted(set(fast_got))

    # The slow client now reads: a little kernel backlog, then the newest.
    slow.sock.settimeout(5)
    got: list[int] = []
    while not got or got[-1] != n:
        got += _seqs(slow.read_some())
    slow.close()
    fast.close()
    assert got == sorted(set(got))
    assert len(got) < n // 20, len(got)


def test_a_dead_client_is_dropped_and_others_keep_receiving(make_server) -> None:
    h = make_server()
    dead = RawClient(h.path)
    dead.hello()
    with PoseClient(h.path, reconnect=False) as live:
        h.wait_clients(2)
        h.publish(pose(1))
        dead.sock.close()  # gone without a word, like a killed process
        h.wait_clients(1)
        for i in range(2, 50):
            h.publish(pose(i))
        assert [live.recv(5).seq for _ in range(49)] == list(range(1, 50))
    assert h.server.dropped_clients >= 1


def test_a_stalled_client_is_dropped_after_the_stall_timeout(make_server) -> None:
    h = make_server(stall_timeout_s=0.2, heartbeat_s=0.05, send_buffer=4096)
    stalled = RawClient(h.path)
    stalled.hello()
    with PoseClient(h.path, reconnect=False) as live:
        h.wait_clients(2)
        last: list[int] = []
        t = threading.Thread(
            target=lambda: last.extend(
                p.seq for p in iter(lambda: live.recv(10), None) if p.seq > 10**6
            )
        )
        t.start()

        async def fill() -> None:
            for i in range(1, 3000):
                for j in range(8):
                    h.server.publish(pose(i * 8 + j, target=j))
                await asyncio.sleep(0)

        h.lt.run(fill())
        h.wait_clients(1)  # the stalled one was timed out; the live one stays
        h.close()  # ends the live client's iteration
        t.join(5)
    evs = stalled.read_until_eof()
    assert stalled.eof
    stalled.close()
    assert not any(isinstance(e, P.Goodbye) for e in evs)  # aborted, not said goodbye to


def test_heartbeats_arrive(make_server) -> None:
    h = make_server(heartbeat_s=0.05)
    with RawClient(h.path) as c:
        c.hello()
        h.publish(pose(7))
        hb = c.next_event(lambda e: isinstance(e, P.Heartbeat))
        assert hb.last_seq == 7


def test_poses_the_publisher_dropped_count_as_superseded_for_subscribers(make_server) -> None:
    # The daemon publishes only each drain's newest pose per target and says how many
    # it replaced; a client's heartbeat must account for them (received + superseded
    # = computed), and only for targets it subscribed to.
    h = make_server(heartbeat_s=0.05)
    with RawClient(h.path) as c, RawClient(h.path) as eye_only:
        c.hello()
        eye_only.hello()
        eye_only.send(P.encode_subscribe(1, target_mask=P.target_mask([0])))
        eye_only.next_event(lambda e: isinstance(e, P.Ack))
        h.wait_clients(2)

        def go() -> None:
            h.server.publish(pose(10, target=1), superseded=9)  # seqs 1..9 never offered
            h.server.publish(pose(11, target=0))

        h.lt.call(go)
        c.next_event(lambda e: isinstance(e, Pose) and e.seq == 11)
        hb = c.next_event(lambda e: isinstance(e, P.Heartbeat) and e.last_seq == 11)
        assert hb.superseded == 9
        hb = eye_only.next_event(lambda e: isinstance(e, P.Heartbeat) and e.last_seq == 11)
        assert hb.superseded == 0


def test_close_says_goodbye(make_server) -> None:
    h = make_server()
    with RawClient(h.path) as c:
        c.hello()
        h.wait_clients(1)
        h.close()
        evs = c.read_until_eof()
    assert isinstance(evs[-1], P.Goodbye) and evs[-1].code == P.GoodbyeCode.SHUTDOWN


def test_client_reconnects_when_the_server_restarts(make_server, sock_dir) -> None:
    path = os.path.join(sock_dir, "s.sock")
    h1 = make_server(unix_path=path, control_handler=lambda m: None)
    c = PoseClient(path, backoff_s=(0.01, 0.05))
    c.connect(5)
    h1.publish(pose(1))
    assert c.recv(5).seq == 1
    c.send_viewport(1024, 768, 50.0, wait=True)
    h1.close()
    got = []
    h2 = make_server(unix_path=path, control_handler=got.append)
    h2.publish(pose(2))
    p = c.recv(10)
    assert p is not None and p.seq == 2
    assert c.reconnects == 1
    c.reset(wait=True)  # control works on the new connection
    c.close()
    # The viewport was re-sent on reconnect, before the reset.
    assert got[0] == P.SetViewport(got[0].request_id, 1024, 768, 50.0, None)
    assert isinstance(got[1], P.Reset)


def test_client_without_reconnect_ends_iteration_on_goodbye(make_server) -> None:
    h = make_server()
    c = PoseClient(h.path, reconnect=False)
    c.connect(5)
    h.publish(pose(1))
    h.close()
    assert [p.seq for p in c] == [1]
    c.close()


def test_connect_to_nothing_is_a_clear_error(sock_dir) -> None:
    c = PoseClient(os.path.join(sock_dir, "none.sock"), reconnect=False)
    with pytest.raises(ProtocolError, match=r"cannot connect.*No such file"):
        c.connect(1)


def test_close_from_another_thread_ends_iteration(make_server) -> None:
    h = make_server()
    c = PoseClient(h.path)
    c.connect(5)
    h.wait_clients(1)
    out: list[Pose] = []
    two = threading.Event()

    def consume() -> None:
        for p in c:
            out.append(p)
            if len(out) == 2:
                two.set()

    t = threading.Thread(target=consume)
    t.start()
    h.publish(pose(1))
    h.publish(pose(2))
    assert two.wait(5)
    c.close()  # from this thread, while the other is blocked reading
    t.join(5)
    assert not t.is_alive() and [p.seq for p in out] == [1, 2]


def test_latest_drains_without_blocking(make_server) -> None:
    h = make_server()
    with PoseClient(h.path, reconnect=False) as c:
        assert c.latest() == {}  # nothing yet: returns at once
        h.publish(pose(1, target=2), *[pose(i, target=1) for i in range(2, 500)])
        h.publish(pose(500, target=1))
        while (p := c.recv(5)) is not None and p.seq != 500:
            pass
        lat = c.latest()
        assert {t: p.seq for t, p in lat.items()} == {1: 500, 2: 1}
        assert c.recv(0) is None  # latest() took everything


def test_subscribe_filters_targets_and_limits_rate(make_server) -> None:
    h = make_server(control_handler=lambda msg: None)
    with PoseClient(h.path, targets=[2], max_rate_hz=50, reconnect=False) as c:
        # The SUBSCRIBE is sent right after WELCOME; an ACK-ed request behind it
        # proves the server has applied it.
        c.reset(wait=True)

        async def burst() -> None:
            for i in range(1, 401):
                h.server.publish(pose(i, target=1 + i % 2))
                await asyncio.sleep(0)

        h.lt.run(burst())
        got = []
        while not got or got[-1].seq != 399:
            p = c.recv(5)
            assert p is not None
            got.append(p)
    assert {p.target for p in got} == {2}
    assert len(got) < 100  # 200 matching poses, rate-limited to 50 Hz


# ----- control -----------------------------------------------------------------------
def test_control_messages_reach_the_handler(make_server) -> None:
    got: list[P.ControlMessage] = []
    h = make_server(control_handler=got.append)
    eye = RigTForm((0.1, 0.2, 4.0), Quat.from_axis_angle((1, 1, 0), 0.25))
    with PoseClient(h.path, reconnect=False) as c:
        r1 = c.select_target(2, wait=True)
        r2 = c.set_mode("rolling", wait=True)
        r3 = c.send_viewport(1280, 720, 45.0, eye, wait=True)
        r4 = c.reset(wait=True)
    assert got == [
        P.SelectTarget(r1, 2),
        P.SetMode(r2, "rolling"),
        P.SetViewport(r3, 1280, 720, 45.0, eye.normalized()),
        P.Reset(r4),
    ]
    assert got[2].eye is not None and got[2].eye.t == eye.t  # translation bit for bit


def test_async_handler_and_handler_refusals(make_server) -> None:
    seen: list[P.ControlMessage] = []

    async def handler(msg: P.ControlMessage) -> None:
        await asyncio.sleep(0)
        if isinstance(msg, P.SelectTarget) and msg.target > 3:
            raise ValueError(f"no target {msg.target}; the scene has 3 objects")
        if isinstance(msg, P.SetMode) and msg.mode == "rolling":
            raise RuntimeError("bug")
        seen.append(msg)

    h = make_server(control_handler=handler)
    with PoseClient(h.path, reconnect=False) as c:
        c.select_target(1, wait=True)
        with pytest.raises(ProtocolError, match=r"REJECTED for SELECT_TARGET.*no target 9"):
            c.select_target(9, wait=True)
        with pytest.raises(ProtocolError, match=r"INTERNAL.*RuntimeError"):
            c.set_mode("rolling", wait=True)
        h.publish(pose(1))
        assert c.recv(5).seq == 1  # still streaming
        # Fire-and-forget errors surface at the next call.
        c.select_target(8)
        with pytest.raises(ProtocolError, match="no target 8"):
            while c.recv(5) is not None:
                pass
    assert [type(m) for m in seen] == [P.SelectTarget]


def test_no_handler_means_rejected(make_server) -> None:
    h = make_server()
    with PoseClient(h.path, reconnect=False) as c, pytest.raises(ProtocolError, match="REJECTED"):
        c.reset(wait=True)


def _vp(rid: int, w: int, h: int, fovy: float, flags: int = 0, q=(1, 0, 0, 0)) -> bytes:
    return struct.pack("<IIII8d", rid, w, h, flags, fovy, 0, 0, 0, *q)


def test_bad_control_messages_get_error_replies_and_streaming_continues(make_server) -> None:
    got: list[P.ControlMessage] = []
    h = make_server(control_handler=got.append)
    with RawClient(h.path) as c:
        c.hello()
        c.frame(0x99, struct.pack("<I", 1))  # unknown type
        c.frame(0x84, struct.pack("<IB", 2, 1))  # wrong size
        c.frame(0x85, _vp(3, 640, 480, float("nan")))  # NaN
        c.frame(0x85, _vp(4, 0, 480, 60.0))  # out of range
        c.frame(0x84, struct.pack("<IB3x", 5, 9))  # no such mode
        c.frame(0x85, _vp(6, 640, 480, 60.0, 1, q=(0.0, 0.0, 0.0, 0.0)))  # zero quaternion
        c.frame(0x85, struct.pack("<I", 7) + bytes(5000))  # over the cap
        c.frame(0x82, struct.pack("<I", 8))  # and a good one
        codes = {}
        while 8 not in codes:
            e = c.next_event(lambda e: isinstance(e, (P.ErrorReply, P.Ack)))
            codes[e.request_id] = e.code if isinstance(e, P.ErrorReply) else "ack"
        assert codes == {
            1: P.ErrorCode.UNKNOWN_TYPE,
            2: P.ErrorCode.BAD_SIZE,
            3: P.ErrorCode.BAD_VALUE,
            4: P.ErrorCode.BAD_VALUE,
            5: P.ErrorCode.BAD_VALUE,
            6: P.ErrorCode.BAD_VALUE,
            7: P.ErrorCode.OVER_CAP,
            8: "ack",
        }
        h.publish(pose(42))
        assert c.next_event(lambda e: isinstance(e, Pose)).seq == 42
    assert got == [P.Reset(8)]


@pytest.mark.parametrize(
    "data",
    [
        b"GET / HTTP/1.1\r\nHost: x\r\n\r\n",
        P.encode_reset(1),  # not a HELLO
        P.encode_hello(min_version=7, max_version=9),
    ],
)
def test_garbage_before_the_handshake_is_disconnected_with_an_error(make_server, data) -> None:
    h = make_server()
    with RawClient(h.path) as c:
        c.send(data)
        evs = c.read_until_eof()
    assert len(evs) == 1 and isinstance(evs[0], P.ErrorReply) and evs[0].fatal
    assert h.server.clients == 0


def test_garbage_framing_mid_stream_is_disconnected(make_server) -> None:
    h = make_server()
    with PoseClient(h.path, reconnect=False) as other, RawClient(h.path) as c:
        c.hello()
        h.wait_clients(2)
        c.send(b"\x00\x01\x02\x03 definitely not a frame")
        evs = c.read_until_eof()
        errs = [e for e in evs if isinstance(e, P.ErrorReply)]
        assert errs and errs[-1].code == P.ErrorCode.BAD_FRAMING
        h.wait_clients(1)
        h.publish(pose(5))
        assert other.recv(5).seq == 5


def test_a_client_flooding_bad_messages_is_cut_off_not_buffered(make_server) -> None:
    h = make_server(send_buffer=4096)
    with PoseClient(h.path, reconnect=False) as other, RawClient(h.path) as c:
        c.hello()
        h.wait_clients(2)
        flood = b"".join(struct.pack("<BBHI", 0xB7, 0x99, 4, i) for i in range(20000))
        with contextlib.suppress(BrokenPipeError, ConnectionResetError):
            c.send(flood)  # never reads a reply
        h.wait_clients(1)
        h.publish(pose(3))
        assert other.recv(5).seq == 3


def test_hello_timeout(make_server) -> None:
    h = make_server(hello_timeout_s=0.05, heartbeat_s=0.05)
    with RawClient(h.path) as c:
        evs = c.read_until_eof()
    assert [e.code for e in evs if isinstance(e, P.ErrorReply)] == [P.ErrorCode.TIMEOUT]


def test_too_many_clients(make_server) -> None:
    h = make_server(max_clients=1)
    with RawClient(h.path) as a, RawClient(h.path) as b:
        a.hello()
        evs = b.read_until_eof()
    assert [e.code for e in evs if isinstance(e, P.ErrorReply)] == [P.ErrorCode.TOO_MANY_CLIENTS]


# ----- TCP -----------------------------------------------------------------------------
def test_tcp_loopback_without_token(make_server) -> None:
    h = make_server(unix_path=False, tcp=("127.0.0.1", 0))
    port = h.server.tcp_port
    assert port
    with PoseClient(tcp=("127.0.0.1", port), reconnect=False) as c:
        h.publish(pose(1))
        assert c.recv(5).seq == 1


def test_tcp_requires_the_token_when_configured(make_server) -> None:
    h = make_server(tcp=("127.0.0.1", 0), token="s3cret")
    port = h.server.tcp_port
    for token in (None, "wrong"):
        c = PoseClient(tcp=f"127.0.0.1:{port}", token=token)
        with pytest.raises(ProtocolError, match="AUTH_FAILED"):
            c.connect(5)
        with pytest.raises(ProtocolError, match="AUTH_FAILED"):  # and it does not retry
            c.latest()
        c.close()
    with PoseClient(tcp=("127.0.0.1", port), token="s3cret", reconnect=False) as c:
        h.publish(pose(2))
        assert c.recv(5).seq == 2
    with PoseClient(h.path, reconnect=False) as c:  # the 0600 Unix socket needs none
        h.publish(pose(3))
        assert [c.recv(5).seq, c.recv(5).seq] == [2, 3]  # the current pose on connect, then new


def test_non_loopback_bind_needs_a_token(make_server) -> None:
    with pytest.raises(ConfigError, match=r"non-loopback.*token"):
        PoseServer(unix_path=False, tcp=("0.0.0.0", 0))
    h = make_server(unix_path=False, tcp=("0.0.0.0", 0), token=b"t0ken")
    port = h.server.tcp_port
    with RawClient(tcp=("127.0.0.1", port)) as c:
        c.send(P.encode_hello(b""))
        evs = c.read_until_eof()
    assert [e.code for e in evs if isinstance(e, P.ErrorReply)] == [P.ErrorCode.AUTH_FAILED]
    with PoseClient(tcp=("127.0.0.1", port), token="t0ken", reconnect=False) as c:
        h.publish(pose(1))
        assert c.recv(5).seq == 1


def test_server_config_errors() -> None:
    with pytest.raises(ConfigError):
        PoseServer(unix_path=False, tcp=None)
    with pytest.raises(ConfigError, match="token"):
        PoseServer(unix_path=False, tcp=("127.0.0.1", 0), token="x" * 200)


def test_a_silent_server_is_detected_by_missing_heartbeats(sock_dir) -> None:
    # A "server" that says WELCOME (heartbeat 50 ms) and then nothing: hung.
    path = os.path.join(sock_dir, "hung.sock")
    lsock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    lsock.bind(path)
    lsock.listen(4)
    lsock.settimeout(10)
    c = PoseClient(path, backoff_s=(0.01, 0.01))
    got: list[object] = []
    t = threading.Thread(target=lambda: got.append(c.recv(10)))
    try:
        t.start()
        first, _ = lsock.accept()
        assert first.recv(64)[:2] == b"\xb7\x81"  # HELLO
        first.sendall(P.encode_welcome(1, 50, 0))
        second, _ = lsock.accept()  # the client gave up on the silent one and came back
        assert second.recv(64)[:2] == b"\xb7\x81"
        second.sendall(
            P.encode_welcome(1, 1000, 0)
            + P.encode_device(0, "d")
            + P.encode_pose(1, 2, 0, 1, (0, 0, 0), (1, 0, 0, 0))
        )
        t.join(10)
        assert [p.seq for p in got] == [1]  # type: ignore[attr-defined]
        assert c.reconnects == 1
        first.close()
        second.close()
    finally:
        c.close()
        lsock.close()
