"""Replaying a recording through the pipeline: offline (as fast as possible) or paced.

Offline, consecutive relative readings of one device (and no control or
other reading between them) form a run. A run goes through the controller's
batch path (`Pipeline.feed_batch`) or reading by reading through `feed`:

    engine   relative runs through                     poses
    auto     feed_batch after the run's first reading   bit for bit what feed gives
             (fed); feed for runs shorter than 64
             and when the device's mapping is (or
             can become) "rolling"
    batch    feed_batch always                          rolling drags differ from feed
                                                        in the last bits (< 1e-12); with
                                                        devices taking turns, whole drags
                                                        can differ (see below)
    feed     feed                                       bit for bit (the reference)

`auto` is the default. The batch path was measured against feed on every
built-in relative gesture x {arcball, trackball} x {clamp, hyperbolic} x
{object, eye} x gains and always-drag: identical to the last bit; rolling
drags multiply per-reading rotations in a blocked order and so round
differently (tests/record/test_engines.py keeps checking both claims). And
when another device (or a control) has taken the manipulator's drag, `feed`
re-begins this device's drag on any reading with its buttons held, even one
without motion, where `feed_batch` waits for the first moving reading; so
`auto` feeds the first reading of every run, after which this device's drag
is the current one and stays so for the rest of the run (only its own button
edges, handled by `feed` inside `feed_batch`, can change that).
Everything else (absolute and 6-DOF readings, status, controls) goes through
`feed` / `apply_control`, as live. A reading that `feed` rejects is skipped
and counted, as the daemon does.

Poses keep the recorded timestamps, so a paced replay gives the same poses as
an offline one.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
import time
from bisect import bisect_left
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from itertools import accumulate
from typing import IO, Any, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..controller import Pipeline, PipelineConfig, Pose, PoseBatch, RelativeBatch
from ..controller.batch import run_batch
from ..devices.base import Clock, SystemClock
from ..devices.formats.logfile import (
    ControlRecord,
    PoseBlock,
    PoseRecord,
    RelBlock,
    RelRun,
    decode_rel_columns,
)
from ..devices.formats.replay import Pacer, Recording
from ..devices.readings import RelativeMotion
from ..errors import LogFormatError, RecordingError, TrackballdError
from .forked import ForkedSegments, PoseCount
from .npzfile import write_npz

log = logging.getLogger(__name__)
T = TypeVar("T")

ENGINES = ("auto", "batch", "feed")
MAX_RUN = 1 << 16  # readings per feed_batch call: bounds memory, keeps the arrays in cache,
# lets progress move and the parser thread run ahead (1 << 20 took ~20 % more CPU here)
_FEED_CHUNK = 1 << 14
_MIN_BATCH = 64  # shorter runs (devices taking turns) are faster through feed, and exact
_ROWS = "rows"
_ITEM = "item"
_AHEAD = 8  # parsed segments the parser may be ahead of the pipeline (bounds memory)
_END = object()


def _overlapped(gen: Iterator[T]) -> Generator[T, None, None]:
    """`gen` run in a thread, its values handed over in order through a bounded queue.

    An exception in `gen` is raised here, at its place in the order; closing this
    generator (the consumer stopped early) stops the thread at its next value."""
    import queue  # (here: only this mode needs it)

    q: queue.Queue[Any] = queue.Queue(_AHEAD)
    stop = threading.Event()

    def put(v: Any) -> bool:
        while not stop.is_set():
            try:
                q.put(v, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for v in gen:
                if not put((True, v)):
                    return
        except BaseException as e:  # handed to the consumer, raised there
            put((False, e))
            return
        put((False, _END))

    th = threading.Thread(target=work, name="replay parser", daemon=True)
    th.start()
    try:
        while True:
            ok, v = q.get()
            if ok:
                yield v
            elif v is _END:
                return
            else:
                raise v
    finally:
        stop.set()
        th.join()


FORK_MIN_BYTES = 4 << 20  # a log this big (~20 min at 1 kHz) parses in a child by default


def _fork_pays(rec: Recording) -> bool:
    """Whether `overlap="auto"` forks the parser: a big enough log, a second core for
    this process, cores not all busy with others, and no other thread (a forked child
    gets only the forking thread, and any lock another one held stays held)."""
    if not hasattr(os, "fork") or threading.active_count() > 1:
        return False
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        big = os.path.getsize(rec.path) >= FORK_MIN_BYTES
    except (OSError, TypeError, ValueError):
        return False
    # and the cores not all busy with others over the last minute: on this 2-core VM the
    # child paid at load 1.1 (0.93 s against 1.27 s) and 1.8 (1.62 s against 1.79 s),
    # and only took time from the pipeline at 3.3 (2.10 s against 1.86 s)
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = 0.0
    return big and cores >= 2 and load < cores


def batch_is_exact(config: PipelineConfig, initial: PipelineConfig, device_id: str) -> bool:
    """Whether the batch path gives feed's poses bit for bit for this device's next run:
    not in rolling mode, and no button can switch it there (toggle_mode, or a reset back
    to an initial rolling mapping)."""
    for cfg in (config, initial):
        m = cfg.mapping_for(device_id)
        if m.mode == "rolling" or m.buttons.toggle_mode:
            return False
    return True


# ----- pose columns and sinks -----------------------------------------------------------


_COLUMNS = ("seq", "t_ns", "target", "t", "q", "device")


class PoseColumns:
    """Poses as arrays, appended chunk by chunk (device ids as indices into `devices`)."""

    def __init__(self) -> None:
        self.devices: list[str] = []
        self._dev_index: dict[str, int] = {}
        self._chunks: list[tuple[NDArray[Any], ...]] = []
        self.n = 0

    def _dev(self, d: str) -> int:
        i = self._dev_index.get(d)
        if i is None:
            i = self._dev_index[d] = len(self.devices)
            self.devices.append(d)
        return i

    def add_arrays(
        self,
        seq: NDArray[Any],
        t_ns: NDArray[Any],
        target: NDArray[Any],
        t: NDArray[Any],
        q: NDArray[Any],
        dev: NDArray[Any],
    ) -> None:
        if len(seq):
            self._chunks.append((seq, t_ns, target, t, q, dev))
            self.n += len(seq)

    def add_batch(self, pb: PoseBatch) -> None:
        # kept as they are, not copied: a PoseBatch owns its arrays (feed_batch makes new
        # ones each call, sized to its poses) and nothing writes to them afterwards
        n = len(pb)
        self.add_arrays(
            pb.seq, pb.t_ns, pb.target, pb.t, pb.q, np.full(n, self._dev(pb.device_id), np.int64)
        )

    def add_poses(self, poses: list[Pose]) -> None:
        if not poses:
            return
        n = len(poses)
        self.add_arrays(
            np.fromiter((p.seq for p in poses), np.int64, n),
            np.fromiter((p.t_ns for p in poses), np.int64, n),
            np.fromiter((p.target for p in poses), np.int64, n),
            np.array([p.rbt.t for p in poses], np.float64).reshape(n, 3),
            np.array([p.rbt.r for p in poses], np.float64).reshape(n, 4),
            np.fromiter((self._dev(p.device_id) for p in poses), np.int64, n),
        )

    def add_records(self, recs: list[PoseRecord]) -> None:
        n = len(recs)
        if not n:
            return
        self.add_arrays(
            np.fromiter((p.seq for p in recs), np.int64, n),
            np.fromiter((p.t_ns for p in recs), np.int64, n),
            np.fromiter((p.target for p in recs), np.int64, n),
            np.array([p.t for p in recs], np.float64).reshape(n, 3),
            np.array([p.q for p in recs], np.float64).reshape(n, 4),
            np.fromiter((self._dev(p.device_id) for p in recs), np.int64, n),
        )

    def add_block(self, b: PoseBlock) -> None:
        d = b.data
        self.add_arrays(
            d["seq"].astype(np.int64), d["t_ns"].astype(np.int64), d["target"].astype(np.int64),
            d["t"].astype(np.float64), d["q"].astype(np.float64),
            np.full(len(d), self._dev(b.device_id), np.int64),
        )  # fmt: skip

    def chunks(self) -> dict[str, list[NDArray[Any]]]:
        """What `arrays` would join, column by column, as added (for writing them out
        without a second copy of every pose in memory)."""
        cols = list(zip(*self._chunks, strict=True)) if self._chunks else [()] * 6
        return dict(zip(_COLUMNS, map(list, cols), strict=True))

    def arrays(self) -> dict[str, NDArray[Any]]:
        """seq, t_ns, target (N,), t (N, 3), q (N, 4), device (N,) index into `devices`."""
        if not self._chunks:
            return {
                "seq": np.empty(0, np.int64), "t_ns": np.empty(0, np.int64),
                "target": np.empty(0, np.int64), "t": np.empty((0, 3)), "q": np.empty((0, 4)),
                "device": np.empty(0, np.int64),
            }  # fmt: skip
        if len(self._chunks) > 1:
            cat = tuple(np.concatenate(c) for c in zip(*self._chunks, strict=True))
            self._chunks = [cat]
        seq, t_ns, target, t, q, dev = self._chunks[0]
        return {"seq": seq, "t_ns": t_ns, "target": target, "t": t, "q": q, "device": dev}


def compare_poses(a: PoseColumns, b: PoseColumns) -> tuple[int, int | None, str]:
    """(number of poses that differ, index of the first, what differs): bit for bit."""
    x, y = a.arrays(), b.arrays()
    n = min(len(x["seq"]), len(y["seq"]))
    bad = np.zeros(n, bool)
    for k in ("seq", "t_ns", "target"):
        bad |= x[k][:n] != y[k][:n]
    for k in ("t", "q"):
        bad |= (x[k][:n].view(np.int64) != y[k][:n].view(np.int64)).any(axis=1)
    dx = np.asarray(a.devices, dtype=object)[x["device"][:n]] if n else np.empty(0, object)
    dy = np.asarray(b.devices, dtype=object)[y["device"][:n]] if n else np.empty(0, object)
    bad |= dx != dy
    count = int(bad.sum()) + abs(len(x["seq"]) - len(y["seq"]))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return (
            count,
            i,
            (
                f"pose {i} (seq {int(x['seq'][i])}): replayed t={x['t'][i].tolist()} "
                f"q={x['q'][i].tolist()}, recorded t={y['t'][i].tolist()} q={y['q'][i].tolist()}"
            ),
        )
    if len(x["seq"]) != len(y["seq"]):
        return count, n, f"{len(x['seq'])} poses replayed, {len(y['seq'])} recorded"
    return 0, None, ""


class PoseSink(Protocol):
    def add_poses(self, poses: list[Pose]) -> None: ...
    def add_batch(self, pb: PoseBatch) -> None: ...
    def close(self) -> None: ...


class MemorySink:
    """Keeps every pose (for --check and tests)."""

    # it keeps a batch's arrays and reads none before `close`: the replay may complete
    # their rotations later (`run_offline`'s offload to the parser process)
    keeps_arrays = True

    def __init__(self) -> None:
        self.columns = PoseColumns()

    def add_poses(self, poses: list[Pose]) -> None:
        self.columns.add_poses(poses)

    def add_batch(self, pb: PoseBatch) -> None:
        self.columns.add_batch(pb)

    def close(self) -> None:
        pass


def _floats_json(a: NDArray[np.float64]) -> list[str]:
    """Rows of floats as JSON arrays, as `json.dumps` writes them (repr, no spaces)."""
    if a.size and not np.isfinite(a).all():
        raise RecordingError("a pose has a NaN or infinite value; JSON cannot hold it")
    s = str(a.tolist())  # one C-level repr per float, the same repr json uses
    if not len(a):
        return []
    return s[2:-2].replace(", ", ",").split("],[")


def _rows_json(a: NDArray[np.float64]) -> list[str]:
    """`_floats_json`, formatting each run of equal rows once: an object's translation
    stays the same through a rotate drag, so most `t` rows repeat the one before."""
    n = len(a)
    if n < 2:
        return _floats_json(a)
    bits = np.ascontiguousarray(a).view(np.int64)  # -0.0 and 0.0 differ, as in their repr
    new = np.empty(n, bool)
    new[0] = True
    np.any(bits[1:] != bits[:-1], axis=1, out=new[1:])
    firsts = np.flatnonzero(new)
    if len(firsts) * 2 > n:
        return _floats_json(a)
    strs = _floats_json(a[firsts])
    if len(firsts) == 1:
        return strs * n
    run = np.cumsum(new) - 1
    return np.array(strs, dtype=object)[run].tolist()


class JsonlPoseSink:
    """Pose JSON lines (`stream/jsonfmt.py`: {"seq","t_ns","device","target","t","q"}),
    byte for byte what `pose_to_json` writes, formatted a chunk at a time."""

    def __init__(self, out: IO[str], *, flush_each: bool = False, close_out: bool = False):
        self.out = out
        self.flush_each = flush_each
        self.close_out = close_out
        self.written = 0
        self._dev_json: dict[str, str] = {}

    def _dev(self, d: str) -> str:
        s = self._dev_json.get(d)
        if s is None:
            s = self._dev_json[d] = json.dumps(d, ensure_ascii=False)
        return s

    def _write(
        self, seq: list[int], tn: list[int], dev: list[str], tg: list[int], t: Any, q: Any
    ) -> None:
        ts = _rows_json(t)
        qs = _floats_json(q)
        lines = [
            f'{{"seq":{s},"t_ns":{n},"device":{d},"target":{g},"t":[{a}],"q":[{b}]}}\n'
            for s, n, d, g, a, b in zip(seq, tn, dev, tg, ts, qs, strict=True)
        ]
        self.out.write("".join(lines))
        self.written += len(lines)
        if self.flush_each:
            self.out.flush()

    def add_batch(self, pb: PoseBatch) -> None:
        for i in range(0, len(pb), _FEED_CHUNK):
            sl = slice(i, i + _FEED_CHUNK)
            k = len(pb.seq[sl])
            self._write(
                pb.seq[sl].tolist(), pb.t_ns[sl].tolist(), [self._dev(pb.device_id)] * k,
                pb.target[sl].tolist(), pb.t[sl], pb.q[sl],
            )  # fmt: skip

    def add_poses(self, poses: list[Pose]) -> None:
        if not poses:
            return
        n = len(poses)
        self._write(
            [p.seq for p in poses],
            [p.t_ns for p in poses],
            [self._dev(p.device_id) for p in poses],
            [p.target for p in poses],
            np.array([p.rbt.t for p in poses], np.float64).reshape(n, 3),
            np.array([p.rbt.r for p in poses], np.float64).reshape(n, 4),
        )

    def close(self) -> None:
        self.out.flush()
        if self.close_out:
            self.out.close()


class NpzPoseSink(MemorySink):
    """Poses to a NumPy .npz file: seq, t_ns, target, t (N, 3), q (N, 4) w-first, device
    (index into the `devices` array): bit for bit, and ~50x faster to write than JSON."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        super().__init__()
        self.path = path

    def close(self) -> None:
        # what np.savez writes, each column streamed from its chunks (npzfile.py)
        cols = self.columns
        members = {"devices": [np.array(cols.devices, dtype=str)]}
        if cols.n:
            members.update(cols.chunks())
        else:
            members.update({k: [v] for k, v in cols.arrays().items()})
        try:
            write_npz(self.path, members)
        except OSError as e:
            raise RecordingError(f"cannot write {self.path}: {e.strerror}") from None


class TeeSink:
    def __init__(self, *sinks: PoseSink) -> None:
        self.sinks = sinks
        self.keeps_arrays = all(getattr(s, "keeps_arrays", False) for s in sinks)

    def add_poses(self, poses: list[Pose]) -> None:
        for s in self.sinks:
            s.add_poses(poses)

    def add_batch(self, pb: PoseBatch) -> None:
        for s in self.sinks:
            s.add_batch(pb)

    def close(self) -> None:
        for s in self.sinks:
            s.close()


# ----- the replayer ------------------------------------------------------------------------


@dataclass
class ReplayStats:
    readings: int = 0
    controls: int = 0
    poses: int = 0
    batched: int = 0  # readings that went through feed_batch
    fed: int = 0  # readings that went through feed
    offloaded: int = 0  # chunks whose free drags' rotations the parser process computed
    feed_errors: int = 0  # readings feed rejected (skipped, as the daemon does)
    recorded_poses: int = 0
    skipped: list[tuple[int, str]] = field(default_factory=list)
    bad_reports: int = 0
    elapsed_s: float = 0.0

    @property
    def rate(self) -> float:
        return self.readings / self.elapsed_s if self.elapsed_s > 0 else math.inf


class Replayer:
    """One recording through one pipeline (see the module docstring).

    `config` is the pipeline's starting config (normally the recording's own,
    from its header). `recorded`, when given, collects the poses the recording
    holds, for `compare_poses`. `progress(fraction, readings)` is called now and
    then during `run_offline`.
    """

    def __init__(
        self,
        recording: Recording,
        config: PipelineConfig,
        *,
        engine: str = "auto",
        recorded: PoseColumns | None = None,
        progress: Callable[[float, int], None] | None = None,
        max_run: int = MAX_RUN,
        min_batch: int = _MIN_BATCH,
    ) -> None:
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
        self.recording = recording
        self.config = config
        self.engine = engine
        self.recorded = recorded
        self.progress = progress
        self.max_run = max_run
        self.min_batch = max(2, min_batch)
        self.pipeline = Pipeline(config)
        self._initial = config
        self.stats = ReplayStats()
        self._offload: ForkedSegments | None = None

    # -- pieces shared by both modes ------------------------------------------------
    def _control(self, rec: ControlRecord, sink: PoseSink, line: int) -> None:
        from .recorder import apply_control  # (here: a log of readings only needs none of it)

        try:
            new, poses = apply_control(self.pipeline, rec, self.recording.path)
        except (ValueError, KeyError, TypeError) as e:
            raise LogFormatError(
                f"control {rec.op!r} cannot be redone ({e})", self.recording.path, line
            ) from None
        if new is not self.pipeline:
            self.pipeline = new
            self._initial = new.config
        self.stats.controls += 1
        self.stats.poses += len(poses)
        sink.add_poses(poses)

    def _feed(self, r: Any) -> list[Pose]:
        try:
            return self.pipeline.feed(r)
        except (TrackballdError, ValueError) as e:
            self.stats.feed_errors += 1
            if self.stats.feed_errors == 1:
                log.warning("%s: reading skipped: %s", r.device_id, e)
            return []

    def _recorded(self, item: Any) -> None:
        if isinstance(item, PoseBlock):
            self.stats.recorded_poses += len(item)
            if self.recorded is not None:
                self.recorded.add_block(item)
        else:
            self.stats.recorded_poses += 1
            if self.recorded is not None:
                self.recorded.add_records([item])

    def _run_rows(self, dev: str, cols: NDArray[np.int64], sink: PoseSink) -> None:
        """A run of one device's relative readings, as (7, N) columns `REL_COLUMNS`."""
        st = self.stats
        n = cols.shape[1]
        st.readings += n
        head = 0
        if self.engine == "auto" and batch_is_exact(self.pipeline.config, self._initial, dev):
            # The run's first reading goes through feed: when another device (or a control)
            # took the manipulator's drag, feed lets even a motionless reading with the
            # buttons held start this device's drag again, which feed_batch does not; after
            # one reading of this device through feed, the two agree for the rest of its run.
            head = 1
        if self.engine == "batch" or (head and n >= self.min_batch):
            if head:
                self._feed_rows(dev, cols[:, :1], sink)
            t, _, dx, dy, w, _, b = cols[:, head:]  # contiguous: RelativeBatch copies none
            rb = RelativeBatch(dev, t, dx, dy, w, b)
            pl = self.pipeline
            if self._offload is not None and pl.config.pivot is None:
                pb = run_batch(pl, rb, self._offload)  # feed_batch, its rotations offloaded
            else:
                pb = pl.feed_batch(rb)
            st.batched += len(t)
            st.poses += len(pb)
            sink.add_batch(pb)
            return
        self._feed_rows(dev, cols, sink)

    def _feed_rows(self, dev: str, cols: NDArray[np.int64], sink: PoseSink) -> None:
        st = self.stats
        n = cols.shape[1]
        st.fed += n
        for i in range(0, n, _FEED_CHUNK):
            out: list[Pose] = []
            for t, s, dx, dy, w, hw, b in zip(*cols[:, i : i + _FEED_CHUNK].tolist(), strict=True):
                out += self._feed(RelativeMotion(dx, dy, w, hw, b, t_ns=t, seq=s, device_id=dev))
            st.poses += len(out)
            sink.add_poses(out)

    # -- offline --------------------------------------------------------------------
    def _segments(
        self,
        should_stop: Callable[[], bool] = lambda: False,
        alloc: Callable[[int], NDArray[np.int64] | None] | None = None,
    ) -> Iterator[tuple[str, Any, Any]]:
        """The recording, parsed, in order: (_ROWS, device, columns) for a run of relative
        readings (cut after the block that brings it to `max_run` readings or more; (7, N)
        int64, `REL_COLUMNS`), (_ITEM, line, record) for anything else. Pure parsing: it
        touches neither the pipeline nor the stats, so it may run in another thread than
        the one that feeds. `should_stop` is asked after every `RelRun` (at most a read
        chunk of blocks) and every 256 other records. `alloc(n)`, if given, is where a
        run of n readings made only of blocks is decoded to ((7, n) int64, or None: a new
        array): the forked parser's shared slot (no copy into it afterwards)."""
        parts: list[NDArray[np.int64]] = []
        loose: list[tuple[int, int, int, int, int, int, int]] = []
        raws: list[bytes] = []
        lens: list[int] = []
        run_dev = ""
        run_n = 0

        def settle() -> None:
            """Pending block bytes or loose readings -> rows, in order."""
            if raws:
                parts.append(decode_rel_columns(raws, lens))
                raws.clear()
                lens.clear()
            if loose:
                parts.append(np.array(loose, dtype=np.int64).reshape(-1, 7).T.copy())
                loose.clear()

        def rows() -> NDArray[np.int64] | None:
            nonlocal run_n
            if alloc is not None and raws and not parts and not loose:
                into = alloc(sum(lens))
                if into is not None:
                    decode_rel_columns(raws, lens, out=into)
                    raws.clear()
                    lens.clear()
                    run_n = 0
                    return into
            settle()
            run_n = 0
            if not parts:
                return None
            out = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
            parts.clear()
            return out

        max_run = self.max_run
        for k, (line, item) in enumerate(self.recording.items(runs=True), 1):
            tp = type(item)
            if tp is RelRun:
                rr: RelRun = item  # type: ignore[assignment]
                if rr.device_id != run_dev:
                    if (r := rows()) is not None:
                        yield _ROWS, run_dev, r
                    run_dev = rr.device_id
                if loose:
                    settle()
                if run_n + rr.n < max_run:
                    raws += rr.raws
                    lens += rr.lengths
                    run_n += rr.n
                else:
                    # cut where the block-by-block rule cuts: after the block that brings
                    # the run to max_run or more
                    acc = list(accumulate(rr.lengths))
                    i0 = base = 0
                    while i0 < len(acc):
                        i = bisect_left(acc, base + max_run - run_n, i0)
                        if i == len(acc):
                            raws += rr.raws[i0:]
                            lens += rr.lengths[i0:]
                            run_n += acc[-1] - base
                            break
                        raws += rr.raws[i0 : i + 1]
                        lens += rr.lengths[i0 : i + 1]
                        run_n += acc[i] - base
                        if (r := rows()) is not None:
                            yield _ROWS, run_dev, r
                        i0, base = i + 1, acc[i]
                if should_stop():
                    break  # what was read so far still goes through the pipeline
                continue
            if k & 255 == 0 and should_stop():
                break
            if tp is RelativeMotion or tp is RelBlock:
                m: Any = item
                if m.device_id != run_dev:
                    if (r := rows()) is not None:
                        yield _ROWS, run_dev, r
                    run_dev = m.device_id
                if tp is RelBlock:
                    if loose:
                        settle()
                    raws.append(m.raw)
                    lens.append(len(m))
                    run_n += len(m)
                else:
                    if raws:
                        settle()
                    loose.append((m.t_ns, m.seq, m.dx, m.dy, m.wheel, m.hwheel, m.buttons))
                    run_n += 1
                if run_n >= max_run and (r := rows()) is not None:
                    yield _ROWS, run_dev, r
            else:
                if tp is not PoseBlock and tp is not PoseRecord and (r := rows()) is not None:
                    yield _ROWS, run_dev, r
                yield _ITEM, line, item
        if (r := rows()) is not None:
            yield _ROWS, run_dev, r

    def _overlap(self, overlap: bool | str) -> str:
        """The parser's place: "" (this thread), "thread" or "process" (see run_offline)."""
        if overlap not in (False, True, "thread", "process", "auto"):
            raise ValueError(
                f"overlap must be True, False, 'thread', 'process' or 'auto', got {overlap!r}"
            )
        if overlap == "auto":
            return "process" if _fork_pays(self.recording) else ""
        if overlap == "process" and not hasattr(os, "fork"):
            return ""
        return "thread" if overlap is True else overlap or ""

    def run_offline(
        self,
        sink: PoseSink,
        *,
        should_stop: Callable[[], bool] = lambda: False,
        overlap: bool | str = "auto",
    ) -> ReplayStats:
        """Every record as fast as possible; poses to `sink` (closed by the caller).
        `should_stop` is asked after every run and every 256 other records (Ctrl-C ends
        the replay early).

        `overlap`: where the parser runs. False: in this thread. "process": in a forked
        child (`forked.py`), on another core, while this thread feeds the pipeline and
        the sink. True or "thread": in a second thread; zlib and numpy release the GIL but
        the parser's per-line Python does not, so it took 1.1-1.6x the wall time of one
        thread (bench/results/replay.md). "auto" (the default): "process" for a log of
        `FORK_MIN_BYTES` or more when the process has two cores or more, the load average
        is below their number, and no other thread runs (forking with threads can copy a
        lock held), else False. The pipeline sees the same segments in the same order
        either way: the poses are bit for bit those of `overlap=False`, and errors and
        read stats come at the same place."""
        st = self.stats
        t0 = time.perf_counter()
        rec = self.recording
        progress = self.progress
        mode = self._overlap(overlap)
        fraction = rec.fraction
        segments: Iterator[tuple[str, Any, Any]] | None = None
        if mode == "process":
            # the child computes free drags' rotations too when the sink reads no pose
            # before the end (an .npz, memory): it has time to spare, this process not
            offload = self.engine != "feed" and getattr(sink, "keeps_arrays", False)
            try:
                forked = ForkedSegments(
                    self._segments, rec.stats, rec.fraction, keep=self.recorded is not None,
                    offload=offload,
                )  # fmt: skip
            except OSError as e:  # no process to spare (EAGAIN, ENOMEM): parse here
                log.info("replay: parsing in this process (%s)", e)
            else:
                segments, fraction = forked, forked.fraction
                self._offload = forked if offload else None
        if segments is None:
            segments = self._segments(should_stop)
            if mode == "thread":
                segments = _overlapped(segments)
        try:
            for k, (kind, a, b) in enumerate(segments, 1):
                if kind is _ROWS:
                    self._run_rows(a, b, sink)
                else:
                    tp = type(b)
                    if tp is PoseBlock or tp is PoseRecord:
                        self._recorded(b)
                    elif tp is PoseCount:
                        st.recorded_poses += b.n
                    elif tp is ControlRecord:
                        self._control(b, sink, a)
                    else:
                        st.readings += 1
                        st.fed += 1
                        poses = self._feed(b)
                        st.poses += len(poses)
                        sink.add_poses(poses)
                if kind is _ROWS or k & 255 == 0:
                    if progress is not None:
                        progress(fraction(), st.readings)
                    if should_stop():
                        break
        finally:
            close = getattr(segments, "close", None)
            if close is not None:
                close()  # (the offloaded rotations are all in the poses after this)
            if self._offload is not None:
                st.offloaded = self._offload.offloaded
                log.debug(
                    "replay: %d chunks' rotations computed by the parser process, %d here",
                    self._offload.offloaded, self._offload.kept,
                )  # fmt: skip
            self._offload = None
        st.skipped = list(rec.stats.skipped)
        st.bad_reports = rec.stats.bad_reports
        st.elapsed_s = time.perf_counter() - t0
        if progress is not None:
            progress(1.0, st.readings)
        return st

    # -- paced ------------------------------------------------------------------------
    def run_paced(
        self,
        sink: PoseSink,
        *,
        speed: float | None = 1.0,
        max_pause_ns: int | None = 1_000_000_000,
        clock: Clock | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ) -> ReplayStats:
        """Every record at its recorded time (re-based to now, gaps capped, / speed): what
        `trackballd replay LOG` does on a terminal. Same poses as `run_offline`."""
        clock = clock or SystemClock()
        st = self.stats
        t0 = time.perf_counter()
        pacer = Pacer(clock.monotonic_ns(), speed, max_pause_ns)
        for line, item in self.recording.records():
            if should_stop():
                break
            if isinstance(item, PoseRecord):
                self._recorded(item)
                continue
            due = pacer.stamp(item.t_ns)
            if speed is not None:
                now = clock.monotonic_ns()
                if due > now:
                    clock.sleep((due - now) / 1e9)
            if isinstance(item, ControlRecord):
                self._control(item, sink, line)
                continue
            st.readings += 1
            st.fed += 1
            poses = self._feed(item)
            st.poses += len(poses)
            sink.add_poses(poses)
        st.skipped = list(self.recording.stats.skipped)
        st.bad_reports = self.recording.stats.bad_reports
        st.elapsed_s = time.perf_counter() - t0
        return st


def replay_to_columns(
    recording: Recording, config: PipelineConfig, *, engine: str = "auto", **kw: Any
) -> tuple[PoseColumns, ReplayStats]:
    """Offline replay kept in memory (tests, benchmarks)."""
    sink = MemorySink()
    st = Replayer(recording, config, engine=engine, **kw).run_offline(sink)
    return sink.columns, st


__all__ = [
    "ENGINES",
    "JsonlPoseSink",
    "MemorySink",
    "NpzPoseSink",
    "PoseColumns",
    "PoseSink",
    "ReplayStats",
    "Replayer",
    "TeeSink",
    "batch_is_exact",
    "compare_poses",
    "replay_to_columns",
]
