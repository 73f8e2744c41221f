"""The batch path's re-anchoring, bit for bit: `commit_chain` against the scalar
`Pipeline._commit_free` it stands in for, `Pipeline._rim_walk` against the formula it
was cut out of, and whole free drags through `feed_batch` against `feed`, including rim
points exactly on the rim, readings that cross the rim several times, hyperbolic
mapping, trackball mode, the eye as the target and long chains of crossings; each test
twice, with the loops in C (controller/_native.c) and in Python."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trackballd.controller import (
    EYE_TARGET,
    MappingConfig,
    Pipeline,
    PipelineConfig,
    PoseBatch,
    RelativeBatch,
    batch,
)
from trackballd.controller.batch import commit_chain
from trackballd.devices.readings import RelativeMotion
from trackballd.geometry import Quat, RigTForm

DEV = "tb"


@pytest.fixture(scope="module", autouse=True, params=["native", "python"])
def loops(request):
    """The batch path's sequential loops in C, then in Python (module-scoped: hypothesis
    runs each example under it)."""
    nat = batch._load_native() if request.param == "native" else None
    if request.param == "native" and nat is None:
        pytest.skip("controller/_native.c is not built (no C compiler or Python.h)")
    saved = batch._native
    batch._native = nat
    yield request.param
    batch._native = saved


R = 120.0  # the default sphere: 0.25 * min(640, 480) pixels


def config(mode: str, mapping: str, target: int, gain: float = 1.0) -> PipelineConfig:
    return PipelineConfig(
        eye=RigTForm((0.2, 0.1, 5.0), Quat.from_axis_angle((0.3, 1.0, 0.0), 0.25)),
        objects=(RigTForm((0.3, -0.2, 0.0), Quat.from_axis_angle((1, 1, 0), 0.5)),),
        target=target,
        sphere_mapping=mapping,  # type: ignore[arg-type]
        mapping=MappingConfig(mode=mode, gain=gain),  # type: ignore[arg-type]
    )


CASES = [
    (mode, mapping, target)
    for mode in ("arcball", "trackball")
    for mapping in ("clamp", "hyperbolic")
    for target in (1, EYE_TARGET)
]


def bits(x: object) -> bytes:
    return np.asarray(x, np.float64).tobytes()


def a_drag(cfg: PipelineConfig):
    """A pipeline in the middle of a free drag (one reading in, off the identity)."""
    pl = Pipeline(cfg)
    pl.feed(RelativeMotion(dx=7, dy=-3, buttons=1, t_ns=1, device_id=DEV))
    d = pl._device(DEV).drag
    assert d is not None and d.axis is None and d.pv is None
    return pl, d


# ----- commit_chain is _commit_free, bit for bit ---------------------------------------

ON_RIM = [(R, 0.0), (0.0, -R), (-R, 0.0), (0.0, R)]  # exactly on the rim


def rim_points(angles: list[float], jitter: list[int]) -> list[float]:
    """Points at the rim, nudged by a few ulps in or out as the quadratic's root lands."""
    out: list[float] = []
    for a, j in zip(angles, jitter, strict=False):
        x, y = R * math.cos(a), R * math.sin(a)
        for _ in range(abs(j)):
            x = math.nextafter(x, math.inf if j > 0 else -math.inf)
        out += (x, y)
    return out


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(CASES),
    st.lists(st.floats(0.0, 2 * math.pi), min_size=1, max_size=60),
    st.lists(st.integers(-3, 3), min_size=60, max_size=60),
)
def test_commit_chain_is_commit_free(case, angles, jitter):
    cfg = config(*case)
    rims = [c for p in ON_RIM for c in p] + rim_points(angles, jitter)
    pl_a, d_a = a_drag(cfg)
    _, d_b = a_drag(cfg)
    assert bits(d_a.b) == bits(d_b.b) and bits(d_a.m9) == bits(d_b.m9)
    want = []
    for i in range(0, len(rims), 2):
        pl_a._commit_free(d_a, rims[i], rims[i + 1])
        want.append(tuple(d_a.b) + (tuple(d_a.m9) if d_a.target == EYE_TARGET else ()))
    got = commit_chain(d_b, rims)
    assert bits(got) == bits([c for w in want for c in w])
    assert bits(d_b.b) == bits(d_a.b)
    assert bits(d_b.m9) == bits(d_a.m9)
    assert type(d_b.b) is Quat


@pytest.mark.parametrize("case", CASES)
def test_commit_chain_long_chain(case):
    # 20 000 commits: rounding has every chance to drift apart if any operation differs
    cfg = config(*case)
    rng = np.random.default_rng(sum(map(ord, "".join(map(str, case)))))
    rims = rim_points(rng.uniform(0, 2 * math.pi, 20_000).tolist(), [0] * 20_000)
    pl_a, d_a = a_drag(cfg)
    _, d_b = a_drag(cfg)
    for i in range(0, len(rims), 2):
        pl_a._commit_free(d_a, rims[i], rims[i + 1])
    got = commit_chain(d_b, rims)
    assert bits(d_b.b) == bits(d_a.b) and bits(d_b.m9) == bits(d_a.m9)
    assert bits(got[-13 if d_a.target == EYE_TARGET else -4 :][:4]) == bits(d_a.b)
    # still a unit quaternion after all that
    assert abs(math.fsum(c * c for c in d_b.b) - 1.0) < 1e-12


def test_commit_chain_leaves_the_pose_to_the_caller():
    pl, d = a_drag(config("arcball", "clamp", 1))
    before = pl.poses()[1]
    commit_chain(d, [R, 0.0, 0.0, R])
    assert pl.poses()[1] == before  # the span's last row sets it, not each commit


# ----- _rim_walk is the formula it was cut out of ---------------------------------------


def walk_reference(r2, px, py, ox, oy):
    """`Pipeline._reanchor`'s 2-D loop as it read before the batch path shared it."""
    rims = []
    while True:
        ddx = ox - px
        ddy = oy - py
        a = ddx * ddx + ddy * ddy
        b = 2.0 * (px * ddx + py * ddy)
        c = px * px + py * py - r2
        sq = math.sqrt(max(b * b - 4.0 * a * c, 0.0))
        if b >= 0.0:
            q = -0.5 * (b + sq)
            s = c / q if q != 0.0 else 0.0
        else:
            s = 0.5 * (sq - b) / a
        s = min(max(s, 0.0), 1.0)
        rx = px + s * ddx
        ry = py + s * ddy
        rims += (rx, ry)
        ox -= rx
        oy -= ry
        px = py = 0.0
        if ox * ox + oy * oy <= r2:
            return rims, ox, oy


coord = st.floats(-1.2 * R, 1.2 * R, allow_subnormal=True)


@settings(max_examples=300, deadline=None)
@given(coord, coord, st.floats(-6 * R, 6 * R), st.floats(-6 * R, 6 * R))
def test_rim_walk_is_the_reference(px, py, ox, oy):
    r2 = R * R
    if px * px + py * py > r2:  # p must be inside: put it on the rim
        k = R / math.hypot(px, py)
        px, py = px * k, py * k
    if ox * ox + oy * oy <= r2:
        ox, oy = ox + 3 * R, oy  # and o outside
    rims: list[float] = []
    got = Pipeline._rim_walk(r2, px, py, ox, oy, rims)
    want, wx, wy = walk_reference(r2, px, py, ox, oy)
    assert bits(rims) == bits(want)
    assert bits(got) == bits((wx, wy))
    assert got[0] ** 2 + got[1] ** 2 <= r2


def test_rim_walk_edges():
    r2 = R * R
    # p exactly on the rim: the rim point is p itself (c == 0)
    rims: list[float] = []
    assert Pipeline._rim_walk(r2, R, 0.0, R + 1.0, 0.0, rims) == (1.0, 0.0)
    assert rims == [R, 0.0]
    # one reading that crosses three times: 3.5 radii from the centre
    rims = []
    ox, oy = Pipeline._rim_walk(r2, 0.0, 0.0, 3.5 * R, 0.0, rims)
    assert rims == pytest.approx([R, 0.0] * 3, abs=1e-12)
    assert (ox, oy) == pytest.approx((0.5 * R, 0.0), abs=1e-12)
    # and -0.0 stays -0.0 where max() kept it (s is -0.0 for p on the rim)
    for args in [
        (r2, -0.0, 0.0, 0.0, -2 * R),
        (r2, 0.0, -0.0, -2 * R, -0.0),
        (r2, -0.0, R, -0.0, R + 1.0),
        (r2, -R, -0.0, -R - 2.0, -0.0),
    ]:
        a: list[float] = []
        got = Pipeline._rim_walk(*args, a)
        want, wx, wy = walk_reference(*args)
        assert bits(a) == bits(want) and bits(got) == bits((wx, wy))
        assert [math.copysign(1, v) for v in a] == [math.copysign(1, v) for v in want]


# ----- feed_batch is feed, bit for bit, through free drags ----------------------------


def by_feed(cfg: PipelineConfig, batch: RelativeBatch) -> tuple[PoseBatch, Pipeline]:
    pl = Pipeline(cfg)
    out = [p for i in range(len(batch)) for p in pl.feed(batch.reading(i))]
    return PoseBatch.from_poses(out, batch.device_id), pl


def assert_same(cfg: PipelineConfig, batch: RelativeBatch) -> Pipeline:
    ref, pl_feed = by_feed(cfg, batch)
    pl = Pipeline(cfg)
    got = pl.feed_batch(batch)
    assert got.to_poses() == ref.to_poses()
    assert bits(got.q) == bits(ref.q) and bits(got.t) == bits(ref.t)
    assert pl.poses() == pl_feed.poses()
    # the cursor is left as feed leaves it: the same next reading gives the same pose
    nxt = RelativeMotion(dx=5, dy=-9, buttons=int(batch.buttons[-1]), t_ns=10**15, device_id=DEV)
    assert pl.feed(nxt) == pl_feed.feed(nxt)
    return pl


@pytest.mark.parametrize("case", CASES)
def test_exactly_on_the_rim_then_out(case):
    # from the centre to (R, 0) exactly (inside: rho^2 == r^2), then one count out: the
    # rim point is the previous cursor itself; then round and round along the axes
    cfg = config(*case)
    dx = [0, 60, 60, 1, -60, -60, -60, -1, 0, 0, 0]
    dy = [0, 0, 0, 0, 0, 0, 0, 0, 120, 1, -240]
    n = len(dx)
    batch = RelativeBatch(DEV, np.arange(n) + 1, dx, dy, [0] * n, [1] * n)
    assert_same(cfg, batch)


@pytest.mark.parametrize("case", CASES)
def test_long_chain_of_crossings(case):
    # a fast spin: about one crossing every 7 readings, thousands of them
    cfg = config(*case, gain=3.0)
    rng = np.random.default_rng(7)
    n = 30_000
    ang = np.cumsum(rng.normal(0, 0.05, n))
    dx = np.rint(12 * np.cos(ang)).astype(np.int64)
    dy = np.rint(12 * np.sin(ang)).astype(np.int64)
    batch = RelativeBatch(DEV, np.arange(n) + 1, dx, dy, np.zeros(n, np.int64), np.ones(n, int))
    assert_same(cfg, batch)
    # the cursor travelled thousands of radii: thousands of crossings, each one committed
    assert np.hypot(dx, dy).sum() * 3.0 > 4000 * R


@pytest.mark.parametrize("case", CASES)
def test_readings_that_cross_several_times(case):
    # gain 9: a 40-count reading moves 360 px, three radii
    cfg = config(*case, gain=9.0)
    rng = np.random.default_rng(11)
    n = 3000
    dx = rng.integers(-40, 41, n)
    dy = rng.integers(-40, 41, n)
    dx[::7] = 0
    dy[::7] = 0  # and readings that do not move
    batch = RelativeBatch(DEV, np.arange(n) + 1, dx, dy, np.zeros(n, np.int64), np.ones(n, int))
    assert_same(cfg, batch)


free_readings = st.lists(
    st.tuples(
        st.integers(-60, 60),
        st.integers(-60, 60),
        st.sampled_from([0, 0, 0, 0, 0, 0, 1]),  # wheel clicks break the spans
        st.sampled_from([1, 1, 1, 1, 0]),  # releases end drags
        st.integers(1, 30),
    ),
    min_size=1,
    max_size=30,
)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    free_readings,
    st.sampled_from(CASES),
    st.sampled_from([0.25, 1.0, 2.5, 7.0]),
    st.booleans(),
)
def test_feed_batch_is_feed_bit_for_bit(rows, case, gain, swap):
    cfg = config(*case, gain=gain)
    cfg = replace(cfg, mapping=replace(cfg.mapping, swap_xy=swap, invert_y=swap))
    dx, dy, wh, bt = [], [], [], []
    for x, y, w, b, rep in rows:
        for k in range(rep):
            dx.append(x if k % 3 else -x // 2)
            dy.append(y if k % 2 else 0)
            wh.append(w if k == 0 else 0)
            bt.append(b)
    n = len(dx)
    assert_same(cfg, RelativeBatch(DEV, np.arange(n) * 1000 + 5, dx, dy, wh, bt))


@pytest.mark.parametrize("case", CASES)
def test_slow_drift_crosses_far_from_the_last_anchor(case):
    # one count a reading at gain 0.5: the first crossing is ~240 readings from the
    # centre and the next ones hundreds apart, past the crossing search's first bisect
    # window (64 positions); slower readings (every third still) and a diagonal stretch
    cfg = config(*case, gain=0.5)
    n = 4000
    dx = np.ones(n, np.int64)
    dy = np.zeros(n, np.int64)
    dx[::3] = 0
    dy[2000:2600] = 1
    batch = RelativeBatch(DEV, np.arange(n) + 1, dx, dy, np.zeros(n, np.int64), np.ones(n, int))
    pl = assert_same(cfg, batch)
    assert pl._device(DEV).ux != 0.0  # it did re-anchor


@pytest.mark.parametrize("case", CASES)
def test_spans_late_in_a_long_chunk(case):
    # drags of 20-400 readings, a release between them, across a whole chunk of the batch
    # path (its path lengths are summed once a chunk): spans start anywhere in it, some
    # crossing on their very first reading, ~tens of thousands of pixels from its start
    cfg = config(*case, gain=3.0)
    rng = np.random.default_rng(23)
    n = 20_000
    ang = np.cumsum(rng.normal(0, 0.08, n))
    dx = np.rint(15 * np.cos(ang)).astype(np.int64)
    dy = np.rint(15 * np.sin(ang)).astype(np.int64)
    bt = np.ones(n, np.int64)
    i = 0
    while i < n:
        i += int(rng.integers(20, 400))
        bt[i : i + 1] = 0
    batch = RelativeBatch(DEV, np.arange(n) + 1, dx, dy, np.zeros(n, np.int64), bt)
    assert_same(cfg, batch)
