"""The pose JSON line format: `tail --json`, `replay --out poses.jsonl`, the viewer's `render`.

One object per line, keys in this order:

    {"seq":12,"t_ns":1500000,"device":"sim://demo","target":1,"t":[0.0,0.0,0.0],"q":[1.0,0.0,0.0,0.0]}

`q` is scalar first (w, x, y, z). Floats are written with `repr` (shortest
round-trip form), so `pose_from_json(pose_to_json(p)) == p` bit for bit.
Readers ignore keys they do not know, so fields can be added later.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from ..controller import Pose
from ..errors import LogFormatError
from ..geometry import Quat, RigTForm


def pose_to_json(p: Pose) -> str:
    """One line (no newline). Raises ValueError for non-finite numbers (JSON has none)."""
    t, q = p.rbt
    return json.dumps(
        {
            "seq": p.seq,
            "t_ns": p.t_ns,
            "device": p.device_id,
            "target": p.target,
            "t": list(t),
            "q": list(q),
        },
        separators=(",", ":"),
        allow_nan=False,
        ensure_ascii=False,
    )


def status_to_json(device: str, status: str, detail: str, t_ns: int) -> str:
    """A device status change as `tail --json` prints it among the poses (no newline):

        {"event":"status","device":"sim://demo","status":"lost","detail":"...","t_ns":...}

    Pose readers skip these lines (they have "event" and no "seq")."""
    return json.dumps(
        {"event": "status", "device": device, "status": status, "detail": detail, "t_ns": t_ns},
        separators=(",", ":"),
        ensure_ascii=False,
    )


def state_to_json(
    target: int,
    n_targets: int,
    mode: str,
    pivot: tuple[float, float, float] | None,
    spin_rad_s: float,
    animating: bool,
    t_ns: int,
) -> str:
    """The daemon's navigation state as `tail --json` prints it when it changes (no newline):

        {"event":"state","target":1,"n_targets":3,"mode":"turntable","pivot":null,
         "spin_rad_s":0.0,"animating":false,"t_ns":...}

    Pose readers skip these lines too (they have "event" and no "seq")."""
    return json.dumps(
        {
            "event": "state",
            "target": target,
            "n_targets": n_targets,
            "mode": mode,
            "pivot": None if pivot is None else list(pivot),
            "spin_rad_s": spin_rad_s,
            "animating": animating,
            "t_ns": t_ns,
        },
        separators=(",", ":"),
        allow_nan=False,
    )


def _int(obj: dict[str, Any], key: str, lo: int | None = None) -> int:
    v = obj.get(key)
    if type(v) is not int:  # bool is an int subclass; reject it and floats alike
        raise ValueError(f"{key!r} must be an integer, got {v!r}")
    if lo is not None and v < lo:
        raise ValueError(f"{key!r} must be >= {lo}, got {v}")
    return v


def _floats(obj: dict[str, Any], key: str, n: int) -> list[float]:
    v = obj.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise ValueError(f"{key!r} must be a list of {n} numbers, got {v!r}")
    out = []
    for c in v:
        if type(c) not in (int, float) or not math.isfinite(c):
            raise ValueError(f"{key!r} must hold finite numbers, got {c!r}")
        out.append(float(c))
    return out


def pose_from_json(line: str, *, path: str | None = None, lineno: int | None = None) -> Pose:
    """Parse one line. Raises `LogFormatError` naming `path:lineno` and the bad key."""
    try:
        obj = json.loads(line)
        if not isinstance(obj, dict):
            raise ValueError(f"expected a JSON object, got {type(obj).__name__}")
        device = obj.get("device")
        if not isinstance(device, str):
            raise ValueError(f"'device' must be a string, got {device!r}")
        tx, ty, tz = _floats(obj, "t", 3)
        qw, qx, qy, qz = _floats(obj, "q", 4)
        return Pose(
            seq=_int(obj, "seq", 0),
            t_ns=_int(obj, "t_ns"),
            device_id=device,
            target=_int(obj, "target", 0),
            rbt=RigTForm((tx, ty, tz), Quat(qw, qx, qy, qz)),
        )
    except ValueError as e:  # json.JSONDecodeError is a ValueError
        raise LogFormatError(f"bad pose line: {e}", path, lineno) from None


def read_pose_lines(lines: Iterable[str], *, path: str | None = None) -> Iterator[Pose]:
    """Poses from JSON lines; blank lines and `tail --json`'s status lines are skipped."""
    for i, line in enumerate(lines, 1):
        if line.strip() and not line.startswith('{"event":'):
            yield pose_from_json(line, path=path, lineno=i)


def read_poses(path: str | Path) -> Iterator[Pose]:
    """Poses from a `.jsonl` file."""
    with open(path, encoding="utf-8") as f:
        yield from read_pose_lines(f, path=str(path))
