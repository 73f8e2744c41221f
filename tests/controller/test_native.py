"""controller/_native.c against the Python loops it stands in for, bit for bit: `walk`
against `batch._walk` on random chunks (the segments, the rim points, their types and the
anchor left), `commit` against `commit_chain`'s Python loop, the errors Python would
raise, and that the extension is built wherever a compiler and Python's headers are (so
the replay's speed does not silently fall back to Python in CI).

Whole drags through `feed_batch` against `feed` run with both in test_batch_rim.py."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trackballd.controller import EYE_TARGET, RelativeBatch, batch

from ..nativekit import skip_unless_buildable, without_native

NATIVE = batch._load_native()
needs_native = pytest.mark.skipif(
    NATIVE is None, reason="controller/_native.c is not built (no C compiler or Python.h)"
)


def bits(x: object) -> bytes:
    return np.asarray(x, np.float64).tobytes()


def test_built_where_a_compiler_is():
    skip_unless_buildable("the Python loops")
    assert NATIVE is not None, "pip install -e . should have built controller/_native.c"
    assert NATIVE.__file__.startswith(str(Path(batch.__file__).parent))
    from trackballd.controller import pose

    assert pose.new_pose is not pose.py_new_pose


def test_environment_forces_python():
    code = (
        "from trackballd.controller import batch, pose; "
        "print(batch._native is None and pose.new_pose is pose.py_new_pose)"
    )
    assert without_native(code) == "True"


def chunk(dx: list[int], dy: list[int], gain: float) -> batch._Run:
    n = len(dx)
    b = RelativeBatch("tb", np.arange(n) + 1, dx, dy, [0] * n, [1] * n)
    run = batch._Run(b, False, 0, n)
    run.lengths(gain)
    return run


def both_walks(
    run: batch._Run,
    i0: int,
    i1: int,
    gain: float,
    sx: float,
    sy: float,
    radius: float,
    ux: float,
    uy: float,
):
    lens = run.lengths(gain)
    r2 = radius * radius
    rad = radius - (1e-6 + 1e-11 * lens[i1] + 1e-12 * radius)
    bx, by = run.cxv[i0], run.cyv[i0]  # anchored at i0: the cursor there is u
    got = []
    for walk in (batch._walk, NATIVE.walk):
        segs: list[float] = [bx, by, ux, uy, 0, 0]
        rims: list[float] = []
        ret = walk(
            lens,
            run.cxv,
            run.cyv,
            i0,
            i1,
            sx,
            sy,
            r2,
            rad,
            ux,
            uy,
            bx,
            by,
            ux,
            uy,
            ux,
            uy,
            segs,
            rims,
        )
        got.append((segs, rims, ret))
    return got


counts = st.lists(st.integers(-40, 40), min_size=1, max_size=400)


@needs_native
@settings(max_examples=300, deadline=None)
@given(
    counts,
    st.data(),
    st.sampled_from([0.25, 1.0, 3.0, 9.0]),
    st.sampled_from([(1, 1), (1, -1), (-1, 1), (-1, -1)]),
    st.sampled_from([20.0, 120.0, 333.3]),
    st.floats(0.0, 0.999),
    st.floats(0.0, 2 * math.pi),
)
def test_walk_is_the_python_loop(dx, data, gain, signs, radius, frac, ang):
    dy = data.draw(st.lists(st.integers(-40, 40), min_size=len(dx), max_size=len(dx)))
    i0 = data.draw(st.integers(0, len(dx) - 1))
    i1 = data.draw(st.integers(i0, len(dx)))
    run = chunk(dx, dy, gain)
    ux, uy = frac * radius * math.cos(ang), frac * radius * math.sin(ang)
    (ps, pr, pret), (cs, cr, cret) = both_walks(
        run, i0, i1, gain, signs[0] * gain, signs[1] * gain, radius, ux, uy
    )
    assert bits(cr) == bits(pr)
    assert bits(cs) == bits(ps)
    assert [type(v) for v in cs] == [type(v) for v in ps]  # counts stay ints
    assert bits(cret) == bits(pret) and [type(v) for v in cret] == [type(v) for v in pret]


@needs_native
def test_walk_on_a_long_fast_spin():
    # thousands of crossings, some readings crossing several times, one chunk long
    rng = np.random.default_rng(5)
    n = 16_384
    ang = np.cumsum(rng.normal(0, 0.05, n))
    dx = np.rint(30 * np.cos(ang)).astype(np.int64).tolist()
    dy = np.rint(30 * np.sin(ang)).astype(np.int64).tolist()
    run = chunk(dx, dy, 9.0)
    (ps, pr, pret), (cs, cr, cret) = both_walks(run, 3, n, 9.0, 9.0, -9.0, 120.0, 1.5, -2.0)
    assert len(pr) > 2 * 5000
    assert bits(cr) == bits(pr) and bits(cs) == bits(ps) and bits(cret) == bits(pret)


@needs_native
def test_walk_rejects_what_it_cannot_read():
    run = chunk([1, 2, 3], [0, 0, 0], 1.0)
    lens = run.lengths(1.0)
    args = [
        lens,
        run.cxv,
        run.cyv,
        0,
        3,
        1.0,
        1.0,
        4.0,
        1.9,
        0.0,
        0.0,
        0,
        0,
        0.0,
        0.0,
        0.0,
        0.0,
        [0, 0, 0.0, 0.0, 0, 0],
        [],
    ]
    bad = list(args)
    bad[0] = np.zeros(4, np.float32)
    with pytest.raises(TypeError, match="float64"):
        NATIVE.walk(*bad)
    bad = list(args)
    bad[1] = np.zeros(4, np.int32)
    with pytest.raises(TypeError, match="int64"):
        NATIVE.walk(*bad)
    bad = list(args)
    bad[4] = 4  # past the chunk's last position
    with pytest.raises(IndexError):
        NATIVE.walk(*bad)
    with pytest.raises(TypeError, match="19 arguments"):
        NATIVE.walk(*args[:-1])


class _D:
    """What commit_chain reads of a drag."""

    def __init__(self, hyper: bool, mode: str, target: int, radius: float, b, m9) -> None:
        self.pv = None
        self.hyper, self.mode, self.target, self.radius = hyper, mode, target, radius
        self.b, self.m9 = b, m9


def both_commits(monkeypatch, rims, hyper, mode, target):
    from trackballd.controller.manipulator import _matrix
    from trackballd.geometry import Quat

    b = Quat.from_axis_angle((0.3, -1.0, 0.2), 0.7)
    m9 = _matrix(Quat.from_axis_angle((1.0, 0.5, 0.0), -0.4), -1.0)
    out = []
    for nat in (None, NATIVE):
        monkeypatch.setattr(batch, "_native", nat)
        d = _D(hyper, mode, target, 120.0, b, m9)
        try:
            out.append((batch.commit_chain(d, rims), d.b, d.m9, type(d.b), type(d.m9)))
        except ZeroDivisionError as e:
            out.append(type(e))
    return out


@needs_native
@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(-400, 400), min_size=0, max_size=80).map(lambda v: v[: len(v) // 2 * 2]),
    st.booleans(),
    st.sampled_from(["arcball", "trackball"]),
    st.sampled_from([1, EYE_TARGET]),
)
def test_commit_is_the_python_loop(rims, hyper, mode, target):
    # any points, not only rim points: the arithmetic is the same either way
    mp = pytest.MonkeyPatch()
    try:
        py, c = both_commits(mp, rims, hyper, mode, target)
    finally:
        mp.undo()
    if py is ZeroDivisionError:
        assert c is ZeroDivisionError
        return
    assert bits(c[0]) == bits(py[0])
    assert bits(c[1]) == bits(py[1]) and bits(c[2]) == bits(py[2])
    assert c[3:] == py[3:]


@needs_native
@pytest.mark.parametrize("hyper", [False, True])
def test_commit_at_the_centre_raises_as_python_does(monkeypatch, hyper):
    # a rim point at the centre is no direction: Python's division by zero, not a nan
    got = both_commits(monkeypatch, [50.0, 0.0, 0.0, 0.0], hyper, "arcball", 1)
    assert got[0] is got[1] or (got[0] == got[1])
    if not hyper:
        assert got == [ZeroDivisionError, ZeroDivisionError]


def spins(n: int, seed: int) -> RelativeBatch:
    """Fast spins with releases and wheel clicks between them: several free drags a chunk,
    feed's rows (the button edges) between their rows, readings that do not move."""
    rng = np.random.default_rng(seed)
    ang = np.cumsum(rng.normal(0, 0.08, n))
    dx = np.rint(14 * np.cos(ang)).astype(np.int64)
    dy = np.rint(14 * np.sin(ang)).astype(np.int64)
    dx[::9] = 0
    dy[::9] = 0
    bt = np.ones(n, np.int64)
    wh = np.zeros(n, np.int64)
    i = 0
    while i < n:
        i += int(rng.integers(20, 900))
        bt[i : i + 2] = 0
        wh[i + 5 : i + 6] = 1
    return RelativeBatch("tb", np.arange(n) * 1000 + 1, dx, dy, wh, bt)


@needs_native
@pytest.mark.parametrize("mode", ["arcball", "trackball"])
@pytest.mark.parametrize("mapping", ["clamp", "hyperbolic"])
@pytest.mark.parametrize("target", [1, EYE_TARGET])
def test_rotations_are_the_numpy_passes(monkeypatch, mode, mapping, target):
    from trackballd.controller import MappingConfig, Pipeline, PipelineConfig

    cfg = PipelineConfig(
        target=target,
        sphere_mapping=mapping,  # type: ignore[arg-type]
        mapping=MappingConfig(mode=mode, gain=2.5),  # type: ignore[arg-type]
    )
    b = spins(40_000, 3)  # more than two chunks
    got = []
    for nat in (None, NATIVE):
        monkeypatch.setattr(batch, "_native", nat)
        got.append(Pipeline(cfg).feed_batch(b))
    (py, c) = got
    assert len(c) == len(py) > 30_000
    assert bits(c.q) == bits(py.q) and bits(c.t) == bits(py.t)
    assert np.array_equal(c.t_ns, py.t_ns) and np.array_equal(c.target, py.target)


@needs_native
def test_rotations_reject_jobs_that_do_not_fit():
    q = np.zeros((8, 4))
    cx = np.arange(6, dtype=np.int64)
    moving = np.ones(5, np.bool_)
    segs = np.zeros(6)
    bl = np.array([1.0, 0.0, 0.0, 0.0])
    m0 = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)

    def call(job, qq=q, mv=moving):
        NATIVE.rotations(
            qq,
            cx,
            cx,
            mv,
            segs,
            bl,
            np.array([job], np.int64),
            False,
            False,
            False,
            100.0,
            0.1,
            1.0,
            1.0,
            m0,
        )

    call((0, 4, 0, 4, 1, 1))  # four moving readings, four rows: fine
    assert np.isfinite(q[:4]).all() and q[:4, 0].min() > 0 and not q[4:].any()
    with pytest.raises(ValueError, match="5 rows for 4"):
        call((0, 5, 0, 4, 1, 1))
    with pytest.raises(ValueError, match="more moving readings than rows"):
        call((0, 3, 0, 4, 1, 1))
    with pytest.raises(ValueError, match="out of range"):
        call((0, 9, 0, 4, 1, 1))  # past q's rows
    with pytest.raises(ValueError, match="out of range"):
        call((0, 4, 0, 4, 2, 1))  # more segments than given
    with pytest.raises((TypeError, ValueError), match=r"read-only|writable"):
        ro = np.zeros((8, 4))
        ro.flags.writeable = False
        call((0, 4, 0, 4, 1, 1), qq=ro)
    with pytest.raises(TypeError, match="bool"):
        call((0, 4, 0, 4, 1, 1), mv=np.ones(5, np.int8))


def test_load_takes_only_its_own_extensions():
    from trackballd.native import load

    with pytest.raises(ValueError, match="not one of"):
        load("os", 1)


@needs_native
def test_walk_counts_rim_points_already_in_the_list():
    # `segs` names how many rim points came before each segment: len(rims) >> 1, so a
    # list that arrives with points in it counts them too
    run = chunk([30] * 40, [7] * 40, 3.0)
    lens = run.lengths(3.0)
    got = []
    for walk in (batch._walk, NATIVE.walk):
        segs: list[float] = [0, 0, 0.0, 0.0, 0, 0]
        rims: list[float] = [1.0, 2.0, 3.0, 4.0]
        walk(lens, run.cxv, run.cyv, 0, 40, 3.0, 3.0, 100.0**2, 99.0, 0.0, 0.0, 0, 0,
             0.0, 0.0, 0.0, 0.0, segs, rims)  # fmt: skip
        got.append((segs, rims))
    assert bits(got[1][0]) == bits(got[0][0]) and bits(got[1][1]) == bits(got[0][1])
    assert got[0][0][11] == 2 + 1  # the first crossing's one rim point, after the two


# ----- new_pose ----------------------------------------------------------------------------


@needs_native
def test_new_pose_is_the_c_one_and_builds_the_pythons_pose():
    from trackballd.controller import pose as pose_mod
    from trackballd.geometry import RigTForm

    assert pose_mod.new_pose is not pose_mod.py_new_pose
    rbt = RigTForm()
    for args in ((1, 2, "dev", 3, rbt), (2**64 - 1, -(2**63), "", 0, rbt), (0, 0, "x", 7, None)):
        got, want = pose_mod.new_pose(*args), pose_mod.py_new_pose(*args)
        assert type(got) is type(want) is pose_mod.Pose
        assert got == want and hash(got) == hash(want)
        fields = ("seq", "t_ns", "device_id", "target", "rbt")
        # the very objects given
        assert all(getattr(got, f) is a for f, a in zip(fields, args, strict=True))
    with pytest.raises(Exception, match="cannot assign"):
        got.seq = 5  # frozen, as the dataclass's own
    with pytest.raises(TypeError, match="5 arguments"):
        pose_mod.new_pose(1, 2, "d", 3)


@needs_native
def test_new_pose_leaks_nothing():
    from trackballd.controller.pose import new_pose

    name, rbt = "a name of its own", (("t",), ("q",))
    for _ in range(1000):
        new_pose(1, 2, name, 3, rbt)
    refs = sys.getrefcount(name), sys.getrefcount(rbt)
    for _ in range(20_000):
        new_pose(1, 2, name, 3, rbt)
    assert (sys.getrefcount(name), sys.getrefcount(rbt)) == refs
