"""The direct path: a device thread computes its poses and writes them to the pose
stream's clients itself, so poses keep flowing while the event loop is busy, with the
web page on too (its poses wait for the loop, in the stream's order); with the direct
path off, the loop writes every pose."""

from __future__ import annotations

import asyncio
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from trackballd.config import Config, DeviceEntry
from trackballd.controller.pose import Pose
from trackballd.daemon.service import Daemon
from trackballd.errors import ProtocolError
from trackballd.geometry import RigTForm
from trackballd.stream.client import PoseClient


def _run_blocking_the_loop(d: Daemon, sock: str, n: int) -> list[int]:
    """Run the daemon; once a client has a pose, hold its loop in a callback and read
    `n` poses (or give up after 5 s of nothing); return their seqs."""
    seqs: list[int] = []
    blocked, release, done = threading.Event(), threading.Event(), threading.Event()

    def client() -> None:
        try:
            with PoseClient(sock, reconnect=False) as c:
                assert c.recv(10) is not None  # the loop is running and streaming
                assert d._loop is not None
                d._loop.call_soon_threadsafe(lambda: (blocked.set(), release.wait(20)))
                assert blocked.wait(10)
                c.latest()  # what was sent before the block
                while len(seqs) < n:
                    try:
                        p = c.recv(5)
                    except ProtocolError:  # no heartbeat either: the loop sends those
                        break
                    if p is None:
                        break
                    seqs.append(p.seq)
        finally:
            release.set()
            done.set()

    _run_with(d, client, done)
    return seqs


def _run_with(d: Daemon, body: Callable[[], None], done: threading.Event) -> None:
    """Run the daemon; once it serves, run `body` in a thread until it sets `done`."""

    async def main() -> None:
        task = asyncio.create_task(d.run())
        web_on = d.config.outputs.websocket.enabled
        while d.server is None or not d.runners or (web_on and d.web is None):
            await asyncio.sleep(0.01)
        th = threading.Thread(target=body)
        th.start()
        await asyncio.to_thread(done.wait, 60)
        d.stop()
        await task
        th.join(10)

    asyncio.run(main())


@pytest.fixture
def sock_dir():
    with tempfile.TemporaryDirectory(prefix="tbd", dir="/tmp") as t:
        yield Path(t)


def test_poses_reach_a_client_while_the_loop_is_held(sock_dir) -> None:
    sock = str(sock_dir / "s.sock")
    cfg = Config.model_validate(
        {"devices": [{"url": "sim://circle?rate=500", "id": "sim"}], "daemon": {"socket": sock}}
    )
    d = Daemon(cfg)
    assert d.direct
    seqs = _run_blocking_the_loop(d, sock, 50)
    assert len(seqs) == 50
    assert seqs == sorted(set(seqs))  # one order, nothing twice


def test_the_loop_path_does_not_write_while_the_loop_is_held(sock_dir) -> None:
    """The same run with the direct path off: the loop writes, so nothing arrives while it
    is held (the client gives up when 3 s pass without a heartbeat): the test above can fail."""
    sock = str(sock_dir / "s.sock")
    cfg = Config(devices=[DeviceEntry(url="sim://circle?rate=500", id="sim")])
    cfg = cfg.model_copy(update={"daemon": cfg.daemon.model_copy(update={"socket": Path(sock)})})
    d = Daemon(cfg)
    d.direct = False
    assert _run_blocking_the_loop(d, sock, 50) == []


def _web_config(sock: str, url: str = "sim://circle?rate=500") -> Config:
    return Config.model_validate(
        {
            "devices": [{"url": url, "id": "sim"}],
            "daemon": {"socket": sock},
            "outputs": {"websocket": {"enabled": True, "listen": "127.0.0.1:0"}},
        }
    )


def test_with_the_web_page_on_poses_still_reach_a_client_while_the_loop_is_held(
    sock_dir,
) -> None:
    """The web page's code is loop-only, but the pose stream's clients need not wait for
    it: the device thread writes to them, and leaves the web page's poses to the loop."""
    sock = str(sock_dir / "s.sock")
    d = Daemon(_web_config(sock))
    seqs = _run_blocking_the_loop(d, sock, 50)
    assert len(seqs) == 50
    assert seqs == sorted(set(seqs))


def test_the_web_page_gets_the_streams_poses_in_its_order_across_controls(sock_dir) -> None:
    """Poses the device thread leaves for the loop reach the web page before any the loop
    makes itself (a reset from a client, between batches), so the web page sees one order:
    the stream's, latest winning; its poses are the stream's poses of those seqs."""
    import json

    from websockets.sync.client import connect

    sock = str(sock_dir / "s.sock")
    d = Daemon(_web_config(sock, "sim://circle?rate=2000"))
    stream: dict[int, tuple[float, ...]] = {}
    web: list[tuple[int, tuple[float, ...]]] = []
    done = threading.Event()

    def clients() -> None:
        try:
            assert d.web is not None
            with (
                PoseClient(sock, reconnect=False) as c,
                connect(f"ws://127.0.0.1:{d.web.port}/ws", open_timeout=10) as w,
            ):

                def web_reader() -> None:
                    while len(web) < 400:
                        m = json.loads(w.recv(timeout=10))
                        if m["type"] == "pose" and m["target"] == 1:
                            web.append((m["seq"], (*m["t"], *m["q"])))

                th = threading.Thread(target=web_reader)
                th.start()
                n = 0
                while th.is_alive() and n < 20_000:
                    p = c.recv(5)
                    assert p is not None
                    n += 1
                    stream[p.seq] = (*p.rbt.t, *p.rbt.r)
                    if n % 40 == 0:
                        c.reset()  # the loop's own poses, between the device's batches
                th.join(10)
                while (p := c.recv(0.5)) is not None:  # what was sent before the last
                    stream[p.seq] = (*p.rbt.t, *p.rbt.r)
        finally:
            done.set()

    _run_with(d, clients, done)
    assert len(web) == 400
    seqs = [s for s, _ in web]
    assert seqs == sorted(set(seqs))
    assert d.direct_batches > 1000  # the device thread wrote them, not the loop
    # Latest wins on either side: a pose one of them got may have been replaced before
    # it reached the other (a reset's, by the next batch's); the ones both got agree.
    both = [(s, v) for s, v in web if s in stream]
    assert len(both) >= 0.9 * len(web)
    for s, values in both:
        assert stream[s] == values, s


class _WebPage:
    """Stands in for the web output (a collaborator): what the daemon hands it, in order."""

    def __init__(self) -> None:
        self.got: list[tuple[str, int, int]] = []

    def publish(self, p: Pose, *, superseded: int = 0) -> None:
        self.got.append(("pose", p.seq, superseded))

    def flush(self) -> None:
        self.got.append(("flush", 0, 0))


class _Loop:
    def __init__(self) -> None:
        self.asked: list[object] = []

    def call_soon_threadsafe(self, cb: object) -> None:
        self.asked.append(cb)


class _OpenTrack:
    def __init__(self) -> None:
        self.got: list[int] = []

    def publish(self, p: Pose) -> None:
        self.got.append(p.seq)


def _daemon_with_a_web_page(sock_dir: Path) -> tuple[Daemon, _WebPage, _Loop]:
    d = Daemon(_web_config(str(sock_dir / "s.sock")))
    page, loop = _WebPage(), _Loop()
    d.web, d._loop = page, loop  # type: ignore[assignment]
    return d, page, loop


def _pose(seq: int, target: int = 1) -> Pose:
    return Pose(seq, seq * 1000, "sim", target, RigTForm())


def test_poses_left_for_the_loop_go_first_and_latest_wins(sock_dir) -> None:
    d, page, loop = _daemon_with_a_web_page(sock_dir)
    d.opentrack = track = _OpenTrack()  # type: ignore[assignment]
    with d._lock:
        d._hand_to_loop(_pose(5), 2)
        d._hand_to_loop(_pose(6, target=0), 0)
        d._hand_to_loop(_pose(8), 3)  # replaces seq 5: it and the 2 before it superseded
    assert len(loop.asked) == 1  # one wakeup for all that wait
    d._publish(_pose(9))  # the loop's own pose (a control's): after what waited
    assert page.got == [("pose", 8, 6), ("pose", 6, 0), ("pose", 9, 0)]
    assert track.got == [8, 6, 9]
    d._send_for_loop()  # the wakeup, late: nothing is sent twice
    assert page.got[3:] == []
    d._hand_to_loop(_pose(10), 0)
    d._drain_locked()  # a loop drain sends what waits before its own batches' poses
    assert page.got[3] == ("pose", 10, 0)
    assert len(loop.asked) == 2
