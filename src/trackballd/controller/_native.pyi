# Types of controller/_native.c (the batch path's loops and new_pose in C); see batch.py, pose.py.
from collections.abc import Sequence
from typing import Any

VERSION: int

def walk(
    lens: memoryview,
    cxs: memoryview,
    cys: memoryview,
    i0: int,
    i1: int,
    sx: float,
    sy: float,
    r2: float,
    rad: float,
    ux: float,
    uy: float,
    bx: int,
    by: int,
    omx: float,
    omy: float,
    ox0: float,
    oy0: float,
    segs: list[float],
    rims: list[float],
    /,
) -> tuple[float, float, int, int]: ...
def commit(
    rims: Sequence[float],
    b: Sequence[float],
    m9: Sequence[float],
    radius: float,
    hyper: bool,
    trackball: bool,
    eye: bool,
    /,
) -> tuple[list[float], tuple[float, float, float, float], tuple[float, ...]]: ...
def rotations(
    q: object,
    cx: object,
    cy: object,
    moving: object,
    segs: object,
    bl: object,
    jobs: object,
    hyper: bool,
    trackball: bool,
    eye: bool,
    r2: float,
    inv_r: float,
    sx: float,
    sy: float,
    m0: Sequence[float],
    /,
) -> None: ...
def setup_pose(pose: type, /) -> None: ...
def new_pose(seq: int, t_ns: int, device_id: str, target: int, rbt: Any, /) -> Any: ...
