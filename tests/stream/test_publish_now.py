"""`PoseServer.publish_now`: poses published and written from the publisher's own thread,
with the loop only for what cannot go out at once. Same guarantees as `publish`: whole
frames in publish order, latest wins per client and target, bounded memory for a slow
client, and control replies and status frames never overtaken or torn."""

from __future__ import annotations

import threading

import pytest

from trackballd.controller import Pose
from trackballd.stream import protocol as P
from trackballd.stream.client import PoseClient

from .streamkit import RawClient, pose


def _seqs(events) -> list[int]:
    return [e.seq for e in events if isinstance(e, Pose)]


def test_poses_reach_a_client_while_the_loop_is_busy(make_server) -> None:
    """The loop is held in a callback; poses published from this thread still arrive:
    they were written here, not by the loop."""
    h = make_server()
    c = PoseClient(h.path, reconnect=False)
    c.connect(5)
    h.wait_clients(1)
    busy, release = threading.Event(), threading.Event()

    def hold() -> None:
        busy.set()
        release.wait(10)

    h.lt.loop.call_soon_threadsafe(hold)
    assert busy.wait(5)
    try:
        for i in range(1, 6):
            h.server.publish_now([(pose(i), 0)])
            p = c.recv(5)
            assert p is not None and p.seq == i
    finally:
        release.set()
        c.close()


def test_a_slow_client_gets_whole_frames_then_the_newest(make_server) -> None:
    n = 20_000
    h = make_server(send_buffer=4096)
    slow = RawClient(h.path)
    slow.hello()
    h.wait_clients(1)
    for i in range(1, n + 1):
        h.server.publish_now([(pose(i), 0)])  # the socket fills: short writes, then paused
    info = h.lt.call(h.server.client_info)[0]
    assert info.pending_frames <= 1  # one slot for target 1, whatever the backlog
    assert info.buffered_bytes <= 2 * P.POSE_FRAME_SIZE
    got: list[int] = []
    slow.sock.settimeout(5)
    while not got or got[-1] != n:
        got += _seqs(slow.read_some())  # a torn frame would be a ProtocolError here
    slow.close()
    assert got == sorted(set(got))
    assert len(got) < n // 4


def test_targets_are_never_coalesced_and_superseded_counts(make_server) -> None:
    h = make_server()
    c = RawClient(h.path)
    c.hello()
    h.wait_clients(1)
    h.server.publish_now([(pose(1, target=1), 3), (pose(2, target=0), 0), (pose(3, target=2), 0)])
    got = []
    while len(got) < 3:
        got += [e for e in c.read_some() if isinstance(e, Pose)]
    assert [(e.seq, e.target) for e in got] == [(1, 1), (2, 0), (3, 2)]
    assert h.lt.call(h.server.client_info)[0].superseded == 3
    c.close()


def test_status_and_new_devices_go_before_the_poses_that_follow(make_server) -> None:
    h = make_server()
    c = RawClient(h.path)
    c.hello()
    h.wait_clients(1)
    h.server.publish_status("dev-a", "connected", "from a thread")
    h.server.publish_now([(pose(1, device="dev-b"), 0)])
    kinds = []
    while not any(isinstance(e, Pose) for e in kinds):
        kinds += c.read_some()
    order = [type(e).__name__ for e in kinds if not isinstance(e, P.Heartbeat)]
    assert order.index("StatusEvent") < order.index("Pose")
    names = [e.name for e in kinds if isinstance(e, P.DeviceEntry)]
    assert names[:2] == ["dev-a", "dev-b"]
    c.close()


def test_publish_now_after_close_is_a_no_op(make_server) -> None:
    h = make_server()
    h.close()
    h.server.publish_now([(pose(1), 0)])
    assert h.server.published == 0


def test_publish_pose_now_gives_each_client_what_it_subscribed_to(make_server) -> None:
    """The one-pose path writes straight to a plain client; a filtered one still gets
    only its targets (through `offer`), and both see the poses in publish order."""
    h = make_server()
    plain = RawClient(h.path)
    plain.hello()
    only2 = RawClient(h.path)
    only2.hello()
    only2.send(P.encode_subscribe(7, 0, P.target_mask([2])))
    ack = only2.next_event(lambda e: isinstance(e, P.Ack))  # subscribed before publishing
    assert ack.request_id == 7
    h.wait_clients(2)
    for i in range(1, 7):
        h.server.publish_pose_now(pose(i, target=1 + i % 2), 0)
    got_plain: list[Pose] = []
    while len(got_plain) < 6:
        got_plain += [e for e in plain.read_some() if isinstance(e, Pose)]
    assert [(p.seq, p.target) for p in got_plain] == [(i, 1 + i % 2) for i in range(1, 7)]
    got2: list[Pose] = []
    while len(got2) < 3:
        got2 += [e for e in only2.read_some() if isinstance(e, Pose)]
    assert [(p.seq, p.target) for p in got2] == [(1, 2), (3, 2), (5, 2)]
    plain.close()
    only2.close()


def test_publish_pose_now_counts_what_the_publisher_superseded(make_server) -> None:
    h = make_server()
    c = RawClient(h.path)
    c.hello()
    h.wait_clients(1)
    for i in range(1, 4):
        h.server.publish_pose_now(pose(i), 2)
    got: list[Pose] = []
    while len(got) < 3:
        got += [e for e in c.read_some() if isinstance(e, Pose)]
    info = h.lt.call(h.server.client_info)[0]
    assert info.superseded == 6
    assert [p.seq for p in got] == [1, 2, 3] and h.server.published == 3
    c.close()


def test_publish_pose_now_refuses_a_pose_the_wire_cannot_carry(make_server) -> None:
    h = make_server()
    c = PoseClient(h.path, reconnect=False)
    c.connect(5)
    h.wait_clients(1)
    bad = Pose(-1, 0, "sim0", 1, pose(1).rbt)  # seq is u64 on the wire
    with pytest.raises(ValueError, match="not encodable"):
        h.server.publish_pose_now(bad, 0)
    assert h.server.published == 0
    h.server.publish_pose_now(pose(2), 0)
    p = c.recv(5)
    assert p is not None and p.seq == 2  # the stream goes on, nothing torn
    c.close()


def test_publish_pose_now_names_each_device_and_keeps_the_newest_per_target(make_server) -> None:
    """The one-pose path remembers the last device's wire index and the newest target of
    the poses a new client gets: poses of two devices interleaved (one name also as a
    second, equal string) keep their own names, and a client that connects afterwards
    gets each target's newest pose in publish order."""
    h = make_server()
    c = RawClient(h.path)
    c.hello()
    h.wait_clients(1)
    b_again = "".join(["dev", "b"])  # equal to "devb", another object
    plan = [("deva", 1), ("devb", 2), (b_again, 2), ("deva", 1), ("devb", 3), ("deva", 1)]
    for i, (dev, target) in enumerate(plan, start=1):
        h.server.publish_pose_now(pose(i, target=target, device=dev), 0)
    got: list[Pose] = []
    while len(got) < len(plan):
        got += [e for e in c.read_some() if isinstance(e, Pose)]
    assert [(p.device_id, p.target) for p in got] == plan
    assert h.server.devices == {"deva": 0, "devb": 1}
    c.close()
    with PoseClient(h.path, reconnect=False) as late:
        first = [late.recv(5) for _ in range(3)]
    # newest per target, ordered by when each was last published: 2 (seq 3), 3, 1
    assert [(p.seq, p.target) for p in first if p is not None] == [(3, 2), (5, 3), (6, 1)]
