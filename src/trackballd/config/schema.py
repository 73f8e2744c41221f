"""The TOML schema of trackballd, as pydantic v2 models (documented key by key in docs/config.md).

Every model forbids unknown keys (a misspelt key is an error, not a silent
default) and validates strictly: TOML has real types, so `gain = "2"` is a
mistake to report rather than a string to coerce. NaN and infinities are
refused everywhere.

Two kinds of checks exist. Single-key checks (types, allowed values, ranges,
URL schemes, VID:PID syntax) live here and run on every file on its own, so an
error names the file that holds the bad value. Checks that involve several
keys (a token for a non-loopback TCP address, rotation given twice, the target
index against the object count, profile references) can only be decided once
the layers are merged; `loader.py` runs them through `cross_key_problems`.
"""

from __future__ import annotations

import ipaddress
import math
import os
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    field_validator,
)

from ..controller.config import (
    ConstraintAxis,
    MappingConfig,
    Mode,
    PipelineConfig,
    SphereMapping,
    TouchMode,
    Viewport,
)
from ..devices.urls import parse_device_url
from ..errors import DeviceError
from ..geometry import Quat, RigTForm
from .profiles import check_profile_key, device_vid_pid, normalize_profile_key, resolve_mapping

Key = tuple[str | int, ...]
"""A key path into the document: ("devices", 1, "url")."""

LogLevel = Literal["debug", "info", "warning", "error"]

SOCKET_NAME = "trackballd.sock"
SPNAV_SOCKET_NAME = "trackballd-spnav.sock"
MAX_BUTTON = 16
MIN_TOKEN_LENGTH = 16
QUAT_NORM_TOLERANCE = 1e-3  # hand-typed cos/sin values (0.7071) are accepted and normalised


def _runtime_dir(env: Mapping[str, str] | None = None) -> Path | None:
    env = os.environ if env is None else env
    d = env.get("XDG_RUNTIME_DIR", "")
    # The XDG spec says relative values are invalid and must be ignored.
    return Path(d) if d and os.path.isabs(d) else None


def default_socket_path(env: Mapping[str, str] | None = None) -> Path:
    """`$XDG_RUNTIME_DIR/trackballd.sock`, else `/tmp/trackballd-$UID/trackballd.sock`.

    The same place `trackballd.stream.paths.default_socket_path` names; the
    server creates (0700) and checks that private directory, this only names it
    (loading a config has no side effects)."""
    d = _runtime_dir(env)
    if d is not None:
        return d / SOCKET_NAME
    return Path("/tmp") / f"trackballd-{os.getuid()}" / SOCKET_NAME


def default_spnav_socket_path(env: Mapping[str, str] | None = None) -> Path:
    """`$XDG_RUNTIME_DIR/trackballd-spnav.sock`, else in `/tmp/trackballd-$UID/`."""
    d = _runtime_dir(env)
    if d is not None:
        return d / SPNAV_SOCKET_NAME
    return Path("/tmp") / f"trackballd-{os.getuid()}" / SPNAV_SOCKET_NAME


# ----- value types ---------------------------------------------------------


def _to_path(v: object) -> object:
    # Strict mode takes only Path instances for Path fields; TOML gives strings.
    if isinstance(v, Path):
        return v
    if not isinstance(v, str):
        raise ValueError(f"expected a path (a string), got {type(v).__name__}")
    if not v or "\0" in v:
        raise ValueError("expected a non-empty path without NUL characters")
    try:
        return Path(v).expanduser()
    except RuntimeError:  # "~someone" with no such user, or no home directory at all
        raise ValueError(f"cannot expand '~' in {v!r}: no such home directory") from None


PathValue = Annotated[Path, BeforeValidator(_to_path)]
PositiveFloat = Annotated[float, Field(gt=0)]
NonNegativeFloat = Annotated[float, Field(ge=0)]
Vec3List = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec4List = Annotated[list[float], Field(min_length=4, max_length=4)]
ButtonList = Annotated[list[Annotated[int, Field(ge=1, le=MAX_BUTTON)]], Field(max_length=16)]


class _Model(BaseModel):
    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
        frozen=True,  # a loaded config is a value; a reload builds a new one
    )


# ----- [daemon] -------------------------------------------------------------


class DaemonSection(_Model):
    """`[daemon]`: the service itself."""

    socket: PathValue = Field(default_factory=default_socket_path)
    log_level: LogLevel = "info"
    record: PathValue | None = None  # every reading, control and pose to this log
    # An existing non-empty `record` file is refused at start unless this is true.
    record_overwrite: bool = False
    stale_after_ms: Annotated[int, Field(ge=1, le=3_600_000)] = 1000
    # Readings closer together than this are handed to the pipeline in one batch
    # (0 = every read at once): bounds the reader's wakeups for 8 kHz devices. 375: the
    # window that keeps both the daemon's latency and its CPU at 8 kHz within issue 18's
    # ratios to a bare relay with a margin, quiet VM or busy (250 nears the relay's CPU,
    # 500 its 1.5x latency; bench/results/daemon.md, docs/config.md).
    coalesce_us: Annotated[int, Field(ge=0, le=100_000)] = 375


# ----- [[devices]] -------------------------------------------------------------


def _check_url(url: str) -> str:
    try:
        parse_device_url(url)
    except DeviceError as e:
        raise ValueError(str(e)) from None
    except ValueError as e:  # urlsplit rejects e.g. an unbalanced '[' in the netloc
        raise ValueError(f"malformed device URL {url!r}: {e}") from None
    return url


def derived_device_id(url: str) -> str:
    """The id of a device entry without `id`: its URL without the query (`sim://circle`).

    Options (`?rate=1000`) are left out so that editing an option is a change
    of that device, not a removal plus an addition."""
    p = parse_device_url(url)
    return f"{p.scheme}://{p.netloc}{p.path}"


class DeviceEntry(_Model):
    """One `[[devices]]` table."""

    url: Annotated[str, AfterValidator(_check_url)]
    id: Annotated[str, Field(min_length=1, max_length=128)] | None = None
    profile: Annotated[str, Field(min_length=1)] | None = None

    @field_validator("id")
    @classmethod
    def _printable_id(cls, v: str | None) -> str | None:
        if v is not None and not v.isprintable():
            raise ValueError("a device id must be printable text (no control characters)")
        return v

    @property
    def device_id(self) -> str:
        """`id` when given, else derived from the URL (see `derived_device_id`)."""
        return self.id if self.id is not None else derived_device_id(self.url)

    @property
    def vid_pid(self) -> tuple[int, int] | None:
        """(VID, PID) for `hid://VID:PID[:SERIAL]` URLs, else None."""
        return device_vid_pid(self.url)


# ----- [profiles."VID:PID"] and named profiles ------------------------------------


class ButtonsSection(_Model):
    """`buttons = { rotate = [1], ... }`: button numbers 1..16 (1 = left, 2 = right, 3 = middle)."""

    rotate: ButtonList | None = None
    translate: ButtonList | None = None
    zoom: ButtonList | None = None
    next_target: ButtonList | None = None
    reset: ButtonList | None = None
    constrain: ButtonList | None = None
    toggle_mode: ButtonList | None = None
    turntable: ButtonList | None = None
    stop_spin: ButtonList | None = None
    snap: ButtonList | None = None
    undo: ButtonList | None = None
    redo: ButtonList | None = None
    view_front: ButtonList | None = None
    view_back: ButtonList | None = None
    view_left: ButtonList | None = None
    view_right: ButtonList | None = None
    view_top: ButtonList | None = None
    view_bottom: ButtonList | None = None
    view_iso: ButtonList | None = None


AxisMap = Annotated[list[Annotated[int, Field(ge=0, le=5)]], Field(min_length=6, max_length=6)]
Axes6Float = Annotated[list[float], Field(min_length=6, max_length=6)]
Axes6Bool = Annotated[list[bool], Field(min_length=6, max_length=6)]


class Profile(_Model):
    """A device profile. Every key is optional: unset keys come from `inherits`,
    then `[profiles.default]`, then the controller's defaults."""

    name: str | None = None  # human-readable model name, for logs
    inherits: Annotated[str, Field(min_length=1)] | None = None
    mode: Mode | None = None
    gain: PositiveFloat | None = None
    counts_per_inch: PositiveFloat | None = None
    ball_diameter_mm: PositiveFloat | None = None
    invert_x: bool | None = None
    invert_y: bool | None = None
    swap_xy: bool | None = None
    always_drag: bool | None = None
    wheel_step: float | None = None
    constraint_axis: ConstraintAxis | None = None
    constraint_vector: Vec3List | None = None
    deadzone: NonNegativeFloat | None = None
    full_scale: PositiveFloat | None = None
    translation_speed: NonNegativeFloat | None = None
    rotation_speed: NonNegativeFloat | None = None
    axis_scale: Axes6Float | None = None
    invert_axes: Axes6Bool | None = None
    axis_map: AxisMap | None = None
    dominant_axis: bool | None = None
    max_dt_s: Annotated[float, Field(gt=0, le=10)] | None = None
    touch: TouchMode | None = None
    buttons: ButtonsSection | None = None

    @field_validator("constraint_vector")
    @classmethod
    def _nonzero_vector(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and math.hypot(*v) == 0.0:
            raise ValueError("must be a non-zero vector [x, y, z]")
        return v


ProfileKey = Annotated[str, AfterValidator(check_profile_key)]


# ----- [scene] ----------------------------------------------------------------------


class ViewportSection(_Model):
    """`[scene.viewport]`: window size in pixels and the camera's vertical field of view."""

    width: Annotated[int, Field(ge=1, le=65536)] = 640
    height: Annotated[int, Field(ge=1, le=65536)] = 480
    fovy_deg: Annotated[float, Field(gt=0, lt=180)] = 60.0
    z_near: PositiveFloat = 0.1
    z_far: PositiveFloat = 100.0


class PoseSection(_Model):
    """A rigid-body frame: `translation` plus a rotation given either as a unit
    quaternion `rotation = [w, x, y, z]` or as `axis` + `angle_deg`."""

    translation: Vec3List = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    rotation: Vec4List | None = None
    axis: Vec3List | None = None
    angle_deg: float | None = None

    def problems(self, key: Key) -> list[tuple[Key, str]]:
        """What is wrong across this table's keys (empty when `to_rigtform` will work)."""
        out: list[tuple[Key, str]] = []
        if self.rotation is not None and (self.axis is not None or self.angle_deg is not None):
            out.append(
                (
                    (*key, "rotation"),
                    "give the rotation once: either rotation = [w, x, y, z] "
                    "or axis = [x, y, z] with angle_deg, not both",
                )
            )
            return out
        if self.rotation is not None:
            n = math.hypot(*self.rotation)
            if not math.isfinite(n) or abs(n - 1.0) > QUAT_NORM_TOLERANCE:
                out.append(
                    (
                        (*key, "rotation"),
                        f"must be a unit quaternion [w, x, y, z] (its norm is {n:.6g}); "
                        "for [1, 0, 0, 0] = no rotation, or use axis + angle_deg",
                    )
                )
        if (self.axis is None) != (self.angle_deg is None):
            missing = "angle_deg" if self.angle_deg is None else "axis"
            out.append(((*key, missing), "axis and angle_deg go together; give both"))
        elif self.axis is not None:
            n = math.hypot(*self.axis)
            if n == 0.0 or not math.isfinite(n):
                out.append(((*key, "axis"), "must be a non-zero finite vector [x, y, z]"))
        return out

    def to_rigtform(self) -> RigTForm:
        if self.rotation is not None:
            w, x, y, z = self.rotation
            n = math.hypot(w, x, y, z)
            q = Quat(w / n, x / n, y / n, z / n)
        elif self.axis is not None and self.angle_deg is not None:
            q = Quat.from_axis_angle(self.axis, math.radians(self.angle_deg))
        else:
            q = Quat.identity()
        return RigTForm(self.translation, q)


def _default_eye() -> PoseSection:
    return PoseSection(translation=[0.0, 0.0, 4.0])


def _default_objects() -> list[PoseSection]:
    return [PoseSection()]


class SceneSection(_Model):
    """`[scene]`: what the pipeline starts from and `reset` returns to."""

    viewport: ViewportSection = Field(default_factory=ViewportSection)
    eye: PoseSection = Field(default_factory=_default_eye)
    objects: Annotated[list[PoseSection], Field(max_length=1024)] = Field(
        default_factory=_default_objects
    )
    target: Annotated[int, Field(ge=0)] = 1  # 0 = the eye, objects count from 1
    sphere_radius: Annotated[float, Field(gt=0, le=1)] = 0.25
    sphere_mapping: SphereMapping = "clamp"


# ----- [controller] ----------------------------------------------------------------


class ControllerSection(_Model):
    """`[controller]`: navigation beyond the seed's balls (docs/controller.md). The
    defaults change nothing: no inertia, no pivot, zoom along the view axis."""

    up_axis: Vec3List = Field(default_factory=lambda: [0.0, 1.0, 0.0])  # turntable's up
    pitch_limits_deg: Annotated[
        list[Annotated[float, Field(ge=-90, le=90)]], Field(min_length=2, max_length=2)
    ] = Field(default_factory=lambda: [-89.0, 89.0])
    inertia: bool = False  # a released rotation drag keeps turning
    damping: Annotated[float, Field(gt=0, le=60)] = 0.5  # inertia's time constant, seconds
    pivot: Vec3List | None = None  # world point rotations turn about (unset: target origin)
    zoom_to_cursor: bool = False  # wheel / zoom drag along the ray through the pointer
    snap_duration_s: Annotated[float, Field(ge=0, le=10)] = 0.0  # 0: snap views jump
    history: Annotated[int, Field(ge=0, le=10_000)] = 32  # undo: drags kept per target
    tick_hz: Annotated[float, Field(ge=1, le=1000)] = 120.0  # daemon's rate while animating

    @field_validator("up_axis")
    @classmethod
    def _nonzero_up(cls, v: list[float]) -> list[float]:
        if math.hypot(*v) == 0.0:
            raise ValueError("must be a non-zero vector [x, y, z]")
        return v

    @field_validator("pitch_limits_deg")
    @classmethod
    def _ordered(cls, v: list[float]) -> list[float]:
        if v[0] > v[1]:
            raise ValueError(f"give [low, high] with low <= high, got {v}")
        return v


# ----- [outputs.*] ----------------------------------------------------------------


def parse_host_port(value: str) -> tuple[str, int]:
    """`"127.0.0.1:7878"`, `"[::1]:7878"` or `"localhost:0"` -> (host, port). Raises ValueError."""
    host, sep, port_s = value.rpartition(":")
    if not sep or not host or not (port_s.isascii() and port_s.isdigit()):
        raise ValueError(f"expected HOST:PORT (e.g. 127.0.0.1:7878), got {value!r}")
    if host.startswith("["):
        if not host.endswith("]"):
            raise ValueError(f"an IPv6 address goes in brackets, e.g. [::1]:7878; got {value!r}")
        host = host[1:-1]
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise ValueError(f"{host!r} is not an IPv6 address") from None
    elif ":" in host:
        raise ValueError(f"put an IPv6 address in brackets, e.g. [::1]:7878; got {value!r}")
    elif not (host.isascii() and host.replace("-", "").replace(".", "").isalnum()):
        raise ValueError(f"{host!r} is not a host name or IP address")
    port = int(port_s)
    if port > 65535:
        raise ValueError(f"port {port} is out of range 0..65535")
    return host, port


def is_loopback_host(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # any other name may resolve anywhere


def _check_tcp(v: str) -> str:
    parse_host_port(v)
    return v


class StreamOutput(_Model):
    """`[outputs.stream]`: the pose stream. The Unix socket is `daemon.socket`;
    `tcp` adds a TCP listener, which needs `token` unless it is on loopback."""

    tcp: Annotated[str, AfterValidator(_check_tcp)] | None = None
    token: Annotated[str, Field(min_length=MIN_TOKEN_LENGTH, max_length=128)] | None = None

    @field_validator("token")
    @classmethod
    def _token_chars(cls, v: str | None) -> str | None:
        if v is not None and (not v.isprintable() or any(c.isspace() for c in v)):
            raise ValueError("a token is printable text without spaces")
        # The wire format carries at most 128 bytes of token (docs/protocol.md).
        if v is not None and len(v.encode("utf-8")) > 128:
            raise ValueError("a token is at most 128 bytes in UTF-8")
        return v

    @property
    def tcp_address(self) -> tuple[str, int] | None:
        return None if self.tcp is None else parse_host_port(self.tcp)


class OpentrackOutput(_Model):
    """`[outputs.opentrack]`: opentrack's UDP input (six little-endian doubles)."""

    enabled: bool = False
    host: Annotated[str, Field(min_length=1, max_length=253)] = "127.0.0.1"
    port: Annotated[int, Field(ge=1, le=65535)] = 4242
    cm_per_unit: PositiveFloat = 10.0
    max_rate_hz: Annotated[float, Field(ge=0, le=10_000)] = 250.0  # 0 = every pose


class SpnavOutput(_Model):
    """`[outputs.spnav]`: a spacenavd-compatible socket for libspnav clients."""

    enabled: bool = False
    socket: PathValue = Field(default_factory=default_spnav_socket_path)
    rate_hz: Annotated[float, Field(ge=1, le=1000)] = 125.0
    sensitivity: PositiveFloat = 1.0


def _check_origin(v: str) -> str:
    scheme, sep, rest = v.partition("://")
    if scheme not in ("http", "https") or not sep or not rest or "/" in rest.rstrip("/"):
        raise ValueError(f"an origin is http(s)://HOST[:PORT] with no path, got {v!r}")
    return v.rstrip("/")


def _check_web_token(v: str | None) -> str | None:
    if v is not None and (not v.isprintable() or any(c.isspace() for c in v)):
        raise ValueError("a token is printable text without spaces")
    return v


class WebsocketOutput(_Model):
    """`[outputs.websocket]`: the built-in page, the ES module and the /ws pose stream
    (docs/web.md). Loopback only unless `token` is set."""

    enabled: bool = False
    listen: Annotated[str, AfterValidator(_check_tcp)] = "127.0.0.1:8765"
    token: (
        Annotated[
            str,
            Field(min_length=MIN_TOKEN_LENGTH, max_length=128),
            AfterValidator(_check_web_token),
        ]
        | None
    ) = None
    origins: list[Annotated[str, AfterValidator(_check_origin)]] = Field(default_factory=list)
    allowed_hosts: list[Annotated[str, Field(min_length=1, max_length=260)]] = Field(
        default_factory=list
    )
    max_clients: Annotated[int, Field(ge=1, le=1024)] = 64

    @property
    def address(self) -> tuple[str, int]:
        return parse_host_port(self.listen)


class OscOutput(_Model):
    """`[outputs.osc]`: OSC over UDP, /trackballd/pose per pose, a bundle per batch."""

    enabled: bool = False
    send_to: Annotated[str, AfterValidator(_check_tcp)] = "127.0.0.1:9000"
    max_rate_hz: Annotated[float, Field(ge=0, le=10_000)] = 120.0  # 0 = every batch
    bridge_quat: bool = False  # also opentrack's /bridge/quat w x y z for the selected target

    @property
    def address(self) -> tuple[str, int]:
        return parse_host_port(self.send_to)


class OutputsSection(_Model):
    stream: StreamOutput = Field(default_factory=StreamOutput)
    opentrack: OpentrackOutput = Field(default_factory=OpentrackOutput)
    spnav: SpnavOutput = Field(default_factory=SpnavOutput)
    websocket: WebsocketOutput = Field(default_factory=WebsocketOutput)
    osc: OscOutput = Field(default_factory=OscOutput)


# ----- the document ---------------------------------------------------------------


class Config(_Model):
    """A whole, validated configuration. Build it with `load_config`."""

    daemon: DaemonSection = Field(default_factory=DaemonSection)
    devices: Annotated[list[DeviceEntry], Field(max_length=256)] = Field(default_factory=list)
    profiles: dict[ProfileKey, Profile] = Field(default_factory=dict)
    scene: SceneSection = Field(default_factory=SceneSection)
    controller: ControllerSection = Field(default_factory=ControllerSection)
    outputs: OutputsSection = Field(default_factory=OutputsSection)

    _sources: tuple[Path, ...] = PrivateAttr(default=())

    @property
    def sources(self) -> tuple[Path, ...]:
        """The config files read, lowest layer first (the built-in profiles are not listed)."""
        return self._sources

    def device_ids(self) -> list[str]:
        return [d.device_id for d in self.devices]

    def mapping_for_profile(self, name: str | None) -> MappingConfig:
        """The `MappingConfig` of a profile by name or VID:PID key (None: `[profiles.default]`)."""
        return resolve_mapping(self.profiles, name)

    def profile_name_for(
        self, entry: DeviceEntry | None, vid_pid: tuple[int, int] | None = None
    ) -> str | None:
        """Which profile applies: the entry's `profile`, else the VID:PID's (given, or from
        a `hid://VID:PID` URL) when such a profile exists, else None (the default mapping)."""
        if entry is not None and entry.profile is not None:
            return entry.profile
        if vid_pid is None and entry is not None:
            vid_pid = entry.vid_pid
        if vid_pid is not None:
            key = f"{vid_pid[0]:04x}:{vid_pid[1]:04x}"
            if key in self.profiles:
                return key
        return None

    def pipeline_config(
        self, device_ids_with_vidpid: Mapping[str, tuple[int, int]] | None = None
    ) -> PipelineConfig:
        """The controller's settings. `device_ids_with_vidpid` gives the VID:PID of devices
        the daemon has opened (a `serial://` or enumerated device has no VID:PID in its
        URL); each device with a profile gets its own entry in `PipelineConfig.devices`."""
        known = dict(device_ids_with_vidpid or {})
        per_device: dict[str, MappingConfig] = {}
        entries = {d.device_id: d for d in self.devices}
        for device_id in [*entries, *(k for k in known if k not in entries)]:
            name = self.profile_name_for(entries.get(device_id), known.get(device_id))
            if name is not None:
                per_device[device_id] = resolve_mapping(self.profiles, name)
        s = self.scene
        v = s.viewport
        c = self.controller
        up = c.up_axis
        lim = c.pitch_limits_deg
        pv = c.pivot
        return PipelineConfig(
            viewport=Viewport(v.width, v.height, v.fovy_deg, v.z_near, v.z_far),
            eye=s.eye.to_rigtform(),
            objects=tuple(o.to_rigtform() for o in s.objects),
            target=s.target,
            sphere_radius=s.sphere_radius,
            sphere_mapping=s.sphere_mapping,
            mapping=resolve_mapping(self.profiles, None),
            devices=MappingProxyType(per_device),
            up_axis=(up[0], up[1], up[2]),
            pitch_limits_deg=(lim[0], lim[1]),
            inertia=c.inertia,
            damping_s=c.damping,
            pivot=None if pv is None else (pv[0], pv[1], pv[2]),
            zoom_to_cursor=c.zoom_to_cursor,
            snap_duration_s=c.snap_duration_s,
            history=c.history,
        )


def _hid_profile_hint(name: str) -> str:
    """A HID decoding profile named where a [profiles] table belongs: say where it goes."""
    from ..devices.hid.profiles import BUILTIN_PROFILES

    if any(p.name == name.lower() for p in BUILTIN_PROFILES):
        return (
            f". {name!r} is a HID quirks entry (what the descriptor gets wrong), not a "
            f"[profiles] table: it goes in the URL, hid://VID:PID?quirks={name.lower()}"
        )
    return ""


def cross_key_problems(config: Config) -> list[tuple[Key, str]]:
    """Rules that span several keys, checked once the layers are merged."""
    out: list[tuple[Key, str]] = []
    scene = config.scene
    out += scene.eye.problems(("scene", "eye"))
    for i, obj in enumerate(scene.objects):
        out += obj.problems(("scene", "objects", i))
    if scene.viewport.z_far <= scene.viewport.z_near:
        out.append(
            (
                ("scene", "viewport", "z_far"),
                f"must be greater than z_near ({scene.viewport.z_near:g})",
            )
        )
    if scene.target > len(scene.objects):
        out.append(
            (
                ("scene", "target"),
                f"is {scene.target} but there {_objects(len(scene.objects))}; "
                + (f"use 0 (the eye) or 1..{len(scene.objects)}" if scene.objects else "use 0"),
            )
        )

    stream = config.outputs.stream
    addr = stream.tcp_address
    if addr is not None and not is_loopback_host(addr[0]) and stream.token is None:
        out.append(
            (
                ("outputs", "stream", "tcp"),
                f"{stream.tcp!r} is not a loopback address, so outputs.stream.token is "
                f"required (at least {MIN_TOKEN_LENGTH} characters; e.g. the output of "
                "python3 -c 'import secrets; print(secrets.token_urlsafe())')",
            )
        )

    web = config.outputs.websocket
    if web.enabled and not is_loopback_host(web.address[0]) and web.token is None:
        out.append(
            (
                ("outputs", "websocket", "listen"),
                f"{web.listen!r} is not a loopback address, so outputs.websocket.token is "
                f"required (at least {MIN_TOKEN_LENGTH} characters)",
            )
        )

    seen: dict[str, int] = {}
    for i, d in enumerate(config.devices):
        did = d.device_id
        if did in seen:
            what = "id" if d.id is not None else "url"
            out.append(
                (
                    ("devices", i, what),
                    f"device id {did!r} is already used by devices[{seen[did]}]; "
                    'give one of them a distinct id (id = "..." in its [[devices]] table; '
                    "on the command line --device URL#ID)",
                )
            )
        else:
            seen[did] = i
        if d.profile is not None and _profile_lookup(config.profiles, d.profile) is None:
            out.append(
                (
                    ("devices", i, "profile"),
                    f"no profile {d.profile!r}; {_known(config)}{_hid_profile_hint(d.profile)}",
                )
            )

    for key, prof in config.profiles.items():
        chain = [key]
        cur = prof
        while cur.inherits is not None:
            parent = _profile_lookup(config.profiles, cur.inherits)
            if parent is None:
                out.append(
                    (
                        ("profiles", chain[-1], "inherits"),
                        f"no profile {cur.inherits!r}; {_known(config)}",
                    )
                )
                break
            if parent in chain:
                cycle = " -> ".join([*chain, parent])
                out.append((("profiles", key, "inherits"), f"inherits in a circle: {cycle}"))
                break
            chain.append(parent)
            cur = config.profiles[parent]
    return out


def _profile_lookup(profiles: Mapping[str, Profile], name: str) -> str | None:
    key = normalize_profile_key(name)
    return key if key in profiles else None


def _objects(n: int) -> str:
    return "is 1 object" if n == 1 else f"are {n} objects"


def _known(config: Config) -> str:
    names = sorted(k for k in config.profiles if ":" not in k)
    ids = sorted(k for k in config.profiles if ":" in k)
    return (
        "known profile names: "
        + (", ".join(names) or "(none)")
        + "; VID:PID profiles: "
        + (", ".join(ids) or "(none)")
    )
