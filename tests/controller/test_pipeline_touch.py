"""Multitouch contacts through the Pipeline: one finger drags the arcball (absolute on the
pad or relative), two fingers pan / pinch / twist, grip changes never jump, buttons act,
a mouse on another device can take turns, and a recording replays bit for bit.

Oracles: scipy's Rotation, a pinhole projection written here (not sphere.py's), the pad ->
window mapping written here, integer pad geometry (Pythagorean twists, integer-ratio
pinches) so that a gesture is exactly pure before it reaches the pipeline.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from trackballd.controller import (
    EYE_TARGET,
    ButtonMap,
    MappingConfig,
    Pipeline,
    PipelineConfig,
    Viewport,
)
from trackballd.devices.readings import (
    AbsolutePosition,
    Contact,
    Contacts,
    RelativeMotion,
    Tick,
)
from trackballd.errors import ConfigError
from trackballd.geometry import Quat, RigTForm

PAD = 100_000  # the pad's logical range, both axes
DEV = "pad"


def rot(q: Quat) -> Rotation:
    return Rotation.from_quat(q.as_xyzw())


class Pad:
    """A touchpad on a clock: `touch({id: (x, y)})` feeds one Contacts reading."""

    def __init__(self, pl: Pipeline, dev: str = DEV) -> None:
        self.pl = pl
        self.dev = dev
        self.t = 0

    def touch(self, fingers: dict[int, tuple[int, int]], buttons: int = 0):
        self.t += 8_000_000
        cs = tuple(
            Contact(slot, tid, int(x), int(y), 0.5)
            for slot, (tid, (x, y)) in enumerate(fingers.items())
        )
        return self.pl.feed(Contacts(cs, 0, PAD, 0, PAD, buttons, t_ns=self.t, device_id=self.dev))


def config(vp: Viewport | None = None, **kw) -> PipelineConfig:
    base = PipelineConfig(
        viewport=vp or Viewport(),
        eye=RigTForm((0.3, -0.2, 6.0), Quat.from_axis_angle((0.3, 1.0, 0.2), 0.3)),
        objects=(
            RigTForm((0.4, -0.3, 0.5), Quat.from_axis_angle((1, 1, 0), 0.5)),
            RigTForm((-1, 0, 0)),
        ),
    )
    return replace(base, **kw)


def window(vp: Viewport, x: float, y: float) -> np.ndarray:
    """Pad units -> window pixels (y up), as docs/controller.md says."""
    return np.array([x / PAD * (vp.width - 1), (1.0 - y / PAD) * (vp.height - 1)])


def focal(vp: Viewport) -> float:
    return (vp.height / 2) / math.tan(math.radians(vp.fovy_deg) / 2)


def project(vp: Viewport, eye: RigTForm, world: np.ndarray) -> np.ndarray:
    """Pinhole projection of a world point to window pixels (independent of sphere.py)."""
    p = np.array(eye.inv().apply_point(tuple(world)))
    f = focal(vp)
    return np.array([p[0] / -p[2] * f + (vp.width - 1) / 2, p[1] / -p[2] * f + (vp.height - 1) / 2])


def unproject(vp: Viewport, eye: RigTForm, px: np.ndarray, depth: float) -> np.ndarray:
    """The world point at eye depth `depth` (< 0) under window pixel `px`."""
    f = focal(vp)
    p = ((px[0] - (vp.width - 1) / 2) * -depth / f, (px[1] - (vp.height - 1) / 2) * -depth / f)
    return np.array(eye.apply_point((p[0], p[1], depth)))


def depth_of(pl: Pipeline, target: int) -> float:
    ref = (0.0, 0.0, 0.0) if target == EYE_TARGET else pl.poses()[target].t
    return pl.poses()[EYE_TARGET].inv().apply_point(ref)[2]


centre = st.tuples(st.integers(30_000, 70_000), st.integers(30_000, 70_000))
offset = st.tuples(st.integers(-1500, 1500), st.integers(-1500, 1500))
targets = st.sampled_from([1, EYE_TARGET])


# ----- two fingers --------------------------------------------------------------------
@given(centre, offset, st.integers(1, 7), st.integers(1, 7), targets)
def test_pure_pinch_changes_only_the_distance_to_the_eye(c, d, a, b, target) -> None:
    """Fingers at c -+ b d, then at c -+ a d: a pinch of exactly a / b about a fixed centroid.
    The target's depth is divided by a / b; nothing else about it changes."""
    assume(math.hypot(*d) > 200 and 0.5 <= a / b <= 2.0)
    pl = Pipeline(config(target=target))
    pad = Pad(pl)
    p0 = pl.poses()
    z0 = depth_of(pl, target)

    def at(k: int) -> dict[int, tuple[int, int]]:
        return {3: (c[0] - k * d[0], c[1] - k * d[1]), 9: (c[0] + k * d[0], c[1] + k * d[1])}

    pad.touch(at(b))
    for k in np.linspace(b, a, 6)[1:-1]:  # on the way, not integer: any path
        pad.touch({i: (round(x), round(y)) for i, (x, y) in at(k).items()})
    (pose,) = pad.touch(at(a))
    assert pose.target == target
    eye0, eye1 = p0[EYE_TARGET], pl.poses()[EYE_TARGET]
    z1 = depth_of(pl, target)
    assert z1 == pytest.approx(z0 * b / a, rel=1e-12)
    moved = pose.rbt
    start = p0[target]
    assert (rot(moved.r) * rot(start.r).inv()).magnitude() < 1e-12  # no turn
    if target == EYE_TARGET:
        # the eye moved along its own view axis only
        step = np.subtract(moved.t, start.t)
        axis = rot(eye0.r).apply([0, 0, 1])
        assert np.linalg.norm(np.cross(step, axis)) < 1e-12
        assert float(step @ axis) == pytest.approx(-(z0 * b / a - z0), rel=1e-12)
    else:
        assert eye1 == eye0
        e0 = eye0.inv().apply_point(start.t)
        e1 = eye0.inv().apply_point(moved.t)
        assert e1[:2] == pytest.approx(e0[:2], abs=1e-12)  # the same place on the screen axis


PYTHAGOREAN = [(3, 4, 5), (5, 12, 13), (8, 15, 17), (7, 24, 25), (20, 21, 29)]


@given(
    centre,
    st.tuples(st.integers(-60, 60), st.integers(-60, 60)),
    st.sampled_from(PYTHAGOREAN),
    st.integers(0, 7),
    targets,
)
def test_pure_twist_changes_only_the_roll_about_the_view_axis(c, d, tri, sym, target) -> None:
    """On a square window (the pad maps onto it isotropically) the finger offset d * h turns
    into the integer offset (p d, q d) / h rotated: a twist by atan2(q, p) with nothing else."""
    p, q, h = tri
    if sym & 1:
        p, q = q, p
    if sym & 2:
        q = -q
    if sym & 4:
        p = -p
    assume(math.hypot(*d) > 10)
    vp = Viewport(width=601, height=601)
    pl = Pipeline(config(vp, target=target))
    pad = Pad(pl)
    start = pl.poses()[target]
    eye0 = pl.poses()[EYE_TARGET]
    dx, dy = d[0] * h, d[1] * h
    # pad y grows down the window: a counter-clockwise turn on the screen is (p, -q) on the pad
    ex, ey = p * d[0] + q * d[1], -q * d[0] + p * d[1]
    pad.touch({1: (c[0] - dx, c[1] - dy), 2: (c[0] + dx, c[1] + dy)})
    (pose,) = pad.touch({1: (c[0] - ex, c[1] - ey), 2: (c[0] + ex, c[1] + ey)})
    theta = math.atan2(q, p)
    # 1e-11 rad: the twist angle comes out of a few dozen roundings of finger offsets up to
    # ~1e5 pad units (a case at 1.05e-12 was seen); a wrong twist is off by far more
    assert pose.rbt.t == pytest.approx(start.t, abs=1e-12)
    if target == EYE_TARGET:
        # ego motion: the eye rolls the other way about its own view axis
        turn = rot(start.r).inv() * rot(pose.rbt.r)
        assert (turn * Rotation.from_rotvec([0, 0, -theta]).inv()).magnitude() < 1e-11
    else:
        axis = rot(eye0.r).apply([0, 0, 1])  # the view axis, towards the viewer, in the world
        turn = rot(pose.rbt.r) * rot(start.r).inv()
        assert (turn * Rotation.from_rotvec(theta * axis).inv()).magnitude() < 1e-11


def test_twist_past_half_a_turn_goes_on_without_a_sign_flip() -> None:
    pl = Pipeline(config(Viewport(width=501, height=501)))
    pad = Pad(pl)
    c, r = 50_000, 10_000
    prev = pl.poses()[1].r
    for k in range(0, 41):
        a = k * 2 * math.pi / 40 * 0.9  # to 0.9 of a full turn, in 40 steps
        dx, dy = round(r * math.cos(a)), round(-r * math.sin(a))
        out = pad.touch({1: (c - dx, c - dy), 2: (c + dx, c + dy)})
        if out:
            q = out[0].rbt.r
            assert float(np.dot(q, prev)) > 0.95  # close, and no jump to -q
            prev = q
    total = rot(prev) * rot(pl.config.objects[0].r).inv()
    assert total.magnitude() == pytest.approx(2 * math.pi - 0.9 * 2 * math.pi, abs=1e-3)


@given(centre, offset, offset, targets)
@settings(max_examples=60)
def test_two_finger_pan_keeps_the_point_under_the_fingers(c, d, move, target) -> None:
    """Both fingers move by the same pad units along a path: the point (of the object; for the
    eye, of the world) at the target's depth under their centroid stays under it, 1e-9 px."""
    assume(math.hypot(*d) > 100)
    vp = Viewport(width=800, height=500)
    pl = Pipeline(config(vp, target=target))
    pad = Pad(pl)
    eye0 = pl.poses()[EYE_TARGET]
    start = pl.poses()[target]
    a0 = (c[0] - d[0], c[1] - d[1])
    b0 = (c[0] + d[0], c[1] + d[1])
    c0 = (window(vp, *a0) + window(vp, *b0)) / 2
    under = unproject(vp, eye0, c0, depth_of(pl, target))
    assert project(vp, eye0, under) == pytest.approx(c0, abs=1e-9)
    local = np.array(start.inv().apply_point(tuple(under)))
    pad.touch({4: a0, 5: b0})
    for k in (1, 2, 3, 4):  # a path of several readings
        mx, my = round(move[0] * k / 4), round(move[1] * k / 4)
        pad.touch({4: (a0[0] + mx, a0[1] + my), 5: (b0[0] + mx, b0[1] + my)})
    a1 = (a0[0] + move[0], a0[1] + move[1])
    b1 = (b0[0] + move[0], b0[1] + move[1])
    c1 = (window(vp, *a1) + window(vp, *b1)) / 2
    eye1 = pl.poses()[EYE_TARGET]
    if target == EYE_TARGET:
        assert np.abs(project(vp, eye1, under) - c1).max() < 1e-9
    else:
        now = np.array(pl.poses()[target].apply_point(tuple(local)))
        assert np.abs(project(vp, eye1, now) - c1).max() < 1e-9
    turn = rot(pl.poses()[target].r) * rot(start.r).inv()
    assert turn.magnitude() < 1e-12


@pytest.mark.parametrize("target", [1, EYE_TARGET])
def test_two_finger_closed_path_returns_exactly(target) -> None:
    """Every pose of a gesture comes from its start: pan, pinch and twist on the way, back
    where the fingers began, the pose is the start pose."""
    rng = np.random.default_rng(3)
    pl = Pipeline(config(target=target))
    pad = Pad(pl)
    start = pl.poses()[target]
    a0, b0 = np.array([35_000, 50_000]), np.array([65_000, 48_000])
    pad.touch({1: tuple(a0), 2: tuple(b0)})
    a, b = a0.copy(), b0.copy()
    far = 0.0
    for _ in range(150):
        a = np.clip(a + rng.integers(-700, 701, 2), 20_000, 45_000)
        b = np.clip(b + rng.integers(-700, 701, 2), 55_000, 80_000)
        for p in pad.touch({1: (int(a[0]), int(a[1])), 2: (int(b[0]), int(b[1]))}):
            far = max(far, (rot(p.rbt.r) * rot(start.r).inv()).magnitude())
    (back,) = pad.touch({1: tuple(a0), 2: tuple(b0)})
    assert far > 0.1
    assert (rot(back.rbt.r) * rot(start.r).inv()).magnitude() < 1e-12
    assert back.rbt.t == pytest.approx(start.t, abs=1e-12)


@given(centre, offset, offset, offset, targets)
@settings(max_examples=80)
def test_zoom_to_cursor_keeps_the_point_under_the_fingers_through_it_all(
    c, d, move_a, move_b, target
) -> None:
    """With zoom_to_cursor, pan + pinch + twist at once act about the point under the
    fingers: the point (of the object; of the world for the eye) at the target's depth under
    the start centroid is under the centroid now, 1e-9 px, whatever the fingers did."""
    assume(math.hypot(*d) > 300)
    vp = Viewport(width=800, height=500)
    pl = Pipeline(config(vp, target=target, zoom_to_cursor=True))
    pad = Pad(pl)
    eye0 = pl.poses()[EYE_TARGET]
    start = pl.poses()[target]
    a0 = (c[0] - d[0], c[1] - d[1])
    b0 = (c[0] + d[0], c[1] + d[1])
    a1 = (a0[0] + move_a[0], a0[1] + move_a[1])
    b1 = (b0[0] + move_b[0], b0[1] + move_b[1])
    assume(math.dist(a1, b1) > 300)
    c0 = (window(vp, *a0) + window(vp, *b0)) / 2
    c1 = (window(vp, *a1) + window(vp, *b1)) / 2
    under = unproject(vp, eye0, c0, depth_of(pl, target))
    local = np.array(start.inv().apply_point(tuple(under)))
    pad.touch({4: a0, 5: b0})
    pad.touch({4: a1, 5: b1})
    eye1 = pl.poses()[EYE_TARGET]
    now = under if target == EYE_TARGET else np.array(pl.poses()[target].apply_point(tuple(local)))
    assert np.abs(project(vp, eye1, now) - c1).max() < 1e-9
    # and the pinch and the twist are the fingers' (scipy: the turn about the view axis)
    w0, w1 = window(vp, *b0) - window(vp, *a0), window(vp, *b1) - window(vp, *a1)
    k = np.linalg.norm(w1) / np.linalg.norm(w0)
    theta = math.atan2(w0[0] * w1[1] - w0[1] * w1[0], float(w0 @ w1))
    if target == EYE_TARGET:
        turn = rot(start.r).inv() * rot(pl.poses()[EYE_TARGET].r)
        assert (turn * Rotation.from_rotvec([0, 0, -theta]).inv()).magnitude() < 1e-12
        z1 = pl.poses()[EYE_TARGET].inv().apply_point(tuple(under))[2]
    else:
        axis = rot(eye0.r).apply([0, 0, 1])
        turn = rot(pl.poses()[target].r) * rot(start.r).inv()
        assert (turn * Rotation.from_rotvec(theta * axis).inv()).magnitude() < 1e-12
        z1 = eye1.inv().apply_point(tuple(now))[2]
    z_start = eye0.inv().apply_point(tuple(under))[2]
    assert z_start < 0 and z1 == pytest.approx(z_start / k, rel=1e-9)


def test_pinch_stops_at_the_near_plane() -> None:
    pl = Pipeline(config())
    pad = Pad(pl)
    pad.touch({1: (49_999, 50_000), 2: (50_001, 50_000)})
    pad.touch({1: (0, 50_000), 2: (PAD, 50_000)})  # 50 000 times as far apart
    assert depth_of(pl, 1) == pytest.approx(-pl.config.viewport.z_near, rel=1e-12)


def test_fingers_on_one_point_hold_the_pose() -> None:
    pl = Pipeline(config())
    pad = Pad(pl)
    pad.touch({1: (40_000, 50_000), 2: (60_000, 50_000)})
    pad.touch({1: (42_000, 50_000), 2: (58_000, 50_000)})
    held = pl.poses()
    assert pad.touch({1: (50_000, 50_000), 2: (50_000, 50_000)}) == []
    assert pl.poses() == held


# ----- one finger ---------------------------------------------------------------------
def sphere_vec(vp: Viewport, pl: Pipeline, px: np.ndarray) -> np.ndarray:
    """The seed's clamp mapping, written again: window pixel -> unit vector on the sphere."""
    cx, cy = project(vp, pl.poses()[EYE_TARGET], np.array(pl.poses()[1].t))
    r = 0.25 * min(vp.width, vp.height)
    ox, oy = (px[0] - cx) / r, (px[1] - cy) / r
    r2 = ox * ox + oy * oy
    if r2 < 1:
        return np.array([ox, oy, math.sqrt(1 - r2)])
    return np.array([ox, oy, 0.0]) / math.sqrt(r2)


@given(st.tuples(st.integers(20_000, 80_000), st.integers(20_000, 80_000)), centre)
def test_one_finger_absolute_is_the_arcball_between_its_points(a, b) -> None:
    vp = Viewport()
    pl = Pipeline(config(vp))
    pad = Pad(pl)
    start = pl.poses()[1]
    v1 = sphere_vec(vp, pl, window(vp, *a))
    v2 = sphere_vec(vp, pl, window(vp, *b))
    assume(-0.99 < float(v1 @ v2) < 1 - 1e-6)
    pad.touch({7: a})
    pad.touch({7: ((a[0] + b[0]) // 2, a[1])})  # by way of somewhere else
    pad.touch({7: b})
    # arcball: twice the angle between the sphere points, about their cross product, in
    # the eye's frame (the quaternion (v1 . v2, v1 x v2) turns by twice their angle)
    arc = Rotation.from_rotvec(
        2
        * math.acos(min(1.0, float(v1 @ v2)))
        * np.cross(v1, v2)
        / np.linalg.norm(np.cross(v1, v2))
    )
    eye = rot(pl.poses()[EYE_TARGET].r)
    expect = eye * arc * eye.inv()
    got = rot(pl.poses()[1].r) * rot(start.r).inv()
    assert (got * expect.inv()).magnitude() < 1e-9


@pytest.mark.parametrize("touch", ["absolute", "relative"])
@pytest.mark.parametrize("mode", ["arcball", "trackball"])
@pytest.mark.parametrize("target", [1, EYE_TARGET])
def test_one_finger_closed_path_returns_exactly(touch, mode, target) -> None:
    """Path independence: every pose of a drag comes from its start pose and start point."""
    rng = np.random.default_rng(11)
    pl = Pipeline(config(target=target, mapping=MappingConfig(mode=mode, touch=touch)))
    pad = Pad(pl)
    start = pl.poses()[target]
    s = np.array([47_000, 52_000])
    pad.touch({2: tuple(s)})
    pos = s.copy()
    moved = 0.0
    for _ in range(200):  # a random walk, within the sphere for the relative cursor
        pos = np.clip(pos + rng.integers(-900, 901, 2), 40_000, 60_000)
        out = pad.touch({2: (int(pos[0]), int(pos[1]))})
        if out:
            moved = max(moved, (rot(out[0].rbt.r) * rot(start.r).inv()).magnitude())
    (back,) = pad.touch({2: tuple(s)})
    assert moved > 0.3  # it did turn on the way
    assert (rot(back.rbt.r) * rot(start.r).inv()).magnitude() < 1e-12
    assert back.rbt.t == pytest.approx(start.t, abs=1e-12)


def test_relative_touch_drags_like_a_trackball_from_the_centre() -> None:
    """The same finger motion anywhere on the pad turns the same way (a drag from the
    sphere's centre); absolute mode turns differently at different places."""
    turns = {}
    for touch in ("relative", "absolute"):
        for x0 in (20_000, 70_000):
            pl = Pipeline(config(mapping=MappingConfig(touch=touch)))
            pad = Pad(pl)
            start = pl.poses()[1]
            pad.touch({1: (x0, 50_000)})
            (p,) = pad.touch({1: (x0 + 5_000, 50_000)})
            turns[touch, x0] = rot(p.rbt.r) * rot(start.r).inv()
    assert (turns["relative", 20_000] * turns["relative", 70_000].inv()).magnitude() < 1e-12
    assert (turns["absolute", 20_000] * turns["absolute", 70_000].inv()).magnitude() > 0.1


def test_relative_touch_goes_on_past_the_rim_without_a_jump() -> None:
    # (Bell's sheet: the clamp mapping's own steep rim would hide a jump in its steps)
    pl = Pipeline(
        config(sphere_mapping="hyperbolic", mapping=MappingConfig(touch="relative", gain=1.5))
    )
    pad = Pad(pl)
    prev = pl.poses()[1].r
    pad.touch({1: (10_000, 50_000)})
    total = 0.0
    for k in range(1, 601):  # ~1 px steps; the sphere's radius is 120 px: rim and on
        (p,) = pad.touch({1: (10_000 + 100 * k, 50_000)})
        step = (rot(p.rbt.r) * rot(prev).inv()).magnitude()
        assert step < 0.03  # 2 x 1.44 px / 120 px at the centre
        total += step
        prev = p.rbt.r
    assert total > math.pi  # more than half a turn: re-anchored at the rim


# ----- grip changes ---------------------------------------------------------------------
grip_ops = st.lists(
    st.one_of(
        st.tuples(st.just("move"), st.integers(-400, 400), st.integers(-400, 400)),
        st.tuples(st.just("down"), st.integers(10_000, 90_000), st.integers(10_000, 90_000)),
        st.tuples(st.just("up"), st.integers(0, 3), st.just(0)),
    ),
    min_size=1,
    max_size=40,
)


@given(grip_ops, targets, st.sampled_from(["absolute", "relative"]))
@settings(max_examples=80)
def test_finger_count_changes_never_jump_the_pose(ops, target, touch) -> None:
    """A finger put down or lifted (the others still) leaves every pose exactly as it was."""
    pl = Pipeline(config(target=target, mapping=MappingConfig(touch=touch)))
    pad = Pad(pl)
    fingers: dict[int, tuple[int, int]] = {}
    next_id = 100
    for op, x, y in ops:
        before = pl.poses()
        if op == "move":
            fingers = {i: (fx + x, fy + y) for i, (fx, fy) in fingers.items()}
            pad.touch(fingers)
            continue
        if op == "down":
            fingers[next_id] = (x, y)
            next_id += 1
        elif fingers:
            del fingers[sorted(fingers)[x % len(fingers)]]
        out = pad.touch(fingers)
        assert out == [] and pl.poses() == before, (op, fingers)


def test_three_fingers_do_nothing() -> None:
    pl = Pipeline(config())
    pad = Pad(pl)
    pad.touch({1: (40_000, 40_000), 2: (60_000, 40_000), 3: (50_000, 60_000)})
    assert pad.touch({1: (45_000, 40_000), 2: (65_000, 41_000), 3: (52_000, 66_000)}) == []
    assert pl.poses() == Pipeline(config()).poses()


# ----- buttons, inertia, undo, other devices ----------------------------------------------
def test_clickpad_buttons_act_as_any_devices() -> None:
    bm = ButtonMap(reset=0b1000)
    pl = Pipeline(config(mapping=MappingConfig(buttons=bm)))
    pad = Pad(pl)
    home = pl.poses()
    pad.touch({1: (50_000, 50_000)})
    pad.touch({1: (55_000, 50_000)})
    assert pl.poses()[1].r != home[1].r
    pad.touch({1: (55_000, 50_000)}, buttons=0b1000)  # press edge: reset
    assert pl.poses() == home
    # the translate button held: one finger translates (the clickpad's right button)
    pad.touch({}, buttons=0)
    pad.touch({1: (50_000, 50_000)}, buttons=0b10)
    (p,) = pad.touch({1: (60_000, 50_000)}, buttons=0b10)
    assert p.rbt.r == home[1].r and p.rbt.t != home[1].t
    eye = pl.poses()[EYE_TARGET]
    step = eye.inv().apply_point(p.rbt.t)[0] - eye.inv().apply_point(home[1].t)[0]
    assert step > 0  # to the right with the finger


def test_lifting_a_flicking_finger_spins_with_inertia() -> None:
    pl = Pipeline(config(inertia=True))
    pad = Pad(pl)
    for k in range(6):
        pad.touch({1: (45_000 + 1_000 * k, 50_000)})
    assert not pl.animating
    pad.touch({})
    assert pl.animating and pl.spin is not None
    before = pl.poses()[1]
    (p,) = pl.feed(Tick(t_ns=pad.t + 50_000_000))
    assert (rot(p.rbt.r) * rot(before.r).inv()).magnitude() > 1e-3
    # a two-finger gesture ends with no spin
    pl2 = Pipeline(config(inertia=True))
    pad2 = Pad(pl2)
    for k in range(6):
        pad2.touch({1: (40_000, 50_000), 2: (60_000, 50_000 + 1_000 * k)})
    pad2.touch({})
    assert not pl2.animating


def test_one_touch_is_one_undo_step() -> None:
    pl = Pipeline(config(mapping=MappingConfig(buttons=ButtonMap(undo=0b100))))
    pad = Pad(pl)
    home = pl.poses()[1]
    pad.touch({1: (50_000, 50_000)})
    pad.touch({1: (54_000, 50_000)})
    pad.touch({1: (54_000, 50_000), 2: (70_000, 50_000)})
    pad.touch({1: (52_000, 50_000), 2: (72_000, 52_000)})
    pad.touch({2: (72_000, 52_000)})
    pad.touch({2: (70_000, 55_000)})
    pad.touch({})
    assert pl.poses()[1] != home
    pad.touch({}, buttons=0b100)
    assert pl.poses()[1] == home


def test_single_touch_emulation_beside_contacts_is_ignored() -> None:
    """The kernel sends ABS_X/Y for the first finger beside the MT slots; once a device
    sent Contacts its AbsolutePosition would fight them (a drag restarted every frame)."""
    pl = Pipeline(config())
    pad = Pad(pl)
    for k in range(5):
        pad.touch({1: (45_000 + 1_000 * k, 50_000)})
        pl.feed(AbsolutePosition(45_000 + 1_000 * k, 50_000, 0, PAD, 0, PAD, 0.5, True,
                                 t_ns=pad.t, device_id=DEV))  # fmt: skip
    alone = Pipeline(config())
    pad2 = Pad(alone)
    for k in range(5):
        pad2.touch({1: (45_000 + 1_000 * k, 50_000)})
    assert pl.poses() == alone.poses()


def test_turntable_two_fingers_never_roll() -> None:
    pl = Pipeline(config(Viewport(width=501, height=501), mapping=MappingConfig(mode="turntable")))
    pad = Pad(pl)
    start = pl.poses()[1]
    pad.touch({1: (40_000, 50_000), 2: (60_000, 50_000)})
    (p,) = pad.touch({1: (50_000, 40_000), 2: (50_000, 60_000)})  # a quarter turn, 2x apart
    assert p.rbt.r == pytest.approx(start.r, abs=1e-12)
    assert depth_of(pl, 1) != pytest.approx(-6.0, abs=0.1)  # it did zoom


def test_touch_mode_is_checked() -> None:
    with pytest.raises(ConfigError, match="touch"):
        Pipeline(PipelineConfig(mapping=MappingConfig(touch="sideways")))  # type: ignore[arg-type]


def mixed_readings(seed: int) -> list:
    """A touchpad (one and two fingers) and a mouse dragging, interleaved by time."""
    rng = random.Random(seed)
    out: list = []
    t = 0
    fingers: dict[int, tuple[int, int]] = {}
    mouse_b = 0
    ids = iter(range(100, 10**6))
    for _ in range(600):
        t += rng.randint(1, 4) * 1_000_000
        if rng.random() < 0.5:
            r = rng.random()
            if r < 0.08 and len(fingers) < 2:
                # a second finger well away from the first: a pinch step stays small
                x, y = next(iter(fingers.values()), (rng.randint(30_000, 70_000), 50_000))
                new = (x + 25_000 if x < 50_000 else x - 25_000, y) if fingers else (x, y)
                fingers[next(ids)] = new
            elif r < 0.14 and fingers:
                del fingers[rng.choice(sorted(fingers))]
            else:
                fingers = {
                    i: (x + rng.randint(-100, 100), y + rng.randint(-100, 100))
                    for i, (x, y) in fingers.items()
                }
            cs = tuple(Contact(s, i, x, y) for s, (i, (x, y)) in enumerate(fingers.items()))
            out.append(Contacts(cs, 0, PAD, 0, PAD, t_ns=t, device_id=DEV))
        else:
            if rng.random() < 0.05:
                mouse_b = 1 - mouse_b
            for _ in range(rng.randint(1, 30)):  # runs long enough for the batch path
                t += 1000
                out.append(
                    RelativeMotion(
                        rng.randint(-3, 3), rng.randint(-3, 3), 0, 0, mouse_b, t_ns=t,
                        device_id="mouse",
                    )
                )  # fmt: skip
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_touch_and_a_mouse_take_turns_without_jumps(seed) -> None:
    """Each reading moves the target a little: neither device's gesture carries on from a
    pose the other has since moved."""
    pl = Pipeline(config())
    prev = pl.poses()[1]
    by: dict[str, int] = {}
    for r in mixed_readings(seed):
        for p in pl.feed(r):
            step = (rot(p.rbt.r) * rot(prev.r).inv()).magnitude()
            assert step < 0.1, r
            assert math.dist(p.rbt.t, prev.t) < 0.1, r
            prev = p.rbt
            by[p.device_id] = by.get(p.device_id, 0) + 1
    assert by["pad"] > 50 and by["mouse"] > 50  # both moved it, in turns
    start = pl.config.objects[0]
    assert (rot(prev.r) * rot(start.r).inv()).magnitude() > 0.2


@pytest.mark.parametrize("seed", [1, 2])
def test_record_and_replay_with_contacts_is_bit_for_bit(tmp_path, seed) -> None:
    from trackballd.cli.main import main
    from trackballd.devices.formats.logfile import iter_log
    from trackballd.devices.formats.replay import open_recording
    from trackballd.record import Recorder, RecordingPipeline
    from trackballd.record.replayer import compare_poses, replay_to_columns

    from ..record.helpers import recorded_poses

    cfg = config(inertia=True)
    log = tmp_path / "touch.jsonl"
    with Recorder(log, cfg, autoflush=False) as rec:
        rp = RecordingPipeline(Pipeline(cfg), rec)
        n = 0
        for r in mixed_readings(seed):
            n += len(rp.feed(r))
    assert n > 100
    with open(log) as f:
        _, recs = iter_log(f, str(log))
        kinds = {type(r).__name__ for _, r in recs}
    assert {"Contacts", "RelativeMotion", "PoseRecord"} <= kinds
    for engine, kw in (("feed", {}), ("auto", {"min_batch": 2})):
        cols, st = replay_to_columns(open_recording(log), cfg, engine=engine, **kw)
        assert compare_poses(cols, recorded_poses(log))[0] == 0, engine
        if engine == "auto":
            assert st.batched > 0  # the mouse's runs went through the batch path
    assert main(["-q", "replay", str(log), "--check", "--speed", "max"]) == 0
