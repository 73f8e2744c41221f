"""A short GIF of the controller at work, rendered headless (for `trackballd demo` with no display).

Readings come from `trackballd.devices.sim.device` when it exists, else from
the scripted mouse gestures below; either way they go through a real
Pipeline, and every frame shows its poses and sphere at that instant.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

from PIL import Image

from ..controller.config import Viewport
from ..devices.readings import Reading
from .headless import HeadlessRenderer, Progress, write_frames
from .local import LocalSource, MouseReadings, local_config
from .renderer import FrameState
from .scene import default_scene

EVENT_RATE_HZ = 125  # a USB mouse's default polling rate


class _StepClock:
    def __init__(self) -> None:
        self.t_ns = 0

    def __call__(self) -> int:
        return self.t_ns


def scripted_gestures(
    width: int, height: int, sphere: tuple[float, float, float], seconds: float
) -> Iterator[Reading]:
    """Mouse drags over the window: arcball strokes, a right-drag, wheel zoom, then back.

    `sphere` is (cx, cy, r) in window coordinates (y up), as the Pipeline reports it.
    """
    clock = _StepClock()
    mouse = MouseReadings(width, height, clock=clock)
    cx, cy_up, r = sphere
    cy = height - cy_up  # readings are y down
    dt = 1_000_000_000 // EVENT_RATE_HZ
    n = max(8, int(seconds * EVENT_RATE_HZ))

    def at(i: int) -> int:
        clock.t_ns = i * dt
        return i

    # (fraction of the run, what): rotate strokes for 60 %, translate 15 %, zoom 25 %.
    i = 0
    strokes = [(-0.7, 0.0, 0.7, 0.0), (0.0, -0.6, 0.0, 0.6), (-0.5, 0.5, 0.5, -0.5)]
    per = int(0.6 * n) // len(strokes)
    for x0, y0, x1, y1 in strokes:
        for k in range(per):
            a = k / max(1, per - 1)
            # ease in and out so the motion reads well at GIF frame rates
            e = 0.5 - 0.5 * math.cos(math.pi * a)
            x = cx + r * (x0 + (x1 - x0) * e)
            y = cy + r * (y0 + (y1 - y0) * e)
            buttons = 0b001 if 0 < k < per - 1 else 0
            yield from mouse.pointer(x, y, buttons)
            i = at(i + 1)
    per = int(0.15 * n)
    for k in range(per):
        a = math.sin(math.pi * k / max(1, per - 1))
        buttons = 0b010 if 0 < k < per - 1 else 0
        yield from mouse.pointer(cx + 0.5 * r * a, cy - 0.3 * r * a, buttons)
        i = at(i + 1)
    rest = n - i
    for k in range(rest):
        if k % 6 == 0:
            yield from mouse.scroll(1 if k < rest // 2 else -1)
        i = at(i + 1)


def _simulated_readings(seconds: float) -> Iterator[Reading] | None:
    try:
        from ..devices.sim.device import SimulatedDevice
    except ImportError:
        return None
    dev = SimulatedDevice()
    return iter(dev.generate(seconds))


def demo_gif(
    path: str | Path,
    seconds: float = 4.0,
    *,
    size: tuple[int, int] = (480, 360),
    fps: float = 20.0,
    use_simulated: bool = True,
    progress: TextIO | None = None,
) -> Path:
    """Render `seconds` of a Pipeline driven by generated input to an animated GIF at `path`."""
    out = Path(path)
    width, height = size
    config = local_config(Viewport(width=width, height=height))
    source = LocalSource(config)
    readings: Iterator[Reading] | None = _simulated_readings(seconds) if use_simulated else None
    if readings is None:
        readings = scripted_gestures(width, height, source.pipeline.sphere(), seconds)
    pending = list(readings)
    pending.sort(key=lambda r: r.t_ns)
    t0 = pending[0].t_ns if pending else 0
    n_frames = max(1, int(seconds * fps))
    bar = Progress(n_frames, f"rendering {out}", progress)
    with HeadlessRenderer(default_scene(config.objects), size) as r:

        def images() -> Iterator[Image.Image]:
            j = 0
            for k in range(n_frames):
                t = t0 + round(k * 1e9 / fps)
                while j < len(pending) and pending[j].t_ns <= t:
                    source.feed([pending[j]])
                    j += 1
                snap = source.poll()
                yield r.render(
                    FrameState(
                        poses=snap.poses,
                        sphere=snap.sphere,
                        hud=(f"trackballd demo   {k / fps:5.2f} s", f"mode {snap.mode}"),
                    )
                )

        write_frames(images(), out, fps, on_frame=bar.update)
    return out
