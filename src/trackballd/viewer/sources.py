"""Where a window's poses come from: the daemon's stream, or a local Pipeline (local.py).

A source is polled once per frame for a `Snapshot` of the newest state (never
a queue), and told about resizes, key actions and pointer events. Sources
hold no GL state, so they are tested without a window.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal, Protocol

from ..controller.config import MODES, Mode, PipelineConfig, Viewport
from ..controller.pose import EYE_TARGET, Pose
from ..errors import ProtocolError
from ..geometry import RigTForm
from .viewmath import Sphere, arcball_sphere

Action = Literal[
    "next_target",
    "toggle_mode",
    "reset",
    "turntable",
    "snap",
    "view_front",
    "view_back",
    "view_left",
    "view_right",
    "view_top",
    "view_bottom",
    "view_iso",
    "undo",
    "redo",
    "stop_spin",
]
NAV_ACTIONS: tuple[str, ...] = ("undo", "redo", "stop_spin")
Clock = Callable[[], int]

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Snapshot:
    poses: dict[int, RigTForm]
    newest_t_ns: int | None = None  # stamp of the newest pose, for the HUD's pose age
    sphere: Sphere | None = None
    device: str = ""
    status: str = ""
    mode: str = ""
    target: int | None = None
    source: str = ""


class ViewSource(Protocol):
    def poll(self) -> Snapshot: ...

    def resize(self, viewport: Viewport) -> None: ...

    def action(self, action: Action) -> None: ...

    def pointer(self, x: float, y: float, buttons: int) -> None:
        """Cursor at (x, y) pixels from the top-left (y down), with the buttons held."""

    def scroll(self, clicks: float) -> None: ...

    def set_pivot(self, point: tuple[float, float, float] | None) -> None:
        """Rotations turn about this world point (None: each target's origin)."""

    def close(self) -> None: ...


def next_target(current: int, n_objects: int) -> int:
    """Cycle object 1, 2, ..., n, then the eye (0), then object 1 again."""
    if n_objects <= 0:
        return EYE_TARGET
    if current == EYE_TARGET:
        return 1
    return current + 1 if current < n_objects else EYE_TARGET


def toggle_mode(mode: str) -> Mode:
    """The next of the controller's modes (`m`): arcball, trackball, rolling, ..., arcball."""
    i = MODES.index(mode) if mode in MODES else -1
    return MODES[(i + 1) % len(MODES)]


class PoseClientLike(Protocol):
    """The part of `trackballd.stream.PoseClient` the viewer uses."""

    @property
    def connected(self) -> bool: ...

    @property
    def status(self) -> Mapping[str, object]: ...

    def latest(self) -> Mapping[int, Pose]: ...

    def send_viewport(
        self, width: int, height: int, fovy_deg: float, eye: RigTForm | None = None
    ) -> object: ...

    def reset(self) -> object: ...

    def select_target(self, target: int) -> object: ...

    def set_mode(self, mode: str) -> object: ...

    def navigate(
        self, action: str, view: str | None = None, pivot: tuple[float, float, float] | None = None
    ) -> object: ...

    def close(self) -> object: ...


class StreamSource:
    """Poses from the daemon through a PoseClient (which reconnects by itself).

    The sphere is computed here from the streamed poses with the controller's
    sizing rule, around the target this viewer last selected. Control requests
    that fail because the daemon is away are logged, not raised: the window
    keeps drawing the last poses and the client reconnects.
    """

    def __init__(
        self,
        client: PoseClientLike,
        *,
        name: str = "daemon",
        config: PipelineConfig | None = None,
    ) -> None:
        self.client = client
        self.name = name
        cfg = config or PipelineConfig()
        self._radius_fraction = cfg.sphere_radius
        self._default_eye = cfg.eye
        self._n_objects = len(cfg.objects)
        self.viewport = cfg.viewport
        self.target = cfg.target
        self.mode: Mode = cfg.mapping.mode
        self.failed_requests = 0

    def poll(self) -> Snapshot:
        latest = dict(self.client.latest())  # non-blocking: whatever arrived last
        # the daemon's scene as it was when we connected (every target, moved or not),
        # under what has been streamed since
        poses = dict(getattr(self.client, "scene", None) or {})
        poses.update((t, p.rbt) for t, p in latest.items())
        newest = max(latest.values(), key=lambda p: p.t_ns, default=None)
        state = getattr(self.client, "state", None)
        pivot = None
        if state is not None:  # the daemon's word, not this viewer's last requests
            self.target = state.target
            self.mode = state.mode
            self._n_objects = state.n_targets - 1
            pivot = state.pivot
        self._n_objects = max(self._n_objects, max(poses, default=0))
        eye = poses.get(EYE_TARGET, self._default_eye)
        vp = self.viewport
        sphere: Sphere | None
        if pivot is None and self.target == EYE_TARGET:
            # the controller's ball for the eye sits at the window centre
            r = self._radius_fraction * min(vp.width, vp.height)
            sphere = ((vp.width - 1) / 2.0, (vp.height - 1) / 2.0, r)
        else:
            centre = RigTForm(pivot) if pivot is not None else poses.get(self.target, RigTForm())
            sphere = arcball_sphere(eye, centre, vp, self._radius_fraction)
        device = "" if newest is None else newest.device_id
        return Snapshot(
            poses=poses,
            newest_t_ns=None if newest is None else newest.t_ns,
            sphere=sphere,
            device=device,
            status=self._status(device),
            mode=self.mode,
            target=self.target,
            source=self.name,
        )

    def _status(self, device: str) -> str:
        if not self.client.connected:
            return "no daemon"
        st = self.client.status.get(device)
        return str(getattr(st, "status", "connected"))

    def _request(self, what: str, fn: Callable[[], object]) -> None:
        try:
            fn()
        except ProtocolError as e:
            self.failed_requests += 1
            log.warning("%s not sent to the daemon: %s", what, e)

    def resize(self, viewport: Viewport) -> None:
        self.viewport = viewport
        # The daemon's sphere must match what the user sees.
        self._request(
            "viewport",
            lambda: self.client.send_viewport(viewport.width, viewport.height, viewport.fovy_deg),
        )

    def action(self, action: Action) -> None:
        if action == "next_target":
            self.target = next_target(self.target, self._n_objects)
            target = self.target
            self._request("target", lambda: self.client.select_target(target))
        elif action == "toggle_mode":
            self.mode = toggle_mode(self.mode)
            mode = self.mode
            self._request("mode", lambda: self.client.set_mode(mode))
        elif action == "reset":
            self._request("reset", self.client.reset)
        elif action == "turntable":
            self.mode = "turntable"
            self._request("mode", lambda: self.client.set_mode("turntable"))
        elif action == "snap" or action.startswith("view_"):
            view = "nearest" if action == "snap" else action[len("view_") :]
            self._request("snap", lambda: self.client.navigate("snap", view))
        elif action in NAV_ACTIONS:
            self._request(action, lambda: self.client.navigate(action))

    def pointer(self, x: float, y: float, buttons: int) -> None:
        pass  # the daemon's devices move things; the window's mouse does not

    def scroll(self, clicks: float) -> None:
        pass

    def set_pivot(self, point: tuple[float, float, float] | None) -> None:
        if point is None:
            self._request("pivot", lambda: self.client.navigate("clear_pivot"))
        else:
            self._request("pivot", lambda: self.client.navigate("pivot", None, point))

    def close(self) -> None:
        self.client.close()


def monotonic_clock() -> int:
    return time.monotonic_ns()
