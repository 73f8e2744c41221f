"""`Pipeline.newest`: the pose feeding a batch ends with, bit for bit, without feeding it.

The oracle is `feed` itself on a twin pipeline: every batch of a long hand-like drag
(re-anchors, button edges, wheel clicks, pauses) is asked of `newest` first and then fed,
and whenever `newest` answers, its pose and count must be the last fed pose and the
number of poses fed, to the bit; asking must change nothing (the twin, never asked,
ends with the same poses).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trackballd.controller import EYE_TARGET, MappingConfig, Pipeline, PipelineConfig
from trackballd.devices.readings import DeviceStatus, RelativeMotion, Status, Tick
from trackballd.geometry import Quat, RigTForm

from .test_batch import CONFIGS, DEV, drags, scene

# Where `newest` must answer (free arcball / trackball drags) and where it must not.
ANSWERS = ("arcball", "trackball", "hyperbolic", "eye", "eye-trackball", "swap-invert", "always")
DECLINES = {
    "rolling": CONFIGS["rolling"],
    "constrained": CONFIGS["constrained"],
    "turntable": scene(mapping=MappingConfig(mode="turntable")),
    "pivot": scene(pivot=(0.5, 0.0, 0.0)),
}


def run_asking(cfg: PipelineConfig, readings: list, sizes: list[int]) -> tuple[int, int, list]:
    """Feed `readings` in batches of `sizes` (cycled), asking `newest` before each.
    Returns (batches answered, batches with poses, every pose fed)."""
    pl = Pipeline(cfg)
    answered = with_poses = 0
    fed_all: list = []
    i = k = 0
    while i < len(readings):
        batch = readings[i : i + sizes[k % len(sizes)]]
        i += len(batch)
        k += 1
        ahead = pl.newest(batch)
        fed = [p for r in batch for p in pl.feed(r)]
        fed_all += fed
        with_poses += bool(fed)
        if ahead is not None:
            answered += 1
            pose, count = ahead
            assert fed, "newest answered for a batch that makes no pose"
            assert pose == fed[-1]  # seq, t_ns, device, target and the floats, exactly
            assert pose.rbt.t == fed[-1].rbt.t and tuple(pose.rbt.r) == tuple(fed[-1].rbt.r)
            assert count == len(fed)
    return answered, with_poses, fed_all


def feed_all(cfg: PipelineConfig, readings: list) -> list:
    pl = Pipeline(cfg)
    return [p for r in readings for p in pl.feed(r)]


@pytest.mark.parametrize("name", ANSWERS)
@pytest.mark.parametrize("sizes", [[1], [5], [3, 8, 1, 13]])
@pytest.mark.parametrize("speed", [0.5, 5.0])
def test_newest_is_the_last_fed_pose(name, sizes, speed):
    cfg = CONFIGS[name]
    # with wheel clicks and button edges in it; at 5.0 leaving the sphere all the time
    rb = drags(6000, seed=sum(map(ord, name)), speed=speed, wheel_every=499, buttons=(1, 1, 2))
    readings = [rb.reading(i) for i in range(len(rb))]
    answered, with_poses, fed = run_asking(cfg, readings, sizes)
    # not for all batches (edges, wheel clicks, rim crossings, button 2's translate drags)
    assert 0 < answered < with_poses
    if speed < 1.0:  # but for most of a slow drag's
        assert answered > 0.4 * with_poses
    assert fed == feed_all(cfg, readings)  # asking changed nothing


@pytest.mark.parametrize("name", sorted(DECLINES))
def test_newest_declines_what_it_cannot_know(name):
    cfg = DECLINES[name]
    rb = drags(3000, seed=5, speed=3.0)
    readings = [rb.reading(i) for i in range(len(rb))]
    answered, with_poses, fed = run_asking(cfg, readings, [5])
    assert with_poses > 100
    assert answered == 0
    assert fed == feed_all(cfg, readings)


def _press(dx=0, dy=0, b=1, t=1_000):
    return RelativeMotion(dx, dy, 0, 0, b, t_ns=t, device_id=DEV)


def test_newest_declines_mixed_batches():
    pl = Pipeline(scene())
    pl.feed(_press())
    pl.feed(_press(2, 1, t=2_000))
    plain = [_press(1, 1, t=3_000), _press(2, 0, t=4_000)]
    assert pl.newest(plain) is not None
    for extra in (
        _press(1, 0, b=0, t=5_000),  # the release
        _press(1, 0, b=3, t=5_000),  # another button
        RelativeMotion(1, 0, 1, 0, 1, t_ns=5_000, device_id=DEV),  # a wheel click
        RelativeMotion(1, 0, 0, 0, 1, t_ns=5_000, device_id="other"),  # another device
        Tick(t_ns=5_000, seq=1),
        DeviceStatus(Status.STALE, "", t_ns=5_000, device_id=DEV),
    ):
        assert pl.newest([*plain, extra]) is None
        assert pl.newest([extra, *plain]) is None
    # no motion at all: no pose to know
    assert pl.newest([_press(0, 0, t=6_000)]) is None
    assert pl.newest([]) is None
    # not in a drag (nothing pressed yet) on a fresh pipeline
    assert Pipeline(scene()).newest([RelativeMotion(3, 1, 0, 0, 0, t_ns=1, device_id=DEV)]) is None


def test_newest_counts_only_readings_that_move():
    pl = Pipeline(scene(target=EYE_TARGET))
    pl.feed(_press())
    batch = [_press(0, 0, t=2_000), _press(3, -1, t=3_000), _press(0, 0, t=4_000)]
    ahead = pl.newest(batch)
    assert ahead is not None
    pose, count = ahead
    assert count == 1
    assert pose.t_ns == 3_000  # the moving reading's stamp, not the batch's last
    assert [pose] == [p for r in batch for p in pl.feed(r)]


@settings(max_examples=150, deadline=None)
@given(
    mode=st.sampled_from(["arcball", "trackball"]),
    hyper=st.booleans(),
    target=st.sampled_from([EYE_TARGET, 1]),
    gain=st.floats(0.05, 20.0),
    radius=st.floats(0.05, 0.5),
    moves=st.lists(st.tuples(st.integers(-400, 400), st.integers(-400, 400)), max_size=40),
    cut=st.integers(1, 12),
)
def test_newest_agrees_for_any_drag(mode, hyper, target, gain, radius, moves, cut):
    cfg = replace(
        scene(target=target, mapping=MappingConfig(mode=mode, gain=gain)),
        sphere_radius=radius,
        sphere_mapping="hyperbolic" if hyper else "clamp",
        eye=RigTForm((0.0, 0.3, 4.0), Quat.from_axis_angle((0.2, 1.0, 0.1), 0.4)),
    )
    readings = [_press(t=1_000)] + [
        _press(dx, dy, t=2_000 + 1_000 * i) for i, (dx, dy) in enumerate(moves)
    ]
    run_asking(cfg, readings, [cut])
    run_advancing(cfg, readings, [cut])  # leaving the sphere or not: where feeding ends


def test_a_rim_crossing_inside_the_batch_is_declined():
    """The newest pose after a crossing depends on where the crossing was: feed knows."""
    cfg = scene(mapping=MappingConfig(gain=1.0))
    pl = Pipeline(cfg)
    pl.feed(_press())
    r_px = np.sqrt(pl._devs[DEV].drag.r2)  # the drag sphere's radius, in cursor pixels
    step = int(r_px * 0.6) + 1
    batch = [_press(step, 0, t=2_000), _press(step, 0, t=3_000)]  # the second one leaves
    assert pl.newest(batch[:1]) is not None
    assert pl.newest(batch) is None


def run_advancing(cfg: PipelineConfig, readings: list, sizes: list[int]) -> int:
    """Twin pipelines: one feeds every batch, the other lets `newest(advance=True)` take
    each batch it can and feeds the rest. Every answer must be the fed batch's last pose
    and count, every fed batch the same poses, and both end in the same state."""
    fed_pl, adv_pl = Pipeline(cfg), Pipeline(cfg)
    advanced = i = k = 0
    while i < len(readings):
        batch = readings[i : i + sizes[k % len(sizes)]]
        i += len(batch)
        k += 1
        fed = [p for r in batch for p in fed_pl.feed(r)]
        got = adv_pl.newest(batch, advance=True)
        if got is None:
            assert [p for r in batch for p in adv_pl.feed(r)] == fed
        else:
            advanced += 1
            assert got == (fed[-1], len(fed))
    assert adv_pl.poses() == fed_pl.poses()
    assert adv_pl.state_key() == fed_pl.state_key()
    assert adv_pl._last_t == fed_pl._last_t  # what ticks and timeouts count from
    return advanced


@pytest.mark.parametrize("name", ANSWERS)
@pytest.mark.parametrize("sizes", [[1], [5], [3, 8, 1, 13]])
def test_advance_leaves_the_pipeline_where_feeding_does(name, sizes):
    cfg = CONFIGS[name]
    rb = drags(6000, seed=sum(map(ord, name)) + 1, speed=2.0, wheel_every=499, buttons=(1, 2))
    readings = [rb.reading(i) for i in range(len(rb))]
    assert run_advancing(cfg, readings, sizes) > 100


def test_advance_declines_a_drag_that_samples_its_release_velocity():
    """With inertia every rotation pose is a velocity sample: only feeding makes them."""
    cfg = replace(CONFIGS["arcball"], inertia=True)
    rb = drags(3000, seed=2, speed=1.0)
    readings = [rb.reading(i) for i in range(len(rb))]
    assert run_advancing(cfg, readings, [5]) == 0
    answered, _, _ = run_asking(cfg, readings, [5])  # without advance it still answers
    assert answered > 100


def test_advance_steps_through_a_rim_crossing():
    """With `advance` a batch that leaves the sphere is answered, by feed's own step:
    the re-anchor, the pose and the state after it are feeding's, to the bit."""
    cfg = scene(mapping=MappingConfig(gain=1.0))
    fed_pl, adv_pl = Pipeline(cfg), Pipeline(cfg)
    for pl in (fed_pl, adv_pl):
        pl.feed(_press())
    r_px = np.sqrt(adv_pl._devs[DEV].drag.r2)  # the drag sphere's radius, in cursor pixels
    step = int(r_px * 0.6) + 1
    # the second reading leaves the sphere, the third stands still, the last moves on
    batch = [_press(step, 0, t=2_000), _press(step, 3, t=3_000), _press(t=4_000),
             _press(-2, step, t=5_000)]  # fmt: skip
    assert adv_pl.newest(batch) is None  # without advance: feed knows, not newest
    fed = [p for r in batch for p in fed_pl.feed(r)]
    got = adv_pl.newest(batch, advance=True)
    assert got is not None
    pose, count = got
    assert (pose, count) == (fed[-1], len(fed)) and count == 3
    assert tuple(pose.rbt.r) == tuple(fed[-1].rbt.r)
    more = [_press(5, -7, t=6_000 + 1_000 * i) for i in range(30)]  # the new anchor's drag
    assert adv_pl._last_t == fed_pl._last_t == 5_000
    assert [p for r in more for p in adv_pl.feed(r)] == [p for r in more for p in fed_pl.feed(r)]
    assert adv_pl.state_key() == fed_pl.state_key()


def test_advance_declines_a_rim_batch_it_cannot_step():
    """A crossing batch with a button edge or a wheel click in it is still fed."""
    cfg = scene(mapping=MappingConfig(gain=1.0))
    pl = Pipeline(cfg)
    pl.feed(_press())
    r_px = np.sqrt(pl._devs[DEV].drag.r2)
    big = int(r_px * 1.5) + 1
    before = pl.poses()
    edge = [_press(big, 0, t=2_000), _press(1, 0, b=0, t=3_000)]
    wheel = [_press(big, 0, t=2_000), RelativeMotion(0, 0, 1, 0, 1, t_ns=3_000, device_id=DEV)]
    other = [_press(big, 0, t=2_000), RelativeMotion(1, 0, 0, 0, 1, t_ns=3_000, device_id="x")]
    for batch in (edge, wheel, other):
        assert pl.newest(batch, advance=True) is None
    assert pl.poses() == before  # declining changed nothing
