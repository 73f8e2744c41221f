"""How `PoseClient` waits: one blocking read bounded by SO_RCVTIMEO (no poll first).

A wait that ends with nothing must look like a timeout (None), not a lost connection;
a short wait must not leave a short timeout behind for the next, longer one; and the
timeout armed on the socket is a power-of-two count of milliseconds not above the wait.
"""

from __future__ import annotations

import threading

import pytest

from trackballd.stream.client import PoseClient, _quantize_wait

from .streamkit import pose


@pytest.mark.parametrize(
    ("wait_s", "armed_s"),
    [(3.0, 2.048), (2.999, 2.048), (1.0, 0.512), (0.0021, 0.002), (0.0015, 0.0015),
     (1e-9, 1e-6)],
)  # fmt: skip
def test_the_armed_timeout_is_a_power_of_two_ms_not_above_the_wait(
    wait_s: float, armed_s: float
) -> None:
    assert _quantize_wait(wait_s) == pytest.approx(armed_s)
    assert _quantize_wait(wait_s) <= max(wait_s, 1e-6)


def test_every_wait_arms_at_most_its_own_length(make_server) -> None:
    """Whatever the order of the waits, longer and shorter, the armed timeout never
    exceeds the wait (or a recv(t) could oversleep t), and a wait that times out leaves
    the connection up."""
    h = make_server()
    c = PoseClient(h.path, reconnect=False)
    c.connect(5)
    h.wait_clients(1)
    for wait in (0.004, 0.0005, 0.03, 0.003, 0.02, 0.0015):
        assert c.recv(wait) is None  # nothing published: a timeout, not an error
        assert c.connected
        armed = c._rcvtimeo
        assert 0 < armed <= wait
    c.close()


def test_after_a_short_timeout_a_longer_wait_still_gets_the_pose(make_server) -> None:
    h = make_server()
    c = PoseClient(h.path, reconnect=False)
    c.connect(5)
    h.wait_clients(1)
    assert c.recv(0.001) is None
    waiting = threading.Event()
    t = threading.Thread(target=lambda: (waiting.wait(5), h.server.publish_now([(pose(7), 0)])))
    t.start()
    waiting.set()
    p = c.recv(10)
    t.join(5)
    assert p is not None and p.seq == 7
    assert c.latest()[1].seq == 7  # latest() reads without waiting (MSG_DONTWAIT)
    c.close()


def test_a_read_of_one_pose_and_a_read_of_many_count_and_remember_alike(make_server) -> None:
    """recv hands a read holding one POSE frame straight out (not queued); a read of
    several goes through the queue. Either way each pose is counted in `received`, the
    newest per target is in `latest()`, and they come out in publish order."""
    h = make_server()
    c = PoseClient(h.path, reconnect=False)
    c.connect(5)
    h.wait_clients(1)
    got = []
    for i in range(1, 4):  # one at a time: each read holds one frame
        h.server.publish_pose_now(pose(i, target=i % 2), 0)
        got.append(c.recv(5))
    # several in one write (publish_now of a batch, a target each): one read, four poses
    h.server.publish_now([(pose(i, target=i), 0) for i in range(4, 8)])
    got += [c.recv(5) for _ in range(4)]
    assert [p.seq for p in got if p is not None] == list(range(1, 8))
    assert c.received == 7
    assert {t: p.seq for t, p in c.latest().items()} == {0: 2, 1: 3, 4: 4, 5: 5, 6: 6, 7: 7}
    c.close()
