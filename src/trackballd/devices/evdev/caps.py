"""What an evdev device can send (its capability bits and absinfo), and what kind of pointer
that makes it. Plain values: built from python-evdev at open, or from a recording's header.

The kind follows the rules udev's input_id builtin applies (ID_INPUT_MOUSE,
ID_INPUT_TABLET, ...), reduced to the readings trackballd has:

* "multiaxis": all six of X, Y, Z, RX, RY, RZ as REL or as ABS axes (3D mice:
  hid-input maps a SpaceMouse's Multi-axis Controller to REL_X..REL_RZ when its
  descriptor flags them relative, else ABS_X..ABS_RZ; spacenavd reads either),
  unless it has joystick or gamepad buttons (a gamepad has ABS_X..ABS_RZ too);
* "relative": REL_X and REL_Y (mice, trackballs, TrackPoints);
* "absolute": ABS_X and ABS_Y (or ABS_MT_POSITION_X and _Y), not a joystick (tablets,
  touchpads, touch screens);
* "none": anything else (keyboards, power buttons, accelerometers).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from . import codes as C

KIND_RELATIVE = "relative"
KIND_ABSOLUTE = "absolute"
KIND_MULTIAXIS = "multiaxis"
KIND_NONE = "none"

SIX_AXES = (0, 1, 2, 3, 4, 5)  # X, Y, Z, RX, RY, RZ: the same numbers for REL_ and ABS_

TOOL_CODES = frozenset(
    {
        C.BTN_TOOL_PEN,
        C.BTN_TOOL_RUBBER,
        C.BTN_TOOL_BRUSH,
        C.BTN_TOOL_PENCIL,
        C.BTN_TOOL_AIRBRUSH,
        C.BTN_TOOL_FINGER,
        C.BTN_TOOL_MOUSE,
        C.BTN_TOOL_LENS,
        C.BTN_TOOL_QUINTTAP,
        C.BTN_TOOL_DOUBLETAP,
        C.BTN_TOOL_TRIPLETAP,
        C.BTN_TOOL_QUADTAP,
    }
)
"""BTN_TOOL_*: a tool (pen, finger(s), puck) is in range while one of these is down."""


@dataclass(frozen=True, slots=True)
class AbsInfo:
    """`struct input_absinfo` (EVIOCGABS): the axis's range and, from a live device, its value."""

    minimum: int = 0
    maximum: int = 0
    fuzz: int = 0
    flat: int = 0
    resolution: int = 0
    value: int = 0


@dataclass(frozen=True, slots=True)
class KernelState:
    """What the kernel says the device's state is now: the keys down (EVIOCGKEY) and each
    absolute axis's value (EVIOCGABS). After SYN_DROPPED the decoder takes its state from this,
    as libevdev does."""

    keys: frozenset[int] = frozenset()
    abs: Mapping[int, int] = field(default_factory=dict)
    slots: Mapping[int, tuple[int, ...]] = field(default_factory=dict)
    """Per multitouch axis (ABS_MT_*), its value in each slot (EVIOCGMTSLOTS)."""


@dataclass(frozen=True)
class Capabilities:
    """An evdev device's identity and capability bits (EVIOCGBIT, EVIOCGABS, EVIOCGPROP)."""

    name: str = ""
    bus: int = 0
    vid: int = 0
    pid: int = 0
    version: int = 0
    codes: Mapping[int, frozenset[int]] = field(default_factory=dict)
    absinfo: Mapping[int, AbsInfo] = field(default_factory=dict)
    properties: frozenset[int] = frozenset()

    def has(self, ev_type: int, code: int) -> bool:
        return code in self.codes.get(ev_type, frozenset())

    def key_codes(self) -> frozenset[int]:
        return self.codes.get(C.EV_KEY, frozenset())

    def is_joystick(self) -> bool:
        return any(C.BTN_JOYSTICK <= k < C.BTN_DIGI for k in self.key_codes())

    @property
    def kind(self) -> str:
        rel = self.codes.get(C.EV_REL, frozenset())
        ab = self.codes.get(C.EV_ABS, frozenset())
        joystick = self.is_joystick()
        if not joystick and (all(a in rel for a in SIX_AXES) or all(a in ab for a in SIX_AXES)):
            return KIND_MULTIAXIS
        if C.REL_X in rel and C.REL_Y in rel:
            return KIND_RELATIVE
        if not joystick and (
            (C.ABS_X in ab and C.ABS_Y in ab)
            or (C.ABS_MT_POSITION_X in ab and C.ABS_MT_POSITION_Y in ab)
        ):
            return KIND_ABSOLUTE
        return KIND_NONE

    @property
    def mt_protocol(self) -> str:
        """The multitouch protocol (Documentation/input/multi-touch-protocol.rst): "B" with
        slots (ABS_MT_SLOT), "A" without (contacts separated by SYN_MT_REPORT), "" for a
        device with no ABS_MT_POSITION_X/Y."""
        ab = self.codes.get(C.EV_ABS, frozenset())
        if C.ABS_MT_POSITION_X not in ab or C.ABS_MT_POSITION_Y not in ab:
            return ""
        return "B" if C.ABS_MT_SLOT in ab and C.ABS_MT_SLOT in self.absinfo else "A"

    @property
    def multitouch(self) -> bool:
        """Multitouch (protocol A or B): touchpads, touch screens."""
        return bool(self.mt_protocol)

    def buttons(self) -> list[int]:
        """The button codes the readings carry (their bit numbers are `button_bit`'s)."""
        ma = self.kind == KIND_MULTIAXIS
        return sorted(k for k in self.key_codes() if button_bit(k, multiaxis=ma) is not None)

    def summary(self) -> str:
        """One line for `trackballd devices`: '6-DOF, 2 buttons', 'relative, wheel, hi-res ...'."""
        kind = self.kind
        parts = [{KIND_MULTIAXIS: "6-DOF", KIND_NONE: "not a pointer"}.get(kind, kind)]
        rel = self.codes.get(C.EV_REL, frozenset())
        if C.REL_WHEEL in rel or C.REL_WHEEL_HI_RES in rel:
            parts.append("wheel" + (" (hi-res)" if C.REL_WHEEL_HI_RES in rel else ""))
        if C.REL_HWHEEL in rel or C.REL_HWHEEL_HI_RES in rel:
            parts.append("hwheel")
        if self.has(C.EV_ABS, C.ABS_PRESSURE):
            parts.append("pressure")
        if self.multitouch:
            slots = self.absinfo.get(C.ABS_MT_SLOT)
            n = slots.maximum + 1 if slots is not None and self.mt_protocol == "B" else 0
            parts.append(f"multitouch ({n} slots)" if n else "multitouch (protocol A)")
        nb = len(self.buttons())
        if nb:
            parts.append(f"{nb} button" + ("s" if nb != 1 else ""))
        return ", ".join(parts)


def button_bit(code: int, *, multiaxis: bool = False) -> int | None:
    """The readings' bit for an EV_KEY code, or None when it is not a pointer button.

    hid-input turns HID button N of a mouse into BTN_MOUSE + N - 1 (BTN_LEFT, BTN_RIGHT,
    BTN_MIDDLE, BTN_SIDE, ...) and of any other application (a 3D mouse) into BTN_MISC + N - 1
    (BTN_0, BTN_1, ...); the hidraw decoder makes button N bit N - 1, so this does the same:
    a device read through hidraw and through evdev gives the same buttons. A pen's barrel
    buttons are bits 1 and 2 as in the hidraw decoder (BTN_STYLUS3 bit 3).
    """
    if multiaxis and C.BTN_MISC <= code < C.BTN_JOYSTICK:
        return code - C.BTN_MISC  # BTN_0..: a SpaceMouse Pro's button 17 is BTN_LEFT (0x110)
    if C.BTN_MOUSE <= code < C.BTN_JOYSTICK:
        return code - C.BTN_MOUSE
    if code == C.BTN_STYLUS:
        return 1
    if code == C.BTN_STYLUS2:
        return 2
    if code == C.BTN_STYLUS3:
        return 3
    return None
