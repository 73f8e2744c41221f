"""Turning a recorded pose stream into frames at a fixed rate (pure; no GL).

A frame at time T shows, for every target, the newest pose with t_ns <= T:
the same latest-pose-wins rule the live window follows, so a replayed GIF
looks like what the window showed. Frames run from the first pose's time to
the last pose's, every 1/fps seconds: floor(duration * fps) + 1 frames.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..controller.pose import EYE_TARGET, Pose
from ..devices.formats.logfile import PoseRecord, is_trackballd_log, iter_log
from ..errors import LogFormatError, TrackballdError
from ..geometry import Quat, RigTForm


@dataclass(frozen=True, slots=True)
class Sample:
    index: int
    t_ns: int  # frame time
    poses: dict[int, RigTForm]
    last: Pose  # the newest pose at or before t_ns (the target being moved)


def frame_count(t_first_ns: int, t_last_ns: int, fps: float) -> int:
    if not (fps > 0.0 and math.isfinite(fps)):
        raise ValueError(f"fps must be a positive number, got {fps}")
    if t_last_ns < t_first_ns:
        raise ValueError("t_last_ns precedes t_first_ns")
    # A hair of slack so a 2.000 s log at 30 fps gives 61 frames, not 60.
    return math.floor((t_last_ns - t_first_ns) * fps / 1e9 + 1e-6) + 1


def frame_times(t_first_ns: int, t_last_ns: int, fps: float) -> list[int]:
    n = frame_count(t_first_ns, t_last_ns, fps)
    return [t_first_ns + round(k * 1e9 / fps) for k in range(n)]


def sample_poses(poses: Sequence[Pose], fps: float) -> Iterator[Sample]:
    """Sample-and-hold `poses` (any order; sorted by time here) at `fps`."""
    if not poses:
        raise TrackballdError("no poses to sample")
    ordered = sorted(poses, key=lambda p: p.t_ns)  # stable: equal stamps keep file order
    times = frame_times(ordered[0].t_ns, ordered[-1].t_ns, fps)
    state: dict[int, RigTForm] = {}
    i = 0
    last = ordered[0]
    for k, t in enumerate(times):
        while i < len(ordered) and ordered[i].t_ns <= t:
            last = ordered[i]
            state[last.target] = last.rbt
            i += 1
        yield Sample(k, t, dict(state), last)


def sphere_centre(sample: Sample) -> RigTForm:
    """Where the arcball sits in a replay: the object being moved, or the world origin
    while the eye is being moved (the course's world-sky frame)."""
    if sample.last.target == EYE_TARGET:
        return RigTForm()
    return sample.poses.get(sample.last.target, RigTForm())


def read_poses(path: str | Path) -> list[Pose]:
    """Poses from a file: JSON lines in the stream's pose format (`trackballd tail --json`,
    `replay --out poses.jsonl`), or a trackballd log (its "pose" records).

    Blank lines and lines starting with '#' are skipped in JSON lines. A
    malformed line is a LogFormatError naming the file and its 1-based line.
    """
    from ..stream.jsonfmt import pose_from_json

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LogFormatError("no such file", path=str(p)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise LogFormatError(f"cannot read: {e}", path=str(p)) from e
    lines = text.splitlines(keepends=True)
    if lines and is_trackballd_log(lines[0]):
        return _poses_from_log(lines, str(p))
    poses: list[Pose] = []
    for lineno, line in enumerate(lines, start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        poses.append(pose_from_json(s, path=str(p), lineno=lineno))
    if not poses:
        raise LogFormatError("holds no poses", path=str(p))
    return poses


def _poses_from_log(lines: list[str], path: str) -> list[Pose]:
    _, records = iter_log(iter(lines), path)
    poses = [
        Pose(rec.seq, rec.t_ns, rec.device_id, rec.target, RigTForm(rec.t, Quat(*rec.q)))
        for _, rec in records
        if isinstance(rec, PoseRecord)
    ]
    if not poses:
        raise LogFormatError(
            "this trackballd log has no pose records (only readings); replay it to a pose "
            "file first: trackballd replay LOG --out poses.jsonl",
            path=path,
        )
    return poses
