"""`trackballd view --local`: the course's assignment as a program, no daemon.

The window's mouse drives a Pipeline in this process: left drag rotates, right
drag translates, middle drag or the wheel zooms (the Pipeline's default button
map), 'o' / Tab cycles the target through the objects and the eye, 'm'
steps through the modes (arcball, trackball, rolling, turntable), 't' turntable,
'r' resets; 1 / 3 / 7 snap to the front / right / top view (with Ctrl: back / left /
bottom), 9 iso, 'n' the nearest axis-aligned view, 'z' / 'y' undo / redo, space stops
a spin. While something moves on its own (a spin, a snap animation) each frame feeds
the pipeline a `Tick` from the injected clock. The scene (eye, objects, target) comes
from the configuration (`view_cmds.local_scene`).

Mouse events become the same `Reading` values a device produces, so the
window exercises the daemon's code path: the cursor as an `AbsolutePosition`
over the window's pixel range (the press point on the sphere matters for the
arcball, so absolute, not relative), the wheel as a `RelativeMotion`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from ..controller.config import PipelineConfig, Viewport
from ..controller.pipeline import Pipeline
from ..controller.pose import Pose
from ..devices.readings import AbsolutePosition, Reading, RelativeMotion, Tick
from ..geometry import RigTForm
from .sources import NAV_ACTIONS, Action, Snapshot, next_target, toggle_mode

LOCAL_DEVICE = "local-mouse"

Clock = Callable[[], int]


def local_config(viewport: Viewport | None = None) -> PipelineConfig:
    """Two cubes side by side, as in the course's assignment, and the default eye."""
    return PipelineConfig(
        viewport=viewport or Viewport(),
        objects=(RigTForm((-1.0, 0.0, 0.0)), RigTForm((1.0, 0.0, 0.0))),
        target=1,
    )


class MouseReadings:
    """Window mouse events -> stamped, numbered readings (sans-I/O; clock injected).

    Coordinates are framebuffer pixels from the top-left, y down: the HID
    convention (+y toward the user), so the window is just an absolute device
    whose logical range is its pixels, 0 .. size - 1 (the Pipeline maps that
    range onto the viewport's pixel centres, so pixel x lands on pixel x). The
    wheel is a separate relative device with no buttons, so it can never
    start a drag of its own.
    """

    def __init__(
        self,
        width: int,
        height: int,
        *,
        device_id: str = LOCAL_DEVICE,
        clock: Clock = time.monotonic_ns,
    ) -> None:
        self.device_id = device_id
        self.wheel_id = device_id + "-wheel"
        self.clock = clock
        self.width = width
        self.height = height
        self._seq = 0
        self._last: tuple[int, int, int] | None = None

    def resize(self, width: int, height: int) -> None:
        self.width, self.height = width, height

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def pointer(self, x: float, y: float, buttons: int) -> list[Reading]:
        # outside the window (a drag that left it) clamps to its edge
        xi = min(max(round(x), 0), self.width - 1)
        yi = min(max(round(y), 0), self.height - 1)
        key = (xi, yi, buttons)
        if key == self._last:
            return []  # sub-pixel jitter: nothing the pipeline could see
        self._last = key
        return [
            AbsolutePosition(
                x=xi,
                y=yi,
                x_min=0,
                x_max=self.width - 1,
                y_min=0,
                y_max=self.height - 1,
                touching=buttons != 0,
                buttons=buttons,
                t_ns=self.clock(),
                seq=self._next_seq(),
                device_id=self.device_id,
            )
        ]

    def scroll(self, clicks: float) -> list[Reading]:
        n = round(clicks)
        if n == 0:
            return []
        return [
            RelativeMotion(
                wheel=n,
                t_ns=self.clock(),
                seq=self._next_seq(),
                device_id=self.wheel_id,
            )
        ]


class LocalSource:
    """A ViewSource backed by a Pipeline in this process."""

    def __init__(
        self,
        config: PipelineConfig | None = None,
        *,
        clock: Clock = time.monotonic_ns,
        pipeline: Pipeline | None = None,
    ) -> None:
        self.config = config or local_config()
        self.pipeline = pipeline if pipeline is not None else Pipeline(self.config)
        vp = self.config.viewport
        self.clock = clock
        self.mouse = MouseReadings(vp.width, vp.height, clock=clock)
        self._newest: Pose | None = None
        self.poses_out = 0

    def feed(self, readings: list[Reading]) -> None:
        for r in readings:
            out = self.pipeline.feed(r)
            if out:
                self._newest = out[-1]
                self.poses_out += len(out)

    def poll(self) -> Snapshot:
        if self.pipeline.animating:  # a frame is this process's output rate
            self.feed([Tick(t_ns=self.clock())])
        return Snapshot(
            poses=dict(self.pipeline.poses()),
            newest_t_ns=None if self._newest is None else self._newest.t_ns,
            sphere=self.pipeline.sphere(),
            device=self.mouse.device_id,
            status="local",
            mode=self.pipeline.mode(self.mouse.device_id),
            target=self.pipeline.target,
            source="local",
        )

    def resize(self, viewport: Viewport) -> None:
        self.mouse.resize(viewport.width, viewport.height)
        self.pipeline.set_viewport(viewport)

    def action(self, action: Action) -> None:
        p = self.pipeline
        if action == "next_target":
            p.select_target(next_target(p.target, len(self.config.objects)))
        elif action == "toggle_mode":
            p.set_mode(toggle_mode(p.mode(self.mouse.device_id)))
        elif action == "reset":
            p.reset()
        elif action == "turntable":
            p.set_mode("turntable")
        elif action == "snap" or action.startswith("view_"):
            view = "nearest" if action == "snap" else action[len("view_") :]
            self.feed_poses(p.snap(view, t_ns=self.clock()))
        elif action in NAV_ACTIONS:
            self.feed_poses(p.navigate(action))

    def feed_poses(self, out: list[Pose]) -> None:
        if out:
            self._newest = out[-1]
            self.poses_out += len(out)

    def pointer(self, x: float, y: float, buttons: int) -> None:
        self.feed(self.mouse.pointer(x, y, buttons))

    def scroll(self, clicks: float) -> None:
        self.feed(self.mouse.scroll(clicks))

    def set_pivot(self, point: tuple[float, float, float] | None) -> None:
        self.pipeline.set_pivot(point)

    def close(self) -> None:
        pass
