"""Input sources: HID (hidapi), serial (pyserial), evdev, simulated, replay; all yield `Reading`s.

A backend per subpackage (`hid/`, `serial/`, `evdev/`, `sim/`), the recording formats in
`formats/`. The names below are imported on first use (`trackballd._lazy`), so a light
module of the package (`formats`' constants) costs only itself.
"""

from __future__ import annotations

from .. import _lazy
from . import _moved

TYPE_CHECKING = False  # not typing's: see trackballd._lazy
if TYPE_CHECKING:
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

__getattr__, __dir__ = _lazy.exports(
    __name__,
    {
        "readings": "AbsolutePosition DeviceInfo DeviceStatus Motion MultiAxis Reading "
        "RelativeMotion Status",
    },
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
