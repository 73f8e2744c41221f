"""The batch path agrees with feed(): same rows, same seq / t_ns / target, poses to 1e-12."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trackballd.controller import (
    EYE_TARGET,
    ButtonMap,
    MappingConfig,
    Pipeline,
    PipelineConfig,
    PoseBatch,
    RelativeBatch,
    prefix_products,
)
from trackballd.devices.readings import RelativeMotion
from trackballd.geometry import Quat, RigTForm

DEV = "tb"


def scene(**kw) -> PipelineConfig:
    base = PipelineConfig(
        eye=RigTForm((0.2, 0.1, 5.0), Quat.from_axis_angle((0.3, 1.0, 0.0), 0.25)),
        objects=(
            RigTForm((0.3, -0.2, 0.0), Quat.from_axis_angle((1, 1, 0), 0.5)),
            RigTForm((-1, 0, 0)),
        ),
    )
    return replace(base, **kw)


def drags(
    n: int, seed: int, speed: float = 2.0, wheel_every: int = 0, buttons=(1,)
) -> RelativeBatch:
    """Hand-like motion: smooth random velocity, drags of ~1.5 s with pauses."""
    rng = np.random.default_rng(seed)
    v = np.cumsum(rng.normal(0, 0.08, (n, 2)), axis=0)
    v -= np.cumsum(v, axis=0) / np.arange(1, n + 1)[:, None]  # keep it centred
    d = np.round(v * speed).astype(np.int64)
    phase = np.arange(n) % 1700
    which = np.asarray(buttons)[(np.arange(n) // 1700) % len(buttons)]
    b = np.where(phase < 1500, which, 0).astype(np.int64)
    w = np.zeros(n, np.int64)
    if wheel_every:
        w[::wheel_every] = rng.choice([-1, 1], size=len(w[::wheel_every]))
    t = np.cumsum(rng.integers(500_000, 1_500_000, n))
    return RelativeBatch(DEV, t, d[:, 0], d[:, 1], w, b)


def by_feed(cfg: PipelineConfig, batch: RelativeBatch) -> tuple[PoseBatch, Pipeline]:
    pl = Pipeline(cfg)
    out = []
    for i in range(len(batch)):
        out.extend(pl.feed(batch.reading(i)))
    return PoseBatch.from_poses(out, batch.device_id), pl


def assert_agree(a: PoseBatch, b: PoseBatch, tol: float = 1e-12) -> None:
    assert len(a) == len(b)
    assert np.array_equal(a.seq, b.seq)
    assert np.array_equal(a.t_ns, b.t_ns)
    assert np.array_equal(a.target, b.target)
    if len(a):
        assert np.abs(a.t - b.t).max() <= tol
        assert np.abs(a.q - b.q).max() <= tol


CONFIGS = {
    "arcball": scene(),
    "trackball": scene(mapping=MappingConfig(mode="trackball", gain=1.7)),
    "rolling": scene(mapping=MappingConfig(mode="rolling", counts_per_inch=800.0)),
    "hyperbolic": scene(sphere_mapping="hyperbolic", mapping=MappingConfig(gain=0.6)),
    "eye": scene(target=EYE_TARGET, mapping=MappingConfig(gain=2.5)),
    "eye-trackball": scene(target=EYE_TARGET, mapping=MappingConfig(mode="trackball")),
    "swap-invert": scene(mapping=MappingConfig(swap_xy=True, invert_x=True, gain=0.8)),
    "constrained": scene(mapping=MappingConfig(constraint_axis="body_x")),
    "always": scene(mapping=MappingConfig(always_drag=True, gain=3.0)),
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_batch_equals_feed(name):
    cfg = CONFIGS[name]
    batch = drags(
        12_000, seed=sum(map(ord, name)), speed=3.0, wheel_every=997, buttons=(1, 1, 2, 4, 3)
    )
    ref, pl_feed = by_feed(cfg, batch)
    pl = Pipeline(cfg)
    got = pl.feed_batch(batch)
    assert len(got) > 5000
    assert_agree(ref, got)
    # and the pipelines are left in the same state
    for k, v in pl_feed.poses().items():
        assert np.allclose(pl.poses()[k].t, v.t, atol=1e-12)
        assert np.allclose(pl.poses()[k].r, v.r, atol=1e-12)


@pytest.mark.parametrize("name", ["arcball", "trackball", "eye", "hyperbolic"])
def test_batch_is_bit_identical_where_the_operations_are(name):
    # the vector code repeats the scalar code's operations one for one
    cfg = CONFIGS[name]
    batch = drags(6000, seed=3, speed=4.0, buttons=(1, 2))
    ref, _ = by_feed(cfg, batch)
    got = Pipeline(cfg).feed_batch(batch)
    assert got.to_poses() == ref.to_poses()


def test_batch_reanchors_many_times_and_still_agrees():
    cfg = scene(mapping=MappingConfig(gain=4.0))
    batch = drags(20_000, seed=9, speed=6.0)
    pl = Pipeline(cfg)
    got = pl.feed_batch(batch)
    ref, _ = by_feed(cfg, batch)
    assert_agree(ref, got)
    # many re-anchors happened: the cursor travelled many radii
    travel = np.abs(batch.dx).sum() * 4.0
    assert travel > 200 * pl.sphere()[2]


def test_batches_split_anywhere_and_mixed_with_feed():
    cfg = CONFIGS["trackball"]
    batch = drags(9000, seed=4, speed=3.0, wheel_every=501)
    ref, _ = by_feed(cfg, batch)
    pl = Pipeline(cfg)
    parts = []
    cuts = [0, 1, 1700, 1701, 4444, 4500, 9000]
    for a, b in itertools.pairwise(cuts):
        sub = RelativeBatch(
            DEV, batch.t_ns[a:b], batch.dx[a:b], batch.dy[a:b], batch.wheel[a:b], batch.buttons[a:b]
        )
        if a == 4444:  # a stretch by feed in the middle
            parts.append(
                PoseBatch.from_poses([p for i in range(len(sub)) for p in pl.feed(sub.reading(i))])
            )
        else:
            parts.append(pl.feed_batch(sub))
    got = PoseBatch(
        *(
            np.concatenate([getattr(p, f) for p in parts])
            for f in ("seq", "t_ns", "target", "t", "q")
        )
    )
    assert_agree(ref, got)


def test_button_actions_inside_a_batch():
    bm = ButtonMap(rotate=1, translate=2, next_target=8, reset=16, toggle_mode=32)
    cfg = scene(mapping=MappingConfig(buttons=bm))
    rng = np.random.default_rng(2)
    n = 5000
    b = np.where(np.arange(n) % 300 < 250, 1, 0)
    for i in rng.choice(n, 40, replace=False):
        b[i] = rng.choice([8, 16, 32, 2])
    batch = RelativeBatch(
        DEV,
        np.arange(n) * 1000,
        rng.integers(-4, 5, n),
        rng.integers(-4, 5, n),
        np.zeros(n, np.int64),
        b,
    )
    ref, _ = by_feed(cfg, batch)
    got = Pipeline(cfg).feed_batch(batch)
    assert_agree(ref, got)
    assert set(got.target.tolist()) == {0, 1, 2}


readings = st.lists(
    st.tuples(
        st.integers(-40, 40),
        st.integers(-40, 40),
        st.sampled_from([0, 0, 0, 0, 0, 1, -1]),
        st.sampled_from([0, 1, 1, 1, 1, 2, 4, 3, 5]),
        st.integers(1, 20),  # repeat: runs of the same buttons
    ),
    min_size=1,
    max_size=40,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    readings,
    st.sampled_from(sorted(CONFIGS)),
    st.sampled_from([0.3, 1.0, 7.5]),
)
def test_batch_equals_feed_property(rows, name, gain):
    cfg = CONFIGS[name]
    cfg = replace(cfg, mapping=replace(cfg.mapping, gain=gain))
    dx, dy, wh, bt = [], [], [], []
    for x, y, w, b, rep in rows:
        for k in range(rep):
            dx.append(x)
            dy.append(y if k % 2 else -y // 2)
            wh.append(w if k == 0 else 0)
            bt.append(b)
    n = len(dx)
    batch = RelativeBatch(DEV, np.arange(n) * 1000 + 5, dx, dy, wh, bt)
    ref, _ = by_feed(cfg, batch)
    assert_agree(ref, Pipeline(cfg).feed_batch(batch))


def test_prefix_products_match_the_sequential_fold():
    rng = np.random.default_rng(8)
    for n in (0, 1, 5, 64, 65, 1000, 40_000):
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True) if n else 1
        init = Quat.from_axis_angle((1, 2, 3), 0.4)
        got = (
            np.stack(prefix_products(*(q[:, i].copy() for i in range(4)), init), axis=1)
            if n
            else np.empty((0, 4))
        )
        acc = init
        for i in range(n):
            acc = Quat(*q[i]) * acc
            assert np.allclose(got[i], acc, atol=1e-12), (n, i)


def test_relative_batch_validation():
    with pytest.raises(ValueError, match="length"):
        RelativeBatch(DEV, [1, 2], [0], [0, 0], [0, 0], [0, 0])
    with pytest.raises(ValueError, match="1-D"):
        RelativeBatch(DEV, [[1]], [[0]], [[0]], [[0]], [[0]])
    with pytest.raises(ValueError, match="integers"):
        RelativeBatch(DEV, [1], [0.5], [0], [0], [0])
    rs = [RelativeMotion(dx=1, t_ns=1, device_id="a"), RelativeMotion(dx=2, t_ns=2, device_id="b")]
    with pytest.raises(ValueError, match="one device"):
        RelativeBatch.from_readings(rs)
    with pytest.raises(ValueError, match="in a batch for"):
        RelativeBatch.from_readings(rs, device_id="a")
    b = RelativeBatch.from_readings(rs[:1])
    assert b.device_id == "a" and b.dx.dtype == np.int64 and len(b) == 1
    assert b.reading(0) == RelativeMotion(dx=1, t_ns=1, device_id="a")
    empty = Pipeline().feed_batch(RelativeBatch(DEV, [], [], [], [], []))
    assert len(empty) == 0 and empty.q.shape == (0, 4)


def test_more_rows_than_readings_grow_the_output():
    # every other reading presses reset: three poses each, no motion
    cfg = scene(mapping=MappingConfig(buttons=ButtonMap(reset=16)))
    n = 200
    b = np.where(np.arange(n) % 2 == 1, 16, 0)
    z = np.zeros(n, np.int64)
    batch = RelativeBatch(DEV, np.arange(n), z, z, z, b)
    ref, _ = by_feed(cfg, batch)
    got = Pipeline(cfg).feed_batch(batch)
    assert len(got) == 3 * n // 2
    assert_agree(ref, got)


# ----- the output's memory --------------------------------------------------------------


@pytest.mark.parametrize("nbytes", [0, 100, (1 << 20) - 8, 1 << 20, (3 << 20) + 17, 5 << 21])
def test_prefaulted_buffers_are_fresh_zeroed_and_writable(nbytes):
    from trackballd.controller.batch import _prefaulted

    buf = _prefaulted(nbytes)
    assert buf.dtype == np.uint8 and buf.shape == (nbytes,) and buf.flags.writeable
    if nbytes >= 1 << 20:
        assert not buf.any()  # fresh anonymous pages (np.empty below 1 MiB may hold old bytes)
    buf[:] = 7
    assert int(buf.sum()) == 7 * nbytes


def test_large_buffers_start_on_a_huge_page():
    # the 2 MiB-aligned part of the mapping is the one asked to be huge pages: a buffer
    # that started anywhere else would straddle them (and half its pages be small ones)
    import mmap

    from trackballd.controller.batch import _HUGE, _huge_pages

    if not hasattr(mmap, "MADV_HUGEPAGE"):
        pytest.skip("no transparent huge pages here")
    buf = _huge_pages(3 * _HUGE + 4096)
    if buf is None:
        pytest.skip("the kernel has no MADV_POPULATE_WRITE")
    assert buf.ctypes.data % _HUGE == 0
    assert len(buf) == 3 * _HUGE + 4096 and not buf.any()
    buf[-1] = 1  # the tail (small pages) is inside the mapping
    assert buf[-1] == 1
