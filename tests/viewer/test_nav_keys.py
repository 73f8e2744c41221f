"""The viewer's navigation keys: in local mode they drive the Pipeline (spins and snap
animations advance on the frames' ticks from the injected clock); over the stream they
become NAVIGATE requests a real PoseServer receives."""

from __future__ import annotations

import math

import pytest

from trackballd.controller import EYE_TARGET, PipelineConfig, Viewport
from trackballd.stream import Navigate, PoseClient, SetMode
from trackballd.viewer.local import LocalSource
from trackballd.viewer.sources import StreamSource

from .livestream import LiveServer


class Clock:
    """Injected time: each call is 5 ms later (a 200 Hz frame loop)."""

    def __init__(self) -> None:
        self.t = 0

    def __call__(self) -> int:
        self.t += 5_000_000
        return self.t


def test_local_fling_spins_on_frame_ticks_and_a_click_stops_it():
    src = LocalSource(PipelineConfig(viewport=Viewport(640, 480), inertia=True, damping_s=0.2),
                      clock=Clock())  # fmt: skip
    src.pointer(300, 240, 0)
    src.pointer(300, 240, 1)
    for i in range(1, 30):
        src.pointer(300 + 2 * i, 240, 1)
    src.pointer(358, 240, 0)  # release while moving
    assert src.pipeline.spin is not None
    a = src.poll().poses[1]
    b = src.poll().poses[1]
    assert a != b  # still turning, frame by frame
    frames = 0
    while src.pipeline.animating and frames < 10_000:
        src.poll()
        frames += 1
    assert not src.pipeline.animating and frames < 10_000  # and it comes to rest
    src2 = LocalSource(PipelineConfig(viewport=Viewport(640, 480), inertia=True), clock=Clock())
    src2.pointer(300, 240, 1)
    for i in range(1, 30):
        src2.pointer(300 + 2 * i, 240, 1)
    src2.pointer(358, 240, 0)
    src2.poll()
    src2.pointer(100, 100, 1)  # a click
    assert src2.pipeline.spin is None


def test_local_view_keys_undo_and_turntable():
    cfg = PipelineConfig(viewport=Viewport(640, 480), target=EYE_TARGET, snap_duration_s=0.05)
    src = LocalSource(cfg, clock=Clock())
    home = src.poll().poses[EYE_TARGET]
    src.action("view_top")
    while src.pipeline.animating:
        src.poll()
    top = src.poll().poses[EYE_TARGET]
    fwd = top.r.apply((0.0, 0.0, -1.0))
    assert fwd == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)
    assert math.dist(top.t, (0, 0, 0)) == pytest.approx(math.dist(home.t, (0, 0, 0)))
    src.action("undo")
    assert src.poll().poses[EYE_TARGET] == home
    src.action("redo")
    assert src.poll().poses[EYE_TARGET] == top
    src.action("turntable")
    assert src.poll().mode == "turntable"


def test_stream_keys_become_navigate_requests():
    live = LiveServer()
    try:
        client = PoseClient(live.path, reconnect=False)
        client.connect(5.0)
        live.wait_clients(1)
        src = StreamSource(client, name="test")
        src.action("view_left")
        assert live.wait_control(lambda m: isinstance(m, Navigate)).view == "left"
        src.action("snap")
        live.wait_control(lambda m: isinstance(m, Navigate) and m.view == "nearest")
        for action in ("undo", "redo", "stop_spin"):
            src.action(action)
            live.wait_control(lambda m, a=action: isinstance(m, Navigate) and m.action == a)
        src.action("turntable")
        assert live.wait_control(lambda m: isinstance(m, SetMode)).mode == "turntable"
        assert src.failed_requests == 0
        src.close()
    finally:
        live.close()
