"""Local mode: window mouse events -> readings -> the real Pipeline -> poses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trackballd.controller.config import PipelineConfig, Viewport
from trackballd.devices.readings import AbsolutePosition, RelativeMotion
from trackballd.geometry import Quat, RigTForm, rotation_distance
from trackballd.viewer.local import LocalSource, MouseReadings, local_config
from trackballd.viewer.sources import next_target, toggle_mode


class Ticks:
    def __init__(self) -> None:
        self.t = 0

    def __call__(self) -> int:
        self.t += 1_000_000
        return self.t


def test_mouse_readings_are_absolute_over_the_window_pixels():
    m = MouseReadings(640, 480, clock=Ticks())
    (r,) = m.pointer(10.4, 470.6, 0b001)
    assert isinstance(r, AbsolutePosition)
    assert (r.x, r.y, r.x_min, r.x_max, r.y_min, r.y_max) == (10, 471, 0, 639, 0, 479)
    assert r.buttons == 1 and r.touching and r.device_id == "local-mouse"
    assert r.normalized() == pytest.approx((10 / 639, 471 / 479))
    # same pixel, same buttons: nothing new to say
    assert m.pointer(10.2, 471.1, 0b001) == []
    # a drag that leaves the window clamps to its edge
    (r2,) = m.pointer(-50, 900, 0b001)
    assert (r2.x, r2.y) == (0, 479)
    assert r2.seq == r.seq + 1 and r2.t_ns > r.t_ns


def test_mouse_wheel_is_a_buttonless_relative_device():
    m = MouseReadings(640, 480, clock=Ticks())
    assert m.scroll(0.2) == []
    (w,) = m.scroll(-2.0)
    assert isinstance(w, RelativeMotion)
    assert (w.wheel, w.buttons, w.dx, w.dy) == (-2, 0, 0, 0)
    assert w.device_id != m.device_id


def test_target_cycle_and_mode_toggle():
    assert [next_target(t, 2) for t in (1, 2, 0)] == [2, 0, 1]
    assert next_target(1, 1) == 0
    # `m` steps through every mode the controller has, then starts over.
    from trackballd.controller.config import MODES

    seen, m = [], "arcball"
    for _ in MODES:
        seen.append(m)
        m = toggle_mode(m)
    assert m == "arcball" and sorted(seen) == sorted(MODES)
    assert toggle_mode("arcball") == "trackball"
    assert toggle_mode("trackball") == "rolling"


def expected_arcball(p1, p2, centre, r) -> Rotation:
    """Seed: v = normalize(p - c) on the sphere; M = rotation of 2 phi about v1 x v2."""

    def on_sphere(p):
        d = np.array([p[0] - centre[0], p[1] - centre[1], 0.0])
        z2 = r * r - d[0] ** 2 - d[1] ** 2
        d[2] = math.sqrt(z2) if z2 > 0 else 0.0
        return d / np.linalg.norm(d)

    v1, v2 = on_sphere(p1), on_sphere(p2)
    axis = np.cross(v1, v2)
    phi = math.acos(min(1.0, float(np.dot(v1, v2))))
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * 2 * phi)


def quat_of(rot: Rotation) -> Quat:
    x, y, z, w = rot.as_quat()
    return Quat(w, x, y, z)


@pytest.mark.parametrize("mode", ["arcball", "trackball"])
def test_left_drag_rotates_the_object_as_the_seed_says(mode):
    vp = Viewport(640, 480, 60.0)
    src = LocalSource(PipelineConfig(viewport=vp), clock=Ticks())
    if mode == "trackball":
        src.action("toggle_mode")
    assert src.poll().mode == mode
    cx, cy, r = src.poll().sphere
    # start and end on whole pixels; window y = (height - 1) - pixel row
    x0, row0 = round(cx) - 20, round(479 - cy) + 10
    x1, row1 = x0 + 60, row0 - 35
    src.pointer(x0, row0, 0)
    src.pointer(x0, row0, 0b001)  # press
    src.pointer(x1, row1, 0b001)  # drag
    src.pointer(x1, row1, 0)  # release
    got = src.poll().poses[1].r
    want = expected_arcball((x0, 479 - row0), (x1, 479 - row1), (cx, cy), r)
    if mode == "trackball":
        want = Rotation.from_rotvec(want.as_rotvec() / 2)  # phi, not 2 phi
    assert rotation_distance(got, quat_of(want)) < 1e-9
    assert src.poses_out >= 1


def test_right_drag_translates_and_wheel_zooms():
    src = LocalSource(PipelineConfig(viewport=Viewport(640, 480, 60.0)), clock=Ticks())
    before = src.poll().poses[1].t
    src.pointer(300, 200, 0b010)
    src.pointer(340, 200, 0b010)  # 40 px right
    src.pointer(340, 200, 0)
    after = src.poll().poses[1].t
    assert after[0] > before[0] and after[1] == pytest.approx(before[1])
    z = after[2]
    src.scroll(2)
    assert src.poll().poses[1].t[2] != z  # along the view axis
    assert src.poll().poses[1].t[:2] == pytest.approx(after[:2])


def test_keys_switch_target_and_reset():
    src = LocalSource(local_config(Viewport(640, 480)), clock=Ticks())
    assert src.poll().target == 1
    src.action("next_target")
    assert src.poll().target == 2
    src.action("next_target")
    assert src.poll().target == 0  # the eye
    # dragging now moves the eye, not the objects
    home = src.poll().poses
    src.pointer(320, 240, 0b001)
    src.pointer(380, 240, 0b001)
    src.pointer(380, 240, 0)
    moved = src.poll().poses
    assert moved[0] != home[0] and moved[1] == home[1] and moved[2] == home[2]
    src.action("reset")
    snap = src.poll()
    assert snap.target == 1 and snap.poses[0] == home[0]


def test_resize_moves_the_sphere_with_the_window():
    src = LocalSource(PipelineConfig(viewport=Viewport(640, 480)), clock=Ticks())
    src.resize(Viewport(1000, 400, 60.0))
    cx, cy, r = src.poll().sphere
    assert abs(cx - 500) <= 1 and abs(cy - 200) <= 1
    assert r == pytest.approx(0.25 * 400)
    r_ = src.mouse.pointer(999, 399, 0)[0]
    assert (r_.x_max, r_.y_max) == (999, 399)


def test_local_config_is_two_cubes():
    cfg = local_config()
    assert cfg.objects == (RigTForm((-1.0, 0.0, 0.0)), RigTForm((1.0, 0.0, 0.0)))


def test_view_local_takes_the_scene_from_the_configuration(tmp_path, monkeypatch):
    from trackballd.cli.view_cmds import local_scene

    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    cfg = tmp_path / "scene.toml"
    cfg.write_text(
        "[scene]\ntarget = 3\n[scene.eye]\ntranslation = [0, 0, 9]\n"
        + "".join(f"[[scene.objects]]\ntranslation = [{x}, 0, 0]\n" for x in (-2, 0, 2))
    )
    pc = local_scene(cfg)
    assert [o.t for o in pc.objects] == [(-2.0, 0.0, 0.0), (0.0, 0.0, 0.0), (2.0, 0.0, 0.0)]
    assert pc.eye.t == (0.0, 0.0, 9.0) and pc.target == 3
    src = LocalSource(pc, clock=Ticks())
    assert sorted(src.poll().poses) == [0, 1, 2, 3]
