"""Record the simulated device, replay the log: the same poses, bit for bit."""

from __future__ import annotations

import io
from dataclasses import replace
from types import MappingProxyType

import numpy as np
import pytest

from trackballd.cli.main import main
from trackballd.controller import MappingConfig, Pipeline, PipelineConfig, Viewport
from trackballd.controller.config import ButtonMap
from trackballd.devices.formats.logfile import ControlRecord, iter_log
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.sim.device import SimulatedDevice
from trackballd.geometry import Quat, RigTForm
from trackballd.record import Recorder, RecordingPipeline
from trackballd.record.configjson import pipeline_config_from_json
from trackballd.record.replayer import (
    JsonlPoseSink,
    MemorySink,
    PoseColumns,
    Replayer,
    compare_poses,
)
from trackballd.stream.jsonfmt import pose_from_json, pose_to_json

from .helpers import capture_sim, pose_record_list, recorded_poses

CONFIGS = {
    "default": PipelineConfig(),
    "trackball-eye": PipelineConfig(
        mapping=MappingConfig(mode="trackball", gain=2.5), target=0, sphere_mapping="hyperbolic"
    ),
    "rolling": PipelineConfig(mapping=MappingConfig(mode="rolling", always_drag=True)),
    "constrained": PipelineConfig(
        mapping=MappingConfig(constraint_axis="camera_y", buttons=ButtonMap(next_target=0b1000))
    ),
    "per-device": PipelineConfig(
        objects=(RigTForm((1.0, 0.0, 0.0)), RigTForm((-1.0, 0.5, 0.0))),
        devices=MappingProxyType({"sim://random": MappingConfig(mode="trackball", invert_y=True)}),
    ),
}


def _replayed(path, engine="auto") -> tuple[PoseColumns, object]:
    rec = open_recording(path)
    cfg = pipeline_config_from_json(rec.meta["pipeline_config"])
    sink = MemorySink()
    st = Replayer(rec, cfg, engine=engine).run_offline(sink)
    return sink.columns, st


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("url", ["sim://demo?rate=1000", "sim://random?rate=500&seed=3"])
def test_recorded_sim_run_replays_bit_for_bit(tmp_path, url, name) -> None:
    log = capture_sim(tmp_path, url, 4.0, CONFIGS[name])
    recorded = recorded_poses(log)
    assert recorded.n > 100  # the gestures drag: there are poses to compare
    replayed, st = _replayed(log)
    assert compare_poses(replayed, recorded) == (0, None, "")
    assert st.readings > 1000
    if name in ("default", "trackball-eye", "per-device"):
        assert st.batched > 0.9 * st.readings  # ... through the batch path
    if name == "rolling":
        assert st.batched == 0  # rolling drags round differently in batch: feed is used


def test_header_carries_the_config_exactly(tmp_path) -> None:
    cfg = CONFIGS["per-device"]
    log = capture_sim(tmp_path, "sim://circle?rate=200", 0.5, cfg)
    with open(log) as f:
        header, _ = iter_log(f, str(log))
    assert pipeline_config_from_json(header["meta"]["pipeline_config"]) == cfg
    assert header["meta"]["devices"][0]["id"] == "sim://circle"


def test_readable_log_replays_the_same(tmp_path) -> None:
    a = capture_sim(tmp_path, "sim://figure8?rate=1000", 2.0, name="a.jsonl")
    b = capture_sim(tmp_path, "sim://figure8?rate=1000", 2.0, name="b.jsonl", compact=False)
    assert b.read_text().count('"k":"rel"') > 1000 and '"k":"rels"' not in b.read_text()
    assert a.stat().st_size * 2 < b.stat().st_size
    ra, rb = recorded_poses(a), recorded_poses(b)
    assert compare_poses(ra, rb)[0] == 0  # the same run, whatever the layout
    assert compare_poses(_replayed(b)[0], rb)[0] == 0


def test_cli_replay_check_and_out_match_the_recording(tmp_path, capsys) -> None:
    log = capture_sim(tmp_path, "sim://demo?rate=1000", 3.0)
    out = tmp_path / "poses.jsonl"
    assert main(["-q", "replay", str(log), "--out", str(out), "--check"]) == 0
    err = capsys.readouterr().err
    assert "check: all" in err and "identical" in err
    # the pose file, line by line, is what the stream layer's own formatter writes
    expected = [pose_to_json(p) for p in _poses_of(log)]
    assert out.read_text().splitlines() == expected
    assert [pose_from_json(x) for x in expected[:50]] == _poses_of(log)[:50]


def _poses_of(log):
    from trackballd.controller import Pose

    return [
        Pose(p.seq, p.t_ns, p.device_id, p.target, RigTForm(p.t, Quat(*p.q)))
        for p in pose_record_list(log)
    ]


def test_npz_out_is_bit_exact(tmp_path) -> None:
    log = capture_sim(tmp_path, "sim://spin?rate=1000", 2.0)
    out = tmp_path / "poses.npz"
    assert main(["-q", "replay", str(log), "--out", str(out)]) == 0
    z = np.load(out)
    recs = pose_record_list(log)
    assert z["seq"].tolist() == [p.seq for p in recs]
    assert z["q"].view(np.int64).tolist() == np.array([p.q for p in recs]).view(np.int64).tolist()
    assert [str(z["devices"][i]) for i in z["device"]] == [p.device_id for p in recs]


def test_check_detects_a_different_config(tmp_path, capsys) -> None:
    log = capture_sim(tmp_path, "sim://demo?rate=500", 3.0)
    cfg = tmp_path / "other.toml"
    cfg.write_text("[profiles.default]\ngain = 1.5\n")
    assert main(["-q", "replay", str(log), "--out", str(tmp_path / "p.jsonl"), "--check",
                 "--config", str(cfg)]) == 1  # fmt: skip
    assert "poses differ" in capsys.readouterr().err


def _drive(rp: RecordingPipeline, readings, *, every: int = 400) -> None:
    """Feed readings, changing the scene now and then the way clients do."""
    steps = [
        lambda: rp.set_viewport(Viewport(800, 600, 45.0), RigTForm((0.0, 0.5, 5.0))),
        lambda: rp.select_target(0),
        lambda: rp.set_mode("trackball"),
        lambda: rp.reset(),
        lambda: rp.set_eye(RigTForm((0.1, 0.0, 3.0), Quat.from_axis_angle((0, 1, 0), 0.3))),
        lambda: rp.set_mode("rolling", "sim"),
        lambda: rp.select_target(1),
        lambda: rp.reload(replace(rp.pipeline.config, sphere_radius=0.4)),
        lambda: rp.set_viewport(Viewport(320, 240, 70.0, 0.5, 50.0)),
    ]
    for i, r in enumerate(readings):
        if i % every == every - 1 and steps:
            steps.pop(0)()
        rp.feed(r)


def test_controls_are_replayed_in_order_with_the_readings(tmp_path) -> None:
    dev = SimulatedDevice("demo", device_id="sim", rate_hz=1000, seed=2)
    readings = list(dev.generate(5.0))
    log = tmp_path / "controls.jsonl"
    cfg = PipelineConfig()
    with Recorder(log, cfg, autoflush=False) as rec:
        live = RecordingPipeline(Pipeline(cfg), rec)
        _drive(live, readings)
    with open(log) as f:
        ops = [r.op for _, r in iter_log(f, str(log))[1] if isinstance(r, ControlRecord)]
    assert ops == ["viewport", "target", "mode", "reset", "eye", "mode", "target", "config",
                   "viewport"]  # fmt: skip
    for engine in ("auto", "feed"):
        replayed, st = _replayed(log, engine)
        assert st.controls == 9
        assert compare_poses(replayed, recorded_poses(log))[0] == 0, engine


def test_daemon_style_viewport_record_replays(tmp_path) -> None:
    """The daemon records {"width", "height", "fovy"} (clip planes kept): replay keeps them."""
    cfg = PipelineConfig(viewport=Viewport(640, 480, 60.0, 0.25, 40.0))
    log = tmp_path / "d.jsonl"
    readings = list(SimulatedDevice("circle", device_id="s", rate_hz=500).generate(2.0))
    with Recorder(log, cfg, autoflush=False) as rec:
        pl = Pipeline(cfg)
        for i, r in enumerate(readings):
            if i == 300:
                pl.set_viewport(Viewport(1024, 768, 50.0, 0.25, 40.0))
                rec.control(
                    ControlRecord(1, "viewport", {"width": 1024, "height": 768, "fovy": 50.0})
                )
            rec.reading(r)
            rec.poses(pl.feed(r))
    replayed, _ = _replayed(log)
    assert compare_poses(replayed, recorded_poses(log))[0] == 0


def test_paced_replay_gives_the_offline_poses(tmp_path) -> None:
    from trackballd.devices.sim.device import VirtualClock

    log = capture_sim(tmp_path, "sim://circle?rate=1000", 1.5)
    rec = open_recording(log)
    cfg = pipeline_config_from_json(rec.meta["pipeline_config"])
    clock = VirtualClock(0)
    buf = io.StringIO()
    st = Replayer(rec, cfg).run_paced(JsonlPoseSink(buf), speed=2.0, clock=clock)
    lines = buf.getvalue().splitlines()
    assert lines == [pose_to_json(p) for p in _poses_of(log)]
    # 1.5 s recorded at speed 2 takes ~0.75 s of (virtual) time, never less
    assert 0.74e9 <= clock.monotonic_ns() <= 0.76e9
    assert st.readings > 1400
