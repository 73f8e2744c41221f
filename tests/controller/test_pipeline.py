"""The pipeline: readings in the HID convention -> poses, per device kind.

Oracles: scipy's Rotation, closed-form geometry (asin of offsets over the
radius, arc length over the ball radius), and the real projection.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trackballd.controller import (
    EYE_TARGET,
    ButtonMap,
    MappingConfig,
    Pipeline,
    PipelineConfig,
    Pose,
    Viewport,
    screen_space_coord,
)
from trackballd.devices.readings import (
    AbsolutePosition,
    DeviceStatus,
    MultiAxis,
    RelativeMotion,
    Status,
)
from trackballd.errors import ConfigError
from trackballd.geometry import Quat, RigTForm, make_projection

DEV = "mouse"


class Clock:
    def __init__(self) -> None:
        self.t = 0

    def __call__(self, step_ns: int = 1_000_000) -> int:
        self.t += step_ns
        return self.t


def rel(clock, dx=0, dy=0, buttons=1, wheel=0, dev=DEV, step_ns=1_000_000):
    return RelativeMotion(
        dx=dx, dy=dy, wheel=wheel, buttons=buttons, t_ns=clock(step_ns), device_id=dev
    )


def rot(q: Quat) -> Rotation:
    return Rotation.from_quat(q.as_xyzw())


def turn(a: RigTForm, b: RigTForm) -> Rotation:
    """The world rotation taking pose b's orientation to pose a's."""
    return rot(a.r) * rot(b.r).inv()


def feed_all(pl: Pipeline, readings) -> list[Pose]:
    out: list[Pose] = []
    for r in readings:
        out.extend(pl.feed(r))
    return out


def scene_config(**kw) -> PipelineConfig:
    base = PipelineConfig(
        eye=RigTForm((0.2, 0.1, 5.0), Quat.from_axis_angle((0.3, 1.0, 0.0), 0.25)),
        objects=(
            RigTForm((0.3, -0.2, 0.0), Quat.from_axis_angle((1, 1, 0), 0.5)),
            RigTForm((-1, 0, 0)),
        ),
    )
    return replace(base, **kw)


# ----- relative devices -----------------------------------------------------
def test_relative_drag_is_arcball_from_the_centre_with_hid_y_down():
    pl = Pipeline(scene_config(mapping=MappingConfig(gain=1.5)))
    c = Clock()
    start = pl.poses()[1]
    r = pl.sphere()[2]
    assert r == 0.25 * 480
    eye = rot(pl.poses()[EYE_TARGET].r)
    pl.feed(rel(c, buttons=1))  # press: drag starts, virtual cursor at the centre
    (p,) = pl.feed(rel(c, dx=20, dy=0))
    expect = Rotation.from_rotvec(eye.apply((0, 2 * math.asin(30 / r), 0)))  # about screen up
    assert (turn(p.rbt, start) * expect.inv()).magnitude() < 1e-12
    # +y is toward the user, down the screen: the front tips down, about screen x
    (p,) = pl.feed(rel(c, dx=-20, dy=30))
    expect = Rotation.from_rotvec(eye.apply((2 * math.asin(45 / r), 0, 0)))
    assert (turn(p.rbt, start) * expect.inv()).magnitude() < 1e-12
    assert p.target == 1 and p.device_id == DEV and p.t_ns == c.t


def test_trackball_mode_is_half_the_arcball():
    for mode, factor in (("arcball", 2.0), ("trackball", 1.0)):
        pl = Pipeline(PipelineConfig(mapping=MappingConfig(mode=mode)))
        c = Clock()
        start = pl.poses()[1]
        r = pl.sphere()[2]
        pl.feed(rel(c))
        (p,) = pl.feed(rel(c, dx=50))
        assert turn(p.rbt, start).magnitude() == pytest.approx(
            factor * math.asin(50 / r), abs=1e-12
        )


def test_closed_loop_of_counts_returns_exactly():
    rng = np.random.default_rng(5)
    for mode in ("arcball", "trackball"):
        pl = Pipeline(scene_config(mapping=MappingConfig(mode=mode, gain=0.7)))
        c = Clock()
        start = pl.poses()[1]
        pl.feed(rel(c))
        steps = rng.integers(-6, 7, size=(300, 2))
        pos = np.cumsum(steps, axis=0)
        assert np.abs(pos).max() * 0.7 * math.sqrt(2) < pl.sphere()[2]  # stays inside
        for dx, dy in steps:
            pl.feed(rel(c, int(dx), int(dy)))
        back = -pos[-1]
        (p,) = pl.feed(rel(c, int(back[0]), int(back[1])))
        assert turn(p.rbt, start).magnitude() < 1e-12


def roll_along_x(pl: Pipeline, total: int, step: int, clock: Clock) -> list[Pose]:
    out = pl.feed(rel(clock, buttons=1))
    left = total
    while left > 0:
        k = min(step, left)
        out += pl.feed(rel(clock, dx=k))
        left -= k
    return out


@pytest.mark.parametrize("mapping", ["clamp", "hyperbolic"])
def test_reanchoring_keeps_rotating_about_the_same_axis(mapping):
    # From the centre straight to the right: each radius of travel is one half
    # turn (2 x 90 degrees) about screen up, then the drag re-anchors at the centre.
    pl = Pipeline(PipelineConfig(sphere_mapping=mapping))
    c = Clock()
    r = pl.sphere()[2]
    out = roll_along_x(pl, 1000, 1, c)
    angles = []
    for i, p in enumerate(out, start=1):
        rv = rot(p.rbt.r).as_rotvec()
        assert abs(rv[0]) < 1e-9 and abs(rv[2]) < 1e-9  # about y only
        d = float(i)
        if mapping == "clamp":
            n, f = divmod(d, r)
            expect = n * math.pi + 2 * math.asin(f / r)
            assert (rot(p.rbt.r) * Rotation.from_rotvec((0, expect, 0)).inv()).magnitude() < 1e-9
        angles.append(rv[1])
    assert len(out) == 1000


def test_reanchoring_is_continuous():
    """No jump: the largest change between readings shrinks with the step, and the
    pose depends on the cursor's path, not on how it is cut into readings."""
    r = Pipeline().sphere()[2]
    jumps = {}
    for step in (8, 1):
        pl = Pipeline(PipelineConfig(mapping=MappingConfig(gain=0.125)))
        c = Clock()
        out = roll_along_x(pl, int(5 * r / 0.125), step, c)
        rs = [rot(p.rbt.r) for p in out]
        jumps[step] = max((a * b.inv()).magnitude() for a, b in itertools.pairwise(rs))
    # the largest step is the last one before the rim, where the sphere is vertical:
    # 2 (pi/2 - asin(1 - h / r)) ~ 2 sqrt(2 h / r); it vanishes with h
    for step, jump in jumps.items():
        h = step * 0.125
        assert jump <= 2 * (math.pi / 2 - math.asin(1 - h / r)) * (1 + 1e-9)
    assert jumps[1] < jumps[8] / 2
    # the same straight path cut three ways ends in the same pose
    ends = []
    for step in (1, 7, 64, 333):
        pl = Pipeline(PipelineConfig(mapping=MappingConfig(gain=0.37)))
        c = Clock()
        pl.feed(rel(c))
        total = 3000
        while total:
            k = min(step, total)
            pl.feed(rel(c, dx=2 * k, dy=-k))
            total -= k
        ends.append(pl.poses()[1])
    for e in ends[1:]:
        assert (rot(e.r) * rot(ends[0].r).inv()).magnitude() < 1e-12


def test_a_jump_across_several_radii_in_one_reading():
    pl = Pipeline()
    c = Clock()
    r = pl.sphere()[2]
    pl.feed(rel(c))
    (p,) = pl.feed(rel(c, dx=int(3.5 * r)))
    assert (
        rot(p.rbt.r) * Rotation.from_rotvec((0, 3 * math.pi + 2 * math.asin(0.5), 0)).inv()
    ).magnitude() < 1e-12


def test_rolling_mode_one_circumference_is_one_turn():
    cpi = 1000.0
    diam = 101.6 / math.pi  # circumference 101.6 mm = 4 in = 4000 counts
    pl = Pipeline(
        PipelineConfig(
            mapping=MappingConfig(mode="rolling", counts_per_inch=cpi, ball_diameter_mm=diam)
        )
    )
    c = Clock()
    pl.feed(rel(c))
    angle_of = []
    sent = 0
    for k in itertools.cycle((7, 3, 11)):
        k = min(k, 4000 - sent)
        (p,) = pl.feed(rel(c, dx=k))
        sent += k
        if sent in (1000, 2000):
            angle_of.append((sent, rot(p.rbt.r)))
        if sent == 4000:
            break
    assert rot(p.rbt.r).magnitude() < 1e-12  # 360 degrees
    for counts, r in angle_of:
        expect = Rotation.from_rotvec((0, 2 * math.pi * counts / 4000, 0))  # front rolls right
        assert (r * expect.inv()).magnitude() < 1e-12


def test_rolling_mode_is_calibrated_by_the_profile_and_ignores_gain():
    cpi, diam = 800.0, 34.0
    counts = 500
    expect = counts / cpi * 25.4 / (diam / 2)
    for gain in (1.0, 3.0):
        pl = Pipeline(
            PipelineConfig(
                mapping=MappingConfig(
                    mode="rolling", counts_per_inch=cpi, ball_diameter_mm=diam, gain=gain
                )
            )
        )
        c = Clock()
        pl.feed(rel(c))
        for _ in range(counts // 5):
            (p,) = pl.feed(rel(c, dy=5))  # toward the user: the front rolls down, about x
        assert (rot(p.rbt.r) * Rotation.from_rotvec((expect, 0, 0)).inv()).magnitude() < 1e-12


def test_translation_drag_follows_the_pointer():
    cfg = scene_config(mapping=MappingConfig(gain=1.25))
    pl = Pipeline(cfg)
    vp = cfg.viewport
    proj = make_projection(vp.fovy_deg, vp.width / vp.height, vp.z_near, vp.z_far)

    def screen(p):
        eye = pl.poses()[EYE_TARGET]
        return np.array(
            screen_space_coord(
                eye.inv().apply_point(p), proj, vp.z_near, vp.fovy_deg, vp.width, vp.height
            )
        )

    c = Clock()
    before = screen(pl.poses()[1].t)
    pl.feed(rel(c, buttons=2))  # right button: translate
    total = np.zeros(2)
    for dx, dy in [(10, 0), (3, -8), (-20, 15), (40, 40)]:
        (p,) = pl.feed(rel(c, dx, dy, buttons=2))
        total += (dx, dy)
        moved = screen(p.rbt.t) - before
        assert moved == pytest.approx((1.25 * total[0], -1.25 * total[1]), abs=1e-9)


def test_wheel_and_zoom_drag_move_along_the_view_axis():
    pl = Pipeline(scene_config(mapping=MappingConfig(wheel_step=0.25)))
    c = Clock()
    view_z = rot(pl.poses()[EYE_TARGET].r).apply((0, 0, 1))
    o0 = pl.poses()[1]
    (p,) = pl.feed(rel(c, wheel=2, buttons=0))
    assert np.subtract(p.rbt.t, o0.t) == pytest.approx(0.5 * view_z)
    # middle drag: pointer up (HID dy < 0) pushes the object away
    pl.feed(rel(c, buttons=4))
    (p2,) = pl.feed(rel(c, dy=-30, buttons=4))
    d = np.subtract(p2.rbt.t, p.rbt.t)
    assert np.cross(d, view_z) == pytest.approx((0, 0, 0), abs=1e-12)
    assert d @ view_z < 0
    # wheel during a rotate drag shifts it without disturbing the rotation
    pl.feed(rel(c, buttons=0))
    pl.feed(rel(c, buttons=1))
    (a,) = pl.feed(rel(c, dx=30))
    (b,) = pl.feed(rel(c, wheel=-1))
    (e,) = pl.feed(rel(c, dx=-30))
    assert np.subtract(b.rbt.t, a.rbt.t) == pytest.approx(-0.25 * view_z)
    assert turn(e.rbt, p2.rbt).magnitude() < 1e-12  # back at the drag's start orientation


def test_always_drag_rotates_without_a_button():
    pl = Pipeline(PipelineConfig(mapping=MappingConfig(always_drag=True)))
    c = Clock()
    (p,) = pl.feed(rel(c, dx=10, buttons=0))
    assert rot(p.rbt.r).magnitude() > 0
    plain = Pipeline()
    assert plain.feed(rel(Clock(), dx=10, buttons=0)) == []


def test_swap_and_invert():
    r = Pipeline().sphere()[2]
    for kw, axis in (
        (dict(invert_x=True), (0, -1, 0)),
        (dict(swap_xy=True), (1, 0, 0)),  # raw dx acts as dy (down): about +x
        (dict(swap_xy=True, invert_y=True), (-1, 0, 0)),
    ):
        pl = Pipeline(PipelineConfig(mapping=MappingConfig(**kw)))
        c = Clock()
        pl.feed(rel(c))
        (p,) = pl.feed(rel(c, dx=30))
        expect = Rotation.from_rotvec(np.multiply(axis, 2 * math.asin(30 / r)))
        assert (rot(p.rbt.r) * expect.inv()).magnitude() < 1e-12, kw


# ----- buttons --------------------------------------------------------------
def test_button_actions_on_press_edges():
    bm = ButtonMap(rotate=1, translate=2, zoom=4, next_target=8, reset=16, toggle_mode=32)
    cfg = scene_config(mapping=MappingConfig(buttons=bm))
    pl = Pipeline(cfg)
    c = Clock()
    assert pl.target == 1
    pl.feed(rel(c, buttons=8))
    assert pl.target == 2
    pl.feed(rel(c, buttons=8))  # held: no new edge
    assert pl.target == 2
    pl.feed(rel(c, buttons=0))
    pl.feed(rel(c, buttons=8))
    assert pl.target == EYE_TARGET
    pl.feed(rel(c, buttons=0))
    pl.feed(rel(c, buttons=8))
    assert pl.target == 1
    modes = []
    for _ in range(3):
        pl.feed(rel(c, buttons=0))
        pl.feed(rel(c, buttons=32))
        modes.append(pl.mode(DEV))
    assert modes == ["trackball", "rolling", "arcball"]
    assert pl.mode() == "arcball"  # the default mapping is untouched
    # move things, then reset: every target comes back, all are reported
    pl.feed(rel(c, buttons=1))
    pl.feed(rel(c, dx=30, buttons=1))
    pl.feed(rel(c, buttons=0))
    out = pl.feed(rel(c, buttons=16))
    assert sorted(p.target for p in out) == [0, 1, 2]
    assert pl.poses() == {0: cfg.eye, 1: cfg.objects[0], 2: cfg.objects[1]}


def test_a_turntable_button_selects_turntable_and_the_toggle_leaves_it():
    bm = ButtonMap(turntable=64, toggle_mode=32)
    level = PipelineConfig(  # a level eye and object: turntable keeps them level
        eye=RigTForm((0.2, 0.1, 5.0), Quat.from_axis_angle((0.0, 1.0, 0.0), 0.25)),
        objects=(RigTForm((0.3, -0.2, 0.0)),),
        mapping=MappingConfig(buttons=bm, always_drag=True),
    )
    pl = Pipeline(level)
    c = Clock()
    pl.feed(rel(c, buttons=64))
    assert pl.mode(DEV) == "turntable"
    pl.feed(rel(c, buttons=0))
    pl.feed(rel(c, buttons=64))  # pressed again: stays (a selection, not a toggle)
    assert pl.mode(DEV) == "turntable"
    for _ in range(20):
        pl.feed(rel(c, dx=7, dy=-5, buttons=0))
    poses = pl.poses()
    assert poses[1].r != level.objects[0].r
    # the object's up axis seen from the eye stays in the view's vertical plane; an
    # arcball drag of the same motion leaves it (the check can fail)
    up_in_eye = rot(poses[EYE_TARGET].r).inv().apply(rot(poses[1].r).apply([0.0, 1.0, 0.0]))
    assert abs(up_in_eye[0]) < 1e-12
    pl.feed(rel(c, buttons=32))
    assert pl.mode(DEV) == "arcball"  # the toggle's cycle, unchanged, from turntable
    for _ in range(20):
        pl.feed(rel(c, dx=7, dy=-5, buttons=0))
    poses = pl.poses()
    up_in_eye = rot(poses[EYE_TARGET].r).inv().apply(rot(poses[1].r).apply([0.0, 1.0, 0.0]))
    assert abs(up_in_eye[0]) > 1e-3
    assert pl.mode() == "arcball"


def test_constrain_button_limits_rotation_to_the_axis():
    bm = ButtonMap(constrain=8)
    pl = Pipeline(scene_config(mapping=MappingConfig(buttons=bm, constraint_axis="body_y")))
    c = Clock()
    o0 = pl.poses()[1]
    axis = rot(o0.r).apply((0, 1, 0))
    pl.feed(rel(c, buttons=1 | 8))
    for dx, dy in [(20, 5), (5, 30), (-12, 7)]:
        (p,) = pl.feed(rel(c, dx, dy, buttons=1 | 8))
    tr = turn(p.rbt, o0)
    assert tr.magnitude() > 1e-3
    assert tr.apply(axis) == pytest.approx(axis, abs=1e-12)
    # releasing the constrain button mid-drag: free again, from where it was, no jump
    assert pl.feed(rel(c, 0, 0, buttons=1)) == []
    assert pl.poses()[1] == p.rbt
    (f,) = pl.feed(rel(c, 10, 0, buttons=1))
    assert turn(f.rbt, p.rbt).magnitude() < 0.2  # continues from there
    assert abs(turn(f.rbt, o0).apply(axis) @ axis - 1) > 1e-6  # and the axis may move now
    # a world axis from the profile wins over constraint_axis
    pl2 = Pipeline(
        PipelineConfig(
            mapping=MappingConfig(constraint_vector=(1.0, 1.0, 0.0), constraint_axis="camera_z")
        )
    )
    c2 = Clock()
    pl2.feed(rel(c2))
    (p,) = pl2.feed(rel(c2, 25, -10))
    w = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    tr = rot(p.rbt.r)
    assert tr.magnitude() > 1e-3 and tr.apply(w) == pytest.approx(w, abs=1e-12)


def test_release_carries_the_last_motion_and_then_ends_the_drag():
    pl = Pipeline()
    c = Clock()
    pl.feed(rel(c, buttons=1))
    (a,) = pl.feed(rel(c, dx=10, buttons=0))  # release report with motion
    assert rot(a.rbt.r).magnitude() > 0
    assert pl.feed(rel(c, dx=10, buttons=0)) == []
    assert not pl.manipulator.dragging


def test_lost_device_ends_the_drag_without_moving_the_pose():
    pl = Pipeline()
    c = Clock()
    pl.feed(rel(c))
    (p,) = pl.feed(rel(c, dx=33, dy=-12))
    assert pl.feed(DeviceStatus(Status.LOST, t_ns=c(), device_id=DEV)) == []
    assert pl.poses()[1] == p.rbt
    assert not pl.manipulator.dragging
    assert pl.feed(DeviceStatus(Status.STALE, t_ns=c(), device_id=DEV)) == []
    # back: the held button is a fresh press, the new drag starts at the centre
    pl.feed(DeviceStatus(Status.CONNECTED, t_ns=c(), device_id=DEV))
    assert pl.feed(rel(c, buttons=1)) == []
    (q,) = pl.feed(rel(c, dx=1))
    assert turn(q.rbt, p.rbt).magnitude() < 0.02


def test_two_devices_take_turns_without_jumps():
    pl = Pipeline()
    c = Clock()
    pl.feed(rel(c, dev="a"))
    (a,) = pl.feed(rel(c, dx=40, dev="a"))
    pl.feed(rel(c, dev="b"))
    (b,) = pl.feed(rel(c, dx=1, dev="b"))
    assert turn(b.rbt, a.rbt).magnitude() < 0.02  # b continues from a's pose
    (a2,) = pl.feed(rel(c, dx=1, dev="a"))
    assert turn(a2.rbt, b.rbt).magnitude() < 0.02


# ----- absolute devices -----------------------------------------------------
def tablet(clock, x, y, touching=True, buttons=0, dev="pen"):
    return AbsolutePosition(
        x=x,
        y=y,
        x_min=0,
        x_max=1000,
        y_min=0,
        y_max=1000,
        touching=touching,
        buttons=buttons,
        t_ns=clock(),
        device_id=dev,
    )


def test_absolute_device_maps_its_range_and_drags_on_contact():
    pl = Pipeline(scene_config())
    c = Clock()
    o0 = pl.poses()[1]
    cx, cy, r = pl.sphere()
    vp = pl.config.viewport
    assert pl.feed(tablet(c, 500, 500, touching=False)) == []  # hovering
    x0, y0 = 400, 550
    assert pl.feed(tablet(c, x0, y0)) == []  # contact: the drag starts here
    (p,) = pl.feed(tablet(c, 700, 300))

    def win(x, y):
        return (x / 1000 * (vp.width - 1), (1 - y / 1000) * (vp.height - 1))

    m = pl.manipulator
    from trackballd.controller import (
        arcball_quat,
        do_m_to_o_wrt_a,
        make_mixed_frame,
        screen_to_sphere,
    )

    q = arcball_quat(
        screen_to_sphere(*win(x0, y0), (cx, cy), r), screen_to_sphere(*win(700, 300), (cx, cy), r)
    )
    expect = do_m_to_o_wrt_a(RigTForm.from_rotation(q), o0, make_mixed_frame(o0, m.eye))
    assert (rot(p.rbt.r) * rot(expect.r).inv()).magnitude() < 1e-12
    (back,) = pl.feed(tablet(c, x0, y0))
    assert turn(back.rbt, o0).magnitude() < 1e-12
    assert pl.feed(tablet(c, 100, 100, touching=False)) == []
    assert not m.dragging


def test_absolute_buttons_choose_the_drag():
    pl = Pipeline(scene_config())
    c = Clock()
    o0 = pl.poses()[1]
    pl.feed(tablet(c, 500, 500, buttons=2))  # right button: translate
    (p,) = pl.feed(tablet(c, 600, 500, buttons=2))
    assert p.rbt.r == o0.r and p.rbt.t != o0.t


# ----- 6-DOF ----------------------------------------------------------------
def sixdof(clock, step_ns=10_000_000, buttons=0, dev="3d", **axes):
    return MultiAxis(**axes, buttons=buttons, t_ns=clock(step_ns), device_id=dev)


def test_sixdof_integrates_rates_over_the_readings_time_steps():
    m = MappingConfig(full_scale=350.0, translation_speed=2.0, rotation_speed=3.0, max_dt_s=0.05)
    pl = Pipeline(PipelineConfig(eye=RigTForm((0, 0, 4)), mapping=m))
    c = Clock()
    (p,) = pl.feed(sixdof(c, tx=350))  # first reading: dt = max_dt_s
    assert p.rbt.t == pytest.approx((2.0 * 0.05, 0, 0))
    (p,) = pl.feed(sixdof(c, 10_000_000, tx=175))  # 10 ms at half deflection
    assert p.rbt.t == pytest.approx((0.1 + 1.0 * 0.01, 0, 0))
    (p,) = pl.feed(sixdof(c, 5_000_000_000, tx=350))  # after a 5 s gap: capped
    assert p.rbt.t == pytest.approx((0.11 + 0.1, 0, 0))
    # HID y is toward the user (+z of the eye), HID z is down (-y of the eye)
    (p2,) = pl.feed(sixdof(c, ty=350, tz=350))
    assert np.subtract(p2.rbt.t, p.rbt.t) == pytest.approx((0, -0.02, 0.02))
    # rotation about HID z (down) turns about -y
    r0 = p2.rbt.r
    (p3,) = pl.feed(sixdof(c, rz=350))
    tr = rot(p3.rbt.r) * rot(r0).inv()
    assert tr.as_rotvec() == pytest.approx((0, -3.0 * 0.01, 0), abs=1e-12)


def test_sixdof_deadzone_scale_invert_remap_dominant():
    base = dict(full_scale=110.0, deadzone=10.0, translation_speed=1.0, max_dt_s=0.01)
    c = Clock()

    def move(m, **axes):
        pl = Pipeline(PipelineConfig(eye=RigTForm((0, 0, 4)), mapping=MappingConfig(**base, **m)))
        out = pl.feed(sixdof(c, **axes))
        return np.array(out[0].rbt.t) / 0.01 if out else None

    assert move({}, tx=10) is None  # inside the deadzone
    assert move({}, tx=60) == pytest.approx((0.5, 0, 0))  # (60 - 10) / (110 - 10)
    assert move({}, tx=-110) == pytest.approx((-1.0, 0, 0))
    assert move({"axis_scale": (2.0, 1, 1, 1, 1, 1)}, tx=60) == pytest.approx((1.0, 0, 0))
    assert move({"invert_axes": (True, False, False, False, False, False)}, tx=60) == pytest.approx(
        (-0.5, 0, 0)
    )
    # out[i] = in[axis_map[i]]: raw ty drives x
    assert move({"axis_map": (1, 0, 2, 3, 4, 5)}, ty=60) == pytest.approx((0.5, 0, 0))
    both = move({"dominant_axis": True}, tx=60, ty=-100)
    assert both == pytest.approx((0, 0, -0.9))  # only |ty| survives (toward the user: +z)
    assert move({"dominant_axis": False}, tx=60, ty=-100) == pytest.approx((0.5, 0, -0.9))


def test_sixdof_on_the_eye_is_inverse():
    pl = Pipeline(
        PipelineConfig(
            target=EYE_TARGET,
            mapping=MappingConfig(max_dt_s=0.01, full_scale=100.0, translation_speed=1.0),
        )
    )
    e0 = pl.poses()[EYE_TARGET]
    (p,) = pl.feed(sixdof(Clock(), tx=100))
    assert np.subtract(p.rbt.t, e0.t) == pytest.approx((-0.01, 0, 0))


# ----- determinism and control ---------------------------------------------
def mixed_readings(seed: int):
    rng = np.random.default_rng(seed)
    c = Clock()
    out = []
    for i in range(3000):
        k = rng.integers(0, 20)
        if k == 0:
            out.append(sixdof(c, tx=int(rng.integers(-300, 300)), rx=int(rng.integers(-300, 300))))
        elif k == 1:
            out.append(
                tablet(
                    c,
                    int(rng.integers(0, 1000)),
                    int(rng.integers(0, 1000)),
                    touching=bool(rng.integers(0, 2)),
                )
            )
        elif k == 2:
            out.append(
                DeviceStatus(
                    Status.LOST if rng.integers(0, 2) else Status.CONNECTED, t_ns=c(), device_id=DEV
                )
            )
        else:
            b = int(rng.choice([0, 1, 1, 1, 2, 4, 3]))
            out.append(
                rel(
                    c,
                    int(rng.integers(-9, 10)),
                    int(rng.integers(-9, 10)),
                    buttons=b if i % 50 else 0,
                    wheel=int(rng.integers(-1, 2)) * (k == 3),
                )
            )
    return out


def test_determinism_bit_identical():
    cfg = scene_config(mapping=MappingConfig(mode="trackball", gain=0.9))
    readings = mixed_readings(11)
    a = feed_all(Pipeline(cfg), readings)
    b = feed_all(Pipeline(cfg), readings)
    assert len(a) > 1000
    assert a == b  # dataclass equality: every float identical
    assert [p.seq for p in a] == list(range(1, len(a) + 1))


def test_select_target_and_set_calls():
    cfg = scene_config()
    pl = Pipeline(cfg)
    with pytest.raises(ValueError, match=r"0 \(the eye\) or an object 1..2"):
        pl.select_target(3)
    with pytest.raises(ValueError, match=r"1\.\.2"):
        pl.select_target(-1)
    pl.select_target(2)
    assert pl.target == 2 and pl.config.target == 2
    with pytest.raises(ValueError, match="mode"):
        pl.set_mode("spin")  # type: ignore[arg-type]
    pl.set_mode("rolling", "ball")
    assert pl.mode("ball") == "rolling" and pl.mode() == "arcball" and pl.mode("other") == "arcball"
    pl.set_mode("trackball")  # every mapping
    assert pl.mode("other") == "trackball" and pl.mode("ball") == "trackball"
    pl.set_mode("rolling", "ball")
    vp = Viewport(width=1000, height=800)
    pl.set_viewport(vp)
    assert pl.config.viewport == vp and pl.sphere()[2] == 200.0
    e = RigTForm((1, 2, 3))
    (p,) = pl.set_eye(e)
    assert p.target == EYE_TARGET and p.rbt == e and pl.poses()[0] == e
    out = pl.reset()
    assert sorted(p.target for p in out) == [0, 1, 2]
    assert pl.target == cfg.target and pl.mode() == "arcball" and pl.mode("ball") == "arcball"
    assert "ball" not in pl.config.devices  # reset restores the initial mappings
    assert pl.poses()[0] == e  # set_eye sets the eye's home
    with pytest.raises(TypeError, match="Reading"):
        pl.feed("not a reading")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "cfg,match",
    [
        (PipelineConfig(objects=()), "objects"),
        (PipelineConfig(target=5), "target"),
        (PipelineConfig(sphere_radius=0.0), "sphere_radius"),
        (PipelineConfig(viewport=Viewport(width=0)), "viewport"),
        (PipelineConfig(mapping=MappingConfig(counts_per_inch=0.0)), "mapping.counts_per_inch"),
        (PipelineConfig(mapping=MappingConfig(axis_map=(0, 0, 1, 2, 3, 4))), "axis_map"),
        (PipelineConfig(mapping=MappingConfig(deadzone=400.0)), "deadzone"),
        (PipelineConfig(devices={"x": MappingConfig(mode="spin")}), r"devices\['x'\].mode"),  # type: ignore[arg-type]
    ],
)
def test_bad_config_is_a_config_error(cfg, match):
    with pytest.raises(ConfigError, match=match):
        Pipeline(cfg)
