"""The moderngl viewer: live window, local mouse mode, headless PNG / GIF rendering.

Names are loaded on first use, so `import trackballd.viewer` costs nothing
and needs no GL library until something is drawn:

    from trackballd.viewer import demo_gif, render_poses, HeadlessRenderer
"""

from __future__ import annotations

from .. import _lazy

TYPE_CHECKING = False  # not typing's: see trackballd._lazy
if TYPE_CHECKING:
    from .demo import demo_gif
    from .headless import HeadlessRenderer, create_egl_context, write_frames
    from .hud import HudInfo
    from .local import LocalSource, MouseReadings
    from .playback import read_poses, sample_poses
    from .render import render_poses
    from .renderer import FrameState, Renderer
    from .scene import MeshData, Scene, default_scene, load_mesh, model_scene
    from .sources import Snapshot, StreamSource
    from .viewmath import arcball_sphere, model_view
    from .window import ViewerWindow, has_display

__getattr__, __dir__ = _lazy.exports(
    __name__,
    {
        "demo": "demo_gif",
        "renderer": "FrameState Renderer",
        "headless": "HeadlessRenderer create_egl_context write_frames",
        "render": "render_poses",
        "playback": "read_poses sample_poses",
        "scene": "Scene MeshData default_scene load_mesh model_scene",
        "window": "ViewerWindow has_display",
        "local": "LocalSource MouseReadings",
        "sources": "StreamSource Snapshot",
        "hud": "HudInfo",
        "viewmath": "arcball_sphere model_view",
    },
)

__all__ = [
    "FrameState",
    "HeadlessRenderer",
    "HudInfo",
    "LocalSource",
    "MeshData",
    "MouseReadings",
    "Renderer",
    "Scene",
    "Snapshot",
    "StreamSource",
    "ViewerWindow",
    "arcball_sphere",
    "create_egl_context",
    "default_scene",
    "demo_gif",
    "has_display",
    "load_mesh",
    "model_scene",
    "model_view",
    "read_poses",
    "render_poses",
    "sample_poses",
    "write_frames",
]
