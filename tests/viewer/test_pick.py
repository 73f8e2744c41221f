"""Double-click picking of the pivot: the CPU ray cast against the drawn mesh, checked
against the projection (the point projects back under the cursor) and the cube's own
geometry (the point is on its surface, on a face turned towards the eye)."""

from __future__ import annotations

import random

import numpy as np
import pytest

from trackballd.controller import PipelineConfig, Viewport
from trackballd.geometry import Quat, RigTForm
from trackballd.stream import Navigate, PoseClient
from trackballd.viewer.local import LocalSource
from trackballd.viewer.pick import DoubleClick, pick_point
from trackballd.viewer.scene import make_cube
from trackballd.viewer.sources import StreamSource
from trackballd.viewer.viewmath import projection, screen_space_coord

from .livestream import LiveServer

VP = Viewport(640, 480, 60.0)
CUBE = make_cube(1.0)


def test_centre_of_the_default_view_hits_the_front_face():
    p = pick_point(320.0, 240.0, VP, RigTForm((0.0, 0.0, 4.0)), {1: RigTForm()}, CUBE)
    assert p == pytest.approx((0.0, 0.0, 0.5), abs=1e-12)


def test_random_scenes_point_is_under_the_cursor_and_on_a_front_face():
    rnd = random.Random(4)
    hits = 0
    for _ in range(300):
        eye = RigTForm((rnd.uniform(-1, 1), rnd.uniform(-1, 1), rnd.uniform(4, 7)))
        objs = {
            1: RigTForm(
                (rnd.uniform(-1, 1), rnd.uniform(-1, 1), rnd.uniform(-1, 1)),
                Quat.from_axis_angle((rnd.random(), rnd.random(), rnd.random() + 0.1),
                                     rnd.uniform(0, 3)),
            )
        }  # fmt: skip
        scale = rnd.uniform(0.5, 2.0)
        # around the object's image, so most rays hit (and some miss the edges)
        ox, oy = screen_space_coord(eye.inv().apply_point(objs[1].t), projection(VP), 640, 480)
        x, y = ox + rnd.uniform(-80, 80), 480 - oy + rnd.uniform(-80, 80)
        p = pick_point(x, y, VP, eye, objs, CUBE, scale)
        if p is None:
            continue
        hits += 1
        sx, sy = screen_space_coord(eye.inv().apply_point(p), projection(VP), 640, 480)
        assert (sx, 480 - sy) == pytest.approx((x, y), abs=1e-7)
        m = np.array(objs[1].inv().apply_point(p)) / scale
        assert np.max(np.abs(m)) == pytest.approx(0.5, abs=1e-9)  # on the cube
        face = np.argmax(np.abs(m))
        normal = np.zeros(3)
        normal[face] = np.sign(m[face])
        to_eye = np.array(objs[1].inv().apply_point(eye.t)) / scale - m
        assert normal @ to_eye > 0  # the face the eye sees, not the back one
    assert 100 < hits < 300


def test_a_miss_is_none():
    assert pick_point(5.0, 5.0, VP, RigTForm((0.0, 0.0, 4.0)), {1: RigTForm()}, CUBE) is None


def test_double_click_needs_two_presses_close_in_time_and_place():
    t = [0.0]
    dc = DoubleClick(lambda: t[0])
    assert not dc.press(10, 10)
    t[0] = 0.2
    assert dc.press(12, 11)
    t[0] = 0.3
    assert not dc.press(12, 11)  # a third click starts afresh
    t[0] = 1.0
    assert not dc.press(12, 11)  # too late
    t[0] = 1.1
    assert not dc.press(40, 11)  # too far


def test_sources_take_the_picked_pivot():
    local = LocalSource(PipelineConfig(viewport=VP))
    local.set_pivot((0.0, 0.0, 0.5))
    assert local.pipeline.pivot == (0.0, 0.0, 0.5)
    live = LiveServer()
    try:
        client = PoseClient(live.path, reconnect=False)
        client.connect(5.0)
        live.wait_clients(1)
        src = StreamSource(client)
        src.set_pivot((0.25, 0.0, 0.5))
        msg = live.wait_control(lambda m: isinstance(m, Navigate))
        assert (msg.action, msg.pivot) == ("pivot", (0.25, 0.0, 0.5))
        src.close()
    finally:
        live.close()
