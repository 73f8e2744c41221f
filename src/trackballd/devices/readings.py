"""The values that flow from every input source into the pipeline.

Frozen and slotted, each stamped with `t_ns` (monotonic nanoseconds, from
`time.monotonic_ns()` or the recording), a per-device `seq` and the
`device_id` of its source. Values are raw, in the HID convention whatever the
wire said: +x right, +y toward the user (down the screen), buttons bit 0 =
button 1 (left), bit 1 = right, bit 2 = middle, bit 3 = fourth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum


@dataclass(frozen=True, slots=True)
class RelativeMotion:
    """Counts moved since the previous report (mice, trackballs)."""

    dx: int = 0
    dy: int = 0
    wheel: int = 0
    hwheel: int = 0
    buttons: int = 0
    t_ns: int = field(default=0, kw_only=True)
    seq: int = field(default=0, kw_only=True)
    device_id: str = field(default="", kw_only=True)

    kind = "relative"


@dataclass(frozen=True, slots=True)
class AbsolutePosition:
    """A position within the device's logical range (tablets, digitizers, touch)."""

    x: int = 0
    y: int = 0
    x_min: int = 0
    x_max: int = 1
    y_min: int = 0
    y_max: int = 1
    pressure: float = 0.0
    touching: bool = False
    buttons: int = 0
    t_ns: int = field(default=0, kw_only=True)
    seq: int = field(default=0, kw_only=True)
    device_id: str = field(default="", kw_only=True)

    kind = "absolute"

    def normalized(self) -> tuple[float, float]:
        """(u, v) in [0, 1]: 0 at x_min / y_min. Degenerate ranges give 0.5."""
        xr = self.x_max - self.x_min
        yr = self.y_max - self.y_min
        u = (self.x - self.x_min) / xr if xr else 0.5
        v = (self.y - self.y_min) / yr if yr else 0.5
        return (min(1.0, max(0.0, u)), min(1.0, max(0.0, v)))


@dataclass(frozen=True, slots=True)
class MultiAxis:
    """Six-axis displacement (3D mice): raw translation and rotation values."""

    tx: int = 0
    ty: int = 0
    tz: int = 0
    rx: int = 0
    ry: int = 0
    rz: int = 0
    buttons: int = 0
    t_ns: int = field(default=0, kw_only=True)
    seq: int = field(default=0, kw_only=True)
    device_id: str = field(default="", kw_only=True)

    kind = "multiaxis"


@dataclass(frozen=True, slots=True)
class Contact:
    """One finger on a multitouch surface: its contact (tracking) id and position, raw."""

    slot: int
    tracking_id: int
    x: int = 0
    y: int = 0
    pressure: float = 0.0


@dataclass(frozen=True, slots=True)
class Contacts:
    """Every finger on a multitouch surface at one moment (touchpads, touch screens), within
    the surface's logical range, in slot order (controller/touch.py maps two of them in a
    row to a gesture)."""

    contacts: tuple[Contact, ...] = ()
    x_min: int = 0
    x_max: int = 1
    y_min: int = 0
    y_max: int = 1
    buttons: int = 0
    t_ns: int = field(default=0, kw_only=True)
    seq: int = field(default=0, kw_only=True)
    device_id: str = field(default="", kw_only=True)

    kind = "contacts"

    def normalized(self) -> tuple[tuple[float, float], ...]:
        """Each contact's (u, v) in [0, 1] of the surface (degenerate ranges give 0.5)."""
        xr = self.x_max - self.x_min
        yr = self.y_max - self.y_min
        return tuple(
            (
                min(1.0, max(0.0, (c.x - self.x_min) / xr)) if xr else 0.5,
                min(1.0, max(0.0, (c.y - self.y_min) / yr)) if yr else 0.5,
            )
            for c in self.contacts
        )


class Status(StrEnum):
    CONNECTED = "connected"
    STALE = "stale"
    LOST = "lost"


@dataclass(frozen=True, slots=True)
class DeviceStatus:
    """A device came, went stale (no data for a while) or was lost (unplugged)."""

    status: Status
    detail: str = ""
    t_ns: int = field(default=0, kw_only=True)
    seq: int = field(default=0, kw_only=True)
    device_id: str = field(default="", kw_only=True)

    kind = "status"


@dataclass(frozen=True, slots=True)
class Tick:
    """The passing of time with no input: the daemon sends these at its output rate while
    something moves on its own (an inertial spin, a snap animation, a 6-DOF puck held
    deflected), so that the pipeline still takes time only from readings and a recording
    replays bit for bit. `device_id` is empty (no device made it)."""

    t_ns: int = field(default=0, kw_only=True)
    seq: int = field(default=0, kw_only=True)
    device_id: str = field(default="", kw_only=True)

    kind = "tick"


Reading = RelativeMotion | AbsolutePosition | MultiAxis | Contacts | DeviceStatus | Tick
"""Anything a device source yields (and the daemon's ticks)."""

Motion = RelativeMotion | AbsolutePosition | MultiAxis
"""Readings that move the pointer."""


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """What we know about an input source before reading from it."""

    device_id: str
    name: str
    kind: str  # "relative" | "absolute" | "multiaxis" | "contacts" | "unknown"
    vid: int = 0
    pid: int = 0
    serial: str = ""
    path: str = ""
    url: str = ""
