"""The claims `replayer.py` rests on: where the batch path is bit-identical to feed, and
where it is not (rolling). `feed` is the reference: it is what the daemon runs live."""

from __future__ import annotations

import numpy as np
import pytest

from trackballd.controller import (
    ButtonMap,
    MappingConfig,
    Pipeline,
    PipelineConfig,
    PoseBatch,
    RelativeBatch,
)
from trackballd.devices.readings import RelativeMotion
from trackballd.devices.sim.device import SimulatedDevice
from trackballd.record.replayer import batch_is_exact

GESTURES = ("demo", "random", "drag", "spin")


def _readings(gesture: str, seconds: float = 8.0) -> list[RelativeMotion]:
    dev = SimulatedDevice(gesture, device_id="m", rate_hz=500, seed=7)
    return [r for r in dev.generate(seconds) if isinstance(r, RelativeMotion)]


READINGS = {g: _readings(g) for g in GESTURES}


def _feed(cfg: PipelineConfig, rs) -> PoseBatch:
    pl = Pipeline(cfg)
    out = []
    for r in rs:
        out += pl.feed(r)
    return PoseBatch.from_poses(out, "m")


def _batch(cfg: PipelineConfig, rs, split: int | None = None) -> PoseBatch:
    pl = Pipeline(cfg)
    parts = [rs] if split is None else [rs[:split], rs[split:]]
    got = [pl.feed_batch(RelativeBatch.from_readings(p, "m")) for p in parts]
    return PoseBatch(
        *(
            np.concatenate([getattr(g, k) for g in got])
            for k in ("seq", "t_ns", "target", "t", "q")
        ),
        "m",
    )


def _bits_equal(a: PoseBatch, b: PoseBatch) -> bool:
    return (
        len(a) == len(b)
        and (a.seq == b.seq).all()
        and (a.t_ns == b.t_ns).all()
        and (a.target == b.target).all()
        and (a.t.view(np.int64) == b.t.view(np.int64)).all()
        and (a.q.view(np.int64) == b.q.view(np.int64)).all()
    )


EXACT = [
    PipelineConfig(
        mapping=MappingConfig(mode=mode, gain=gain, always_drag=ad),
        target=target,
        sphere_mapping=sm,
    )
    for mode in ("arcball", "trackball")
    for gain in (1.0, 3.7)
    for ad in (False, True)
    for target in (1, 0)
    for sm in ("clamp", "hyperbolic")
]


@pytest.mark.parametrize("gesture", GESTURES)
def test_batch_equals_feed_bit_for_bit_outside_rolling(gesture) -> None:
    rs = READINGS[gesture]
    for cfg in EXACT:
        assert batch_is_exact(cfg, cfg, "m")
        f = _feed(cfg, rs)
        assert len(f) > 100
        assert _bits_equal(_batch(cfg, rs), f), cfg
        assert _bits_equal(_batch(cfg, rs, split=len(rs) // 3), f), cfg  # runs may be cut


def test_rolling_differs_in_the_last_bits_only_and_auto_avoids_it() -> None:
    cfg = PipelineConfig(mapping=MappingConfig(mode="rolling", always_drag=True))
    rs = READINGS["demo"]
    f, b = _feed(cfg, rs), _batch(cfg, rs)
    assert len(f) == len(b) and (f.seq == b.seq).all()
    assert np.abs(f.q - b.q).max() < 1e-12
    # (measured: they differ in the last bits; if the batch path becomes exact for rolling,
    # batch_is_exact can allow it)
    assert not batch_is_exact(cfg, cfg, "m")
    toggling = PipelineConfig(mapping=MappingConfig(buttons=ButtonMap(toggle_mode=8)))
    assert not batch_is_exact(toggling, toggling, "m")  # a button can switch it to rolling


def _interleaved_log(tmp_path, cfg, seed):
    """Two devices merged by time as the daemon feeds them, a control now and then,
    recorded live through feed (RecordingPipeline)."""
    import random

    from trackballd.record import Recorder, RecordingPipeline

    a = SimulatedDevice("demo", device_id="a", rate_hz=500, seed=seed).generate(6.0)
    b = SimulatedDevice("random", device_id="b", rate_hz=333, seed=seed).generate(6.0)
    merged = sorted([*a, *b], key=lambda r: (r.t_ns, r.device_id))
    rng = random.Random(seed)
    log = tmp_path / f"i{seed}.jsonl"
    with Recorder(log, cfg, autoflush=False) as rec:
        rp = RecordingPipeline(Pipeline(cfg), rec)
        for r in merged:
            if rng.random() < 0.003:
                rp.select_target(rng.choice([0, 1, 2]))
            rp.feed(r)
    return log


@pytest.mark.parametrize("min_batch", [2, 64])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_auto_is_exact_with_devices_taking_turns(tmp_path, seed, min_batch) -> None:
    from trackballd.devices.formats.replay import open_recording
    from trackballd.geometry import RigTForm
    from trackballd.record.replayer import compare_poses, replay_to_columns

    from .helpers import recorded_poses

    cfg = PipelineConfig(
        objects=(RigTForm((0.5, 0.0, 0.0)), RigTForm((-0.5, 0.0, 0.0))),
        devices={"b": MappingConfig(mode="trackball", gain=2.0, always_drag=True)},
    )
    log = _interleaved_log(tmp_path, cfg, seed)
    cols, st = replay_to_columns(open_recording(log), cfg, engine="auto", min_batch=min_batch)
    assert st.controls > 0
    assert st.batched > 0 if min_batch == 2 else st.batched == 0  # (short runs: feed is faster)
    assert compare_poses(cols, recorded_poses(log))[0] == 0
