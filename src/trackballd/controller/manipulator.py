"""Manipulation with respect to a frame (seed ch. 8) and the scene it acts on.

The rule is the seed's: a motion M, given in eye coordinates, is applied to
the target O with respect to the auxiliary frame A = O_T E_R ("cube-eye"):
O <- A M A^-1 O. For rotations this leaves O's origin in place and turns it
about axes fixed to the screen; for translations it moves O along the
screen's axes. When the target is the eye itself, A = E (ego motion) and M is
applied inversely, E <- E M^-1, as the course's sky-camera mode does: a
translation drag moves the world with the pointer, a rotation drag turns the
view direction towards the pointer.

A drag always computes the target's pose from its pose at drag start and the
drag-start sphere point (never by adding per-event increments), so an arcball
drag that returns to its start point returns exactly to the start pose.

The closed forms used on the per-event path (all with Python floats):

    object, rotation M = (m_w, m):  O = (t_O0, (m_w, R(r_E) m) * r_O0)
    eye,    rotation M:            E = (t_E0, (m_w, -R(r_E0) m) * r_E0)   [= E0 M^-1]
    object, translation d:         t_O = t_O0 + R(r_E) d
    eye,    translation d:         t_E = t_E0 - R(r_E0) d

`do_m_to_o_wrt_a` is the general rule; the tests check the closed forms
against it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

from ..geometry import Quat, RigTForm, Vec3, linfact, make_projection, transfact
from .config import MODES, ConstraintAxis, Mode, SphereMapping, Viewport
from .nav import (
    TurntableFrame,
    about_point,
    clamp_pitch,
    cursor_ray,
    qconj,
    rotate,
    turntable_split,
    up_basis,
)
from .pose import EYE_TARGET
from .sphere import (
    _CONSTRAIN_EPS,
    _halfway_quat,
    screen_space_coord,
    screen_to_eye_scale,
    sphere_point,
)

_new = tuple.__new__
Action = Literal["rotate", "translate", "zoom"]
ACTIONS: tuple[Action, ...] = ("rotate", "translate", "zoom")
_IDQ = _new(Quat, (1.0, 0.0, 0.0, 0.0))
_CAMERA_AXES: dict[str, Vec3] = {
    "camera_x": (1.0, 0.0, 0.0),
    "camera_y": (0.0, 1.0, 0.0),
    "camera_z": (0.0, 0.0, 1.0),
}
_BODY_AXES: dict[str, Vec3] = {
    "body_x": (1.0, 0.0, 0.0),
    "body_y": (0.0, 1.0, 0.0),
    "body_z": (0.0, 0.0, 1.0),
}


def make_mixed_frame(o: RigTForm, e: RigTForm) -> RigTForm:
    """The auxiliary frame a = w O_T E_R: O's origin with E's axes (transfact(o) * linfact(e))."""
    return transfact(o) * linfact(e)


def make_pivot_frame(p: Sequence[float], e: RigTForm) -> RigTForm:
    """The auxiliary frame moved to a pivot: a = T(p) linfact(E). With p = O's origin it is
    make_mixed_frame(o, e); for the eye target, p = E's origin gives A = E."""
    return RigTForm.from_translation(p) * linfact(e)


def do_m_to_o_wrt_a(m: RigTForm, o: RigTForm, a: RigTForm) -> RigTForm:
    """Apply M to O with respect to A: a * m * a^-1 * o (seed ch. 8)."""
    return a * m * a.inv() * o


def _matrix(q: Sequence[float], s: float = 1.0) -> tuple[float, ...]:
    """Row-major 3x3 rotation matrix of unit quaternion q, times s."""
    w, x, y, z = q
    return (
        s * (1.0 - 2.0 * (y * y + z * z)),
        s * (2.0 * (x * y - w * z)),
        s * (2.0 * (x * z + w * y)),
        s * (2.0 * (x * y + w * z)),
        s * (1.0 - 2.0 * (x * x + z * z)),
        s * (2.0 * (y * z - w * x)),
        s * (2.0 * (x * z - w * y)),
        s * (2.0 * (y * z + w * x)),
        s * (1.0 - 2.0 * (x * x + y * y)),
    )


class _Drag:
    """State of one drag segment: its start pose and the constants of its closed form."""

    __slots__ = (
        "acc",
        "action",
        "ax",
        "axis",
        "ay",
        "b",
        "constraint",
        "cx",
        "cy",
        "frame",
        "hyper",
        "inv_r",
        "k9",
        "lx",
        "ly",
        "m9",
        "mode",
        "psi",
        "pu",
        "pv",
        "r2",
        "radius",
        "start",
        "t0",
        "target",
        "theta",
        "trk",
        "v1",
    )

    action: Action
    mode: Mode
    target: int
    constraint: ConstraintAxis | Vec3 | None
    axis: Vec3 | None
    hyper: bool
    radius: float
    r2: float
    inv_r: float
    cx: float
    cy: float
    ax: float
    ay: float
    v1: Vec3 | None
    t0: Vec3
    b: Quat
    m9: tuple[float, ...]
    k9: tuple[float, ...]
    acc: Quat
    lx: float
    ly: float
    # turntable: the pose is frame.quat(psi, theta)
    frame: TurntableFrame | None
    psi: float
    theta: float
    # pivot (None: the target's own origin): t = pv + q pu, pu = b^-1 (t0 - pv)
    pv: Vec3 | None
    pu: Vec3
    start: RigTForm  # the pose when the drag began (undo)
    # inertia: (t_ns, pose, psi, theta) after each motion (None: not tracked)
    trk: list[tuple[int, RigTForm, float, float]] | None


class Manipulator:
    """The scene (eye, objects, target, viewport) and the drags that move its target.

    Coordinates are window pixels (x right, y up). Typical use, as a viewer's
    mouse handler::

        m.begin_drag(x, y)            # button press: "rotate" by default
        pose = m.drag(x, y)           # every motion: the target's new pose
        m.end_drag()                  # release

    Drags of kind "translate" move the target in the screen plane so that its
    origin follows the pointer; "zoom" moves it along the view axis. Modes:
    "arcball" (2 phi, path independent), "trackball" (phi), "rolling" (the
    target rolls under the pointer like a ball of the sphere's radius).
    """

    def __init__(
        self,
        eye: RigTForm | None = None,
        objects: Sequence[RigTForm] = (RigTForm(),),
        target: int = 1,
        viewport: Viewport | None = None,
        sphere_radius: float = 0.25,
        sphere_mapping: SphereMapping = "clamp",
    ) -> None:
        if not objects:
            raise ValueError("a scene needs at least one object (targets are numbered from 1)")
        if sphere_mapping not in ("clamp", "hyperbolic"):
            raise ValueError(
                f"sphere_mapping must be 'clamp' or 'hyperbolic', got {sphere_mapping!r}"
            )
        if not (sphere_radius > 0.0) or not math.isfinite(sphere_radius):
            raise ValueError(
                "sphere_radius is a fraction of min(width, height) and must be > 0, "
                f"got {sphere_radius!r}"
            )
        self._initial_eye = eye if eye is not None else RigTForm((0.0, 0.0, 4.0))
        self._initial_objects = tuple(objects)
        self._eye = self._initial_eye
        self._objects = list(self._initial_objects)
        self._radius_frac = float(sphere_radius)
        self._hyper = sphere_mapping == "hyperbolic"
        self._drag: _Drag | None = None
        self._target = 1
        self._check_target(target)
        self._target = target
        self._viewport = Viewport()
        self.set_viewport(viewport if viewport is not None else Viewport())
        self.configure_nav()

    def configure_nav(
        self,
        up_axis: Sequence[float] = (0.0, 1.0, 0.0),
        pitch_limits_deg: Sequence[float] = (-89.0, 89.0),
        pivot: Sequence[float] | None = None,
        zoom_to_cursor: bool = False,
    ) -> None:
        """Turntable's up axis and pitch limits, the pivot rotations turn about (None: each
        target's own origin), zoom drags along the ray through the pointer. An active drag
        is ended first."""
        lo, hi = (float(v) for v in pitch_limits_deg)
        if not (-90.0 <= lo <= hi <= 90.0):
            raise ValueError(
                f"pitch limits must satisfy -90 <= low <= high <= 90 degrees, got {lo}, {hi}"
            )
        self.end_drag()
        self._basis = up_basis(up_axis)
        self._pitch = (math.radians(lo), math.radians(hi))
        self.zoom_to_cursor = bool(zoom_to_cursor)
        self.set_pivot(pivot)

    def set_pivot(self, pivot: Sequence[float] | None) -> None:
        """Rotations turn about this world point from the next drag on (None: the target's
        origin). An active drag is ended first."""
        if pivot is not None:
            p = tuple(float(c) for c in pivot)
            if len(p) != 3 or not all(math.isfinite(c) for c in p):
                raise ValueError(f"a pivot is a finite point [x, y, z], got {pivot!r}")
            pivot = (p[0], p[1], p[2])
        self.end_drag()
        self._pivot: Vec3 | None = pivot

    @property
    def pivot(self) -> Vec3 | None:
        return self._pivot

    @property
    def up_basis(self) -> Quat:
        return self._basis

    @property
    def pitch_limits(self) -> tuple[float, float]:
        """(low, high) in radians."""
        return self._pitch

    def cursor_ray(self, x: float, y: float) -> Vec3:
        """Eye-space direction (rx, ry, -1) of the ray through window pixel (x, y)."""
        vp = self._viewport
        return cursor_ray(x, y, self._proj, vp.width, vp.height)

    # ----- scene ---------------------------------------------------------
    @property
    def eye(self) -> RigTForm:
        return self._eye

    @property
    def objects(self) -> tuple[RigTForm, ...]:
        return tuple(self._objects)

    @property
    def target(self) -> int:
        return self._target

    @property
    def viewport(self) -> Viewport:
        return self._viewport

    @property
    def dragging(self) -> bool:
        return self._drag is not None

    @property
    def sphere_radius_px(self) -> float:
        return self._radius_frac * min(self._viewport.width, self._viewport.height)

    def _check_target(self, target: int) -> None:
        n = len(self._objects)
        if not isinstance(target, int) or isinstance(target, bool) or not 0 <= target <= n:
            raise ValueError(
                f"target must be {EYE_TARGET} (the eye) or an object 1..{n}, got {target!r}"
            )

    def pose(self, target: int | None = None) -> RigTForm:
        t = self._target if target is None else target
        if t == EYE_TARGET:
            return self._eye
        self._check_target(t)
        return self._objects[t - 1]

    def poses(self) -> dict[int, RigTForm]:
        out = {EYE_TARGET: self._eye}
        for i, o in enumerate(self._objects, start=1):
            out[i] = o
        return out

    def _set_pose(self, target: int, rbt: RigTForm) -> None:
        if target == EYE_TARGET:
            self._eye = rbt
        else:
            self._objects[target - 1] = rbt

    def select_target(self, target: int) -> None:
        """Manipulate `target` from now on (an active drag is ended first)."""
        self._check_target(target)
        self.end_drag()
        self._target = target

    def set_viewport(self, viewport: Viewport) -> None:
        if viewport.width <= 0 or viewport.height <= 0:
            raise ValueError(
                f"viewport needs a positive size, got {viewport.width}x{viewport.height}"
            )
        self.end_drag()
        # make_projection validates fovy and the clipping distances
        proj = make_projection(
            viewport.fovy_deg, viewport.width / viewport.height, viewport.z_near, viewport.z_far
        )
        self._proj = proj.tolist()
        self._viewport = viewport

    def set_eye(self, eye: RigTForm) -> RigTForm:
        self.end_drag()
        self._eye = eye
        return eye

    def reset(self, eye: RigTForm | None = None, objects: Sequence[RigTForm] | None = None) -> None:
        """Back to the initial poses (or to the given ones, which become the new initial poses)."""
        self._drag = None
        if eye is not None:
            self._initial_eye = eye
        if objects is not None:
            if len(objects) != len(self._objects):
                raise ValueError(
                    f"reset needs {len(self._objects)} object poses, got {len(objects)}"
                )
            self._initial_objects = tuple(objects)
        self._eye = self._initial_eye
        self._objects = list(self._initial_objects)

    # ----- screen --------------------------------------------------------
    def _center(self, target: int) -> tuple[float, float]:
        vp = self._viewport
        pv = self._pivot
        if pv is not None:  # rotations turn about the pivot: the ball sits there
            p = self._eye.inv().apply_point(pv)
            return screen_space_coord(p, self._proj, vp.z_near, vp.fovy_deg, vp.width, vp.height)
        if target == EYE_TARGET:
            # ego motion turns the eye about its own origin: the view's centre
            return ((vp.width - 1) / 2.0, (vp.height - 1) / 2.0)
        p = self._eye.inv().apply_point(self._objects[target - 1].t)
        return screen_space_coord(p, self._proj, vp.z_near, vp.fovy_deg, vp.width, vp.height)

    def sphere(self) -> tuple[float, float, float]:
        """The arcball circle (cx, cy, radius) in window pixels, for drawing."""
        cx, cy = self._center(self._target)
        return (cx, cy, self.sphere_radius_px)

    def eye_scale(self, target: int | None = None) -> float:
        """Eye units per pixel at the depth of the target's origin (the world origin for the eye).

        Depths behind the near plane are taken at the near plane, so a target
        behind the eye never gets the course code's fallback of 1 unit per pixel.
        """
        t = self._target if target is None else target
        vp = self._viewport
        ref = (0.0, 0.0, 0.0) if t == EYE_TARGET else self._objects[t - 1].t
        z = self._eye.inv().apply_point(ref)[2]
        return screen_to_eye_scale(min(z, -vp.z_near), vp.fovy_deg, vp.height)

    # ----- constraint axes ----------------------------------------------
    def constraint_axis_eye(
        self, constraint: ConstraintAxis | Sequence[float] | None
    ) -> Vec3 | None:
        """The constraint as a unit axis in eye coordinates at this instant (None: free)."""
        if constraint is None or constraint == "none":
            return None
        er = self._eye.r
        if isinstance(constraint, str):
            if constraint in _CAMERA_AXES:
                return _CAMERA_AXES[constraint]
            if constraint in _BODY_AXES:
                body = self.pose().r
                return er.inv().apply(body.apply(_BODY_AXES[constraint]))
            raise ValueError(
                "constraint must be none, camera_x/y/z, body_x/y/z or a 3-vector, "
                f"got {constraint!r}"
            )
        ax, ay, az = (float(c) for c in constraint)
        n = math.sqrt(ax * ax + ay * ay + az * az)
        if n == 0.0 or not math.isfinite(n):
            raise ValueError(
                f"a constraint axis must be a non-zero finite vector, got {constraint!r}"
            )
        return er.inv().apply((ax / n, ay / n, az / n))  # given in world coordinates

    # ----- drags (window pixels) ----------------------------------------
    def begin_drag(
        self,
        x: float,
        y: float,
        action: Action = "rotate",
        mode: Mode = "arcball",
        constraint: ConstraintAxis | Sequence[float] | None = None,
    ) -> None:
        """Start a drag of the current target at window pixel (x, y).

        `constraint` (rotation only): a ConstraintAxis name ("camera_x", the
        body's "body_y" at drag start, ...) or a world-space axis.
        """
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.end_drag()
        cx, cy = self._center(self._target)
        self._begin(action, mode, constraint, cx, cy, float(x) - cx, float(y) - cy)

    def drag(self, x: float, y: float) -> RigTForm:
        """Move the pointer to window pixel (x, y); returns the target's new pose."""
        d = self._drag
        if d is None:
            raise RuntimeError("drag() needs begin_drag() first")
        return self._move_offset(d, float(x) - d.cx, float(y) - d.cy)

    def end_drag(self) -> RigTForm:
        """End the drag (if any); the target keeps its current pose, renormalised."""
        # the pose is left exactly as the last motion made it (a device lost mid-drag
        # must not move the target); the next drag renormalises its start pose
        self._drag = None
        return self.pose()

    def _begin(
        self,
        action: Action,
        mode: Mode,
        constraint: ConstraintAxis | Sequence[float] | Vec3 | None,
        cx: float,
        cy: float,
        ox: float,
        oy: float,
    ) -> _Drag:
        d = _Drag()
        d.action = action
        d.mode = mode
        d.target = self._target
        d.constraint = constraint  # type: ignore[assignment]
        d.axis = self.constraint_axis_eye(constraint) if action == "rotate" else None
        d.hyper = self._hyper
        d.radius = r = self.sphere_radius_px
        d.r2 = r * r
        d.inv_r = 1.0 / r
        d.cx = cx
        d.cy = cy
        d.trk = None
        d.frame = None
        d.psi = d.theta = 0.0
        self._anchor(d, ox, oy)
        self._drag = d
        return d

    def _anchor(self, d: _Drag, ox: float, oy: float) -> None:
        """(Re)start drag `d` from the target's current pose with the pointer at offset (ox, oy)."""
        pose = self.pose(d.target)
        # long runs of drags would let |q| drift: each drag starts from a unit quaternion
        # (the stored pose itself is left as it is until the pointer moves)
        r = pose.r.normalized()
        eye_r = self._eye.r
        inverse = d.target == EYE_TARGET
        d.t0 = pose.t
        d.ax = d.lx = ox
        d.ay = d.ly = oy
        d.acc = _IDQ
        d.b = r
        d.pv = None
        if d.action == "rotate":
            d.m9 = _matrix(r, -1.0) if inverse else _matrix(eye_r)
            mode = d.mode
            d.v1 = self._sphere_vec(d, ox, oy) if mode not in ("rolling", "turntable") else None
            if mode == "turntable":
                old = d.psi if d.frame is not None else None
                d.frame, d.psi, d.theta = turntable_split(r, eye_r, self._basis, inverse)
                if old is not None:  # a re-anchor mid-drag: keep psi continuous (inertia)
                    d.psi += 2.0 * math.pi * round((old - d.psi) / (2.0 * math.pi))
            pv = self._pivot
            if pv is not None and pv != d.t0:
                t0 = d.t0
                d.pv = pv
                d.pu = rotate(qconj(r), (t0[0] - pv[0], t0[1] - pv[1], t0[2] - pv[2]))
        else:
            s = self.eye_scale(d.target)
            k = _matrix(eye_r, -s if inverse else s)
            if d.action == "zoom" and self.zoom_to_cursor:
                # along the ray through the pointer, R (-rx, -ry, 1), not the view axis R z
                rx, ry, _ = self.cursor_ray(d.cx + ox, d.cy + oy)
                k = (
                    *k[0:2],
                    k[2] - rx * k[0] - ry * k[1],
                    *k[3:5],
                    k[5] - rx * k[3] - ry * k[4],
                    *k[6:8],
                    k[8] - rx * k[6] - ry * k[7],
                )
            d.k9 = k
            d.v1 = None

    def _sphere_vec(self, d: _Drag, ox: float, oy: float) -> Vec3 | None:
        v = sphere_point(ox, oy, d.radius, d.hyper)
        if d.axis is None:
            return v
        return self._constrain(d, v)

    @staticmethod
    def _constrain(d: _Drag, v: Vec3) -> Vec3 | None:
        """Shoemake: project onto the plane perpendicular to the drag's axis (None: on the axis)."""
        a = d.axis
        if a is None:
            return v
        dot = v[0] * a[0] + v[1] * a[1] + v[2] * a[2]
        px, py, pz = v[0] - dot * a[0], v[1] - dot * a[1], v[2] - dot * a[2]
        n = math.sqrt(px * px + py * py + pz * pz)
        if n < _CONSTRAIN_EPS:
            return None
        return (px / n, py / n, pz / n)

    def _move_offset(self, d: _Drag, ox: float, oy: float) -> RigTForm:
        """Pointer at offset (ox, oy) px from the drag's sphere centre: new pose of the target."""
        lx, ly = d.lx, d.ly
        d.lx, d.ly = ox, oy
        if d.action == "rotate":
            if d.mode == "turntable":
                return self._turn(d, ox - lx, oy - ly)
            if d.mode == "rolling":
                mx, my = ox - lx, oy - ly
                dist = math.sqrt(mx * mx + my * my)
                if dist == 0.0:
                    return self.pose(d.target)
                return self._roll(d, mx / dist, my / dist, dist * d.inv_r)
            v = self._sphere_vec(d, ox, oy)
            if v is None:
                return self.pose(d.target)
            v1 = d.v1
            if v1 is None:  # constrained drag that started on the axis: anchor here
                d.v1 = v
                return self.pose(d.target)
            return self._rotate_vecs(d, v1, v)
        mx, my = ox - d.ax, oy - d.ay
        if d.action == "translate":
            return self._translate_px(d, mx, my, 0.0)
        return self._translate_px(d, 0.0, 0.0, -my)

    def _rotate_vecs(self, d: _Drag, v1: Vec3, v: Vec3) -> RigTForm:
        ax, ay, az = v1
        bx, by, bz = v
        if d.mode == "trackball":
            mw, mx, my, mz = _halfway_quat(ax, ay, az, bx, by, bz)
        else:
            mw = ax * bx + ay * by + az * bz
            mx = ay * bz - az * by
            my = az * bx - ax * bz
            mz = ax * by - ay * bx
        return self._compose(d, mw, mx, my, mz)

    def _compose(self, d: _Drag, mw: float, mx: float, my: float, mz: float) -> RigTForm:
        m = d.m9
        wx = m[0] * mx + m[1] * my + m[2] * mz
        wy = m[3] * mx + m[4] * my + m[5] * mz
        wz = m[6] * mx + m[7] * my + m[8] * mz
        bw, bx, by, bz = d.b
        q = _new(
            Quat,
            (
                mw * bw - wx * bx - wy * by - wz * bz,
                mw * bx + bw * wx + wy * bz - wz * by,
                mw * by + bw * wy + wz * bx - wx * bz,
                mw * bz + bw * wz + wx * by - wy * bx,
            ),
        )
        pv = d.pv
        rbt = _new(RigTForm, (d.t0 if pv is None else about_point(pv, d.pu, q), q))
        if d.target == EYE_TARGET:
            self._eye = rbt
        else:
            self._objects[d.target - 1] = rbt
        return rbt

    def _turn(self, d: _Drag, px: float, py: float) -> RigTForm:
        """Turntable: (px, py) more pixels of pointer motion; one radius of the sphere turns
        by one radian. The eye yaws about the world's up and pitches about its own x (the
        view turns towards the pointer, as the eye's other modes); an object yaws about its
        own up and pitches about the view's x (its front follows the pointer)."""
        k = d.inv_r
        lo, hi = self._pitch
        target = d.target
        theta = d.theta
        if target == EYE_TARGET:
            d.psi = psi = d.psi - px * k
            th = theta + py * k
        else:
            d.psi = psi = d.psi + px * k
            th = theta - py * k
        # clamp_pitch, inline (per reading)
        if th > hi:
            th = hi if theta <= hi else min(th, theta)
        elif th < lo:
            th = lo if theta >= lo else max(th, theta)
        d.theta = th
        q = d.frame.quat(psi, th)  # type: ignore[union-attr]
        pv = d.pv
        rbt = _new(RigTForm, (d.t0 if pv is None else about_point(pv, d.pu, q), q))
        if target:
            self._objects[target - 1] = rbt
        else:
            self._eye = rbt
        return rbt

    def turn_now(self, yaw: float, pitch: float) -> RigTForm:
        """Turntable motion of the target now (6-DOF): `yaw` rad about the up axis, `pitch`
        rad about the view's x, given as an object's motion (the eye takes the inverse)."""
        d = self._drag
        t = self._target if d is None else d.target
        pose = self.pose(t)
        r = pose.r.normalized()
        eye = t == EYE_TARGET
        frame, psi, theta = turntable_split(r, self._eye.r, self._basis, eye)
        lo, hi = self._pitch
        if eye:
            yaw, pitch = -yaw, -pitch
        q = frame.quat(psi + yaw, clamp_pitch(theta, pitch, lo, hi))
        pv = self._pivot
        tr = pose.t
        if pv is not None and pv != tr:
            u = rotate(qconj(r), (tr[0] - pv[0], tr[1] - pv[1], tr[2] - pv[2]))
            tr = about_point(pv, u, q)
        new = _new(RigTForm, (tr, q))
        self._set_pose(t, new)
        if d is not None:
            self._rebase(d, d.lx, d.ly)
        return new

    def _roll(self, d: _Drag, ux: float, uy: float, angle: float) -> RigTForm:
        """Roll by `angle` rad towards screen direction (ux, uy) (unit): axis z x u, accumulated."""
        h = 0.5 * angle
        s = math.sin(h)
        qw, qx, qy = math.cos(h), -uy * s, ux * s
        qz = 0.0
        a = d.axis
        if a is not None:  # keep only the turn about the constraint axis
            comp = (-uy * a[0] + ux * a[1]) * angle
            h = 0.5 * comp
            s = math.sin(h)
            qw, qx, qy, qz = math.cos(h), a[0] * s, a[1] * s, a[2] * s
        aw, ax, ay, az = d.acc
        acc = _new(
            Quat,
            (
                qw * aw - qx * ax - qy * ay - qz * az,
                qw * ax + aw * qx + qy * az - qz * ay,
                qw * ay + aw * qy + qz * ax - qx * az,
                qw * az + aw * qz + qx * ay - qy * ax,
            ),
        )
        d.acc = acc
        return self._compose(d, acc[0], acc[1], acc[2], acc[3])

    def _translate_px(self, d: _Drag, px: float, py: float, pz: float) -> RigTForm:
        k = d.k9
        t0x, t0y, t0z = d.t0
        rbt = _new(
            RigTForm,
            (
                (
                    t0x + (k[0] * px + k[1] * py + k[2] * pz),
                    t0y + (k[3] * px + k[4] * py + k[5] * pz),
                    t0z + (k[6] * px + k[7] * py + k[8] * pz),
                ),
                d.b,
            ),
        )
        self._set_pose(d.target, rbt)
        return rbt

    def _rebase(self, d: _Drag, ox: float, oy: float) -> None:
        """Commit the pose reached so far and continue the same drag from offset (ox, oy)."""
        self._anchor(d, ox, oy)

    # ----- immediate motions (wheel, 6-DOF, API) -------------------------
    def apply(self, m: RigTForm) -> RigTForm:
        """Apply eye-frame motion M to the target now: O <- A M A^-1 O (A = O_T E_R), E <- E M^-1.

        An active drag continues from the moved pose.
        """
        d = self._drag
        t = self._target if d is None else d.target
        pv = self._pivot
        if pv is not None:
            mm = m.inv() if t == EYE_TARGET else m
            new = do_m_to_o_wrt_a(mm, self.pose(t), make_pivot_frame(pv, self._eye))
        elif t == EYE_TARGET:
            new = do_m_to_o_wrt_a(m.inv(), self._eye, self._eye)
        else:
            o = self._objects[t - 1]
            new = do_m_to_o_wrt_a(m, o, make_mixed_frame(o, self._eye))
        self._set_pose(t, new)
        if d is not None:
            self._rebase(d, d.lx, d.ly)
        return new

    def zoom_by(self, units: float, cursor: tuple[float, float] | None = None) -> RigTForm:
        """Move the target `units` eye units towards the viewer (the eye: forwards), along
        the view axis, or with `cursor` (window pixels) along the ray through it, by
        `units` in depth: a world point under the cursor stays under it."""
        d = self._drag
        t = self._target if d is None else d.target
        eye_r = self._eye.r
        if cursor is None:
            zx, zy, zz = eye_r.apply((0.0, 0.0, units))
        else:
            rx, ry, _ = self.cursor_ray(cursor[0], cursor[1])
            zx, zy, zz = eye_r.apply((-rx * units, -ry * units, units))
        if t == EYE_TARGET:
            zx, zy, zz = -zx, -zy, -zz
        pose = self.pose(t)
        px, py, pz = pose.t
        new = _new(RigTForm, ((px + zx, py + zy, pz + zz), pose.r))
        self._set_pose(t, new)
        if d is not None:
            # rotation about the target's origin never changes its translation, and a
            # translation drag adds to t0: shifting the anchor keeps the drag exact
            t0x, t0y, t0z = d.t0
            d.t0 = (t0x + zx, t0y + zy, t0z + zz)
        return new


def _free_rbt(d: _Drag, ox: float, oy: float, rho2: float) -> RigTForm:
    """The pose of a free relative drag whose cursor is at (ox, oy), rho2 = ox^2 + oy^2 <=
    d.r2 (inside the sphere): the anchor of a relative drag is always the centre,
    v1 = (0, 0, 1). Pure, so `Pipeline.newest` and the batch path's
    pose after a span get the bits `Pipeline._step_free` gets."""
    r2 = d.r2
    if d.hyper:
        z = math.sqrt(r2 - rho2) if rho2 <= 0.5 * r2 else 0.5 * r2 / math.sqrt(rho2)
        n = 1.0 / math.sqrt(rho2 + z * z)
        vx = ox * n
        vy = oy * n
        vz = z * n
    else:
        k = d.inv_r
        vx = ox * k
        vy = oy * k
        vz = math.sqrt(r2 - rho2) * k
    if d.mode == "trackball":
        # half-way vector h = normalize(v + z): M = [z . h, z x h]
        hz = vz + 1.0
        n = 1.0 / math.sqrt(vx * vx + vy * vy + hz * hz)
        mw = hz * n
        mx = -vy * n
        my = vx * n
    else:
        mw = vz
        mx = -vy
        my = vx
    m = d.m9
    wx = m[0] * mx + m[1] * my
    wy = m[3] * mx + m[4] * my
    wz = m[6] * mx + m[7] * my
    bw, bx, by, bz = d.b
    return _new(
        RigTForm,
        (
            d.t0,
            _new(
                Quat,
                (
                    mw * bw - wx * bx - wy * by - wz * bz,
                    mw * bx + bw * wx + wy * bz - wz * by,
                    mw * by + bw * wy + wz * bx - wx * bz,
                    mw * bz + bw * wz + wx * by - wy * bx,
                ),
            ),
        ),
    )
