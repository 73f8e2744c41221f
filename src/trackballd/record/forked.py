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
  already holds a wake-up). Columns too big for a slot go through the message pipe.
- everything else (records, errors, the lines skipped so far and the other read stats,
  how far the parse has got) as JSON through a pipe, in order (records as the log's
  own lines: see `_FRAME`).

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
from collections.abc import Callable, Iterator
from typing import IO, Any

import numpy as np

from .. import errors
from ..devices.formats.logfile import PoseBlock, PoseRecord, decode_line, encode
from ..devices.formats.replay import ReadStats
from ..errors import RecordingError

SLOTS = 8  # segments the child may be ahead of the parent (bounds memory, as _AHEAD)
SLOT_BYTES = 4 << 20  # (7, 74898) int64: a segment of max_run = 1 << 16 readings fits
_HEADER = 64  # the shared header: slots released so far (uint64)
_ITEMS = 256  # records sent together (one message)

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


def _child(
    segments: Iterator[tuple[str, Any, Any]],
    stats: ReadStats,
    fraction: Callable[[], float],
    out: IO[bytes],
    wake: int,
    ring: mmap.mmap,
    keep_recorded: bool,
) -> None:
    released = np.frombuffer(ring, np.uint64, 1, 0)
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

    try:
        for kind, a, b in segments:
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
            cols: np.ndarray[Any, Any] = np.ascontiguousarray(b, np.int64)
            n = cols.shape[1]
            if cols.nbytes > SLOT_BYTES:
                send({"k": "rowsb", "d": a, "n": n}, cols)
                continue
            while slot - int(released[0]) >= SLOTS:
                out.flush()  # the parent may be waiting for what is buffered
                if not os.read(wake, 4096):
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
    except BaseException as e:  # handed to the parent, raised there in order
        with contextlib.suppress(BaseException):  # the parent is gone: nothing to tell
            flush_items()
            send({"k": "err", "e": _error_json(e), "r": stats.records})
    finally:
        with contextlib.suppress(BaseException):
            out.flush()


class ForkedSegments:
    """`segments()` run in a forked child; iterate for its values, in order; `close()`
    (or the end, or an error) ends the child. `fraction()`: how far the child's parse has
    got (for progress). The read stats come into `stats` with every message. `keep`: send
    recorded poses (for --check), else only how many there were."""

    def __init__(
        self,
        segments: Callable[[], Iterator[tuple[str, Any, Any]]],
        stats: ReadStats,
        fraction: Callable[[], float],
        *,
        keep: bool = True,
    ) -> None:
        self.stats = stats
        self._fraction = 0.0
        self._ring = mmap.mmap(-1, _HEADER + SLOTS * SLOT_BYTES)
        self._released = np.frombuffer(self._ring, np.uint64, 1, 0)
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
                    _child(segments(), stats, fraction, out, wr, self._ring, keep)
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
                os.write(self._wake, b"\0")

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
        else:
            self._done = True
            st.records = msg["r"]
            self.close()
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

    def close(self) -> None:
        """End the child (killed, if still parsing) and free the pipes; idempotent."""
        if self.pid is not None:
            if not self._done:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.pid, signal.SIGKILL)
            self._reap()
        if not self._in.closed:
            self._in.close()
        if self._wake >= 0:
            os.close(self._wake)
            self._wake = -1
        self._done = True
        self._pending.clear()


__all__ = ["SLOTS", "SLOT_BYTES", "ForkedSegments", "PoseCount"]
