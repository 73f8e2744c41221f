"""The simulated device's runs of plain motion (`_Engine._plain_run`, `Script.positions`)
against the event-by-event path they stand in for: the same readings, to the bit, for
every built-in gesture, random scripts, rates, noise, idle, lap ends, skips and reads of
any size."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trackballd.devices.readings import Reading, RelativeMotion
from trackballd.devices.sim.device import SimulatedDevice, VirtualClock, _Engine
from trackballd.devices.sim.gestures import BUILTINS, NS, builtin, parse_script, random_script


def _event_by_event(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every event through `_event`, as before plain runs existed: the reference."""
    monkeypatch.setattr(_Engine, "_plain_run", lambda self, t_end, out: None)


def _bits(v: float) -> bytes:
    return struct.pack("<d", v)


def _generate(dev: SimulatedDevice, seconds: float) -> list[Reading]:
    return list(dev.generate(seconds, start_ns=7 * NS))


@pytest.mark.parametrize("name", [b for b in BUILTINS if builtin(b).kind == "relative"])
# 2 Hz: ticks land in the demo's last spin stroke (its button held) and then in the wheel
# step, with the stroke's release between them at an edge that float error hides.
@pytest.mark.parametrize("rate", [2, 3, 125, 1000, 8000])
def test_builtin_gestures_give_the_same_readings(
    name: str, rate: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    seconds = 2.5 * builtin(name).total_ns / NS  # past a lap's end, into the next
    fast = _generate(SimulatedDevice(name, rate_hz=rate, seed=3), seconds)
    with monkeypatch.context() as m:
        _event_by_event(m)
        ref = _generate(SimulatedDevice(name, rate_hz=rate, seed=3), seconds)
    assert len(ref) > 10
    assert fast == ref


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    rate=st.sampled_from([50, 333, 1000, 8000]),
    idle=st.booleans(),
    noise=st.sampled_from([0.0, 0.7]),
    loop=st.booleans(),
)
def test_random_scripts_give_the_same_readings(
    seed: int, rate: int, idle: bool, noise: float, loop: bool
) -> None:
    script = random_script(seed, steps=6)
    seconds = 1.7 * script.total_ns / NS

    def run() -> list[Reading]:
        dev = SimulatedDevice(script, rate_hz=rate, seed=seed, idle=idle, noise=noise, loop=loop)
        return _generate(dev, seconds)

    fast = run()
    with pytest.MonkeyPatch.context() as m:
        _event_by_event(m)
        ref = run()
    assert fast == ref


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    gaps=st.lists(st.integers(0, 3_000_000), min_size=5, max_size=40),
    backlog_ms=st.sampled_from([2, 500]),
)
def test_reads_of_any_size_and_skips_give_the_same_readings(
    seed: int, gaps: list[int], backlog_ms: int
) -> None:
    """read() on a virtual clock, the reader late by any amount: a backlog beyond
    `max_backlog_s` is skipped (`skip_to`), across button edges too."""
    script = random_script(seed, steps=5)

    def run() -> list[list[Reading]]:
        clock = VirtualClock(5 * NS)
        dev = SimulatedDevice(
            script, rate_hz=8000, clock=clock, max_backlog_s=backlog_ms / 1000, stamp="read"
        )
        dev.open()
        reads = []
        for gap in gaps:
            clock.advance(gap)
            reads.append(dev.read(0.0))
        return reads

    fast = run()
    with pytest.MonkeyPatch.context() as m:
        _event_by_event(m)
        ref = run()
    assert fast == ref


def test_a_run_ends_at_a_button_edge_and_the_release_comes_after_the_motion() -> None:
    script = parse_script(
        """
        loop = false
        [[step]]
        type = "drag"
        dx = 400
        duration = 0.01
        [[step]]
        type = "move"
        dx = 100
        duration = 0.01
        """
    )
    readings = _generate(SimulatedDevice(script, rate_hz=8000, idle=False), 0.03)
    got = [r for r in readings if isinstance(r, RelativeMotion)]
    assert len(got) == len(readings)
    held = [r for r in got if r.buttons == 1]
    assert sum(r.dx for r in held) == 400
    i = len(held)
    assert got[i].buttons == 0 and got[i].dx == 0  # the release, alone
    assert sum(r.dx for r in got) == 500
    assert got[-1].t_ns < 7 * NS + script.total_ns  # nothing after a script's end moves


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    t0=st.integers(0, 30 * NS),
    period=st.integers(1, 40_000_000),
    n=st.integers(1, 300),
)
def test_positions_are_frame_to_the_bit(seed: int, t0: int, period: int, n: int) -> None:
    script = random_script(seed, steps=7)
    buttons = script.frame(t0).buttons
    got = script.positions(t0, period, n, buttons)
    stopped = False
    for k in range(n):
        f = script.frame(t0 + k * period)
        step = script.steps[script._index((t0 + k * period) % script.total_ns)]
        plain = step.pos is not None and step.held == buttons
        stopped = stopped or not plain
        if stopped:  # from the first time in another kind of step, nothing
            assert len(got) == k
            break
        assert f.buttons == buttons and f.mode == ""
        x, y, w, h = got[k]
        assert all(math.isfinite(v) for v in (x, y, w, h))
        assert [_bits(v) for v in (x, y, w, h)] == [_bits(v) for v in (f.x, f.y, f.wheel, f.hwheel)]
