"""The direct path: with only the pose stream as output, a device thread computes its
poses and writes them to the clients itself, so poses keep flowing while the event loop
is busy; and with another output on, every batch goes through the loop as before."""

from __future__ import annotations

import asyncio
import tempfile
import threading
from pathlib import Path

import pytest

from trackballd.config import Config, DeviceEntry
from trackballd.daemon.service import Daemon
from trackballd.errors import ProtocolError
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

    async def main() -> None:
        task = asyncio.create_task(d.run())
        while d.server is None or not d.runners:
            await asyncio.sleep(0.01)
        th = threading.Thread(target=client)
        th.start()
        await asyncio.to_thread(done.wait, 60)
        d.stop()
        await task
        th.join(10)

    asyncio.run(main())
    return seqs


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
