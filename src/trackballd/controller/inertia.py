"""Motion that goes on after the input stops, as closed forms of time.

`Spin`: a released rotation drag keeps turning at its release angular velocity
omega, damped with time constant tau: the angle turned t seconds after the
release is omega tau (1 - e^(-t/tau)) (three.js' and Blender's damping, as an
exact solution rather than a per-frame factor), so the pose at a given time is
the same whatever the tick rate. The total angle is omega tau; the spin ends
(at exactly that angle) once less than STOP_RAD of it is left.

`SnapAnimation`: the seed's RBT interpolation from one pose to another over a
fixed time.

Both are evaluated at the times of the readings (the daemon's `Tick`s), never
at a clock read here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ..geometry import Quat, RigTForm, Vec3
from ..geometry.interp import interpolate
from .nav import TurntableFrame, about_point, clamp_pitch, decay, qconj, qmul, rotate

_new = tuple.__new__

STOP_RAD = 1e-4
"""A spin ends when less than this angle is left to turn (it then jumps to the end)."""

WINDOW_NS = 50_000_000
"""The release velocity is measured over the last 50 ms of the drag."""

MIN_SPAN_NS = 1_000_000


class Spin:
    """A target turning on after a release: `at(t_ns)` -> (pose, finished)."""

    __slots__ = (
        "axis",
        "center",
        "frame",
        "limits",
        "omega",
        "pose0",
        "psi",
        "speed",
        "t0",
        "target",
        "tau",
        "theta",
        "u",
        "wpsi",
        "wtheta",
    )

    def __init__(
        self,
        target: int,
        t0: int,
        pose0: RigTForm,
        tau: float,
        center: Vec3 | None,
    ) -> None:
        self.target = target
        self.t0 = t0
        self.pose0 = pose0
        self.tau = tau
        self.center = center
        r = pose0.r
        self.u: Vec3 = (0.0, 0.0, 0.0)
        if center is not None:
            t = pose0.t
            self.u = rotate(qconj(r), (t[0] - center[0], t[1] - center[1], t[2] - center[2]))
        self.frame: TurntableFrame | None = None
        self.axis: Vec3 = (1.0, 0.0, 0.0)
        self.omega = 0.0
        self.psi = self.theta = self.wpsi = self.wtheta = 0.0
        self.limits = (-math.pi / 2, math.pi / 2)
        self.speed = 0.0

    @classmethod
    def rotation(
        cls,
        target: int,
        t0: int,
        pose0: RigTForm,
        axis: Vec3,
        omega: float,
        tau: float,
        center: Vec3 | None,
    ) -> Spin:
        """About world axis `axis` (unit) at `omega` rad/s, about `center` (None: the
        target's own origin)."""
        s = cls(target, t0, pose0, tau, center)
        s.axis = axis
        s.omega = s.speed = omega
        return s

    @classmethod
    def turntable(
        cls,
        target: int,
        t0: int,
        pose0: RigTForm,
        frame: TurntableFrame,
        angles: tuple[float, float],
        rates: tuple[float, float],
        limits: tuple[float, float],
        tau: float,
        center: Vec3 | None,
    ) -> Spin:
        """Yaw and pitch going on at `rates` (rad/s) from `angles`: the horizon stays level
        and the pitch within `limits` while it spins."""
        s = cls(target, t0, pose0, tau, center)
        s.frame = frame
        s.psi, s.theta = angles
        s.wpsi, s.wtheta = rates
        s.limits = limits
        s.speed = math.hypot(*rates)
        return s

    @property
    def total_angle(self) -> float:
        """omega tau: how far the spin turns in all."""
        return self.speed * self.tau

    def at(self, t_ns: int) -> tuple[RigTForm, bool]:
        dt = (t_ns - self.t0) * 1e-9
        if dt <= 0.0:
            return self.pose0, False
        tau = self.tau
        done = self.speed * tau * math.exp(-dt / tau) < STOP_RAD
        s = tau if done else decay(dt, tau)
        frame = self.frame
        if frame is not None:
            lo, hi = self.limits
            theta = clamp_pitch(self.theta, self.wtheta * s, lo, hi)
            q = frame.quat(self.psi + self.wpsi * s, theta)
        else:
            h = 0.5 * self.omega * s
            k = math.sin(h)
            a = self.axis
            q = qmul((math.cos(h), a[0] * k, a[1] * k, a[2] * k), self.pose0.r)
        c = self.center
        return _new(RigTForm, (self.pose0.t if c is None else about_point(c, self.u, q), q)), done


def release_spin(
    samples: Sequence[tuple[int, RigTForm, float, float]],
    t_end: int,
    target: int,
    tau: float,
    center: Vec3 | None,
    frame: TurntableFrame | None,
    limits: tuple[float, float],
) -> Spin | None:
    """The spin a drag released at t_end carries on with, or None (too slow, too short).

    The velocity is the change between the pose at the end and the pose at the latest
    sample at least WINDOW_NS earlier (or the drag's start), over that time: one
    reading's timestamp jitter moves it by at most jitter / window, and the readings in
    between do not enter it at all. A hand that stopped before letting go has moved
    nothing over the window: no spin.
    """
    if len(samples) < 2:
        return None
    cut = t_end - WINDOW_NS
    base = 0
    for i in range(len(samples) - 1, -1, -1):
        if samples[i][0] <= cut:
            base = i
            break
    tb, pb, psib, thb = samples[base]
    _, pe, psie, the = samples[-1]
    span_ns = t_end - tb
    if span_ns < MIN_SPAN_NS:
        return None
    span = span_ns * 1e-9
    pose0 = _new(RigTForm, (pe.t, pe.r.normalized()))
    if frame is not None:
        rates = ((psie - psib) / span, (the - thb) / span)
        if math.hypot(*rates) * tau < STOP_RAD:
            return None
        return Spin.turntable(target, t_end, pose0, frame, (psie, the), rates, limits, tau, center)
    delta: Quat = qmul(pose0.r, qconj(pb.r.normalized())).normalized()
    angle = delta.angle()
    if angle / span * tau < STOP_RAD:
        return None
    return Spin.rotation(target, t_end, pose0, delta.axis(), angle / span, tau, center)


class SnapAnimation:
    """RBT interpolation (lerp t, slerp r) from `start` to `end` over `duration_s`."""

    __slots__ = ("duration_ns", "end", "start", "t0", "target")

    def __init__(
        self, target: int, t0: int, start: RigTForm, end: RigTForm, duration_s: float
    ) -> None:
        self.target = target
        self.t0 = t0
        self.start = start
        self.end = end
        self.duration_ns = max(1, round(duration_s * 1e9))

    def at(self, t_ns: int) -> tuple[RigTForm, bool]:
        a = (t_ns - self.t0) / self.duration_ns
        if a >= 1.0:
            return self.end, True
        if a <= 0.0:
            return self.start, False
        return interpolate(self.start, self.end, a), False
