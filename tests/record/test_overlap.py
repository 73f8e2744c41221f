"""Offline replay with the parser in a second thread (`run_offline(overlap=True)`; off by
default, see its docstring) gives the sequential path's poses bit for bit, and its errors
and read stats at the same place; the pose JSON lines that format each run of equal rows
once are byte for byte the old ones; the streamed .npz holds what np.savez writes. (How
fast it is, is `python -m bench replay`'s business, not a test's.)"""

from __future__ import annotations

import io
import threading

import numpy as np
import pytest

from trackballd.controller import PipelineConfig
from trackballd.devices.formats.logfile import encode_rel_block, header_line, render_records
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import RelativeMotion
from trackballd.errors import LogFormatError
from trackballd.record.configjson import pipeline_config_to_json
from trackballd.record.recorder import reset_control, target_control
from trackballd.record.replayer import (
    JsonlPoseSink,
    MemorySink,
    NpzPoseSink,
    PoseColumns,
    Replayer,
    _floats_json,
    _rows_json,
    compare_poses,
)
from trackballd.stream.jsonfmt import pose_to_json


def _rows(rng: np.random.Generator, n: int, t0: int, seq0: int) -> np.ndarray:
    rows = np.zeros((n, 7), np.int64)
    rows[:, 0] = t0 + np.arange(n) * 1_000_000
    rows[:, 1] = seq0 + np.arange(n)
    rows[:, 2:4] = rng.integers(-4, 5, (n, 2))
    rows[:, 6] = (np.arange(n) // 97) % 3 != 2  # drags with pauses between
    rows[rng.choice(n, n // 200, replace=False), 4] = 1  # wheel clicks
    return rows


def _log(tmp_path, cfg: PipelineConfig, *, bad_line: bool = False):
    """Two devices taking turns in compact blocks, readable readings between, controls."""
    rng = np.random.default_rng(5)
    lines = [header_line({"producer": "test", "pipeline_config": pipeline_config_to_json(cfg)})]
    t, seq = 10**12, 1
    for k in range(40):
        dev = "a" if k % 3 else "b"
        rows = _rows(rng, int(rng.integers(10, 400)), t, seq)
        for i in range(0, len(rows), 50):
            lines.append(encode_rel_block(dev, rows[i : i + 50]))
        t, seq = int(rows[-1, 0]) + 1_000_000, int(rows[-1, 1]) + 1
        if k % 7 == 3:
            loose = [
                RelativeMotion(2, -1, 0, 0, 1, t_ns=t + i * 1_000_000, seq=seq + i, device_id=dev)
                for i in range(5)
            ]
            lines.append(render_records(loose, compact=False))
            t, seq = t + 5_000_000, seq + 5
        if k == 11:
            lines.append(render_records([reset_control(t)], compact=False))
        if k == 23:
            lines.append(render_records([target_control(t, 0)], compact=False))
        if bad_line and k == 30:
            lines.append('{"this is": not json\n')
    path = tmp_path / "run.jsonl"
    path.write_text("".join(lines))
    return path


def _replay(path, cfg, *, overlap: bool, engine: str = "auto", max_run: int = 1 << 20):
    sink = MemorySink()
    rp = Replayer(open_recording(path), cfg, engine=engine, max_run=max_run)
    st = rp.run_offline(sink, overlap=overlap)
    return sink.columns, st


MODES = [True, "thread", "process"]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("max_run", [64, 333, 1 << 20])
@pytest.mark.parametrize("engine", ["auto", "batch", "feed"])
def test_overlapped_replay_is_bit_identical_to_sequential(tmp_path, engine, max_run, mode) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    seq_cols, seq_st = _replay(path, cfg, overlap=False, engine=engine, max_run=max_run)
    ov_cols, ov_st = _replay(path, cfg, overlap=mode, engine=engine, max_run=max_run)
    assert seq_cols.n > 1000
    assert compare_poses(ov_cols, seq_cols) == (0, None, "")
    assert (ov_st.readings, ov_st.controls, ov_st.batched, ov_st.fed) == (
        seq_st.readings,
        seq_st.controls,
        seq_st.batched,
        seq_st.fed,
    )
    assert ov_st.controls == 2


def test_overlapped_auto_matches_feed_reference(tmp_path) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    ref, _ = _replay(path, cfg, overlap=False, engine="feed")
    got, st = _replay(path, cfg, overlap=True, engine="auto", max_run=1000)
    assert st.batched > 0
    assert compare_poses(got, ref) == (0, None, "")


def test_a_bad_line_fails_at_the_same_place_in_every_mode(tmp_path) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg, bad_line=True)
    errors = []
    for overlap in (False, *MODES):
        with pytest.raises(LogFormatError) as ei:
            _replay(path, cfg, overlap=overlap)
        errors.append(str(ei.value))
    assert len(set(errors)) == 1 and "not valid JSON" in errors[0]
    assert not [t for t in threading.enumerate() if t.name == "replay parser"]


@pytest.mark.parametrize("mode", MODES)
def test_skipped_lines_and_progress_come_back_from_the_parser(tmp_path, mode) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg, bad_line=True)
    runs = {}
    for overlap in (False, mode):
        seen: list[float] = []
        rec = open_recording(path, skip_bad=True)
        rp = Replayer(rec, cfg, progress=lambda f, n, seen=seen: seen.append(f))
        cols = MemorySink()
        st = rp.run_offline(cols, overlap=overlap)
        runs[overlap] = (st.skipped, rec.stats.records, cols.columns)
        assert seen == sorted(seen) and 0.0 < seen[-2] <= 1.0 and seen[-1] == 1.0
    (sk0, n0, c0), (sk1, n1, c1) = runs.values()
    assert len(sk0) == 1 and sk1 == sk0 and n1 == n0 > 1000
    assert compare_poses(c1, c0) == (0, None, "")


@pytest.mark.parametrize("mode", MODES)
def test_a_failing_sink_stops_the_parser(tmp_path, mode) -> None:
    class Full(MemorySink):
        def add_batch(self, pb) -> None:
            raise OSError("disk full")

    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    rp = Replayer(open_recording(path), cfg, max_run=64)
    with pytest.raises(OSError, match="disk full"):
        rp.run_offline(Full(), overlap=mode)
    assert not [t for t in threading.enumerate() if t.name == "replay parser"]


def test_an_unknown_overlap_mode_is_refused(tmp_path) -> None:
    cfg = PipelineConfig()
    rp = Replayer(open_recording(_log(tmp_path, cfg)), cfg)
    with pytest.raises(ValueError, match="overlap must be"):
        rp.run_offline(MemorySink(), overlap="fibers")


def test_runs_of_equal_rows_format_as_each_row_alone() -> None:
    a = np.array(
        [[0.0, 1.5, -2.0]] * 3
        + [[-0.0, 1.5, -2.0], [0.1, 1e-07, 3e20], [0.1, 1e-07, 3e20], [0.0, 1.5, -2.0]]
        + [[1.0 / 3, 2.0, 5.0]] * 9
    )
    assert _rows_json(a) == _floats_json(a)
    assert _rows_json(a)[3] == "-0.0,1.5,-2.0"  # -0.0 is not folded into 0.0
    assert _rows_json(a[:1]) == _floats_json(a[:1])
    assert _rows_json(np.empty((0, 3))) == []
    with pytest.raises(Exception, match="NaN"):
        _rows_json(np.array([[1.0, 2.0, np.nan]] * 4))


def test_jsonl_sink_lines_are_pose_to_json_of_each_pose(tmp_path) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    buf = io.StringIO()
    cols = PoseColumns()

    class Both(JsonlPoseSink):
        def add_batch(self, pb) -> None:
            cols.add_batch(pb)
            super().add_batch(pb)

        def add_poses(self, poses) -> None:
            cols.add_poses(poses)
            super().add_poses(poses)

    Replayer(open_recording(path), cfg).run_offline(Both(buf))
    lines = buf.getvalue().splitlines()
    a = cols.arrays()
    assert len(lines) == cols.n > 1000
    from trackballd.controller import Pose
    from trackballd.geometry import Quat, RigTForm

    for i in range(0, cols.n, 97):
        p = Pose(
            int(a["seq"][i]),
            int(a["t_ns"][i]),
            cols.devices[int(a["device"][i])],
            int(a["target"][i]),
            RigTForm(tuple(a["t"][i].tolist()), Quat(*a["q"][i].tolist())),
        )
        assert lines[i] == pose_to_json(p)


@pytest.mark.parametrize("devices", [2, 0])
def test_npz_sink_streams_what_np_savez_writes(tmp_path, devices) -> None:
    """The .npz is written column by column from the sink's chunks; np.savez of the joined
    arrays is the reference: the same members in the same order, dtypes, shapes, bits."""
    cfg = PipelineConfig()
    out = tmp_path / "streamed.npz"
    sink = NpzPoseSink(out)
    if devices:
        Replayer(open_recording(_log(tmp_path, cfg)), cfg).run_offline(sink)
        assert len(sink.columns.chunks()["q"]) > 10  # batches and loose poses, many chunks
    sink.close()
    ref = tmp_path / "ref.npz"
    np.savez(ref, devices=np.array(sink.columns.devices, dtype=str), **sink.columns.arrays())
    with np.load(out) as got, np.load(ref) as want:
        assert list(got.keys()) == list(want.keys())
        for k in want:
            assert got[k].dtype == want[k].dtype and got[k].shape == want[k].shape, k
            assert got[k].tobytes() == want[k].tobytes(), k
        assert len(got["q"]) == sink.columns.n
