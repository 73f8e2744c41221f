"""The OSC output: poses as Open Sound Control messages over UDP (python-osc builds them).

For creative-coding tools (TouchDesigner, Max/MSP, Pure Data, Unity and Godot
OSC plug-ins). Per pose, one message

    /trackballd/pose  s:device i:target i:seq f:w f:x f:y f:z f:tx f:ty f:tz

(quaternion w first, as everywhere in trackballd; translation in scene units;
seq wraps at 2**31 because int32 and float32 are the OSC types every tool
reads), and with `bridge_target` set also opentrack's `/bridge/quat w x y z`
for that target. The poses of one batch (one daemon drain) go out as one OSC
bundle (time tag "immediately"), so a receiver sees them together. Latest
pose wins per target and at most `max_rate_hz` bundles leave per second; the
newest poses always go out within 1 / `max_rate_hz`.
"""

from __future__ import annotations

import asyncio
import logging
import math
import socket
from collections.abc import Iterable

from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from ..controller import Pose
from ..errors import ConfigError

log = logging.getLogger(__name__)

POSE_ADDRESS = "/trackballd/pose"
BRIDGE_ADDRESS = "/bridge/quat"
MAX_DATAGRAM = 8192  # bytes; a bigger batch is split over several bundles


def pose_message(p: Pose) -> OscMessageBuilder:
    (tx, ty, tz), (w, x, y, z) = p.rbt
    m = OscMessageBuilder(POSE_ADDRESS)
    m.add_arg(p.device_id, OscMessageBuilder.ARG_TYPE_STRING)
    m.add_arg(p.target, OscMessageBuilder.ARG_TYPE_INT)
    m.add_arg(p.seq & 0x7FFF_FFFF, OscMessageBuilder.ARG_TYPE_INT)
    for v in (w, x, y, z, tx, ty, tz):
        m.add_arg(float(v), OscMessageBuilder.ARG_TYPE_FLOAT)
    return m


def bridge_message(p: Pose) -> OscMessageBuilder:
    w, x, y, z = p.rbt.r
    m = OscMessageBuilder(BRIDGE_ADDRESS)
    for v in (w, x, y, z):
        m.add_arg(float(v), OscMessageBuilder.ARG_TYPE_FLOAT)
    return m


def osc_bundles(poses: Iterable[Pose], bridge_target: int | None = None) -> list[bytes]:
    """The datagrams for one batch: normally one bundle, split only past MAX_DATAGRAM."""
    out: list[bytes] = []
    builder = OscBundleBuilder(IMMEDIATELY)
    size = 16  # "#bundle\0" + time tag
    count = 0
    for p in poses:
        msgs = [pose_message(p).build()]
        if bridge_target is not None and p.target == bridge_target:
            msgs.append(bridge_message(p).build())
        for msg in msgs:
            n = 4 + len(msg.dgram)
            if count and size + n > MAX_DATAGRAM:
                out.append(builder.build().dgram)
                builder, size, count = OscBundleBuilder(IMMEDIATELY), 16, 0
            builder.add_content(msg)
            size += n
            count += 1
    if count:
        out.append(builder.build().dgram)
    return out


class OscOutput:
    """Sends poses as OSC bundles to (host, port) over UDP.

    `publish(pose)` keeps the newest pose per target; `flush()` (the daemon
    calls it once per drain) sends them as one bundle, or, within
    1 / `max_rate_hz` of the last bundle, arms a timer that sends the newest
    then. A datagram the socket cannot take is dropped and counted, never
    waited on.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 9000,
        *,
        max_rate_hz: float = 120.0,
        bridge_target: int | None = None,
    ) -> None:
        if not (math.isfinite(max_rate_hz) and max_rate_hz >= 0):
            raise ConfigError(f"OSC max_rate_hz must be >= 0 (0 = unlimited), got {max_rate_hz}")
        if not 1 <= port <= 65535:
            raise ConfigError(f"OSC port must be in 1..65535, got {port}")
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except (OSError, UnicodeError) as e:
            raise ConfigError(f"OSC host {host!r}:{port}: {e}") from e
        family, _, _, _, addr = infos[0]
        self.address = addr
        self.bridge_target = bridge_target
        self.min_interval = 1.0 / max_rate_hz if max_rate_hz else 0.0
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._pending: dict[int, Pose] = {}
        self._next_send = 0.0
        self._timer: asyncio.TimerHandle | None = None
        self.bundles = 0
        self.errors = 0
        self._warned = False

    def publish(self, pose: Pose) -> None:
        pending = self._pending
        pending.pop(pose.target, None)  # latest wins; publish order kept across targets
        pending[pose.target] = pose

    def flush(self) -> None:
        if not self._pending or self._timer is not None:
            return
        if self.min_interval:
            loop = asyncio.get_running_loop()
            now = loop.time()
            if now < self._next_send:
                self._timer = loop.call_at(self._next_send, self._fire)
                return
            self._next_send = now + self.min_interval
        self._send_pending()

    def _fire(self) -> None:
        self._timer = None
        self.flush()

    def _send_pending(self) -> None:
        poses = list(self._pending.values())
        self._pending.clear()
        for dgram in osc_bundles(poses, self.bridge_target):
            try:
                self._sock.sendto(dgram, self.address)
            except OSError as e:
                self.errors += 1
                if not self._warned:
                    log.warning("OSC output to %s: %s (further errors counted)", self.address, e)
                    self._warned = True
                continue
            self.bundles += 1

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self._sock.close()
