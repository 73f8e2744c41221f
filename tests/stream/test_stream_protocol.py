"""The wire format, sans I/O.

Oracles: byte strings written out by hand from docs/protocol.md (IEEE-754
doubles known by heart: 1.0 = 3ff0..., -2.0 = c000..., 0.5 = 3fe0...), and
numpy structured dtypes with explicit little-endian fields (an encoder
independent of `struct`).
"""

from __future__ import annotations

import contextlib
import math
import struct
from dataclasses import FrozenInstanceError

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trackballd.controller import Pose
from trackballd.errors import ProtocolError
from trackballd.geometry import Quat, RigTForm
from trackballd.stream import protocol as P


def frame(mtype: int, payload: bytes) -> bytes:
    return bytes([0xB7, mtype]) + len(payload).to_bytes(2, "little") + payload


HELLO = frame(0x81, b"TKBD" + (1).to_bytes(2, "little") + (1).to_bytes(2, "little") + bytes(4))


def opened(token: bytes | None = None) -> P.ServerConnection:
    c = P.ServerConnection(token=token)
    evs = c.receive_data(HELLO)
    assert evs == [P.Opened(1)]
    return c


# ----- byte layouts -------------------------------------------------------------
def test_pose_frame_bytes_match_the_documented_example() -> None:
    got = P.encode_pose(1, 2, 3, 4, (1.0, -2.0, 0.5), (1.0, 0.0, 0.0, 0.0))
    expected = bytes.fromhex(
        "b7024c00"  # sync, POSE, payload length 76
        "0100000000000000"  # seq 1
        "0200000000000000"  # t_ns 2
        "0300"  # device index 3
        "0400"  # target 4
        "000000000000f03f"  # tx 1.0
        "00000000000000c0"  # ty -2.0
        "000000000000e03f"  # tz 0.5
        "000000000000f03f"  # qw 1.0
        "0000000000000000"  # qx
        "0000000000000000"  # qy
        "0000000000000000"  # qz
    )
    assert got == expected
    assert len(got) == P.POSE_FRAME_SIZE == 80


def test_hello_and_welcome_bytes() -> None:
    assert P.encode_hello(b"ab") == bytes.fromhex("b7810e00544b424401000100000000006162")
    assert P.encode_welcome(1, 1000, 5) == bytes.fromhex(
        "b7011400544b424401000000e80300000500000000000000"
    )


POSE_DTYPE = np.dtype(
    [
        ("sync", "u1"),
        ("type", "u1"),
        ("len", "<u2"),
        ("seq", "<u8"),
        ("t_ns", "<i8"),
        ("device", "<u2"),
        ("target", "<u2"),
        ("t", "<f8", 3),
        ("q", "<f8", 4),
    ]
)
VIEWPORT_DTYPE = np.dtype(
    [
        ("sync", "u1"),
        ("type", "u1"),
        ("len", "<u2"),
        ("id", "<u4"),
        ("w", "<u4"),
        ("h", "<u4"),
        ("flags", "<u4"),
        ("fovy", "<f8"),
        ("t", "<f8", 3),
        ("q", "<f8", 4),
    ]
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(
    seq=st.integers(0, 2**64 - 1),
    t_ns=st.integers(-(2**63), 2**63 - 1),
    dev=st.integers(0, 0xFFFF),
    target=st.integers(0, 0xFFFF),
    t=st.tuples(finite, finite, finite),
    q=st.tuples(finite, finite, finite, finite),
)
def test_pose_layout_against_numpy_dtype(seq, t_ns, dev, target, t, q) -> None:
    arr = np.frombuffer(P.encode_pose(seq, t_ns, dev, target, t, q), dtype=POSE_DTYPE)[0]
    assert (arr["sync"], arr["type"], arr["len"]) == (0xB7, 0x02, 76)
    assert (int(arr["seq"]), int(arr["t_ns"]), int(arr["device"]), int(arr["target"])) == (
        seq,
        t_ns,
        dev,
        target,
    )
    assert [float(v) for v in arr["t"]] == list(t)
    assert [float(v) for v in arr["q"]] == list(q)  # w first


def test_viewport_layout_against_numpy_dtype() -> None:
    eye = RigTForm((0.25, -1.0, 4.0), Quat.from_axis_angle((1, 0, 0), 0.3))
    b = P.encode_set_viewport(7, 1280, 720, 45.0, eye)
    arr = np.frombuffer(b, dtype=VIEWPORT_DTYPE)[0]
    assert (arr["type"], arr["len"], arr["id"], arr["w"], arr["h"], arr["flags"]) == (
        0x85,
        80,
        7,
        1280,
        720,
        1,
    )
    assert float(arr["fovy"]) == 45.0
    assert tuple(float(v) for v in arr["t"]) == eye.t
    assert tuple(float(v) for v in arr["q"]) == tuple(eye.r)


def test_encode_rejects_unencodable_poses() -> None:
    with pytest.raises(ValueError, match="target u16"):
        P.encode_pose(1, 0, 0, 70000, (0, 0, 0), (1, 0, 0, 0))
    with pytest.raises(ValueError):
        P.encode_pose(-1, 0, 0, 0, (0, 0, 0), (1, 0, 0, 0))


def test_text_fields_are_cut_on_a_character_boundary() -> None:
    b = P.encode_device(0, "é" * 200)  # 400 bytes of UTF-8
    payload = b[4:]
    assert len(payload) - 2 <= P.MAX_NAME_BYTES
    assert payload[2:].decode("utf-8") == "é" * (P.MAX_NAME_BYTES // 2)


# ----- server side: handshake ---------------------------------------------------------
def test_hello_negotiates_the_highest_common_version() -> None:
    c = P.ServerConnection()
    evs = c.receive_data(P.encode_hello(min_version=1, max_version=9))
    assert evs == [P.Opened(1)]


@pytest.mark.parametrize(
    ("data", "code"),
    [
        (b"GET / HTTP/1.1\r\n\r\n", P.ErrorCode.BAD_FRAMING),
        (frame(0x82, bytes(4)), P.ErrorCode.BAD_HELLO),  # RESET before HELLO
        (frame(0x81, b"NOPE" + bytes(8)), P.ErrorCode.BAD_HELLO),
        (frame(0x81, b"TKBD"), P.ErrorCode.BAD_HELLO),  # short
        (frame(0x81, b"TKBD" + bytes([2, 0, 5, 0]) + bytes(4)), P.ErrorCode.UNSUPPORTED_VERSION),
        (frame(0x81, b"TKBD" + bytes(12) + bytes(300)), P.ErrorCode.BAD_HELLO),  # over cap
    ],
)
def test_bad_handshakes_are_fatal(data: bytes, code: P.ErrorCode) -> None:
    c = P.ServerConnection()
    evs = c.receive_data(data)
    assert len(evs) == 1 and isinstance(evs[0], P.ErrorOut)
    assert evs[0].fatal and evs[0].code == code
    assert evs[0].frame[:2] == b"\xb7\x07" and int.from_bytes(evs[0].frame[4:6], "little") == code
    assert c.closed
    assert c.receive_data(HELLO) == []  # nothing after a fatal error


def test_token_is_checked() -> None:
    ok = P.ServerConnection(token=b"s3cret")
    assert ok.receive_data(P.encode_hello(b"s3cret")) == [P.Opened(1)]
    for wrong in (b"", b"s3cre", b"s3cret!", b"S3CRET"):
        c = P.ServerConnection(token=b"s3cret")
        (ev,) = c.receive_data(P.encode_hello(wrong))
        assert isinstance(ev, P.ErrorOut) and ev.code == P.ErrorCode.AUTH_FAILED and ev.fatal


# ----- server side: control messages --------------------------------------------------
def test_valid_control_messages_decode() -> None:
    c = opened()
    eye = RigTForm((0.0, 1.0, 5.0), Quat.from_axis_angle((0, 1, 0), 0.5))
    data = (
        frame(0x82, struct.pack("<I", 1))
        + frame(0x83, struct.pack("<IH2x", 2, 0))
        + frame(0x84, struct.pack("<IB3x", 3, 1))
        + frame(0x85, struct.pack("<IIII8d", 4, 640, 480, 0, 60.0, 0, 0, 0, 1, 0, 0, 0))
        + frame(0x85, struct.pack("<IIII8d", 5, 800, 600, 1, 30.0, *eye.t, *eye.r))
        + frame(0x86, struct.pack("<IIQ", 6, 60, 0b110))
    )
    assert c.receive_data(data) == [
        P.Reset(1),
        P.SelectTarget(2, 0),
        P.SetMode(3, "trackball"),
        P.SetViewport(4, 640, 480, 60.0, None),
        P.SetViewport(5, 800, 600, 30.0, eye.normalized()),
        P.Subscribe(6, 60, 0b110),
    ]


def _one_error(c: P.ServerConnection, data: bytes) -> P.ErrorOut:
    (ev,) = c.receive_data(data)
    assert isinstance(ev, P.ErrorOut), ev
    assert not ev.fatal
    return ev


def _vp(rid: int, w: int, h: int, fovy: float, flags: int = 0, t=(0, 0, 0), q=(1, 0, 0, 0)):
    return frame(0x85, struct.pack("<IIII8d", rid, w, h, flags, fovy, *t, *q))


@pytest.mark.parametrize(
    ("data", "code", "rid", "words"),
    [
        (frame(0x99, struct.pack("<I", 11)), P.ErrorCode.UNKNOWN_TYPE, 11, "unknown"),
        (frame(0x02, struct.pack("<I", 12)), P.ErrorCode.UNKNOWN_TYPE, 12, "unknown"),
        (frame(0x84, struct.pack("<IB", 13, 1)), P.ErrorCode.BAD_SIZE, 13, "8 bytes, got 5"),
        (frame(0x82, b""), P.ErrorCode.BAD_SIZE, 0, "RESET"),
        (frame(0x84, struct.pack("<IB3x", 14, 7)), P.ErrorCode.BAD_VALUE, 14, "mode"),
        (_vp(15, 640, 480, math.nan), P.ErrorCode.BAD_VALUE, 15, "fovy"),
        (_vp(16, 640, 480, 180.0), P.ErrorCode.BAD_VALUE, 16, "fovy"),
        (_vp(17, 0, 480, 60.0), P.ErrorCode.BAD_VALUE, 17, "width"),
        (_vp(18, 640, 99999, 60.0), P.ErrorCode.BAD_VALUE, 18, "height"),
        (_vp(19, 640, 480, 60.0, 1, t=(0, math.inf, 0)), P.ErrorCode.BAD_VALUE, 19, "translation"),
        (_vp(20, 640, 480, 60.0, 1, q=(2, 0, 0, 0)), P.ErrorCode.BAD_VALUE, 20, "unit"),
        (_vp(21, 640, 480, 60.0, 1, q=(math.nan, 0, 0, 0)), P.ErrorCode.BAD_VALUE, 21, "finite"),
        (frame(0x86, struct.pack("<IIQ", 22, 10**6, 0)), P.ErrorCode.BAD_VALUE, 22, "max_rate"),
        (frame(0x81, P.encode_hello()[4:]), P.ErrorCode.BAD_VALUE, 0, "HELLO only once"),
    ],
)
def test_bad_control_messages_get_error_replies(data, code, rid, words) -> None:
    c = opened()
    ev = _one_error(c, data)
    assert ev.code == code
    assert words in ev.message
    reply = P.ClientConnection()
    reply.opened = True
    (er,) = reply.receive_data(ev.frame)
    assert isinstance(er, P.ErrorReply)
    assert (er.code, er.request_id, er.ref_type) == (code, rid, data[1])
    # ...and the connection goes on.
    assert c.receive_data(frame(0x82, struct.pack("<I", 99))) == [P.Reset(99)]


def test_over_cap_frames_are_skipped_not_buffered() -> None:
    c = opened()
    big = frame(0x85, struct.pack("<I", 5) + bytes(60000))
    evs = []
    for i in range(0, len(big), 977):  # arrives in pieces
        evs += c.receive_data(big[i : i + 977])
        assert len(c._buf) <= P.HEADER_SIZE + P.MAX_CONTROL_PAYLOAD
    assert len(evs) == 1 and isinstance(evs[0], P.ErrorOut)
    assert evs[0].code == P.ErrorCode.OVER_CAP and not evs[0].fatal
    assert c.receive_data(frame(0x82, struct.pack("<I", 6))) == [P.Reset(6)]


def test_bad_sync_after_handshake_is_fatal() -> None:
    c = opened()
    evs = c.receive_data(frame(0x82, struct.pack("<I", 1)) + b"\x00garbage")
    assert evs[0] == P.Reset(1)
    assert isinstance(evs[1], P.ErrorOut) and evs[1].code == P.ErrorCode.BAD_FRAMING
    assert evs[1].fatal and "offset 24" in evs[1].message


# ----- split invariance and fuzz --------------------------------------------------------
def _feed_split(c, data: bytes, cuts: list[int]) -> list:
    out, last = [], 0
    for cut in [*sorted(set(cuts)), len(data)]:
        out += c.receive_data(data[last:cut])
        last = cut
    return out


control_stream = st.lists(
    st.one_of(
        st.builds(lambda r: frame(0x82, struct.pack("<I", r)), st.integers(0, 2**32 - 1)),
        st.builds(
            lambda r, m: frame(0x84, struct.pack("<IB3x", r, m)),
            st.integers(0, 9),
            st.integers(0, 255),
        ),
        st.builds(lambda b: frame(0x85, b), st.binary(max_size=90)),
        st.builds(lambda t, b: frame(t, b), st.integers(0, 255), st.binary(max_size=40)),
        st.binary(max_size=12),  # raw garbage
    ),
    max_size=12,
).map(b"".join)


@settings(max_examples=300, deadline=None)
@given(data=control_stream, cuts=st.lists(st.integers(0, 2000), max_size=8))
def test_server_decoder_never_raises_and_ignores_splits(data: bytes, cuts: list[int]) -> None:
    whole = opened().receive_data(data)
    cuts = [c for c in cuts if c < len(data)]
    assert _feed_split(opened(), data, cuts) == whole
    for ev in whole:
        assert isinstance(
            ev, (P.ErrorOut, P.Reset, P.SelectTarget, P.SetMode, P.SetViewport, P.Subscribe)
        )


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=400))
def test_server_decoder_on_pure_garbage(data: bytes) -> None:
    c = P.ServerConnection()
    for ev in c.receive_data(data):
        assert isinstance(ev, (P.ErrorOut, P.Opened))


def _server_stream(n: int) -> bytes:
    parts = [
        P.encode_welcome(1, 1000, 42),
        P.encode_device(0, "sim0"),
        P.encode_device(1, "hid:046d:c52b"),
    ]
    for i in range(n):
        parts.append(P.encode_pose(i, i * 10, i % 2, i % 3, (i, -i, 0.5), (1, 0, 0, 0)))
        if i % 4 == 0:
            parts.append(P.encode_status(i % 2, "lost" if i % 8 else "connected", "x" * i, i))
        if i % 5 == 0:
            parts.append(P.encode_heartbeat(i, i, 0))
    parts += [P.encode_ack(3, 0x82), P.encode_error(7, 0x85, 4, "fovy"), P.encode_goodbye(0, "bye")]
    return b"".join(parts)


def test_client_decoder_round_trip() -> None:
    evs = P.ClientConnection().receive_data(_server_stream(20))
    assert evs[0] == P.Welcome(1, 1000, 42)
    poses = [e for e in evs if isinstance(e, Pose)]
    assert [p.seq for p in poses] == list(range(20))
    assert poses[3] == Pose(3, 30, "hid:046d:c52b", 0, RigTForm((3.0, -3.0, 0.5)))
    statuses = [e for e in evs if isinstance(e, P.StatusEvent)]
    assert statuses[1] == P.StatusEvent(0, "sim0", "lost", "x" * 4, 4)
    assert evs[-3:] == [P.Ack(3, 0x82), P.ErrorReply(7, 0x85, 4, "fovy"), P.Goodbye(0, "bye")]


@settings(max_examples=100, deadline=None)
@given(cuts=st.lists(st.integers(0, 3000), max_size=20))
def test_client_decoder_ignores_splits(cuts: list[int]) -> None:
    data = _server_stream(20)
    whole = P.ClientConnection().receive_data(data)
    assert _feed_split(P.ClientConnection(), data, [c for c in cuts if c < len(data)]) == whole


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=300))
def test_client_decoder_on_garbage_raises_only_protocol_error(data: bytes) -> None:
    c = P.ClientConnection()
    with contextlib.suppress(ProtocolError):
        c.receive_data(P.encode_welcome(1, 1000, 0) + data)


def test_client_decoder_rejects_what_servers_must_not_send() -> None:
    with pytest.raises(ProtocolError, match="expected WELCOME"):
        P.ClientConnection().receive_data(P.encode_pose(1, 0, 0, 0, (0, 0, 0), (1, 0, 0, 0)))
    c = P.ClientConnection()
    with pytest.raises(ProtocolError, match="never announced"):
        c.receive_data(
            P.encode_welcome(1, 0, 0) + P.encode_pose(1, 0, 5, 0, (0, 0, 0), (1, 0, 0, 0))
        )
    with pytest.raises(ProtocolError, match="sync"):
        P.ClientConnection().receive_data(b"HTTP/1.1 200 OK\r\n")


def test_client_decoder_frame_by_frame_equals_whole() -> None:
    """One read a frame (the usual case: a lone POSE frame has its own quick path)."""
    data = _server_stream(20)
    whole = P.ClientConnection().receive_data(data)
    c = P.ClientConnection()
    got, pos = [], 0
    while pos < len(data):
        _, _, length = P.HEADER.unpack_from(data, pos)
        got += c.receive_data(memoryview(data)[pos : pos + P.HEADER_SIZE + length])
        pos += P.HEADER_SIZE + length
    assert got == whole
    # a lone frame that is not a good POSE says why, as it does inside a longer read
    c = P.ClientConnection()
    c.receive_data(P.encode_welcome(1, 0, 0) + P.encode_device(0, "d"))
    with pytest.raises(ProtocolError, match="never announced"):
        c.receive_data(P.encode_pose(1, 0, 9, 0, (0, 0, 0), (1, 0, 0, 0)))
    bad = bytearray(P.encode_pose(1, 0, 0, 0, (0, 0, 0), (1, 0, 0, 0)))
    bad[0] ^= 0xFF
    c = P.ClientConnection()
    c.receive_data(P.encode_welcome(1, 0, 0) + P.encode_device(0, "d"))
    with pytest.raises(ProtocolError, match="sync"):
        c.receive_data(bytes(bad))


def test_lone_pose_takes_one_whole_good_pose_frame_and_leaves_the_rest() -> None:
    """`lone_pose`, PoseClient's quick path for a read holding one POSE frame: the same
    Pose the full decoder gives, or None for anything else, which `receive_data` then
    decodes (or names the fault of) as if the quick path were not there."""
    good = P.encode_pose(7, 99, 0, 2, (1.0, -2.0, 3.5), (0.5, 0.5, -0.5, 0.5))
    hello = P.encode_welcome(1, 0, 0) + P.encode_device(0, "d")
    c = P.ClientConnection()
    assert c.lone_pose(good, len(good)) is None  # before WELCOME it is not a pose yet
    c.receive_data(hello)
    p = c.lone_pose(bytearray(good) + bytes(100), len(good))  # a read buffer, n bytes used
    assert p == Pose(7, 99, "d", 2, RigTForm((1.0, -2.0, 3.5), Quat(0.5, 0.5, -0.5, 0.5)))
    assert type(p) is Pose and type(p.rbt) is RigTForm and type(p.rbt.r) is Quat
    full = P.ClientConnection()  # two frames in one read: the decoder's loop, not lone_pose
    assert full.receive_data(hello + good + good)[2:] == [p, p]
    with pytest.raises(FrozenInstanceError):
        p.seq = 8  # type: ignore[misc]
    bad_sync = bytearray(good)
    bad_sync[0] ^= 0xFF
    bad_len = bytearray(good)
    bad_len[2] = 75
    unknown = P.encode_pose(7, 99, 5, 2, (0, 0, 0), (1, 0, 0, 0))
    for data, n, fault in [
        (good + good, 2 * len(good), None),  # two frames: the full decoder's
        (good, len(good) - 1, None),  # torn
        (P.encode_heartbeat(1, 2, 3) + bytes(52), len(good), None),  # another type
        (bytes(bad_sync), len(good), "sync"),
        (bytes(bad_len), len(good), "POSE payload"),
        (unknown, len(good), "never announced"),
    ]:
        assert c.lone_pose(data, n) is None
        if fault is not None:
            with pytest.raises(ProtocolError, match=fault):
                P.ClientConnection().receive_data(hello + data[:n])
    # a frame's head held back from an earlier read: this read's 80 bytes are its tail
    # and the next frame's head, not a pose of their own
    c = P.ClientConnection()
    c.receive_data(hello)
    assert c.receive_data(good[:30]) == []
    tail_and_head = good[30:] + good[:30]
    assert c.lone_pose(tail_and_head, len(tail_and_head)) is None
    assert c.receive_data(tail_and_head) == [p]


def test_client_skips_unknown_server_types() -> None:
    c = P.ClientConnection()
    evs = c.receive_data(P.encode_welcome(1, 0, 0) + frame(0x30, b"future") + P.encode_ack(1, 0x82))
    assert evs[1:] == [P.Ack(1, 0x82)] and c.skipped == 1


def test_client_side_encoders_validate() -> None:
    with pytest.raises(ValueError, match="width"):
        P.encode_set_viewport(1, 0, 0, 60.0)
    with pytest.raises(ValueError, match="mode"):
        P.encode_set_mode(1, "spin")
    with pytest.raises(ValueError, match="target"):
        P.encode_select_target(1, -1)
    with pytest.raises(ValueError, match=r"0..63"):
        P.target_mask([64])
    assert P.target_mask([0, 2]) == 0b101


def test_subscribe_filter() -> None:
    s = P.Subscribe(1, 0, P.target_mask([0, 3]))
    assert [t for t in range(70) if s.wants(t)] == [0, 3]
    assert all(P.Subscribe(1).wants(t) for t in (0, 1, 63, 64, 65535))


def test_set_viewport_apply_to_keeps_clip_planes() -> None:
    from trackballd.controller import Viewport

    vp = P.SetViewport(1, 1024, 768, 50.0).apply_to(Viewport(z_near=0.5, z_far=50.0))
    assert vp == Viewport(1024, 768, 50.0, 0.5, 50.0)


@given(
    seq=st.integers(0, 2**64 - 1),
    t_ns=st.integers(-(2**63), 2**63 - 1),
    target=st.integers(0, 0xFFFF),
    t=st.tuples(finite, finite, finite),
    q=st.tuples(finite, finite, finite, finite),
)
def test_client_decodes_poses_written_by_numpy(seq, t_ns, target, t, q) -> None:
    """The decoder's one-unpack fast path against frames laid out by a numpy dtype."""
    arr = np.zeros(2, dtype=POSE_DTYPE)
    arr["sync"], arr["type"], arr["len"] = 0xB7, 0x02, 76
    arr["seq"], arr["t_ns"], arr["device"], arr["target"] = seq, t_ns, 0, target
    arr["t"], arr["q"] = t, q
    c = P.ClientConnection()
    c.receive_data(P.encode_welcome(1, 0, 0) + P.encode_device(0, "dev"))
    evs = c.receive_data(arr.tobytes())
    want = Pose(seq, t_ns, "dev", target, RigTForm(t, Quat(*q)))
    assert evs == [want, want]
    assert type(evs[0].rbt) is RigTForm and type(evs[0].rbt.r) is Quat
    assert type(evs[0].rbt.t) is tuple


def test_client_decoder_copies_what_it_keeps_from_a_reused_buffer() -> None:
    """PoseClient reads into one buffer and hands the decoder a view of it: a frame torn
    across reads must survive the buffer being overwritten by the next read."""
    c = P.ClientConnection()
    c.receive_data(P.encode_welcome(1, 0, 0) + P.encode_device(0, "dev"))
    frames = b"".join(P.encode_pose(i, i, 0, 1, (i, 0, 0), (1, 0, 0, 0)) for i in range(3))
    buf = bytearray(256)
    view = memoryview(buf)
    got: list[object] = []
    for chunk in (frames[:100], frames[100:170], frames[170:]):  # cuts inside frames 1 and 2
        buf[: len(chunk)] = chunk
        got += c.receive_data(view[: len(chunk)])
        buf[:] = b"\xff" * len(buf)  # the next read overwrites everything
    assert [p.seq for p in got] == [0, 1, 2]  # type: ignore[attr-defined]
    assert got[2] == Pose(2, 2, "dev", 1, RigTForm((2.0, 0.0, 0.0)))


def test_client_rejects_a_pose_frame_of_the_wrong_size() -> None:
    c = P.ClientConnection()
    c.receive_data(P.encode_welcome(1, 0, 0) + P.encode_device(0, "dev"))
    bad = frame(0x02, P.encode_pose(1, 0, 0, 1, (0, 0, 0), (1, 0, 0, 0))[4:] + b"\0\0\0\0")
    with pytest.raises(ProtocolError, match="POSE payload is 76 bytes, got 80"):
        c.receive_data(bad)
