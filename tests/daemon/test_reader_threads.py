"""The daemon's reader threads: signals stay with the main thread, and a relative device
at rest is idle, not stale."""

from __future__ import annotations

import threading

from trackballd.config import Config, DeviceEntry
from trackballd.daemon.service import DAEMON_SIGNALS, Daemon, _Runner
from trackballd.devices.base import ReconnectingSource
from trackballd.devices.readings import AbsolutePosition, Contact, Contacts, RelativeMotion

NS = 1_000_000_000


def _blocked(native_id: int) -> set[int]:
    """The signals a thread blocks, from the kernel's view of it (/proc)."""
    with open(f"/proc/self/task/{native_id}/status") as f:
        mask = int(next(ln for ln in f if ln.startswith("SigBlk:")).split()[1], 16)
    return {n for n in range(1, 65) if mask >> (n - 1) & 1}


def test_reader_threads_block_the_daemons_signals() -> None:
    d = Daemon(Config(devices=[DeviceEntry(url="sim://circle?rate=200", id="sim")]))
    running = threading.Event()
    push = d._push
    d._push = lambda batch: (push(batch), running.set())  # type: ignore[method-assign]
    d._start_device(d.config.devices[0])
    r = d.runners["sim"]
    try:
        assert running.wait(5)  # the thread has read its first batch
        assert r.thread.native_id is not None
        assert {int(s) for s in DAEMON_SIGNALS} <= _blocked(r.thread.native_id)
        assert not {int(s) for s in DAEMON_SIGNALS} & _blocked(threading.main_thread().native_id)
    finally:
        r.source.stop()
        r.thread.join(5)
    assert not r.thread.is_alive()


def _silent_after(url: str, reading) -> bool:
    """Feed one reading for a connected device, then 2 s of silence: is it stale?"""
    d = Daemon(Config(devices=[DeviceEntry(url=url, id="dev")]))
    runner = _Runner(d.config.devices[0], ReconnectingSource(lambda: None, "dev"))  # type: ignore[arg-type,return-value]
    d.runners["dev"] = runner
    runner.stats.status = "connected"
    d._process([reading])
    d._mark_stale(runner.stats.last_t_ns + 2 * NS)
    return runner.stats.stale


def test_a_relative_device_at_rest_is_idle_not_stale() -> None:
    assert not _silent_after("sim://circle", RelativeMotion(dx=1, device_id="dev"))
    pos = AbsolutePosition(1, 1, 0, 10, 0, 10, device_id="dev")
    assert _silent_after("sim://circle?kind=absolute", pos)
    # A replay's silence is its end, whatever it replays.
    assert _silent_after("replay:///tmp/x.jsonl", RelativeMotion(dx=1, device_id="dev"))


def test_a_touchpad_nobody_touches_is_idle_not_stale() -> None:
    # an evdev touchpad sends a frame when a finger lifts, then nothing until the next touch
    lifted = Contacts((), 0, 1000, 0, 1000, device_id="dev")
    assert not _silent_after("sim://circle", lifted)
    held = Contacts((Contact(0, 5, 10, 10),), 0, 1000, 0, 1000, device_id="dev")
    assert not _silent_after("sim://circle", held)
