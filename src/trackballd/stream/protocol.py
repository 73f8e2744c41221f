"""The pose stream's wire format, version 1 (docs/protocol.md), sans-I/O.

Bytes in, events out: no sockets, threads or clocks in here, so the server,
the client, the fuzz tests and any other implementation share one decoder.

Every frame is a 4-byte header -- sync byte 0xB7, message type, payload
length (u16) -- then the payload, all little-endian. The sync byte is what
makes "garbage framing" decidable: a stream that is not ours (an HTTP
request, random bytes, a desynchronised writer) fails it on the first frame,
and the server hangs up with an error instead of guessing.
"""

from __future__ import annotations

import hmac
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Final

from ..controller import MODES, Mode, Pose, Viewport
from ..controller.pose import new_pose
from ..errors import ProtocolError
from ..geometry import Quat, RigTForm
from ..native import load as load_native

SYNC: Final = 0xB7
MAGIC: Final = b"TKBD"
PROTOCOL_VERSION: Final = 1
"""Newest version this code speaks."""
MIN_PROTOCOL_VERSION: Final = 1
"""Oldest version this code speaks."""

HEADER: Final = struct.Struct("<BBH")  # sync, type, payload length
HEADER_SIZE: Final = HEADER.size

# Caps. A client frame above MAX_CONTROL_PAYLOAD is never buffered: its payload
# is skipped as it arrives and answered with OVER_CAP, so a client cannot make
# the server hold more than one small frame of its input.
MAX_CONTROL_PAYLOAD: Final = 256
MAX_SERVER_PAYLOAD: Final = 1024
MAX_NAME_BYTES: Final = 255
MAX_TEXT_BYTES: Final = 240
MAX_TOKEN_BYTES: Final = 128
MAX_VIEWPORT_SIDE: Final = 16384
MAX_RATE_HZ: Final = 100_000
MAX_EYE_COORD: Final = 1e6
UNIT_TOLERANCE: Final = 1e-6
"""A viewport's eye quaternion may be off unit length by this much; it is renormalised."""


class MsgType(IntEnum):
    # server -> client
    WELCOME = 0x01
    POSE = 0x02
    DEVICE = 0x03
    STATUS = 0x04
    HEARTBEAT = 0x05
    ACK = 0x06
    ERROR = 0x07
    GOODBYE = 0x08
    STATE = 0x09
    SCENE = 0x0A
    # client -> server
    HELLO = 0x81
    RESET = 0x82
    SELECT_TARGET = 0x83
    SET_MODE = 0x84
    SET_VIEWPORT = 0x85
    SUBSCRIBE = 0x86
    NAVIGATE = 0x87


class ErrorCode(IntEnum):
    BAD_FRAMING = 1  # fatal: sync byte wrong; the stream cannot be re-synchronised
    BAD_HELLO = 2  # fatal: first frame not a valid HELLO
    UNSUPPORTED_VERSION = 3  # fatal: no common protocol version
    AUTH_FAILED = 4  # fatal: token missing or wrong, or a foreign uid
    UNKNOWN_TYPE = 5
    BAD_SIZE = 6
    BAD_VALUE = 7
    OVER_CAP = 8
    REJECTED = 9  # the daemon refused a valid message (e.g. no such target)
    INTERNAL = 10  # the daemon failed handling a valid message
    TOO_SLOW = 11  # fatal: the client stopped reading its replies
    TOO_MANY_CLIENTS = 12  # fatal
    TIMEOUT = 13  # fatal: no HELLO in time, or stalled too long


FATAL_CODES: Final = frozenset(
    {
        ErrorCode.BAD_FRAMING,
        ErrorCode.BAD_HELLO,
        ErrorCode.UNSUPPORTED_VERSION,
        ErrorCode.AUTH_FAILED,
        ErrorCode.TOO_SLOW,
        ErrorCode.TOO_MANY_CLIENTS,
        ErrorCode.TIMEOUT,
    }
)


class GoodbyeCode(IntEnum):
    SHUTDOWN = 0
    RESTART = 1


STATUS_CODES: Final[dict[str, int]] = {"connected": 0, "stale": 1, "lost": 2}
STATUS_NAMES: Final[dict[int, str]] = {v: k for k, v in STATUS_CODES.items()}

# Fixed on the wire whatever order controller.MODES uses.
MODE_CODES: Final[dict[str, int]] = {"arcball": 0, "trackball": 1, "rolling": 2, "turntable": 3}
MODE_NAMES: Final[dict[int, Mode]] = {
    0: "arcball",
    1: "trackball",
    2: "rolling",
    3: "turntable",
}
assert set(MODE_CODES) == set(MODES), "wire mode table out of date with controller.MODES"

# ----- payload layouts ------------------------------------------------------
_WELCOME = struct.Struct("<4sHHIq")  # magic, version, reserved, heartbeat_ms, server t_ns
_POSE = struct.Struct("<QqHH7d")  # seq, t_ns, device, target, tx ty tz, qw qx qy qz
_POSE_FRAME = struct.Struct("<BBHQqHH7d")
_DEVICE = struct.Struct("<H")  # index, then UTF-8 name
_STATUS = struct.Struct("<HBBq")  # index, status, reserved, t_ns, then UTF-8 detail
_HEARTBEAT = struct.Struct("<qQQ")  # server t_ns, newest published seq, superseded for you
_ACK = struct.Struct("<IB3x")  # request id, type acknowledged
_ERROR = struct.Struct("<HBxI")  # code, offending type, request id, then UTF-8 message
_GOODBYE = struct.Struct("<H")  # code, then UTF-8 text
# target, targets (eye + objects), mode, flags, reserved, pivot xyz, spin rad/s, t_ns
_STATE = struct.Struct("<HHBB2x3ddq")
_SCENE = struct.Struct("<HH")  # first target, count, then count x (t xyz, q wxyz) f64
_SCENE_POSE = struct.Struct("<7d")
SCENE_MAX_POSES: Final = (MAX_SERVER_PAYLOAD - _SCENE.size) // _SCENE_POSE.size  # 18
STATE_PIVOT: Final = 0x1  # the pivot fields are set (else rotations turn about each origin)
STATE_SPINNING: Final = 0x2  # an inertial spin goes on
STATE_ANIMATING: Final = 0x4  # something moves on its own (spin, snap animation, held puck)
_HELLO = struct.Struct("<4sHHI")  # magic, min version, max version, reserved, then token
_REQ = struct.Struct("<I")  # every client message after HELLO starts with a request id
_RESET = struct.Struct("<I")
_SELECT_TARGET = struct.Struct("<IH2x")
_SET_MODE = struct.Struct("<IB3x")
_SET_VIEWPORT = struct.Struct("<IIII8d")  # id, width, height, flags, fovy, eye t xyz, eye q wxyz
_SUBSCRIBE = struct.Struct("<IIQ")  # id, max rate Hz (0 = unlimited), target mask (0 = all)
_NAVIGATE = struct.Struct("<IBB2x3d")  # id, action, view, reserved, pivot x y z

POSE_FRAME_SIZE: Final = _POSE_FRAME.size  # 80
# The per-pose paths (the server's publish, the client's decode) use these bound
# methods and plain ints: an attribute lookup or an IntEnum member costs more than the
# packing itself once the caches are cold, as they are at 1 kHz.
_pack_pose_frame: Final = _POSE_FRAME.pack
_unpack_pose_frame: Final = _POSE_FRAME.unpack_from
_POSE_TYPE: Final = 0x02
_POSE_LEN: Final = _POSE.size  # 76
_new = tuple.__new__
VIEWPORT_HAS_EYE: Final = 0x1

_FIXED_CONTROL_SIZES: Final = {
    MsgType.RESET: _RESET.size,
    MsgType.SELECT_TARGET: _SELECT_TARGET.size,
    MsgType.SET_MODE: _SET_MODE.size,
    MsgType.SET_VIEWPORT: _SET_VIEWPORT.size,
    MsgType.SUBSCRIBE: _SUBSCRIBE.size,
    MsgType.NAVIGATE: _NAVIGATE.size,
}

# Fixed on the wire. Actions: what Pipeline.navigate does; views: the named views.
NAV_ACTION_CODES: Final[dict[str, int]] = {
    "snap": 0,
    "pivot": 1,  # set the pivot to the message's point
    "clear_pivot": 2,
    "stop_spin": 3,
    "undo": 4,
    "redo": 5,
}
NAV_ACTION_NAMES: Final[dict[int, str]] = {v: k for k, v in NAV_ACTION_CODES.items()}
VIEW_CODES: Final[dict[str, int]] = {
    "front": 0,
    "back": 1,
    "left": 2,
    "right": 3,
    "top": 4,
    "bottom": 5,
    "iso": 6,
    "nearest": 7,
}
VIEW_NAMES: Final[dict[int, str]] = {v: k for k, v in VIEW_CODES.items()}


# ----- messages ---------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Reset:
    """Put the scene back to the configuration's initial poses."""

    request_id: int


@dataclass(frozen=True, slots=True)
class SelectTarget:
    """Make `target` (0 = eye, objects from 1) the one the devices move."""

    request_id: int
    target: int


@dataclass(frozen=True, slots=True)
class SetMode:
    request_id: int
    mode: Mode


@dataclass(frozen=True, slots=True)
class SetViewport:
    """The client's window (pixels), vertical field of view and, optionally, its eye pose."""

    request_id: int
    width: int
    height: int
    fovy_deg: float
    eye: RigTForm | None = None

    def apply_to(self, base: Viewport) -> Viewport:
        """`base` with this message's size and field of view (clip planes kept)."""
        return Viewport(self.width, self.height, self.fovy_deg, base.z_near, base.z_far)


@dataclass(frozen=True, slots=True)
class Navigate:
    """A navigation request: snap to `view`, set the pivot to `pivot` (world point),
    clear it, stop a spin, undo or redo (docs/protocol.md)."""

    request_id: int
    action: str
    view: str | None = None
    pivot: tuple[float, float, float] | None = None


ControlMessage = Reset | SelectTarget | SetMode | SetViewport | Navigate
"""What the server hands to the daemon's control handler."""


@dataclass(frozen=True, slots=True)
class Subscribe:
    """Per-connection options, handled by the server itself."""

    request_id: int
    max_rate_hz: int = 0  # 0 = every coalesced update
    target_mask: int = 0  # bit i = target i; 0 = all targets

    def wants(self, target: int) -> bool:
        return self.target_mask == 0 or (target < 64 and (self.target_mask >> target) & 1 == 1)


@dataclass(frozen=True, slots=True)
class Opened:
    """Server side: the HELLO was good; send WELCOME with `version`."""

    version: int


@dataclass(frozen=True, slots=True)
class ErrorOut:
    """Server side: send `frame` (an ERROR); if `fatal`, hang up after it."""

    code: ErrorCode
    frame: bytes
    fatal: bool
    message: str


ServerEvent = Opened | ErrorOut | ControlMessage | Subscribe


@dataclass(frozen=True, slots=True)
class Welcome:
    version: int
    heartbeat_ms: int
    server_t_ns: int


@dataclass(frozen=True, slots=True)
class DeviceEntry:
    index: int
    name: str


@dataclass(frozen=True, slots=True)
class StatusEvent:
    index: int
    device: str
    status: str  # "connected" | "stale" | "lost"
    detail: str
    t_ns: int


@dataclass(frozen=True, slots=True)
class Heartbeat:
    t_ns: int
    last_seq: int
    superseded: int


@dataclass(frozen=True, slots=True)
class Ack:
    request_id: int
    ref_type: int


@dataclass(frozen=True, slots=True)
class ErrorReply:
    code: int
    ref_type: int
    request_id: int
    message: str

    @property
    def fatal(self) -> bool:
        return self.code in FATAL_CODES

    def to_exception(self) -> ProtocolError:
        return ProtocolError(
            f"server: {describe_error(self.code, self.ref_type, self.request_id)}: {self.message}"
        )


@dataclass(frozen=True, slots=True)
class Goodbye:
    code: int
    text: str


@dataclass(frozen=True, slots=True)
class State:
    """The daemon's navigation state (sent on connect and on every change): the current
    target, how many targets the scene has (the eye and the objects: 1 + N), the mode,
    the pivot (None: each target's own origin), the spin's angular speed (0: none)."""

    target: int
    n_targets: int
    mode: Mode
    pivot: tuple[float, float, float] | None
    spin_rad_s: float
    animating: bool
    t_ns: int


@dataclass(frozen=True, slots=True)
class ScenePoses:
    """Poses of targets first, first + 1, ... as the daemon has them (moved or not)."""

    first: int
    poses: tuple[RigTForm, ...]


ClientEvent = (
    Welcome
    | Pose
    | DeviceEntry
    | StatusEvent
    | Heartbeat
    | Ack
    | ErrorReply
    | Goodbye
    | State
    | ScenePoses
)


def _name(enum: type[IntEnum], value: int) -> str:
    try:
        return enum(value).name
    except ValueError:
        return f"0x{value:02x}"


def describe_error(code: int, ref_type: int, request_id: int) -> str:
    what = _name(ErrorCode, code)
    if ref_type:
        what += f" for {_name(MsgType, ref_type)}"
        if request_id:
            what += f" #{request_id}"
    return what


# ----- encoding ---------------------------------------------------------------
def _frame(mtype: int, payload: bytes) -> bytes:
    return HEADER.pack(SYNC, mtype, len(payload)) + payload


def _text(s: str, cap: int) -> bytes:
    """UTF-8, cut to `cap` bytes on a character boundary."""
    b = s.encode("utf-8", "replace")
    if len(b) <= cap:
        return b
    return b[:cap].decode("utf-8", "ignore").encode("utf-8")


def encode_welcome(version: int, heartbeat_ms: int, server_t_ns: int) -> bytes:
    return _frame(MsgType.WELCOME, _WELCOME.pack(MAGIC, version, 0, heartbeat_ms, server_t_ns))


def encode_pose(
    seq: int,
    t_ns: int,
    device: int,
    target: int,
    t: Sequence[float],
    q: Sequence[float],
) -> bytes:
    """One 80-byte POSE frame. Raises ValueError for values that do not fit the layout."""
    try:
        return _pack_pose_frame(SYNC, _POSE_TYPE, _POSE_LEN, seq, t_ns, device, target, *t, *q)
    except struct.error as e:
        raise ValueError(
            f"pose not encodable (seq u64, t_ns i64, device u16, target u16, 3+4 floats): {e}"
        ) from None


def encode_pose_of(p: Pose, device: int) -> bytes:
    t, q = p.rbt
    return encode_pose(p.seq, p.t_ns, device, p.target, t, q)


assert MsgType.POSE == _POSE_TYPE and POSE_FRAME_SIZE == HEADER_SIZE + _POSE_LEN


def encode_device(index: int, name: str) -> bytes:
    return _frame(MsgType.DEVICE, _DEVICE.pack(index) + _text(name, MAX_NAME_BYTES))


def encode_status(index: int, status: str, detail: str, t_ns: int) -> bytes:
    code = STATUS_CODES.get(str(status))
    if code is None:
        raise ValueError(f"device status must be one of {sorted(STATUS_CODES)}, got {status!r}")
    return _frame(
        MsgType.STATUS, _STATUS.pack(index, code, 0, t_ns) + _text(detail, MAX_TEXT_BYTES)
    )


def encode_heartbeat(t_ns: int, last_seq: int, superseded: int) -> bytes:
    return _frame(MsgType.HEARTBEAT, _HEARTBEAT.pack(t_ns, last_seq, superseded))


def encode_ack(request_id: int, ref_type: int) -> bytes:
    return _frame(MsgType.ACK, _ACK.pack(request_id, ref_type))


def encode_error(code: int, ref_type: int, request_id: int, message: str) -> bytes:
    return _frame(
        MsgType.ERROR, _ERROR.pack(code, ref_type, request_id) + _text(message, MAX_TEXT_BYTES)
    )


def encode_state(st: State) -> bytes:
    flags = 0
    px = py = pz = 0.0
    if st.pivot is not None:
        flags |= STATE_PIVOT
        px, py, pz = st.pivot
    if st.spin_rad_s:
        flags |= STATE_SPINNING
    if st.animating:
        flags |= STATE_ANIMATING
    return _frame(
        MsgType.STATE,
        _STATE.pack(
            st.target, st.n_targets, MODE_CODES[st.mode], flags, px, py, pz, st.spin_rad_s,
            st.t_ns,
        ),
    )  # fmt: skip


def encode_scene(poses: Sequence[RigTForm]) -> list[bytes]:
    """SCENE frames for every target's pose (eye first), SCENE_MAX_POSES per frame; at
    most 65536 targets."""
    out = []
    for first in range(0, min(len(poses), 0x10000), SCENE_MAX_POSES):
        chunk = poses[first : first + SCENE_MAX_POSES]
        body = b"".join(_SCENE_POSE.pack(*r.t, *r.r) for r in chunk)
        out.append(_frame(MsgType.SCENE, _SCENE.pack(first, len(chunk)) + body))
    return out


def encode_goodbye(code: int, text: str) -> bytes:
    return _frame(MsgType.GOODBYE, _GOODBYE.pack(code) + _text(text, MAX_TEXT_BYTES))


def encode_hello(
    token: bytes = b"",
    min_version: int = MIN_PROTOCOL_VERSION,
    max_version: int = PROTOCOL_VERSION,
) -> bytes:
    if len(token) > MAX_TOKEN_BYTES:
        raise ValueError(f"a token is at most {MAX_TOKEN_BYTES} bytes, got {len(token)}")
    return _frame(MsgType.HELLO, _HELLO.pack(MAGIC, min_version, max_version, 0) + token)


def encode_reset(request_id: int) -> bytes:
    return _frame(MsgType.RESET, _RESET.pack(request_id))


def encode_select_target(request_id: int, target: int) -> bytes:
    if not 0 <= target <= 0xFFFF:
        raise ValueError(f"target must be in 0..65535 (0 = eye), got {target}")
    return _frame(MsgType.SELECT_TARGET, _SELECT_TARGET.pack(request_id, target))


def encode_set_mode(request_id: int, mode: str) -> bytes:
    code = MODE_CODES.get(mode)
    if code is None:
        raise ValueError(f"mode must be one of {', '.join(MODE_CODES)}, got {mode!r}")
    return _frame(MsgType.SET_MODE, _SET_MODE.pack(request_id, code))


def encode_navigate(
    request_id: int,
    action: str,
    view: str | None = None,
    pivot: Sequence[float] | None = None,
) -> bytes:
    """NAVIGATE: `action` one of NAV_ACTION_CODES; "snap" needs `view`, "pivot" a point."""
    code = NAV_ACTION_CODES.get(action)
    if code is None:
        raise ValueError(f"action must be one of {', '.join(NAV_ACTION_CODES)}, got {action!r}")
    vcode = 0
    if action == "snap":
        if view not in VIEW_CODES:
            raise ValueError(f"snap needs a view, one of {', '.join(VIEW_CODES)}, got {view!r}")
        vcode = VIEW_CODES[view]
    x = y = z = 0.0
    if action == "pivot":
        if pivot is None or len(pivot) != 3 or not _finite(*pivot):
            raise ValueError(f"pivot needs a finite point [x, y, z], got {pivot!r}")
        if max(abs(float(c)) for c in pivot) > MAX_EYE_COORD:
            raise ValueError(f"pivot coordinates must be within +-{MAX_EYE_COORD:g}")
        x, y, z = (float(c) for c in pivot)
    return _frame(MsgType.NAVIGATE, _NAVIGATE.pack(request_id, code, vcode, x, y, z))


def encode_set_viewport(
    request_id: int, width: int, height: int, fovy_deg: float, eye: RigTForm | None = None
) -> bytes:
    problem = viewport_problem(width, height, fovy_deg, eye)
    if problem is not None:
        raise ValueError(problem)
    t, q = eye if eye is not None else RigTForm()
    flags = VIEWPORT_HAS_EYE if eye is not None else 0
    return _frame(
        MsgType.SET_VIEWPORT,
        _SET_VIEWPORT.pack(request_id, width, height, flags, fovy_deg, *t, *q),
    )


def encode_subscribe(request_id: int, max_rate_hz: int = 0, target_mask: int = 0) -> bytes:
    if not 0 <= max_rate_hz <= MAX_RATE_HZ:
        raise ValueError(f"max_rate_hz must be in 0..{MAX_RATE_HZ} (0 = unlimited)")
    if not 0 <= target_mask < 1 << 64:
        raise ValueError("target_mask is a 64-bit mask (bit i = target i, 0 = all)")
    return _frame(MsgType.SUBSCRIBE, _SUBSCRIBE.pack(request_id, max_rate_hz, target_mask))


def target_mask(targets: Sequence[int] | None) -> int:
    """The SUBSCRIBE mask for `targets` (None or empty = all)."""
    mask = 0
    for t in targets or ():
        if not 0 <= t < 64:
            raise ValueError(f"target filters cover targets 0..63, got {t}")
        mask |= 1 << t
    return mask


# ----- validation shared by encoder (client) and decoder (server) -------------
def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def viewport_problem(width: int, height: int, fovy_deg: float, eye: RigTForm | None) -> str | None:
    """Why these viewport values are invalid, or None."""
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, int) or not 1 <= v <= MAX_VIEWPORT_SIDE:
            return f"{name} must be an integer in 1..{MAX_VIEWPORT_SIDE} pixels, got {v!r}"
    if not (isinstance(fovy_deg, (int, float)) and _finite(fovy_deg) and 0.0 < fovy_deg < 180.0):
        return f"fovy must be a finite angle in (0, 180) degrees, got {fovy_deg!r}"
    if eye is not None:
        t, q = eye
        if not _finite(*t) or any(abs(c) > MAX_EYE_COORD for c in t):
            return f"eye translation must be finite and within +-{MAX_EYE_COORD:g}, got {t!r}"
        if not _finite(*q):
            return f"eye quaternion must be finite, got {tuple(q)!r}"
        n = math.sqrt(sum(c * c for c in q))
        if abs(n - 1.0) > UNIT_TOLERANCE:
            return f"eye quaternion must be unit length (w, x, y, z), |q| = {n!r}"
    return None


# ----- decoding: server side --------------------------------------------------
class ServerConnection:
    """One client's byte stream as the server sees it: HELLO first, then control messages.

    `receive_data` never raises on input: every problem becomes an `ErrorOut`
    (fatal ones end the connection: later data is ignored).
    """

    def __init__(self, *, token: bytes | None = None) -> None:
        self._token = token
        self._buf = bytearray()
        self._skip = 0
        self._offset = 0  # stream offset of _buf[0], for error messages
        self.version = 0
        self.opened = False
        self.closed = False

    def receive_data(self, data: bytes) -> list[ServerEvent]:
        out: list[ServerEvent] = []
        if self.closed:
            return out
        buf = self._buf
        buf += data
        pos = 0
        n = len(buf)
        while not self.closed:
            if self._skip:
                take = min(self._skip, n - pos)
                pos += take
                self._skip -= take
                if self._skip:
                    break
            if n - pos < HEADER_SIZE:
                break
            sync, mtype, length = HEADER.unpack_from(buf, pos)
            if sync != SYNC:
                out.append(
                    self._fatal(
                        ErrorCode.BAD_FRAMING,
                        0,
                        f"bad sync byte 0x{sync:02x} at stream offset {self._offset + pos} "
                        f"(expected 0x{SYNC:02x}); not a trackballd client?",
                    )
                )
                break
            if length > MAX_CONTROL_PAYLOAD:
                msg = f"payload of {length} bytes is over the {MAX_CONTROL_PAYLOAD}-byte cap"
                if not self.opened:
                    out.append(self._fatal(ErrorCode.BAD_HELLO, mtype, msg))
                    break
                rid = _REQ.unpack_from(buf, pos + HEADER_SIZE)[0] if n - pos >= 8 else 0
                out.append(_error(ErrorCode.OVER_CAP, mtype, rid, msg))
                pos += HEADER_SIZE
                self._skip = length
                continue
            end = pos + HEADER_SIZE + length
            if end > n:
                break
            payload = bytes(buf[pos + HEADER_SIZE : end])
            pos = end
            out.append(self._message(mtype, payload))
        del buf[:pos]
        self._offset += pos
        if self.closed:
            buf.clear()
        return out

    def _fatal(self, code: ErrorCode, ref_type: int, message: str) -> ErrorOut:
        self.closed = True
        return ErrorOut(code, encode_error(code, ref_type, 0, message), True, message)

    def _message(self, mtype: int, payload: bytes) -> ServerEvent:
        if not self.opened:
            return self._hello(mtype, payload)
        rid = _REQ.unpack_from(payload)[0] if len(payload) >= _REQ.size else 0
        if mtype == MsgType.HELLO:
            return _error(ErrorCode.BAD_VALUE, mtype, 0, "already greeted: HELLO only once")
        size = _FIXED_CONTROL_SIZES.get(mtype)  # type: ignore[call-overload]
        if size is None:
            return _error(
                ErrorCode.UNKNOWN_TYPE, mtype, rid, f"unknown client message type 0x{mtype:02x}"
            )
        if len(payload) != size:
            return _error(
                ErrorCode.BAD_SIZE,
                mtype,
                rid,
                f"{MsgType(mtype).name} payload is {size} bytes, got {len(payload)}",
            )
        return _decode_control(mtype, payload, rid)

    def _hello(self, mtype: int, payload: bytes) -> ServerEvent:
        if mtype != MsgType.HELLO:
            return self._fatal(
                ErrorCode.BAD_HELLO, mtype, f"the first message must be HELLO, got 0x{mtype:02x}"
            )
        if not _HELLO.size <= len(payload) <= _HELLO.size + MAX_TOKEN_BYTES:
            return self._fatal(
                ErrorCode.BAD_HELLO,
                mtype,
                f"HELLO payload is {_HELLO.size}..{_HELLO.size + MAX_TOKEN_BYTES} bytes, "
                f"got {len(payload)}",
            )
        magic, vmin, vmax, _flags = _HELLO.unpack_from(payload)
        if magic != MAGIC:
            return self._fatal(
                ErrorCode.BAD_HELLO, mtype, f"bad magic {magic!r}, expected {MAGIC!r}"
            )
        lo, hi = max(vmin, MIN_PROTOCOL_VERSION), min(vmax, PROTOCOL_VERSION)
        if lo > hi:
            return self._fatal(
                ErrorCode.UNSUPPORTED_VERSION,
                mtype,
                f"client speaks versions {vmin}..{vmax}, this server "
                f"{MIN_PROTOCOL_VERSION}..{PROTOCOL_VERSION}",
            )
        if self._token is not None and not hmac.compare_digest(payload[_HELLO.size :], self._token):
            return self._fatal(ErrorCode.AUTH_FAILED, mtype, "missing or wrong token")
        self.opened = True
        self.version = hi
        return Opened(hi)


def _error(code: ErrorCode, ref_type: int, rid: int, message: str) -> ErrorOut:
    return ErrorOut(code, encode_error(code, ref_type, rid, message), False, message)


def _decode_control(mtype: int, payload: bytes, rid: int) -> ServerEvent:
    if mtype == MsgType.RESET:
        return Reset(rid)
    if mtype == MsgType.SELECT_TARGET:
        _, target = _SELECT_TARGET.unpack(payload)
        return SelectTarget(rid, target)
    if mtype == MsgType.SET_MODE:
        _, code = _SET_MODE.unpack(payload)
        mode = MODE_NAMES.get(code)
        if mode is None:
            return _error(
                ErrorCode.BAD_VALUE,
                mtype,
                rid,
                f"mode code must be 0 (arcball), 1 (trackball), 2 (rolling) or 3 (turntable), "
                f"got {code}",
            )
        return SetMode(rid, mode)
    if mtype == MsgType.SET_VIEWPORT:
        _, w, h, flags, fovy, tx, ty, tz, qw, qx, qy, qz = _SET_VIEWPORT.unpack(payload)
        eye = None
        if flags & VIEWPORT_HAS_EYE:
            eye = RigTForm((tx, ty, tz), Quat(qw, qx, qy, qz))
        problem = viewport_problem(w, h, fovy, eye)
        if problem is not None:
            return _error(ErrorCode.BAD_VALUE, mtype, rid, problem)
        if eye is not None:
            eye = eye.normalized()
        return SetViewport(rid, w, h, fovy, eye)
    if mtype == MsgType.NAVIGATE:
        _, acode, vcode, x, y, z = _NAVIGATE.unpack(payload)
        action = NAV_ACTION_NAMES.get(acode)
        if action is None:
            allowed = ", ".join(f"{v} ({k})" for k, v in NAV_ACTION_CODES.items())
            return _error(ErrorCode.BAD_VALUE, mtype, rid, f"action must be {allowed}, got {acode}")
        if action == "snap":
            view = VIEW_NAMES.get(vcode)
            if view is None:
                allowed = ", ".join(f"{v} ({k})" for k, v in VIEW_CODES.items())
                return _error(
                    ErrorCode.BAD_VALUE, mtype, rid, f"view must be {allowed}, got {vcode}"
                )
            return Navigate(rid, "snap", view=view)
        if action == "pivot":
            if not _finite(x, y, z) or max(abs(x), abs(y), abs(z)) > MAX_EYE_COORD:
                return _error(
                    ErrorCode.BAD_VALUE,
                    mtype,
                    rid,
                    f"pivot must be finite, within +-{MAX_EYE_COORD:g}, got {(x, y, z)!r}",
                )
            return Navigate(rid, "pivot", pivot=(x, y, z))
        return Navigate(rid, action)
    # SUBSCRIBE: the only other fixed-size type
    _, rate, mask = _SUBSCRIBE.unpack(payload)
    if rate > MAX_RATE_HZ:
        return _error(
            ErrorCode.BAD_VALUE, mtype, rid, f"max_rate_hz must be in 0..{MAX_RATE_HZ}, got {rate}"
        )
    return Subscribe(rid, rate, mask)


# ----- decoding: client side --------------------------------------------------
class ClientConnection:
    """The server's byte stream as a client sees it. Keeps the device table.

    Raises `ProtocolError` when the server's bytes are malformed (a bug or not
    a trackballd server); unknown message types from a newer server are skipped.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.devices: dict[int, str] = {}
        self.version = 0
        self.opened = False
        self.skipped = 0

    def lone_pose(self, data: bytes | bytearray | memoryview, n: int) -> Pose | None:
        """The pose when `data[:n]` is one whole, well-formed POSE frame and nothing is held
        back from earlier reads (the stream's usual read); else None, and `data[:n]` is for
        `receive_data`, which says what is wrong with it. Takes nothing from `data`.

        The Pose is built without its dataclass __init__ (struct gives floats and ints
        already): the per-pose budget is a few us, the __init__ alone ~1 us."""
        if n != POSE_FRAME_SIZE or self._buf or data[1] != _POSE_TYPE or not self.opened:
            return None
        sync, _, length, seq, t_ns, dev, target, tx, ty, tz, w, x, y, z = _unpack_pose_frame(
            data, 0
        )
        name = self.devices.get(dev)
        if sync != SYNC or length != _POSE_LEN or name is None:
            return None
        return new_pose(
            seq, t_ns, name, target, _new(RigTForm, ((tx, ty, tz), _new(Quat, (w, x, y, z))))
        )

    def receive_data(self, data: bytes | bytearray | memoryview) -> list[ClientEvent]:
        """Events for `data` (and what earlier calls held back); copies what it keeps."""
        buf = self._buf
        if not buf and len(data) == POSE_FRAME_SIZE:
            # The stream's usual read: one whole POSE frame (anything odd about it is left
            # to the loop below, which says what).
            pose = lone_pose(self, data, POSE_FRAME_SIZE)
            if pose is not None:
                return [pose]
        # Parse `data` in place when nothing is held back (the usual case: whole frames
        # per read); only a torn frame's head is copied, to wait for its tail.
        if buf:
            buf += data
            src: bytes | bytearray | memoryview = buf
        else:
            src = data
        out: list[ClientEvent] = []
        pos = 0
        n = len(src)
        unpack_header = HEADER.unpack_from
        devices = self.devices
        append = out.append
        try:
            while n - pos >= HEADER_SIZE:
                if src[pos + 1] == _POSE_TYPE and self.opened and n - pos >= POSE_FRAME_SIZE:
                    # One unpack for the whole frame, the Pose built without its
                    # dataclass __init__ (values from struct are already floats and ints).
                    sync, _, length, seq, t_ns, dev, target, tx, ty, tz, w, x, y, z = (
                        _unpack_pose_frame(src, pos)
                    )
                    if sync == SYNC and length == _POSE_LEN:
                        name = devices.get(dev)
                        if name is None:
                            raise ProtocolError(f"pose names device {dev}, never announced")
                        append(
                            new_pose(
                                seq,
                                t_ns,
                                name,
                                target,
                                _new(RigTForm, ((tx, ty, tz), _new(Quat, (w, x, y, z)))),
                            )
                        )
                        pos += POSE_FRAME_SIZE
                        continue
                sync, mtype, length = unpack_header(src, pos)
                if sync != SYNC:
                    raise ProtocolError(
                        f"bad sync byte 0x{sync:02x} from the server; is this a trackballd socket?"
                    )
                if length > MAX_SERVER_PAYLOAD:
                    raise ProtocolError(f"server frame of {length} bytes is over the cap")
                end = pos + HEADER_SIZE + length
                if end > n:
                    break
                if mtype == _POSE_TYPE and self.opened:
                    raise ProtocolError(f"POSE payload is {_POSE_LEN} bytes, got {length}")
                ev = self._other(mtype, bytes(src[pos + HEADER_SIZE : end]))
                if ev is not None:
                    append(ev)
                pos = end
        finally:
            if src is buf:
                del buf[:pos]
            elif pos < n:
                buf += memoryview(data)[pos:]
        return out

    def _other(self, mtype: int, p: bytes) -> ClientEvent | None:
        if not self.opened:
            if mtype == MsgType.WELCOME:
                _size(mtype, p, _WELCOME.size)
                magic, version, _, hb_ms, t_ns = _WELCOME.unpack(p)
                if magic != MAGIC or not MIN_PROTOCOL_VERSION <= version <= PROTOCOL_VERSION:
                    raise ProtocolError(f"bad WELCOME (magic {magic!r}, version {version})")
                self.opened = True
                self.version = version
                return Welcome(version, hb_ms, t_ns)
            if mtype == MsgType.ERROR:
                return _decode_error(p)
            raise ProtocolError(f"expected WELCOME from the server, got type 0x{mtype:02x}")
        if mtype == MsgType.DEVICE:
            if len(p) < _DEVICE.size + 1:
                raise ProtocolError(f"DEVICE payload too short ({len(p)} bytes)")
            (index,) = _DEVICE.unpack_from(p)
            name = p[_DEVICE.size :].decode("utf-8", "replace")
            self.devices[index] = name
            return DeviceEntry(index, name)
        if mtype == MsgType.STATUS:
            if len(p) < _STATUS.size:
                raise ProtocolError(f"STATUS payload too short ({len(p)} bytes)")
            index, code, _, t_ns = _STATUS.unpack_from(p)
            status = STATUS_NAMES.get(code)
            if status is None:
                raise ProtocolError(f"unknown device status code {code}")
            device = self.devices.get(index)
            if device is None:
                raise ProtocolError(f"status names device {index}, never announced")
            return StatusEvent(
                index, device, status, p[_STATUS.size :].decode("utf-8", "replace"), t_ns
            )
        if mtype == MsgType.HEARTBEAT:
            _size(mtype, p, _HEARTBEAT.size)
            return Heartbeat(*_HEARTBEAT.unpack(p))
        if mtype == MsgType.ACK:
            _size(mtype, p, _ACK.size)
            return Ack(*_ACK.unpack(p))
        if mtype == MsgType.ERROR:
            return _decode_error(p)
        if mtype == MsgType.SCENE:
            if len(p) < _SCENE.size:
                raise ProtocolError("SCENE payload too short")
            first, count = _SCENE.unpack_from(p)
            _size(mtype, p, _SCENE.size + count * _SCENE_POSE.size)
            poses = []
            for i in range(count):
                tx, ty, tz, w, x, y, z = _SCENE_POSE.unpack_from(
                    p, _SCENE.size + i * _SCENE_POSE.size
                )
                poses.append(RigTForm((tx, ty, tz), Quat(w, x, y, z)))
            return ScenePoses(first, tuple(poses))
        if mtype == MsgType.STATE:
            _size(mtype, p, _STATE.size)
            target, n, mcode, flags, px, py, pz, spin, t_ns = _STATE.unpack(p)
            mode = MODE_NAMES.get(mcode)
            if mode is None:
                raise ProtocolError(f"unknown mode code {mcode} in STATE")
            pivot = (px, py, pz) if flags & STATE_PIVOT else None
            return State(target, n, mode, pivot, spin, bool(flags & STATE_ANIMATING), t_ns)
        if mtype == MsgType.GOODBYE:
            if len(p) < _GOODBYE.size:
                raise ProtocolError("GOODBYE payload too short")
            (code,) = _GOODBYE.unpack_from(p)
            return Goodbye(code, p[_GOODBYE.size :].decode("utf-8", "replace"))
        if mtype in (MsgType.WELCOME, MsgType.POSE) or mtype >= 0x80:
            raise ProtocolError(f"unexpected message type 0x{mtype:02x} from the server")
        self.skipped += 1  # a newer server's addition: skip by its length
        return None


def _load_wire() -> Any:
    """stream/_wire.c: `ClientConnection.lone_pose` in C, and the publisher's usual write
    (server.py's `publish_pose_now`); see trackballd/native.py."""
    wire = load_native("trackballd.stream._wire", 2)
    if wire is not None:
        wire.setup(Pose, RigTForm, Quat)
    return wire


_wire = _load_wire()
# The client's per-pose decode: `lone_pose(conn, data, n)` is `conn.lone_pose(data, n)`,
# in C when stream/_wire.c is built (the same Pose, its checks the same).
lone_pose: Callable[[ClientConnection, bytes | bytearray | memoryview, int], Pose | None] = (
    ClientConnection.lone_pose if _wire is None else _wire.lone_pose
)


def _size(mtype: int, p: bytes, size: int) -> None:
    if len(p) != size:
        raise ProtocolError(f"{MsgType(mtype).name} payload is {size} bytes, got {len(p)}")


def _decode_error(p: bytes) -> ErrorReply:
    if len(p) < _ERROR.size:
        raise ProtocolError(f"ERROR payload too short ({len(p)} bytes)")
    code, ref_type, rid = _ERROR.unpack_from(p)
    return ErrorReply(code, ref_type, rid, p[_ERROR.size :].decode("utf-8", "replace"))
