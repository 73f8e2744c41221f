"""The deterministic pipeline: readings in, poses out.

`Pipeline.feed(reading)` has no I/O and reads no clock: time comes from the
readings, so the same readings and config give bit-identical poses (a replay
reproduces a live run). Per device kind (see docs/controller.md):

- relative (mice, trackballs): a virtual cursor starts at the sphere centre
  when a drag starts and integrates dx, dy times the gain (HID +y is down the
  screen, so y is flipped). When it leaves the sphere the drag is committed
  at the exact rim crossing and re-anchored at the centre, the rest of the
  reading's motion carrying on from there, so rotation goes on forever with no
  jump. Rolling mode turns the target 1:1 with the physical ball.
- absolute (tablets, touch, a window's cursor): the logical range maps onto
  the window; a button or tip contact starts a drag at that point.
- multi-axis (3D mice): rates, integrated over each reading's time step.
- contacts (multitouch surfaces): one finger drags (the pad maps onto the window, or
  moves a virtual cursor), two fingers pan, pinch-zoom and twist-roll, each pose
  computed from its gesture's start (see "Touch gestures" in docs/controller.md).

Button changes act before the motion of the same reading, except releases,
which act after it (a report that carries a release also carries the last
motion of the drag).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from types import MappingProxyType

from ..devices.readings import (
    AbsolutePosition,
    Contacts,
    DeviceStatus,
    MultiAxis,
    Reading,
    RelativeMotion,
    Status,
    Tick,
)
from ..errors import ConfigError
from ..geometry import Quat, RigTForm
from .batch import PoseBatch, RelativeBatch, run_batch
from .config import (
    MODES,
    TOUCH_MODES,
    ButtonMap,
    ConstraintAxis,
    MappingConfig,
    Mode,
    PipelineConfig,
    Viewport,
)
from .inertia import WINDOW_NS, SnapAnimation, Spin, release_spin
from .manipulator import (
    Action,
    Manipulator,
    _Drag,
    _free_rbt,
    _matrix,
    do_m_to_o_wrt_a,
    make_mixed_frame,
    make_pivot_frame,
)
from .nav import VIEW_NAMES, about_point, nearest_axis_aligned, qconj, qmul, rotate, view_pose
from .pose import EYE_TARGET, Pose, _set_dev, _set_rbt, _set_seq, _set_t, _set_target
from .pose import new_pose as _pose
from .sixdof import shape_axes
from .sphere import screen_to_eye_scale, sphere_point
from .touch import TouchView, finger_points, two_finger

_new = tuple.__new__
_onew = object.__new__
_RM = RelativeMotion
_MM_PER_INCH = 25.4
_TOGGLE_CYCLE: tuple[Mode, ...] = ("arcball", "trackball", "rolling")
_VIEW_BUTTONS = ("front", "back", "left", "right", "top", "bottom", "iso")
NAV_ACTIONS = ("snap", "pivot", "stop_spin", "undo", "redo")


def drag_action(buttons: ButtonMap, held: int, always_drag: bool) -> Action | None:
    """What a set of held buttons does: zoom (its button, or rotate + translate
    together, as in the course code), translate, rotate, or nothing."""
    r = held & buttons.rotate
    t = held & buttons.translate
    if held & buttons.zoom or (r and t):
        return "zoom"
    if t:
        return "translate"
    if r or always_drag:
        return "rotate"
    return None


def _check_mapping(m: MappingConfig, where: str) -> None:
    def bad(key: str, why: str) -> ConfigError:
        return ConfigError(f"{where}.{key}: {why}, got {getattr(m, key)!r}")

    if m.mode not in MODES:
        raise bad("mode", f"must be one of {', '.join(MODES)}")
    if m.touch not in TOUCH_MODES:
        raise bad("touch", f"must be one of {', '.join(TOUCH_MODES)}")
    for key in ("gain", "wheel_step", "translation_speed", "rotation_speed"):
        if not math.isfinite(getattr(m, key)):
            raise bad(key, "must be a finite number")
    for key in ("counts_per_inch", "ball_diameter_mm", "max_dt_s"):
        v = getattr(m, key)
        if not (v > 0.0) or not math.isfinite(v):
            raise bad(key, "must be a positive number")
    if not (0.0 <= m.deadzone < m.full_scale) or not math.isfinite(m.full_scale):
        raise bad("deadzone", f"need 0 <= deadzone < full_scale ({m.full_scale})")
    if len(m.axis_scale) != 6 or not all(math.isfinite(v) for v in m.axis_scale):
        raise bad("axis_scale", "needs six finite numbers")
    if len(m.invert_axes) != 6:
        raise bad("invert_axes", "needs six booleans")
    if sorted(m.axis_map) != [0, 1, 2, 3, 4, 5]:
        raise bad("axis_map", "must be a permutation of 0..5")
    if m.constraint_vector is not None:
        v = m.constraint_vector
        if len(v) != 3 or not all(math.isfinite(c) for c in v) or not any(v):
            raise bad("constraint_vector", "must be a non-zero finite 3-vector")


class _Touch:
    """One touch gesture step: the same fingers down since it began (a change of fingers,
    buttons, mode or target, or another device moving the target, starts the next)."""

    __slots__ = ("depth", "drag", "eye0", "fx", "fy", "ids", "last", "mode", "origin", "p0",
                 "pose0", "ray", "roll", "target")  # fmt: skip

    ids: tuple[int, ...]
    target: int
    mode: Mode
    # one finger: the manipulator's drag and the finger's window point at its anchor
    drag: _Drag | None
    fx: float
    fy: float
    # two fingers: their window points, the target's and the eye's pose at the start, the
    # start depth of the target's origin (clamped to the near plane), the last roll
    # (unwrapped: a twist past half a turn goes on), the last pose set; with
    # zoom_to_cursor the ray (rx, ry, -1) through the start centroid and the target's
    # origin in the eye frame at the start
    p0: list[tuple[float, float]]
    pose0: RigTForm
    eye0: RigTForm
    depth: float
    roll: float
    last: RigTForm
    ray: tuple[float, float] | None
    origin: tuple[float, float, float]


class _Dev:
    """Per-device state: its mapping's derived constants, buttons, virtual cursor, drag."""

    __slots__ = (
        "buttons",
        "device_id",
        "drag",
        "hold",
        "kind",
        "last_t",
        "last_xy",
        "mapping",
        "mt",
        "nx",
        "ny",
        "ox",
        "oy",
        "roll_k",
        "rsx",
        "rsy",
        "step",
        "swap",
        "sx",
        "sy",
        "tick_t",
        "touch",
        "touch_undo",
        "ux",
        "uy",
        "wheel_step",
    )

    def __init__(self, device_id: str, mapping: MappingConfig) -> None:
        self.device_id = device_id
        self.buttons = 0
        self.drag: _Drag | None = None
        self.kind: str | None = None  # the reading kind its state belongs to
        self.step: Callable[[_Dev, _Drag, int, int], RigTForm | None] | None = None
        self.last_t: int | None = None
        self.last_xy: tuple[float, float] | None = None
        # a 6-DOF puck's last non-zero shaped reading: ticks integrate it while it is held
        self.hold: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
        self.tick_t = False  # last_t came from a tick, not from this device
        self.touch: _Touch | None = None
        # the (target, pose) when the first finger went down: one undo step per touch
        self.touch_undo: tuple[int, RigTForm] | None = None
        # it sent Contacts: its single-touch AbsolutePosition (the kernel's emulation of
        # the first finger, sent beside the slots) is ignored
        self.mt = False
        self.clear_cursor()
        self.configure(mapping)

    def configure(self, m: MappingConfig) -> None:
        self.mapping = m
        self.swap = m.swap_xy
        ix = -1.0 if m.invert_x else 1.0
        iy = -1.0 if m.invert_y else 1.0
        # window y is up, HID +y is toward the user (down the screen)
        self.sx = m.gain * ix
        self.sy = -m.gain * iy
        self.rsx = ix
        self.rsy = -iy
        # rolling: arc length per count over the ball's radius
        self.roll_k = (_MM_PER_INCH / m.counts_per_inch) / (0.5 * m.ball_diameter_mm)
        self.wheel_step = m.wheel_step

    def clear_cursor(self) -> None:
        self.nx = 0  # counts since the drag's anchor (exact integers)
        self.ny = 0
        self.ux = 0.0  # cursor offset at the anchor, pixels from the sphere centre
        self.uy = 0.0
        self.ox = 0.0  # cursor offset after the last reading
        self.oy = 0.0


class Pipeline:
    """Readings -> poses for one scene (an eye and objects 1..N), deterministically.

    `feed` handles any `Reading`; `feed_batch` handles arrays of relative
    readings from one device and agrees with `feed` to 1e-12.
    """

    def __init__(self, config: PipelineConfig | None = None) -> None:
        cfg = config if config is not None else PipelineConfig()
        self._check_config(cfg)
        self._initial = cfg
        self._config = cfg
        self._m = Manipulator(
            eye=cfg.eye,
            objects=cfg.objects,
            target=cfg.target,
            viewport=cfg.viewport,
            sphere_radius=cfg.sphere_radius,
            sphere_mapping=cfg.sphere_mapping,
        )
        self._devs: dict[str, _Dev] = {}
        self._seq = 0
        self._last_t = 0
        self._spin: Spin | None = None
        self._anim: SnapAnimation | None = None
        # undo/redo: per target, the poses before (after) each completed drag
        self._undo: dict[int, list[RigTForm]] = {}
        self._redo: dict[int, list[RigTForm]] = {}
        self._configure_nav(cfg)

    def _configure_nav(self, cfg: PipelineConfig) -> None:
        self._m.configure_nav(cfg.up_axis, cfg.pitch_limits_deg, cfg.pivot, cfg.zoom_to_cursor)

    @staticmethod
    def _check_config(cfg: PipelineConfig) -> None:
        if not cfg.objects:
            raise ConfigError("objects: a scene needs at least one object")
        n = len(cfg.objects)
        if not isinstance(cfg.target, int) or not 0 <= cfg.target <= n:
            raise ConfigError(
                f"target: must be 0 (the eye) or an object 1..{n}, got {cfg.target!r}"
            )
        if not (cfg.sphere_radius > 0.0) or not math.isfinite(cfg.sphere_radius):
            raise ConfigError(f"sphere_radius: must be > 0, got {cfg.sphere_radius!r}")
        if cfg.sphere_mapping not in ("clamp", "hyperbolic"):
            raise ConfigError(
                f"sphere_mapping: must be clamp or hyperbolic, got {cfg.sphere_mapping!r}"
            )
        vp = cfg.viewport
        if vp.width <= 0 or vp.height <= 0:
            raise ConfigError(f"viewport: needs a positive size, got {vp.width}x{vp.height}")
        if not (0.0 < vp.fovy_deg < 180.0) or not (0.0 < vp.z_near < vp.z_far):
            raise ConfigError(
                f"viewport: need 0 < fovy_deg < 180 and 0 < z_near < z_far, got {vp!r}"
            )
        up = cfg.up_axis
        if len(up) != 3 or not all(math.isfinite(c) for c in up) or not any(up):
            raise ConfigError(f"up_axis: must be a non-zero finite 3-vector, got {up!r}")
        lim = cfg.pitch_limits_deg
        if len(lim) != 2 or not (-90.0 <= lim[0] <= lim[1] <= 90.0):
            raise ConfigError(
                f"pitch_limits_deg: need -90 <= low <= high <= 90 (degrees), got {lim!r}"
            )
        if not (cfg.damping_s > 0.0) or not math.isfinite(cfg.damping_s):
            raise ConfigError(f"damping_s: must be a positive number, got {cfg.damping_s!r}")
        if not (cfg.snap_duration_s >= 0.0) or not math.isfinite(cfg.snap_duration_s):
            raise ConfigError(
                f"snap_duration_s: must be 0 or more seconds, got {cfg.snap_duration_s!r}"
            )
        if cfg.pivot is not None and (
            len(cfg.pivot) != 3 or not all(math.isfinite(c) for c in cfg.pivot)
        ):
            raise ConfigError(f"pivot: must be a finite point [x, y, z], got {cfg.pivot!r}")
        if isinstance(cfg.history, bool) or not isinstance(cfg.history, int) or cfg.history < 0:
            raise ConfigError(f"history: must be an integer >= 0, got {cfg.history!r}")
        _check_mapping(cfg.mapping, "mapping")
        for dev_id, m in cfg.devices.items():
            _check_mapping(m, f"devices[{dev_id!r}]")

    # ----- state ---------------------------------------------------------
    @property
    def config(self) -> PipelineConfig:
        """The current configuration (after set_* / select_target calls)."""
        return self._config

    @property
    def manipulator(self) -> Manipulator:
        return self._m

    @property
    def target(self) -> int:
        return self._m.target

    def mode(self, device_id: str | None = None) -> Mode:
        """The mode of `device_id`'s mapping (the default mapping's for None)."""
        if device_id is None:
            return self._config.mapping.mode
        return self._config.mapping_for(device_id).mode

    def poses(self) -> dict[int, RigTForm]:
        """The current pose of every target: 0 is the eye, objects from 1."""
        return self._m.poses()

    def sphere(self) -> tuple[float, float, float]:
        """The arcball circle (cx, cy, r) in window pixels (y up), for the viewer."""
        return self._m.sphere()

    @property
    def animating(self) -> bool:
        """Whether something moves with no input (a spin, a snap animation, a 6-DOF puck held
        deflected): while it does, the daemon feeds `Tick`s at its output rate."""
        if self._spin is not None or self._anim is not None:
            return True
        for dev in self._devs.values():  # noqa: SIM110  # a loop, not any(): asked per batch
            if dev.hold is not None:
                return True
        return False

    def state_key(self) -> tuple[int, int, Mode, tuple[float, float, float] | None, float, bool]:
        """(target, targets incl. the eye, mode, pivot, spin speed or 0, animating): what
        the stream's STATE message carries. The daemon compares it after every batch, so
        it is one call instead of six property reads."""
        m = self._m
        spin = self._spin
        return (
            m._target,
            len(self._config.objects) + 1,
            self._config.mapping.mode,
            m._pivot,
            0.0 if spin is None else spin.speed,
            self.animating,
        )

    @property
    def spin(self) -> Spin | None:
        """The inertial spin going on, if any (its target, angular speed and total angle)."""
        return self._spin

    @property
    def pivot(self) -> tuple[float, float, float] | None:
        return self._m.pivot

    # ----- control -------------------------------------------------------
    def _emit(self, targets: list[int], t_ns: int, device_id: str) -> list[Pose]:
        out = []
        m = self._m
        for t in targets:
            self._seq += 1
            out.append(_pose(self._seq, t_ns, device_id, t, m.pose(t)))
        return out

    def _all_targets(self) -> list[int]:
        return list(range(len(self._config.objects) + 1))

    def _drop_drags(self) -> None:
        self._m.end_drag()
        for dev in self._devs.values():
            dev.drag = None
            dev.touch = None
            dev.touch_undo = None
        self._spin = None
        self._anim = None

    def stop_spin(self) -> None:
        """Stop an inertial spin or a snap animation where the last tick left it."""
        self._spin = None
        self._anim = None

    def set_pivot(self, pivot: tuple[float, float, float] | None) -> None:
        """Rotations turn about this world point (None: each target's own origin)."""
        self._drop_drags()
        self._m.set_pivot(pivot)  # ValueError for a non-finite point
        p = self._m.pivot
        self._config = replace(self._config, pivot=p)

    def reset(self) -> list[Pose]:
        """Every target back to its home pose (config.eye / config.objects); the target and
        the modes back to the initial config's. Returns the poses of all targets."""
        self._reset_scene()
        return self._emit(self._all_targets(), self._last_t, "")

    def _reset_scene(self) -> None:
        self._drop_drags()
        init = self._initial
        cfg = self._config
        self._config = replace(cfg, target=init.target, mapping=init.mapping, devices=init.devices)
        for dev in self._devs.values():
            dev.configure(self._config.mapping_for(dev.device_id))
            dev.clear_cursor()
        self._m.reset(eye=cfg.eye, objects=cfg.objects)
        self._m.select_target(init.target)
        self._m.set_pivot(init.pivot)
        self._config = replace(self._config, pivot=init.pivot)
        for dev in self._devs.values():
            dev.hold = None

    def select_target(self, target: int) -> None:
        """Manipulate `target` from now on: EYE_TARGET (0) or an object 1..N."""
        n = len(self._config.objects)
        if isinstance(target, bool) or not isinstance(target, int) or not 0 <= target <= n:
            raise ValueError(
                f"target must be {EYE_TARGET} (the eye) or an object 1..{n}, got {target!r}"
            )
        self._drop_drags()
        self._m.select_target(target)
        self._config = replace(self._config, target=target)

    def set_mode(self, mode: Mode, device_id: str | None = None) -> None:
        """Set the mode of one device (by id), or of every mapping (None): the default and
        each device's own (a control message "mode" means the whole daemon).

        A drag in progress is committed; if its button is still held the drag
        carries on in the new mode.
        """
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        cfg = self._config
        if device_id is None:
            devices = {k: replace(v, mode=mode) for k, v in cfg.devices.items()}
            self._config = replace(
                cfg, mapping=replace(cfg.mapping, mode=mode), devices=MappingProxyType(devices)
            )
        else:
            devices = dict(cfg.devices)
            devices[device_id] = replace(cfg.mapping_for(device_id), mode=mode)
            self._config = replace(cfg, devices=MappingProxyType(devices))
        self._drop_drags()
        for dev in self._devs.values():
            dev.configure(self._config.mapping_for(dev.device_id))

    def set_viewport(self, viewport: Viewport) -> None:
        if viewport.width <= 0 or viewport.height <= 0:
            raise ValueError(
                f"viewport needs a positive size, got {viewport.width}x{viewport.height}"
            )
        self._drop_drags()
        self._m.set_viewport(viewport)
        self._config = replace(self._config, viewport=viewport)

    def set_eye(self, eye: RigTForm) -> list[Pose]:
        """Put the eye at `eye` (it also becomes the eye's home for reset())."""
        if not isinstance(eye, RigTForm):
            raise TypeError(f"set_eye takes a RigTForm, got {type(eye).__name__}")
        self._drop_drags()
        self._m.set_eye(eye)
        self._config = replace(self._config, eye=eye)
        return self._emit([EYE_TARGET], self._last_t, "")

    # ----- devices -------------------------------------------------------
    def _device(self, device_id: str) -> _Dev:
        dev = self._devs.get(device_id)
        if dev is None:
            dev = _Dev(device_id, self._config.mapping_for(device_id))
            self._devs[device_id] = dev
        return dev

    def _press_actions(self, dev: _Dev, presses: int, moved: list[int]) -> None:
        """Press-edge actions: reset, next target, mode buttons, views. Any press stops a spin."""
        self._spin = None
        self._anim = None
        bm = dev.mapping.buttons
        if presses & bm.reset:
            self._reset_scene()
            for t in self._all_targets():
                if t not in moved:
                    moved.append(t)
        if presses & bm.next_target:
            n = len(self._config.objects)
            t = self._m.target
            self.select_target(1 if t == EYE_TARGET else (t + 1 if t < n else EYE_TARGET))
        if presses & bm.nav_mask:
            self._nav_presses(bm, presses, moved)
        if presses & bm.toggle_mode:
            # the seed's balls in turn; turntable (a different kind of control) is left
            # by the toggle but entered only by its own button, the profile or a "mode"
            # message, so existing toggle configs keep their cycle
            mode = dev.mapping.mode
            cycle = _TOGGLE_CYCLE
            nxt = cycle[(cycle.index(mode) + 1) % len(cycle)] if mode in cycle else cycle[0]
            self.set_mode(nxt, dev.device_id)
        if presses & bm.turntable and not presses & bm.toggle_mode:
            self.set_mode("turntable", dev.device_id)

    def _nav_presses(self, bm: ButtonMap, presses: int, moved: list[int]) -> None:
        """Snap, view, undo and redo buttons (stop_spin needs nothing more: a press stops)."""
        t = self._last_t
        out: list[int] = []
        if presses & bm.snap:
            out += self._snap("nearest", t)
        for name in _VIEW_BUTTONS:
            if presses & getattr(bm, "view_" + name):
                out += self._snap(name, t)
        if presses & bm.undo:
            out += self._history(self._undo, self._redo)
        if presses & bm.redo:
            out += self._history(self._redo, self._undo)
        for target in out:
            if target not in moved:
                moved.append(target)

    def _constraint(
        self, dev: _Dev, held: int
    ) -> ConstraintAxis | tuple[float, float, float] | None:
        m = dev.mapping
        axis: ConstraintAxis | tuple[float, float, float]
        axis = m.constraint_vector if m.constraint_vector is not None else m.constraint_axis
        if axis == "none":
            return None
        bm = m.buttons
        # with no constrain button mapped the configured axis applies to every drag
        if bm.constrain and not held & bm.constrain:
            return None
        return axis

    def _ensure_drag(self, dev: _Dev, held: int) -> _Drag | None:
        """Make the manipulator's drag match what `dev`'s held buttons ask for."""
        m = dev.mapping
        action = drag_action(m.buttons, held, m.always_drag)
        man = self._m
        d = dev.drag
        if action is None:
            if d is not None:
                if d is man._drag:
                    self._released(d)
                    man.end_drag()
                dev.drag = None
            return None
        constraint = self._constraint(dev, held) if action == "rotate" else None
        if (
            d is not None
            and d is man._drag
            and d.action == action
            and d.mode == m.mode
            and d.target == man.target
            and d.constraint == constraint
        ):
            return d
        man.end_drag()
        cx, cy = man._center(man.target)
        d = man._begin(action, m.mode, constraint, cx, cy, 0.0, 0.0)
        self._began(d)
        dev.clear_cursor()
        dev.drag = d
        dev.step = self._choose_step(d)
        return d

    def _began(self, d: _Drag) -> None:
        """A drag started: spins stop; its start pose is kept for undo; with inertia its
        rotations are sampled for the release velocity."""
        self._spin = None
        self._anim = None
        pose = self._m.pose(d.target)
        d.start = pose
        if self._config.inertia and d.action == "rotate":
            d.trk = [(self._last_t, pose, d.psi, d.theta)]

    def _released(self, d: _Drag) -> None:
        """The drag's button went up: remember it for undo and maybe spin on."""
        man = self._m
        pose = man.pose(d.target)
        if pose != d.start and self._config.history:
            stack = self._undo.setdefault(d.target, [])
            stack.append(d.start)
            del stack[: -self._config.history]
            self._redo.pop(d.target, None)
        self._release_spin(d)

    def _release_spin(self, d: _Drag) -> None:
        """With inertia, a rotation drag let go spins on at its release velocity."""
        man = self._m
        trk = d.trk
        if trk is None:
            return
        lo, hi = man.pitch_limits
        self._spin = release_spin(
            trk, self._last_t, d.target, self._config.damping_s, d.pv, d.frame, (lo, hi)
        )

    def _choose_step(self, d: _Drag) -> Callable[[_Dev, _Drag, int, int], RigTForm | None]:
        if d.action != "rotate":
            return self._step_translate
        if d.mode == "turntable":
            return self._step_turn
        if d.mode == "rolling":
            return self._step_roll
        if d.axis is None:
            return self._step_free if d.pv is None else self._step_free_pivot
        return self._step_constrained

    # ----- feed ----------------------------------------------------------
    def _check_kind(
        self, reading: RelativeMotion | AbsolutePosition | MultiAxis | Contacts
    ) -> None:
        """A device id whose readings change kind (touchpads send relative and absolute
        reports under one id) starts afresh: its drag ends where it is, no jump."""
        # The device is made here if new, so its first reading sets its kind: a drag
        # begun by a first absolute reading must end when relative ones follow.
        dev = self._device(reading.device_id)
        if dev.kind == reading.kind:
            return
        if dev.kind is not None:
            if dev.drag is not None and dev.drag is self._m._drag:
                self._m.end_drag()
            dev.drag = None
            dev.step = None
            dev.buttons = 0
            dev.last_t = None
            dev.last_xy = None
            dev.touch = None
            dev.touch_undo = None
            dev.clear_cursor()
        dev.kind = reading.kind

    def feed(self, reading: Reading) -> list[Pose]:
        """One reading in; the poses of the targets it moved out (often none or one)."""
        if type(reading) is _RM:
            # the hot path: motion within a drag, no button change, no wheel
            dev = self._devs.get(reading.device_id)
            if dev is not None:
                d = dev.drag
                if (
                    d is not None
                    and dev.kind == "relative"
                    and d is self._m._drag
                    and reading.buttons == dev.buttons
                    and not reading.wheel
                ):
                    self._last_t = t_ns = reading.t_ns
                    dx = reading.dx
                    dy = reading.dy
                    if not (dx or dy):
                        return []
                    rbt = dev.step(dev, d, dx, dy)  # type: ignore[misc]
                    if rbt is None:
                        return []
                    trk = d.trk
                    if trk is not None:
                        trk.append((t_ns, rbt, d.psi, d.theta))
                        if len(trk) > 1024:
                            _prune(trk, t_ns)
                    self._seq = seq = self._seq + 1
                    p = _onew(Pose)
                    _set_seq(p, seq)
                    _set_t(p, t_ns)
                    _set_dev(p, reading.device_id)
                    _set_target(p, d.target)
                    _set_rbt(p, rbt)
                    return [p]
            self._check_kind(reading)
            return self._relative(reading)
        if isinstance(reading, Contacts):
            self._check_kind(reading)
            return self._contacts(reading)
        if isinstance(reading, AbsolutePosition):
            dev = self._devs.get(reading.device_id)
            if dev is not None and dev.mt:
                self._last_t = reading.t_ns
                return []  # the first finger again, beside its Contacts
            self._check_kind(reading)
            return self._absolute(reading)
        if isinstance(reading, MultiAxis):
            self._check_kind(reading)
            return self._multiaxis(reading)
        if isinstance(reading, DeviceStatus):
            return self._status(reading)
        if isinstance(reading, Tick):
            return self._tick(reading)
        if isinstance(reading, RelativeMotion):
            self._check_kind(reading)
            return self._relative(reading)
        raise TypeError(
            f"feed() takes a Reading (RelativeMotion, AbsolutePosition, MultiAxis, "
            f"Contacts, DeviceStatus, Tick), got {type(reading).__name__}"
        )

    def newest(self, batch: Sequence[Reading], *, advance: bool = False) -> tuple[Pose, int] | None:
        """The last pose feeding `batch` would give, and how many poses feeding it gives,
        bit for bit, without feeding it (nothing changes here). None unless that is cheap
        to know: motion of one device within a free arcball / trackball drag (no pivot,
        no constraint), no button change, no wheel, the cursor inside the sphere after
        every reading (a rim crossing re-anchors the drag, which only feeding does).

        Between re-anchors such a drag's pose is a function of where its cursor is, and
        the cursor sums integer counts, so the newest pose is known from the counts
        alone. A publisher can send it before feeding the batch, whose other poses it
        supersedes (the daemon's direct path), and still have them all recorded.

        With `advance` it also leaves the pipeline where feeding the batch would (cursor,
        pose, seq and time, bit for bit) without making the other poses, when nothing
        else would read them: the drag samples no release velocity (inertia off). It
        answers only if it did so (None: nothing changed; ask without, then feed). With
        `advance` a batch whose cursor leaves the sphere is answered too: its readings
        go through feed's own step, re-anchors and all, without the poses."""
        if not batch:
            return None
        r0 = batch[0]
        if type(r0) is not _RM:
            return None
        device_id = r0.device_id
        dev = self._devs.get(device_id)
        if dev is None or dev.kind != "relative":
            return None
        d = dev.drag
        if d is None or d is not self._m._drag:
            return None
        if getattr(dev.step, "__func__", None) is not Pipeline._step_free:
            return None
        buttons = dev.buttons
        swap = dev.swap
        nx = dev.nx
        ny = dev.ny
        ux = dev.ux
        uy = dev.uy
        sx = dev.sx
        sy = dev.sy
        r2 = d.r2
        ox = oy = rho2 = 0.0
        count = 0
        last = r0
        for r in batch:
            # feed's hot path for each reading, or the answer is not known here
            if type(r) is not _RM or r.device_id != device_id or r.buttons != buttons:
                return None
            if r.wheel:
                return None
            dx = r.dx
            dy = r.dy
            if not (dx or dy):
                continue
            if swap:
                dx, dy = dy, dx
            nx += dx
            ny += dy
            ox = ux + sx * nx
            oy = uy + sy * ny
            rho2 = ox * ox + oy * oy
            if rho2 > r2:
                if advance and d.trk is None:
                    return self._advance_stepping(batch, device_id, dev, d)
                return None
            count += 1
            last = r
        if not count or (advance and d.trk is not None):
            return None
        rbt = _free_rbt(d, ox, oy, rho2)
        seq = self._seq + count
        if advance:  # what feeding the batch's readings one by one leaves behind
            self._last_t = batch[-1].t_ns
            dev.nx = nx
            dev.ny = ny
            dev.ox = ox
            dev.oy = oy
            if d.target:
                self._m._objects[d.target - 1] = rbt
            else:
                self._m._eye = rbt
            self._seq = seq
        return _pose(seq, last.t_ns, device_id, d.target, rbt), count

    def _advance_stepping(
        self, batch: Sequence[Reading], device_id: str, dev: _Dev, d: _Drag
    ) -> tuple[Pose, int] | None:
        """`newest(batch, advance=True)` for a batch whose cursor leaves the sphere: the
        re-anchoring is feed's, so each reading goes through feed's own step (the same
        float operations, in the same order), and only the last pose is made. A user
        dragging past the ball's edge sends such batches one after another, and feeding
        them cost a pose's latency 2-3x at 8 kHz (docs/performance.md)."""
        buttons = dev.buttons
        for r in batch:  # all of it feed's hot path, or nothing changes
            if type(r) is not _RM or r.device_id != device_id or r.buttons != buttons:
                return None
            if r.wheel:
                return None
        step = self._step_free
        count = 0
        rbt = None
        last = batch[0]
        for r in batch:
            if type(r) is _RM and (r.dx or r.dy):  # (all of them _RM: checked above)
                rbt = step(dev, d, r.dx, r.dy)
                count += 1
                last = r
        if rbt is None:  # (not reached: the reading that left the sphere moved)
            return None
        self._last_t = batch[-1].t_ns
        self._seq = seq = self._seq + count
        return _pose(seq, last.t_ns, device_id, d.target, rbt), count

    def _relative(self, rd: RelativeMotion) -> list[Pose]:
        self._last_t = rd.t_ns
        dev = self._device(rd.device_id)
        moved: list[int] = []
        b = rd.buttons
        prev = dev.buttons
        if b != prev:
            presses = b & ~prev
            if presses:
                self._press_actions(dev, presses, moved)
        d = self._ensure_drag(dev, b | prev)
        if rd.wheel:
            cursor = None
            if d is not None and self._config.zoom_to_cursor:
                cursor = (d.cx + dev.ox, d.cy + dev.oy)  # the virtual cursor
            self._m.zoom_by(rd.wheel * dev.wheel_step, cursor)
            t = self._m.target if d is None else d.target
            if t not in moved:
                moved.append(t)
        step = dev.step
        if d is not None and step is not None and (rd.dx or rd.dy):
            rbt = step(dev, d, rd.dx, rd.dy)
            if rbt is not None:
                if d.trk is not None:
                    d.trk.append((rd.t_ns, rbt, d.psi, d.theta))
                if d.target not in moved:
                    moved.append(d.target)
        if b != prev:
            dev.buttons = b
            self._ensure_drag(dev, b)
        return self._emit(moved, rd.t_ns, rd.device_id)

    # Each step turns one reading's counts into the target's new pose (or None).
    def _cursor(self, dev: _Dev, d: _Drag, dx: int, dy: int) -> tuple[float, float]:
        """Advance the virtual cursor; re-anchor at the centre if it left the sphere."""
        if dev.swap:
            dx, dy = dy, dx
        nx = dev.nx + dx
        ny = dev.ny + dy
        ox = dev.ux + dev.sx * nx
        oy = dev.uy + dev.sy * ny
        if ox * ox + oy * oy > d.r2:
            ox, oy = self._reanchor(dev, d, dev.ox, dev.oy, ox, oy)
        else:
            dev.nx = nx
            dev.ny = ny
        dev.ox = ox
        dev.oy = oy
        return ox, oy

    def _step_free(self, dev: _Dev, d: _Drag, dx: int, dy: int) -> RigTForm:
        # inlined _cursor; the sphere mapping, arcball/trackball and composition are
        # _free_rbt (shared with `newest`): this is the path the 3 us budget is for
        if dev.swap:
            dx, dy = dy, dx
        nx = dev.nx + dx
        ny = dev.ny + dy
        ox = dev.ux + dev.sx * nx
        oy = dev.uy + dev.sy * ny
        rho2 = ox * ox + oy * oy
        if rho2 > d.r2:
            ox, oy = self._reanchor(dev, d, dev.ox, dev.oy, ox, oy)
            rho2 = ox * ox + oy * oy
        else:
            dev.nx = nx
            dev.ny = ny
        dev.ox = ox
        dev.oy = oy
        rbt = _free_rbt(d, ox, oy, rho2)
        if d.target:
            self._m._objects[d.target - 1] = rbt
        else:
            self._m._eye = rbt
        return rbt

    def _step_free_pivot(self, dev: _Dev, d: _Drag, dx: int, dy: int) -> RigTForm:
        # the free step turns about the target's origin; about a pivot the origin moves too
        q = self._step_free(dev, d, dx, dy).r
        pv = d.pv
        assert pv is not None
        rbt = _new(RigTForm, (about_point(pv, d.pu, q), q))
        self._m._set_pose(d.target, rbt)
        return rbt

    def _step_constrained(self, dev: _Dev, d: _Drag, dx: int, dy: int) -> RigTForm:
        ox, oy = self._cursor(dev, d, dx, dy)
        return self._m._move_offset(d, ox, oy)

    def _step_turn(self, dev: _Dev, d: _Drag, dx: int, dy: int) -> RigTForm:
        # turntable has no rim: the counts are motion, not a position on the sphere
        if dev.swap:
            dx, dy = dy, dx
        return self._m._turn(d, dev.sx * dx, dev.sy * dy)

    def _step_translate(self, dev: _Dev, d: _Drag, dx: int, dy: int) -> RigTForm:
        if dev.swap:
            dx, dy = dy, dx
        dev.nx += dx
        dev.ny += dy
        ox = dev.sx * dev.nx
        oy = dev.sy * dev.ny
        dev.ox = ox
        dev.oy = oy
        if d.action == "translate":
            return self._m._translate_px(d, ox, oy, 0.0)
        return self._m._translate_px(d, 0.0, 0.0, -oy)

    def _step_roll(self, dev: _Dev, d: _Drag, dx: int, dy: int) -> RigTForm:
        if dev.swap:
            dx, dy = dy, dx
        mx = dev.rsx * dx
        my = dev.rsy * dy
        dist = math.sqrt(mx * mx + my * my)
        # angle = arc length / ball radius; the sensor's counts are the arc length
        return self._m._roll(d, mx / dist, my / dist, dist * dev.roll_k)

    def _reanchor(
        self, dev: _Dev, d: _Drag, px: float, py: float, ox: float, oy: float
    ) -> tuple[float, float]:
        """The cursor went from p (inside) to o (outside the sphere): commit the rotation at
        the rim crossing, re-anchor at the centre and carry on with the remainder o - rim.

        Continuity: the pose at the crossing is the committed pose, and the new
        drag starts there with zero rotation, so the pose is a continuous function
        of the cursor's path however the path is cut into readings.
        """
        rims: list[float] = []
        ox, oy = self._rim_walk(d.r2, px, py, ox, oy, rims)
        if d.axis is None:
            for i in range(0, len(rims), 2):
                self._commit_free(d, rims[i], rims[i + 1])
        else:
            man = self._m
            for i in range(0, len(rims), 2):
                rx, ry = rims[i], rims[i + 1]
                if d.hyper:
                    v = man._sphere_vec(d, rx, ry)
                else:
                    rr = math.sqrt(rx * rx + ry * ry)
                    v = man._constrain(d, (rx / rr, ry / rr, 0.0))
                if v is not None and d.v1 is not None:
                    man._rotate_vecs(d, d.v1, v)
                man._rebase(d, 0.0, 0.0)
        dev.nx = 0
        dev.ny = 0
        dev.ux = ox
        dev.uy = oy
        return ox, oy

    @staticmethod
    def _rim_walk(
        r2: float, px: float, py: float, ox: float, oy: float, rims: list[float]
    ) -> tuple[float, float]:
        """The 2-D half of `_reanchor`: the cursor went from p (inside the circle of squared
        radius r2) to o (outside). Appends each rim crossing rx, ry to `rims` (more than
        one when the remainder is still outside) and returns the remainder, inside.

        None of it depends on the rotation, which is why the batch path can find every
        crossing of a span first and commit them all afterwards.
        """
        sqrt = math.sqrt
        while True:
            ddx = ox - px
            ddy = oy - py
            a = ddx * ddx + ddy * ddy
            b = 2.0 * (px * ddx + py * ddy)
            c = px * px + py * py - r2  # <= 0: p is inside
            disc = b * b - 4.0 * a * c
            # (the clamps are max(x, 0.0) and min(x, 1.0) to the bit, -0.0 and nan too,
            # without the calls: the batch path runs this at every crossing)
            sq = sqrt(0.0 if disc < 0.0 else disc)
            # the root in [0, 1], in the form that does not cancel
            if b >= 0.0:
                q = -0.5 * (b + sq)
                s = c / q if q != 0.0 else 0.0
            else:
                s = 0.5 * (sq - b) / a
            if s < 0.0:
                s = 0.0
            elif s > 1.0:
                s = 1.0
            rx = px + s * ddx
            ry = py + s * ddy
            rims.append(rx)
            rims.append(ry)
            ox -= rx
            oy -= ry
            if ox * ox + oy * oy <= r2:
                return ox, oy
            px = py = 0.0

    def _commit_free(self, d: _Drag, rx: float, ry: float) -> None:
        """Pose at rim point (rx, ry) of a free relative drag becomes the drag's new start,
        with the anchor back at the centre (what Manipulator._rebase does, lean: the
        batch path runs this at every re-anchor)."""
        if d.hyper:
            vx, vy, vz = sphere_point(rx, ry, d.radius, True)
        else:
            rr = 1.0 / math.sqrt(rx * rx + ry * ry)
            vx = rx * rr
            vy = ry * rr
            vz = 0.0
        if d.mode == "trackball":
            hz = vz + 1.0
            n = 1.0 / math.sqrt(vx * vx + vy * vy + hz * hz)
            mw = hz * n
            mx = -vy * n
            my = vx * n
        else:
            mw = vz
            mx = -vy
            my = vx
        m = d.m9
        wx = m[0] * mx + m[1] * my
        wy = m[3] * mx + m[4] * my
        wz = m[6] * mx + m[7] * my
        bw, bx, by, bz = d.b
        qw = mw * bw - wx * bx - wy * by - wz * bz
        qx = mw * bx + bw * wx + wy * bz - wz * by
        qy = mw * by + bw * wy + wz * bx - wx * bz
        qz = mw * bz + bw * wz + wx * by - wy * bx
        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        r = _new(Quat, (qw * n, qx * n, qy * n, qz * n))
        d.b = r
        if d.target == EYE_TARGET:
            d.m9 = _matrix(r, -1.0)
        if d.pv is not None:  # turning about a pivot moves the origin too
            d.t0 = about_point(d.pv, d.pu, r)
        self._m._set_pose(d.target, _new(RigTForm, (d.t0, r)))

    def _absolute(self, rd: AbsolutePosition) -> list[Pose]:
        self._last_t = rd.t_ns
        dev = self._device(rd.device_id)
        man = self._m
        vp = man.viewport
        u, v = rd.normalized()
        # logical range -> window pixels (pixel centres as the course: 0 .. size - 1),
        # HID y grows downwards, window y upwards
        x = u * (vp.width - 1)
        y = (1.0 - v) * (vp.height - 1)
        # the tip of a pen (or a touch) is button 1 unless the device reports buttons
        b = rd.buttons if rd.buttons else (1 if rd.touching else 0)
        prev = dev.buttons
        moved: list[int] = []
        if b != prev:
            presses = b & ~prev
            if presses:
                self._press_actions(dev, presses, moved)
        m = dev.mapping
        # unlike a relative report, a lift-off report's position is where the pen
        # hovers afterwards: button changes (releases too) act before the position
        held = b
        action = drag_action(m.buttons, held, False)
        d = dev.drag
        if action is not None:
            constraint = self._constraint(dev, held) if action == "rotate" else None
            if not (
                d is not None
                and d is man._drag
                and d.action == action
                and d.mode == m.mode
                and d.target == man.target
                and d.constraint == constraint
            ):
                man.end_drag()
                cx, cy = man._center(man.target)
                d = man._begin(action, m.mode, constraint, cx, cy, x - cx, y - cy)
                self._began(d)
                dev.drag = d
            elif dev.last_xy != (x, y):
                rbt = man._move_offset(d, x - d.cx, y - d.cy)
                if d.trk is not None:
                    d.trk.append((rd.t_ns, rbt, d.psi, d.theta))
                if d.target not in moved:
                    moved.append(d.target)
        dev.last_xy = (x, y)
        if b != prev:
            dev.buttons = b
            if drag_action(m.buttons, b, False) is None and dev.drag is not None:
                if dev.drag is man._drag:
                    self._released(dev.drag)
                    man.end_drag()
                dev.drag = None
        return self._emit(moved, rd.t_ns, rd.device_id)

    # ----- touch ----------------------------------------------------------
    def _touch_view(self, target: int) -> TouchView:
        man = self._m
        vp = man.viewport
        return TouchView(vp.width, vp.height, man._center(target), man.sphere_radius_px,
                         fovy_deg=vp.fovy_deg)  # fmt: skip

    def _contacts(self, rd: Contacts) -> list[Pose]:
        """A multitouch surface: one finger drags, two pan / pinch / twist (docs/controller.md,
        "Touch gestures"). Buttons act as any device's; a change of fingers ends the gesture
        step where it is and the next starts from there, so nothing jumps."""
        self._last_t = rd.t_ns
        dev = self._device(rd.device_id)
        dev.mt = True
        moved: list[int] = []
        b = rd.buttons
        if b != dev.buttons:
            presses = b & ~dev.buttons
            dev.buttons = b
            if presses:
                self._press_actions(dev, presses, moved)  # may drop the gesture (reset, ...)
        ids = tuple(sorted(c.tracking_id for c in rd.contacts))
        n = len(ids)
        usable = n in (1, 2) and len(set(ids)) == n  # three or more fingers: nothing
        tc = dev.touch
        if tc is not None and not (usable and self._touch_live(dev, tc, ids)):
            self._touch_stop(dev, tc, spin=n == 0)
            tc = None
        if usable:
            if tc is None:
                dev.touch = self._touch_begin(dev, rd, ids)
            else:
                self._touch_move(dev, tc, rd, moved)
        elif n == 0 and dev.touch_undo is not None:
            target, pose = dev.touch_undo
            dev.touch_undo = None
            if self._m.pose(target) != pose:
                self._push_undo(target, pose)
        return self._emit(moved, rd.t_ns, rd.device_id)

    def _touch_live(self, dev: _Dev, tc: _Touch, ids: tuple[int, ...]) -> bool:
        """Whether the gesture step `tc` goes on with fingers `ids`."""
        man = self._m
        m = dev.mapping
        if tc.ids != ids or tc.target != man.target or tc.mode != m.mode:
            return False
        d = tc.drag
        if d is not None:
            action = drag_action(m.buttons, dev.buttons, True)
            constraint = self._constraint(dev, dev.buttons) if action == "rotate" else None
            return (
                d is dev.drag and d is man._drag and d.action == action
                and d.constraint == constraint
            )  # fmt: skip
        # equal, not identical: the batch path may store an equal pose (replays agree)
        return man.pose(tc.target) == tc.last

    def _touch_stop(self, dev: _Dev, tc: _Touch, *, spin: bool) -> None:
        """End a gesture step where it is; the last finger lifted off a rotation drag may
        spin on (inertia)."""
        d = tc.drag
        man = self._m
        if d is not None:
            if d is dev.drag and d is man._drag:
                if spin:
                    self._release_spin(d)
                man.end_drag()
            dev.drag = None
        dev.touch = None

    def _touch_begin(self, dev: _Dev, rd: Contacts, ids: tuple[int, ...]) -> _Touch:
        man = self._m
        m = dev.mapping
        target = man.target
        if dev.touch_undo is None:
            dev.touch_undo = (target, man.pose(target))
        tc = _Touch()
        tc.ids = ids
        tc.target = target
        tc.mode = m.mode
        tc.drag = None
        view = self._touch_view(target)
        pts = finger_points(rd, ids, view)
        man.end_drag()  # one motion at a time: another device's drag restarts from here
        if len(ids) == 1:
            held = dev.buttons
            action = drag_action(m.buttons, held, True)  # a finger alone rotates
            assert action is not None
            constraint = self._constraint(dev, held) if action == "rotate" else None
            cx, cy = view.center
            x, y = pts[0]
            ox, oy = (x - cx, y - cy) if m.touch == "absolute" else (0.0, 0.0)
            d = man._begin(action, m.mode, constraint, cx, cy, ox, oy)
            self._began(d)
            dev.clear_cursor()
            dev.ox, dev.oy = ox, oy
            dev.drag = tc.drag = d
            dev.step = None
            tc.fx, tc.fy = x, y
            dev.last_xy = (x, y)
            return tc
        self._spin = None
        self._anim = None
        tc.p0 = pts
        tc.pose0 = tc.last = man.pose(target)
        tc.eye0 = man.eye
        # the depth eye_scale takes: the target's origin (the eye's: the world origin)
        ref = (0.0, 0.0, 0.0) if target == EYE_TARGET else tc.pose0.t
        vp = man.viewport
        tc.depth = min(man.eye.inv().apply_point(ref)[2], -vp.z_near)
        tc.roll = 0.0
        tc.ray = None
        if self._config.zoom_to_cursor:
            # gestures about the point under the fingers (as the wheel zooms along the ray
            # through the pointer): the ray through the start centroid, the target's origin
            (ax, ay), (bx, by) = pts
            rx, ry, _ = man.cursor_ray(0.5 * (ax + bx), 0.5 * (ay + by))
            tc.ray = (rx, ry)
            if target == EYE_TARGET:
                tc.origin = (0.0, 0.0, 0.0)
            else:
                tc.origin = man.eye.inv().apply_point(tc.pose0.t)
        return tc

    def _touch_move(self, dev: _Dev, tc: _Touch, rd: Contacts, moved: list[int]) -> None:
        man = self._m
        vp = man.viewport
        view = TouchView(vp.width, vp.height, (0.0, 0.0), 1.0)  # finger_points needs the size
        pts = finger_points(rd, tc.ids, view)
        d = tc.drag
        if d is not None:
            x, y = pts[0]
            if dev.last_xy == (x, y):
                return
            dev.last_xy = (x, y)
            m = dev.mapping
            if m.touch == "absolute":
                ox, oy = x - d.cx, y - d.cy
            else:
                # a virtual cursor: offset at the anchor + the finger's motion since then,
                # re-anchored at the rim as a mouse's (the pose never jumps)
                k = m.gain
                ox = dev.ux + k * (x - tc.fx)
                oy = dev.uy + k * (y - tc.fy)
                if (
                    d.action == "rotate"
                    and d.mode in ("arcball", "trackball")
                    and ox * ox + oy * oy > d.r2
                ):
                    ox, oy = self._reanchor(dev, d, dev.ox, dev.oy, ox, oy)
                    tc.fx, tc.fy = x, y
                dev.ox, dev.oy = ox, oy
            rbt = man._move_offset(d, ox, oy)
            if d.trk is not None:
                d.trk.append((rd.t_ns, rbt, d.psi, d.theta))
                if len(d.trk) > 1024:
                    _prune(d.trk, rd.t_ns)
            if d.target not in moved:
                moved.append(d.target)
            return
        tf = two_finger(tc.p0, pts)
        if tf is None:
            return  # the fingers on one point: the pose stays where it was
        (px, py), k, roll = tf
        roll += 2.0 * math.pi * round((tc.roll - roll) / (2.0 * math.pi))
        tc.roll = roll
        if tc.mode == "turntable":
            roll = 0.0  # turntable keeps the up axis up: no roll
        # pinch: the target's depth divided by the ratio (it looks k times bigger), never
        # nearer than the near plane; pan: the centroid's pixels at that depth
        z0 = tc.depth
        z1 = min(z0 / k, -vp.z_near)
        s = screen_to_eye_scale(z1, vp.fovy_deg, vp.height)
        h = 0.5 * roll
        c, sn = math.cos(roll), math.sin(roll)
        rz = Quat(math.cos(h), 0.0, 0.0, math.sin(h))
        target = tc.target
        pose0 = tc.pose0
        pv = man.pivot
        ray = tc.ray
        if ray is not None:
            # about the point under the fingers: P0 at depth z0 on the ray through the start
            # centroid slides along that ray to depth z1, the twist turns about it, the pan
            # moves it with the centroid; in the frame at the target's origin o (eye axes)
            # that is t = (Rz - I)(o - P0) + D (docs/controller.md)
            rx, ry = ray
            ox, oy, _ = tc.origin
            qx, qy = ox + z0 * rx, oy + z0 * ry  # o - P0 (Rz leaves its z alone)
            dz = z1 - z0
            t = (
                c * qx - sn * qy - qx - dz * rx + px * s,
                sn * qx + c * qy - qy - dz * ry + py * s,
                dz,
            )
            mot = RigTForm(t, rz)
        else:
            mot = RigTForm((px * s, py * s, z1 - z0), rz)
        if pv is not None and ray is None:  # the twist turns about the pivot
            mm = mot.inv() if target == EYE_TARGET else mot
            new = do_m_to_o_wrt_a(mm, pose0, make_pivot_frame(pv, tc.eye0))
        elif target == EYE_TARGET:
            new = do_m_to_o_wrt_a(mot.inv(), pose0, pose0)
        else:
            new = do_m_to_o_wrt_a(mot, pose0, make_mixed_frame(pose0, tc.eye0))
        if man._drag is not None:
            man.end_drag()  # another device's drag starts again from the new pose
        man._set_pose(target, new)
        tc.last = new
        if target not in moved:
            moved.append(target)

    def _multiaxis(self, rd: MultiAxis) -> list[Pose]:
        self._last_t = rd.t_ns
        dev = self._device(rd.device_id)
        moved: list[int] = []
        b = rd.buttons
        if b != dev.buttons:
            presses = b & ~dev.buttons
            dev.buttons = b
            if presses:
                self._press_actions(dev, presses, moved)
        m = dev.mapping
        # dt from the readings' own timestamps; the first reading after connect, a
        # gap longer than max_dt_s or a clock going backwards integrate max_dt_s
        max_dt = m.max_dt_s
        prev_t = dev.last_t
        dev.last_t = rd.t_ns
        if prev_t is None or rd.t_ns < prev_t:
            # a reading stamped before a tick that already integrated up to prev_t: that
            # time is done, not a clock going backwards
            dt = 0.0 if dev.tick_t and prev_t is not None else max_dt
        else:
            dt = min((rd.t_ns - prev_t) * 1e-9, max_dt)
        dev.tick_t = False
        tr, rot = shape_axes((rd.tx, rd.ty, rd.tz, rd.rx, rd.ry, rd.rz), m)
        held = any(tr) or any(rot)
        # spacenavd-style devices report only changes: a held puck keeps moving on ticks
        dev.hold = (tr, rot) if held else None
        if held:
            self._move6(dev, dt, tr, rot, moved)
        return self._emit(moved, rd.t_ns, rd.device_id)

    def _move6(
        self,
        dev: _Dev,
        dt: float,
        tr: tuple[float, float, float],
        rot: tuple[float, float, float],
        moved: list[int],
    ) -> None:
        """Integrate 6-DOF rates (fractions of full deflection) over dt seconds."""
        if not dt > 0.0:
            return
        m = dev.mapping
        tx, ty, tz = tr
        wx, wy, wz = rot
        ts = m.translation_speed * dt
        rs = m.rotation_speed * dt
        man = self._m
        self._spin = None
        self._anim = None
        if man._drag is not None:  # one motion at a time: commit another device's drag
            self._drop_drags()
        if m.mode == "turntable":  # yaw and pitch rates; never roll
            if tx or ty or tz:
                man.apply(RigTForm((tx * ts, ty * ts, tz * ts), Quat.identity()))
            if wx or wy:
                man.turn_now(wy * rs, wx * rs)
        else:
            angle = rs * math.sqrt(wx * wx + wy * wy + wz * wz)
            q = Quat.from_axis_angle((wx, wy, wz), angle) if angle else Quat.identity()
            man.apply(RigTForm((tx * ts, ty * ts, tz * ts), q))
        if man.target not in moved:
            moved.append(man.target)

    def _tick(self, rd: Tick) -> list[Pose]:
        """Time passes: spins and snap animations to their pose at t, held pucks integrate."""
        t = rd.t_ns
        self._last_t = t
        moved: list[int] = []
        man = self._m
        sp = self._spin
        if sp is not None:
            pose, done = sp.at(t)
            man._set_pose(sp.target, pose)
            moved.append(sp.target)
            if done:
                self._spin = None
        an = self._anim
        if an is not None:
            pose, done = an.at(t)
            man._set_pose(an.target, pose)
            if an.target not in moved:
                moved.append(an.target)
            if done:
                self._anim = None
        for dev in self._devs.values():
            hold = dev.hold
            if hold is None:
                continue
            prev = dev.last_t
            if prev is None or t <= prev:
                continue
            dev.last_t = t
            dev.tick_t = True
            self._move6(dev, min((t - prev) * 1e-9, dev.mapping.max_dt_s), *hold, moved)
        return self._emit(moved, t, rd.device_id)

    def _status(self, rd: DeviceStatus) -> list[Pose]:
        self._last_t = rd.t_ns
        dev = self._devs.get(rd.device_id)
        if dev is not None and rd.status in (Status.LOST, Status.CONNECTED):
            # a lost device's drag ends where it is; a (re)connected one starts afresh
            if dev.drag is not None and dev.drag is self._m._drag:
                self._m.end_drag()
            dev.drag = None
            dev.buttons = 0
            dev.last_t = None
            dev.last_xy = None
            dev.hold = None
            dev.touch = None
            dev.touch_undo = None
            dev.clear_cursor()
        return []

    # ----- batch ---------------------------------------------------------
    def feed_batch(self, batch: RelativeBatch) -> PoseBatch:
        """Arrays of relative readings from one device -> arrays of poses, as `feed` would give.

        Vectorised: unconstrained arcball / trackball / rolling drags and
        translate / zoom drags between button edges. Readings with a button
        change or a wheel click, constrained drags, and motion outside drags go
        through `feed` one by one.
        """
        cfg = self._config
        if cfg.pivot is not None:
            # the vector code turns about the target's origin: reading by reading, as fast
            # as feed goes (inertia it knows: it samples the spans' poses)
            return _feed_each(self, batch)
        return run_batch(self, batch)

    # ----- views and history -----------------------------------------------
    def snap(self, view: str, t_ns: int | None = None) -> list[Pose]:
        """Snap the target to a named view (front, back, left, right, top, bottom, iso) or
        to the nearest axis-aligned one ("nearest"); over `snap_duration_s` (ticks
        animate it from `t_ns`, default the last reading's time) or at once.

        The eye looks at the pivot (the world origin without one) from the view's side,
        at its present distance; "nearest" turns it about the pivot (its own origin
        without one). An object shows that face to the viewer, turning about the pivot
        (its own origin without one)."""
        if view not in VIEW_NAMES:
            raise ValueError(f"view must be one of {', '.join(VIEW_NAMES)}, got {view!r}")
        t0 = self._last_t if t_ns is None else t_ns
        self._last_t = max(self._last_t, t0)
        return self._emit(self._snap(view, t0), t0, "")

    def _snap(self, view: str, t0: int) -> list[int]:
        self._drop_drags()
        man = self._m
        target = man.target
        pose = man.pose(target)
        end = self.snap_pose(view)
        if end == pose:
            return []
        self._push_undo(target, pose)
        dur = self._config.snap_duration_s
        if dur > 0.0:
            self._anim = SnapAnimation(target, t0, pose, end, dur)
            return []
        man._set_pose(target, end)
        return [target]

    def snap_pose(self, view: str) -> RigTForm:
        """Where `snap(view)` takes the current target."""
        man = self._m
        target = man.target
        pose = man.pose(target)
        pv = man.pivot
        eye_r = man.eye.r
        r = pose.r.normalized()
        if view == "nearest":
            if target == EYE_TARGET:
                r2 = nearest_axis_aligned(r)
            else:
                r2 = qmul(eye_r, nearest_axis_aligned(qmul(qconj(eye_r), r)))
        elif target == EYE_TARGET:
            c = pv if pv is not None else (0.0, 0.0, 0.0)
            t = pose.t
            dist = math.dist(t, c)
            return view_pose(view, man.up_basis, c, dist)
        else:
            eye_view = view_pose(view, man.up_basis, (0.0, 0.0, 0.0), 1.0).r
            r2 = qmul(eye_r, qconj(eye_view))
        t = pose.t
        if pv is not None and pv != t:
            u = rotate(qconj(r), (t[0] - pv[0], t[1] - pv[1], t[2] - pv[2]))
            t = about_point(pv, u, r2)
        return _new(RigTForm, (t, r2))

    def _push_undo(self, target: int, pose: RigTForm) -> None:
        if not self._config.history:
            return
        stack = self._undo.setdefault(target, [])
        stack.append(pose)
        del stack[: -self._config.history]
        self._redo.pop(target, None)

    def undo(self) -> list[Pose]:
        """The current target back to its pose before its last completed drag (or snap)."""
        return self._emit(self._history(self._undo, self._redo), self._last_t, "")

    def redo(self) -> list[Pose]:
        """Take back the last undo."""
        return self._emit(self._history(self._redo, self._undo), self._last_t, "")

    def _history(
        self, source: dict[int, list[RigTForm]], sink: dict[int, list[RigTForm]]
    ) -> list[int]:
        target = self._m.target
        stack = source.get(target)
        if not stack:
            return []
        self._drop_drags()
        sink.setdefault(target, []).append(self._m.pose(target))
        self._m._set_pose(target, stack.pop())
        return [target]

    def navigate(
        self,
        action: str,
        *,
        view: str | None = None,
        pivot: tuple[float, float, float] | None = None,
        t_ns: int | None = None,
    ) -> list[Pose]:
        """One navigation request (the stream protocol's NAVIGATE and its log record):
        "snap" (`view`), "pivot" (`pivot`, None clears it), "stop_spin", "undo", "redo".
        `t_ns` starts a snap animation (the daemon's clock, recorded with the request)."""
        if action == "snap":
            if view is None:
                raise ValueError("snap needs a view")
            return self.snap(view, t_ns)
        if action == "pivot":
            self.set_pivot(pivot)
            return []
        if action == "stop_spin":
            self.stop_spin()
            return []
        if action == "undo":
            return self.undo()
        if action == "redo":
            return self.redo()
        raise ValueError(f"action must be one of {', '.join(NAV_ACTIONS)}, got {action!r}")


def _prune(trk: list[tuple[int, RigTForm, float, float]], t_ns: int) -> None:
    """Drop samples the release velocity can no longer use (keeps one before the window)."""
    cut = t_ns - 2 * WINDOW_NS
    i = 0
    while i + 1 < len(trk) and trk[i + 1][0] <= cut:
        i += 1
    del trk[:i]


def _feed_each(pl: Pipeline, batch: RelativeBatch) -> PoseBatch:
    out: list[Pose] = []
    feed = pl.feed
    dev = batch.device_id
    rm = RelativeMotion
    for t, dx, dy, w, b in zip(
        batch.t_ns.tolist(),
        batch.dx.tolist(),
        batch.dy.tolist(),
        batch.wheel.tolist(),
        batch.buttons.tolist(),
        strict=True,
    ):
        poses = feed(rm(dx, dy, w, 0, b, t_ns=t, device_id=dev))
        if poses:
            out += poses
    return PoseBatch.from_poses(out, dev)


__all__ = ["NAV_ACTIONS", "Pipeline", "PoseBatch", "RelativeBatch", "drag_action"]
