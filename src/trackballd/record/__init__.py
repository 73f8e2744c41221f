"""Recording and replaying runs of the pipeline (above the controller; docs/recording.md).

- `configjson`: `PipelineConfig` <-> JSON, exactly (the log header's `meta.pipeline_config`).
- `recorder`: `Recorder` (readings + controls + poses to a log), `RecordingPipeline`
  (a `Pipeline` that records every call), the control-record helpers and `apply_control`.
- `capture`: `Capture` (`trackballd record`), raw hid-recorder / serialrec writers, `RawTap`.
- `replayer`: `Replayer` (offline through the batch path, or paced), pose sinks, `compare_poses`.

The formats themselves and the `replay://` device source live in `trackballd.devices`
(`logfile`, `hidrecorder`, `serialrec`, `replay`), below the controller.

The names below are imported on first use (`trackballd._lazy`): the offline replay
(`replayer`) needs `configjson`, not the recorder's writers.
"""

from __future__ import annotations

from .. import _lazy

TYPE_CHECKING = False  # not typing's: see trackballd._lazy
if TYPE_CHECKING:
    from .configjson import pipeline_config_from_json, pipeline_config_to_json
    from .recorder import (
        Recorder,
        RecordingPipeline,
        apply_control,
        config_control,
        eye_control,
        mode_control,
        pose_record,
        record_meta,
        reset_control,
        target_control,
        viewport_control,
    )

__getattr__, __dir__ = _lazy.exports(
    __name__,
    {
        "configjson": "pipeline_config_from_json pipeline_config_to_json",
        "recorder": "Recorder RecordingPipeline apply_control config_control eye_control "
        "mode_control pose_record record_meta reset_control target_control viewport_control",
    },
)

__all__ = [
    "Recorder",
    "RecordingPipeline",
    "apply_control",
    "config_control",
    "eye_control",
    "mode_control",
    "pipeline_config_from_json",
    "pipeline_config_to_json",
    "pose_record",
    "record_meta",
    "reset_control",
    "target_control",
    "viewport_control",
]
