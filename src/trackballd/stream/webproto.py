"""The WebSocket form of the pose stream (docs/web.md), sans-I/O: messages in, messages out.

The WebSocket server (`webserver.py`) moves these strings and bytes; everything
a browser sees or sends is built and checked here, so the tests and any other
server share one encoder and one validator. Values mean exactly what they mean
on the binary stream (docs/protocol.md): quaternions w first, `t_ns` on the
daemon's CLOCK_MONOTONIC, targets 0 = eye, objects from 1; the validation of
control values is `protocol.py`'s own (`viewport_problem`, the mode table).

Server -> client messages are JSON objects with a `type`; a pose is

    {"type":"pose","seq":12,"t_ns":1500000,"device":"sim0","target":1,
     "q":[w,x,y,z],"t":[x,y,z]}

or, for a client that asked for `?format=binary`, one binary WebSocket message
holding the 80-byte POSE frame of docs/protocol.md (its device index is the
position of the device in the `devices` list of `welcome` / `device` messages).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, Literal
from urllib.parse import parse_qs

from ..controller import Pose
from ..geometry import Quat, RigTForm
from . import protocol as P
from .jsonfmt import pose_to_json

WEB_PROTOCOL_VERSION: Final = 1
MAX_CLIENT_MESSAGE: Final = 1024
"""Bytes. A longer client message is refused with OVER_CAP (the server closes at 4 KiB)."""
MAX_WEB_RATE_HZ: Final = 10_000
Format = Literal["json", "binary"]

# Names for the control kinds on the wire, and the protocol types they stand for.
CONTROL_TYPES: Final[dict[str, int]] = {
    "reset": P.MsgType.RESET,
    "target": P.MsgType.SELECT_TARGET,
    "mode": P.MsgType.SET_MODE,
    "viewport": P.MsgType.SET_VIEWPORT,
    "subscribe": P.MsgType.SUBSCRIBE,
}
MAX_REQUEST_ID: Final = 0xFFFF_FFFF


def _dumps(obj: Mapping[str, Any]) -> str:
    # allow_nan=False: a NaN would make the text invalid JSON for browsers.
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


# ----- server -> client -----------------------------------------------------------
def pose_json(p: Pose) -> str:
    """One pose as the JSON text message: the pose JSON line (`jsonfmt`) with a `type`.

    Raises ValueError for non-finite numbers (JSON has none)."""
    return '{"type":"pose",' + pose_to_json(p)[1:]


def pose_binary(p: Pose, device_index: int) -> bytes:
    """The 80-byte POSE frame of docs/protocol.md, for `?format=binary` clients."""
    return P.encode_pose_of(p, device_index)


def welcome_json(
    *,
    heartbeat_ms: int,
    t_ns: int,
    fmt: Format,
    max_rate_hz: int,
    devices: Sequence[str],
    status: Mapping[str, Mapping[str, Any]],
    state: Mapping[str, Any],
) -> str:
    return _dumps(
        {
            "type": "welcome",
            "version": WEB_PROTOCOL_VERSION,
            "heartbeat_ms": heartbeat_ms,
            "t_ns": t_ns,
            "format": fmt,
            "max_rate_hz": max_rate_hz,
            "devices": list(devices),
            "status": dict(status),
            "state": dict(state),
        }
    )


def device_json(index: int, name: str) -> str:
    return _dumps({"type": "device", "index": index, "device": name})


def status_json(device: str, status: str, detail: str, t_ns: int) -> str:
    if status not in P.STATUS_CODES:
        raise ValueError(f"device status must be one of {sorted(P.STATUS_CODES)}, got {status!r}")
    return _dumps(
        {"type": "status", "device": device, "status": status, "detail": detail, "t_ns": t_ns}
    )


def state_json(state: Mapping[str, Any]) -> str:
    return _dumps({"type": "state", **state})


def heartbeat_json(t_ns: int, last_seq: int, superseded: int, devices: Mapping[str, str]) -> str:
    """Liveness: the server's clock, the newest seq, and every device's last status."""
    return _dumps(
        {
            "type": "heartbeat",
            "t_ns": t_ns,
            "last_seq": last_seq,
            "superseded": superseded,
            "devices": dict(devices),
        }
    )


def ack_json(request_id: int, of: str) -> str:
    return _dumps({"type": "ack", "id": request_id, "of": of})


def error_json(code: P.ErrorCode, message: str, request_id: int = 0, of: str = "") -> str:
    return _dumps(
        {
            "type": "error",
            "code": code.name,
            "id": request_id,
            "of": of,
            "message": message[: P.MAX_TEXT_BYTES],
        }
    )


def goodbye_json(text: str) -> str:
    return _dumps({"type": "goodbye", "text": text})


# ----- client -> server -----------------------------------------------------------
@dataclass(frozen=True, slots=True)
class WebError:
    """A client message refused: send `text` (an error message) and carry on."""

    code: P.ErrorCode
    text: str
    message: str


WebEvent = P.ControlMessage | P.Subscribe | WebError


def _err(code: P.ErrorCode, message: str, rid: int = 0, of: str = "") -> WebError:
    return WebError(code, error_json(code, message, rid, of), message)


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _floats(v: object, n: int) -> tuple[float, ...] | None:
    if not isinstance(v, list) or len(v) != n or not all(_number(c) for c in v):
        return None
    return tuple(float(c) for c in v)


def parse_client_message(data: str | bytes) -> WebEvent:
    """One client message (a WebSocket message) into a control event or an error. Never raises."""
    if isinstance(data, bytes):
        return _err(P.ErrorCode.BAD_FRAMING, "client messages are JSON text, not binary")
    size = len(data) if data.isascii() else len(data.encode("utf-8", "surrogatepass"))
    if size > MAX_CLIENT_MESSAGE:
        return _err(
            P.ErrorCode.OVER_CAP,
            f"message of {size} bytes is over the {MAX_CLIENT_MESSAGE}-byte cap",
        )

    try:
        obj = json.loads(data, parse_constant=_refuse_constant)
    except (ValueError, RecursionError) as e:
        return _err(P.ErrorCode.BAD_VALUE, f"not JSON: {e}")
    if not isinstance(obj, dict):
        return _err(P.ErrorCode.BAD_VALUE, "a client message is a JSON object with a 'type'")
    rid = obj.get("id", 0)
    if not isinstance(rid, int) or isinstance(rid, bool) or not 0 <= rid <= MAX_REQUEST_ID:
        return _err(P.ErrorCode.BAD_VALUE, f"id must be an integer in 0..{MAX_REQUEST_ID}")
    kind = obj.get("type")
    if not isinstance(kind, str) or kind not in CONTROL_TYPES:
        return _err(
            P.ErrorCode.UNKNOWN_TYPE,
            f"unknown message type {kind!r}; expected one of {', '.join(CONTROL_TYPES)}",
            rid,
        )
    try:
        return _control(kind, obj, rid)
    except _Bad as e:
        return _err(P.ErrorCode.BAD_VALUE, str(e), rid, kind)
    except OverflowError:  # an integer literal too big for a float
        return _err(P.ErrorCode.BAD_VALUE, "a number is out of range", rid, kind)


class _Bad(Exception):
    pass


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def _control(kind: str, obj: Mapping[str, Any], rid: int) -> WebEvent:
    if kind == "reset":
        return P.Reset(rid)
    if kind == "target":
        target = obj.get("target")
        if not isinstance(target, int) or isinstance(target, bool) or not 0 <= target <= 0xFFFF:
            raise _Bad(f"target must be an integer in 0..65535 (0 = eye), got {target!r}")
        return P.SelectTarget(rid, target)
    if kind == "mode":
        mode = obj.get("mode")
        if not isinstance(mode, str) or mode not in P.MODE_CODES:
            raise _Bad(f"mode must be one of {', '.join(P.MODE_CODES)}, got {mode!r}")
        return P.SetMode(rid, P.MODE_NAMES[P.MODE_CODES[mode]])
    if kind == "viewport":
        return _viewport(obj, rid)
    rate = obj.get("max_rate_hz", 0)
    if not isinstance(rate, int) or isinstance(rate, bool) or not 0 <= rate <= MAX_WEB_RATE_HZ:
        raise _Bad(f"max_rate_hz must be an integer in 0..{MAX_WEB_RATE_HZ} (0 = unlimited)")
    targets = obj.get("targets")
    if targets is not None and not (
        isinstance(targets, list)
        and all(isinstance(t, int) and not isinstance(t, bool) for t in targets)
    ):
        raise _Bad("targets must be a list of target numbers (0..63), or absent for all")
    try:
        mask = P.target_mask(targets)
    except ValueError as e:
        raise _Bad(str(e)) from None
    return P.Subscribe(rid, rate, mask)


def _viewport(obj: Mapping[str, Any], rid: int) -> P.SetViewport:
    width, height, fovy = obj.get("width"), obj.get("height"), obj.get("fovy_deg")
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in (width, height)):
        raise _Bad(f"width and height must be integers (pixels), got {width!r}, {height!r}")
    if not _number(fovy):
        raise _Bad(f"fovy_deg must be a number of degrees, got {fovy!r}")
    eye = None
    eye_obj = obj.get("eye")
    if eye_obj is not None:
        if not isinstance(eye_obj, dict):
            raise _Bad('eye must be {"t": [x, y, z], "q": [w, x, y, z]}')
        t = _floats(eye_obj.get("t"), 3)
        q = _floats(eye_obj.get("q"), 4)
        if t is None or q is None:
            raise _Bad('eye must be {"t": [x, y, z], "q": [w, x, y, z]}')
        eye = RigTForm((t[0], t[1], t[2]), Quat(q[0], q[1], q[2], q[3]))
    assert isinstance(fovy, (int, float)) and isinstance(width, int) and isinstance(height, int)
    problem = P.viewport_problem(width, height, float(fovy), eye)
    if problem is not None:
        raise _Bad(problem)
    return P.SetViewport(rid, width, height, float(fovy), None if eye is None else eye.normalized())


_NAMES_OF: Final[dict[type, str]] = {
    P.Reset: "reset",
    P.SelectTarget: "target",
    P.SetMode: "mode",
    P.SetViewport: "viewport",
    P.Subscribe: "subscribe",
}


def control_name(msg: P.ControlMessage | P.Subscribe) -> str:
    """The wire name of a control message ("reset", "mode", ...)."""
    return _NAMES_OF[type(msg)]


# ----- connection options (the /ws query string) ---------------------------------------
@dataclass(frozen=True, slots=True)
class ConnectOptions:
    max_rate_hz: int = 0
    fmt: Format = "json"
    target_mask: int = 0
    token: str | None = None


def parse_query(query: str) -> ConnectOptions:
    """`max_rate_hz=60&format=binary&targets=0,1&token=...` -> options. Raises ValueError."""
    try:
        qs = parse_qs(query, keep_blank_values=True, strict_parsing=False, max_num_fields=16)
    except ValueError as e:
        raise ValueError(f"bad query string: {e}") from None
    known = {"max_rate_hz", "format", "targets", "token"}
    unknown = sorted(set(qs) - known)
    if unknown:
        raise ValueError(f"unknown query parameter(s) {', '.join(unknown)}; known: {sorted(known)}")

    def one(name: str) -> str | None:
        v = qs.get(name)
        if v is None:
            return None
        if len(v) != 1:
            raise ValueError(f"{name} given {len(v)} times")
        return v[0]

    rate_s = one("max_rate_hz")
    rate = 0
    if rate_s is not None:
        if not (rate_s.isascii() and rate_s.isdigit()) or not 0 <= int(rate_s) <= MAX_WEB_RATE_HZ:
            raise ValueError(
                f"max_rate_hz must be an integer in 0..{MAX_WEB_RATE_HZ}, got {rate_s!r}"
            )
        rate = int(rate_s)
    fmt = one("format") or "json"
    if fmt not in ("json", "binary"):
        raise ValueError(f"format must be json or binary, got {fmt!r}")
    mask = 0
    targets_s = one("targets")
    if targets_s:
        try:
            mask = P.target_mask([int(t) for t in targets_s.split(",")])
        except ValueError:
            raise ValueError(
                f"targets must be comma-separated target numbers 0..63, got {targets_s!r}"
            ) from None
    return ConnectOptions(rate, "binary" if fmt == "binary" else "json", mask, one("token"))


def finite_state(state: Mapping[str, Any]) -> bool:
    """True when every float in `state` (nested) is finite: JSON cannot carry the others."""

    def ok(v: object) -> bool:
        if isinstance(v, float):
            return math.isfinite(v)
        if isinstance(v, (list, tuple)):
            return all(ok(x) for x in v)
        if isinstance(v, dict):
            return all(ok(x) for x in v.values())
        return True

    return ok(dict(state))
