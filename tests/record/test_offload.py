"""The batch path's vector pass in the parser process (`run_offline(overlap="process")`
with a sink that keeps its arrays, record/forked.py's jobs): the poses are those of one
process bit for bit however the jobs go (the child, this process when the ring or the
table is full, this process when the child cannot or dies), and a replay cut short keeps
whole poses for what it replayed."""

from __future__ import annotations

import io
import os
import signal
from dataclasses import replace

import numpy as np
import pytest

from trackballd.controller import EYE_TARGET, MappingConfig, Pipeline, PipelineConfig
from trackballd.controller import RelativeBatch as RB
from trackballd.controller.batch import run_batch
from trackballd.devices.formats.logfile import encode_rel_block, header_line
from trackballd.devices.formats.replay import open_recording
from trackballd.errors import RecordingError
from trackballd.record import forked
from trackballd.record.configjson import pipeline_config_to_json
from trackballd.record.replayer import (
    JsonlPoseSink,
    MemorySink,
    NpzPoseSink,
    PoseColumns,
    Replayer,
    TeeSink,
    compare_poses,
)

from .test_forked import _no_children
from .test_overlap import _log

CONFIGS = {
    "arcball": PipelineConfig(),
    "trackball, hyperbolic": PipelineConfig(
        mapping=MappingConfig(mode="trackball"), sphere_mapping="hyperbolic"
    ),
    "the eye": PipelineConfig(target=EYE_TARGET),
    "swapped axes, gain 2.5": PipelineConfig(mapping=MappingConfig(swap_xy=True, gain=2.5)),
}


def _rows(n: int, seed: int) -> np.ndarray:
    """A brisk spin in drags of 200-3000 readings, hover between, wheel clicks: a rim
    crossing every few dozen readings (bench_replay's hour, shorter)."""
    rng = np.random.default_rng(seed)
    rows = np.zeros((n, 7), np.int64)
    rows[:, 0] = 10**12 + np.arange(n) * 1_000_000
    rows[:, 1] = np.arange(1, n + 1)
    v = 4.0 * np.tanh(np.cumsum(rng.normal(0.0, 0.25, (n, 2)), axis=0) / 4.0)
    rows[:, 2:4] = np.rint(v)
    i, hold = 0, True
    while i < n:
        k = int(rng.integers(200, 3000))
        rows[i : i + k, 6] = int(hold)
        i, hold = i + k, not hold
    rows[rng.choice(n, n // 5000, replace=False), 4] = 1
    return rows


def _spin_log(tmp_path, cfg: PipelineConfig, n: int = 120_000):
    path = tmp_path / "spin.jsonl"
    rows = _rows(n, 4)
    lines = [header_line({"pipeline_config": pipeline_config_to_json(cfg)})]
    lines += [encode_rel_block("m", rows[i : i + 50]) for i in range(0, n, 50)]
    path.write_text("".join(lines))
    return path


def _replay(path, cfg, overlap, sink=None, **kw):
    sink = MemorySink() if sink is None else sink
    st = Replayer(open_recording(path), cfg, **kw).run_offline(sink, overlap=overlap)
    return sink, st


@pytest.mark.parametrize("name", list(CONFIGS))
def test_offloaded_rotations_are_one_process_bit_for_bit(tmp_path, name) -> None:
    cfg = CONFIGS[name]
    path = _spin_log(tmp_path, cfg)
    ref, st0 = _replay(path, cfg, False)
    got, st1 = _replay(path, cfg, "process")
    assert compare_poses(got.columns, ref.columns) == (0, None, "") and ref.columns.n > 50_000
    assert st0.offloaded == 0 and st1.offloaded > 0  # the child did compute them
    assert _no_children()


@pytest.mark.parametrize(("job_bytes", "job_slots"), [(150_000, 256), (1 << 22, 2)])
def test_a_full_ring_or_table_computes_here(tmp_path, monkeypatch, job_bytes, job_slots) -> None:
    # small runs (max_run 2000) make small jobs: a ring of a few of them wraps round, and
    # the ones without room (or a place in the table) are computed in this process
    monkeypatch.setattr(forked, "JOB_BYTES", job_bytes)
    monkeypatch.setattr(forked, "JOB_SLOTS", job_slots)
    kept = []
    close = forked.ForkedSegments.close

    def counting(self):
        close(self)
        kept.append((self.offloaded, self.refused, self._posted))

    monkeypatch.setattr(forked.ForkedSegments, "close", counting)
    cfg = CONFIGS["the eye"]
    for path in (_spin_log(tmp_path, cfg, 60_000), _log(tmp_path, cfg)):
        ref, _ = _replay(path, cfg, False, max_run=2000)
        got, st = _replay(path, cfg, "process", max_run=2000)
        assert compare_poses(got.columns, ref.columns) == (0, None, "")
        assert st.offloaded > 0
    offloaded, refused, posted = kept[0]
    assert offloaded == posted > 0  # every job posted was done by the child
    assert refused > 0  # and some found no room: done here


def test_a_job_the_child_cannot_do_is_done_here(tmp_path, monkeypatch) -> None:
    parent = os.getpid()
    run_job = forked._run_job

    def failing_in_the_child(ring, off):
        if os.getpid() != parent:
            raise MemoryError("no memory in the child")
        run_job(ring, off)

    monkeypatch.setattr(forked, "_run_job", failing_in_the_child)
    cfg = CONFIGS["arcball"]
    path = _spin_log(tmp_path, cfg, 40_000)
    ref, _ = _replay(path, cfg, False)
    got, st = _replay(path, cfg, "process")
    assert compare_poses(got.columns, ref.columns) == (0, None, "")
    assert st.offloaded == 0


def _pipeline_through(fs, cfg, rows):
    """run_batch on `rows` (one device, runs of 20 000) with fs as the offload."""
    pl = Pipeline(cfg)
    out = []
    for i in range(0, len(rows), 20_000):
        r = rows[i : i + 20_000]
        out.append(run_batch(pl, RB("m", r[:, 0], r[:, 2], r[:, 3], r[:, 4], r[:, 6]), fs))
    return out


def test_jobs_of_a_child_that_died_are_done_here(tmp_path) -> None:
    # the child stopped (it serves no job) and then killed: close() computes every job
    # posted from the ring, and the poses are whole
    cfg = CONFIGS["trackball, hyperbolic"]
    path = _spin_log(tmp_path, cfg, 1000)
    rp = Replayer(open_recording(path), cfg)
    fs = forked.ForkedSegments(rp._segments, rp.recording.stats, rp.recording.fraction,
                               offload=True)  # fmt: skip
    assert fs.pid is not None
    os.kill(fs.pid, signal.SIGSTOP)
    rows = _rows(200_000, 9)
    got = _pipeline_through(fs, cfg, rows)
    assert fs._posted > 10
    os.kill(fs.pid, signal.SIGKILL)
    fs.close()
    assert fs.kept == fs._posted and fs.offloaded == 0 and _no_children()
    pl = Pipeline(cfg)
    want = [pl.feed_batch(RB("m", r[:, 0], r[:, 2], r[:, 3], r[:, 4], r[:, 6]))
            for r in (rows[i : i + 20_000] for i in range(0, len(rows), 20_000))]  # fmt: skip
    for a, b in zip(got, want, strict=True):
        assert a.q.tobytes() == b.q.tobytes() and a.t.tobytes() == b.t.tobytes()


def test_a_replay_stopped_early_keeps_whole_poses(tmp_path) -> None:
    cfg = CONFIGS["arcball"]
    path = _spin_log(tmp_path, cfg)
    ref, _ = _replay(path, cfg, False, max_run=4096)
    runs = []
    sink = MemorySink()
    st = Replayer(open_recording(path), cfg, max_run=4096).run_offline(
        sink, overlap="process", should_stop=lambda: len(runs) > 12 or bool(runs.append(1))
    )
    n = sink.columns.n
    assert 0 < st.readings < 120_000 and n > 0 and st.offloaded > 0
    a, b = sink.columns.arrays(), ref.columns.arrays()
    for k in a:
        assert np.array_equal(a[k].view(np.int64), b[k][:n].view(np.int64)), k
    assert _no_children()


def test_a_child_killed_mid_replay_is_an_error_and_the_poses_so_far_are_whole(
    tmp_path,
) -> None:
    cfg = CONFIGS["arcball"]
    path = _spin_log(tmp_path, cfg)
    ref, _ = _replay(path, cfg, False, max_run=4096)
    sink = MemorySink()
    runs = []

    def kill_the_child() -> bool:
        runs.append(1)
        if len(runs) == 5:
            with open(f"/proc/{os.getpid()}/task/{os.getpid()}/children") as f:
                for pid in f.read().split():
                    os.kill(int(pid), signal.SIGKILL)
        return False

    if not os.path.exists("/proc/self/task"):
        pytest.skip("needs Linux /proc")
    rp = Replayer(open_recording(path), cfg, max_run=4096)
    with pytest.raises(RecordingError, match="killed by signal 9"):
        rp.run_offline(sink, overlap="process", should_stop=kill_the_child)
    n = sink.columns.n
    assert n > 0
    a, b = sink.columns.arrays(), ref.columns.arrays()
    for k in a:
        assert np.array_equal(a[k].view(np.int64), b[k][:n].view(np.int64)), k
    assert _no_children()


def test_only_sinks_that_keep_their_arrays_get_poses_completed_later(tmp_path) -> None:
    # JSON lines are written as the poses come: their rotations are computed at once
    assert MemorySink.keeps_arrays and NpzPoseSink.keeps_arrays
    assert not getattr(JsonlPoseSink, "keeps_arrays", False)
    assert TeeSink(MemorySink(), NpzPoseSink(tmp_path / "x.npz")).keeps_arrays
    assert not TeeSink(MemorySink(), JsonlPoseSink(io.StringIO())).keeps_arrays
    cfg = CONFIGS["arcball"]
    path = _spin_log(tmp_path, cfg, 30_000)
    texts = []
    for overlap in (False, "process"):
        buf = io.StringIO()
        _, st = _replay(path, cfg, overlap, JsonlPoseSink(buf))
        texts.append(buf.getvalue())
        assert st.offloaded == 0
    assert texts[0] == texts[1] and texts[0].count("\n") > 10_000


def test_engine_feed_offloads_nothing(tmp_path) -> None:
    cfg = replace(CONFIGS["arcball"])
    path = _spin_log(tmp_path, cfg, 5000)
    got, st = _replay(path, cfg, "process", engine="feed")
    ref, _ = _replay(path, cfg, False, engine="feed")
    assert st.offloaded == 0 and compare_poses(got.columns, ref.columns) == (0, None, "")
    assert isinstance(got.columns, PoseColumns)


def test_jobs_go_to_the_child_as_plain_numbers_and_come_back_the_same() -> None:
    import mmap

    m9 = tuple(float(x) for x in np.linspace(-1, 1, 9))
    jobs = [
        ((True, False, True, 14400.0, 1 / 120, 1.0, -1.0, ()), 10, 20, 5, 17,
         [3, -4, 0.5, -0.25, 0, 0, 9, 2, 1e-300, -0.0, 4, 1], [1.0, 0.0, -0.0, 5e-324]),
        ((False, True, False, 1.5, 0.8, -2.5, 2.5, m9), 20, 31, 17, 40,
         [2**52, -(2**52), 0.1, 0.2, 0, 0], [0.5] * 8),
    ]  # fmt: skip
    blob = forked._pack_jobs(jobs, 4, 2)
    ring = mmap.mmap(-1, len(blob) + 8)
    ring[8 : 8 + len(blob)] = blob
    got = forked._unpack_jobs(ring, 8)
    want = [(k, a - 4, b - 4, i - 2, j - 2, s, b_) for k, a, b, i, j, s, b_ in jobs]
    assert [g[:5] for g in got] == [w[:5] for w in want]
    for g, w in zip(got, want, strict=True):  # to the bit: -0.0, subnormals
        # the segments and rotations as float64 arrays (views of the ring, no float each)
        assert g[5].dtype == g[6].dtype == np.float64
        assert g[5].tobytes() == np.array(w[5], np.float64).tobytes()
        assert g[6].tobytes() == np.array(w[6], np.float64).tobytes()
        assert np.array(g[0][3:7] + g[0][7]).tobytes() == np.array(w[0][3:7] + w[0][7]).tobytes()
        assert all(type(x) is bool for x in g[0][:3])
