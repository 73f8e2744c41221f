"""Plain, frozen settings of the controller (no I/O, no pydantic).

`trackballd.config` validates TOML into these; tests and the viewer's local
mode build them directly. Every field has a sane default so `Pipeline()`
works out of the box.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

from ..geometry import RigTForm

Mode = Literal["arcball", "trackball", "rolling", "turntable"]
SphereMapping = Literal["clamp", "hyperbolic"]
TouchMode = Literal["absolute", "relative"]
ConstraintAxis = Literal["none", "camera_x", "camera_y", "camera_z", "body_x", "body_y", "body_z"]

MODES: tuple[Mode, ...] = ("arcball", "trackball", "rolling", "turntable")
TOUCH_MODES: tuple[TouchMode, ...] = ("absolute", "relative")


@dataclass(frozen=True, slots=True)
class ButtonMap:
    """Which buttons do what, as bitmasks in the readings' convention (bit 0 = button 1 = left).

    A drag runs while any of its buttons is held; press-type actions fire on
    the press edge. 0 disables an action.
    """

    rotate: int = 0b001  # left
    translate: int = 0b010  # right
    zoom: int = 0b100  # middle: vertical motion moves along the view axis
    next_target: int = 0
    reset: int = 0
    constrain: int = 0  # held with rotate: rotation about `constraint_axis` only
    toggle_mode: int = 0
    turntable: int = 0  # press: turntable mode for this device (the viewer's `t`)
    # navigation (press edge); any press also stops a spin
    stop_spin: int = 0
    snap: int = 0  # the nearest axis-aligned view
    undo: int = 0
    redo: int = 0
    view_front: int = 0
    view_back: int = 0
    view_left: int = 0
    view_right: int = 0
    view_top: int = 0
    view_bottom: int = 0
    view_iso: int = 0

    @property
    def nav_mask(self) -> int:
        """Every button with a navigation action (one test per press, not eleven)."""
        return (
            self.snap
            | self.undo
            | self.redo
            | self.view_front
            | self.view_back
            | self.view_left
            | self.view_right
            | self.view_top
            | self.view_bottom
            | self.view_iso
        )


@dataclass(frozen=True, slots=True)
class MappingConfig:
    """How one device's readings become motion. Device profiles (by VID:PID) set these."""

    mode: Mode = "arcball"
    gain: float = 1.0  # virtual-cursor pixels per count (relative devices)
    counts_per_inch: float = 400.0  # sensor resolution, for rolling mode
    ball_diameter_mm: float = 34.0  # physical ball, for rolling mode
    invert_x: bool = False
    invert_y: bool = False
    swap_xy: bool = False
    always_drag: bool = False  # motion rotates with no button held (dedicated trackballs)
    wheel_step: float = 0.1  # eye-space units along z per wheel click
    constraint_axis: ConstraintAxis = "none"
    # 6-DOF (3D mice)
    deadzone: float = 0.0  # raw units; |value| below it counts as 0
    full_scale: float = 350.0  # raw value at full deflection
    translation_speed: float = 2.0  # eye units / s at full deflection
    rotation_speed: float = 3.0  # rad / s at full deflection
    axis_scale: tuple[float, float, float, float, float, float] = (1.0,) * 6
    invert_axes: tuple[bool, bool, bool, bool, bool, bool] = (False,) * 6
    axis_map: tuple[int, int, int, int, int, int] = (0, 1, 2, 3, 4, 5)  # out[i] = in[axis_map[i]]
    dominant_axis: bool = False  # keep only the largest of the six
    buttons: ButtonMap = field(default_factory=ButtonMap)
    # Added by the controller (defaults keep older callers working):
    max_dt_s: float = 0.02  # 6-DOF: longest step integrated; also the first step after connect
    # a given world axis; wins over constraint_axis
    constraint_vector: tuple[float, float, float] | None = None
    # multitouch surfaces: one finger's pad position is a point of the window ("absolute")
    # or its motion moves a virtual cursor from the sphere's centre ("relative", gain x)
    touch: TouchMode = "absolute"


@dataclass(frozen=True, slots=True)
class Viewport:
    """The window the sphere lives in (pixels) and the camera's vertical field of view."""

    width: int = 640
    height: int = 480
    fovy_deg: float = 60.0
    z_near: float = 0.1  # positive distances, as make_projection takes them
    z_far: float = 100.0


def _default_objects() -> tuple[RigTForm, ...]:
    return (RigTForm(),)


@dataclass(frozen=True)
class PipelineConfig:
    """The scene and the mappings: what `Pipeline(config)` starts from and `reset()` returns to."""

    viewport: Viewport = field(default_factory=Viewport)
    eye: RigTForm = field(default_factory=lambda: RigTForm((0.0, 0.0, 4.0)))
    objects: tuple[RigTForm, ...] = field(default_factory=_default_objects)
    target: int = 1  # EYE_TARGET (0) or an object, numbered from 1
    sphere_radius: float = 0.25  # fraction of min(width, height), as in the course code
    sphere_mapping: SphereMapping = "clamp"
    mapping: MappingConfig = field(default_factory=MappingConfig)
    devices: Mapping[str, MappingConfig] = field(
        default_factory=lambda: MappingProxyType({})
    )  # per device_id overrides of `mapping`
    # Navigation (docs/controller.md); the defaults keep the poses of older configs.
    up_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)  # turntable: world's and objects' up
    pitch_limits_deg: tuple[float, float] = (-89.0, 89.0)  # turntable: pitch stays within
    inertia: bool = False  # a released rotation drag keeps turning, damped
    damping_s: float = 0.5  # inertia: time constant of the exponential decay
    pivot: tuple[float, float, float] | None = None  # world point rotations turn about
    zoom_to_cursor: bool = False  # wheel and zoom drags move along the ray through the pointer
    snap_duration_s: float = 0.0  # snap views: 0 jumps, else an RBT interpolation this long
    history: int = 32  # undo: completed drags remembered per target

    def mapping_for(self, device_id: str) -> MappingConfig:
        return self.devices.get(device_id, self.mapping)
