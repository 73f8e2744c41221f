"""The trackballd log: a versioned, self-describing JSON Lines file of decoded readings,
control changes and output poses. Sans-I/O: encode/decode lines; `LogWriter` and
`iter_log` add the file handling. docs/recording.md documents the format.

Why JSON Lines: a crash (even `kill -9`) leaves every complete line readable, a
reader can resynchronise on the next newline after a bad line, users can grep
and attach it to a bug report, and Python's float repr round-trips float64 bit
for bit, which the replay guarantee needs. Line 1 is the header:

    {"format": "trackballd-log", "version": 1, "created_ns": ..., "meta": {...}}

Every other line is one record, its kind in "k":

    {"k": "rel", "t": t_ns, "s": seq, "d": device, "dx", "dy", "w": wheel, "hw": hwheel, "b"}
    {"k": "abs", "t", "s", "d", "x", "y", "x0", "x1", "y0", "y1", "p": pressure, "touch": bool, "b"}
    {"k": "6dof", "t", "s", "d", "v": [tx, ty, tz, rx, ry, rz], "b"}
    {"k": "touch", "t", "s", "d", "c": [[slot, tracking_id, x, y, pressure], ...],
                   "x0", "x1", "y0", "y1", "b"}   (a multitouch surface's fingers)
    {"k": "status", "t", "s", "d", "status": "connected" | "stale" | "lost", "detail": str}
    {"k": "tick", "t", "s"}   (the daemon's clock while something moves on its own)
    {"k": "ctl", "t", "op": "reset" | "target" | "mode" | "viewport" | "eye" | "config"
                        | "nav", ...}
    {"k": "pose", "t", "s", "d", "target": int, "p": [x, y, z], "q": [w, x, y, z]}

or a block of many records of one device (the compact form `LogWriter` writes
by default; one JSON object per reading costs ~5 us to parse, which caps an
offline replay at ~0.2 M readings/s, a block costs that per flush):

    {"k": "rels", "d": device, "n": N, "z": base64(zlib(N x 7 little-endian int64))}
        columns t_ns, seq, dx, dy, wheel, hwheel, buttons; t_ns and seq as
        differences from the previous row (the first row absolute)
    {"k": "poses", "d": device, "n": N, "z": base64(zlib(N x 80 bytes))}
        per pose little-endian int64 seq, t_ns, target, float64 t[3], q[4]

A block holds consecutive readings of one device: any other input record (a
control, another device's reading, a status) ends it, so the order of inputs
is kept exactly. Poses are outputs; a pose block follows the readings that
produced its poses.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import io
import json
import logging
import os
import re
import threading
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, BinaryIO, TextIO

import numpy as np
from numpy.typing import NDArray

from ...errors import LogFormatError, RecordingError
from ..readings import (
    AbsolutePosition,
    Contact,
    Contacts,
    DeviceStatus,
    MultiAxis,
    Reading,
    RelativeMotion,
    Status,
    Tick,
)

FORMAT = "trackballd-log"
VERSION = 1
SUPPORTED_VERSIONS = (1,)
DEFAULT_FLUSH_INTERVAL_NS = 50_000_000

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class ControlRecord:
    """A change of the pipeline's state that is not a reading (so replay can redo it).

    `args` per op (what the daemon writes; `trackballd.record.apply_control` redoes it):

        reset     {}
        target    {"target": int}
        mode      {"mode": "arcball" | "trackball" | "rolling", "device": str (optional)}
        viewport  {"width": int, "height": int, "fovy": float,
                   "z_near", "z_far" (optional), "eye_t": [3], "eye_q": [4] (optional)}
        eye       {"eye_t": [3], "eye_q": [4]}
        config    {"pipeline_config": {...}, "eye": pose, "objects": [pose...], "target": int}
                  (a reload: a new pipeline, current poses carried over; see docs)
        nav       {"action": "snap" | "pivot" | "stop_spin" | "undo" | "redo",
                   "view": str (snap), "pivot": [3] (pivot; absent: cleared)}
    """

    t_ns: int
    op: str
    args: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class PoseRecord:
    """An output pose as recorded (plain values: the devices layer does not know `Pose`)."""

    seq: int
    t_ns: int
    device_id: str
    target: int
    t: tuple[float, float, float]
    q: tuple[float, float, float, float]


REL_COLUMNS = ("t_ns", "seq", "dx", "dy", "wheel", "hwheel", "buttons")
POSE_DTYPE = np.dtype(
    [("seq", "<i8"), ("t_ns", "<i8"), ("target", "<i8"), ("t", "<f8", (3,)), ("q", "<f8", (4,))]
)


@dataclass(frozen=True, slots=True)
class RelBlock:
    """N relative readings of one device, kept as the block's decompressed bytes (N x 7
    little-endian int64, t_ns and seq as differences); `rows` unpacks them."""

    device_id: str
    raw: bytes

    def __len__(self) -> int:
        return len(self.raw) // 56

    @property
    def rows(self) -> NDArray[np.int64]:
        """(N, 7) int64, columns `REL_COLUMNS`."""
        return decode_rel_blocks([self.raw])

    def readings(self) -> list[RelativeMotion]:
        dev = self.device_id
        return [
            RelativeMotion(dx, dy, w, hw, b, t_ns=t, seq=s, device_id=dev)
            for t, s, dx, dy, w, hw, b in self.rows.tolist()
        ]


def decode_rel_blocks(raws: list[bytes]) -> NDArray[np.int64]:
    """The rows of consecutive `rels` blocks at once (one concatenation, one cumulative sum:
    per block, numpy's call overhead would cost more than the data)."""
    if len(raws) == 1:
        d = np.frombuffer(raws[0], dtype="<i8").reshape(-1, 7).astype(np.int64)
        np.cumsum(d[:, :2], axis=0, out=d[:, :2])
        return d
    lengths = np.fromiter((len(r) // 56 for r in raws), np.int64, len(raws))
    d = np.frombuffer(b"".join(raws), dtype="<i8").reshape(-1, 7).astype(np.int64)
    starts = np.zeros(len(raws), np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    c = np.cumsum(d[:, :2], axis=0)
    # each block's first row is absolute: subtract what the global sum had before it
    corr = c[starts] - d[starts, :2]
    d[:, :2] = c - np.repeat(corr, lengths, axis=0)
    return d


_JOIN = 32  # blocks joined at a time by decode_rel_columns (~90 KB at 50 readings a block)


def decode_rel_columns(
    raws: list[bytes], lengths: list[int] | None = None, out: NDArray[np.int64] | None = None
) -> NDArray[np.int64]:
    """`decode_rel_blocks`, transposed: (7, N), each column contiguous (what the batch path
    takes without a copy). `lengths`: each block's readings, if known (else from `raws`).
    `out`: the (7, N) int64 array to decode into (else a new one), returned.

    The blocks are joined and transposed into the columns `_JOIN` at a time: a small join
    stays in the cache and in malloc's heap, where joining a whole run (megabytes) took
    fresh pages from the kernel each time (page faults cost more than the copy). Then the
    delta decode in place: each block's first row (absolute) becomes its difference from
    the previous block's last row, so one cumulative sum over the whole run decodes every
    block (int64 wraps modulo 2^64 both ways, so this is exact for any values)."""
    if lengths is None:
        lengths = [len(r) // 56 for r in raws]
    n = sum(lengths)
    if out is None:
        cols = np.empty((7, n), np.int64)
    elif out.shape != (7, n) or out.dtype != np.int64:
        raise ValueError(f"out is {out.dtype} {out.shape}, the blocks decode to int64 (7, {n})")
    else:
        cols = out
    pos = 0
    for i in range(0, len(raws), _JOIN):
        part = raws[i] if len(raws) == 1 else b"".join(raws[i : i + _JOIN])
        d = np.frombuffer(part, dtype="<i8").reshape(-1, 7)
        cols[:, pos : pos + len(d)] = d.T
        pos += len(d)
    if len(raws) > 1:
        starts = np.zeros(len(raws), np.int64)
        np.cumsum(lengths[:-1], out=starts[1:])
        # each block's last absolute t_ns and seq: the sum of its rows
        ends = np.add.reduceat(cols[:2], starts, axis=1)
        cols[:2, starts[1:]] -= ends[:, :-1]
    np.cumsum(cols[:2], axis=1, out=cols[:2])
    return cols


@dataclass(frozen=True, slots=True)
class PoseBlock:
    """N poses of one device, kept as the block's bytes; `data` is a `POSE_DTYPE` array."""

    device_id: str
    raw: bytes

    def __len__(self) -> int:
        return len(self.raw) // POSE_DTYPE.itemsize

    @property
    def data(self) -> NDArray[Any]:
        return np.frombuffer(self.raw, dtype=POSE_DTYPE)

    def records(self) -> list[PoseRecord]:
        dev = self.device_id
        d = self.data
        return [
            PoseRecord(s, tn, dev, tg, (t[0], t[1], t[2]), (q[0], q[1], q[2], q[3]))
            for s, tn, tg, t, q in zip(
                d["seq"].tolist(),
                d["t_ns"].tolist(),
                d["target"].tolist(),
                d["t"].tolist(),
                d["q"].tolist(),
                strict=True,
            )
        ]


Record = Reading | ControlRecord | PoseRecord
Block = RelBlock | PoseBlock

CONTROL_OPS = ("reset", "target", "mode", "viewport", "eye", "config", "nav")
RECORD_KINDS = ("rel", "abs", "6dof", "touch", "status", "tick", "ctl", "pose", "rels", "poses")
MAX_CONTACTS = 64  # fingers in one `touch` record (a PTP reports at most 10, evdev ~16 slots)


def header_line(meta: dict[str, Any] | None = None, created_ns: int | None = None) -> str:
    return (
        json.dumps(
            {
                "format": FORMAT,
                "version": VERSION,
                "created_ns": time.time_ns() if created_ns is None else created_ns,
                "meta": meta or {},
            },
            separators=(",", ":"),
            allow_nan=False,
        )
        + "\n"
    )


def encode(rec: Record) -> str:
    """One record as one JSON line (with its newline)."""
    d: dict[str, Any]
    if isinstance(rec, RelativeMotion):
        d = {
            "k": "rel",
            "t": rec.t_ns,
            "s": rec.seq,
            "d": rec.device_id,
            "dx": rec.dx,
            "dy": rec.dy,
        }
        if rec.wheel:
            d["w"] = rec.wheel
        if rec.hwheel:
            d["hw"] = rec.hwheel
        d["b"] = rec.buttons
    elif isinstance(rec, AbsolutePosition):
        d = {
            "k": "abs",
            "t": rec.t_ns,
            "s": rec.seq,
            "d": rec.device_id,
            "x": rec.x,
            "y": rec.y,
            "x0": rec.x_min,
            "x1": rec.x_max,
            "y0": rec.y_min,
            "y1": rec.y_max,
            "p": rec.pressure,
            "touch": rec.touching,
            "b": rec.buttons,
        }
    elif isinstance(rec, MultiAxis):
        d = {
            "k": "6dof",
            "t": rec.t_ns,
            "s": rec.seq,
            "d": rec.device_id,
            "v": [rec.tx, rec.ty, rec.tz, rec.rx, rec.ry, rec.rz],
            "b": rec.buttons,
        }
    elif isinstance(rec, Contacts):
        d = {
            "k": "touch",
            "t": rec.t_ns,
            "s": rec.seq,
            "d": rec.device_id,
            "c": [[c.slot, c.tracking_id, c.x, c.y, c.pressure] for c in rec.contacts],
            "x0": rec.x_min,
            "x1": rec.x_max,
            "y0": rec.y_min,
            "y1": rec.y_max,
            "b": rec.buttons,
        }
    elif isinstance(rec, DeviceStatus):
        d = {
            "k": "status",
            "t": rec.t_ns,
            "s": rec.seq,
            "d": rec.device_id,
            "status": rec.status.value,
            "detail": rec.detail,
        }
    elif isinstance(rec, Tick):
        d = {"k": "tick", "t": rec.t_ns, "s": rec.seq}
        if rec.device_id:
            d["d"] = rec.device_id
    elif isinstance(rec, ControlRecord):
        clash = {"k", "t", "op"} & set(rec.args)
        if clash:
            raise ValueError(f"control args may not use the record's own keys {sorted(clash)}")
        d = {"k": "ctl", "t": rec.t_ns, "op": rec.op, **rec.args}
    elif isinstance(rec, PoseRecord):
        d = {
            "k": "pose",
            "t": rec.t_ns,
            "s": rec.seq,
            "d": rec.device_id,
            "target": rec.target,
            "p": list(rec.t),
            "q": list(rec.q),
        }
    else:
        raise TypeError(f"cannot encode {type(rec).__name__}")
    return json.dumps(d, separators=(",", ":"), allow_nan=False) + "\n"


# ----- blocks ----------------------------------------------------------------------


def _pack(raw: bytes) -> str:
    return base64.b64encode(zlib.compress(raw, 1)).decode("ascii")


def _block_line(kind: str, device_id: str, n: int, raw: bytes) -> str:
    return (
        json.dumps({"k": kind, "d": device_id, "n": n, "z": _pack(raw)}, separators=(",", ":"))
        + "\n"
    )


def encode_rel_block(device_id: str, rows: NDArray[np.int64]) -> str:
    """One `rels` line for an (N, 7) int64 array of readings (columns `REL_COLUMNS`)."""
    a = np.array(rows, dtype="<i8", copy=True).reshape(-1, 7)
    # t_ns and seq grow steadily: their differences compress to almost nothing
    a[1:, :2] = a[1:, :2] - a[:-1, :2]
    return _block_line("rels", device_id, len(a), a.tobytes())


def encode_pose_block(device_id: str, data: NDArray[Any]) -> str:
    a = np.ascontiguousarray(data, dtype=POSE_DTYPE)
    return _block_line("poses", device_id, len(a), a.tobytes())


MAX_BLOCK = 1 << 20  # records in one block; a writer flushing every 50 ms makes hundreds


def _unpack(d: dict[str, Any], itemsize: int) -> tuple[str, int, bytes]:
    dev = _str(d, "d", "")
    n = d.get("n")
    if type(n) is not int or not 1 <= n <= MAX_BLOCK:
        raise ValueError(f"field 'n' must be an integer 1..{MAX_BLOCK}, got {n!r}")
    z = d.get("z")
    if not isinstance(z, str):
        raise ValueError("field 'z' must be a base64 string")
    size = n * itemsize
    try:
        # inflate at most one byte more than n records need: a small line that would
        # inflate to gigabytes (a zip bomb, or plain corruption) is refused cheaply
        dec = zlib.decompressobj()
        raw = dec.decompress(binascii.a2b_base64(z), size + 1)
        complete = dec.eof
    except (binascii.Error, zlib.error, ValueError) as e:
        raise ValueError(f"corrupt block data ({e})") from None
    if len(raw) > size or (len(raw) == size and not complete and dec.unconsumed_tail):
        raise ValueError(f"block says n={n} but holds more data than that")
    if len(raw) != size or not complete:
        raise ValueError(f"block says n={n} but holds {len(raw) / itemsize:g} records")
    return dev, n, raw


def _decode_block(d: dict[str, Any]) -> Block:
    if d["k"] == "rels":
        dev, _, raw = _unpack(d, 56)
        return RelBlock(dev, raw)
    dev, _, raw = _unpack(d, POSE_DTYPE.itemsize)
    return PoseBlock(dev, raw)


# A block line as `encode_*_block` writes it: parsed without json.loads (which costs more
# than decompressing the block); anything else goes the general way.
_BLOCK_LINE = re.compile(
    r'\{"k":"(rels|poses)","d":"([^"\\]*)","n":(\d+),"z":"([A-Za-z0-9+/=]*)"\}\n?'
)


def _fast_block(line: str) -> Block | None:
    m = _BLOCK_LINE.fullmatch(line)
    if m is None:
        return None
    kind, dev, n, z = m.groups()
    return _decode_block({"k": kind, "d": dev, "n": int(n), "z": z})


# ----- decoding ---------------------------------------------------------------------


def _int(d: dict[str, Any], key: str, default: int | None = None) -> int:
    v = d.get(key, default)
    if type(v) is not int:  # bool is not an int here
        raise ValueError(f"field {key!r} must be an integer, got {v!r}")
    return v


def _num(d: dict[str, Any], key: str, default: float | None = None) -> float:
    v = d.get(key, default)
    if type(v) not in (int, float):
        raise ValueError(f"field {key!r} must be a number, got {v!r}")
    return float(v)  # type: ignore[arg-type]


def _str(d: dict[str, Any], key: str, default: str | None = None) -> str:
    v = d.get(key, default)
    if not isinstance(v, str):
        raise ValueError(f"field {key!r} must be a string, got {v!r}")
    return v


def _floats(d: dict[str, Any], key: str, n: int) -> tuple[float, ...]:
    v = d.get(key)
    if not isinstance(v, list) or len(v) != n or any(type(c) not in (int, float) for c in v):
        raise ValueError(f"field {key!r} must be a list of {n} numbers, got {v!r}")
    return tuple(float(c) for c in v)


def _contacts(v: object) -> tuple[Contact, ...]:
    if not isinstance(v, list) or len(v) > MAX_CONTACTS:
        raise ValueError(f"field 'c' must be a list of at most {MAX_CONTACTS} contacts")
    out = []
    for i, c in enumerate(v):
        if (
            not isinstance(c, list)
            or len(c) != 5
            or any(type(n) is not int for n in c[:4])
            or type(c[4]) not in (int, float)
        ):
            raise ValueError(
                f"contact {i} must be [slot, tracking_id, x, y, pressure] "
                f"(four integers and a number), got {c!r}"
            )
        out.append(Contact(c[0], c[1], c[2], c[3], float(c[4])))
    return tuple(out)


def _check_control(op: str, args: dict[str, Any]) -> None:
    """The argument types each op needs, so a bad control line is named at read time."""
    if op == "target":
        _int(args, "target")
    elif op == "mode":
        _str(args, "mode")
        if "device" in args and args["device"] is not None:
            _str(args, "device")
    elif op == "viewport":
        _int(args, "width")
        _int(args, "height")
        if "fovy" not in args and "fovy_deg" not in args:
            raise ValueError("a viewport control needs 'fovy'")
        _num(args, "fovy" if "fovy" in args else "fovy_deg")
        for k in ("z_near", "z_far"):
            if k in args:
                _num(args, k)
        if ("eye_t" in args) != ("eye_q" in args):
            raise ValueError("'eye_t' and 'eye_q' go together")
        if "eye_t" in args:
            _floats(args, "eye_t", 3)
            _floats(args, "eye_q", 4)
    elif op == "eye":
        _floats(args, "eye_t", 3)
        _floats(args, "eye_q", 4)
    elif op == "nav":
        _str(args, "action")
        if "view" in args:
            _str(args, "view")
        if "pivot" in args:
            _floats(args, "pivot", 3)
    elif op == "config" and not isinstance(args.get("pipeline_config"), dict):
        raise ValueError("a config control needs a 'pipeline_config' object")


def decode_line(line: str) -> Record | Block:
    """Parse one record line, blocks left packed. Raises ValueError with the reason
    (callers add file and line)."""
    if line.startswith('{"k":"r') or line.startswith('{"k":"p'):
        blk = _fast_block(line)
        if blk is not None:
            return blk
    try:
        d = json.loads(line)
    except json.JSONDecodeError as e:
        # json's "Unterminated string starting at" already ends in "at"
        raise ValueError(
            f"not valid JSON ({e.msg.removesuffix(' at')} at column {e.colno})"
        ) from None
    except RecursionError:
        raise ValueError("not a record (nested too deeply)") from None
    if not isinstance(d, dict):
        raise ValueError("a record must be a JSON object")
    k = d.get("k")
    if k == "rel":
        return RelativeMotion(
            _int(d, "dx"),
            _int(d, "dy"),
            _int(d, "w", 0),
            _int(d, "hw", 0),
            _int(d, "b", 0),
            t_ns=_int(d, "t"),
            seq=_int(d, "s", 0),
            device_id=_str(d, "d", ""),
        )
    if k in ("rels", "poses"):
        return _decode_block(d)
    if k == "abs":
        return AbsolutePosition(
            _int(d, "x"),
            _int(d, "y"),
            _int(d, "x0"),
            _int(d, "x1"),
            _int(d, "y0"),
            _int(d, "y1"),
            _num(d, "p", 0.0),
            bool(d.get("touch", False)),
            _int(d, "b", 0),
            t_ns=_int(d, "t"),
            seq=_int(d, "s", 0),
            device_id=_str(d, "d", ""),
        )
    if k == "6dof":
        v = d.get("v")
        if not isinstance(v, list) or len(v) != 6 or any(type(c) is not int for c in v):
            raise ValueError(f"field 'v' must be a list of 6 integers, got {v!r}")
        tx, ty, tz, rx, ry, rz = v
        return MultiAxis(
            tx,
            ty,
            tz,
            rx,
            ry,
            rz,
            buttons=_int(d, "b", 0),
            t_ns=_int(d, "t"),
            seq=_int(d, "s", 0),
            device_id=_str(d, "d", ""),
        )
    if k == "touch":
        return Contacts(
            _contacts(d.get("c")),
            _int(d, "x0"),
            _int(d, "x1"),
            _int(d, "y0"),
            _int(d, "y1"),
            _int(d, "b", 0),
            t_ns=_int(d, "t"),
            seq=_int(d, "s", 0),
            device_id=_str(d, "d", ""),
        )
    if k == "status":
        st = _str(d, "status")
        try:
            status = Status(st)
        except ValueError:
            allowed = ", ".join(s.value for s in Status)
            raise ValueError(f"unknown status {st!r} (allowed: {allowed})") from None
        return DeviceStatus(
            status,
            _str(d, "detail", ""),
            t_ns=_int(d, "t"),
            seq=_int(d, "s", 0),
            device_id=_str(d, "d", ""),
        )
    if k == "tick":
        return Tick(t_ns=_int(d, "t"), seq=_int(d, "s", 0), device_id=_str(d, "d", ""))
    if k == "ctl":
        op = _str(d, "op")
        if op not in CONTROL_OPS:
            raise ValueError(f"unknown control op {op!r} (allowed: {', '.join(CONTROL_OPS)})")
        args = {key: val for key, val in d.items() if key not in ("k", "t", "op")}
        _check_control(op, args)
        return ControlRecord(_int(d, "t"), op, args)
    if k == "pose":
        p = _floats(d, "p", 3)
        q = _floats(d, "q", 4)
        return PoseRecord(
            _int(d, "s", 0),
            _int(d, "t"),
            _str(d, "d", ""),
            _int(d, "target"),
            (p[0], p[1], p[2]),
            (q[0], q[1], q[2], q[3]),
        )
    raise ValueError(f"unknown record kind {k!r} (allowed: {', '.join(RECORD_KINDS)})")


def decode(line: str) -> Record:
    """Parse one line holding a single record (a block line raises ValueError: use
    `decode_many` or `decode_line` for those)."""
    rec = decode_line(line)
    if isinstance(rec, RelBlock | PoseBlock):
        raise ValueError("a block line holds many records; use decode_many()")
    return rec


def decode_many(line: str) -> list[Record]:
    """The records of one line: one, or all of a block's."""
    rec = decode_line(line)
    if isinstance(rec, RelBlock):
        return list(rec.readings())
    if isinstance(rec, PoseBlock):
        return list(rec.records())
    return [rec]


def parse_header(line: str, path: str | None = None) -> dict[str, Any]:
    try:
        h = json.loads(line)
    except (json.JSONDecodeError, RecursionError):
        h = None
    if not isinstance(h, dict) or h.get("format") != FORMAT:
        raise LogFormatError(
            f'not a trackballd log (line 1 must be a header with "format": "{FORMAT}")', path, 1
        )
    v = h.get("version")
    if v not in SUPPORTED_VERSIONS:
        raise LogFormatError(
            f"unsupported log version {v!r}; this trackballd reads version(s) "
            f"{', '.join(map(str, SUPPORTED_VERSIONS))}",
            path,
            1,
        )
    meta = h.get("meta", {})
    if not isinstance(meta, dict):
        raise LogFormatError("header field 'meta' must be an object", path, 1)
    return h


@dataclass
class LogReadStats:
    records: int = 0
    skipped: list[tuple[int, str]] = field(default_factory=list)


def iter_log_lines(
    lines: Iterator[str] | Iterable[str] | io.TextIOBase | TextIO,
    path: str | None = None,
    *,
    skip_bad: bool = False,
    stats: LogReadStats | None = None,
) -> tuple[dict[str, Any], Iterator[tuple[int, Record | Block]]]:
    """Header and an iterator of (line number, record or packed block).

    A bad line raises `LogFormatError` naming the file and line; with
    `skip_bad` it is counted in `stats.skipped` (and logged) instead. A last
    line without its newline is reported as truncated.
    """
    it = iter(lines)
    first = next(it, None)
    if first is None:
        raise LogFormatError("empty file (no header line)", path, 1)
    header = parse_header(first, path)
    st = stats if stats is not None else LogReadStats()

    def records() -> Iterator[tuple[int, Record | Block]]:
        for n, line in enumerate(it, start=2):
            if not line.strip():
                continue
            rec = _decode_or_skip(line, n, path, skip_bad, st)
            if rec is not None:
                st.records += len(rec) if isinstance(rec, RelBlock | PoseBlock) else 1
                yield n, rec

    return header, records()


_BLOCK_LINE_BYTES = re.compile(
    rb'\{"k":"(rels|poses)","d":"([^"\\]*)","n":(\d+),"z":"([A-Za-z0-9+/=]*)"\}'
)
# 256 KB of lines at a time: their blocks (~4.5 MB inflated, handed out as one RelRun) come
# and go without malloc returning memory to the kernel and faulting it back in, which it
# did every run or two with 1 MB (~18 MB inflated): up to 25 k page faults an hour
_READ_CHUNK = 1 << 18
_REL_HEAD = b'{"k":"rels","d":"'
# A block whose base64 is at most this long is inflated in one `zlib.decompress` call (the
# cheapest), without a limit: deflate expands at most ~1032:1, so it makes at most ~12 MB
# even when it lies about n. Longer ones go through a decompressobj with the size+1 limit.
_ONE_SHOT_B64 = 1 << 14


@dataclass(frozen=True, slots=True)
class RelRun:
    """Consecutive `rels` blocks of one device, as `iter_log_file(runs=True)` hands them out
    (no object per block): each block's decompressed bytes and its number of readings."""

    device_id: str
    raws: list[bytes]
    lengths: list[int]
    n: int

    def __len__(self) -> int:
        return self.n


def iter_log_file(
    f: BinaryIO,
    path: str | None = None,
    *,
    skip_bad: bool = False,
    stats: LogReadStats | None = None,
    done: list[int] | None = None,
    runs: bool = False,
) -> tuple[dict[str, Any], Iterator[tuple[int, Record | Block | RelRun]]]:
    """`iter_log_lines` for a log opened in binary mode: the same records, blocks, line
    numbers and errors, read 256 KB at a time. A `rels` block line as `encode_rel_block`
    writes it is known by one `startswith` of the head of the last one (the same device
    and size), else cut apart with `bytes.find` (a regex walking the base64 costs more
    than inflating it); its base64 is decoded strictly and inflated in one call. Any other
    block line goes through a regex, and any other line, or a block that is not right in
    any way, through `decode_line` (UTF-8, bad bytes replaced, as the text reader does),
    which says what is wrong. `done[0]`: bytes read so far (for progress).

    `runs`: consecutive `rels` blocks of one device come as one `RelRun` (with the line of
    its first block) instead of one `RelBlock` each, at most a read chunk's worth; the
    offline replay's fast path."""
    st = stats if stats is not None else LogReadStats()
    tail = b""
    pending: list[bytes] = []
    unterminated = False  # pending is the file's last line, without its newline

    def more() -> bool:
        nonlocal tail, pending, unterminated
        chunk = f.read(_READ_CHUNK)
        if done is not None:
            done[0] += len(chunk)
        if not chunk:
            if not tail:
                return False
            pending, tail, unterminated = [tail], b"", True
            return True
        pending = (tail + chunk).split(b"\n")
        tail = pending.pop()
        return True

    while not pending:
        if not more():
            raise LogFormatError("empty file (no header line)", path, 1)
    header = parse_header(pending[0].decode("utf-8", "replace"), path)
    del pending[0]

    def records() -> Iterator[tuple[int, Record | Block | RelRun]]:
        match = _BLOCK_LINE_BYTES.fullmatch
        a2b = binascii.a2b_base64
        inflate = zlib.decompress
        decompressobj = zlib.decompressobj
        sizes = {b"rels": 56, b"poses": POSE_DTYPE.itemsize}
        devs: dict[bytes, str] = {}
        # b'{"k":"rels","d":"DEV","n":N,"z":"' of the last good rels line (its length hl),
        # its device, N, the bytes N readings take and the longest line inflated in one
        # call: the next line of that device and N is known by one startswith
        head, head_dev, hk, size, hl, hmax = b"\n", "", 0, 0, 0, 0  # (no line starts with \n)
        run_raws: list[bytes] = []
        run_lens: list[int] = []
        run_dev = ""
        run_line = 0
        run_n = 0
        n = 1

        def run() -> tuple[int, RelRun]:
            nonlocal run_raws, run_lens, run_n
            out = RelRun(run_dev, run_raws, run_lens, run_n)
            st.records += run_n
            run_raws, run_lens, run_n = [], [], 0
            return run_line, out

        while True:
            for raw in pending:
                n += 1
                fast = raw.startswith(head)
                if not fast and raw.startswith(_REL_HEAD):
                    i = raw.find(b'","n":', 17)
                    j = raw.find(b',"z":"', i + 6)
                    dv = raw[17:i]
                    cnt = raw[i + 6 : j]
                    if (
                        i > 0
                        and j > 0
                        and b'"' not in dv
                        and b"\\" not in dv
                        and cnt.isdigit()  # ASCII digits only, as \d+ on bytes
                        and 1 <= int(cnt) <= MAX_BLOCK
                    ):
                        d = devs.get(dv)
                        if d is None:
                            d = devs[dv] = dv.decode("utf-8", "replace")
                        head_dev = d
                        head, hl, hk = raw[: j + 6], j + 6, int(cnt)
                        size, hmax, fast = 56 * hk, hl + _ONE_SHOT_B64 + 2, True
                if fast and raw.endswith(b'"}') and len(raw) <= hmax:
                    # what `_BLOCK_LINE` and `_unpack` accept, or the slow path says why not:
                    # strict base64 (only its alphabet), then the whole stream inflated in
                    # one call (a truncated one raises; what follows its end is ignored, as
                    # a decompressobj's eof allows) to exactly N readings
                    try:
                        data = inflate(a2b(raw[hl:-2], strict_mode=True), 15, size)
                    except (ValueError, zlib.error):  # binascii.Error is a ValueError
                        data = b""
                    if len(data) == size:
                        if not runs:
                            st.records += hk
                            yield n, RelBlock(head_dev, data)
                            continue
                        if run_dev is not head_dev:
                            if run_n:
                                yield run()
                            run_dev, run_line = head_dev, n
                        elif not run_n:
                            run_line = n
                        run_raws.append(data)
                        run_lens.append(hk)
                        run_n += hk
                        continue
                m = match(raw)
                rec: Record | Block | None = None
                if m is not None:
                    kind, dv, cnt, z = m.groups()
                    k = int(cnt)
                    bsize = k * sizes[kind]
                    ok = False
                    if 1 <= k <= MAX_BLOCK:
                        # as _unpack (which names what is wrong when this fails)
                        dec = decompressobj()
                        try:
                            data = dec.decompress(a2b(z), bsize + 1)
                            ok = len(data) == bsize and dec.eof
                        except (binascii.Error, zlib.error, ValueError):
                            pass
                    if ok:
                        dev = devs.get(dv)
                        if dev is None:
                            dev = devs[dv] = dv.decode("utf-8", "replace")
                        assert data is not None
                        rec = RelBlock(dev, data) if kind == b"rels" else PoseBlock(dev, data)
                if rec is None:
                    line = raw.decode("utf-8", "replace")
                    if not line.strip():
                        continue
                    try:
                        rec = _decode_or_skip(
                            line if unterminated else line + "\n", n, path, skip_bad, st
                        )
                    except LogFormatError:
                        if run_n:
                            yield run()  # all before the bad line, as the text reader
                        raise
                    if rec is None:
                        continue
                if runs and type(rec) is RelBlock:
                    if rec.device_id != run_dev or not run_n:
                        if run_n:
                            yield run()
                        run_dev, run_line = rec.device_id, n
                    run_raws.append(rec.raw)
                    run_lens.append(len(rec))
                    run_n += len(rec)
                    continue
                if run_n:
                    yield run()
                st.records += len(rec) if isinstance(rec, RelBlock | PoseBlock) else 1
                yield n, rec
            pending.clear()
            if run_n:
                yield run()  # a run ends with its read chunk: progress and Ctrl-C move on
            if not more():
                return

    return header, records()


def _decode_or_skip(
    line: str, n: int, path: str | None, skip_bad: bool, st: LogReadStats
) -> Record | Block | None:
    """`decode_line`, its error raised as `LogFormatError` naming the line, or with
    `skip_bad` counted and logged (None)."""
    try:
        return decode_line(line)
    except ValueError as e:
        why = str(e)
        if not line.endswith("\n"):
            why = f"truncated last line ({why}); the recording was cut off"
        if not skip_bad:
            raise LogFormatError(why + "; --skip-bad replays the rest", path, n) from None
        st.skipped.append((n, why))
        log.warning("%s:%d: skipped: %s", path or "<log>", n, why)
        return None


def iter_log(
    lines: Iterator[str] | Iterable[str] | io.TextIOBase | TextIO,
    path: str | None = None,
    *,
    skip_bad: bool = False,
    stats: LogReadStats | None = None,
) -> tuple[dict[str, Any], Iterator[tuple[int, Record]]]:
    """Header and an iterator of (line number, record); blocks are expanded into their
    records (all with the block's line number). Errors as `iter_log_lines`."""
    header, recs = iter_log_lines(lines, path, skip_bad=skip_bad, stats=stats)

    def expanded() -> Iterator[tuple[int, Record]]:
        for n, rec in recs:
            if isinstance(rec, RelBlock):
                for r in rec.readings():
                    yield n, r
            elif isinstance(rec, PoseBlock):
                for p in rec.records():
                    yield n, p
            else:
                yield n, rec

    return header, expanded()


def is_trackballd_log(first_line: str) -> bool:
    try:
        h = json.loads(first_line)
    except (json.JSONDecodeError, ValueError, RecursionError):
        return False
    return isinstance(h, dict) and h.get("format") == FORMAT


# ----- writing ----------------------------------------------------------------------


class BufferedFileWriter:
    """Buffers items and writes them as complete lines, flushed at least every
    `flush_interval_ns`: a `kill -9` loses at most that much.

    Only complete lines reach the file, each flush in one `write()` (O_APPEND),
    so a killed process never leaves half a line behind. A flush happens on
    `append` once the interval has passed; for idle periods call
    `maybe_flush()` from a timer, or pass `autoflush=True` for a thread that
    does. Thread-safe. On a write error (e.g. ENOSPC) the writer closes
    itself and raises `RecordingError` once; later appends are dropped and
    counted. Subclasses render their buffered items to text in `_render`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        flush_interval_ns: int = DEFAULT_FLUSH_INTERVAL_NS,
        clock: Callable[[], int] = time.monotonic_ns,
        autoflush: bool = False,
    ) -> None:
        from pathlib import Path  # (here: reading a log needs none of it)

        self.path = Path(path)
        self.flush_interval_ns = flush_interval_ns
        self.clock = clock
        self._buf: list[Any] = []
        self._lock = threading.RLock()
        self._last_flush = clock()
        self.written = 0
        self.dropped = 0
        self.failed: str | None = None
        try:
            self._fd: int | None = os.open(
                self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644
            )
        except OSError as e:
            raise RecordingError(f"cannot open recording {self.path}: {e.strerror}") from None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if autoflush:
            self._thread = threading.Thread(
                target=self._autoflush, name=f"flush {self.path.name}", daemon=True
            )
            self._thread.start()

    def _render(self, items: list[Any]) -> str:
        return "".join(items)

    def _autoflush(self) -> None:
        period = max(0.001, self.flush_interval_ns / 2e9)
        while not self._stop.wait(period):
            try:
                self.maybe_flush()
            except RecordingError as e:
                log.error("%s", e)
                return

    def _write(self, data: bytes, n: int) -> None:
        """Caller holds the lock."""
        if self._fd is None:
            self.dropped += n
            return
        start: int | None = None
        try:
            view = memoryview(data)
            while view:
                k = os.write(self._fd, view)
                if start is None and k < len(view):
                    # a short write (a disk filling up): know where this flush began
                    start = os.fstat(self._fd).st_size - k
                view = view[k:]
        except OSError as e:
            self.failed = f"recording {self.path} stopped: {e.strerror}"
            self.dropped += n
            fd, self._fd = self._fd, None
            if start is not None:
                # the part of this flush that fit would end the file in half a line
                with contextlib.suppress(OSError):
                    os.ftruncate(fd, start)
            os.close(fd)
            raise RecordingError(self.failed) from None
        self.written += n

    def _append(self, item: Any) -> None:
        with self._lock:
            if self._fd is None:
                self.dropped += 1
                return
            self._buf.append(item)
            if self.clock() - self._last_flush >= self.flush_interval_ns:
                self.flush()

    def maybe_flush(self) -> None:
        with self._lock:
            if self._buf and self.clock() - self._last_flush >= self.flush_interval_ns:
                self.flush()

    def flush(self) -> None:
        with self._lock:
            self._last_flush = self.clock()
            if not self._buf:
                return
            items, self._buf = self._buf, []
            if self._fd is None:
                self.dropped += len(items)
                return
            self._write(self._render(items).encode(), len(items))

    @property
    def closed(self) -> bool:
        return self._fd is None

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(1.0)
        with self._lock:
            if self._fd is None:
                return
            try:
                self.flush()
            finally:
                if self._fd is not None:
                    os.close(self._fd)
                    self._fd = None

    def __enter__(self) -> BufferedFileWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def render_records(items: Iterable[Record], *, compact: bool = True) -> str:
    """Records as log lines; with `compact`, runs of one device's relative readings and
    of its poses become `rels` / `poses` blocks (see the module docstring)."""
    if not compact:
        return "".join(map(_encode_safe, items))
    out: list[str] = []
    rel: list[tuple[int, int, int, int, int, int, int]] = []
    rel_objs: list[RelativeMotion] = []
    rel_dev = ""
    poses: list[PoseRecord] = []
    pose_dev = ""

    def blocks() -> None:
        if rel:
            try:
                out.append(encode_rel_block(rel_dev, np.array(rel, dtype=np.int64)))
            except OverflowError:  # a value beyond int64 (never from hardware): plain lines
                out.extend(map(_encode_safe, rel_objs))
            rel.clear()
            rel_objs.clear()
        if poses:
            out.append(_pose_block(pose_dev, poses))
            poses.clear()

    for rec in items:
        tp = type(rec)
        if tp is RelativeMotion:
            r: RelativeMotion = rec  # type: ignore[assignment]
            if rel and r.device_id != rel_dev:
                blocks()
            rel_dev = r.device_id
            rel.append((r.t_ns, r.seq, r.dx, r.dy, r.wheel, r.hwheel, r.buttons))
            rel_objs.append(r)
        elif tp is PoseRecord:
            p: PoseRecord = rec  # type: ignore[assignment]
            if poses and p.device_id != pose_dev:
                blocks()
            pose_dev = p.device_id
            poses.append(p)
        else:
            blocks()
            out.append(_encode_safe(rec))
    blocks()
    return "".join(out)


def _pose_block(device_id: str, poses: list[PoseRecord]) -> str:
    a = np.empty(len(poses), dtype=POSE_DTYPE)
    try:
        a["seq"] = [p.seq for p in poses]
        a["t_ns"] = [p.t_ns for p in poses]
        a["target"] = [p.target for p in poses]
    except OverflowError:
        return "".join(map(_encode_safe, poses))
    a["t"] = [p.t for p in poses]
    a["q"] = [p.q for p in poses]
    return encode_pose_block(device_id, a)


def _encode_safe(rec: Record) -> str:
    try:
        return encode(rec)
    except ValueError as e:  # NaN or infinity: JSON has none; never worth a crash
        log.warning("not recorded (%s): %r", e, rec)
        return ""


class LogWriter(BufferedFileWriter):
    """Appends records to a trackballd log (see `BufferedFileWriter` for the flush policy).

    `compact` (default) packs runs of relative readings and poses into blocks
    when flushing; `compact=False` writes one JSON object per record.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        meta: dict[str, Any] | None = None,
        *,
        flush_interval_ns: int = DEFAULT_FLUSH_INTERVAL_NS,
        clock: Callable[[], int] = time.monotonic_ns,
        compact: bool = True,
        autoflush: bool = False,
    ) -> None:
        self.compact = compact
        super().__init__(path, flush_interval_ns=flush_interval_ns, clock=clock)
        try:
            with self._lock:
                self._write(header_line(meta).encode(), 0)
        except (TypeError, ValueError) as e:
            self.close()
            raise RecordingError(f"recording {self.path}: meta is not JSON ({e})") from None
        if autoflush:
            self._thread = threading.Thread(
                target=self._autoflush, name=f"flush {self.path.name}", daemon=True
            )
            self._thread.start()

    def _render(self, items: list[Any]) -> str:
        return render_records(items, compact=self.compact)

    def append(self, rec: Record) -> None:
        self._append(rec)

    def extend(self, recs: Iterable[Record]) -> None:
        with self._lock:
            for r in recs:
                self._append(r)

    def __enter__(self) -> LogWriter:
        return self
