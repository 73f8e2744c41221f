"""The offline replay's parser in a forked child (`run_offline(overlap="process")`,
record/forked.py): the segments, poses, errors, skipped lines and recorded poses of the
one-process path, through shared-memory slots or the pipe; Ctrl-C reaches the parent only;
a child that dies is an error, not a hang; no child is left behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from trackballd.controller import PipelineConfig
from trackballd.devices.formats.logfile import (
    LogWriter,
    encode_pose_block,
    encode_rel_block,
    header_line,
)
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import RelativeMotion
from trackballd.errors import LogFormatError, RecordingError
from trackballd.record import forked
from trackballd.record.configjson import pipeline_config_to_json
from trackballd.record.replayer import (
    MemorySink,
    PoseColumns,
    Replayer,
    compare_poses,
)

from ..cli.conftest import cli_env
from .test_overlap import _log


def _no_children() -> bool:
    try:
        return os.waitpid(-1, os.WNOHANG) == (0, 0) and False
    except ChildProcessError:
        return True


def _replay(path, cfg, overlap, **kw):
    rec = open_recording(path, skip_bad=kw.pop("skip_bad", False))
    sink = MemorySink()
    st = Replayer(rec, cfg, **kw).run_offline(sink, overlap=overlap)
    return sink.columns, st, rec


def _segments(path, cfg, max_run):
    rp = Replayer(open_recording(path), cfg, max_run=max_run)
    return rp, list(rp._segments())


@pytest.mark.parametrize(("slots", "slot_bytes"), [(8, 4 << 20), (1, 4096), (2, 56 * 100)])
def test_the_child_hands_over_the_segments_of_one_process(
    tmp_path, monkeypatch, slots, slot_bytes
) -> None:
    # one slot: the child waits for every release; small slots: big runs go by the pipe
    monkeypatch.setattr(forked, "SLOTS", slots)
    monkeypatch.setattr(forked, "SLOT_BYTES", slot_bytes)
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    rp, want = _segments(path, cfg, 333)
    got = []
    fs = forked.ForkedSegments(rp._segments, rp.recording.stats, rp.recording.fraction)
    fractions = []
    for kind, a, b in fs:
        # a slot's arrays are valid until the next segment is asked for: copy them
        got.append((kind, a, b.copy() if kind == "rows" else b))
        fractions.append(fs.fraction())
    assert len(got) == len(want) > 20
    for (k1, a1, b1), (k2, a2, b2) in zip(got, want, strict=True):
        assert (k1, a1) == (k2, a2)
        if k1 == "rows":
            assert b1.dtype == b2.dtype and np.array_equal(b1, b2)
        else:
            assert b1 == b2
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert fs.pid is None and _no_children()


@pytest.mark.parametrize("engine", ["auto", "batch", "feed"])
def test_process_replay_is_bit_identical_to_one_process(tmp_path, engine) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    ref, st0, _ = _replay(path, cfg, False, engine=engine, max_run=500)
    got, st1, _ = _replay(path, cfg, "process", engine=engine, max_run=500)
    assert compare_poses(got, ref) == (0, None, "") and ref.n > 1000
    assert (st1.readings, st1.controls, st1.batched, st1.fed) == (
        st0.readings, st0.controls, st0.batched, st0.fed,
    )  # fmt: skip
    assert _no_children()


def _truncated(tmp_path, cfg):
    path = _log(tmp_path, cfg)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])  # the last line cut off mid-block
    return path


@pytest.mark.parametrize("skip_bad", [False, True])
def test_a_truncated_or_bad_log_ends_as_with_one_process(tmp_path, skip_bad) -> None:
    cfg = PipelineConfig()
    for path in (_truncated(tmp_path, cfg), _log(tmp_path, cfg, bad_line=True)):
        outs = []
        for overlap in (False, "process"):
            if skip_bad:
                cols, st, rec = _replay(path, cfg, overlap, skip_bad=True)
                outs.append((st.skipped, rec.stats.records, st.readings, cols))
            else:
                with pytest.raises(LogFormatError) as ei:
                    _replay(path, cfg, overlap)
                outs.append((str(ei.value), ei.value.path, ei.value.line))
        if skip_bad:
            (sk0, n0, r0, c0), (sk1, n1, r1, c1) = outs
            assert len(sk0) == 1 and (sk1, n1, r1) == (sk0, n0, r0)
            assert compare_poses(c1, c0) == (0, None, "")
        else:
            assert outs[0] == outs[1]
        assert _no_children()


def test_recorded_poses_come_through_for_check(tmp_path) -> None:
    cfg = PipelineConfig()
    rng = np.random.default_rng(3)
    lines = [header_line({"pipeline_config": pipeline_config_to_json(cfg)})]
    for k in range(6):
        rows = np.zeros((200, 7), np.int64)
        rows[:, 0] = 10**12 + (k * 200 + np.arange(200)) * 10**6
        rows[:, 1] = k * 200 + np.arange(200) + 1
        rows[:, 2:4] = rng.integers(-3, 4, (200, 2))
        rows[:, 6] = 1
        lines.append(encode_rel_block("m", rows))
        poses = np.zeros(3, dtype=[("seq", "<i8"), ("t_ns", "<i8"), ("target", "<i8"),
                                   ("t", "<f8", (3,)), ("q", "<f8", (4,))])  # fmt: skip
        poses["seq"] = [k * 3 + 1, k * 3 + 2, k * 3 + 3]
        poses["q"] = rng.normal(size=(3, 4))
        lines.append(encode_pose_block("m", poses))
    path = tmp_path / "poses.jsonl"
    path.write_text("".join(lines))
    got = {}
    for overlap in (False, "process"):
        for keep in (True, False):
            recorded = PoseColumns() if keep else None
            rp = Replayer(open_recording(path), cfg, recorded=recorded)
            st = rp.run_offline(MemorySink(), overlap=overlap)
            got[overlap, keep] = (st.recorded_poses, recorded.arrays() if recorded else None)
    assert {v[0] for v in got.values()} == {18}
    a, b = got[False, True][1], got["process", True][1]
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_a_child_that_dies_is_an_error_not_a_hang(tmp_path) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    rp = Replayer(open_recording(path), cfg, max_run=64)
    fs = forked.ForkedSegments(rp._segments, rp.recording.stats, rp.recording.fraction)
    pid = fs.pid
    assert pid is not None
    next(fs)
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(RecordingError, match="killed by signal 9"):
        for _ in fs:
            pass
    assert _no_children()


def test_ctrl_c_reaches_the_parent_only(tmp_path) -> None:
    # SIGINT to the child (a terminal's Ctrl-C goes to the whole process group) is
    # ignored there: the parent decides when to stop, as with one process
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    rp, want = _segments(path, cfg, 64)
    fs = forked.ForkedSegments(rp._segments, rp.recording.stats, rp.recording.fraction)
    assert fs.pid is not None
    os.kill(fs.pid, signal.SIGINT)
    assert sum(1 for _ in fs) == len(want)


def test_stopping_early_ends_the_child(tmp_path) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    asked = []
    rp = Replayer(open_recording(path), cfg, max_run=64)
    st = rp.run_offline(MemorySink(), overlap="process", should_stop=lambda: len(asked) > 3
                        or bool(asked.append(1)))  # fmt: skip
    assert 0 < st.readings < 5000
    assert _no_children()


def test_auto_forks_for_a_big_log_with_a_core_to_spare(tmp_path, monkeypatch) -> None:
    from trackballd.record import replayer

    cfg = PipelineConfig()
    small = open_recording(_log(tmp_path, cfg))
    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {0, 1}, raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.2, 0.2, 0.2))
    assert Replayer(small, cfg)._overlap("auto") == ""  # too small to pay
    monkeypatch.setattr(replayer, "FORK_MIN_BYTES", 1)
    assert Replayer(small, cfg)._overlap("auto") == "process"
    monkeypatch.setattr(os, "getloadavg", lambda: (2.3, 0.2, 0.2))  # both cores busy
    assert Replayer(small, cfg)._overlap("auto") == ""
    monkeypatch.setattr(os, "getloadavg", lambda: (0.2, 0.2, 0.2))
    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {0})  # one core
    assert Replayer(small, cfg)._overlap("auto") == ""


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(x) for x in f.read().split()]
    except OSError:
        return []


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc")
def test_cli_offline_replay_interrupted_with_its_parser_in_a_child(tmp_path) -> None:
    # a readable log (one JSON object a reading parses ~50x slower than blocks), two
    # devices taking turns (a run each turn): the replay is still parsing when Ctrl-C
    # comes. Its second line is bad: the child's
    # warning about it (--skip-bad) says it is parsing.
    log = tmp_path / "big.jsonl"
    meta = {"pipeline_config": pipeline_config_to_json(PipelineConfig())}
    n = 60_000
    with LogWriter(log, meta, compact=False) as w:
        for i in range(n):
            w.append(RelativeMotion(3, (i // 7) % 5 - 2, buttons=1, t_ns=10**9 + i * 10**6,
                                    seq=i + 1, device_id="ab"[i // 2000 % 2]))  # fmt: skip
    head, rest = log.read_bytes().split(b"\n", 1)
    log.write_bytes(head + b"\n{not json\n" + rest)
    out = tmp_path / "p.npz"
    p = subprocess.Popen(
        [sys.executable, "-m", "trackballd", "replay", str(log), "--out", str(out),
         "--skip-bad", "--parallel", "on"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=cli_env(tmp_path),
        start_new_session=True,
    )  # fmt: skip
    try:
        assert p.stderr is not None
        line = p.stderr.readline()
        assert ":2: skipped:" in line, line
        kids = _children(p.pid)
        assert kids, "the replay did not fork its parser"
        os.killpg(p.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        _out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
        p.wait()
    assert p.returncode == 130, err
    assert "interrupted by SIGINT: replayed" in err and "Traceback" not in err
    assert "skipped 1 bad line(s)" in err
    for k in kids:  # reaped: gone, not a zombie
        assert not os.path.exists(f"/proc/{k}")
    with np.load(out) as z:  # what was replayed before Ctrl-C is written, whole
        assert 0 < len(z["q"]) < n


def test_cli_parallel_on_and_off_write_the_same_npz(tmp_path) -> None:
    log = _log(tmp_path, PipelineConfig())
    outs = {}
    for mode in ("on", "off"):
        out = tmp_path / f"{mode}.npz"
        p = subprocess.run(
            [sys.executable, "-m", "trackballd", "replay", str(log), "--out", str(out),
             "--parallel", mode],
            capture_output=True, text=True, env=cli_env(tmp_path), timeout=120,
        )  # fmt: skip
        assert p.returncode == 0, p.stderr
        with np.load(out) as z:
            outs[mode] = {k: z[k] for k in z}
    assert list(outs["on"]) == list(outs["off"])
    for k, v in outs["off"].items():
        assert v.dtype == outs["on"][k].dtype and np.array_equal(v, outs["on"][k]), k
    assert len(outs["on"]["q"]) > 1000


_DATA = Path(__file__).resolve().parents[1] / "data"
_OTHERS = sorted(
    [*_DATA.glob("hid/recordings/*.hid"), *_DATA.glob("evdev/*.evemu"),
     *_DATA.glob("evdev/*.libinput.yaml"), *_DATA.glob("serial/*.serialrec")]
)  # fmt: skip


@pytest.mark.parametrize("path", _OTHERS, ids=lambda p: p.name)
def test_other_formats_replay_the_same_through_the_child(path) -> None:
    # absolute, touch, status and button readings go through the pipe as log lines
    from trackballd.cli.record_cmds import replay_config

    rec = open_recording(path, skip_bad=True)
    cfg, _ = replay_config(rec, None)
    got = {}
    for overlap in (False, "process"):
        rec = open_recording(path, skip_bad=True)
        sink = MemorySink()
        st = Replayer(rec, cfg).run_offline(sink, overlap=overlap)
        got[overlap] = (sink.columns, st.readings, st.skipped, st.bad_reports)
    (c0, *s0), (c1, *s1) = got.values()
    assert s1 == s0
    assert compare_poses(c1, c0) == (0, None, "")


def test_without_a_process_to_spare_it_parses_in_this_one(tmp_path, monkeypatch) -> None:
    cfg = PipelineConfig()
    path = _log(tmp_path, cfg)
    ref, _, _ = _replay(path, cfg, False)

    def no_fork() -> int:
        raise BlockingIOError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(os, "fork", no_fork)
    got, st, _ = _replay(path, cfg, "process")
    assert compare_poses(got, ref) == (0, None, "") and st.readings > 1000
