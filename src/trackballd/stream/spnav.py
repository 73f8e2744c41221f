"""spacenavd-compatible output: libspnav clients (Blender, FreeCAD, ...) use trackballd as 3D mouse.

The wire protocol is spacenavd's AF_UNIX protocol as libspnav 1.0 speaks it
(see docs/spnav.md for the byte-level description and the sources it was
checked against):

* Every message is made of 32-bit ints in host byte order.
* Events, server -> client, are 8 ints: `UEV_MOTION x y z rx ry rz period_ms`,
  `UEV_PRESS bnum` / `UEV_RELEASE bnum` (rest zero), `UEV_DEV op id devtype vid pid`.
* Protocol 0 (the original, libspnav < 1.0): the client only ever sends 4-byte
  floats, each a new sensitivity for that client.
* Protocol 1: right after connecting libspnav >= 1.0 sends one int,
  `REQ_TAG | REQ_CHANGE_PROTO | 1`, and waits ~300 ms for the same int back
  carrying the version the server agrees to. After that the client sends
  8-int requests (`type data[0..6]`) and gets 8-int responses echoing the type
  with the status in data[6]. Strings travel 24 bytes per request/response,
  data[6] = remaining length, bit 16 set on continuation packets. Requests that
  set a string (client name, serial device) get no response.

This module is sans-I/O at its core (pure encoders, `SpnavConnection`, the
motion maths) with a thin asyncio shell, `SpnavServer`, that the daemon wires in.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import math
import os
import socket
import stat
import struct
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import cast

from ..errors import ConfigError, ProtocolError
from ..geometry import Quat, RigTForm, Vec3
from .paths import prepare_socket_dir

log = logging.getLogger(__name__)

# ----- protocol constants (spacenavd / libspnav proto.h) -------------------------------------

EVENT_SIZE = 32
"""Bytes per event and per protocol-1 request/response: 8 int32."""

UEV_MOTION = 0
UEV_PRESS = 1
UEV_RELEASE = 2
UEV_DEV = 3
UEV_CFG = 4

DEV_ADD = 0
DEV_RM = 1

REQ_TAG = 0x7FAA0000
REQ_CHANGE_PROTO = 0x5500
MAX_PROTO_VER = 1
HANDSHAKE_V1 = REQ_TAG | REQ_CHANGE_PROTO | 1

REQ_SET_NAME = 0x1000
REQ_SET_SENS = 0x1001
REQ_GET_SENS = 0x1002
REQ_SET_EVMASK = 0x1003
REQ_GET_EVMASK = 0x1004
REQ_DEV_NAME = 0x2000
REQ_DEV_PATH = 0x2001
REQ_DEV_NAXES = 0x2002
REQ_DEV_NBUTTONS = 0x2003
REQ_DEV_USBID = 0x2004
REQ_DEV_TYPE = 0x2005
REQ_SCFG_SENS = 0x3000
REQ_GCFG_SENS = 0x3001
REQ_SCFG_SENS_AXIS = 0x3002
REQ_GCFG_SENS_AXIS = 0x3003
REQ_SCFG_DEADZONE = 0x3004
REQ_GCFG_DEADZONE = 0x3005
REQ_SCFG_INVERT = 0x3006
REQ_GCFG_INVERT = 0x3007
REQ_SCFG_AXISMAP = 0x3008
REQ_GCFG_AXISMAP = 0x3009
REQ_SCFG_BNMAP = 0x300A
REQ_GCFG_BNMAP = 0x300B
REQ_SCFG_BNACTION = 0x300C
REQ_GCFG_BNACTION = 0x300D
REQ_SCFG_KBMAP = 0x300E
REQ_GCFG_KBMAP = 0x300F
REQ_SCFG_SWAPYZ = 0x3010
REQ_GCFG_SWAPYZ = 0x3011
REQ_SCFG_LED = 0x3012
REQ_GCFG_LED = 0x3013
REQ_SCFG_GRAB = 0x3014
REQ_GCFG_GRAB = 0x3015
REQ_SCFG_SERDEV = 0x3016
REQ_GCFG_SERDEV = 0x3017
REQ_SCFG_REPEAT = 0x3018
REQ_GCFG_REPEAT = 0x3019
REQ_CFG_SAVE = 0x3FFE
REQ_CFG_RESTORE = 0x3FFF
REQ_CFG_RESET = 0x4000

EVMASK_MOTION = 0x01
EVMASK_BUTTON = 0x02
EVMASK_DEV = 0x04
EVMASK_CFG = 0x08
EVMASK_V0 = EVMASK_MOTION | EVMASK_BUTTON
EVMASK_V1_DEFAULT = EVMASK_MOTION | EVMASK_BUTTON | EVMASK_DEV

REQSTR_CHUNK = 24
REQSTR_CONT_BIT = 0x10000

STATUS_OK = 0
STATUS_FAIL = -1

N_AXES = 6
DEFAULT_CLIENT_SOCKET = "/var/run/spnav.sock"
"""Where libspnav connects when neither SPNAV_SOCKET nor /etc/spnavrc names a socket."""

FULL_SCALE = 350
"""Axis value at full deflection: a SpaceNavigator reports about +-350; clients normalise by it."""

# Matching the controller's 6-DOF input defaults (MappingConfig.rotation_speed /
# translation_speed), so trackballd's own 3D-mouse input and this output agree.
ROTATION_SPEED = 3.0
"""rad/s of target rotation that reads as full deflection at sensitivity 1."""
TRANSLATION_SPEED = 2.0
"""Scene units/s of target translation that reads as full deflection at sensitivity 1."""

# libspnav 1.0's spnav_sensitivity() sends the low 32 bits of a *double* under
# protocol 1 (`rr.data[0] = *(int*)&sens`): 1.0, 2.0, 0.5 all arrive as 0.0f.
# Taking those literally would silence the client, so values outside this range
# are acknowledged and ignored.
_SANE_SENSITIVITY = (1e-3, 1e3)
_NAME_MAX = 256

_I8 = struct.Struct("=8i")
_I1 = struct.Struct("=i")
_F1 = struct.Struct("=f")
_ZERO5 = (0, 0, 0, 0, 0)

_REFUSED = frozenset(
    (
        REQ_SCFG_SENS,
        REQ_SCFG_SENS_AXIS,
        REQ_SCFG_DEADZONE,
        REQ_SCFG_INVERT,
        REQ_SCFG_AXISMAP,
        REQ_SCFG_BNMAP,
        REQ_SCFG_BNACTION,
        REQ_SCFG_KBMAP,
        REQ_SCFG_SWAPYZ,
        REQ_SCFG_LED,
        REQ_SCFG_GRAB,
        REQ_SCFG_REPEAT,
        REQ_GCFG_REPEAT,
        REQ_CFG_SAVE,
        REQ_CFG_RESTORE,
        REQ_CFG_RESET,
    )
)
_REQ_NAMES = {
    v: k[4:] for k, v in list(globals().items()) if k.startswith("REQ_") and k != "REQ_TAG"
}


def request_name(code: int) -> str:
    """A request code's name for logs: 'DEV_NAME', or hex for unknown codes."""
    return _REQ_NAMES.get(code & 0xFFFF, f"0x{code & 0xFFFF:04x}")


def _float_bits(v: float) -> int:
    return int(_I1.unpack(_F1.pack(v))[0])


def _bits_float(i: int) -> float:
    return float(_F1.unpack(_I1.pack(i))[0])


def _i32(v: int) -> int:
    """Clamp to int32 so a wild value can never make struct.pack raise mid-broadcast."""
    return -0x80000000 if v < -0x80000000 else 0x7FFFFFFF if v > 0x7FFFFFFF else v


# ----- event encoders (pure) -----------------------------------------------------------------


def encode_motion(axes: Sequence[int], period_ms: int) -> bytes:
    """A motion event: (x, y, z, rx, ry, rz) in spacenav axes, and the ms it covers."""
    x, y, z, rx, ry, rz = axes
    return _I8.pack(
        UEV_MOTION, _i32(x), _i32(y), _i32(z), _i32(rx), _i32(ry), _i32(rz), _i32(period_ms)
    )


def encode_button(bnum: int, pressed: bool) -> bytes:
    """A button press or release; `bnum` counts from 0 as in spacenavd."""
    return _I8.pack(UEV_PRESS if pressed else UEV_RELEASE, _i32(bnum), 0, 0, 0, 0, 0, 0)


def encode_device_event(op: int, dev_id: int, devtype: int, usbid: tuple[int, int]) -> bytes:
    """A device added (DEV_ADD) / removed (DEV_RM) event; protocol-1 clients only."""
    return _I8.pack(UEV_DEV, op, dev_id, devtype, usbid[0], usbid[1], 0, 0)


def encode_response(rtype: int, data: Sequence[int], status: int) -> bytes:
    """A protocol-1 response: the request's type echoed, data[0..5], status in data[6]."""
    d = (*data, *_ZERO5, 0)[:6]
    return _I8.pack(_i32(rtype), *(_i32(v) for v in d), status)


def encode_string_response(rtype: int, text: str) -> bytes:
    """A string answer in libspnav's chunking (its spnav_recv_str reads it back).

    First packet: data[6] = total length; later ones: remaining length | bit 16.
    Each carries up to 24 bytes in data[0..5]; no terminator is sent.
    """
    raw = text.encode("utf-8")[:0xFFFF]
    out = []
    remaining = len(raw)
    pos = 0
    flag = 0
    while True:
        chunk = raw[pos : pos + REQSTR_CHUNK].ljust(REQSTR_CHUNK, b"\0")
        out.append(_I1.pack(_i32(rtype)) + chunk + _I1.pack(remaining | flag))
        pos += REQSTR_CHUNK
        remaining -= REQSTR_CHUNK
        flag = REQSTR_CONT_BIT
        if remaining <= 0:
            return b"".join(out)


# ----- device description --------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SpnavDevice:
    """What the server tells clients about "the device" (libspnav's spnav_dev_* queries)."""

    name: str = "trackballd"
    path: str = ""
    buttons: int = 3
    axes: int = N_AXES
    usbid: tuple[int, int] | None = None
    devtype: int = 0  # SPNAV_DEV_UNKNOWN: we are no 3Dconnexion model


# ----- per-client protocol state machine (sans-I/O) ------------------------------------------


class SpnavConnection:
    """One client's protocol state: `receive_data(bytes) -> bytes to send back`.

    `proto` is None until the client settles: the protocol-1 handshake, any
    other first message (an old client setting its sensitivity), or
    `settle_legacy()` when the handshake wait runs out. No event may go to an
    unsettled client: libspnav >= 1.0 would read the first 4 bytes of an event
    as the handshake reply and lose the framing of everything after it.
    """

    __slots__ = (
        "_buf",
        "_str_buf",
        "_str_expect",
        "bad_requests",
        "client_sensitivity",
        "device",
        "evmask",
        "global_sensitivity",
        "ignored_sensitivity",
        "name",
        "proto",
    )

    def __init__(self, *, device: SpnavDevice | None = None, global_sensitivity: float = 1.0):
        self.proto: int | None = None
        self.evmask = EVMASK_V0
        self.client_sensitivity = 1.0
        self.global_sensitivity = global_sensitivity
        self.device = device if device is not None else SpnavDevice()
        self.name = ""
        self.bad_requests = 0
        self.ignored_sensitivity = 0
        self._buf = bytearray()
        self._str_buf = bytearray()
        self._str_expect = -1  # -1: no string transfer in progress

    @property
    def ready(self) -> bool:
        return self.proto is not None

    def settle_legacy(self) -> None:
        """The handshake wait ran out: this is a protocol-0 client that only listens."""
        if self.proto is None:
            self.proto = 0

    # -- input --
    def receive_data(self, data: bytes) -> bytes:
        self._buf += data
        out: list[bytes] = []
        while True:
            if self.proto is None or self.proto == 0:
                if len(self._buf) < 4:
                    break
                (word,) = _I1.unpack_from(self._buf)
                del self._buf[:4]
                out.append(self._v0_word(word))
            else:
                if len(self._buf) < EVENT_SIZE:
                    break
                req = _I8.unpack_from(self._buf)
                del self._buf[:EVENT_SIZE]
                out.append(self._request(req))
        return b"".join(out)

    def _v0_word(self, word: int) -> bytes:
        # spacenavd checks for the magic tag whatever state a v0 client is in.
        if (word & 0xFFFFFF00) == (REQ_TAG | REQ_CHANGE_PROTO):
            version = min(word & 0xFF, MAX_PROTO_VER)
            self.proto = version
            if version >= 1:
                self.evmask = EVMASK_V1_DEFAULT
            return _I1.pack(REQ_TAG | REQ_CHANGE_PROTO | version)
        # Anything else from a protocol-0 client is a float sensitivity.
        self.proto = 0
        self._set_client_sensitivity(_bits_float(word))
        return b""

    def _set_client_sensitivity(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        lo, hi = _SANE_SENSITIVITY
        if lo <= value <= hi:
            self.client_sensitivity = value
        else:
            self.ignored_sensitivity += 1
            if (
                self.ignored_sensitivity == 1
            ):  # once per client: a loop of these must not flood logs
                log.info(
                    "spnav client %r: ignoring sensitivity %g (libspnav 1.0 garbles "
                    "spnav_sensitivity)",
                    self.name,
                    value,
                )
        return True

    def _request(self, req: tuple[int, ...]) -> bytes:
        rtype = req[0]
        data = req[1:7]
        code = rtype & 0xFFFF
        if code in (REQ_SET_NAME, REQ_SCFG_SERDEV):
            # String uploads: libspnav's spnav_send_str expects no answer.
            text = self._receive_string(req)
            if text is not None and code == REQ_SET_NAME:
                self.name = text
                log.info("spnav client name: %s", text)
            return b""
        if code == REQ_SET_SENS:
            ok = self._set_client_sensitivity(_bits_float(data[0]))
            return encode_response(rtype, data, STATUS_OK if ok else STATUS_FAIL)
        if code == REQ_GET_SENS:
            return encode_response(rtype, (_float_bits(self.client_sensitivity),), STATUS_OK)
        if code == REQ_SET_EVMASK:
            self.evmask = data[0] & 0xFFFF
            return encode_response(rtype, data, STATUS_OK)
        if code == REQ_GET_EVMASK:
            return encode_response(rtype, (self.evmask,), STATUS_OK)
        dev = self.device
        if code == REQ_DEV_NAME:
            return encode_string_response(rtype, dev.name)
        if code == REQ_DEV_PATH:
            return encode_string_response(rtype, dev.path)
        if code == REQ_DEV_NAXES:
            return encode_response(rtype, (dev.axes,), STATUS_OK)
        if code == REQ_DEV_NBUTTONS:
            return encode_response(rtype, (dev.buttons,), STATUS_OK)
        if code == REQ_DEV_USBID:
            if dev.usbid is None:
                return encode_response(rtype, data, STATUS_FAIL)
            return encode_response(rtype, dev.usbid, STATUS_OK)
        if code == REQ_DEV_TYPE:
            return encode_response(rtype, (dev.devtype,), STATUS_OK)
        answer = self._config_answer(code, data)
        if answer is not None:
            return encode_response(rtype, answer, STATUS_OK)
        if code == REQ_GCFG_SERDEV:
            return encode_string_response(rtype, "")
        # Setters and anything unknown: trackballd is configured through its
        # own config file, never by clients. spacenavd answers unknown requests
        # with status -1 too, so a libspnav call fails cleanly instead of hanging.
        if code not in _REFUSED:
            self.bad_requests += 1
        log.debug("spnav client %r: refusing request %s", self.name, request_name(rtype))
        return encode_response(rtype, data, STATUS_FAIL)

    def _config_answer(self, code: int, data: Sequence[int]) -> Sequence[int] | None:
        """Read-only answers for spnavcfg-style queries: a neutral, unconfigurable device."""
        if code == REQ_GCFG_SENS:
            return (_float_bits(self.global_sensitivity),)
        if code == REQ_GCFG_SENS_AXIS:
            return (_float_bits(1.0),) * 6
        if code == REQ_GCFG_INVERT:
            return (0,) * 6
        if code in (REQ_GCFG_DEADZONE, REQ_GCFG_BNACTION, REQ_GCFG_KBMAP):
            return (data[0], 0)
        if code == REQ_GCFG_AXISMAP:
            return (data[0], data[0] if 0 <= data[0] < N_AXES else -1)
        if code == REQ_GCFG_BNMAP:
            return (data[0], data[0])
        if code in (REQ_GCFG_SWAPYZ, REQ_GCFG_LED, REQ_GCFG_GRAB):
            return (0,)
        return None

    def _receive_string(self, req: tuple[int, ...]) -> str | None:
        """Reassemble a spnav_send_str upload; the finished string, or None while incomplete."""
        word6 = req[7]
        remaining = word6 & 0xFFFF
        chunk = _I8.pack(*req)[4:28]
        if not word6 & REQSTR_CONT_BIT:
            self._str_buf.clear()
            self._str_expect = remaining
        elif self._str_expect != remaining:
            # A continuation we were not expecting: a desynchronised client.
            self.bad_requests += 1
            self._str_expect = -1
            return None
        take = min(remaining, REQSTR_CHUNK)
        if len(self._str_buf) < _NAME_MAX:
            self._str_buf += chunk[:take]
        self._str_expect = remaining - take
        if self._str_expect > 0:
            return None
        self._str_expect = -1
        return bytes(self._str_buf[:_NAME_MAX]).split(b"\0", 1)[0].decode("utf-8", "replace")

    # -- output --
    def motion_bytes(
        self, axes: Sequence[int], period_ms: int, encoded: bytes | None = None
    ) -> bytes:
        """This client's copy of a motion event ('' if it does not want one yet).

        The client's own sensitivity is applied like spacenavd does: multiply
        and truncate toward zero. `encoded` is the shared unscaled encoding.
        """
        if self.proto is None or not self.evmask & EVMASK_MOTION:
            return b""
        s = self.client_sensitivity
        if s == 1.0:
            return encoded if encoded is not None else encode_motion(axes, period_ms)
        return encode_motion([int(a * s) for a in axes], period_ms)

    def button_bytes(self, bnum: int, pressed: bool) -> bytes:
        if self.proto is None or not self.evmask & EVMASK_BUTTON:
            return b""
        return encode_button(bnum, pressed)

    def device_bytes(self, op: int, device: SpnavDevice) -> bytes:
        # Protocol-0 clients predate device events.
        if not self.proto or not self.evmask & EVMASK_DEV:
            return b""
        return encode_device_event(op, 0, device.devtype, device.usbid or (0, 0))


# ----- motion: pose change -> spacenav axes (pure) -------------------------------------------


def rotation_vector(q: Quat) -> Vec3:
    """Axis times angle (rad) of the shortest rotation `q` represents."""
    w, x, y, z = q
    if w < 0.0:  # q and -q are one rotation; take the short way round
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-300:
        return (0.0, 0.0, 0.0)
    k = 2.0 * math.atan2(s, w) / s
    return (x * k, y * k, z * k)


def pose_delta(prev: RigTForm, cur: RigTForm, frame: Quat | None = None) -> tuple[Vec3, Vec3]:
    """(translation change, rotation vector) taking `prev` to `cur`, in `frame`'s axes.

    The rotation is the world-frame increment `cur.r * prev.r^-1` (what a 3D
    mouse twist applies about the object's own centre); both vectors are then
    expressed in `frame` (e.g. the eye's rotation, so x is screen right),
    or in world axes when `frame` is None.
    """
    (x1, y1, z1), r1 = cur
    (x0, y0, z0), r0 = prev
    dt: Vec3 = (x1 - x0, y1 - y0, z1 - z0)
    rv = rotation_vector(r1 * r0.conj())
    if frame is not None:
        fi = frame.conj()
        dt = fi.apply(dt)
        rv = fi.apply(rv)
    return dt, rv


def to_spnav_axes(
    dt: Vec3,
    rv: Vec3,
    period_s: float,
    *,
    sensitivity: float = 1.0,
    full_scale: float = FULL_SCALE,
    rotation_speed: float = ROTATION_SPEED,
    translation_speed: float = TRANSLATION_SPEED,
) -> tuple[float, float, float, float, float, float]:
    """Map a right-handed (x right, y up, z toward the viewer) delta to spacenav axes.

    The value is the rate the delta represents over one period, as a fraction
    of the full-scale speed, times `full_scale`: a client integrating
    value * period (Blender, FreeCAD) moves by the delta, whatever the rate.
    spacenav's z axis points into the screen (libspnav's own
    spnav_posrot_moveobj negates z and rz), so z and rz flip sign here.
    """
    kt = sensitivity * full_scale / (translation_speed * period_s)
    kr = sensitivity * full_scale / (rotation_speed * period_s)
    return (dt[0] * kt, dt[1] * kt, -dt[2] * kt, rv[0] * kr, rv[1] * kr, -rv[2] * kr)


class Quantizer:
    """Float axis values -> ints, carrying rounding residue so slow motion is not lost.

    Values are clamped to +-limit (a real device saturates too); what is cut
    off by the clamp is dropped, not carried, so motion never outlives the hand.
    """

    __slots__ = ("_res", "limit")

    def __init__(self, limit: int = FULL_SCALE) -> None:
        self.limit = limit
        self._res = [0.0] * N_AXES

    def reset(self) -> None:
        self._res = [0.0] * N_AXES

    def __call__(self, values: Sequence[float]) -> tuple[int, ...]:
        lim = self.limit
        res = self._res
        out = []
        for i, v in enumerate(values):
            v += res[i]
            if not math.isfinite(v):
                v = 0.0
            n = round(v)
            if n > lim:
                n, res[i] = lim, 0.0
            elif n < -lim:
                n, res[i] = -lim, 0.0
            else:
                res[i] = v - n
            out.append(n)
        return tuple(out)


def split_motion(axes: Sequence[int], limit: int) -> list[tuple[int, ...]]:
    """Split summed motion into the fewest events within +-limit whose sums are exact."""
    k = max(1, -(-max(abs(a) for a in axes) // limit))
    return [tuple((a * (j + 1)) // k - (a * j) // k for a in axes) for j in range(k)]


# ----- socket lookup and binding --------------------------------------------------------------


def client_socket_candidates(
    environ: Mapping[str, str] | None = None, spnavrc: str = "/etc/spnavrc"
) -> list[str]:
    """The socket paths libspnav 1.0's spnav_open() tries, in order.

    `$SPNAV_SOCKET`, then the first `socket = PATH` line of /etc/spnavrc, then
    /var/run/spnav.sock. (libspnav matches the key by its first 6 characters,
    `socket`; spacenavd's own config keys are not read by the client.)
    """
    env = os.environ if environ is None else environ
    out = []
    if env.get("SPNAV_SOCKET"):
        out.append(env["SPNAV_SOCKET"])
    try:
        with open(spnavrc, encoding="utf-8", errors="replace") as f:
            for line in f:
                s = line.strip()
                if not s or s.startswith("#"):
                    continue
                if s.startswith("socket") and "=" in s:
                    path = s.split("=", 1)[1].strip()
                    if path:
                        out.append(path)
                        break
    except OSError:
        pass
    out.append(DEFAULT_CLIENT_SOCKET)
    return out


_OTHER_PATH = "choose another path (outputs.spnav.socket, --spnav-socket)"


def _probe_existing(path: str) -> None:
    """Refuse to take over a live socket or a non-socket; a stale socket may be replaced."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as e:
        raise ConfigError(f"spnav socket {path}: cannot inspect it: {e.strerror}") from e
    if not stat.S_ISSOCK(st.st_mode):
        raise ConfigError(
            f"spnav socket {path} exists and is not a socket; refusing to replace it "
            f"(remove it or {_OTHER_PATH})"
        )
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    probe.setblocking(False)
    try:
        probe.connect(path)
    except ConnectionRefusedError:
        log.info("spnav socket %s is stale (nobody listening); replacing it", path)
        return
    except FileNotFoundError:
        return
    except PermissionError as e:
        raise ConfigError(
            f"spnav socket {path} exists and cannot be checked (permission denied); "
            f"it may belong to spacenavd: stop it or {_OTHER_PATH}"
        ) from e
    except BlockingIOError:
        pass  # backlog full: somebody is listening
    except OSError as e:
        raise ConfigError(f"spnav socket {path}: cannot check it: {e.strerror}") from e
    finally:
        probe.close()
    raise ConfigError(
        f"spnav socket {path} is in use by another process (spacenavd?); stop it "
        f"(`sudo systemctl stop spacenavd`) or {_OTHER_PATH}"
    )


def bind_socket(path: str, mode: int = 0o600) -> socket.socket:
    """A listening AF_UNIX socket at `path` with `mode`, replacing only a stale socket.

    The socket is bound inside a private temporary directory next to `path`,
    chmod-ed, then renamed into place: no moment exists where the final path
    is connectable with the wrong permissions or half set up.
    """
    if len(os.fsencode(path)) > 107:
        raise ConfigError(f"spnav socket path is longer than 107 bytes: {path}")
    parent = os.path.dirname(os.path.abspath(path))
    try:
        prepare_socket_dir(path)
    except ProtocolError as e:
        raise ConfigError(f"spnav {e}") from None
    _probe_existing(path)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        tmpdir = tempfile.mkdtemp(prefix=".spnav", dir=parent)
    except OSError as e:
        sock.close()
        raise ConfigError(
            f"spnav socket {path}: cannot create it in {parent}: {e.strerror}"
            + (
                " (the default /var/run needs root; see docs/spnav.md)"
                if e.errno == errno.EACCES
                else ""
            )
        ) from e
    tmp = os.path.join(tmpdir, "s")
    try:
        if len(os.fsencode(tmp)) > 107:
            # The detour does not fit sun_path; bind in place (a brief window
            # with umask permissions, inside the directory's own protection).
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
            sock.bind(path)
            os.chmod(path, mode)
            sock.listen(16)
        else:
            sock.bind(tmp)
            os.chmod(tmp, mode)
            sock.listen(16)  # before the rename: a failure leaves nothing at `path`
            os.rename(tmp, path)
    except OSError as e:
        sock.close()
        raise ConfigError(f"spnav socket {path}: cannot bind: {e.strerror}") from e
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        with contextlib.suppress(OSError):
            os.rmdir(tmpdir)
    return sock


# ----- asyncio server ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SpnavStats:
    """Counters since start; `clients` is the current number of connections."""

    clients: int
    accepted: int
    motion_events: int
    button_events: int
    coalesced: int
    dropped_slow: int
    bad_requests: int
    stale_updates: int


_COALESCE_CAP = 16  # full-scale events' worth of motion kept for a stalled client
_MAX_BACKLOG = 256  # queued events for a client that stopped reading, before it is dropped
_MAX_BUFFERED = 64 * 1024  # bytes of replies queued for a client that stopped reading


class _ClientProtocol(asyncio.Protocol):
    """The asyncio side of one client: feeds SpnavConnection, owns flow control."""

    def __init__(self, server: SpnavServer) -> None:
        self.server = server
        self.conn = SpnavConnection(device=server.device, global_sensitivity=server.sensitivity)
        self.transport: asyncio.Transport | None = None
        self.paused = False
        # Events held while the kernel buffer is full. A list[int] entry is a
        # motion accumulator (later motion adds into it); bytes are buttons etc.
        self.backlog: list[bytes | list[int]] = []
        self._settle_timer: asyncio.TimerHandle | None = None
        self.closed: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    # -- asyncio callbacks --
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport = cast(asyncio.Transport, transport)
        # Pause as soon as anything is left in user space: the kernel buffer is
        # the only queue, so a stalled client's motion coalesces instead of piling up.
        transport.set_write_buffer_limits(high=0, low=0)
        self._settle_timer = asyncio.get_running_loop().call_later(
            self.server.handshake_timeout_s, self._settle
        )
        self.server._attach(self)

    def data_received(self, data: bytes) -> None:
        out = self.conn.receive_data(data)
        if self.conn.ready and self._settle_timer is not None:
            self._settle_timer.cancel()
            self._settle_timer = None
        if out:
            self._write(out)

    def eof_received(self) -> bool | None:
        return None  # close our side too

    def pause_writing(self) -> None:
        self.paused = True

    def resume_writing(self) -> None:
        self.paused = False
        backlog, self.backlog = self.backlog, []
        for i, entry in enumerate(backlog):
            if isinstance(entry, list):
                lim = self.server.full_scale
                data = b"".join(
                    self.conn.motion_bytes(part, self.server.period_ms)
                    for part in split_motion(entry, lim)
                )
            else:
                data = entry
            self._write(data)
            if self.paused:
                self.backlog = backlog[i + 1 :] + self.backlog
                return

    def connection_lost(self, exc: Exception | None) -> None:
        if self._settle_timer is not None:
            self._settle_timer.cancel()
            self._settle_timer = None
        self.server._detach(self, exc)
        if not self.closed.done():
            self.closed.set_result(None)

    # -- server side --
    def _settle(self) -> None:
        self._settle_timer = None
        if not self.conn.ready:
            self.conn.settle_legacy()
            log.info("spnav client sent no handshake: protocol 0 (libspnav < 1.0)")

    def _write(self, data: bytes) -> None:
        t = self.transport
        if t is None or t.is_closing() or not data:
            return
        t.write(data)
        if t.get_write_buffer_size() > _MAX_BUFFERED:
            self._drop("it stopped reading replies")

    def _drop(self, why: str) -> None:
        log.warning("spnav: dropping client %r: %s", self.conn.name, why)
        self.server._dropped_slow += 1
        if self.transport is not None:
            self.transport.abort()

    def send_motion(self, axes: tuple[int, ...], encoded: bytes) -> None:
        if not self.conn.ready:
            return
        if not self.paused:
            self._write(self.conn.motion_bytes(axes, self.server.period_ms, encoded))
            return
        self.server._coalesced += 1
        last = self.backlog[-1] if self.backlog else None
        cap = _COALESCE_CAP * self.server.full_scale
        if isinstance(last, list):
            # Sum, so the client still travels the whole way once it reads
            # again (sent as several in-range events); beyond the cap the
            # excess is dropped rather than replayed long after the hand stopped.
            for i, a in enumerate(axes):
                last[i] = max(-cap, min(cap, last[i] + a))
        else:
            self._queue(list(axes))

    def send_bytes(self, data: bytes) -> None:
        if not data:
            return
        if self.paused:
            self._queue(data)
        else:
            self._write(data)

    def _queue(self, entry: bytes | list[int]) -> None:
        if len(self.backlog) >= _MAX_BACKLOG:
            self._drop(f"it stopped reading ({_MAX_BACKLOG} events queued)")
            return
        self.backlog.append(entry)


class SpnavServer:
    """Serves libspnav clients on a Unix socket; the daemon feeds it poses and buttons.

    Call every method from the event loop's thread. `update()` keeps the
    latest pose of the current target; motion events go out at most once per
    output tick (`rate_hz`, rounded to a whole ms period; 125 Hz -> 8 ms): the
    first change after an idle tick is sent at once, later ones at the next tick
    boundary, carrying the pose change since the last event.

    `clock` (ns, monotonic) decides when a tick is due; `on_clients` is called
    with the new number of clients whenever one connects or leaves.
    """

    def __init__(
        self,
        path: str,
        *,
        rate_hz: float = 125.0,
        sensitivity: float = 1.0,
        clock: Callable[[], int] = time.monotonic_ns,
        mode: int = 0o600,
        device: SpnavDevice | None = None,
        full_scale: int = FULL_SCALE,
        rotation_speed: float = ROTATION_SPEED,
        translation_speed: float = TRANSLATION_SPEED,
        handshake_timeout_s: float = 0.5,
        on_clients: Callable[[int], None] | None = None,
    ) -> None:
        if not path:
            raise ConfigError("spnav socket path is empty")
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
            raise ConfigError(f"spnav rate_hz must be between 1 and 1000, got {rate_hz!r}")
        if not (math.isfinite(sensitivity) and sensitivity > 0.0):
            raise ConfigError(f"spnav sensitivity must be a positive number, got {sensitivity!r}")
        if not 0 <= mode <= 0o777:
            raise ConfigError(f"spnav socket mode must be within 0o000..0o777, got {mode:#o}")
        for name, v in (
            ("rotation_speed", rotation_speed),
            ("translation_speed", translation_speed),
        ):
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"spnav {name} must be a positive number, got {v!r}")
        if full_scale < 1:
            raise ConfigError(f"spnav full_scale must be >= 1, got {full_scale!r}")
        self.path = path
        self.mode = mode
        self.sensitivity = float(sensitivity)
        self.period_ms = max(1, round(1000.0 / rate_hz))
        self.period_ns = self.period_ms * 1_000_000
        self.full_scale = int(full_scale)
        self.rotation_speed = float(rotation_speed)
        self.translation_speed = float(translation_speed)
        self.handshake_timeout_s = handshake_timeout_s
        self.device = device if device is not None else SpnavDevice()
        self._device_present = device is not None
        self._clock = clock
        self._on_clients = on_clients
        self._server: asyncio.AbstractServer | None = None
        self._bound: tuple[int, int] | None = None  # (st_dev, st_ino) of our socket file
        self._clients: set[_ClientProtocol] = set()
        self._closed = False
        self._quantize = Quantizer(self.full_scale)
        self._ref: RigTForm | None = None  # pose at the last motion event
        self._latest: RigTForm | None = None
        self._frame: Quat | None = None
        self._last_t_ns: int | None = None
        self._last_emit_ns: int | None = None
        self._timer: asyncio.TimerHandle | None = None
        self._accepted = 0
        self._motion_events = 0
        self._button_events = 0
        self._coalesced = 0
        self._dropped_slow = 0
        self._bad_closed = 0
        self._stale = 0

    # -- lifecycle --
    async def start(self) -> None:
        """Bind the socket (replacing a stale one, refusing a live one) and start serving."""
        if self._closed:
            raise RuntimeError("SpnavServer is closed")
        if self._server is not None:
            raise RuntimeError("SpnavServer already started")
        loop = asyncio.get_running_loop()
        sock = bind_socket(self.path, self.mode)
        st = os.stat(self.path)
        self._bound = (st.st_dev, st.st_ino)
        try:
            self._server = await loop.create_unix_server(lambda: _ClientProtocol(self), sock=sock)
        except BaseException:
            sock.close()
            self._unlink_own()
            raise
        log.info("spnav: serving libspnav clients on %s (%d ms ticks)", self.path, self.period_ms)

    async def close(self) -> None:
        """Stop serving, disconnect clients, remove our socket file. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        server, self._server = self._server, None
        if server is not None:
            server.close()
        waits = []
        for c in list(self._clients):
            if c.transport is not None:
                if c.paused:
                    c.transport.abort()
                else:
                    c.transport.close()
            waits.append(c.closed)
        if waits:
            await asyncio.wait(waits, timeout=1.0)
        if server is not None:
            await server.wait_closed()
        self._unlink_own()

    async def __aenter__(self) -> SpnavServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def _unlink_own(self) -> None:
        # Only remove the file if it is still ours: a successor may have
        # replaced it after we were started.
        if self._bound is None:
            return
        try:
            st = os.stat(self.path)
            if (st.st_dev, st.st_ino) == self._bound:
                os.unlink(self.path)
        except OSError:
            pass
        self._bound = None

    # -- daemon-facing API --
    @property
    def clients(self) -> int:
        return len(self._clients)

    @property
    def client_names(self) -> list[str]:
        return sorted(c.conn.name for c in self._clients)

    @property
    def stats(self) -> SpnavStats:
        return SpnavStats(
            clients=len(self._clients),
            accepted=self._accepted,
            motion_events=self._motion_events,
            button_events=self._button_events,
            coalesced=self._coalesced,
            dropped_slow=self._dropped_slow,
            bad_requests=self._bad_closed + sum(c.conn.bad_requests for c in self._clients),
            stale_updates=self._stale,
        )

    def update(self, pose_rbt: RigTForm, t_ns: int, *, frame: RigTForm | None = None) -> None:
        """The current target's pose (target -> world) at `t_ns`.

        `frame` gives the axes the motion is expressed in, normally the eye's
        rbt so x is screen right, y screen up, z toward the viewer; world axes
        when None. Only its rotation is used. Older `t_ns` than the last one
        are skipped (counted in `stats.stale_updates`).
        """
        if self._closed:
            return
        if self._last_t_ns is not None and t_ns < self._last_t_ns:
            self._stale += 1
            return
        self._last_t_ns = t_ns
        self._frame = frame.r if frame is not None else None
        if self._ref is None or not self._clients:
            # Nobody to tell (or first pose): just track where we are.
            self._ref = pose_rbt
            self._latest = None
            return
        self._latest = pose_rbt
        if self._timer is not None:
            return
        now = self._clock()
        last = self._last_emit_ns
        if last is None or now - last >= self.period_ns:
            self._emit(now)
        else:
            self._schedule(last + self.period_ns - now)

    def rebase(self) -> None:
        """Forget the reference pose (target switched, scene reset): no jump is sent.

        Pending motion is sent first.
        """
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
            self._emit(self._clock())
        self._ref = None
        self._latest = None
        self._quantize.reset()

    def button(self, index: int, pressed: bool) -> None:
        """Button `index` (0-based, spacenavd's numbering) pressed or released."""
        if self._closed:
            return
        if index < 0:
            raise ValueError(f"spnav button index must be >= 0, got {index}")
        if self._timer is not None:
            # Keep order: motion that happened before the button goes first.
            self._timer.cancel()
            self._timer = None
            self._emit(self._clock())
        self._button_events += 1
        for c in list(self._clients):
            c.send_bytes(c.conn.button_bytes(index, pressed))

    def set_device(self, device: SpnavDevice | None) -> None:
        """The device behind the output appeared (info) or went away (None).

        Answers later device queries with `device` and sends protocol-1 clients
        that asked for them a device-added / device-removed event.
        """
        if device is None:
            if not self._device_present:
                return
            self._device_present = False
            op, dev = DEV_RM, self.device
        else:
            self._device_present = True
            op, dev = DEV_ADD, device
            self.device = device
        for c in list(self._clients):
            c.conn.device = self.device
            c.send_bytes(c.conn.device_bytes(op, dev))

    # -- internals --
    def _attach(self, c: _ClientProtocol) -> None:
        if self._closed:
            if c.transport is not None:
                c.transport.abort()
            return
        self._accepted += 1
        self._clients.add(c)
        log.info("spnav: client connected (%d now)", len(self._clients))
        if self._on_clients is not None:
            self._on_clients(len(self._clients))

    def _detach(self, c: _ClientProtocol, exc: Exception | None) -> None:
        if c in self._clients:
            self._clients.discard(c)
            self._bad_closed += c.conn.bad_requests
            log.info(
                "spnav: client %r disconnected%s (%d left)",
                c.conn.name,
                f": {exc}" if exc else "",
                len(self._clients),
            )
            if self._on_clients is not None:
                self._on_clients(len(self._clients))

    def _schedule(self, delay_ns: int) -> None:
        loop = asyncio.get_running_loop()
        self._timer = loop.call_later(delay_ns / 1e9, self._on_timer)

    def _on_timer(self) -> None:
        self._timer = None
        if self._closed:
            return
        now = self._clock()
        last = self._last_emit_ns
        if last is not None and now - last < self.period_ns:
            # Timers may fire a hair early relative to our clock.
            self._schedule(last + self.period_ns - now)
            return
        self._emit(now)

    def _emit(self, now: int) -> None:
        latest, ref = self._latest, self._ref
        if latest is None or ref is None:
            return
        self._latest = None
        self._ref = latest
        dt, rv = pose_delta(ref, latest, self._frame)
        values = to_spnav_axes(
            dt,
            rv,
            self.period_ms / 1000.0,
            sensitivity=self.sensitivity,
            full_scale=self.full_scale,
            rotation_speed=self.rotation_speed,
            translation_speed=self.translation_speed,
        )
        axes = self._quantize(values)
        if not any(axes):
            return
        self._last_emit_ns = now
        self._motion_events += 1
        encoded = encode_motion(axes, self.period_ms)
        for c in list(self._clients):
            c.send_motion(axes, encoded)
