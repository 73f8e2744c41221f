"""Turntable mode: the horizon stays level, pitch stays within its limits, yaw commutes.

Oracles: the invariants themselves (eye x axis perpendicular to world up; an object's up
axis seen from the eye in the view's vertical plane) measured on the output poses, and
scipy's Rotation for the closed form of a pure yaw.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trackballd.controller import EYE_TARGET, MappingConfig, Pipeline, PipelineConfig, Viewport
from trackballd.controller.nav import up_basis
from trackballd.devices.readings import AbsolutePosition, MultiAxis, RelativeMotion
from trackballd.geometry import Quat, RigTForm

DEV = "m"
LEVEL_EYE = RigTForm((0.3, 0.5, 6.0), Quat.from_axis_angle((0, 1, 0), 0.4))


def rot(q: Quat) -> Rotation:
    return Rotation.from_quat(q.as_xyzw())


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def config(target: int, up=(0.0, 1.0, 0.0), limits=(-89.0, 89.0), **kw) -> PipelineConfig:
    b = up_basis(up)
    # a level eye for this up axis: the default eye's yaw, turned into the up frame
    eye = RigTForm(LEVEL_EYE.t, (b * LEVEL_EYE.r).normalized())
    return PipelineConfig(
        eye=eye,
        objects=(RigTForm((0.4, -0.3, 0.2)), RigTForm((-1.0, 0.0, 0.0))),  # up: u, level
        target=target,
        up_axis=up,
        pitch_limits_deg=limits,
        mapping=MappingConfig(mode="turntable", rotation_speed=40.0),
        **kw,
    )


def invariants(pl: Pipeline, target: int, up) -> tuple[float, float]:
    """(level error, pitch in radians) of the target's pose."""
    u = unit(up)
    poses = pl.poses()
    e = poses[EYE_TARGET]
    if target == EYE_TARGET:
        x = np.array(e.r.apply((1.0, 0.0, 0.0)))
        f = np.array(e.r.apply((0.0, 0.0, -1.0)))
        return abs(float(x @ u)), math.asin(max(-1.0, min(1.0, float(f @ u))))
    # the object's own up axis (B y in its coordinates = u), seen from the eye
    ue = e.r.inv().apply(poses[target].r.apply(tuple(u)))
    # pitch theta: the up axis tilted towards the viewer, (0, cos theta, sin theta)
    return abs(ue[0]), math.asin(max(-1.0, min(1.0, ue[2])))


def random_moves(pl: Pipeline, rnd: random.Random, n: int):
    """Relative drags with random motion, a release and press now and then, some absolute
    and 6-DOF readings in between: every device kind."""
    t = 0
    for _ in range(n):
        t += 1_000_000
        k = rnd.random()
        if k < 0.9:
            b = 0 if rnd.random() < 0.01 else 1
            yield RelativeMotion(
                rnd.randint(-60, 60), rnd.randint(-60, 60), buttons=b, t_ns=t, device_id=DEV
            )
        elif k < 0.95:
            yield AbsolutePosition(
                rnd.randint(0, 1000), rnd.randint(0, 1000), 0, 1000, 0, 1000,
                touching=rnd.random() < 0.9, t_ns=t, device_id="pen",
            )  # fmt: skip
        else:
            v = [rnd.randint(-350, 350) for _ in range(6)]
            yield MultiAxis(*v, t_ns=t, device_id="puck")


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
def test_level_and_pitch_limits_over_1e5_random_moves(target):
    up = (0.0, 1.0, 0.0)
    lo, hi = math.radians(-60.0), math.radians(75.0)
    pl = Pipeline(config(target, up, limits=(-60.0, 75.0)))
    rnd = random.Random(16 + target)
    worst = 0.0
    pitches = []
    for r in random_moves(pl, rnd, 100_000):
        if pl.feed(r):
            err, pitch = invariants(pl, target, up)
            worst = max(worst, err)
            pitches.append(pitch)
    assert worst < 1e-12
    assert min(pitches) >= lo - 1e-12 and max(pitches) <= hi + 1e-12
    # the limits are reached (so the clamp, not luck, kept the pitch in)
    assert min(pitches) < lo + 1e-6 and max(pitches) > hi - 1e-6


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
def test_configurable_up_axis(target):
    up = tuple(unit((0.3, -0.2, 1.0)))  # z-up-ish world
    pl = Pipeline(config(target, up))
    rnd = random.Random(7)
    worst = 0.0
    for r in random_moves(pl, rnd, 20_000):
        if pl.feed(r):
            worst = max(worst, invariants(pl, target, up)[0])
    assert worst < 1e-12


def drag(pl: Pipeline, moves, t0: int) -> int:
    t = t0
    pl.feed(RelativeMotion(buttons=1, t_ns=t, device_id=DEV))
    for dx, dy in moves:
        t += 1_000_000
        pl.feed(RelativeMotion(dx, dy, buttons=1, t_ns=t, device_id=DEV))
    t += 1_000_000
    pl.feed(RelativeMotion(buttons=0, t_ns=t, device_id=DEV))
    return t


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
def test_yaw_commutes_with_yaw(target):
    cfg = config(target)
    a, b = [(13, 0)] * 7, [(-5, 0)] * 11 + [(40, 0)] * 3
    p1, p2, p3 = Pipeline(cfg), Pipeline(cfg), Pipeline(cfg)
    drag(p1, b, drag(p1, a, 0) + 10**9)
    drag(p2, a, drag(p2, b, 0) + 10**9)
    drag(p3, a + b, 0)
    q1, q2, q3 = (p.poses()[target] for p in (p1, p2, p3))
    for q in (q2, q3):
        assert np.allclose(q1.t, q.t, atol=1e-12)
        assert (rot(q1.r).inv() * rot(q.r)).magnitude() < 1e-12


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
def test_pure_yaw_is_a_turn_about_up_scipy(target):
    up = tuple(unit((0.1, 1.0, 0.3)))
    cfg = config(target, up)
    pl = Pipeline(cfg)
    before = pl.poses()
    r_px = pl.manipulator.sphere_radius_px
    drag(pl, [(10, 0)] * 9, 0)
    after = pl.poses()[target]
    eye_r = rot(before[EYE_TARGET].r)
    if target == EYE_TARGET:
        # drag right: the view turns right, a negative turn about the world's up
        want = Rotation.from_rotvec(-np.array(up) * 90 / r_px) * eye_r
    else:
        # drag right: the object turns about its own up axis, its front to the right
        o = rot(before[target].r)
        want = o * Rotation.from_rotvec(np.array(up) * 90 / r_px)
    assert (want.inv() * rot(after.r)).magnitude() < 1e-12
    assert np.allclose(after.t, before[target].t, atol=0)  # about its own origin


def test_pitch_stops_at_the_limit_and_comes_back_at_once():
    pl = Pipeline(config(EYE_TARGET, limits=(-30.0, 30.0)))
    t = drag(pl, [(0, -200)] * 10, 0)  # far past the upper limit (HID +y is down)
    assert math.isclose(invariants(pl, EYE_TARGET, (0, 1, 0))[1], math.radians(30.0), abs_tol=1e-12)
    r = pl.manipulator.sphere_radius_px
    drag(pl, [(0, 10)], t + 10**9)  # back down: no dead zone from the overshoot
    want = math.radians(30.0) - 10 / r
    assert math.isclose(invariants(pl, EYE_TARGET, (0, 1, 0))[1], want, abs_tol=1e-12)


def test_every_device_kind_moves_in_turntable():
    cfg = config(1)
    for reading in (
        RelativeMotion(25, 5, buttons=1, t_ns=2, device_id=DEV),
        AbsolutePosition(700, 300, 0, 1000, 0, 1000, touching=True, t_ns=2, device_id=DEV),
        MultiAxis(0, 0, 0, 100, 100, 100, t_ns=2, device_id=DEV),
    ):
        pl = Pipeline(cfg)
        start = pl.poses()[1]
        if not isinstance(reading, MultiAxis):
            first = (
                RelativeMotion(buttons=1, t_ns=1, device_id=DEV)
                if isinstance(reading, RelativeMotion)
                else AbsolutePosition(500, 500, 0, 1000, 0, 1000, touching=True, t_ns=1,
                                      device_id=DEV)
            )  # fmt: skip
            pl.feed(first)
        assert pl.feed(reading), reading
        moved = pl.poses()[1]
        assert rot(moved.r.inv() * start.r).magnitude() > 1e-3
        assert invariants(pl, 1, (0, 1, 0))[0] < 1e-12


def test_6dof_roll_does_not_roll_the_horizon():
    pl = Pipeline(config(EYE_TARGET))
    start = pl.poses()[EYE_TARGET]
    pl.feed(MultiAxis(0, 0, 0, 0, 350, 0, t_ns=1, device_id="puck"))  # HID ry: roll on screen
    assert pl.poses()[EYE_TARGET] == start  # turntable has no roll: nothing turns
    pl.feed(MultiAxis(0, 0, 0, 200, 350, 0, t_ns=2, device_id="puck"))  # pitch and roll
    assert pl.poses()[EYE_TARGET] != start
    assert invariants(pl, EYE_TARGET, (0, 1, 0))[0] < 1e-15


def test_viewport_size_does_not_matter_for_the_invariants():
    pl = Pipeline(config(1, viewport=Viewport(300, 900)))
    rnd = random.Random(3)
    for r in random_moves(pl, rnd, 3000):
        pl.feed(r)
    assert invariants(pl, 1, (0, 1, 0))[0] < 1e-12


def test_a_pitch_outside_the_limits_moves_back_in_but_not_further_out():
    from trackballd.controller.nav import clamp_pitch

    pl = Pipeline(config(EYE_TARGET, limits=(-30.0, 30.0)))
    pl.snap("top")  # straight down: a pitch of -90, outside the limits
    t = drag(pl, [(0, 5)], 0)  # HID +y: the view turns further down: not allowed
    assert math.isclose(invariants(pl, EYE_TARGET, (0, 1, 0))[1], -math.pi / 2, abs_tol=1e-7)
    r = pl.manipulator.sphere_radius_px
    drag(pl, [(0, -10)], t + 1)  # up, back towards the limits: moves at once
    got = invariants(pl, EYE_TARGET, (0, 1, 0))[1]
    assert math.isclose(got, -math.pi / 2 + 10 / r, abs_tol=1e-7)
    # the inline clamp of the per-reading path is clamp_pitch's
    lo, hi = -0.5, 0.5
    for theta in (-1.0, -0.5, 0.0, 0.5, 1.0):
        for delta in (-2.0, -0.3, 0.0, 0.3, 2.0):
            pl2 = Pipeline(config(1, limits=(math.degrees(lo), math.degrees(hi))))
            man = pl2.manipulator
            man.begin_drag(0, 0, mode="turntable")
            d = man._drag
            d.theta = theta
            man._turn(d, 0.0, -delta / d.inv_r)
            assert d.theta == clamp_pitch(theta, delta, man.pitch_limits[0], man.pitch_limits[1])


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
@pytest.mark.parametrize("up", [(0.0, 1.0, 0.0), (0.3, -0.2, 1.0)])
@pytest.mark.parametrize("inertia", [False, True])
def test_feed_batch_is_feed_bit_for_bit(target, up, inertia):
    """The vector path's turntable spans: the same poses as feed, to the last bit, and the
    same state after (a spin, the pitch at a limit, the next drag)."""
    from dataclasses import replace

    from trackballd.controller import RelativeBatch
    from trackballd.devices.readings import Tick

    cfg = replace(config(target, tuple(unit(up)), limits=(-40.0, 50.0)), inertia=inertia)
    rnd = np.random.default_rng(8)
    n = 5 * 700 + 640  # ends 40 readings after a release
    t_ns = np.cumsum(rnd.integers(800_000, 1_200_000, n))
    dx = rnd.integers(-9, 10, n) * (rnd.random(n) < 0.8)
    dy = rnd.integers(-30, 31, n) * (rnd.random(n) < 0.8)  # reaches the pitch limits
    buttons = ((np.arange(n) % 700) < 600).astype(np.int64)
    batch = RelativeBatch(DEV, t_ns, dx, dy, np.zeros(n, np.int64), buttons)
    a, b = Pipeline(cfg), Pipeline(cfg)
    fed = []
    for i in range(n):
        fed += a.feed(batch.reading(i))
    got = b.feed_batch(batch).to_poses()
    assert [(p.seq, p.t_ns, p.target, p.rbt) for p in fed] == [
        (p.seq, p.t_ns, p.target, p.rbt) for p in got
    ]
    assert a.poses() == b.poses()
    assert (a.spin is not None) == inertia == (b.spin is not None)
    t = int(t_ns[-1])
    for k in range(1, 20):
        assert [p.rbt for p in a.feed(Tick(t_ns=t + k * 9_000_000))] == [
            p.rbt for p in b.feed(Tick(t_ns=t + k * 9_000_000))
        ]
