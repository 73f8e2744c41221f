"""Touch gestures: two `Contacts` of a multitouch surface -> what going from one to the
other asks of the manipulated object (pure). The pipeline (controller/pipeline.py) calls
`finger_points` and `two_finger` with a gesture's first `Contacts` and the current one, so
every pose of a gesture is computed from its start (docs/controller.md, "Touch gestures");
its one-finger drags are the manipulator's own drags.

The surface maps onto the viewport: (u, v) in [0, 1] of the pad -> window pixels
x = u (width - 1), y = (1 - v) (height - 1) (window y is up, the pad's v is down), so the
geometry is the mouse's (controller/sphere.py, the seed's window coordinates).

* one finger (the same contact in both): an arcball drag. `absolute` (default): the
  finger's positions on the pad are points on the screen, each mapped onto the sphere about
  `center`; `relative`: the finger's motion is a drag that starts at the sphere's centre,
  like a trackball's (`screen_to_sphere` either way, the view's sphere mapping);
* two fingers (both in both): the centroid's motion translates the object in the view
  plane so that the point under the fingers stays under them (pixels times the
  screen-to-eye scale at the object's depth), the ratio of the fingers' distances is the
  zoom (> 1: spread apart), and the change of the angle of the line between them is a
  roll about the view axis (+z, counter-clockwise on the screen positive);
* anything else (a finger put down or lifted, three or more): nothing; the next step
  starts from the new fingers, so a change of grip never jumps the object.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..devices.readings import Contacts
from ..geometry import Quat, Vec3
from .config import SphereMapping
from .sphere import arcball_quat, screen_to_eye_scale, screen_to_sphere

_IDENTITY = Quat()


@dataclass(frozen=True, slots=True)
class TouchView:
    """Where the surface lands: the viewport, the sphere and the object's eye depth."""

    width: int
    height: int
    center: tuple[float, float]
    radius: float
    depth: float = -5.0  # eye-frame z of the object's origin (in front of the eye: < 0)
    fovy_deg: float = 60.0
    mapping: SphereMapping = "clamp"


@dataclass(frozen=True, slots=True)
class TouchGesture:
    """One step of touch input, in the eye frame."""

    rotation: Quat = _IDENTITY
    translation: Vec3 = (0.0, 0.0, 0.0)
    zoom: float = 1.0
    roll: float = 0.0
    fingers: int = 0

    @property
    def roll_quat(self) -> Quat:
        """The roll as a rotation about the eye's z axis."""
        h = 0.5 * self.roll
        return Quat(math.cos(h), 0.0, 0.0, math.sin(h))


def window_point(u: float, v: float, view: TouchView) -> tuple[float, float]:
    return (u * (view.width - 1), (1.0 - v) * (view.height - 1))


def finger_points(c: Contacts, ids: Sequence[int], view: TouchView) -> list[tuple[float, float]]:
    """The window pixels of the contacts with tracking ids `ids`, in that order."""
    by_id = dict(zip((k.tracking_id for k in c.contacts), c.normalized(), strict=True))
    return [window_point(*by_id[i], view) for i in ids]


def two_finger(
    p0: Sequence[tuple[float, float]], p1: Sequence[tuple[float, float]]
) -> tuple[tuple[float, float], float, float] | None:
    """Two fingers from window points `p0` to `p1`: (the centroid's motion in pixels, the
    ratio of the distances between them, the turn of the line between them in radians,
    in (-pi, pi], counter-clockwise on the screen positive). None when the two fingers sit
    on one point in either (no line between them)."""
    (ax0, ay0), (bx0, by0) = p0
    (ax1, ay1), (bx1, by1) = p1
    dx0, dy0, dx1, dy1 = bx0 - ax0, by0 - ay0, bx1 - ax1, by1 - ay1
    r0, r1 = math.hypot(dx0, dy0), math.hypot(dx1, dy1)
    if r0 == 0.0 or r1 == 0.0:
        return None
    pan = (0.5 * (ax1 + bx1 - ax0 - bx0), 0.5 * (ay1 + by1 - ay0 - by0))
    roll = math.atan2(dx0 * dy1 - dy0 * dx1, dx0 * dx1 + dy0 * dy1)
    return pan, r1 / r0, roll


def gesture(
    prev: Contacts, cur: Contacts, view: TouchView, *, relative: bool = False
) -> TouchGesture:
    """What going from `prev` to `cur` asks for (see the module docstring)."""
    a = [k.tracking_id for k in prev.contacts]
    b = [k.tracking_id for k in cur.contacts]
    if len(a) != len(b) or sorted(a) != sorted(b) or len(a) not in (1, 2):
        return TouchGesture(fingers=len(b))
    ids = sorted(a)
    p0, p1 = finger_points(prev, ids, view), finger_points(cur, ids, view)
    if len(ids) == 1:
        (x0, y0), (x1, y1) = p0[0], p1[0]
        cx, cy = view.center
        if relative:
            x0, y0, x1, y1 = cx, cy, cx + (x1 - x0), cy + (y1 - y0)
        v1 = screen_to_sphere(x0, y0, view.center, view.radius, view.mapping)
        v2 = screen_to_sphere(x1, y1, view.center, view.radius, view.mapping)
        return TouchGesture(rotation=arcball_quat(v1, v2), fingers=1)
    tf = two_finger(p0, p1)
    if tf is None:
        return TouchGesture(fingers=2)  # two contacts on one point: no line between them
    (pan_x, pan_y), zoom, roll = tf
    s = screen_to_eye_scale(view.depth, view.fovy_deg, view.height)
    return TouchGesture(translation=(pan_x * s, pan_y * s, 0.0), zoom=zoom, roll=roll, fingers=2)


__all__ = ["TouchGesture", "TouchView", "finger_points", "gesture", "two_finger", "window_point"]
