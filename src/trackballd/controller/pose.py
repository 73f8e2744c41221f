"""The pipeline's output value."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..geometry import RigTForm
from ..native import load as load_native

EYE_TARGET = 0
"""Target id of the eye (camera); objects are numbered from 1."""


@dataclass(frozen=True, slots=True)
class Pose:
    """The pose of one target after one reading: `rbt` maps target to world (o = w O)."""

    seq: int
    t_ns: int
    device_id: str
    target: int
    rbt: RigTForm


_onew = object.__new__
# Pose is a frozen slotted dataclass; its generated __init__ costs ~3x the slot setters,
# and the per-reading budget (the pipeline, the stream client's decoder) is a few us.
_set_seq = Pose.__dict__["seq"].__set__
_set_t = Pose.__dict__["t_ns"].__set__
_set_dev = Pose.__dict__["device_id"].__set__
_set_target = Pose.__dict__["target"].__set__
_set_rbt = Pose.__dict__["rbt"].__set__


def py_new_pose(seq: int, t_ns: int, device_id: str, target: int, rbt: RigTForm) -> Pose:
    """`Pose(seq, t_ns, device_id, target, rbt)`, built without the dataclass __init__:
    `new_pose`'s Python (the fallback, and the C's oracle)."""
    p = _onew(Pose)
    _set_seq(p, seq)
    _set_t(p, t_ns)
    _set_dev(p, device_id)
    _set_target(p, target)
    _set_rbt(p, rbt)
    return p


def _load_new_pose() -> Callable[[int, int, str, int, RigTForm], Pose]:
    """controller/_native.c's `new_pose` (the same object, its slots set directly), else
    the Python: at 1 kHz the Python's six calls were ~2 us of a pose's way to the stream
    with the caches cold (docs/performance.md, the live path's eighth round)."""
    nat = load_native("trackballd.controller._native", 3)
    if nat is None:
        return py_new_pose
    nat.setup_pose(Pose)
    return nat.new_pose


new_pose = _load_new_pose()
"""`Pose(seq, t_ns, device_id, target, rbt)`, built without the dataclass __init__."""
