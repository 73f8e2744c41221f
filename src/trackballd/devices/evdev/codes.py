"""Linux input event types and codes (the numbers of the kernel's input-event-codes.h).

The decoder and the recording formats need them without a device and without
python-evdev (`evdev.ecodes` holds the same numbers, generated from the same
header when its extension is built); they are ABI and never change. Only the
codes a pointing device uses are named; `code_name` gives the others a number.
"""

from __future__ import annotations

# event types
EV_SYN = 0x00
EV_KEY = 0x01
EV_REL = 0x02
EV_ABS = 0x03
EV_MSC = 0x04

# synchronisation
SYN_REPORT = 0x00
SYN_MT_REPORT = 0x02
SYN_DROPPED = 0x03

# relative axes
REL_X = 0x00
REL_Y = 0x01
REL_Z = 0x02
REL_RX = 0x03
REL_RY = 0x04
REL_RZ = 0x05
REL_HWHEEL = 0x06
REL_WHEEL = 0x08
REL_WHEEL_HI_RES = 0x0B
REL_HWHEEL_HI_RES = 0x0C

# absolute axes
ABS_X = 0x00
ABS_Y = 0x01
ABS_Z = 0x02
ABS_RX = 0x03
ABS_RY = 0x04
ABS_RZ = 0x05
ABS_PRESSURE = 0x18
ABS_MT_SLOT = 0x2F
ABS_MT_POSITION_X = 0x35
ABS_MT_POSITION_Y = 0x36
ABS_MT_TRACKING_ID = 0x39
ABS_MT_PRESSURE = 0x3A
ABS_MT_FIRST = 0x30  # ABS_MT_TOUCH_MAJOR: the per-contact axes run from here ...
ABS_MT_LAST = 0x3D  # ... to ABS_MT_TOOL_Y

# buttons
BTN_MISC = 0x100
BTN_MOUSE = 0x110
BTN_LEFT = 0x110
BTN_RIGHT = 0x111
BTN_MIDDLE = 0x112
BTN_SIDE = 0x113
BTN_EXTRA = 0x114
BTN_JOYSTICK = 0x120
BTN_GAMEPAD = 0x130
BTN_DIGI = 0x140
BTN_TOOL_PEN = 0x140
BTN_TOOL_RUBBER = 0x141
BTN_TOOL_BRUSH = 0x142
BTN_TOOL_PENCIL = 0x143
BTN_TOOL_AIRBRUSH = 0x144
BTN_TOOL_FINGER = 0x145
BTN_TOOL_MOUSE = 0x146
BTN_TOOL_LENS = 0x147
BTN_TOOL_QUINTTAP = 0x148
BTN_STYLUS3 = 0x149
BTN_TOUCH = 0x14A
BTN_STYLUS = 0x14B
BTN_STYLUS2 = 0x14C
BTN_TOOL_DOUBLETAP = 0x14D
BTN_TOOL_TRIPLETAP = 0x14E
BTN_TOOL_QUADTAP = 0x14F

EV_CNT = 0x20
KEY_CNT = 0x300
REL_CNT = 0x10
ABS_CNT = 0x40
INPUT_PROP_CNT = 0x20

HIRES_PER_NOTCH = 120  # REL_*_HI_RES units in one wheel detent (input-event-codes.h)

TYPE_NAMES: dict[int, str] = {
    0: "EV_SYN",
    1: "EV_KEY",
    2: "EV_REL",
    3: "EV_ABS",
    4: "EV_MSC",
    5: "EV_SW",
    17: "EV_LED",
    18: "EV_SND",
    20: "EV_REP",
    21: "EV_FF",
    22: "EV_PWR",
    23: "EV_FF_STATUS",
}
_SYN_NAMES: dict[int, str] = {
    0: "SYN_REPORT",
    1: "SYN_CONFIG",
    2: "SYN_MT_REPORT",
    3: "SYN_DROPPED",
}
_REL_NAMES: dict[int, str] = {
    0: "REL_X",
    1: "REL_Y",
    2: "REL_Z",
    3: "REL_RX",
    4: "REL_RY",
    5: "REL_RZ",
    6: "REL_HWHEEL",
    7: "REL_DIAL",
    8: "REL_WHEEL",
    9: "REL_MISC",
    10: "REL_RESERVED",
    11: "REL_WHEEL_HI_RES",
    12: "REL_HWHEEL_HI_RES",
}
_ABS_NAMES: dict[int, str] = {
    0: "ABS_X",
    1: "ABS_Y",
    2: "ABS_Z",
    3: "ABS_RX",
    4: "ABS_RY",
    5: "ABS_RZ",
    6: "ABS_THROTTLE",
    7: "ABS_RUDDER",
    8: "ABS_WHEEL",
    9: "ABS_GAS",
    10: "ABS_BRAKE",
    16: "ABS_HAT0X",
    17: "ABS_HAT0Y",
    18: "ABS_HAT1X",
    19: "ABS_HAT1Y",
    20: "ABS_HAT2X",
    21: "ABS_HAT2Y",
    22: "ABS_HAT3X",
    23: "ABS_HAT3Y",
    24: "ABS_PRESSURE",
    25: "ABS_DISTANCE",
    26: "ABS_TILT_X",
    27: "ABS_TILT_Y",
    28: "ABS_TOOL_WIDTH",
    32: "ABS_VOLUME",
    33: "ABS_PROFILE",
    40: "ABS_MISC",
    46: "ABS_RESERVED",
    47: "ABS_MT_SLOT",
    48: "ABS_MT_TOUCH_MAJOR",
    49: "ABS_MT_TOUCH_MINOR",
    50: "ABS_MT_WIDTH_MAJOR",
    51: "ABS_MT_WIDTH_MINOR",
    52: "ABS_MT_ORIENTATION",
    53: "ABS_MT_POSITION_X",
    54: "ABS_MT_POSITION_Y",
    55: "ABS_MT_TOOL_TYPE",
    56: "ABS_MT_BLOB_ID",
    57: "ABS_MT_TRACKING_ID",
    58: "ABS_MT_PRESSURE",
    59: "ABS_MT_DISTANCE",
    60: "ABS_MT_TOOL_X",
    61: "ABS_MT_TOOL_Y",
}
_MSC_NAMES: dict[int, str] = {
    0: "MSC_SERIAL",
    1: "MSC_PULSELED",
    2: "MSC_GESTURE",
    3: "MSC_RAW",
    4: "MSC_SCAN",
    5: "MSC_TIMESTAMP",
}
_BTN_NAMES: dict[int, str] = {
    256: "BTN_0",
    257: "BTN_1",
    258: "BTN_2",
    259: "BTN_3",
    260: "BTN_4",
    261: "BTN_5",
    262: "BTN_6",
    263: "BTN_7",
    264: "BTN_8",
    265: "BTN_9",
    272: "BTN_LEFT",
    273: "BTN_RIGHT",
    274: "BTN_MIDDLE",
    275: "BTN_SIDE",
    276: "BTN_EXTRA",
    277: "BTN_FORWARD",
    278: "BTN_BACK",
    279: "BTN_TASK",
    288: "BTN_TRIGGER",
    289: "BTN_THUMB",
    290: "BTN_THUMB2",
    291: "BTN_TOP",
    292: "BTN_TOP2",
    293: "BTN_PINKIE",
    294: "BTN_BASE",
    295: "BTN_BASE2",
    296: "BTN_BASE3",
    297: "BTN_BASE4",
    298: "BTN_BASE5",
    299: "BTN_BASE6",
    303: "BTN_DEAD",
    304: "BTN_SOUTH",
    305: "BTN_EAST",
    306: "BTN_C",
    307: "BTN_NORTH",
    308: "BTN_WEST",
    309: "BTN_Z",
    310: "BTN_TL",
    311: "BTN_TR",
    312: "BTN_TL2",
    313: "BTN_TR2",
    314: "BTN_SELECT",
    315: "BTN_START",
    316: "BTN_MODE",
    317: "BTN_THUMBL",
    318: "BTN_THUMBR",
    320: "BTN_TOOL_PEN",
    321: "BTN_TOOL_RUBBER",
    322: "BTN_TOOL_BRUSH",
    323: "BTN_TOOL_PENCIL",
    324: "BTN_TOOL_AIRBRUSH",
    325: "BTN_TOOL_FINGER",
    326: "BTN_TOOL_MOUSE",
    327: "BTN_TOOL_LENS",
    328: "BTN_TOOL_QUINTTAP",
    329: "BTN_STYLUS3",
    330: "BTN_TOUCH",
    331: "BTN_STYLUS",
    332: "BTN_STYLUS2",
    333: "BTN_TOOL_DOUBLETAP",
    334: "BTN_TOOL_TRIPLETAP",
    335: "BTN_TOOL_QUADTAP",
    336: "BTN_WHEEL",
    337: "BTN_GEAR_UP",
}

_CODE_NAMES: dict[int, dict[int, str]] = {
    EV_SYN: _SYN_NAMES,
    EV_KEY: _BTN_NAMES,
    EV_REL: _REL_NAMES,
    EV_ABS: _ABS_NAMES,
    EV_MSC: _MSC_NAMES,
}


def type_name(ev_type: int) -> str:
    return TYPE_NAMES.get(ev_type, f"EV_{ev_type:#x}")


def code_name(ev_type: int, code: int) -> str:
    """'REL_X', 'BTN_LEFT', ...; codes without a name here (keys) as 'KEY_0x1e'."""
    name = _CODE_NAMES.get(ev_type, {}).get(code)
    if name is not None:
        return name
    prefix = {EV_KEY: "KEY", EV_REL: "REL", EV_ABS: "ABS", EV_MSC: "MSC", EV_SYN: "SYN"}
    return f"{prefix.get(ev_type, type_name(ev_type))}_{code:#x}"
