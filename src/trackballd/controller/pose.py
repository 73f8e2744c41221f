"""The pipeline's output value."""

from __future__ import annotations

from dataclasses import dataclass

from ..geometry import RigTForm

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


def new_pose(seq: int, t_ns: int, device_id: str, target: int, rbt: RigTForm) -> Pose:
    """`Pose(seq, t_ns, device_id, target, rbt)`, built without the dataclass __init__."""
    p = _onew(Pose)
    _set_seq(p, seq)
    _set_t(p, t_ns)
    _set_dev(p, device_id)
    _set_target(p, target)
    _set_rbt(p, rbt)
    return p
