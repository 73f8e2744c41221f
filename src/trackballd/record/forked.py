"""The offline replay's parser in a child process (`Replayer.run_offline(overlap="process")`).

Parsing a log (zlib, base64 and ~1 us of Python a line) and the pipeline take about
0.4 s and 0.8 s of CPU an hour of 1 kHz input. A thread cannot run them side by side
(the parser's Python holds the GIL); a forked child can, on the second core. The child
runs `Replayer._segments` unchanged, on its copy of the recording, and hands the
parent every segment in order:

- reading columns through shared memory: `SLOTS` slots of `SLOT_BYTES`, used in turn;
  the parent releases a slot when it asks for the next segment (the segment's arrays
  are views of the slot, valid until then) by counting it in the shared header and
  waking the child through a pipe (non-blocking on the parent's side: a full pipe
  already holds a wake-up). A run made only of blocks is decoded straight into its slot
  (`Replayer._segments(alloc=...)`: no copy of its columns afterwards); columns too big
  for a slot go through the message pipe.
- everything else (records, errors, the lines skipped so far and the other read stats,
  how far the parse has got) as JSON through a pipe, in order (records as the log's
  own lines: see `_FRAME`).

With `offload=True` the child also takes the pipeline's vector pass off the parent's
hands (`controller.batch.Offload`: the free drags' rotations, a quarter of the
pipeline's CPU), as the parse leaves it time: the parent copies a chunk's counts and its
jobs (as plain numbers: `_pack_jobs`; no serialised Python objects) into a ring of shared
memory (`JOB_BYTES`), names the job's place in a table beside it and wakes the child with
a `\1` (a slot's release is a `\0`; a job whose byte does not fit in the pipe is not
posted, nor one without room in the ring or the table: the parent computes it itself, so
neither side ever waits for the other's room). The child computes the rotations into
the job's place in the ring whenever it would otherwise wait for a slot (the parse
first: the parent may be waiting for a segment), and after the parse (it then stays
until the parent closes its end of the wake-up pipe); it says "done" for each, in order,
and the parent copies them into the poses' q when it reads that (between segments, and
at `close`, which waits for the jobs posted and computes itself any the child did not
finish: it died, or the parse was cut short). The pipe's writes and reads order the
shared memory's (the byte after the job is written; the "done" after its rotations).

Shared memory is dear here: a page of it first touched costs each process a fault of
~5 us on this VM (32 MB: ~40 ms), so the slots and the ring are no bigger than they
need be: 4 slots keep the child ahead as 8 did (an hour's command, with a 16 MB ring:
1.57 s against 1.66 s with 8, medians of 6, interleaved), and 16 MB of ring let the
child take ~220 of the hour's ~240 chunks.

The child ignores SIGINT (Ctrl-C reaches the whole process group: the parent decides
when to stop, as with one process) and leaves with `os._exit` (it runs none of the
parent's exit handlers and flushes none of its buffers). If the parent goes away the
child's next write or wait fails and it leaves; if the child dies, the parent raises
`RecordingError`. An error in the parse (a bad line) is raised in the parent at its
place in the order, after the segments before it, as with one process.
"""

from __future__ import annotations

import contextlib
import json
import mmap
import os
import signal
import struct
from array import array
from collections import deque
from collections.abc import Callable, Iterator
from typing import IO, Any

import numpy as np

from .. import errors
from ..devices.formats.logfile import PoseBlock, PoseRecord, decode_line, encode
from ..devices.formats.replay import ReadStats
from ..errors import RecordingError

SLOTS = 4  # segments the child may be ahead of the parent (bounds memory; see above)
SLOT_BYTES = 4 << 20  # (7, 74898) int64: a segment of max_run = 1 << 16 readings fits
_HEADER = 64  # the shared header: slots released so far (uint64)
_ITEMS = 256  # records sent together (one message)
JOB_BYTES = 16 << 20  # the ring of offloaded jobs (~0.6 MB a chunk of 16384 readings)
JOB_SLOTS = 256  # jobs posted and not yet done, at most
_JOB_HEAD = struct.Struct("<QQQ")  # the packed jobs' length, positions, rows
_JOBS_HEAD = struct.Struct("<QQ")  # jobs, floats
_POST, _RELEASE = b"\1", b"\0"

_ROWS = "rows"  # the Replayer's segment kinds
_ITEM = "item"


class PoseCount:
    """What the child sends for recorded poses the parent does not keep (only counts)."""

    __slots__ = ("n",)

    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n


# A message: its sizes (struct _FRAME: the JSON part, the binary part), then a JSON object
# {"k": kind, ..., "f": fraction, "s": [base, new skipped lines], "b": bad reports,
# "fb": the first bad report}, then the binary part (reading columns, a pose block's
# bytes). Records go as the log's own lines (`logfile.encode`, whose floats round-trip
# bit for bit; `decode_line` reads them back): no serialised Python objects, nothing a
# reader of the pipe could be made to run.
_FRAME = struct.Struct("<QQ")


def _error_json(e: BaseException) -> dict[str, Any]:
    """What the parent needs to raise `e` again: its class (ours, or OSError), its text and
    its plain attributes (a LogFormatError's path and line)."""
    attrs = {k: v for k, v in vars(e).items() if v is None or isinstance(v, str | int | float)}
    d: dict[str, Any] = {"t": type(e).__name__, "m": str(e), "a": attrs}
    if isinstance(e, OSError):
        d["os"] = [e.errno, e.strerror, e.filename]
    return d


def _error_from(d: dict[str, Any]) -> BaseException:
    cls = getattr(errors, str(d.get("t")), None)
    if isinstance(cls, type) and issubclass(cls, errors.TrackballdError):
        e = cls.__new__(cls)
        Exception.__init__(e, d["m"])
        for k, v in d["a"].items():
            setattr(e, k, v)
        return e
    if "os" in d:
        errno, strerror, filename = d["os"]
        return OSError(errno, strerror, filename) if errno is not None else OSError(d["m"])
    return RecordingError(f"the parser failed: {d['t']}: {d['m']}")


def _job_arrays(ring: mmap.mmap, off: int) -> tuple[int, int, Any, Any, Any, Any]:
    """A job's parts in the ring at `off`: where its packed jobs are and their length,
    the counts cx, cy at its positions, which readings moved, and its rows of q."""
    nb, npos, nrows = _JOB_HEAD.unpack_from(ring, off)
    at = blob_at = off + _JOB_HEAD.size
    at += -(-nb // 8) * 8
    cx = np.frombuffer(ring, np.int64, npos + 1, at)
    cy = np.frombuffer(ring, np.int64, npos + 1, at + 8 * (npos + 1))
    at += 16 * (npos + 1)
    moving = np.frombuffer(ring, np.bool_, npos, at)
    at += -(-npos // 8) * 8
    q = np.frombuffer(ring, np.float64, 4 * nrows, at).reshape(nrows, 4)
    return blob_at, nb, cx, cy, moving, q


def _job_size(nb: int, npos: int, nrows: int) -> int:
    return _JOB_HEAD.size + -(-nb // 8) * 8 + 16 * (npos + 1) + -(-npos // 8) * 8 + 32 * nrows


def _pack_jobs(jobs: list[Any], r0: int, p0: int) -> bytes:
    """A chunk's `out.free` jobs as numbers: for each, 8 int64 (its rows from r0, its
    positions from p0, how many segment and rotation numbers, the key's flags, the
    frame's length); then the float64: every job's key's numbers, then all the jobs'
    segments, then all their rotations (so `_unpack_jobs` hands them over as views, no
    float a number). The segments' counts and indices are integers below 2^53: float64
    holds them exactly, and `_free_group` reads them as float64 anyway. In the machine's
    byte order (the child is a fork of this process), through `array.fromlist` (~19 ns a
    number; `struct.pack(*floats)` ~24, `array.extend` ~45)."""
    ints: list[int] = []
    keys: list[float] = []
    segs = array("d")
    bls = array("d")
    for (hyper, trackball, eye, r2, inv_r, sx, sy, m0), a, b, i0, i1, sg, bl in jobs:
        ints += (a - r0, b - r0, i0 - p0, i1 - p0, len(sg), len(bl),
                 int(hyper) | int(trackball) << 1 | int(eye) << 2, len(m0))  # fmt: skip
        keys += (r2, inv_r, sx, sy, *m0)
        segs.fromlist(sg)
        bls.fromlist(bl)
    head = _JOBS_HEAD.pack(len(jobs), len(keys) + len(segs) + len(bls))
    return b"".join((head, array("q", ints), array("d", keys), segs, bls))


def _unpack_jobs(ring: mmap.mmap, at: int) -> list[Any]:
    """`_pack_jobs`' jobs again, as `out.free` holds them (the key's numbers as floats),
    their segments and rotations as float64 views of the ring."""
    nj, nf = _JOBS_HEAD.unpack_from(ring, at)
    at += _JOBS_HEAD.size
    ints = np.frombuffer(ring, np.int64, 8 * nj, at).tolist()
    at += 64 * nj
    nk = sum(4 + ints[8 * j + 7] for j in range(nj))
    ns = sum(ints[8 * j + 4] for j in range(nj))
    keys = np.frombuffer(ring, np.float64, nk, at).tolist()
    segs = np.frombuffer(ring, np.float64, ns, at + 8 * nk)
    bls = np.frombuffer(ring, np.float64, nf - nk - ns, at + 8 * (nk + ns))
    jobs = []
    k = s0 = b0 = 0
    for j in range(nj):
        a, b, i0, i1, n_s, n_b, flags, nm = ints[8 * j : 8 * j + 8]
        r2, inv_r, sx, sy = keys[k : k + 4]
        m0 = tuple(keys[k + 4 : k + 4 + nm])
        k += 4 + nm
        key = (bool(flags & 1), bool(flags & 2), bool(flags & 4), r2, inv_r, sx, sy, m0)
        jobs.append((key, a, b, i0, i1, segs[s0 : s0 + n_s], bls[b0 : b0 + n_b]))
        s0 += n_s
        b0 += n_b
    return jobs


def _run_job(ring: mmap.mmap, off: int) -> None:
    """The job at `off`: its rotations into its rows of q in the ring (either side runs it)."""
    from ..controller.batch import free_rotations  # (not needed to parse)

    at, _, cx, cy, moving, q = _job_arrays(ring, off)
    free_rotations(q, cx, cy, moving, _unpack_jobs(ring, at))


class _ParentGone(Exception):
    """The parent closed its end while the child waited for a slot."""


def _child(
    segments: Callable[..., Iterator[tuple[str, Any, Any]]],
    stats: ReadStats,
    fraction: Callable[[], float],
    out: IO[bytes],
    wake: int,
    ring: mmap.mmap,
    keep_recorded: bool,
    jobring: mmap.mmap | None = None,
) -> None:
    released = np.frombuffer(ring, np.uint64, 1, 0)
    table = np.frombuffer(jobring, np.uint64, JOB_SLOTS, 0) if jobring is not None else None
    posted = 0  # jobs the parent has posted (the \1 bytes read so far)
    served = 0
    parsing = True
    slot = 0  # slots used so far
    items: list[tuple[int, str]] = []
    # the skipped lines the parent has: the list it had at the fork, until the reader
    # starts a new one (a log's reader does, and fills it as it skips)
    have: list[Any] = [stats.skipped, len(stats.skipped)]

    def send(msg: dict[str, Any], data: Any = b"") -> None:
        sk = stats.skipped
        base = have[1] if sk is have[0] else 0
        have[:] = [sk, len(sk)]
        msg.update(f=fraction(), s=[base, sk[base:]], b=stats.bad_reports)
        msg["fb"] = stats.first_bad_report
        head = json.dumps(msg, separators=(",", ":")).encode()
        view = memoryview(data).cast("B")
        out.write(_FRAME.pack(len(head), len(view)) + head)
        if len(view):
            out.write(view)

    def flush_items() -> None:
        if items:
            send({"k": "items", "i": items})
            items.clear()

    def starved() -> bool:
        """Whether a slot is free while parsing: the parse comes first (the parent may
        be waiting for the next segment; the jobs only when it has finished)."""
        return parsing and slot - int(released[0]) < SLOTS

    def serve() -> None:
        """The jobs posted so far, in order (while parsing, until a slot is free)."""
        nonlocal served
        while served < posted and not starved():
            assert jobring is not None and table is not None
            try:
                _run_job(jobring, int(table[served % JOB_SLOTS]))
                ok = True
            except Exception:  # the parent computes it again, and sees what fails
                ok = False
            served += 1
            send({"k": "done", "ok": ok})

    def wait() -> bool:
        """Until the parent writes (False: it has closed its end); the jobs first."""
        nonlocal posted
        serve()
        if starved():
            return True
        out.flush()  # the parent may be waiting for what is buffered
        data = os.read(wake, 4096)
        posted += data.count(_POST)
        return bool(data)

    handed: list[Any] = [None]  # the slot `alloc` handed out, until its rows are sent

    def alloc(n: int) -> Any:
        """The next slot as (7, n) int64, for the parse to decode a run's columns into (no
        copy of them afterwards), or None if they do not fit in one; waits for a free
        slot (serving jobs meanwhile). Everything parsed before the run is sent first."""
        if 56 * n > SLOT_BYTES:
            return None
        flush_items()
        while slot - int(released[0]) >= SLOTS:
            if not wait():
                raise _ParentGone
        off = _HEADER + (slot % SLOTS) * SLOT_BYTES
        handed[0] = np.frombuffer(ring, np.int64, 7 * n, off).reshape(7, n)
        return handed[0]

    try:
        for kind, a, b in segments(alloc=alloc):
            if kind is not _ROWS:
                tp = type(b)
                if tp is PoseBlock:
                    flush_items()
                    if keep_recorded:
                        send({"k": "poses", "l": a, "d": b.device_id}, b.raw)
                    else:
                        send({"k": "count", "l": a, "n": len(b)})
                    continue
                if tp is PoseRecord and not keep_recorded:
                    flush_items()
                    send({"k": "count", "l": a, "n": 1})
                    continue
                items.append((a, encode(b)))
                if len(items) >= _ITEMS:
                    flush_items()
                continue
            flush_items()
            if b is handed[0]:  # decoded into the slot already
                handed[0] = None
                send({"k": "rows", "d": a, "slot": slot % SLOTS, "n": b.shape[1]})
                slot += 1
                out.flush()
                continue
            cols: np.ndarray[Any, Any] = np.ascontiguousarray(b, np.int64)
            n = cols.shape[1]
            if cols.nbytes > SLOT_BYTES:
                send({"k": "rowsb", "d": a, "n": n}, cols)
                continue
            while slot - int(released[0]) >= SLOTS:
                if not wait():
                    return  # the parent is gone
            off = _HEADER + (slot % SLOTS) * SLOT_BYTES
            view = np.frombuffer(ring, np.int64, 7 * n, off).reshape(7, n)
            np.copyto(view, cols)
            del view
            send({"k": "rows", "d": a, "slot": slot % SLOTS, "n": n})
            slot += 1
            out.flush()
        flush_items()
        send({"k": "end", "r": stats.records})
    except _ParentGone:
        return
    except BaseException as e:  # handed to the parent, raised there in order
        with contextlib.suppress(BaseException):  # the parent is gone: nothing to tell
            flush_items()
            send({"k": "err", "e": _error_json(e), "r": stats.records})
    finally:
        with contextlib.suppress(BaseException):
            parsing = False
            if table is not None:  # the jobs, until the parent closes its end
                while wait():
                    pass
                serve()
            out.flush()


class ForkedSegments:
    """`segments()` run in a forked child; iterate for its values, in order; `close()`
    (or the end, or an error) ends the child. `fraction()`: how far the child's parse has
    got (for progress). The read stats come into `stats` with every message. `keep`: send
    recorded poses (for --check), else only how many there were."""

    def __init__(
        self,
        segments: Callable[..., Iterator[tuple[str, Any, Any]]],
        stats: ReadStats,
        fraction: Callable[[], float],
        *,
        keep: bool = True,
        offload: bool = False,
    ) -> None:
        self.stats = stats
        self._fraction = 0.0
        self._ring = mmap.mmap(-1, _HEADER + SLOTS * SLOT_BYTES)
        self._released = np.frombuffer(self._ring, np.uint64, 1, 0)
        # the jobs' table, then their ring
        self._jobs_base = 8 * JOB_SLOTS
        self._jobring: mmap.mmap | None = None
        self._table: Any = None
        if offload:
            self._jobring = mmap.mmap(-1, self._jobs_base + JOB_BYTES)
            self._table = np.frombuffer(self._jobring, np.uint64, JOB_SLOTS, 0)
        self._jobs: deque[list[Any]] = deque()  # posted, not yet copied out: see _Job
        self._unbound: list[list[Any]] = []  # posted since the last bind
        self._posted = 0
        self.offloaded = 0  # jobs the child computed
        self.kept = 0  # jobs posted and then computed here (the child could not)
        self.refused = 0  # jobs not posted (no room in the ring, the table or the pipe)
        self._held = False  # the last segment handed out is in a slot
        self._pending: list[tuple[str, Any, Any]] = []
        self._done = False
        r, w = os.pipe()
        wr, ww = os.pipe()
        try:
            pid = os.fork()
        except BaseException:
            for fd in (r, w, wr, ww):
                os.close(fd)
            raise
        if pid == 0:  # the child
            code = 0
            try:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                os.close(r)
                os.close(ww)
                with os.fdopen(w, "wb", buffering=1 << 16) as out:
                    _child(segments, stats, fraction, out, wr, self._ring, keep, self._jobring)
            except BaseException:
                code = 1
            finally:
                os._exit(code)
        os.close(w)
        os.close(wr)
        # The parse's arrays of a few MB (made here with one process) kept glibc's mmap
        # threshold up (it follows the largest block freed); without them, the pipeline's
        # per-chunk temporaries (100 KB-1 MB) were fresh mmaps, faulted in page by page
        # each time (+34 k page faults an hour, ~0.2 s). One such block raises it again.
        np.empty(SLOT_BYTES, np.uint8)
        self.pid: int | None = pid
        self._in = os.fdopen(r, "rb", buffering=1 << 16)
        self._wake = ww
        os.set_blocking(ww, False)

    def fraction(self) -> float:
        return self._fraction

    def __iter__(self) -> ForkedSegments:
        return self

    def _release(self) -> None:
        if self._held:
            self._held = False
            self._released[0] += np.uint64(1)
            # a full pipe holds a wake-up already; a closed one: the child has left
            with contextlib.suppress(BlockingIOError, BrokenPipeError):
                os.write(self._wake, _RELEASE)

    def __next__(self) -> tuple[str, Any, Any]:
        self._release()
        while not self._pending:
            if self._done:
                raise StopIteration
            self._receive()
        return self._pending.pop()

    def _read(self, n: int) -> bytes:
        data = self._in.read(n) if n else b""
        if len(data) != n:
            self._done = True
            status = self._reap()
            raise RecordingError(f"the parser process ended without finishing ({status})")
        return data

    def _receive(self) -> None:
        hl, bl = _FRAME.unpack(self._read(_FRAME.size))
        msg = json.loads(self._read(hl))
        data = self._read(bl)
        kind = msg["k"]
        self._fraction = msg["f"]
        base, skipped = msg["s"]
        st = self.stats
        del st.skipped[base:]
        st.skipped += [(int(line), str(why)) for line, why in skipped]
        st.bad_reports, st.first_bad_report = msg["b"], msg["fb"]
        if kind == "rows":
            n = msg["n"]
            off = _HEADER + msg["slot"] * SLOT_BYTES
            cols = np.frombuffer(self._ring, np.int64, 7 * n, off).reshape(7, n)
            self._pending.append((_ROWS, msg["d"], cols))
            self._held = True
        elif kind == "rowsb":
            cols = np.frombuffer(data, np.int64).reshape(7, msg["n"])
            self._pending.append((_ROWS, msg["d"], cols))
        elif kind == "items":
            got = [(_ITEM, line, decode_line(text)) for line, text in msg["i"]]
            self._pending.extend(reversed(got))
        elif kind == "poses":
            self._pending.append((_ITEM, msg["l"], PoseBlock(msg["d"], data)))
        elif kind == "count":
            self._pending.append((_ITEM, msg["l"], PoseCount(msg["n"])))
        elif kind == "done":
            self._job_done(msg["ok"])
        else:
            self._done = True
            st.records = msg["r"]
            if kind == "err" or self._jobring is None:
                self.close()  # (with jobs, at the replay's end: more may come)
            if kind == "err":
                raise _error_from(msg["e"])

    def _reap(self) -> str:
        pid, self.pid = self.pid, None
        if pid is None:
            return "reaped"
        _, status = os.waitpid(pid, 0)
        if os.WIFSIGNALED(status):
            return f"killed by signal {os.WTERMSIG(status)}"
        return f"exit status {os.WEXITSTATUS(status)}"

    # -- the offloaded jobs (controller.batch.Offload) ----------------------------------
    # A job: [its offset in the ring (from _jobs_base), its size, its first row, the rows
    # (start, stop) of its spans, the array its rotations go to (None until bound)].

    def _alloc(self, size: int) -> int | None:
        """A place for `size` bytes in the job ring after the newest job, or None: jobs
        are done in the order posted, so the free space is before the oldest one."""
        if size > JOB_BYTES:
            return None
        jobs = self._jobs
        if not jobs:
            return 0
        tail = jobs[0][0]
        head = jobs[-1][0] + jobs[-1][1]
        if jobs[-1][0] >= tail:  # not wrapped: room after the newest, then at the start
            if head + size <= JOB_BYTES:
                return head
            return 0 if size <= tail else None
        return head if head + size <= tail else None

    def submit(self, jobs: list[Any], run: Any) -> bool:
        """Post a chunk's free-drag jobs (`Offload.submit`); False: compute them here."""
        ring = self._jobring
        if ring is None or self.pid is None:
            return False
        if len(self._jobs) >= JOB_SLOTS:
            self.refused += 1
            return False
        p0 = min(j[3] for j in jobs)
        p1 = max(j[4] for j in jobs)
        r0 = min(j[1] for j in jobs)
        r1 = max(j[2] for j in jobs)
        blob = _pack_jobs(jobs, r0, p0)
        size = _job_size(len(blob), p1 - p0, r1 - r0)
        rel = self._alloc(size)
        if rel is None:
            self.refused += 1
            return False
        off = self._jobs_base + rel
        _JOB_HEAD.pack_into(ring, off, len(blob), p1 - p0, r1 - r0)
        at, nb, cx, cy, moving, _ = _job_arrays(ring, off)
        ring[at : at + nb] = blob
        cx[:] = run.cx[p0 : p1 + 1]
        cy[:] = run.cy[p0 : p1 + 1]
        moving[:] = run.moving[p0:p1]
        self._table[self._posted % JOB_SLOTS] = off
        try:  # (after the job is written: the pipe orders the two)
            os.write(self._wake, _POST)
        except (BlockingIOError, BrokenPipeError):
            self.refused += 1
            return False  # not posted
        self._posted += 1
        job = [rel, size, r0, [(j[1], j[2]) for j in jobs], None]
        self._jobs.append(job)
        self._unbound.append(job)
        return True

    def bind(self, q: Any) -> None:
        """The jobs posted since the last bind put their rotations into `q`."""
        for job in self._unbound:
            job[4] = q
        self._unbound.clear()

    def _copy_out(self, job: list[Any]) -> None:
        rel, _, r0, spans, target = job
        if target is None:  # its batch never came out (an error cut it short)
            return
        assert self._jobring is not None
        q = _job_arrays(self._jobring, self._jobs_base + rel)[5]
        for a, b in spans:
            target[a:b] = q[a - r0 : b - r0]

    def _job_done(self, ok: bool) -> None:
        job = self._jobs.popleft()
        if not ok:
            assert self._jobring is not None
            _run_job(self._jobring, self._jobs_base + job[0])  # raises here if it fails
            self.kept += 1
        else:
            self.offloaded += 1
        self._copy_out(job)

    def _drain(self) -> None:
        """The child's last messages, to its end: the jobs it finished (nothing else comes
        after "end"; a cut-off message is where it stopped)."""
        try:
            while self._jobs:
                head = self._in.read(_FRAME.size)
                if len(head) < _FRAME.size:
                    return
                hl, bl = _FRAME.unpack(head)
                body = self._in.read(hl + bl)
                if len(body) < hl + bl:
                    return
                msg = json.loads(body[:hl])
                if msg.get("k") == "done":
                    self._job_done(msg["ok"])
        except (OSError, ValueError):
            return

    def close(self) -> None:
        """End the child (killed, if still parsing) and free the pipes; idempotent. The
        jobs posted are finished first: by the child, if it finished the parse (it does
        them before it leaves), else here."""
        if self.pid is not None:
            if not self._done:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.pid, signal.SIGKILL)
            if self._wake >= 0:
                os.close(self._wake)  # (the child's end of the jobs: it leaves after them)
                self._wake = -1
            if self._done and self._jobs and not self._in.closed:
                self._drain()
            self._reap()
        while self._jobs:  # what the child did not finish
            job = self._jobs.popleft()
            assert self._jobring is not None
            _run_job(self._jobring, self._jobs_base + job[0])
            self.kept += 1
            self._copy_out(job)
        if not self._in.closed:
            self._in.close()
        if self._wake >= 0:
            os.close(self._wake)
            self._wake = -1
        self._done = True
        self._pending.clear()


__all__ = ["JOB_BYTES", "JOB_SLOTS", "SLOTS", "SLOT_BYTES", "ForkedSegments", "PoseCount"]
