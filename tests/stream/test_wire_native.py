"""stream/_wire.c's `lone_pose` against `ClientConnection.lone_pose`, the Python it
stands in for: the same Pose (its values to the bit, its types) or None for every frame,
good or bad in any field, on any connection state; nothing leaked; and a real
PoseServer -> PoseClient stream gives the same poses with either."""

from __future__ import annotations

import asyncio
import math
import struct
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trackballd.controller import Pose
from trackballd.geometry import Quat, RigTForm
from trackballd.native import load
from trackballd.stream import client as client_mod
from trackballd.stream import protocol as P

from ..nativekit import skip_unless_buildable

WIRE = P._wire
needs_wire = pytest.mark.skipif(
    WIRE is None, reason="stream/_wire.c is not built (no C compiler or Python.h)"
)
PY = P.ClientConnection.lone_pose


def test_built_where_a_compiler_is():
    skip_unless_buildable("the Python decode")
    assert load("trackballd.stream._wire", 2) is not None
    assert P.lone_pose is not PY and client_mod._lone_pose is P.lone_pose


def conn(devices: dict[int, str], opened: bool = True, held: bytes = b"") -> P.ClientConnection:
    c = P.ClientConnection()
    c.devices = dict(devices)
    c.opened = opened
    c._buf = bytearray(held)
    return c


def bits(p: Pose | None) -> object:
    if p is None:
        return None
    t, q = p.rbt
    return (
        p.seq, p.t_ns, p.device_id, p.target, type(p), type(p.rbt), type(t), type(q),
        np.array([*t, *q], np.float64).tobytes(), [type(v) for v in (*t, *q)],
    )  # fmt: skip


floats = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)


@needs_wire
@settings(max_examples=400, deadline=None)
@given(
    st.integers(0, 2**64 - 1),
    st.integers(-(2**63), 2**63 - 1),
    st.integers(0, 3),
    st.integers(0, 0xFFFF),
    st.lists(floats, min_size=7, max_size=7),
    st.sampled_from(["good", "sync", "type", "length", "n", "closed", "held", "unknown"]),
    st.integers(0, 255),
)
def test_lone_pose_is_the_python_decode(seq, t_ns, dev, target, vals, fault, byte):
    frame = bytearray(struct.pack("<BBHQqHH7d", 0xB7, 2, 76, seq, t_ns, dev, target, *vals))
    devices = {0: "d0", 1: "trackball", 3: "ünïcode"}
    n, c = 80, conn(devices)
    if fault == "sync":
        frame[0] = byte if byte != 0xB7 else 0
    elif fault == "type":
        frame[1] = byte if byte != 2 else 3
    elif fault == "length":
        frame[2] = byte if byte != 76 else 77
    elif fault == "n":
        n = byte if byte != 80 else 79
    elif fault == "closed":
        c.opened = False
    elif fault == "held":
        c._buf = bytearray(b"\xb7")
    elif fault == "unknown":
        c.devices.pop(dev, None)
    data = frame + bytes(200)  # a read buffer, longer than the frame
    want = PY(c, data, n)
    got = WIRE.lone_pose(c, data, n)
    assert bits(got) == bits(want)
    if fault == "good" and dev in devices:
        assert got is not None
    for f in ("bytes", "memoryview"):
        d = bytes(data) if f == "bytes" else memoryview(data)
        assert bits(WIRE.lone_pose(c, d, n)) == bits(want)


@needs_wire
def test_lone_pose_values_and_frozen_pose():
    good = P.encode_pose(7, -99, 1, 2, (1.0, -2.0, 3.5), (0.5, 0.5, -0.5, 0.5))
    c = conn({1: "tb"})
    p = WIRE.lone_pose(c, good, len(good))
    assert p == Pose(7, -99, "tb", 2, RigTForm((1.0, -2.0, 3.5), Quat(0.5, 0.5, -0.5, 0.5)))
    assert p.rbt.r * p.rbt.r.inv() == Quat(1.0, 0.0, 0.0, 0.0)  # a real Quat, its methods
    assert hash(p) == hash(PY(c, good, len(good)))
    with pytest.raises(AttributeError):
        p.seq = 8  # type: ignore[misc]
    assert math.isclose(p.rbt.t[2], 3.5)


@needs_wire
def test_lone_pose_leaks_nothing():
    good = P.encode_pose(7, 99, 1, 2, (1.0, -2.0, 3.5), (0.5, 0.5, -0.5, 0.5))
    name = "a name of its own"
    c = conn({1: name})
    bad = conn({})
    for _ in range(1000):  # warm
        WIRE.lone_pose(c, good, 80)
    r_name, r_conn, r_none = sys.getrefcount(name), sys.getrefcount(c), sys.getrefcount(None)
    for _ in range(20_000):
        WIRE.lone_pose(c, good, 80)
        WIRE.lone_pose(bad, good, 80)
        WIRE.lone_pose(c, good, 79)
    assert sys.getrefcount(name) == r_name
    assert sys.getrefcount(c) == r_conn
    assert abs(sys.getrefcount(None) - r_none) < 100


@needs_wire
def test_lone_pose_errors():
    with pytest.raises(ValueError, match="fewer than 80"):
        WIRE.lone_pose(conn({0: "d"}), bytes(40), 80)
    with pytest.raises(TypeError, match="3 arguments"):
        WIRE.lone_pose(conn({0: "d"}), bytes(80))
    with pytest.raises(AttributeError):
        WIRE.lone_pose(object(), bytes(80), 80)  # not a connection


@pytest.mark.parametrize("impl", ["C", "Python"])
def test_a_real_stream_decodes_the_same(tmp_path, monkeypatch, impl):
    if impl == "C" and WIRE is None:
        pytest.skip("stream/_wire.c is not built")
    decode = PY if impl == "Python" else WIRE.lone_pose
    calls = []

    def counted(c, data, n):
        calls.append(n)
        return decode(c, data, n)

    monkeypatch.setattr(client_mod, "_lone_pose", counted)
    from trackballd.stream.server import PoseServer

    path = str(tmp_path / "s.sock")
    sent = [
        Pose(i + 1, 1000 * i, "dev", 1 + i % 3,
             RigTForm((i * 0.5, -1.0, 2.0), Quat.from_axis_angle((1, 2, 3), 0.01 * i)))
        for i in range(200)
    ]  # fmt: skip

    async def main() -> list[Pose]:
        server = PoseServer(unix_path=path)
        await server.start()
        try:
            c = client_mod.PoseClient(path, reconnect=False)
            await asyncio.to_thread(c.connect, 5.0)
            await server.wait_clients(1, 5)
            got: list[Pose] = []
            for p in sent:  # one at a time: each read holds one frame, the quick path
                server.publish_pose_now(p)
                q = await asyncio.to_thread(c.recv, 5.0)
                assert q is not None
                got.append(q)
            c.close()
            return got
        finally:
            await server.close()

    got = asyncio.run(main())
    assert [bits(p) for p in got] == [bits(p) for p in sent]
    assert calls.count(80) >= 150  # the quick path decoded them (not receive_data)
