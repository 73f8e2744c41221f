"""The glfw window: draws the newest state of its source every frame at a capped rate.

The cap matters: uncapped, Mesa's llvmpipe renders as fast as it can and
takes most of a small machine's CPU from the daemon feeding it. Vsync caps it
on a real display; Xvfb and some drivers have none, so frames are also paced
by a deadline, waiting in `glfw.wait_events_timeout` (input stays live).
"""

from __future__ import annotations

import logging
import os
import re
import time
import warnings
from collections.abc import Callable
from dataclasses import replace
from types import TracebackType
from typing import Any

import moderngl
import numpy as np
from numpy.typing import NDArray

from ..controller.config import Viewport
from ..errors import TrackballdError
from ..geometry import RigTForm
from .hud import HudInfo
from .pick import DoubleClick, pick_point
from .renderer import FrameState, Renderer
from .scene import Scene
from .sources import Action, ViewSource

log = logging.getLogger(__name__)

HUD_PERIOD_S = 0.25  # HUD text refresh: readable numbers, and Pillow is not free


def _glfw_words(message: Warning | str) -> str:
    """A GLFWError's text without its code and bytes repr: "X11: Failed to open display :9"."""
    text = str(message)
    m = re.fullmatch(r"\(\d+\) b(['\"])(.*)\1", text)
    return m.group(2) if m else text


def has_display() -> bool:
    """A window can be tried: X11 or Wayland is advertised in the environment."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class FrameClock:
    """Frame pacing and fps measurement. `clock` is injectable (seconds, monotonic)."""

    def __init__(self, fps: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.period = 1.0 / fps if fps > 0 else 0.0
        self.clock = clock
        self._next = clock()
        self._count = 0
        self._window_start = self._next
        self.fps: float | None = None

    def remaining(self) -> float:
        """Seconds until the next frame is due (0 when due or uncapped)."""
        if self.period == 0.0:
            return 0.0
        return max(0.0, self._next - self.clock())

    def tick(self) -> None:
        """A frame was shown: schedule the next, and update the measured rate."""
        now = self.clock()
        if self.period:
            self._next += self.period
            if self._next < now - self.period:
                self._next = now  # fell behind (a stall): don't sprint to catch up
        self._count += 1
        elapsed = now - self._window_start
        if elapsed >= 0.5:
            self.fps = self._count / elapsed
            self._count = 0
            self._window_start = now


class ViewerWindow:
    """One glfw window, one moderngl context, one Renderer, one source.

    `open()` / `close()` (or a with-block), then `run()`; tests call `frame()`
    and `read_pixels()` directly.
    """

    def __init__(
        self,
        source: ViewSource,
        scene: Scene,
        *,
        size: tuple[int, int] = (960, 720),
        fps: float = 60.0,
        fovy_deg: float = 60.0,
        title: str = "trackballd",
        vsync: bool = True,
        show_hud: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.source = source
        self.scene = scene
        self.size = size
        self.fovy_deg = fovy_deg
        self.title = title
        self.vsync = vsync
        self.show_hud = show_hud
        self.frames = FrameClock(fps, clock)
        self._clock = clock
        self._glfw: Any = None
        self._win: Any = None
        self.ctx: moderngl.Context | None = None
        self.renderer: Renderer | None = None
        self._buttons = 0
        self._cursor = (0.0, 0.0)
        self._double = DoubleClick(clock)
        self._last_poses: dict[int, RigTForm] = {}
        self._pending_viewport: Viewport | None = None
        self._hud_lines: tuple[str, ...] | None = None
        self._hud_due = 0.0
        self.frame_count = 0

    # ----- lifecycle ----------------------------------------------------
    def open(self) -> None:
        import glfw

        self._glfw = glfw
        # glfw reports its errors as warnings naming its site-packages file; the reason
        # belongs in our one error line instead.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ok = glfw.init()
        if not ok:
            why = "; ".join(_glfw_words(w.message) for w in caught) or "glfw found no display"
            raise TrackballdError(
                f"cannot open a window on DISPLAY={os.environ.get('DISPLAY', '')!r}: {why}; "
                "use 'trackballd render' for headless output"
            )
        try:
            glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
            glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
            glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
            glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
            w, h = self.size
            win = glfw.create_window(w, h, self.title, None, None)
            if not win:
                raise TrackballdError("cannot open a window: no OpenGL 3.3 context on this display")
            self._win = win
            glfw.make_context_current(win)
            glfw.swap_interval(1 if self.vsync else 0)
            self.ctx = moderngl.create_context(require=330)
            fw, fh = glfw.get_framebuffer_size(win)
            vp = Viewport(width=max(1, fw), height=max(1, fh), fovy_deg=self.fovy_deg)
            self.renderer = Renderer(self.ctx, self.scene, vp)
            self._pending_viewport = vp
            glfw.set_framebuffer_size_callback(win, self._on_fb_size)
            glfw.set_key_callback(win, self._on_key)
            glfw.set_mouse_button_callback(win, self._on_mouse_button)
            glfw.set_cursor_pos_callback(win, self._on_cursor)
            glfw.set_scroll_callback(win, self._on_scroll)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self._glfw is None:
            return
        glfw = self._glfw
        if self.renderer is not None:
            self.renderer.release()
            self.renderer = None
        if self.ctx is not None:
            self.ctx.release()
            self.ctx = None
        if self._win is not None:
            glfw.destroy_window(self._win)
            self._win = None
        glfw.terminate()
        self._glfw = None

    def __enter__(self) -> ViewerWindow:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def should_close(self) -> bool:
        return self._win is None or bool(self._glfw.window_should_close(self._win))

    # ----- frames -------------------------------------------------------
    def frame(self, *, swap: bool = True) -> FrameState:
        """Poll the source once and draw it. `swap=False` keeps the back buffer readable."""
        if self.renderer is None:
            raise TrackballdError("the window is not open")
        if self._pending_viewport is not None:
            # Resizes are coalesced: one viewport message per frame at most.
            vp = self._pending_viewport
            self._pending_viewport = None
            self.renderer.set_viewport(vp)
            self.source.resize(vp)
        snap = self.source.poll()
        self._last_poses = snap.poses
        now = self._clock()
        if self.show_hud and (self._hud_lines is None or now >= self._hud_due):
            age = None
            if snap.newest_t_ns is not None:
                age = (time.monotonic_ns() - snap.newest_t_ns) / 1e6
            self._hud_lines = HudInfo(
                fps=self.frames.fps,
                pose_age_ms=age,
                device=snap.device,
                status=snap.status,
                mode=snap.mode,
                target=snap.target,
                source=snap.source,
            ).lines()
            self._hud_due = now + HUD_PERIOD_S
        state = FrameState(
            poses=snap.poses,
            sphere=snap.sphere,
            hud=self._hud_lines if self.show_hud else None,
        )
        self.renderer.draw(state)
        if swap:
            self._glfw.swap_buffers(self._win)
        self.frames.tick()
        self.frame_count += 1
        return state

    def read_pixels(self) -> NDArray[np.uint8]:
        """The back buffer as (height, width, 3) RGB, row 0 at the top."""
        if self.ctx is None or self.renderer is None:
            raise TrackballdError("the window is not open")
        vp = self.renderer.viewport
        raw = self.ctx.screen.read(viewport=(0, 0, vp.width, vp.height), components=3, alignment=1)
        return np.frombuffer(raw, dtype=np.uint8).reshape(vp.height, vp.width, 3)[::-1].copy()

    def pump(self, timeout_s: float = 0.0) -> None:
        """Handle pending window events, waiting up to `timeout_s` for one."""
        if timeout_s > 0.0:
            self._glfw.wait_events_timeout(timeout_s)
        else:
            self._glfw.poll_events()

    def run(self, max_frames: int | None = None) -> int:
        """Draw until the window is closed (or `max_frames`); returns frames drawn."""
        drawn = 0
        while not self.should_close and (max_frames is None or drawn < max_frames):
            # Sleep in the event wait until the frame is due, so input is
            # handled promptly and the CPU is idle between frames.
            while (rem := self.frames.remaining()) > 0.0:
                self.pump(rem)
                if self.should_close:
                    return drawn
            self.pump()
            self.frame()
            drawn += 1
        return drawn

    # ----- input --------------------------------------------------------
    def _to_pixels(self, x: float, y: float) -> tuple[float, float]:
        # Cursor positions are in screen coordinates; the viewport is in
        # framebuffer pixels (they differ on HiDPI displays).
        glfw = self._glfw
        ww, wh = glfw.get_window_size(self._win)
        fw, fh = glfw.get_framebuffer_size(self._win)
        sx = fw / ww if ww else 1.0
        sy = fh / wh if wh else 1.0
        return (x * sx, y * sy)

    def _on_fb_size(self, _win: object, width: int, height: int) -> None:
        if width > 0 and height > 0 and self.renderer is not None:
            self._pending_viewport = replace(self.renderer.viewport, width=width, height=height)

    def _on_key(self, _win: object, key: int, _scancode: int, action: int, mods: int) -> None:
        glfw = self._glfw
        if action != glfw.PRESS:
            return
        act: Action | None = None
        ctrl = bool(mods & glfw.MOD_CONTROL)
        views: dict[int, tuple[Action, Action]] = {  # Blender's numpad views
            glfw.KEY_1: ("view_front", "view_back"),
            glfw.KEY_KP_1: ("view_front", "view_back"),
            glfw.KEY_3: ("view_right", "view_left"),
            glfw.KEY_KP_3: ("view_right", "view_left"),
            glfw.KEY_7: ("view_top", "view_bottom"),
            glfw.KEY_KP_7: ("view_top", "view_bottom"),
        }
        keys: dict[int, Action] = {
            glfw.KEY_9: "view_iso",
            glfw.KEY_KP_9: "view_iso",
            glfw.KEY_N: "snap",
            glfw.KEY_Z: "undo",
            glfw.KEY_Y: "redo",
            glfw.KEY_SPACE: "stop_spin",
            glfw.KEY_T: "turntable",
        }
        if key in (glfw.KEY_ESCAPE, glfw.KEY_Q):
            glfw.set_window_should_close(self._win, True)
        elif key in (glfw.KEY_O, glfw.KEY_TAB):
            act = "next_target"
        elif key == glfw.KEY_M:
            act = "toggle_mode"
        elif key == glfw.KEY_R:
            act = "reset"
        elif key == glfw.KEY_H:
            self.show_hud = not self.show_hud
        elif key in views:
            act = views[key][1 if ctrl else 0]
        elif key in keys:
            act = keys[key]
        if act is not None:
            self.source.action(act)
            self._hud_lines = None  # show the change now

    def _on_mouse_button(self, _win: object, button: int, action: int, _mods: int) -> None:
        if not 0 <= button < 8:
            return
        bit = 1 << button  # glfw: 0 left, 1 right, 2 middle; the readings' bit order
        if action == self._glfw.PRESS:
            self._buttons |= bit
            if button == 0 and self._double.press(*self._cursor):
                self.pick_pivot(*self._cursor)
        elif action == self._glfw.RELEASE:
            self._buttons &= ~bit
        self.source.pointer(*self._cursor, self._buttons)

    def pick_pivot(self, x: float, y: float) -> tuple[float, float, float] | None:
        """Double-click: the surface point under framebuffer point (x, y) becomes the
        pivot (a miss changes nothing)."""
        if self.renderer is None:
            return None
        eye, objs = self.renderer.eye_and_objects(self._last_poses)
        p = pick_point(
            x, y, self.renderer.viewport, eye, dict(objs), self.scene.model, self.scene.scale
        )
        if p is not None:
            self.source.set_pivot(p)
            self._hud_lines = None
        return p

    def _on_cursor(self, _win: object, x: float, y: float) -> None:
        self._cursor = self._to_pixels(x, y)
        self.source.pointer(*self._cursor, self._buttons)

    def _on_scroll(self, _win: object, _dx: float, dy: float) -> None:
        self.source.scroll(dy)
