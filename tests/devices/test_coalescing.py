"""ReconnectingSource's batching of fast devices, on the real clock (it paces real reads).

The device is the simulator at a real rate: the readings' seq numbers show whether
any went missing, their stamps and the batch boundaries whether a window was kept.
Bounds are generous: this VM stalls now and then.
"""

from __future__ import annotations

import itertools
import statistics

from trackballd.devices.base import ReconnectingSource
from trackballd.devices.readings import DeviceStatus, Reading, RelativeMotion
from trackballd.devices.simulated import SimulatedDevice

NS = 1_000_000_000


def _run(rate_hz: float, coalesce_s: float, seconds: float) -> list[list[RelativeMotion]]:
    # The circle moves every reading at any rate, so every scheduled reading is emitted.
    dev = SimulatedDevice("circle", rate_hz=rate_hz, idle=True)
    source = ReconnectingSource(lambda: dev, "sim", coalesce_s=coalesce_s)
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


def _flat(batches: list[list[RelativeMotion]]) -> list[Reading]:
    return [r for b in batches for r in b]


def test_a_fast_device_is_read_once_per_window_and_loses_nothing() -> None:
    window = 0.004
    batches = _run(8000, window, 0.5)
    readings = _flat(batches)
    seqs = [r.seq for r in readings]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # none lost, none repeated
    span_s = (readings[-1].t_ns - readings[0].t_ns) / NS
    # ~32 readings a window; without batching there would be one read per reading.
    assert len(batches) < span_s / window * 1.5 + 5, (len(batches), len(readings))
    assert statistics.median(len(b) for b in batches) >= 16


def test_windows_end_on_the_schedule_of_a_device_that_keeps_one() -> None:
    # Each batch's newest reading is due a whole window after the previous batch's
    # newest: the drain falls just as a reading is due, not somewhere between two.
    window = 0.004
    batches = _run(8000, window, 0.5)
    steps = [b[-1].t_ns - a[-1].t_ns for a, b in itertools.pairwise(batches[2:])]
    on_schedule = sum(1 for s in steps if s == round(window * NS))
    assert on_schedule >= 0.8 * len(steps), sorted(steps)[:: max(1, len(steps) // 10)]


def test_a_slow_device_is_passed_on_read_by_read() -> None:
    # 200 Hz: 5 ms apart, more than half a 4 ms window, so nothing is ever held back.
    batches = _run(200, 0.004, 0.5)
    singles = sum(1 for b in batches if len(b) == 1)
    assert singles >= 0.9 * len(batches), [len(b) for b in batches]


def test_no_window_hands_over_every_read() -> None:
    batches = _run(200, 0.0, 0.3)
    assert all(len(b) == 1 for b in batches[1:])


def test_statuses_still_arrive_first_and_once() -> None:
    dev = SimulatedDevice("circle", rate_hz=8000)
    source = ReconnectingSource(lambda: dev, "sim", coalesce_s=0.004)
    first: list[Reading] = []
    for batch in source.readings():
        first += batch
        if len(first) > 100:
            source.stop()
    statuses = [r for r in first if isinstance(r, DeviceStatus)]
    assert len(statuses) == 1 and first[0] is statuses[0]
