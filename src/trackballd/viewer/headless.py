"""Headless rendering: an EGL standalone context, an offscreen framebuffer, PNG / GIF output.

No display is needed (Mesa's llvmpipe through EGL), so CI and `trackballd
render` / `trackballd demo` without a display use exactly the Renderer the
window uses.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import TextIO

import moderngl
import numpy as np
from numpy.typing import NDArray
from PIL import Image

from ..controller.config import Viewport
from ..errors import TrackballdError
from .renderer import FrameState, Renderer
from .scene import Scene, default_scene


def release_current_egl() -> None:
    """Leave no EGL context current on this thread.

    libglvnd refuses to make a GLX context current while an EGL one is
    (BadAccess, which Xlib's default handler turns into exit()), so a window
    opened later in the same thread would kill the process. Headless contexts
    are therefore made current only inside `with ctx:` blocks.
    """
    name = ctypes.util.find_library("EGL") or "libEGL.so.1"
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        return
    lib.eglGetCurrentContext.restype = ctypes.c_void_p
    lib.eglGetCurrentDisplay.restype = ctypes.c_void_p
    lib.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
    if lib.eglGetCurrentContext():
        lib.eglMakeCurrent(lib.eglGetCurrentDisplay(), None, None, None)


def create_egl_context() -> moderngl.Context:
    """A standalone OpenGL 3.3 context through EGL, or a TrackballdError saying what to install.

    The context is not left current: use it inside `with ctx:` (HeadlessRenderer does).
    """
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    except Exception as e:  # glcontext raises plain Exception with the loader's message
        raise TrackballdError(
            f"cannot create a headless OpenGL context through EGL ({e}); "
            "install Mesa's EGL and DRI drivers (Debian: libegl1 libgl1-mesa-dri)"
        ) from e
    release_current_egl()
    return ctx


class Offscreen:
    """Colour + depth renderbuffers of one size; optional multisampling resolved on read."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int, samples: int = 0) -> None:
        if width <= 0 or height <= 0:
            raise ValueError(f"offscreen size must be positive, got {width}x{height}")
        if samples > ctx.max_samples:
            # moderngl only says "the number of samples is invalid".
            renderer = ctx.info.get("GL_RENDERER", "") or "this GL context"
            raise TrackballdError(
                f"--samples {samples}: {renderer} supports at most {ctx.max_samples} "
                "(0 turns multisampling off)"
            )
        self.ctx = ctx
        self.size = (width, height)
        self._color = ctx.renderbuffer((width, height), 4, samples=samples)
        self._depth = ctx.depth_renderbuffer((width, height), samples=samples)
        self.fbo = ctx.framebuffer(color_attachments=[self._color], depth_attachment=self._depth)
        self._resolve: moderngl.Framebuffer | None = None
        if samples:
            self._resolve_rb = ctx.renderbuffer((width, height), 4)
            self._resolve = ctx.framebuffer(color_attachments=[self._resolve_rb])

    def read_array(self) -> NDArray[np.uint8]:
        """(height, width, 3) RGB, row 0 at the top (image order, not GL's)."""
        src = self.fbo
        if self._resolve is not None:
            self.ctx.copy_framebuffer(self._resolve, self.fbo)
            src = self._resolve
        w, h = self.size
        raw = src.read(components=3, alignment=1)
        return np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()

    def release(self) -> None:
        for obj in (self.fbo, self._color, self._depth, self._resolve):
            if obj is not None:
                obj.release()
        if self._resolve is not None:
            self._resolve_rb.release()


class HeadlessRenderer:
    """EGL context + Renderer + offscreen target. A context manager; `close()` is idempotent."""

    def __init__(
        self,
        scene: Scene | None = None,
        size: tuple[int, int] = (640, 480),
        *,
        fovy_deg: float = 60.0,
        samples: int = 0,
        ctx: moderngl.Context | None = None,
    ) -> None:
        self._own_ctx = ctx is None
        self.ctx = ctx if ctx is not None else create_egl_context()
        try:
            width, height = size
            self.scene = scene or default_scene()
            with self.ctx:
                self.renderer = Renderer(
                    self.ctx, self.scene, Viewport(width=width, height=height, fovy_deg=fovy_deg)
                )
                self.target = Offscreen(self.ctx, width, height, samples)
        except BaseException:
            if self._own_ctx:
                self.ctx.release()
            raise
        self._closed = False

    @property
    def viewport(self) -> Viewport:
        return self.renderer.viewport

    def draw(self, frame: FrameState) -> None:
        """Draw without reading back (benchmarks; `finish()` waits for it)."""
        with self.ctx:
            self.renderer.draw(frame, self.target.fbo)

    def render_array(self, frame: FrameState) -> NDArray[np.uint8]:
        with self.ctx:
            self.renderer.draw(frame, self.target.fbo)
            return self.target.read_array()

    def render(self, frame: FrameState) -> Image.Image:
        return Image.fromarray(self.render_array(frame), "RGB")

    def finish(self) -> None:
        with self.ctx:
            self.ctx.finish()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with self.ctx:
            self.target.release()
            self.renderer.release()
        if self._own_ctx:
            self.ctx.release()

    def __enter__(self) -> HeadlessRenderer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


# ----- output -----------------------------------------------------------


class Progress:
    """A one-line progress bar on a TTY; silent otherwise (logs and CI stay clean)."""

    def __init__(self, total: int, label: str = "", stream: TextIO | None = None) -> None:
        self.total = max(1, total)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0

    def update(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / self.total)
        bar = "#" * filled + "-" * (width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def is_gif_path(out: str | Path) -> bool:
    return str(out).lower().endswith(".gif")


_OTHER_MEDIA = (".png", ".jpg", ".jpeg", ".webp", ".bmp", ".tif", ".tiff", ".apng", ".mp4")


def check_frames_out(out: str | Path) -> Path:
    """The one rule for where `render` and `demo` write: OUT.gif (an animated GIF) or a
    directory for PNG frames, in a directory that exists (nothing is created above OUT).
    Checked before any work is done; raises `TrackballdError`."""
    out = Path(out)
    if out.suffix.lower() in _OTHER_MEDIA and not out.is_dir():
        raise TrackballdError(
            f"{out}: want OUT.gif (an animated GIF) or a directory for PNG frames; "
            f"a name ending in {out.suffix} would become a directory"
        )
    parent = out.absolute().parent
    if not parent.is_dir():
        raise TrackballdError(f"{out}: directory {parent} does not exist")
    if not is_gif_path(out) and out.exists() and not out.is_dir():
        raise TrackballdError(
            f"{out}: exists and is not a directory (give a .gif file or a directory)"
        )
    return out


def gif_durations_ms(n: int, fps: float) -> list[int]:
    """Per-frame GIF delays (GIF counts in 1/100 s) whose sum keeps to n / fps: each frame
    ends at the nearest centisecond of its true end, so the rounding never accumulates
    (15 fps is 7, 7, 6, ... cs, not 7 cs each, which would play 5 % fast or slow)."""
    ends = [round((k + 1) * 100.0 / fps) for k in range(n)]
    out, prev = [], 0
    for e in ends:
        out.append(max(1, e - prev) * 10)
        prev = max(prev + 1, e)
    return out


def _gif_frame(img: Image.Image, k: int) -> Image.Image:
    """A palette frame that Pillow's GIF writer will not merge with its neighbour.

    Pillow drops a frame identical to the previous one (adding its delay),
    which would make a still stretch of a replay lose frames. Each frame's
    adaptive palette (the scene's few hues survive it well) gets two extra
    entries, both the colour of pixel (0, 0), and that pixel alternates
    between them: the same picture, different palette indices.
    """
    p = img.convert("RGB").convert("P", palette=Image.Palette.ADAPTIVE, colors=254)
    pal = (p.getpalette() or [])[: 254 * 3]
    pal += [0] * (254 * 3 - len(pal))
    i0 = p.getpixel((0, 0))
    idx = int(i0) if isinstance(i0, int) else 0
    rgb = pal[3 * idx : 3 * idx + 3]
    p.putpalette(pal + rgb + rgb)
    p.putpixel((0, 0), 254 + (k % 2))
    return p


def write_frames(
    frames: Iterable[Image.Image],
    out: str | Path,
    fps: float,
    *,
    on_frame: Callable[[], None] | None = None,
) -> int:
    """Write frames as an animated GIF (when `out` ends in .gif) or numbered PNGs in a directory.

    GIF stores delays in 1/100 s; the remainders are carried (`gif_durations_ms`), so
    playback keeps to `fps`. Returns the number of frames given.
    """
    out = check_frames_out(out)
    if is_gif_path(out):
        images: list[Image.Image] = []
        for k, img in enumerate(frames):
            images.append(_gif_frame(img, k))
            if on_frame:
                on_frame()
        if not images:
            raise TrackballdError(f"{out}: no frames to write")
        images[0].save(
            out,
            save_all=True,
            append_images=images[1:],
            duration=gif_durations_ms(len(images), fps),
            loop=0,
            disposal=1,
            optimize=False,  # palette optimisation would fold the two twin entries into one
        )
        return len(images)
    out.mkdir(exist_ok=True)
    n = 0
    for n, img in enumerate(frames, start=1):
        img.save(out / f"frame_{n - 1:05d}.png")
        if on_frame:
            on_frame()
    if n == 0:
        raise TrackballdError(f"{out}: no frames to write")
    return n


def render_frames(
    renderer: HeadlessRenderer, frames: Sequence[FrameState]
) -> Iterable[Image.Image]:
    for f in frames:
        yield renderer.render(f)
