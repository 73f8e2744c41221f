"""The simulated device: readings of each kind, rates, clocks, determinism, faults, URLs."""

from __future__ import annotations

import itertools
import math
import threading
from pathlib import Path

import pytest

from trackballd.devices.base import Backoff, Device, ReconnectingSource, SystemClock
from trackballd.devices.readings import (
    AbsolutePosition,
    DeviceStatus,
    MultiAxis,
    RelativeMotion,
    Status,
)
from trackballd.devices.sim.device import (
    DEFAULT_URL,
    SimulatedDevice,
    VirtualClock,
    build_from_url,
    device_from_url,
    forget_devices,
)
from trackballd.devices.sim.gestures import Faults, parse_script
from trackballd.devices.urls import open_url, parse_device_url
from trackballd.errors import DeviceError, DeviceLost

NS = 1_000_000_000


@pytest.fixture(autouse=True)
def _fresh_registry():
    forget_devices()
    yield
    forget_devices()


def circle_readings(rate: float = 500.0) -> list[RelativeMotion]:
    dev = SimulatedDevice("circle", rate_hz=rate, loop=False)
    out = list(dev.generate(2.0))
    assert all(isinstance(r, RelativeMotion) for r in out)
    return out  # type: ignore[return-value]


def test_is_a_device_and_the_default_url_works() -> None:
    dev = open_url(DEFAULT_URL)
    assert isinstance(dev, Device) and isinstance(dev, SimulatedDevice)
    assert dev.info.kind == "relative" and "demo" in dev.info.name


@pytest.mark.parametrize("rate", [1.0, 60.0, 500.0, 8000.0])
def test_circle_is_closed_and_drawn_with_the_rotate_button_held(rate: float) -> None:
    out = circle_readings(rate)
    # Press first (no motion yet), release last (no motion left).
    assert out[0].buttons == 1 and (out[0].dx, out[0].dy) == (0, 0)
    assert out[-1].buttons == 0 and (out[-1].dx, out[-1].dy) == (0, 0)
    assert all(r.buttons == 1 for r in out[:-1])
    # Every count of motion happened with the button held, and it adds up to zero.
    assert sum(r.dx for r in out) == 0 and sum(r.dy for r in out) == 0


def test_circle_positions_lie_on_the_circle() -> None:
    # Independent geometry: accumulated counts stay within rounding of radius 120
    # around the centre 120 px left of the start (start_angle 0 = rightmost point).
    x = y = 0
    for r in circle_readings(1000.0):
        x += r.dx
        y += r.dy
        assert abs(math.hypot(x + 120, y) - 120) <= 1.0
    # Counter-clockwise on screen (y down): the first motion goes up.
    first = next(r for r in circle_readings(1000.0) if r.dy)
    assert first.dy < 0


def test_rate_sets_the_sample_spacing_and_timestamps_are_the_schedule() -> None:
    dev = SimulatedDevice(
        parse_script('[[step]]\ntype = "drag"\ndx = 100\nduration = 5'), rate_hz=250
    )
    out = list(dev.generate(1.0, start_ns=10**12))
    times = [r.t_ns - 10**12 for r in out]
    assert times[:3] == [0, 4_000_000, 8_000_000]
    assert len(out) == 251
    assert [r.seq for r in out] == list(range(1, 252))
    assert all(r.device_id == "sim" for r in out)


def test_8khz_drains_many_readings_per_read_on_a_virtual_clock() -> None:
    clock = VirtualClock(5 * NS)
    dev = SimulatedDevice("demo", rate_hz=8000, clock=clock)
    dev.open()
    first = dev.read(0.0)
    assert len(first) == 1  # the sample due at open
    clock.advance(10_000_000)  # 10 ms
    batch = dev.read(0.0)
    assert 79 <= len(batch) <= 82
    assert all(r.t_ns <= clock.monotonic_ns() for r in batch)
    # With nothing due, read() waits on the clock for the next sample, not for the timeout.
    before = clock.monotonic_ns()
    (nxt,) = dev.read(1.0)
    assert clock.monotonic_ns() - before == 125_000 and nxt.t_ns == clock.monotonic_ns()


def test_read_on_a_virtual_clock_equals_generate() -> None:
    clock = VirtualClock(3 * NS)
    dev = SimulatedDevice("figure8", rate_hz=300, seed=4, clock=clock)
    dev.open()
    got = []
    while clock.monotonic_ns() < 3 * NS + 4 * NS:
        got += dev.read(0.05)
        clock.advance(7_000_000)  # an irregular reader
    ref = [
        r for r in SimulatedDevice("figure8", rate_hz=300, seed=4).generate(4.0, start_ns=3 * NS)
    ]
    assert got[: len(ref) - 5] == ref[: len(ref) - 5]


def test_real_clock_paces_itself() -> None:
    clock = SystemClock()
    dev = SimulatedDevice("circle", rate_hz=1000, clock=clock)
    with dev:
        got = []
        start = clock.monotonic_ns()
        while len(got) < 30:
            got += dev.read(0.1)
        now = clock.monotonic_ns()
    assert all(r.t_ns <= now for r in got)
    assert now - start >= (len(got) - 2) * 1_000_000  # 1 kHz: it could not have run ahead


def test_seeded_random_gesture_is_reproducible() -> None:
    a = list(SimulatedDevice("random", seed=11, rate_hz=100).generate(5.0))
    b = list(SimulatedDevice("random", seed=11, rate_hz=100).generate(5.0))
    c = list(SimulatedDevice("random", seed=12, rate_hz=100).generate(5.0))
    assert a == b and a != c
    noisy1 = list(SimulatedDevice("circle", seed=1, noise=2.0).generate(1.0))
    noisy2 = list(SimulatedDevice("circle", seed=1, noise=2.0).generate(1.0))
    assert noisy1 == noisy2 != list(SimulatedDevice("circle", seed=2, noise=2.0).generate(1.0))


def test_drag_gesture_is_four_press_move_release_strokes() -> None:
    out = list(SimulatedDevice("drag", rate_hz=200, loop=False).generate(4.3))
    presses = sum(1 for a, b in itertools.pairwise(out) if not a.buttons and b.buttons)
    releases = sum(1 for a, b in itertools.pairwise(out) if a.buttons and not b.buttons)
    assert out[0].buttons == 1 and presses == 3 and releases == 4
    assert all(r.buttons == 1 for r in out if r.dx or r.dy)
    assert (sum(r.dx for r in out), sum(r.dy for r in out)) == (0, 0)


def test_wheel_and_clicks_in_the_demo() -> None:
    out = list(SimulatedDevice("demo", rate_hz=200, loop=False).generate(14.0))
    assert sum(r.wheel for r in out) == 0
    assert sum(1 for r in out if r.wheel > 0) == 4 and sum(1 for r in out if r.wheel < 0) == 4
    assert any(r.buttons == 2 for r in out)  # the right click


def test_absolute_tablet_stays_in_range_and_touches_with_the_tip() -> None:
    out = list(SimulatedDevice("tablet", rate_hz=200).generate(7.0))
    assert out and all(isinstance(r, AbsolutePosition) for r in out)
    assert all(0 <= r.x <= r.x_max and 0 <= r.y <= r.y_max for r in out)
    assert all(r.touching == bool(r.buttons & 1) for r in out)
    assert any(r.touching for r in out) and any(not r.touching for r in out)
    u, v = out[0].normalized()
    assert (u, v) == pytest.approx((0.5, 0.5), abs=1e-3)  # starts at the centre


def test_multiaxis_sixdof_pushes_and_kind_override() -> None:
    out = list(SimulatedDevice("sixdof").generate(6.0))
    assert out and all(isinstance(r, MultiAxis) for r in out)
    assert max(r.rz for r in out) == 300 and min(r.ry for r in out) == -150
    assert all(abs(v) <= 350 for r in out for v in (r.tx, r.ty, r.tz, r.rx, r.ry, r.rz))
    spun = list(SimulatedDevice("circle", kind="multiaxis", rate_hz=100).generate(2.0))
    assert any(r.rx for r in spun) and any(r.ry for r in spun)


def test_unplug_fault_with_reconnecting_source_on_a_virtual_clock() -> None:
    clock = VirtualClock(NS)
    dev = SimulatedDevice(
        "circle", rate_hz=100, clock=clock, faults=Faults(unplug_every_ms=1000, unplug_ms=300)
    )
    source = ReconnectingSource(
        lambda: dev, "sim", backoff=Backoff(0.02, 0.05), clock=clock, read_timeout_s=0.1
    )
    events: list = []
    for batch in source.readings():
        events += batch
        if clock.monotonic_ns() > 4 * NS:
            source.stop()
    statuses = [(e.status, e.t_ns) for e in events if isinstance(e, DeviceStatus)]
    kinds = [s for s, _ in statuses]
    assert kinds[:5] == [
        Status.CONNECTED,
        Status.LOST,
        Status.CONNECTED,
        Status.LOST,
        Status.CONNECTED,
    ]
    motions = [e for e in events if isinstance(e, RelativeMotion)]
    # No reading inside an unplug window; readings continue after each reconnect.
    for r in motions:
        local = (r.t_ns - NS) % NS
        assert (r.t_ns - NS) < NS or local >= 300_000_000, r
    assert any(r.t_ns > 3 * NS + 300_000_000 for r in motions)
    lost_at = [t for s, t in statuses if s is Status.LOST]
    assert lost_at[0] == 2 * NS  # t0 = 1 s, unplug at program time 1 s
    assert source.reconnects >= 2


def test_generate_reports_unplugs_as_status_readings() -> None:
    dev = SimulatedDevice(parse_script(
        '[[step]]\ntype = "drag"\ndx = 50\nduration = 1\n'
        '[[step]]\ntype = "unplug"\nms = 250\n'
        '[[step]]\ntype = "drag"\ndx = 50\nduration = 1\n'
    ), rate_hz=100, loop=False)  # fmt: skip
    out = list(dev.generate(3.0))
    st = [(r.status, r.t_ns) for r in out if isinstance(r, DeviceStatus)]
    assert st == [(Status.LOST, NS), (Status.CONNECTED, NS + 250_000_000)]
    motion = [r for r in out if isinstance(r, RelativeMotion)]
    assert not [r for r in motion if NS < r.t_ns < NS + 250_000_000]
    assert sum(r.dx for r in motion) == 100  # each drag delivers all its counts


def test_device_refuses_to_open_while_unplugged_then_comes_back() -> None:
    clock = VirtualClock()
    dev = SimulatedDevice("circle", clock=clock, faults=Faults(unplug_every_ms=500, unplug_ms=100))
    dev.open()
    clock.advance(520_000_000)
    with pytest.raises(DeviceLost, match="unplugged"):
        while True:
            dev.read(0.0)
    dev.close()
    with pytest.raises(DeviceError, match="back in 80 ms"):
        dev.open()
    clock.advance(80_000_000)
    dev.open()
    (first, *_) = dev.read(0.0)
    assert first.t_ns == 600_000_000 and (first.dx, first.dy) == (0, 0)


def test_stall_delivers_the_motion_afterwards() -> None:
    dev = SimulatedDevice(
        "circle", rate_hz=200, loop=False, faults=Faults(stall_every_ms=500, stall_ms=200)
    )
    out = list(dev.generate(2.5))  # the last stall (2.0-2.2 s) holds back the circle's end
    assert not [r for r in out if 500_000_000 < r.t_ns < 700_000_000]
    after = next(r for r in out if r.t_ns >= 700_000_000)
    assert abs(after.dx) + abs(after.dy) > 20  # 200 ms of circle in one reading
    assert (sum(r.dx for r in out), sum(r.dy for r in out)) == (0, 0)


def test_garbage_and_extreme_faults() -> None:
    g = list(SimulatedDevice("circle", faults=Faults(garbage=1.0), seed=3).generate(0.5))
    assert len({(r.dx, r.dy) for r in g}) > len(g) // 2
    assert max(abs(r.dx) for r in g) > 1000
    e = list(SimulatedDevice("circle", faults=Faults(extreme=1.0)).generate(0.5))
    assert {abs(r.dx) for r in e} <= {32767, 32768}
    some = list(
        SimulatedDevice("circle", faults=Faults(garbage=0.05), seed=3, rate_hz=1000).generate(2.0)
    )
    wild = [r for r in some if abs(r.dx) > 50]
    assert 40 <= len(wild) <= 160
    # The readings around the garbage are the clean gesture's.
    clean = list(SimulatedDevice("circle", seed=3, rate_hz=1000).generate(2.0))
    same = sum(a == b for a, b in zip(some, clean, strict=True))
    assert same >= len(clean) - len(wild) - 5


def test_read_stamps_are_the_read_time_and_the_readings_are_the_same() -> None:
    # stamp=read changes the stamps only: a backend's view of the same hardware.
    def run(stamp: str) -> list[tuple[list, int]]:
        clock = VirtualClock(5 * NS)
        dev = SimulatedDevice("circle", rate_hz=8000, clock=clock, stamp=stamp)
        dev.open()
        reads = []
        for step in (0, 1_000_000, 130_000, 2_000_000):
            clock.advance(step)
            reads.append((dev.read(0.0), clock.monotonic_ns()))
        return reads

    sched, read = run("schedule"), run("read")
    for (a, _), (b, now) in zip(sched, read, strict=True):
        assert [r.t_ns for r in b] == [now] * len(b)  # one stamp: when read() had them
        assert len(a) == len(b) > 0
        assert [(r.dx, r.dy, r.buttons, r.seq) for r in a] == [
            (r.dx, r.dy, r.buttons, r.seq) for r in b
        ]
        assert len({r.t_ns for r in a}) == len(a)  # the schedule: one time per reading
    assert build_from_url(parse_device_url("sim://circle?stamp=read"), "x").stamp == "read"


def test_sim_urls_and_options() -> None:
    dev = device_from_url(parse_device_url("sim://circle?rate=1000&seed=1"), "s1")
    assert dev.rate_hz == 1000 and dev.seed == 1 and dev.info.device_id == "s1"
    assert device_from_url(parse_device_url("sim://circle?rate=1000&seed=1"), "s1") is dev
    forget_devices()
    assert device_from_url(parse_device_url("sim://circle?rate=1000&seed=1"), "s1") is not dev
    d = build_from_url(parse_device_url("sim://spin?kind=absolute&loop=0&idle=0&garbage=0.1"), "x")
    assert d.kind == "absolute" and not d.script.loop and not d.idle and d.faults.garbage == 0.1
    assert build_from_url(parse_device_url("sim://"), "x").script.name == "demo"


@pytest.mark.parametrize(
    ("url", "match"),
    [
        ("sim://circle?speed=2", "known: rate, seed"),
        ("sim://square", "no built-in gesture 'square'; use one of circle"),
        ("sim://circle?rate=9000", "outside 1..8000"),
        ("sim://circle?rate=0", "outside"),
        ("sim://circle?seed=x", "integer"),
        ("sim://circle?kind=joystick", "use one of relative"),
        ("sim://circle?garbage=3", "probability"),
        ("sim://circle?loop=maybe", "use 1 or 0"),
        ("sim://circle?unplug_every_ms=100&unplug_ms=200", "shorter than"),
        ("sim://script/no/such.toml", "not found.*sim://script//no/such.toml"),
        ("sim://circle?stamp=now", "stamp='now': use one of schedule, read"),
    ],
)
def test_bad_sim_urls(url: str, match: str) -> None:
    with pytest.raises(DeviceError, match=match):
        build_from_url(parse_device_url(url), "x")


def test_script_urls_relative_and_absolute(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "g.toml").write_text(
        'name = "g"\nrate = 50\n[[step]]\ntype = "wheel"\nclicks = 2\n'
    )
    monkeypatch.chdir(tmp_path)
    rel = build_from_url(parse_device_url("sim://script/g.toml"), "x")
    ab = build_from_url(parse_device_url(f"sim://script/{tmp_path}/g.toml"), "x")
    assert rel.script.name == ab.script.name == "g" and rel.rate_hz == 50
    assert sum(r.wheel for r in rel.generate(0.25)) == 2


def test_generate_needs_no_threads_or_clock() -> None:
    before = threading.active_count()
    n = sum(1 for _ in SimulatedDevice("demo", rate_hz=8000).generate(1.0))
    assert n >= 8000 and threading.active_count() == before
