"""The real daemon on a uhid device: poses to a client, an unplug and a replug.

`trackballd run --device hid://046d:c05a` reads a virtual Logitech M90 through the
kernel's hidraw node. Destroying the device mid-drag (UHID_DESTROY, what the kernel
does on an unplug) must give `lost`; creating it again, `connected` within about a
second (the kernel's add uevent wakes the reopen, tests/kernel/test_hotplug.py), with
the pose kept.
"""

from __future__ import annotations

import math
import signal
import time

from trackballd.stream.client import PoseClient

from ..daemon.conftest import start_daemon
from .conftest import data_files

M90 = next(f for f in data_files("descriptors") if f.id.startswith("logitech_m90_"))
URL = "hid://046d:c05a"


def _angle(q1, q2) -> float:
    d = abs(sum(a * b for a, b in zip(q1, q2, strict=True)))
    return 2 * math.acos(min(1.0, d))


def _newest(client: PoseClient):
    """The newest pose of the target being moved (the default config has one), as a
    RigTForm: the last streamed, else the scene's (a reload re-sends the scene)."""
    poses = client.latest()
    if poses:
        return max(poses.values(), key=lambda p: p.seq).rbt
    return client.scene.get(1)


def _quiet(client: PoseClient, seconds: float) -> None:
    """Until no pose has come for `seconds`."""
    n, since = client.received, time.monotonic()
    while time.monotonic() - since < seconds:
        client.recv(timeout=0.05)
        if client.received != n:
            n, since = client.received, time.monotonic()


def _wait(client: PoseClient, cond, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        client.recv(timeout=0.05)
        got = cond()
        if got:
            return got
    raise AssertionError(f"no {what} within {timeout:.0f} s; status {client.status}")


def test_daemon_streams_survives_unplug_and_keeps_the_pose(make_uhid, tmp_path) -> None:
    uh = make_uhid(M90)
    uh.create()
    # Python starts ~10x slower under TCG: allow the daemon a minute to come up.
    d = start_daemon(tmp_path, "", "--device", URL, start_timeout=120)
    try:
        with PoseClient(d.socket, backoff_s=(0.02, 0.2)) as client:
            client.connect(timeout=60)
            # hidraw queues reports only for readers that have the node open: wait for the
            # daemon's open (uhid reports it as UHID_OPEN) before moving.
            _wait(client, lambda: uh.opened > 0, 60, "open of the hidraw node")
            # A mouse that has sent nothing yet is idle, not stale (stale_after_ms is 1 s).
            _quiet(client, 2.0)
            assert client.status[URL].status == "connected", client.status
            for _ in range(20):  # left button held, 20 counts right each report
                uh.send(bytes([0x01, 20, 0, 0]))
            _wait(client, lambda: client.received > 0, 60, "pose")
            before = _wait(
                client,
                lambda: (p := _newest(client)) and _angle(p.r, (1, 0, 0, 0)) > 0.1 and p,
                60,
                "rotated pose",
            )
            # Signals while the reader waits in poll(): they land on the main thread
            # (readers block them), so none looks like an unplug (EINTR).
            for _ in range(10):
                d.signal(signal.SIGHUP)
                uh.send(bytes([0x01, 1, 0, 0]))
            d.wait_log("reload", timeout=60)
            _quiet(client, 2.0)  # every pose of the burst is in before `before` is taken
            assert client.status[URL].status == "connected", client.status
            assert "lost" not in "".join(d.log_lines), "".join(d.log_lines)
            before = _newest(client)
            uh.destroy()  # mid-drag: the button is still down
            _wait(client, lambda: client.status.get(URL, None) and
                  client.status[URL].status == "lost", 30, "'lost' status")  # fmt: skip
            kept = _newest(client) or before
            uh2 = make_uhid(M90)
            uh2.create()
            t0 = time.monotonic()
            _wait(client, lambda: client.status[URL].status == "connected", 30, "'connected'")
            took = time.monotonic() - t0
            _wait(client, lambda: uh2.opened > 0, 30, "open of the new hidraw node")
            print(f"replug: connected {took:.2f} s after the kernel created the device (TCG)")
            # The pose is where the unplug left it, and a new drag carries on from there.
            assert _angle(kept.r, before.r) < 1e-9
            n = client.received
            uh2.send(bytes([0x01, 0, 0, 0]))
            uh2.send(bytes([0x01, 2, 0, 0]))
            after = _wait(client, lambda: client.received > n and _newest(client), 30, "pose")
            assert 0 < _angle(after.r, kept.r) < 0.05
        assert took < 2.0, f"{took:.2f} s to reconnect"  # 0.5 s backoff cap, TCG slowness
    finally:
        d.proc.terminate()
        d.proc.wait(60)
    assert "lost" in "".join(d.log_lines)
