"""Device profiles: what a device's descriptor gets wrong or leaves out, by VID:PID.

The descriptor decides everything by default. A profile overrides only what
is known to be misdeclared:

* `axes="absolute"`: the 3Dconnexion SpaceNavigator and its siblings flag
  their six axes Input (Data,Var,Rel) but every report holds the puck's
  current displacement, not a delta (spacenavd issue #108, quoted in
  SPACEMOUSE_LAYOUT.md). Treated as absolute, split reports (X,Y,Z in report 1,
  Rx,Ry,Rz in report 2) merge into one current state and coalescing keeps the
  newest value instead of summing.
* `descriptor`: a replacement descriptor for a device whose own is unusable.
* `wheel`: how a two-wheel mouse reports its second wheel, as the kernel's
  per-device driver undoes it (drivers/hid/hid-a4tech.c). `"button7"`
  (A4_2WHEEL_MOUSE_HACK_7, 09da:0006): the horizontal wheel arrives as "button 7
  held + vertical wheel"; button 7 is no button. `"b8"` (A4_2WHEEL_MOUSE_HACK_B8,
  09da:000a, 09da:001a): the usage Generic Desktop 0xB8 in the same report says
  whether the wheel value is horizontal (non-zero) or vertical. hidraw gives the
  raw reports, before that driver; evdev gives them after it, and both agree.

Users meet these as "quirks" (`hid://...?quirks=NAME`, `hid://quirks/NAME`):
"profile" is the configuration's word for a [profiles] table (how motion maps onto
the scene). Quirks entries also name devices for `hid://quirks/NAME` URLs. The ids of the
3Dconnexion devices are those of PySpaceMouse's devices.toml (MIT).
"""

from __future__ import annotations

from dataclasses import dataclass

from ...errors import DeviceError
from . import usages as U

AXES_MODES = ("flags", "absolute", "relative")
WHEEL_QUIRKS = ("", "button7", "b8")


@dataclass(frozen=True, slots=True)
class Profile:
    name: str
    ids: tuple[tuple[int, int], ...]
    description: str = ""
    axes: str = "flags"  # "flags" (the descriptor decides) | "absolute" | "relative"
    descriptor: bytes | None = None
    wheel: str = ""  # "" | "button7" | "b8": see the module docstring

    def __post_init__(self) -> None:
        if self.wheel not in WHEEL_QUIRKS:
            raise DeviceError(
                f"profile {self.name!r}: wheel must be one of {WHEEL_QUIRKS}, not {self.wheel!r}"
            )
        if self.axes not in AXES_MODES:
            raise DeviceError(
                f"profile {self.name!r}: axes must be one of {', '.join(AXES_MODES)}, "
                f"not {self.axes!r}"
            )

    def matches(self, vid: int, pid: int) -> bool:
        return (vid, pid) in self.ids


def _spacemouse(name: str, vid: int, pid: int, description: str) -> Profile:
    return Profile(name, ((vid, pid),), description, axes="absolute")


BUILTIN_PROFILES: tuple[Profile, ...] = (
    _spacemouse("spacenavigator", 0x046D, 0xC626, "3Dconnexion SpaceNavigator"),
    _spacemouse("spaceexplorer", 0x046D, 0xC627, "3Dconnexion SpaceExplorer"),
    _spacemouse("spacepilot", 0x046D, 0xC625, "3Dconnexion SpacePilot"),
    _spacemouse("spacepilot-pro", 0x046D, 0xC629, "3Dconnexion SpacePilot Pro"),
    _spacemouse("spacemouse-pro", 0x046D, 0xC62B, "3Dconnexion SpaceMouse Pro"),
    _spacemouse("spacemouse-compact", 0x256F, 0xC635, "3Dconnexion SpaceMouse Compact"),
    _spacemouse("spacemouse-usb", 0x256F, 0xC641, "3Dconnexion SpaceMouse USB"),
    _spacemouse("spacemouse-wireless", 0x256F, 0xC62E, "3Dconnexion SpaceMouse Wireless"),
    _spacemouse("spacemouse-wireless-new", 0x256F, 0xC63A, "3Dconnexion SpaceMouse Wireless"),
    _spacemouse("spacemouse-pro-wireless", 0x256F, 0xC632, "3Dconnexion SpaceMouse Pro Wireless"),
    _spacemouse(
        "spacemouse-pro-wireless-bt", 0x256F, 0xC638, "3Dconnexion SpaceMouse Pro Wireless (BT)"
    ),
    _spacemouse("spacemouse-enterprise", 0x256F, 0xC633, "3Dconnexion SpaceMouse Enterprise"),
    _spacemouse("universal-receiver", 0x256F, 0xC652, "3Dconnexion Universal Receiver"),
    # The ids and quirks of the kernel's hid-a4tech (a4_devices[] in drivers/hid/hid-a4tech.c).
    Profile(
        "a4tech-wcp32pu",
        ((0x09DA, 0x0006),),
        "A4Tech WCP32PU / WOP-49Z and siblings (second wheel as button 7 + wheel)",
        wheel="button7",
    ),
    Profile(
        "a4tech-x5",
        ((0x09DA, 0x000A), (0x09DA, 0x001A)),
        "A4Tech X5-005D, RP-649 receivers (wheel orientation in usage 0xB8)",
        wheel="b8",
    ),
)

VENDOR_POINTER_PAGES: dict[int, str] = {
    0xFF0D: "Wacom digitizer page (needs the kernel's wacom driver or libwacom)",
}
"""Vendor usage pages known to carry pointer data: an application collection on
one of them makes the device `unsupported` rather than 'not a pointer'."""


def profile_for(vid: int, pid: int) -> Profile | None:
    for p in BUILTIN_PROFILES:
        if p.matches(vid, pid):
            return p
    return None


def get_profile(name: str) -> Profile:
    for p in BUILTIN_PROFILES:
        if p.name == name.lower():
            return p
    known = ", ".join(p.name for p in BUILTIN_PROFILES)
    raise DeviceError(
        f"unknown HID quirks {name!r}; known: {known} (a [profiles] table of the "
        f'configuration is named in the [[devices]] entry, profile = "{name}", not in the URL)'
    )


def is_vendor_pointer_application(app_usage: int) -> bool:
    return U.page_of(app_usage) in VENDOR_POINTER_PAGES
