"""stream/_wire.c's `PoseServer.publish_pose_now` against the Python method it stands in
for (server.PY_PUBLISH_POSE_NOW): for any sequence of poses, good or not, and any mix of
client states, the same bytes reach each client's socket, and the server and every client
are left in the same state, with the same error when there is one. The C does the usual
case itself (checked by counting what it hands to the Python) and nothing leaks."""

from __future__ import annotations

import asyncio
import socket
import sys
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trackballd.controller.pose import new_pose
from trackballd.geometry import Quat, RigTForm
from trackballd.stream import protocol as P
from trackballd.stream import server as S

from ..nativekit import skip_unless_buildable, without_native

needs_c = pytest.mark.skipif(
    not S.PUBLISH_IN_C, reason="stream/_wire.c is not built (no C compiler or Python.h)"
)
C_METHOD = S.PoseServer.__dict__["publish_pose_now"]
PY = S.PY_PUBLISH_POSE_NOW


def test_built_where_a_compiler_is():
    skip_unless_buildable("the Python method")
    assert S.PUBLISH_IN_C and C_METHOD is not PY


def test_environment_forces_the_python_method():
    code = (
        "from trackballd.stream import server as S; "
        "print(not S.PUBLISH_IN_C and S.PoseServer.publish_pose_now is S.PY_PUBLISH_POSE_NOW)"
    )
    assert without_native(code) == "True"


# Client states: "usual" takes the frame in a write of its own; each other one sends the
# pose through offer / write_now (or, "full", fills the socket so that the write is short).
STATES = (
    "usual", "pending", "reliable", "heartbeat", "filtered", "paused", "closing", "spill",
    "min_interval", "no_fd", "full",
)  # fmt: skip


class Rig:
    """A PoseServer that was never started (its loop made, not run: `_dirty` queues on it)
    with clients on socketpairs in the given states."""

    def __init__(self, states: list[str], primed: bool = True) -> None:
        self.loop = asyncio.new_event_loop()
        self.server = S.PoseServer(unix_path="/nonexistent/never-started.sock")
        self.server._loop = self.loop
        for dev in DEVICES:  # named before any client connects ("dev-new" is not)
            self.server._add_device(dev)
        if primed:  # as after a pose of dev-a's: the C's own case from the first pose on
            self.server._dev_id, self.server._dev_idx = DEVICES[0], 0
        self.peers: list[socket.socket] = []
        self.socks: list[socket.socket] = []
        for state in states:
            a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
            a.setblocking(False)
            b.setblocking(False)
            c = S._Client(self.server, "unix")
            c.open = True
            c.fd = a.fileno()
            if state == "pending":
                c.pending[3] = P.encode_pose(1, 1, 0, 3, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
            elif state == "reliable":
                c.reliable.append(P.encode_heartbeat(1, 0, 0))
            elif state == "heartbeat":
                c.heartbeat = P.encode_heartbeat(2, 0, 0)
            elif state == "filtered":
                c.filtered = True
                c.subscription = P.Subscribe(0, 0, 1 << 1)  # target 1 only
            elif state == "paused":
                c.paused = True
            elif state == "closing":
                c.closing = True
            elif state == "spill":
                c.spill = b"\xb7\x02"
            elif state == "min_interval":
                c.min_interval = 0.01
            elif state == "no_fd":
                c.fd = -1
            elif state == "full":
                a.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1024)
                try:
                    while True:
                        a.send(b"\0" * 64)
                except BlockingIOError:
                    pass
            self.server._open.append(c)
            self.server._all[c] = None
            self.socks.append(a)
            self.peers.append(b)

    def received(self) -> list[bytes]:
        out = []
        for b in self.peers:
            got = b""
            while True:
                try:
                    chunk = b.recv(1 << 16)
                except BlockingIOError:
                    break
                if not chunk:
                    break
                got += chunk
            out.append(got)
        return out

    def state(self) -> tuple[Any, ...]:
        s = self.server
        clients = tuple(
            (c.pending, list(c.reliable), c.heartbeat, c.spill, c.superseded, c.frames_sent)
            for c in s._open
        )
        return (
            clients, s._last_pose, s._last_target, s._last_seq, s.published, s._dev_id,
            s._dev_idx, s._device_index, s._device_frames, s._flush_handle is None,
        )  # fmt: skip

    def close(self) -> None:
        for x in (*self.socks, *self.peers):
            x.close()
        self.loop.close()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def publish(rig: Rig, impl: Any, poses: list[tuple[Any, int]]) -> list[object]:
    """Each pose through `impl`; the outcome per call: None, or its error's type and text."""
    outcome: list[object] = []
    for p, sup in poses:
        try:
            impl(rig.server, p, sup)
            outcome.append(None)
        except Exception as e:  # compared, not swallowed: both sides must raise alike
            outcome.append((type(e), str(e)))
    return outcome


DEVICES = ("dev-a", "dev-b", "")
EVERY_DEVICE = (*DEVICES, "dev-new")
FAULTS = ("seq < 0", "seq > u64", "t_ns > i64", "target > u16", "an int component")


@st.composite
def poses(draw: Any) -> tuple[Any, int]:
    """A pose, most often one the wire carries (the C's own case), else with one fault."""
    fault = draw(st.sampled_from((None,) * 5 + FAULTS))
    seq = {"seq < 0": -1, "seq > u64": 2**64}.get(fault, draw(st.integers(0, 2**64 - 1)))
    t_ns = 2**63 if fault == "t_ns > i64" else draw(st.integers(-(2**63), 2**63 - 1))
    target = 0x10000 if fault == "target > u16" else draw(st.sampled_from((0, 1, 2, 0xFFFF)))
    vals: list[Any] = [draw(st.floats(width=64)) for _ in range(7)]
    if fault == "an int component":
        vals[draw(st.integers(0, 6))] = draw(st.integers(-3, 3))
    # built as the pipeline builds them (tuple.__new__, no conversion: an int stays one)
    t, q = tuple(vals[:3]), tuple.__new__(Quat, vals[3:])
    rbt = tuple.__new__(RigTForm, (t, q)) if draw(st.booleans()) else (t, q)
    sup = draw(st.sampled_from((0, 0, 1, 4)))
    dev = draw(st.sampled_from((DEVICES[0],) * 4 + EVERY_DEVICE))  # mostly the primed one
    return new_pose(seq, t_ns, dev, target, rbt), sup


@needs_c
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.sampled_from(("usual",) * 10 + STATES), max_size=3),  # the C's: all usual
    st.lists(poses(), min_size=1, max_size=6),
    st.booleans(),
    st.booleans(),
)
def test_the_c_method_is_the_python_one(states, seq_of_poses, closed, primed):
    with Rig(states, primed) as a, Rig(states, primed) as b:
        rigs = [a, b]
        for r in rigs:
            r.server._closed = closed
        got = [publish(r, impl, seq_of_poses) for r, impl in zip(rigs, (C_METHOD, PY), strict=True)]
        assert got[0] == got[1]
        assert rigs[0].received() == rigs[1].received()
        assert rigs[0].state() == rigs[1].state()


@pytest.fixture
def handed_over() -> Iterator[list[tuple[Any, ...]]]:
    """What the C method hands to the Python one, recorded (and restored afterwards)."""
    calls: list[tuple[Any, ...]] = []

    def counting(*args: Any, **kw: Any) -> None:
        calls.append(args)
        PY(*args, **kw)

    wire = P._wire
    S.PoseServer.publish_pose_now = wire.publisher(S.PoseServer, S._Client, counting)
    try:
        yield calls
    finally:
        S.PoseServer.publish_pose_now = wire.publisher(S.PoseServer, S._Client, PY)


@needs_c
def test_the_usual_case_is_done_in_c(handed_over):
    with Rig(["usual", "usual"], primed=False) as rig:
        first = new_pose(1, 10, "dev-a", 1, RigTForm())
        rig.server.publish_pose_now(first)  # not the last pose's device: the Python's
        assert len(handed_over) == 1
        for i in range(2, 50):
            rig.server.publish_pose_now(new_pose(i, 10 * i, "dev-a", 1 + i % 2, RigTForm()), 1)
        assert len(handed_over) == 1  # the C's own
        frames = [P.encode_pose(i, 10 * i, 0, 1 + i % 2, *RigTForm()) for i in range(1, 50)]
        for got in rig.received():
            assert got == P.encode_pose(1, 10, 0, 1, *RigTForm()) + b"".join(frames[1:])
        assert [c.frames_sent for c in rig.server._open] == [49, 49]
        assert [c.superseded for c in rig.server._open] == [48, 48]
        assert rig.server.published == 49 and rig.server._last_seq == 49
        assert list(rig.server._last_pose) == [1, 2]  # the newest target last


@needs_c
@pytest.mark.parametrize("state", [s for s in STATES if s not in ("usual", "full")])
def test_any_other_client_goes_to_the_python(handed_over, state):
    with Rig(["usual", state]) as rig:
        rig.server.publish_pose_now(new_pose(1, 10, "dev-a", 1, RigTForm()))
        assert len(handed_over) == 1
        assert rig.received()[0] == P.encode_pose(1, 10, 0, 1, *RigTForm())  # written


@needs_c
def test_a_short_write_leaves_the_tail_for_the_loop(handed_over):
    with Rig(["usual"]) as rig:
        a = rig.socks[0]
        a.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1024)
        with pytest.raises(BlockingIOError):
            while True:
                a.send(b"\0" * 64)
        rig.server.publish_pose_now(new_pose(2, 20, "dev-a", 1, RigTForm()))
        assert not handed_over  # the C's: the client was usual when it wrote
        c = rig.server._open[0]
        assert c.spill == P.encode_pose(2, 20, 0, 1, *RigTForm())  # nothing went out
        assert rig.server._flush_handle is not None  # the loop was asked to send it


@needs_c
def test_keywords_and_bad_calls_are_the_pythons():
    with Rig(["usual"]) as rig:
        s = rig.server
        s.publish_pose_now(pose=new_pose(1, 10, "dev-a", 1, RigTForm()), superseded=2)
        assert s._open[0].superseded == 2 and s.published == 1
        with pytest.raises(TypeError):
            s.publish_pose_now()
        with pytest.raises(TypeError):
            s.publish_pose_now(new_pose(1, 10, "dev-a", 1, RigTForm()), 0, 0)
        with pytest.raises(TypeError):
            C_METHOD(object(), new_pose(1, 10, "dev-a", 1, RigTForm()))


@needs_c
def test_the_c_method_leaks_nothing():
    with Rig(["usual"]) as rig:
        s = rig.server
        rbt = RigTForm()
        name = "dev-a"
        poses_ = [new_pose(i, i, name, 1 + i % 3, rbt) for i in range(1, 2001)]
        for p in poses_[:200]:
            s.publish_pose_now(p, 1)
        rig.received()
        refs = (sys.getrefcount(name), sys.getrefcount(rbt), sys.getrefcount(s))
        for p in poses_[200:]:
            s.publish_pose_now(p, 1)
            rig.received()
        assert (sys.getrefcount(name), sys.getrefcount(rbt), sys.getrefcount(s)) == refs
        assert len(s._last_pose) == 3
