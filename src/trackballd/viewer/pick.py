"""Double-click to pick the surface point under the cursor (three.js ArcballControls'
focus): the viewer makes it the daemon's (or the local pipeline's) pivot.

On the CPU, from the same mesh, scale and poses the renderer draws: the ray through
the cursor is cast in each object's own coordinates against every triangle
(Moller-Trumbore, vectorised), the nearest hit in front of the eye wins.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from ..controller.config import Viewport
from ..controller.pose import EYE_TARGET
from ..geometry import RigTForm
from .scene import MeshData
from .viewmath import projection

DOUBLE_CLICK_S = 0.35
DOUBLE_CLICK_PX = 4.0


def cursor_ray_eye(x: float, y: float, viewport: Viewport) -> np.ndarray:
    """Eye-space direction through framebuffer point (x, y) from the top-left, y down
    (pixel i spans [i, i + 1), as GL's window coordinates)."""
    p = projection(viewport)
    ndc_x = 2.0 * x / viewport.width - 1.0
    ndc_y = 1.0 - 2.0 * y / viewport.height
    return np.array([ndc_x / p[0, 0], ndc_y / p[1, 1], -1.0])


def _hit(origin: np.ndarray, d: np.ndarray, mesh: MeshData, eps: float = 1e-12) -> float | None:
    """Smallest t > 0 with origin + t d on a triangle of `mesh` (model coordinates)."""
    tri = mesh.positions.astype(np.float64)[mesh.indices.astype(np.int64)]  # (T, 3, 3)
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pvec = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, pvec)
    ok = np.abs(det) > eps
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = origin - v0
    u = np.einsum("ij,ij->i", tvec, pvec) * inv
    qvec = np.cross(tvec, e1)
    v = (qvec @ d) * inv
    t = np.einsum("ij,ij->i", e2, qvec) * inv
    good = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t > eps)
    if not good.any():
        return None
    return float(t[good].min())


def pick_point(
    x: float,
    y: float,
    viewport: Viewport,
    eye: RigTForm,
    objects: Mapping[int, RigTForm],
    mesh: MeshData,
    scale: float = 1.0,
) -> tuple[float, float, float] | None:
    """The world point of the nearest surface under framebuffer point (x, y), or None."""
    d_eye = cursor_ray_eye(x, y, viewport)
    o_world = np.array(eye.t, dtype=np.float64)
    d_world = np.array(eye.r.apply(tuple(d_eye)))
    best: float | None = None
    for target, pose in objects.items():
        if target == EYE_TARGET:
            continue
        inv = pose.inv()
        # model coordinates: undo the pose, then the (uniform) scale
        o = np.array(inv.apply_point(tuple(o_world))) / scale
        d = np.array(inv.r.apply(tuple(d_world))) / scale
        t = _hit(o, d, mesh)  # the same t along the world ray (both sides scaled alike)
        if t is not None and (best is None or t < best):
            best = t
    if best is None:
        return None
    p = o_world + best * d_world
    return (float(p[0]), float(p[1]), float(p[2]))


class DoubleClick:
    """Left presses -> True on the second of two within DOUBLE_CLICK_S and
    DOUBLE_CLICK_PX of each other (clock injected, seconds)."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self.clock = clock
        self._last: tuple[float, float, float] | None = None

    def press(self, x: float, y: float) -> bool:
        now = self.clock()
        last = self._last
        if (
            last is not None
            and now - last[0] <= DOUBLE_CLICK_S
            and abs(x - last[1]) <= DOUBLE_CLICK_PX
            and abs(y - last[2]) <= DOUBLE_CLICK_PX
        ):
            self._last = None  # a third click starts afresh
            return True
        self._last = (now, x, y)
        return False
