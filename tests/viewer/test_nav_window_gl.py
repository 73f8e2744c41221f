"""The navigation keys and the double-click pivot in a real glfw window on Xvfb, driven
through the window's own callbacks, checked on the rendered pixels."""

from __future__ import annotations

import pytest

from trackballd.controller import EYE_TARGET, PipelineConfig, Viewport
from trackballd.viewer.local import LocalSource
from trackballd.viewer.scene import default_scene
from trackballd.viewer.window import ViewerWindow

from .test_window_gl import face_of


def test_view_keys_and_double_click_pivot(x_display):
    import glfw

    t = [0.0]
    src = LocalSource(PipelineConfig(viewport=Viewport(320, 240), target=EYE_TARGET))
    with ViewerWindow(src, default_scene(), size=(320, 240), fps=0, show_hud=False,
                      clock=lambda: t[0]) as win:  # fmt: skip
        win.frame(swap=False)
        assert face_of(win.read_pixels()[120, 160]) == (0, 0, 1)  # the front
        win._on_key(None, glfw.KEY_7, 0, glfw.PRESS, 0)  # top view
        win.frame(swap=False)
        assert face_of(win.read_pixels()[120, 160]) == (0, 1, 0)
        win._on_key(None, glfw.KEY_3, 0, glfw.PRESS, glfw.MOD_CONTROL)  # left view
        win.frame(swap=False)
        assert face_of(win.read_pixels()[120, 160]) == (-1, 0, 0)
        win._on_key(None, glfw.KEY_Z, 0, glfw.PRESS, 0)  # undo: the top view again
        win.frame(swap=False)
        assert face_of(win.read_pixels()[120, 160]) == (0, 1, 0)
        # double-click the cube's middle: its top face's centre becomes the pivot
        win._on_cursor(None, 160.0, 120.0)
        for _ in range(2):
            win._on_mouse_button(None, glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
            win._on_mouse_button(None, glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
            t[0] += 0.1
        assert src.pipeline.pivot == pytest.approx((0.0, 0.5, 0.0), abs=1e-9)
