"""Recording a pipeline's run so that a replay reproduces it bit for bit.

What a replay needs, and where it is kept:
- the `PipelineConfig` the pipeline was built with: the header's
  `meta.pipeline_config` (`configjson`);
- every reading, in the order the pipeline was fed (the records);
- every control change, in order with the readings (`ControlRecord`s, whose
  `args` are what `apply_control` needs to redo them);
- the poses, so a replay can be checked against them (`trackballd replay --check`).

`RecordingPipeline` wraps a `Pipeline` and records every call; the daemon can
use it in place of the pipeline, or record by hand with `Recorder` and the
`*_control` helpers, which build exactly the records `apply_control` redoes.
"""

from __future__ import annotations

import logging
import os
import stat
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from .. import __version__
from ..controller import Pipeline, PipelineConfig, Pose, Viewport
from ..devices.formats.logfile import (
    DEFAULT_FLUSH_INTERVAL_NS,
    ControlRecord,
    LogWriter,
    PoseRecord,
)
from ..devices.readings import DeviceInfo, Reading
from ..errors import RecordingError
from ..geometry import Quat, RigTForm
from .configjson import pipeline_config_from_json, pipeline_config_to_json

log = logging.getLogger(__name__)


def recording_path(
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    now: Callable[[], float] = time.time,
) -> str:
    """The file a recording goes to: `%Y%m%d-%H%M%S` (strftime) placeholders filled in
    with the local time, so that every run (a systemd restart too) gets its own file.

    An existing non-empty regular file is refused (`RecordingError`) unless
    `overwrite`: a recording is work that a restart must not wipe.
    """
    p = os.fspath(path)
    if "%" in p:
        p = time.strftime(p, time.localtime(now()))
    if not overwrite:
        try:
            st = os.stat(p)
        except OSError:
            return p  # missing (or unreachable: opening it says why)
        if stat.S_ISREG(st.st_mode) and st.st_size > 0:
            raise RecordingError(
                f"recording {p} already exists ({st.st_size} bytes); not overwriting it. "
                "Choose another file, put a date in the name (%Y%m%d-%H%M%S), "
                "or pass --overwrite"
            )
    return p


def device_meta(info: DeviceInfo) -> dict[str, Any]:
    d: dict[str, Any] = {
        "id": info.device_id,
        "url": info.url,
        "name": info.name,
        "kind": info.kind,
    }
    if info.vid or info.pid:
        d["vid"], d["pid"] = info.vid, info.pid
    return d


def record_meta(
    config: PipelineConfig,
    devices: Sequence[DeviceInfo | dict[str, Any]] = (),
    *,
    producer: str = "trackballd record",
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The header `meta` of a log: enough to replay it exactly."""
    meta: dict[str, Any] = {
        "producer": producer,
        "trackballd": __version__,
        "devices": [device_meta(d) if isinstance(d, DeviceInfo) else dict(d) for d in devices],
        "pipeline_config": pipeline_config_to_json(config),
    }
    if extra:
        meta.update(extra)
    return meta


def pose_record(p: Pose) -> PoseRecord:
    t, q = p.rbt
    return PoseRecord(p.seq, p.t_ns, p.device_id, p.target, t, (q[0], q[1], q[2], q[3]))


def _rbt_json(r: RigTForm) -> dict[str, list[float]]:
    return {"t": [float(c) for c in r.t], "q": [float(c) for c in r.r]}


def _rbt(d: Any) -> RigTForm:
    return RigTForm(tuple(d["t"]), Quat(*d["q"]))


# ----- control records: what the daemon does, and how a replay redoes it ----------------


def reset_control(t_ns: int) -> ControlRecord:
    return ControlRecord(t_ns, "reset")


def target_control(t_ns: int, target: int) -> ControlRecord:
    return ControlRecord(t_ns, "target", {"target": target})


def mode_control(t_ns: int, mode: str, device_id: str | None = None) -> ControlRecord:
    args: dict[str, Any] = {"mode": mode}
    if device_id is not None:
        args["device"] = device_id
    return ControlRecord(t_ns, "mode", args)


def viewport_control(t_ns: int, vp: Viewport, eye: RigTForm | None = None) -> ControlRecord:
    """`set_viewport(vp)`, then `set_eye(eye)` when given (the stream protocol's SetViewport)."""
    args: dict[str, Any] = {
        "width": vp.width,
        "height": vp.height,
        "fovy": vp.fovy_deg,
        "z_near": vp.z_near,
        "z_far": vp.z_far,
    }
    if eye is not None:
        args["eye_t"] = [float(c) for c in eye.t]
        args["eye_q"] = [float(c) for c in eye.r]
    return ControlRecord(t_ns, "viewport", args)


def nav_control(
    t_ns: int,
    action: str,
    view: str | None = None,
    pivot: tuple[float, float, float] | None = None,
) -> ControlRecord:
    """`Pipeline.navigate(action, view=, pivot=, t_ns=)` (the stream protocol's NAVIGATE)."""
    args: dict[str, Any] = {"action": action}
    if view is not None:
        args["view"] = view
    if pivot is not None:
        args["pivot"] = [float(c) for c in pivot]
    return ControlRecord(t_ns, "nav", args)


def eye_control(t_ns: int, eye: RigTForm) -> ControlRecord:
    return ControlRecord(
        t_ns, "eye", {"eye_t": [float(c) for c in eye.t], "eye_q": [float(c) for c in eye.r]}
    )


def config_control(
    t_ns: int,
    config: PipelineConfig,
    *,
    eye: RigTForm | None = None,
    objects: Sequence[RigTForm] | None = None,
    target: int | None = None,
) -> ControlRecord:
    """A reload: the pipeline is replaced by `Pipeline(config)`; then, if given, its
    manipulator is reset to the carried-over `eye` and `objects` and `target` is selected
    (what the daemon's SIGHUP handler does)."""
    args: dict[str, Any] = {"pipeline_config": pipeline_config_to_json(config)}
    if eye is not None and objects is not None:
        args["eye"] = _rbt_json(eye)
        args["objects"] = [_rbt_json(o) for o in objects]
    if target is not None:
        args["target"] = target
    return ControlRecord(t_ns, "config", args)


def apply_control(
    pipeline: Pipeline, rec: ControlRecord, path: str | None = None
) -> tuple[Pipeline, list[Pose]]:
    """Redo a recorded control change. Returns the pipeline (a new one after `config`) and
    the poses the change emitted. Raises ValueError (bad arguments) like the live call."""
    a = rec.args
    op = rec.op
    if op == "reset":
        return pipeline, pipeline.reset()
    if op == "target":
        pipeline.select_target(a["target"])
        return pipeline, []
    if op == "mode":
        pipeline.set_mode(a["mode"], a.get("device"))
        return pipeline, []
    if op == "viewport":
        cur = pipeline.config.viewport
        vp = Viewport(
            a["width"],
            a["height"],
            a["fovy"] if "fovy" in a else a["fovy_deg"],
            a.get("z_near", cur.z_near),
            a.get("z_far", cur.z_far),
        )
        pipeline.set_viewport(vp)
        if "eye_t" in a:
            return pipeline, pipeline.set_eye(RigTForm(tuple(a["eye_t"]), Quat(*a["eye_q"])))
        return pipeline, []
    if op == "eye":
        return pipeline, pipeline.set_eye(RigTForm(tuple(a["eye_t"]), Quat(*a["eye_q"])))
    if op == "nav":
        pv = a.get("pivot")
        pivot = None if pv is None else (float(pv[0]), float(pv[1]), float(pv[2]))
        return pipeline, pipeline.navigate(
            a["action"], view=a.get("view"), pivot=pivot, t_ns=rec.t_ns
        )
    if op == "config":
        new = Pipeline(pipeline_config_from_json(a["pipeline_config"], path))
        if "eye" in a and "objects" in a:
            new.manipulator.reset(eye=_rbt(a["eye"]), objects=[_rbt(o) for o in a["objects"]])
        if "target" in a:
            new.select_target(a["target"])
        return new, []
    raise ValueError(f"unknown control op {op!r}")


# ----- the recorder ---------------------------------------------------------------------


class Recorder:
    """Writes one pipeline's readings, controls and poses to a trackballd log.

    Never raises on a write failure (disk full, ...): the error is logged once,
    `failed` says why, and later records are counted in `dropped`, so the
    caller's streaming goes on. `autoflush` (default) runs a thread that
    flushes an idle recording, so `kill -9` loses at most `flush_interval_ns`.
    Opening the file can raise `RecordingError`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        config: PipelineConfig,
        *,
        devices: Sequence[DeviceInfo | dict[str, Any]] = (),
        producer: str = "trackballd record",
        extra_meta: dict[str, Any] | None = None,
        compact: bool = True,
        flush_interval_ns: int = DEFAULT_FLUSH_INTERVAL_NS,
        clock: Callable[[], int] = time.monotonic_ns,
        autoflush: bool = True,
    ) -> None:
        self.clock = clock
        self.writer = LogWriter(
            path,
            record_meta(config, devices, producer=producer, extra=extra_meta),
            flush_interval_ns=flush_interval_ns,
            clock=clock,
            compact=compact,
            autoflush=autoflush,
        )
        self.failed: str | None = None

    @property
    def path(self) -> str:
        return str(self.writer.path)

    @property
    def written(self) -> int:
        return self.writer.written

    @property
    def dropped(self) -> int:
        return self.writer.dropped

    def _guard(self, fn: Callable[[], None]) -> None:
        if self.failed is not None:
            self.writer.dropped += 1
            return
        try:
            fn()
        except RecordingError as e:
            self.failed = str(e)
            log.error("%s; going on without recording", e)

    def reading(self, r: Reading) -> None:
        self._guard(lambda: self.writer.append(r))

    def readings(self, rs: Iterable[Reading]) -> None:
        self._guard(lambda: self.writer.extend(rs))

    def poses(self, poses: Iterable[Pose]) -> None:
        self._guard(lambda: self.writer.extend(map(pose_record, poses)))

    def control(self, rec: ControlRecord) -> None:
        self._guard(lambda: self.writer.append(rec))

    def maybe_flush(self) -> None:
        self._guard(self.writer.maybe_flush)

    def flush(self) -> None:
        self._guard(self.writer.flush)

    def close(self) -> None:
        self._guard(self.writer.close)
        if not self.writer.closed:
            self.writer.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RecordingPipeline:
    """A `Pipeline` whose every input, control change and output is recorded.

    Same calls as `Pipeline` (the others are passed through); the records are
    written before the call's poses are returned, in call order. `reload`
    replaces the pipeline as the daemon's SIGHUP does, and records it.
    """

    def __init__(self, pipeline: Pipeline, recorder: Recorder) -> None:
        self.pipeline = pipeline
        self.recorder = recorder

    def __getattr__(self, name: str) -> Any:
        return getattr(self.pipeline, name)

    def _now(self) -> int:
        return self.recorder.clock()

    def feed(self, reading: Reading) -> list[Pose]:
        self.recorder.reading(reading)
        poses = self.pipeline.feed(reading)
        if poses:
            self.recorder.poses(poses)
        return poses

    def reset(self) -> list[Pose]:
        poses = self.pipeline.reset()
        self.recorder.control(reset_control(self._now()))
        self.recorder.poses(poses)
        return poses

    def select_target(self, target: int) -> None:
        self.pipeline.select_target(target)
        self.recorder.control(target_control(self._now(), target))

    def set_mode(self, mode: Any, device_id: str | None = None) -> None:
        self.pipeline.set_mode(mode, device_id)
        self.recorder.control(mode_control(self._now(), mode, device_id))

    def set_viewport(self, viewport: Viewport, eye: RigTForm | None = None) -> list[Pose]:
        self.pipeline.set_viewport(viewport)
        poses = self.pipeline.set_eye(eye) if eye is not None else []
        self.recorder.control(viewport_control(self._now(), viewport, eye))
        self.recorder.poses(poses)
        return poses

    def set_eye(self, eye: RigTForm) -> list[Pose]:
        poses = self.pipeline.set_eye(eye)
        self.recorder.control(eye_control(self._now(), eye))
        self.recorder.poses(poses)
        return poses

    def reload(self, config: PipelineConfig, *, carry_poses: bool = True) -> Pipeline:
        """Replace the pipeline by `Pipeline(config)`; with `carry_poses` (and the same number
        of objects) the current poses and target carry over, as on the daemon's SIGHUP."""
        old = self.pipeline
        new = Pipeline(config)
        eye: RigTForm | None = None
        objects: list[RigTForm] | None = None
        target: int | None = None
        n = len(new.config.objects)
        if carry_poses and n == len(old.config.objects):
            poses = old.poses()
            eye, objects = poses[0], [poses[i] for i in range(1, n + 1)]
            new.manipulator.reset(eye=eye, objects=objects)
            if old.target <= n:
                target = old.target
                new.select_target(target)
        self.pipeline = new
        self.recorder.control(
            config_control(self._now(), config, eye=eye, objects=objects, target=target)
        )
        return new


__all__ = [
    "Recorder",
    "RecordingPipeline",
    "apply_control",
    "config_control",
    "device_meta",
    "eye_control",
    "mode_control",
    "pose_record",
    "record_meta",
    "recording_path",
    "reset_control",
    "target_control",
    "viewport_control",
]
