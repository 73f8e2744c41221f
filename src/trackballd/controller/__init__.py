"""Sphere mapping, arcball/trackball, manipulation and the deterministic pipeline.

The names below are imported on first use (`trackballd._lazy`): the stream's client needs
`Pose`, not the pipeline and its numpy batch path.
"""

from __future__ import annotations

from .. import _lazy

TYPE_CHECKING = False  # not typing's: see trackballd._lazy
if TYPE_CHECKING:
    from .batch import PoseBatch, RelativeBatch, prefix_products
    from .config import (
        MODES,
        ButtonMap,
        ConstraintAxis,
        MappingConfig,
        Mode,
        PipelineConfig,
        SphereMapping,
        TouchMode,
        Viewport,
    )
    from .manipulator import ACTIONS, Action, Manipulator, do_m_to_o_wrt_a, make_mixed_frame
    from .pipeline import Pipeline, drag_action
    from .pose import EYE_TARGET, Pose
    from .sixdof import shape_axes
    from .sphere import (
        arcball_quat,
        constrain_to_axis,
        screen_space_coord,
        screen_to_eye_scale,
        screen_to_sphere,
        trackball_quat,
    )

__getattr__, __dir__ = _lazy.exports(
    __name__,
    {
        "batch": "PoseBatch RelativeBatch prefix_products",
        "config": "MODES ButtonMap ConstraintAxis MappingConfig Mode PipelineConfig "
        "SphereMapping TouchMode Viewport",
        "manipulator": "ACTIONS Action Manipulator do_m_to_o_wrt_a make_mixed_frame",
        "pipeline": "Pipeline drag_action",
        "pose": "EYE_TARGET Pose",
        "sixdof": "shape_axes",
        "sphere": "arcball_quat constrain_to_axis screen_space_coord screen_to_eye_scale "
        "screen_to_sphere trackball_quat",
    },
)

__all__ = [
    "ACTIONS",
    "EYE_TARGET",
    "MODES",
    "Action",
    "ButtonMap",
    "ConstraintAxis",
    "Manipulator",
    "MappingConfig",
    "Mode",
    "Pipeline",
    "PipelineConfig",
    "Pose",
    "PoseBatch",
    "RelativeBatch",
    "SphereMapping",
    "TouchMode",
    "Viewport",
    "arcball_quat",
    "constrain_to_axis",
    "do_m_to_o_wrt_a",
    "drag_action",
    "make_mixed_frame",
    "prefix_products",
    "screen_space_coord",
    "screen_to_eye_scale",
    "screen_to_sphere",
    "shape_axes",
    "trackball_quat",
]
