"""HID usage pages and usages the decoder knows (HID Usage Tables 1.5), as 32-bit values.

A usage is `page << 16 | id`, the form the report-descriptor parser produces
(an extended 4-byte Usage item carries its page; a 1- or 2-byte one takes the
current Usage Page). Only the usages the decoder acts on, plus those that help
`trackballd devices` print readable field lists, are named here.
"""

from __future__ import annotations

# Usage pages
PAGE_GENERIC_DESKTOP = 0x01
PAGE_SIMULATION = 0x02
PAGE_KEYBOARD = 0x07
PAGE_LED = 0x08
PAGE_BUTTON = 0x09
PAGE_CONSUMER = 0x0C
PAGE_DIGITIZER = 0x0D
PAGE_VENDOR_MIN = 0xFF00  # 0xFF00..0xFFFF: vendor-defined


def usage(page: int, uid: int) -> int:
    return (page & 0xFFFF) << 16 | (uid & 0xFFFF)


def page_of(u: int) -> int:
    return (u >> 16) & 0xFFFF


def id_of(u: int) -> int:
    return u & 0xFFFF


def is_vendor_page(page: int) -> bool:
    return page >= PAGE_VENDOR_MIN


# Generic Desktop
GD_POINTER = usage(PAGE_GENERIC_DESKTOP, 0x01)
GD_MOUSE = usage(PAGE_GENERIC_DESKTOP, 0x02)
GD_JOYSTICK = usage(PAGE_GENERIC_DESKTOP, 0x04)
GD_GAMEPAD = usage(PAGE_GENERIC_DESKTOP, 0x05)
GD_KEYBOARD = usage(PAGE_GENERIC_DESKTOP, 0x06)
GD_KEYPAD = usage(PAGE_GENERIC_DESKTOP, 0x07)
GD_MULTI_AXIS = usage(PAGE_GENERIC_DESKTOP, 0x08)
GD_SYSTEM_CONTROL = usage(PAGE_GENERIC_DESKTOP, 0x80)
GD_X = usage(PAGE_GENERIC_DESKTOP, 0x30)
GD_Y = usage(PAGE_GENERIC_DESKTOP, 0x31)
GD_Z = usage(PAGE_GENERIC_DESKTOP, 0x32)
GD_RX = usage(PAGE_GENERIC_DESKTOP, 0x33)
GD_RY = usage(PAGE_GENERIC_DESKTOP, 0x34)
GD_RZ = usage(PAGE_GENERIC_DESKTOP, 0x35)
GD_SLIDER = usage(PAGE_GENERIC_DESKTOP, 0x36)
GD_DIAL = usage(PAGE_GENERIC_DESKTOP, 0x37)
GD_WHEEL = usage(PAGE_GENERIC_DESKTOP, 0x38)
GD_HAT_SWITCH = usage(PAGE_GENERIC_DESKTOP, 0x39)
GD_RESOLUTION_MULTIPLIER = usage(PAGE_GENERIC_DESKTOP, 0x48)

# Consumer
CONSUMER_CONTROL = usage(PAGE_CONSUMER, 0x01)
CONSUMER_AC_PAN = usage(PAGE_CONSUMER, 0x0238)

# Digitizer
DIG_DIGITIZER = usage(PAGE_DIGITIZER, 0x01)
DIG_PEN = usage(PAGE_DIGITIZER, 0x02)
DIG_TOUCH_SCREEN = usage(PAGE_DIGITIZER, 0x04)
DIG_TOUCH_PAD = usage(PAGE_DIGITIZER, 0x05)
DIG_DEVICE_CONFIGURATION = usage(PAGE_DIGITIZER, 0x0E)
DIG_STYLUS = usage(PAGE_DIGITIZER, 0x20)
DIG_FINGER = usage(PAGE_DIGITIZER, 0x22)
DIG_TIP_PRESSURE = usage(PAGE_DIGITIZER, 0x30)
DIG_IN_RANGE = usage(PAGE_DIGITIZER, 0x32)
DIG_TOUCH = usage(PAGE_DIGITIZER, 0x33)
DIG_INVERT = usage(PAGE_DIGITIZER, 0x3C)
DIG_X_TILT = usage(PAGE_DIGITIZER, 0x3D)
DIG_Y_TILT = usage(PAGE_DIGITIZER, 0x3E)
DIG_TIP_SWITCH = usage(PAGE_DIGITIZER, 0x42)
DIG_BARREL_SWITCH = usage(PAGE_DIGITIZER, 0x44)
DIG_ERASER = usage(PAGE_DIGITIZER, 0x45)
DIG_CONFIDENCE = usage(PAGE_DIGITIZER, 0x47)
DIG_CONTACT_ID = usage(PAGE_DIGITIZER, 0x51)
DIG_CONTACT_COUNT = usage(PAGE_DIGITIZER, 0x54)
DIG_SCAN_TIME = usage(PAGE_DIGITIZER, 0x56)
DIG_INPUT_MODE = usage(PAGE_DIGITIZER, 0x52)  # feature: 0 mouse, 3 multi-input (PTP)
DIG_CONTACT_COUNT_MAX = usage(PAGE_DIGITIZER, 0x55)
DIG_SECONDARY_BARREL_SWITCH = usage(PAGE_DIGITIZER, 0x5A)

MULTI_AXES = (GD_X, GD_Y, GD_Z, GD_RX, GD_RY, GD_RZ)
"""The six axes of a 3D mouse, in MultiAxis order tx, ty, tz, rx, ry, rz."""

POINTER_APPLICATIONS = frozenset({GD_POINTER, GD_MOUSE, GD_MULTI_AXIS})
"""Generic Desktop application collections that hold a pointer (plus any Digitizer page one)."""

_PAGE_NAMES = {
    PAGE_GENERIC_DESKTOP: "Generic Desktop",
    PAGE_SIMULATION: "Simulation",
    PAGE_KEYBOARD: "Keyboard",
    PAGE_LED: "LED",
    PAGE_BUTTON: "Button",
    PAGE_CONSUMER: "Consumer",
    PAGE_DIGITIZER: "Digitizer",
}

_NAMES = {
    GD_POINTER: "Pointer",
    GD_MOUSE: "Mouse",
    GD_JOYSTICK: "Joystick",
    GD_GAMEPAD: "Gamepad",
    GD_KEYBOARD: "Keyboard",
    GD_KEYPAD: "Keypad",
    GD_MULTI_AXIS: "Multi-axis Controller",
    GD_SYSTEM_CONTROL: "System Control",
    GD_X: "X",
    GD_Y: "Y",
    GD_Z: "Z",
    GD_RX: "Rx",
    GD_RY: "Ry",
    GD_RZ: "Rz",
    GD_SLIDER: "Slider",
    GD_DIAL: "Dial",
    GD_WHEEL: "Wheel",
    GD_HAT_SWITCH: "Hat Switch",
    GD_RESOLUTION_MULTIPLIER: "Resolution Multiplier",
    CONSUMER_CONTROL: "Consumer Control",
    CONSUMER_AC_PAN: "AC Pan",
    DIG_DIGITIZER: "Digitizer",
    DIG_PEN: "Pen",
    DIG_TOUCH_SCREEN: "Touch Screen",
    DIG_TOUCH_PAD: "Touch Pad",
    DIG_DEVICE_CONFIGURATION: "Device Configuration",
    DIG_STYLUS: "Stylus",
    DIG_FINGER: "Finger",
    DIG_TIP_PRESSURE: "Tip Pressure",
    DIG_IN_RANGE: "In Range",
    DIG_TOUCH: "Touch",
    DIG_INVERT: "Invert",
    DIG_X_TILT: "X Tilt",
    DIG_Y_TILT: "Y Tilt",
    DIG_TIP_SWITCH: "Tip Switch",
    DIG_BARREL_SWITCH: "Barrel Switch",
    DIG_ERASER: "Eraser",
    DIG_CONFIDENCE: "Confidence",
    DIG_CONTACT_ID: "Contact Identifier",
    DIG_CONTACT_COUNT: "Contact Count",
    DIG_SCAN_TIME: "Scan Time",
    DIG_INPUT_MODE: "Input Mode",
    DIG_CONTACT_COUNT_MAX: "Contact Count Maximum",
    DIG_SECONDARY_BARREL_SWITCH: "Secondary Barrel Switch",
}


def page_name(page: int) -> str:
    if page in _PAGE_NAMES:
        return _PAGE_NAMES[page]
    if is_vendor_page(page):
        return f"Vendor 0x{page:04x}"
    return f"Page 0x{page:02x}"


def usage_name(u: int) -> str:
    """'X', 'Button 3', 'Vendor 0xff00:0x0001', 'Consumer:0x00b5'."""
    if u in _NAMES:
        return _NAMES[u]
    page, uid = page_of(u), id_of(u)
    if page == PAGE_BUTTON:
        return f"Button {uid}" if uid else "No Button"
    if is_vendor_page(page):
        return f"Vendor 0x{page:04x}:0x{uid:04x}"
    return f"{page_name(page)}:0x{uid:04x}"


def is_pointer_application(u: int) -> bool:
    """Generic Desktop Pointer / Mouse / Multi-axis, or any Digitizer-page application."""
    return u in POINTER_APPLICATIONS or (page_of(u) == PAGE_DIGITIZER and id_of(u) != 0)
