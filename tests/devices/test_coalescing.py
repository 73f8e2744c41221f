"""ReconnectingSource's batching of fast devices.

The device is the simulator. Most tests run it and the source on one virtual clock
whose sleeps end late by a fixed amount, as a real timer's do: deterministic, and
late enough that a window not tied to the device's schedule drifts off it. One test
runs on the real clock, with generous bounds (this VM stalls now and then). The
readings' seq numbers show whether any went missing, their stamps and the batch
boundaries whether a window was kept.
"""

from __future__ import annotations

import itertools
import statistics

from trackballd.devices import base
from trackballd.devices.base import ReconnectingSource
from trackballd.devices.readings import DeviceInfo, DeviceStatus, Reading, RelativeMotion
from trackballd.devices.sim.device import SimulatedDevice, VirtualClock

NS = 1_000_000_000
LATE_NS = 30_000  # how late each sleep ends (the VM's median is 30-45 us)


class LateClock(VirtualClock):
    def sleep(self, seconds: float) -> None:
        self.advance(round(max(0.0, seconds) * NS) + LATE_NS)


def _run(
    rate_hz: float, coalesce_s: float, seconds: float, *, real: bool = False
) -> list[list[RelativeMotion]]:
    clock = None if real else LateClock(10 * NS)
    # The circle moves every reading at any rate, so every scheduled reading is emitted.
    dev = SimulatedDevice("circle", rate_hz=rate_hz, clock=clock)
    source = ReconnectingSource(lambda: dev, "sim", coalesce_s=coalesce_s, clock=clock)
    batches: list[list[RelativeMotion]] = []
    t_end: int | None = None
    for batch in source.readings():
        motion = [r for r in batch if isinstance(r, RelativeMotion)]
        if motion:
            batches.append(motion)
            if t_end is None:
                t_end = motion[0].t_ns + round(seconds * NS)
            elif motion[-1].t_ns >= t_end:
                source.stop()
    return batches


def _seqs_are_whole(batches: list[list[RelativeMotion]]) -> bool:
    seqs = [r.seq for b in batches for r in b]
    return seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_a_fast_device_is_read_once_per_window_and_loses_nothing() -> None:
    batches = _run(8000, 0.001, 1.0)
    assert _seqs_are_whole(batches)  # none lost, none repeated
    # One read per 1 ms window, 8 readings each; without batching, one per reading.
    assert [len(b) for b in batches[3:]] == [8] * len(batches[3:])
    assert 995 <= len(batches) <= 1005


def test_windows_end_on_the_schedule_of_a_device_that_keeps_one() -> None:
    # Each batch's newest reading is due a whole window after the previous batch's
    # newest, however late the sleeps end: drained just as a reading is due, never
    # drifting to between two (then the newest would be up to a period old).
    batches = _run(8000, 0.001, 0.5)
    steps = {b[-1].t_ns - a[-1].t_ns for a, b in itertools.pairwise(batches[3:])}
    assert steps == {1_000_000}


def test_a_slow_device_is_passed_on_read_by_read() -> None:
    # 200 Hz: 5 ms apart, more than half a 4 ms window, so nothing is ever held back.
    batches = _run(200, 0.004, 1.0)
    assert [len(b) for b in batches] == [1] * len(batches)
    assert _seqs_are_whole(batches)


def test_no_window_hands_over_every_read() -> None:
    batches = _run(8000, 0.0, 0.05)
    assert [len(b) for b in batches] == [1] * len(batches)


def test_statuses_still_arrive_first_and_once() -> None:
    clock = LateClock(10 * NS)
    dev = SimulatedDevice("circle", rate_hz=8000, clock=clock)
    source = ReconnectingSource(lambda: dev, "sim", coalesce_s=0.001, clock=clock)
    first: list[Reading] = []
    for batch in source.readings():
        first += batch
        if len(first) > 100:
            source.stop()
    statuses = [r for r in first if isinstance(r, DeviceStatus)]
    assert len(statuses) == 1 and first[0] is statuses[0]


def test_on_the_real_clock_a_fast_device_is_batched_and_loses_nothing() -> None:
    window = 0.004
    batches = _run(8000, window, 0.5, real=True)
    assert _seqs_are_whole(batches)
    readings = [r for b in batches for r in b]
    span_s = (readings[-1].t_ns - readings[0].t_ns) / NS
    # ~32 readings a window; without batching there would be one read per reading.
    assert len(batches) < span_s / window * 1.5 + 5, (len(batches), len(readings))
    assert statistics.median(len(b) for b in batches) >= 16


class HidrawLike:
    """A device on the virtual clock whose reports wait in a queue of 63, the newest
    dropped when it is full, as in the kernel's hidraw (drivers/hid/hidraw.c)."""

    report_buffer = 63

    def __init__(self, clock: LateClock, rate_hz: int) -> None:
        self.clock = clock
        self.period = NS // rate_hz
        self.next_t = clock.monotonic_ns() + self.period
        self.reports = 0
        self.queue = 0
        self.dropped = 0
        self.most_waiting = 0
        self.info = DeviceInfo("h", "hidraw-like", "relative")

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def _arrive(self) -> None:
        while self.next_t <= self.clock.monotonic_ns():
            if self.queue < self.report_buffer:
                self.queue += 1
            else:
                self.dropped += 1
            self.next_t += self.period

    def read(self, timeout_s: float) -> list[Reading]:
        self._arrive()
        if not self.queue and timeout_s > 0:
            self.clock.advance(min(self.next_t - self.clock.monotonic_ns(), round(timeout_s * NS)))
            self._arrive()
        n, self.queue = self.queue, 0
        self.most_waiting = max(self.most_waiting, n)
        self.reports += n
        t = self.clock.monotonic_ns()
        return [RelativeMotion(dx=n, t_ns=t, seq=self.reports, device_id="h")] if n else []


def _run_hidraw_like(rate_hz: int) -> tuple[HidrawLike, ReconnectingSource, int]:
    clock = LateClock(10 * NS)
    dev = HidrawLike(clock, rate_hz)
    # 100 ms windows (the largest coalesce_us allows) would let 200 reports pile up at 2 kHz.
    source = ReconnectingSource(lambda: dev, "h", coalesce_s=0.1, clock=clock)
    moved = 0
    for batch in source.readings():
        moved += sum(r.dx for r in batch if isinstance(r, RelativeMotion))
        if clock.monotonic_ns() > 12 * NS:
            source.stop()
    return dev, source, moved


def test_a_window_longer_than_the_kernel_queue_is_cut_to_the_device_rate() -> None:
    dev, _, moved = _run_hidraw_like(2000)
    assert dev.dropped == 0
    assert dev.most_waiting <= dev.report_buffer // 2 + 2  # half the queue, and a late timer
    assert moved == dev.reports > 3000
    # A slow device keeps the configured window: 50 Hz never fills 63 slots in 100 ms.
    dev, source, moved = _run_hidraw_like(50)
    assert dev.dropped == 0 and moved == dev.reports
    assert source._window_ns(dev) == 100_000_000


def test_on_the_real_clock_a_short_window_is_slept_out_and_loses_nothing() -> None:
    """A window of at most `_SHORT_WAIT_S` is a plain sleep, not an Event wait: the
    batches still come once a window, whole, and stop() still ends the reading."""
    window = 0.001
    assert window <= base._SHORT_WAIT_S
    batches = _run(8000, window, 0.3, real=True)
    assert _seqs_are_whole(batches)
    assert statistics.median(len(b) for b in batches) >= 4  # ~8 a window
