"""Quaternions, rigid body transforms, interpolation and matrices (pure; numpy only).

Scalar path (per event, Python floats, no numpy): `Quat`, `RigTForm`, `slerp`,
`nlerp`, `blend`, `interpolate`. Shader matrices: `make_*`, `quat_to_matrix`,
`rigtform_to_matrix`, `normal_matrix`. Batch path (numpy arrays (..., 4) and
(..., 3), same semantics): `quat_*` and `rigtform_*` from `geometry.batch`.

The names are imported on first use (`trackballd._lazy`): `Quat` and `RigTForm` do not
load the batch and matrix modules.
"""

from __future__ import annotations

from .. import _lazy

TYPE_CHECKING = False  # not typing's: see trackballd._lazy
if TYPE_CHECKING:
    from .batch import (
        quat_apply,
        quat_as_xyzw,
        quat_conjugate,
        quat_cumprod,
        quat_from_xyzw,
        quat_inverse,
        quat_multiply,
        quat_nlerp,
        quat_norm,
        quat_normalize,
        quat_slerp,
        rigtform_apply,
        rigtform_apply_point,
        rigtform_cumprod,
        rigtform_interpolate,
        rigtform_inverse,
        rigtform_multiply,
        rigtform_stack,
        rigtform_unstack,
    )
    from .interp import blend, interpolate, nlerp, slerp
    from .matrices import (
        make_projection,
        make_scale,
        make_translation,
        normal_matrix,
        quat_to_matrix,
        rigtform_to_matrix,
    )
    from .quat import Quat, Vec3, approx_equal, rotation_distance
    from .rigtform import (
        RigTForm,
        linfact,
        make_x_rotation,
        make_y_rotation,
        make_z_rotation,
        transfact,
    )

__getattr__, __dir__ = _lazy.exports(
    __name__,
    {
        "batch": "quat_apply quat_as_xyzw quat_conjugate quat_cumprod quat_from_xyzw "
        "quat_inverse quat_multiply quat_nlerp quat_norm quat_normalize quat_slerp "
        "rigtform_apply rigtform_apply_point rigtform_cumprod rigtform_interpolate "
        "rigtform_inverse rigtform_multiply rigtform_stack rigtform_unstack",
        "interp": "blend interpolate nlerp slerp",
        "matrices": "make_projection make_scale make_translation normal_matrix quat_to_matrix "
        "rigtform_to_matrix",
        "quat": "Quat Vec3 approx_equal rotation_distance",
        "rigtform": "RigTForm linfact make_x_rotation make_y_rotation make_z_rotation transfact",
    },
)

__all__ = [
    "Quat",
    "RigTForm",
    "Vec3",
    "approx_equal",
    "blend",
    "interpolate",
    "linfact",
    "make_projection",
    "make_scale",
    "make_translation",
    "make_x_rotation",
    "make_y_rotation",
    "make_z_rotation",
    "nlerp",
    "normal_matrix",
    "quat_apply",
    "quat_as_xyzw",
    "quat_conjugate",
    "quat_cumprod",
    "quat_from_xyzw",
    "quat_inverse",
    "quat_multiply",
    "quat_nlerp",
    "quat_norm",
    "quat_normalize",
    "quat_slerp",
    "quat_to_matrix",
    "rigtform_apply",
    "rigtform_apply_point",
    "rigtform_cumprod",
    "rigtform_interpolate",
    "rigtform_inverse",
    "rigtform_multiply",
    "rigtform_stack",
    "rigtform_to_matrix",
    "rigtform_unstack",
    "rotation_distance",
    "slerp",
    "transfact",
]
