"""The OSC output over real UDP on loopback, received by python-osc's own server and parser."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from pythonosc.dispatcher import Dispatcher
from pythonosc.osc_bundle import OscBundle
from pythonosc.osc_message import OscMessage
from pythonosc.osc_server import BlockingOSCUDPServer

from trackballd.errors import ConfigError
from trackballd.stream.osc import OscOutput, osc_bundles

from .streamkit import pose


class Receiver:
    """python-osc's blocking UDP server on an ephemeral loopback port."""

    def __init__(self) -> None:
        self.got: list[tuple[str, tuple[Any, ...]]] = []
        d = Dispatcher()
        d.set_default_handler(lambda address, *args: self.got.append((address, args)))
        self.server = BlockingOSCUDPServer(("127.0.0.1", 0), d)
        self.server.socket.settimeout(5)
        self.port = self.server.server_address[1]

    def take(self, n: int) -> list[tuple[str, tuple[Any, ...]]]:
        while len(self.got) < n:
            self.server.handle_request()  # one datagram (a bundle: all its messages)
        out, self.got = self.got[:n], self.got[n:]
        return out


@pytest.fixture
def receiver() -> Iterator[Receiver]:
    r = Receiver()
    yield r
    r.server.server_close()


@pytest.fixture
def raw_udp() -> Iterator[socket.socket]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(5)
    yield s
    s.close()


def test_pose_message_fields_arrive_through_python_osc(receiver: Receiver) -> None:
    out = OscOutput("127.0.0.1", receiver.port, max_rate_hz=0)
    p = pose(42, target=2, device="hid:046d:c52b", x=0.25)
    out.publish(p)
    out.flush()
    [(address, args)] = receiver.take(1)
    out.close()
    assert address == "/trackballd/pose"
    assert args[:3] == ("hid:046d:c52b", 2, 42)
    (tx, ty, tz), q = p.rbt
    # float32 on the wire
    np.testing.assert_allclose(args[3:], [*q, tx, ty, tz], rtol=1e-7, atol=1e-7)


def test_one_bundle_per_batch_latest_wins_and_bridge_quat(raw_udp: socket.socket) -> None:
    out = OscOutput("127.0.0.1", raw_udp.getsockname()[1], max_rate_hz=0, bridge_target=1)
    for seq in range(1, 11):
        out.publish(pose(seq, target=1 + seq % 2))
    out.flush()
    dgram, _ = raw_udp.recvfrom(65536)
    out.close()
    assert OscBundle.dgram_is_bundle(dgram)
    bundle = OscBundle(dgram)
    msgs = [m for m in bundle if isinstance(m, OscMessage)]
    assert [
        (m.address, m.params[2] if m.address == "/trackballd/pose" else None) for m in msgs
    ] == [
        ("/trackballd/pose", 9),  # target 2's newest
        ("/trackballd/pose", 10),  # target 1's newest ...
        ("/bridge/quat", None),  # ... and opentrack's message for the bridged target
    ]
    np.testing.assert_allclose(msgs[2].params, list(pose(10).rbt.r), rtol=1e-6)


def test_nothing_pending_sends_nothing(raw_udp: socket.socket) -> None:
    out = OscOutput("127.0.0.1", raw_udp.getsockname()[1], max_rate_hz=0)
    out.flush()
    assert out.bundles == 0
    out.close()


def test_rate_cap_and_the_newest_always_goes_out(raw_udp: socket.socket) -> None:
    port = raw_udp.getsockname()[1]

    async def run() -> tuple[int, float, int]:
        out = OscOutput("127.0.0.1", port, max_rate_hz=50)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        seq = 0
        while loop.time() - t0 < 0.4:
            seq += 1
            out.publish(pose(seq))
            out.flush()
            await asyncio.sleep(0.001)
        elapsed = loop.time() - t0
        await asyncio.sleep(0.05)  # past 1 / rate: the armed timer sends the newest
        n = out.bundles
        out.close()
        return seq, elapsed, n

    last, elapsed, bundles = asyncio.run(run())
    seqs = []
    for _ in range(bundles):
        dgram, _ = raw_udp.recvfrom(65536)
        seqs += [m.params[2] for m in OscBundle(dgram) if isinstance(m, OscMessage)]
    assert bundles <= 50 * elapsed + 2
    assert last > 3 * bundles  # the cap really held the stream back
    assert seqs == sorted(seqs) and seqs[-1] == last


def test_a_big_batch_is_split_into_datagrams_that_fit() -> None:
    poses = [pose(s, target=s, device="d" * 200) for s in range(1, 101)]
    dgrams = osc_bundles(poses)
    assert len(dgrams) > 1 and all(len(d) <= 8192 for d in dgrams)
    seqs = [m.params[2] for d in dgrams for m in OscBundle(d) if isinstance(m, OscMessage)]
    assert seqs == list(range(1, 101))


def test_bad_settings_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="port"):
        OscOutput("127.0.0.1", 0)
    with pytest.raises(ConfigError, match="max_rate_hz"):
        OscOutput("127.0.0.1", 9000, max_rate_hz=float("nan"))
    with pytest.raises(ConfigError, match="OSC host"):
        OscOutput("no such host.invalid", 9000)
