"""Pivot, zoom toward the cursor, snap views, undo/redo.

Oracles: the seed's rule O <- A M A^-1 O with A = T(p) linfact(E) (`do_m_to_o_wrt_a`), the
real projection (`screen_space_coord`), scipy's Rotation and its 24-element octahedral
group for the nearest axis-aligned view.
"""

from __future__ import annotations

import math
import random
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
    do_m_to_o_wrt_a,
    screen_space_coord,
)
from trackballd.controller.manipulator import make_pivot_frame
from trackballd.controller.nav import CUBE_GROUP, VIEWS
from trackballd.devices.readings import AbsolutePosition, MultiAxis, RelativeMotion, Tick
from trackballd.geometry import Quat, RigTForm, interpolate, make_projection

DEV = "m"
MS = 1_000_000
PIVOT = (0.7, -0.4, -1.3)


def rot(q: Quat) -> Rotation:
    return Rotation.from_quat(q.as_xyzw())


def scene(target=1, mode="arcball", **kw) -> PipelineConfig:
    return PipelineConfig(
        eye=RigTForm((0.2, 0.1, 5.0), Quat.from_axis_angle((0.3, 1.0, 0.0), 0.25)),
        objects=(
            RigTForm((0.3, -0.2, 0.1), Quat.from_axis_angle((1, 1, 0), 0.5)),
            RigTForm((-1.0, 0.0, 0.0)),
        ),
        target=target,
        mapping=MappingConfig(mode=mode, buttons=ButtonMap(constrain=8)),
        **kw,
    )


def rotation_readings(rnd: random.Random, n: int, constrained: bool = False):
    """Rotation input of every kind: relative drags (re-anchoring at the rim), absolute
    drags, 6-DOF rotation only."""
    t = 0
    for _ in range(n):
        t += MS
        k = rnd.random()
        if k < 0.8:
            b = 0 if rnd.random() < 0.02 else (9 if constrained else 1)
            yield RelativeMotion(
                rnd.randint(-40, 40), rnd.randint(-40, 40), buttons=b, t_ns=t, device_id=DEV
            )
        elif k < 0.9:
            yield AbsolutePosition(
                rnd.randint(0, 1000), rnd.randint(0, 1000), 0, 1000, 0, 1000,
                touching=rnd.random() < 0.9, t_ns=t, device_id="pen",
            )  # fmt: skip
        else:
            yield MultiAxis(
                0, 0, 0, *(rnd.randint(-350, 350) for _ in range(3)), t_ns=t, device_id="puck"
            )


# ----- pivot -------------------------------------------------------------------


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
@pytest.mark.parametrize("mode", ["arcball", "trackball", "rolling", "turntable", "constrained"])
def test_the_pivot_stays_put_under_any_rotation(target, mode):
    constrained = mode == "constrained"
    m = "arcball" if constrained else mode
    cfg = scene(target, m, pivot=PIVOT)
    if constrained:
        cfg = replace(cfg, mapping=replace(cfg.mapping, constraint_axis="body_y"))
    pl = Pipeline(cfg)
    start = pl.poses()[target]
    body = start.inv().apply_point(PIVOT)  # the target's point that sits at the pivot
    rnd = random.Random(hash((target, mode)) & 0xFFFF)
    worst = 0.0
    moved = 0
    for r in rotation_readings(rnd, 5000, constrained):
        for p in pl.feed(r):
            if p.target == target:
                moved += 1
                worst = max(
                    worst, float(np.max(np.abs(np.subtract(p.rbt.apply_point(body), PIVOT))))
                )
    assert moved > 1000
    assert worst < 1e-12
    # (and the target did turn, and move: about the pivot, not its origin)
    end = pl.poses()[target]
    assert math.dist(end.t, start.t) > 1e-3


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
@pytest.mark.parametrize("mode", ["arcball", "trackball", "rolling"])
def test_pivot_drag_is_the_seed_rule_with_a_moved_frame(target, mode):
    """A relative drag with a pivot gives a A M A^-1 o, a = T(p) linfact(E), where M is the
    same drag's motion without a pivot."""
    rnd = random.Random(5)
    moves = [(rnd.randint(-30, 30), rnd.randint(-30, 30)) for _ in range(60)]
    poses = {}
    for pv in (None, PIVOT):
        pl = Pipeline(scene(target, mode, pivot=pv))
        e0, o0 = pl.poses()[EYE_TARGET], pl.poses()[target]
        pl.feed(RelativeMotion(buttons=1, t_ns=0, device_id=DEV))
        for i, (dx, dy) in enumerate(moves):
            pl.feed(RelativeMotion(dx, dy, buttons=1, t_ns=(i + 1) * MS, device_id=DEV))
        poses[pv] = pl.poses()[target]
    delta = poses[None].r * o0.r.inv()  # the world turn of the drag
    m = RigTForm.from_rotation(e0.r.inv() * delta * e0.r)  # ...as M in eye coordinates
    want = do_m_to_o_wrt_a(m, o0, make_pivot_frame(PIVOT, e0))
    got = poses[PIVOT]
    assert np.allclose(got.t, want.t, atol=1e-12, rtol=0)
    assert (rot(got.r).inv() * rot(want.r)).magnitude() < 1e-12


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
@pytest.mark.parametrize("mode", ["arcball", "trackball", "rolling", "constrained"])
def test_pivot_at_the_targets_origin_is_todays_behaviour_bit_for_bit(target, mode):
    constrained = mode == "constrained"
    m = "arcball" if constrained else mode
    base = scene(target, m)
    if constrained:
        base = replace(base, mapping=replace(base.mapping, constraint_axis="camera_y"))
    origin = base.eye.t if target == EYE_TARGET else base.objects[target - 1].t
    a, b = Pipeline(base), Pipeline(replace(base, pivot=origin))
    rnd = random.Random(11)
    n = 0
    for r in rotation_readings(rnd, 3000, constrained):
        if isinstance(r, MultiAxis):
            continue  # below: a 6-DOF turn moves the origin by rounding, then p != origin
        pa, pb = a.feed(r), b.feed(r)
        assert [(p.seq, p.target, p.rbt) for p in pa] == [(p.seq, p.target, p.rbt) for p in pb]
        n += len(pa)
    assert n > 1000
    puck = MultiAxis(0, 0, 0, 120, -300, 40, t_ns=10**10, device_id="puck")
    assert [p.rbt for p in a.feed(puck)] == [p.rbt for p in b.feed(puck)]


def test_pivot_from_the_api_and_reset():
    pl = Pipeline(scene())
    pl.set_pivot(PIVOT)
    assert pl.pivot == PIVOT and pl.config.pivot == PIVOT
    with pytest.raises(ValueError):
        pl.set_pivot((0.0, math.nan, 1.0))
    pl.reset()
    assert pl.pivot is None


# ----- zoom to cursor ------------------------------------------------------------


def project(eye: RigTForm, p_world, vp) -> tuple[float, float]:
    proj = make_projection(vp.fovy_deg, vp.width / vp.height, vp.z_near, vp.z_far)
    pe = eye.inv().apply_point(p_world)
    return screen_space_coord(pe, proj, vp.z_near, vp.fovy_deg, vp.width, vp.height)


@pytest.mark.parametrize("target", [EYE_TARGET, 1, 2])
def test_zoom_keeps_the_point_under_the_cursor(target):
    rnd = random.Random(target)
    pl = Pipeline(scene(target, zoom_to_cursor=True))
    man = pl.manipulator
    vp = pl.config.viewport
    worst = 0.0
    for _ in range(2000):
        cx, cy = rnd.uniform(0, vp.width - 1), rnd.uniform(0, vp.height - 1)
        e = man.eye
        ray = man.cursor_ray(cx, cy)
        depth = rnd.uniform(2.0, 8.0)
        p_world = e.apply_point(tuple(depth * c for c in ray))
        before = project(e, p_world, vp)
        assert math.dist(before, (cx, cy)) < 1e-9  # the ray is the pixel's
        body = man.pose(target).inv().apply_point(p_world)
        man.zoom_by(rnd.uniform(-0.5, 0.5), (cx, cy))
        after_world = p_world if target == EYE_TARGET else man.pose(target).apply_point(body)
        worst = max(worst, math.dist(project(man.eye, after_world, vp), (cx, cy)))
    assert worst < 1e-9


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
def test_zoom_drag_of_an_absolute_device_toward_the_press_point(target):
    pl = Pipeline(scene(target, zoom_to_cursor=True))
    vp = pl.config.viewport
    man = pl.manipulator
    press = AbsolutePosition(220, 640, 0, 1000, 0, 1000, buttons=4, t_ns=1, device_id="pen")
    x, y = 0.22 * (vp.width - 1), (1 - 0.64) * (vp.height - 1)
    p_world = man.eye.apply_point(tuple(4.0 * c for c in man.cursor_ray(x, y)))
    body = man.pose(target).inv().apply_point(p_world)
    pl.feed(press)
    for i, v in enumerate((600, 500, 700, 300)):
        pl.feed(AbsolutePosition(220, v, 0, 1000, 0, 1000, buttons=4, t_ns=2 + i, device_id="pen"))
        now = p_world if target == EYE_TARGET else man.pose(target).apply_point(body)
        assert math.dist(project(man.eye, now, vp), (x, y)) < 1e-9
    assert man.pose(target).t != scene(target).objects[0].t or target == EYE_TARGET


def test_wheel_without_zoom_to_cursor_is_unchanged():
    a = Pipeline(scene())
    b = Pipeline(scene(zoom_to_cursor=True))
    r = RelativeMotion(wheel=2, t_ns=1, device_id=DEV)  # no drag: no cursor, the view axis
    assert [p.rbt for p in a.feed(r)] == [p.rbt for p in b.feed(r)]


# ----- snap views -------------------------------------------------------------------


def test_cube_group_is_scipys_octahedral_group():
    ours = Rotation.from_quat([q.as_xyzw() for q in CUBE_GROUP])
    group = Rotation.create_group("O")
    for g in group:
        assert np.min((ours.inv() * g).magnitude()) < 1e-12
    assert len(ours) == 24


@pytest.mark.parametrize("target", [EYE_TARGET, 1])
def test_snap_nearest_is_the_closest_axis_aligned_view_and_idempotent(target):
    group = Rotation.create_group("O")
    rnd = np.random.default_rng(3)
    for r in Rotation.random(300, random_state=rnd):
        q = Quat.from_xyzw(*r.as_quat())
        eye = RigTForm((0.0, 0.0, 5.0), Quat.from_axis_angle((1, 2, 3), 0.7))
        objs = (RigTForm((0.1, 0.2, 0.3), q),)
        if target == EYE_TARGET:
            eye = RigTForm(eye.t, q)
        pl = Pipeline(PipelineConfig(eye=eye, objects=objs, target=target))
        pl.snap("nearest")
        poses = pl.poses()
        er = rot(poses[EYE_TARGET].r)
        # what is snapped: the eye's own rotation, or an object's as seen from the eye
        if target == EYE_TARGET:
            before, after = r, er
        else:
            before, after = rot(eye.r).inv() * r, er.inv() * rot(poses[1].r)
        best = np.min((group.inv() * before).magnitude())
        assert np.min((group.inv() * after).magnitude()) < 1e-12  # axis-aligned
        assert abs((after.inv() * before).magnitude() - best) < 1e-12  # the nearest
        assert poses[target].t == (eye.t if target == EYE_TARGET else objs[0].t)
        snapped = pl.poses()
        assert pl.snap("nearest") == [] and pl.poses() == snapped  # twice: a no-op


@pytest.mark.parametrize("name", sorted(VIEWS))
def test_named_views_of_the_eye_look_at_the_pivot(name):
    pl = Pipeline(scene(EYE_TARGET, pivot=PIVOT))
    dist = math.dist(pl.poses()[EYE_TARGET].t, PIVOT)
    pl.snap(name)
    e = pl.poses()[EYE_TARGET]
    assert np.allclose(e.inv().apply_point(PIVOT), (0.0, 0.0, -dist), atol=1e-12)
    side = np.subtract(e.t, PIVOT) / dist
    want = {
        "front": (0, 0, 1), "back": (0, 0, -1), "right": (1, 0, 0), "left": (-1, 0, 0),
        "top": (0, 1, 0), "bottom": (0, -1, 0), "iso": tuple(np.ones(3) / math.sqrt(3)),
    }[name]  # fmt: skip
    assert np.allclose(side, want, atol=1e-12)
    x = e.r.apply((1.0, 0.0, 0.0))
    assert abs(x[1]) < 1e-12  # level


def test_named_view_of_an_object_shows_that_face():
    pl = Pipeline(scene(1))
    pl.snap("right")
    poses = pl.poses()
    rel = rot(poses[EYE_TARGET].r).inv() * rot(poses[1].r)
    assert np.allclose(rel.apply([1.0, 0.0, 0.0]), [0.0, 0.0, 1.0], atol=1e-12)  # +x faces us
    assert np.allclose(rel.apply([0.0, 1.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)  # upright
    assert poses[1].t == scene(1).objects[0].t


def test_animated_snap_is_the_rbt_interpolation_and_tick_rate_free():
    ends = {}
    rnd = random.Random(2)
    irregular = [*sorted(10**9 + rnd.randint(1, 6 * 10**8) for _ in range(50)), 2 * 10**9]
    for name, ticks in {
        "60 Hz": [10**9 + round(k * 1e9 / 60) for k in range(1, 40)],
        "irregular": irregular,
    }.items():
        pl = Pipeline(scene(1, snap_duration_s=0.5))
        pl.feed(RelativeMotion(t_ns=10**9, device_id=DEV))
        start = pl.poses()[1]
        target = pl.manipulator.pose(1)
        assert pl.snap("top", t_ns=10**9) == []
        end = pl.snap_pose("top")
        assert pl.animating
        half = 10**9 + 250 * MS
        out = {}
        for t in sorted({*ticks, half}):
            for p in pl.feed(Tick(t_ns=t)):
                out[t] = p.rbt
        assert out[half] == interpolate(start, end, 0.5)
        assert pl.poses()[1] == end and not pl.animating, (name, max(ticks) - 10**9)
        ends[name] = out[half]
        assert target == start
    assert ends["60 Hz"] == ends["irregular"]


def test_snap_rejects_unknown_views():
    with pytest.raises(ValueError, match="front"):
        Pipeline().snap("sideways")


# ----- undo / redo ------------------------------------------------------------------


def test_undo_redo_of_completed_drags():
    pl = Pipeline(scene(1))
    home = pl.poses()[1]
    t = 0
    after = []
    for dx in (20, -35):
        t += MS
        pl.feed(RelativeMotion(buttons=1, t_ns=t, device_id=DEV))
        t += MS
        pl.feed(RelativeMotion(dx, 7, buttons=1, t_ns=t, device_id=DEV))
        t += MS
        pl.feed(RelativeMotion(buttons=0, t_ns=t, device_id=DEV))
        after.append(pl.poses()[1])
    assert [p.rbt for p in pl.undo()] == [after[0]]
    assert [p.rbt for p in pl.undo()] == [home]
    assert pl.undo() == []
    assert [p.rbt for p in pl.redo()] == [after[0]]
    assert [p.rbt for p in pl.redo()] == [after[1]]
    assert pl.redo() == []
    pl.undo()
    t += MS
    pl.feed(RelativeMotion(buttons=1, t_ns=t, device_id=DEV))
    pl.feed(RelativeMotion(3, 3, buttons=1, t_ns=t + 1, device_id=DEV))
    pl.feed(RelativeMotion(buttons=0, t_ns=t + 2, device_id=DEV))
    assert pl.redo() == []  # a new drag forgets what was undone


def test_history_is_bounded_and_can_be_off():
    pl = Pipeline(scene(1, history=3))
    for i in range(10):
        pl.feed(RelativeMotion(buttons=1, t_ns=3 * i, device_id=DEV))
        pl.feed(RelativeMotion(5, 0, buttons=1, t_ns=3 * i + 1, device_id=DEV))
        pl.feed(RelativeMotion(buttons=0, t_ns=3 * i + 2, device_id=DEV))
    assert sum(1 for _ in iter(lambda: pl.undo(), [])) == 3
    off = Pipeline(scene(1, history=0))
    off.feed(RelativeMotion(buttons=1, t_ns=0, device_id=DEV))
    off.feed(RelativeMotion(5, 0, buttons=1, t_ns=1, device_id=DEV))
    off.feed(RelativeMotion(buttons=0, t_ns=2, device_id=DEV))
    assert off.undo() == []


def test_button_actions_snap_view_undo_redo():
    bm = ButtonMap(rotate=1, snap=2, view_top=4, undo=8, redo=16, stop_spin=32)
    pl = Pipeline(replace(scene(EYE_TARGET), mapping=MappingConfig(buttons=bm)))
    home = pl.poses()[EYE_TARGET]
    t = 0

    def press(b):
        nonlocal t
        t += MS
        out = pl.feed(RelativeMotion(buttons=b, t_ns=t, device_id=DEV))
        t += MS
        pl.feed(RelativeMotion(buttons=0, t_ns=t, device_id=DEV))
        return out

    want = pl.snap_pose("top")
    assert [p.rbt for p in press(4)] == [want]
    top = pl.poses()[EYE_TARGET]
    assert np.allclose(top.r.apply((0.0, 0.0, -1.0)), (0.0, -1.0, 0.0), atol=1e-12)
    press(8)
    assert pl.poses()[EYE_TARGET] == home
    press(16)
    assert pl.poses()[EYE_TARGET] == top
    press(2)  # already axis-aligned: nearest changes nothing
    assert pl.poses()[EYE_TARGET] == top


def test_navigate_is_the_one_entry_for_requests():
    pl = Pipeline(scene(1))
    assert pl.navigate("pivot", pivot=PIVOT) == [] and pl.pivot == PIVOT
    assert pl.navigate("pivot") == [] and pl.pivot is None
    (p,) = pl.navigate("snap", view="left", t_ns=5)
    assert p.t_ns == 5 and p.rbt == pl.poses()[1]
    assert [q.rbt for q in pl.navigate("undo")] == [scene(1).objects[0]]
    with pytest.raises(ValueError, match="snap, pivot"):
        pl.navigate("spin")
