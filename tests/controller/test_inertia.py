"""Inertia and the Tick reading: a released drag spins on in closed form, whatever the tick
rate; a press stops it; a 6-DOF puck held still keeps moving by elapsed time.

Oracles: drags whose angular velocity is known analytically (rolling mode: the arc
length over the ball's radius per reading; turntable: pixels over the radius), the
closed form omega tau (1 - e^(-t/tau)), scipy's Rotation for angles and axes.
"""

from __future__ import annotations

import io
import math
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trackballd.controller import EYE_TARGET, MappingConfig, Pipeline, PipelineConfig
from trackballd.controller.inertia import STOP_RAD, WINDOW_NS
from trackballd.controller.nav import decay
from trackballd.devices.formats.logfile import decode, encode
from trackballd.devices.readings import (
    AbsolutePosition,
    DeviceStatus,
    MultiAxis,
    RelativeMotion,
    Status,
    Tick,
)
from trackballd.geometry import Quat, RigTForm

DEV = "m"
MS = 1_000_000
TAU = 0.4


def rot(q: Quat) -> Rotation:
    return Rotation.from_quat(q.as_xyzw())


def cfg(mode="rolling", target=1, **kw) -> PipelineConfig:
    base = {
        "eye": RigTForm((0.1, 0.2, 5.0), Quat.from_axis_angle((0.2, 1.0, 0.1), 0.3)),
        "objects": (RigTForm((0.3, -0.1, 0.2), Quat.from_axis_angle((1, 1, 0), 0.5)),),
    }
    return PipelineConfig(
        target=target,
        mapping=MappingConfig(mode=mode),
        inertia=True,
        damping_s=TAU,
        **{**base, **kw},
    )


def fling(pl: Pipeline, dx=7, dy=3, n=80, step=MS, t0=0) -> int:
    """A drag at a constant count rate; the release report carries the last motion."""
    t = t0
    pl.feed(RelativeMotion(buttons=1, t_ns=t, device_id=DEV))
    for i in range(n):
        t += step
        pl.feed(RelativeMotion(dx, dy, buttons=0 if i == n - 1 else 1, t_ns=t, device_id=DEV))
    return t


def rolling_omega(pl: Pipeline, dx: int, dy: int, step: int) -> float:
    m = pl.config.mapping
    k = (25.4 / m.counts_per_inch) / (0.5 * m.ball_diameter_mm)
    return math.hypot(dx, dy) * k / (step * 1e-9)


def run_ticks(pl: Pipeline, times) -> dict[int, RigTForm]:
    out = {}
    for t in times:
        for p in pl.feed(Tick(t_ns=t)):
            out[t] = p.rbt
    return out


def test_total_angle_is_omega_tau_rolling():
    pl = Pipeline(cfg())
    t_r = fling(pl, 1, 2, step=3 * MS)  # omega tau under pi, so the angle needs no unwrapping
    release = pl.poses()[1]
    omega = rolling_omega(pl, 1, 2, 3 * MS)
    assert 1.0 < omega * TAU < math.pi
    assert pl.spin is not None and pl.animating
    assert math.isclose(pl.spin.speed, omega, rel_tol=1e-9)
    t = t_r
    while pl.animating:
        t += 8 * MS
        pl.feed(Tick(t_ns=t))
        assert t - t_r < 60 * 10**9, "the spin never ends"
    final = pl.poses()[1]
    angle = (rot(final.r) * rot(release.r).inv()).magnitude()
    assert abs(angle - omega * TAU) < 1e-9
    # the spin carries on about the drag's own axis (rolling: perpendicular to the motion)
    axis = (rot(final.r) * rot(release.r).inv()).as_rotvec() / angle
    eye = rot(pl.poses()[EYE_TARGET].r)
    want = eye.apply(np.array([2.0, 1.0, 0.0]) / math.hypot(1, 2))  # z x (dx, -dy) in eye
    assert np.allclose(axis, want, atol=1e-9)
    # and the object stays where it is (no pivot: about its own origin)
    assert final.t == release.t


def test_angle_follows_the_closed_form():
    pl = Pipeline(cfg())
    t_r = fling(pl, 1, 2, step=3 * MS)
    release = pl.poses()[1]
    omega = pl.spin.speed
    for dt_ms in (1, 16, 100, 400, 1200):
        pl2 = Pipeline(cfg())
        fling(pl2, 1, 2, step=3 * MS)
        pose = run_ticks(pl2, [t_r + dt_ms * MS])[t_r + dt_ms * MS]
        angle = (rot(pose.r) * rot(release.r).inv()).magnitude()
        assert abs(angle - omega * decay(dt_ms * 1e-3, TAU)) < 1e-12
        assert abs(decay(dt_ms * 1e-3, TAU) - TAU * (1 - math.exp(-dt_ms * 1e-3 / TAU))) < 1e-15


@pytest.mark.parametrize("mode", ["rolling", "arcball", "trackball", "turntable"])
def test_same_pose_at_the_same_time_whatever_the_tick_rate(mode):
    rnd = random.Random(4)
    base = Pipeline(cfg(mode))
    t_r = fling(base, 5, -2)
    common = [t_r + k * 50 * MS for k in range(1, 30)]
    rates = {
        "60 Hz": [t_r + round(k * 1e9 / 60) for k in range(1, 100)],
        "1 kHz": [t_r + k * MS for k in range(1, 1600)],
        "irregular": sorted(t_r + rnd.randint(1, 1_500 * MS) for _ in range(300)),
    }
    got = {}
    for name, ticks in rates.items():
        pl = Pipeline(cfg(mode))
        fling(pl, 5, -2)
        poses = run_ticks(pl, sorted(set(ticks) | set(common)))
        got[name] = [poses[t] for t in common]
    ref = got["60 Hz"]
    for name, poses in got.items():
        for a, b in zip(ref, poses, strict=True):
            assert np.allclose(a.t, b.t, atol=1e-12, rtol=0)
            assert (rot(a.r).inv() * rot(b.r)).magnitude() < 1e-12, name
    # it did move between the common times
    assert (rot(ref[0].r).inv() * rot(ref[-1].r)).magnitude() > 1e-3


def test_turntable_spin_total_and_level():
    pl = Pipeline(cfg("turntable", target=EYE_TARGET, eye=RigTForm((0, 0, 5))))
    r = pl.manipulator.sphere_radius_px
    t_r = fling(pl, dx=6, dy=0)
    omega = 6 / r / 1e-3  # rad/s of yaw
    release = pl.poses()[EYE_TARGET]
    assert math.isclose(pl.spin.speed, omega, rel_tol=1e-9)
    t = t_r
    while pl.animating:
        t += 10 * MS
        pl.feed(Tick(t_ns=t))
        x = pl.poses()[EYE_TARGET].r.apply((1.0, 0.0, 0.0))
        assert abs(x[1]) < 1e-12  # the horizon stays level while spinning
    final = pl.poses()[EYE_TARGET]
    turn = rot(final.r) * rot(release.r).inv()
    # yaw about world up by -omega tau (drag right: the view keeps turning right)
    want = Rotation.from_rotvec([0.0, -omega * TAU, 0.0])
    assert (want.inv() * turn).magnitude() < 1e-9


def test_a_press_stops_the_spin_at_once():
    pl = Pipeline(cfg())
    t_r = fling(pl)
    run_ticks(pl, [t_r + k * 10 * MS for k in range(1, 10)])
    held = pl.poses()[1]
    pl.feed(RelativeMotion(buttons=2, t_ns=t_r + 95 * MS, device_id="other"))
    assert not pl.animating and pl.spin is None
    assert run_ticks(pl, [t_r + k * 10 * MS for k in range(10, 40)]) == {}
    assert pl.poses()[1] == held


def test_controls_and_6dof_stop_it_too():
    for stop in ("select", "mode", "6dof", "stop_spin"):
        pl = Pipeline(cfg())
        t_r = fling(pl)
        if stop == "select":
            pl.select_target(EYE_TARGET)
        elif stop == "mode":
            pl.set_mode("arcball")
        elif stop == "stop_spin":
            pl.stop_spin()
        else:
            pl.feed(MultiAxis(100, 0, 0, 0, 0, 0, t_ns=t_r + MS, device_id="puck"))
        assert pl.spin is None, stop


def test_slow_release_does_not_spin():
    pl = Pipeline(cfg())
    fling(pl, n=40)  # released with motion...
    assert pl.spin is not None
    pl2 = Pipeline(cfg())
    pl2.feed(RelativeMotion(buttons=1, t_ns=0, device_id=DEV))
    for i in range(40):
        pl2.feed(RelativeMotion(7, 3, buttons=1, t_ns=(i + 1) * MS, device_id=DEV))
    # ...but here the hand rests longer than the window before letting go
    t = 40 * MS + WINDOW_NS + 5 * MS
    pl2.feed(RelativeMotion(buttons=0, t_ns=t, device_id=DEV))
    assert pl2.spin is None and not pl2.animating


def test_release_velocity_is_robust_to_one_readings_jitter():
    ref = Pipeline(cfg())
    fling(ref, n=120)
    w0 = ref.spin.speed
    worst = 0.0
    for j in range(1, 119):
        for jitter in (-400_000, 400_000):  # +-0.4 ms on reading j alone
            pl = Pipeline(cfg())
            t = 0
            pl.feed(RelativeMotion(buttons=1, t_ns=t, device_id=DEV))
            for i in range(120):
                t = (i + 1) * MS + (jitter if i == j else 0)
                pl.feed(RelativeMotion(7, 3, buttons=0 if i == 119 else 1, t_ns=t, device_id=DEV))
            worst = max(worst, abs(pl.spin.speed - w0) / w0)
    # only the window's ends enter the estimate: at most jitter / window (0.4 / 50 ms)
    assert worst <= 0.4e-3 / 50e-3 * 1.01
    assert worst > 0.0  # (and an end does move it: the bound is not vacuous)


def test_absolute_drags_fling_too():
    pl = Pipeline(cfg("arcball"))
    for i in range(60):
        pl.feed(AbsolutePosition(400 + 3 * i, 500, 0, 1000, 0, 1000, touching=True,
                                 t_ns=i * MS, device_id="pen"))  # fmt: skip
    pl.feed(AbsolutePosition(583, 500, 0, 1000, 0, 1000, touching=False, t_ns=60 * MS,
                             device_id="pen"))  # fmt: skip
    assert pl.spin is not None


def test_without_inertia_nothing_spins_and_ticks_do_nothing():
    pl = Pipeline(PipelineConfig())
    fling(pl)
    assert pl.spin is None and not pl.animating
    assert pl.feed(Tick(t_ns=10**9)) == []


def test_ticks_record_and_replay_bit_identical():
    """The daemon records ticks like readings: replaying the log gives the same poses."""
    rnd = random.Random(9)
    live = Pipeline(cfg("trackball"))
    log = io.StringIO()
    poses = []
    t = 0
    for _ in range(3):
        t += 10**8
        readings = [RelativeMotion(buttons=1, t_ns=t, device_id=DEV)]
        for i in range(50):
            t += MS + rnd.randint(-200_000, 200_000)
            b = 0 if i == 49 else 1
            readings.append(
                RelativeMotion(rnd.randint(-9, 9), rnd.randint(-9, 9), buttons=b, t_ns=t,
                               device_id=DEV)
            )  # fmt: skip
        for r in readings:
            log.write(encode(r))
            poses += live.feed(r)
        while live.animating and t < 10**10:
            t += 8_333_333 + rnd.randint(0, 2 * MS)
            tick = Tick(t_ns=t, seq=t)
            log.write(encode(tick))
            poses += live.feed(tick)
    assert any(p.t_ns > 0 for p in poses)
    replay = Pipeline(cfg("trackball"))
    again = []
    for line in log.getvalue().splitlines():
        again += replay.feed(decode(line))
    assert [(p.seq, p.t_ns, p.target, p.rbt) for p in again] == [
        (p.seq, p.t_ns, p.target, p.rbt) for p in poses
    ]


def test_tick_log_line_round_trips():
    t = Tick(t_ns=123456789, seq=7)
    assert decode(encode(t)) == t
    assert encode(t) == '{"k":"tick","t":123456789,"s":7}\n'


# ----- 6-DOF: a puck held still reports nothing ------------------------------------


def puck_cfg(**kw) -> PipelineConfig:
    return PipelineConfig(mapping=MappingConfig(rotation_speed=2.0, max_dt_s=0.02), **kw)


@pytest.mark.parametrize("mode", ["arcball", "turntable"])
def test_held_puck_integrates_by_elapsed_time(mode):
    pl = Pipeline(replace_mode(puck_cfg(), mode))
    pl.feed(MultiAxis(0, 0, 0, 0, 0, -175, t_ns=0, device_id="puck"))  # half deflection, yaw
    assert pl.animating
    first = pl.poses()[1]
    t = 0
    for _ in range(100):  # one second of ticks at 100 Hz
        t += 10 * MS
        pl.feed(Tick(t_ns=t))
    held = pl.poses()[1]
    angle = (rot(held.r) * rot(first.r).inv()).magnitude()
    assert abs(angle - 0.5 * 2.0 * 1.0) < 1e-12  # half of 2 rad/s for 1 s
    pl.feed(MultiAxis(t_ns=t + 5 * MS, device_id="puck"))  # let go: a zero reading
    assert not pl.animating
    assert run_ticks(pl, [t + k * 10 * MS for k in range(1, 10)]) == {}
    assert pl.poses()[1] == held


def replace_mode(c: PipelineConfig, mode: str) -> PipelineConfig:
    from dataclasses import replace

    return replace(c, mapping=replace(c.mapping, mode=mode))


def test_held_puck_same_pose_for_any_tick_rate_within_max_dt():
    ref = None
    for step in (MS, 5 * MS, 16 * MS, 20 * MS):
        pl = Pipeline(puck_cfg())
        pl.feed(MultiAxis(30, 0, 0, 200, 0, 0, t_ns=0, device_id="puck"))
        for k in range(1, 480 * MS // step + 1):
            pl.feed(Tick(t_ns=k * step))
        pose = pl.poses()[1]
        if ref is None:
            ref = pose
        assert np.allclose(pose.t, ref.t, atol=1e-12)
        assert (rot(pose.r).inv() * rot(ref.r)).magnitude() < 1e-12


def test_a_reading_older_than_the_last_tick_adds_no_time():
    pl = Pipeline(puck_cfg())
    pl.feed(MultiAxis(0, 0, 0, 200, 0, 0, t_ns=10 * MS, device_id="puck"))
    pl.feed(Tick(t_ns=20 * MS))
    before = pl.poses()[1]
    pl.feed(MultiAxis(0, 0, 0, 200, 0, 0, t_ns=19 * MS, device_id="puck"))  # stamped earlier
    assert pl.poses()[1] == before


def test_lost_puck_stops():
    pl = Pipeline(puck_cfg())
    pl.feed(MultiAxis(0, 0, 0, 200, 0, 0, t_ns=0, device_id="puck"))
    pl.feed(DeviceStatus(Status.LOST, t_ns=MS, device_id="puck"))
    assert not pl.animating


def test_stop_threshold_is_small():
    assert STOP_RAD <= 1e-4


@pytest.mark.parametrize("mode", ["arcball", "trackball"])
def test_feed_batch_flings_as_feed_does_bit_for_bit(mode):
    """The vector path samples its spans' poses for the release velocity: the spins after
    its releases are feed's, pose for pose."""
    from trackballd.controller import RelativeBatch

    rnd = np.random.default_rng(12)
    n = 6 * 900 + 760  # ends 60 readings after a release
    t_ns = np.cumsum(rnd.integers(800_000, 1_200_000, n))
    dx = rnd.integers(-6, 7, n)
    dy = rnd.integers(-6, 7, n)
    buttons = ((np.arange(n) % 900) < 700).astype(np.int64)  # releases mid-motion
    wheel = np.zeros(n, np.int64)
    batch = RelativeBatch(DEV, t_ns, dx, dy, wheel, buttons)
    a, b = Pipeline(cfg(mode)), Pipeline(cfg(mode))
    fed = []
    for i in range(n):
        fed += a.feed(batch.reading(i))
    pb = b.feed_batch(batch)
    got = [(p.seq, p.t_ns, p.rbt) for p in pb.to_poses()]
    assert [(p.seq, p.t_ns, p.rbt) for p in fed] == got
    assert a.spin is not None and b.spin is not None
    assert (a.spin.axis, a.spin.omega, a.spin.t0) == (b.spin.axis, b.spin.omega, b.spin.t0)
    t = int(t_ns[-1])
    for k in range(1, 50):
        pa, pb2 = a.feed(Tick(t_ns=t + k * 7 * MS)), b.feed(Tick(t_ns=t + k * 7 * MS))
        assert [p.rbt for p in pa] == [p.rbt for p in pb2]


def _state_by_properties(pl: Pipeline) -> tuple[object, ...]:
    spin = pl.spin
    return (
        pl.target,
        len(pl.config.objects) + 1,
        pl.mode(),
        pl.pivot,
        0.0 if spin is None else spin.speed,
        pl.animating,
    )


def test_state_key_is_the_public_properties_through_a_spin_and_a_held_puck():
    """The daemon's one-call STATE key against the six public reads it replaces."""
    pl = Pipeline(cfg())
    seen = [pl.state_key()]
    assert pl.state_key() == _state_by_properties(pl)
    t = fling(pl, 1, 2, step=3 * MS)
    assert pl.state_key() == _state_by_properties(pl) and pl.state_key()[5]
    seen.append(pl.state_key())
    pl.navigate("pivot", pivot=(0.0, 1.0, 0.0), t_ns=t)
    pl.select_target(EYE_TARGET)
    pl.set_mode("trackball")
    assert pl.state_key() == _state_by_properties(pl)
    seen.append(pl.state_key())
    assert len(set(seen)) == 3  # each change shows in the key
    puck = Pipeline(replace_mode(puck_cfg(), "arcball"))
    puck.feed(MultiAxis(0, 0, 0, 0, 0, -175, t_ns=0, device_id="puck"))
    assert puck.state_key() == _state_by_properties(puck) and puck.state_key()[5]
    puck.feed(MultiAxis(t_ns=5 * MS, device_id="puck"))
    assert puck.state_key() == _state_by_properties(puck) and not puck.state_key()[5]
