"""Navigation math beyond the seed's balls: turntable angles, inertia, snap views, cursor rays.

All pure functions of their arguments (no clock, no state), in the package's
conventions: quaternions [w, x, y, z], eye looking down -z, window pixels with
y up. docs/controller.md gives the formulas with their reasons.

Turntable. A turntable pose keeps one axis "up". For the eye it is the world's
up axis u: the eye's rotation is written

    r_E = B . Ry(psi) . Rx(theta) . Rz(gamma)          (B maps +y to u)

so that yawing about u adds to psi, pitching about the eye's own x adds to
theta, and the eye's x axis, B Ry(psi) x, stays perpendicular to u whatever
psi and theta are (gamma, a roll the pose had before, is kept as it is; a
level view has gamma = 0). For an object the same holds in eye coordinates:

    r_E^-1 r_O = Rz(gamma) . Rx(theta) . Ry(psi) . B^-1

so yawing about the object's own up axis adds to psi, pitching about the
view's x axis adds to theta, and the object's up axis seen from the eye is
Rz(gamma) (0, cos theta, sin theta): with gamma = 0 it has no x component.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ..geometry import Quat, RigTForm, Vec3

_new = tuple.__new__
_IDQ: Quat = _new(Quat, (1.0, 0.0, 0.0, 0.0))

# ----- quaternion helpers (plain floats: these run per reading) --------------------


def qmul(a: Sequence[float], b: Sequence[float]) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return _new(
        Quat,
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + bw * ax + ay * bz - az * by,
            aw * by + bw * ay + az * bx - ax * bz,
            aw * bz + bw * az + ax * by - ay * bx,
        ),
    )


def qconj(q: Sequence[float]) -> Quat:
    return _new(Quat, (q[0], -q[1], -q[2], -q[3]))


def rotate(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """q v q^-1 for a unit q (the same formula as Quat.apply)."""
    w, x, y, z = q
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def about_point(c: Vec3, u: Vec3, q: Sequence[float]) -> Vec3:
    """The translation c + q u: a frame whose origin sits at c + u relative to the centre c,
    turned by q about c."""
    rx, ry, rz = rotate(q, u)
    return (c[0] + rx, c[1] + ry, c[2] + rz)


# ----- turntable ---------------------------------------------------------------


def up_basis(up: Sequence[float]) -> Quat:
    """B: a rotation taking +y to the unit vector along `up` (exactly the identity for +y)."""
    ux, uy, uz = (float(c) for c in up)
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    if not (n > 0.0) or not math.isfinite(n):
        raise ValueError(f"the up axis must be a non-zero finite vector, got {tuple(up)!r}")
    ux, uy, uz = ux / n, uy / n, uz / n
    if ux == 0.0 and uz == 0.0 and uy > 0.0:
        return _IDQ
    if uy < -1.0 + 1e-12:  # -y: half a turn about x
        return _new(Quat, (0.0, 1.0, 0.0, 0.0))
    # half-way between y and u: [1 + y.u, y x u], normalised
    w, x, y, z = 1.0 + uy, uz, 0.0, -ux
    k = 1.0 / math.sqrt(w * w + x * x + z * z)
    return _new(Quat, (w * k, x * k, y * k, z * k))


def _yxz(q: Sequence[float]) -> tuple[float, float, float]:
    """(psi, theta, gamma) with q = Ry(psi) Rx(theta) Rz(gamma)."""
    w, x, y, z = q
    m02 = 2.0 * (x * z + w * y)
    m12 = 2.0 * (y * z - w * x)
    m22 = 1.0 - 2.0 * (x * x + y * y)
    m10 = 2.0 * (x * y + w * z)
    m11 = 1.0 - 2.0 * (x * x + z * z)
    psi = math.atan2(m02, m22)
    theta = math.atan2(-m12, math.hypot(m02, m22))
    gamma = math.atan2(m10, m11)
    return psi, theta, gamma


def rz(gamma: float) -> Quat:
    h = 0.5 * gamma
    return _new(Quat, (math.cos(h), 0.0, 0.0, math.sin(h)))


class TurntableFrame:
    """The constant parts of a turntable pose: r = left . K(psi, theta) . right, where
    K = Ry Rx for the eye and Rx Ry for an object (see the module docstring)."""

    __slots__ = ("eye", "left", "lid", "rid", "right")

    def __init__(self, eye: bool, left: Quat, right: Quat) -> None:
        self.eye = eye
        self.left = left
        self.right = right
        # the usual cases (a level eye, the default up axis) skip a product
        self.lid = tuple(left) == (1.0, 0.0, 0.0, 0.0)
        self.rid = tuple(right) == (1.0, 0.0, 0.0, 0.0)

    def quat(self, psi: float, theta: float) -> Quat:
        # per reading: products written out, no intermediate tuples
        hp = 0.5 * psi
        ht = 0.5 * theta
        cy = math.cos(hp)
        sy = math.sin(hp)
        cx = math.cos(ht)
        sx = math.sin(ht)
        if self.eye:  # Ry(psi) Rx(theta)
            kw, kx, ky, kz = cy * cx, cy * sx, sy * cx, -sy * sx
        else:  # Rx(theta) Ry(psi)
            kw, kx, ky, kz = cx * cy, sx * cy, cx * sy, sx * sy
        if not self.lid:
            aw, ax, ay, az = self.left
            kw, kx, ky, kz = (
                aw * kw - ax * kx - ay * ky - az * kz,
                aw * kx + kw * ax + ay * kz - az * ky,
                aw * ky + kw * ay + az * kx - ax * kz,
                aw * kz + kw * az + ax * ky - ay * kx,
            )
        if not self.rid:
            bw, bx, by, bz = self.right
            kw, kx, ky, kz = (
                kw * bw - kx * bx - ky * by - kz * bz,
                kw * bx + bw * kx + ky * bz - kz * by,
                kw * by + bw * ky + kz * bx - kx * bz,
                kw * bz + bw * kz + kx * by - ky * bx,
            )
        return _new(Quat, (kw, kx, ky, kz))


def turntable_split(
    rot: Quat, eye_rot: Quat, basis: Quat, eye: bool
) -> tuple[TurntableFrame, float, float]:
    """Write a target's rotation as a turntable pose: (frame, psi, theta), with
    frame.quat(psi, theta) == rot up to rounding. `eye_rot` is the eye's rotation (for an
    object target), `basis` = up_basis(up)."""
    rot = rot.normalized()
    if eye:
        psi, theta, gamma = _yxz(qmul(qconj(basis), rot))
        return TurntableFrame(True, basis, rz(gamma)), psi, theta
    # r_E^-1 r_O B = Rz(gamma) Rx(theta) Ry(psi); its inverse is Ry(-psi) Rx(-theta) Rz(-gamma)
    p = qmul(qmul(qconj(eye_rot), rot), basis)
    mpsi, mtheta, mgamma = _yxz(qconj(p))
    return TurntableFrame(False, qmul(eye_rot, rz(-mgamma)), qconj(basis)), -mpsi, -mtheta


def clamp_pitch(theta: float, delta: float, lo: float, hi: float) -> float:
    """theta + delta kept within [lo, hi]; a pitch already outside (a snap view at a pole)
    may move back in but not further out."""
    return min(max(theta + delta, min(lo, theta)), max(hi, theta))


# ----- inertia -----------------------------------------------------------------


def decay(dt_s: float, tau: float) -> float:
    """How far a unit angular velocity carries in dt_s under exponential damping with
    time constant tau: tau (1 - e^(-dt/tau)), tending to tau (closed form: any tick rate
    gives the same pose at the same time)."""
    return -tau * math.expm1(-dt_s / tau)


# ----- snap views -------------------------------------------------------------


def _axis_angle(axis: Vec3, deg: float) -> Quat:
    h = math.radians(deg) / 2.0
    s = math.sin(h)
    return _new(Quat, (math.cos(h), axis[0] * s, axis[1] * s, axis[2] * s))


_ISO_PITCH = -math.degrees(math.atan(1.0 / math.sqrt(2.0)))
_R2 = math.sqrt(0.5)

# The eye's rotation (y up) for each named view: the eye sits on the view's side of the
# centre looking at it ("right": from +x; "top": from +y, the scene's back at the top).
VIEWS: dict[str, Quat] = {
    "front": _IDQ,
    "back": _new(Quat, (0.0, 0.0, 1.0, 0.0)),
    "right": _new(Quat, (_R2, 0.0, _R2, 0.0)),
    "left": _new(Quat, (_R2, 0.0, -_R2, 0.0)),
    "top": _new(Quat, (_R2, -_R2, 0.0, 0.0)),
    "bottom": _new(Quat, (_R2, _R2, 0.0, 0.0)),
    "iso": qmul(_axis_angle((0.0, 1.0, 0.0), 45.0), _axis_angle((1.0, 0.0, 0.0), _ISO_PITCH)),
}
VIEW_NAMES: tuple[str, ...] = (*VIEWS, "nearest")


def _cube_group() -> tuple[Quat, ...]:
    """The 24 rotations that map the coordinate axes onto themselves."""
    h = 0.5
    out: list[tuple[float, float, float, float]] = [(1.0, 0.0, 0.0, 0.0)]
    for i in range(3):  # half turns about x, y, z
        v = [0.0, 0.0, 0.0, 0.0]
        v[i + 1] = 1.0
        out.append((v[0], v[1], v[2], v[3]))
    for i in range(3):  # quarter turns about x, y, z
        for s in (1.0, -1.0):
            v = [_R2, 0.0, 0.0, 0.0]
            v[i + 1] = s * _R2
            out.append((v[0], v[1], v[2], v[3]))
    for i, j in ((1, 2), (1, 3), (2, 3)):  # half turns about face diagonals
        for s in (1.0, -1.0):
            v = [0.0, 0.0, 0.0, 0.0]
            v[i] = _R2
            v[j] = s * _R2
            out.append((v[0], v[1], v[2], v[3]))
    for sx in (1.0, -1.0):  # third turns about body diagonals
        for sy in (1.0, -1.0):
            for sz in (1.0, -1.0):
                out.append((h, sx * h, sy * h, sz * h))
    return tuple(_new(Quat, q) for q in out)


CUBE_GROUP: tuple[Quat, ...] = _cube_group()


def nearest_axis_aligned(q: Sequence[float]) -> Quat:
    """The axis-aligned rotation at the smallest angle from q (largest |<g, q>|; the first
    of equals, so the choice is deterministic). Idempotent: a group element maps to itself."""
    w, x, y, z = q
    best = CUBE_GROUP[0]
    best_d = -1.0
    for g in CUBE_GROUP:
        d = abs(g[0] * w + g[1] * x + g[2] * y + g[3] * z)
        if d > best_d + 1e-15:
            best, best_d = g, d
    return best


def view_pose(name: str, up_basis_q: Quat, center: Vec3, distance: float) -> RigTForm:
    """The eye's pose for a named view of `center` at `distance`, for a world whose up is
    B (+y) (a view named for a y-up world, turned by B)."""
    r = qmul(up_basis_q, VIEWS[name])
    return _new(RigTForm, (about_point(center, (0.0, 0.0, distance), r), r))


# ----- cursor ray -------------------------------------------------------------


def cursor_ray(
    x: float, y: float, proj: Sequence[Sequence[float]], width: int, height: int
) -> Vec3:
    """Eye-space direction (rx, ry, -1) of the ray through window pixel (x, y), the inverse
    of screen_space_coord for a symmetric perspective projection."""
    ndc_x = (x - (width - 1) / 2.0) * 2.0 / width
    ndc_y = (y - (height - 1) / 2.0) * 2.0 / height
    return (ndc_x / proj[0][0], ndc_y / proj[1][1], -1.0)
