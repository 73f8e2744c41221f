"""Input sources: HID (hidapi), serial (pyserial), evdev, simulated, replay; all yield `Reading`s.

A backend per subpackage (`hid/`, `serial/`, `evdev/`, `sim/`), the recording formats in
`formats/`.
"""

from . import _moved
from .readings import (
    AbsolutePosition,
    DeviceInfo,
    DeviceStatus,
    Motion,
    MultiAxis,
    Reading,
    RelativeMotion,
    Status,
)

__all__ = [
    "AbsolutePosition",
    "DeviceInfo",
    "DeviceStatus",
    "Motion",
    "MultiAxis",
    "Reading",
    "RelativeMotion",
    "Status",
]

_moved.install()
