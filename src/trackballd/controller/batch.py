"""The batch path: arrays of relative readings -> arrays of poses, for offline replay.

It gives what `Pipeline.feed` gives reading by reading (to 1e-12; in practice
to the last bit except for rolling drags, whose running product is summed in
a different order), at millions of readings per second:

- Readings with a button change or a wheel click ("breaks") go through `feed`
  one by one; so do constrained drags and readings outside a drag that might
  start one.
- Between breaks the drag is fixed. The virtual cursor is `u0 + gain * n`
  where `n` is an exact integer count since the drag's anchor (cumulative sums
  in int64), which is also how `feed` computes it, so both paths see the same
  cursor bit for bit and re-anchor at the same readings.
- Re-anchoring makes segments sequential, but only in 2-D: where the cursor
  leaves the sphere, the rim point and the new anchor do not depend on the
  rotation. So a free drag's span takes three passes. (1) `_crossings`: each
  segment's end (the first reading whose cursor leaves the sphere) is found by
  jumping along the cursor's path length (no position before the one where the
  path has grown by the cursor's distance to the rim can be outside, so a
  bisect on the path length's running sum lands on the crossing, nearly always
  in one jump), tested with feed's exact formula; the rim points and the
  remainder are `Pipeline._rim_walk`'s (the code `feed`'s `_reanchor` runs),
  its arithmetic inlined. (2) `commit_chain`: the commits at all rim points, `_commit_free`'s
  operations in one loop on floats (each start rotation is the normalised
  product of the one before: sequential, and normalisation does not associate,
  so there is no exact parallel scan). (3) The sphere mapping, the quaternions
  and the composition with each segment's start rotation, the segments' values
  repeated from one table, for all of a chunk's free drag spans at once
  (`_free_poses`). The crossings, the commits and that last pass run in C
  (controller/_native.c) when it is built, each the Python and numpy code here
  operation for operation; without it they run here (about 2 us of Python a
  crossing on this VM), to the same bits.
- Rolling drags multiply per-reading rotations: a blocked parallel prefix
  product (Python loops over the block length only).
"""

from __future__ import annotations

import math
import mmap
from bisect import bisect_left
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..devices.readings import RelativeMotion
from ..geometry import Quat, RigTForm
from ..native import load as load_native
from .inertia import WINDOW_NS
from .manipulator import _free_rbt, _matrix
from .pose import EYE_TARGET, Pose
from .sphere import sphere_point

if TYPE_CHECKING:
    from .manipulator import _Drag
    from .pipeline import Pipeline, _Dev

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]


def _load_native() -> Any:
    """controller/_native.c, the loops below (`_walk`, `commit_chain`, `_free_group`'s
    passes) in C, or None: they run in Python and numpy (the same poses, to the bit,
    ~0.3 s more CPU an hour of replay). See trackballd/native.py."""
    return load_native("trackballd.controller._native", 3)


_native: Any = _load_native()
_new = tuple.__new__
_CHUNK = 16384  # elementwise work is done in chunks that stay in cache
_BLOCK = 4  # block length of the prefix product (short blocks: fewer Python-level steps)


def _as_i64(name: str, a: Any) -> I64:
    arr = np.asarray(a)
    if arr.ndim != 1:
        raise ValueError(f"RelativeBatch.{name} must be 1-D, got shape {arr.shape}")
    if (
        arr.size
        and not np.issubdtype(arr.dtype, np.integer)
        and (not np.issubdtype(arr.dtype, np.floating) or not np.all(arr == np.round(arr)))
    ):
        raise ValueError(f"RelativeBatch.{name} must hold integers, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr, dtype=np.int64)


@dataclass
class RelativeBatch:
    """Relative readings of one device as int64 arrays of one length N (hwheel is not kept)."""

    device_id: str
    t_ns: I64
    dx: I64
    dy: I64
    wheel: I64
    buttons: I64

    def __post_init__(self) -> None:
        self.t_ns = _as_i64("t_ns", self.t_ns)
        self.dx = _as_i64("dx", self.dx)
        self.dy = _as_i64("dy", self.dy)
        self.wheel = _as_i64("wheel", self.wheel)
        self.buttons = _as_i64("buttons", self.buttons)
        n = len(self.t_ns)
        for name in ("dx", "dy", "wheel", "buttons"):
            if len(getattr(self, name)) != n:
                raise ValueError(
                    f"RelativeBatch arrays differ in length: t_ns has {n}, "
                    f"{name} has {len(getattr(self, name))}"
                )

    def __len__(self) -> int:
        return len(self.t_ns)

    @classmethod
    def from_readings(
        cls, readings: Sequence[RelativeMotion], device_id: str | None = None
    ) -> RelativeBatch:
        """Pack RelativeMotion readings (all from one device) into arrays."""
        ids = {r.device_id for r in readings}
        for r in readings:
            if not isinstance(r, RelativeMotion):
                raise ValueError(
                    f"RelativeBatch holds RelativeMotion readings only, got {type(r).__name__}"
                )
        if device_id is None:
            if len(ids) > 1:
                raise ValueError(f"a RelativeBatch is one device's readings, got {sorted(ids)}")
            device_id = ids.pop() if ids else ""
        elif ids - {device_id}:
            raise ValueError(
                f"readings from {sorted(ids - {device_id})} in a batch for {device_id!r}"
            )
        return cls(
            device_id,
            np.fromiter((r.t_ns for r in readings), np.int64, len(readings)),
            np.fromiter((r.dx for r in readings), np.int64, len(readings)),
            np.fromiter((r.dy for r in readings), np.int64, len(readings)),
            np.fromiter((r.wheel for r in readings), np.int64, len(readings)),
            np.fromiter((r.buttons for r in readings), np.int64, len(readings)),
        )

    def reading(self, i: int) -> RelativeMotion:
        return RelativeMotion(
            dx=int(self.dx[i]),
            dy=int(self.dy[i]),
            wheel=int(self.wheel[i]),
            buttons=int(self.buttons[i]),
            t_ns=int(self.t_ns[i]),
            device_id=self.device_id,
        )


@dataclass
class PoseBatch:
    """Poses as arrays: seq, t_ns, target int64 (N,); t float64 (N, 3); q float64 (N, 4) wxyz.

    `feed_batch` makes new arrays for every batch and never touches them again: whoever
    gets a batch owns its arrays (a sink may keep them without a copy)."""

    seq: I64
    t_ns: I64
    target: I64
    t: F64
    q: F64
    device_id: str = ""

    def __len__(self) -> int:
        return len(self.seq)

    def to_poses(self) -> list[Pose]:
        out = []
        for s, tn, tg, t, q in zip(
            self.seq.tolist(),
            self.t_ns.tolist(),
            self.target.tolist(),
            self.t.tolist(),
            self.q.tolist(),
            strict=True,
        ):
            out.append(
                Pose(s, tn, self.device_id, tg, _new(RigTForm, (tuple(t), _new(Quat, tuple(q)))))
            )
        return out

    @classmethod
    def from_poses(cls, poses: Sequence[Pose], device_id: str = "") -> PoseBatch:
        n = len(poses)
        return cls(
            np.fromiter((p.seq for p in poses), np.int64, n),
            np.fromiter((p.t_ns for p in poses), np.int64, n),
            np.fromiter((p.target for p in poses), np.int64, n),
            np.array([p.rbt.t for p in poses], dtype=np.float64).reshape(n, 3),
            np.array([p.rbt.r for p in poses], dtype=np.float64).reshape(n, 4),
            device_id,
        )


# ----- vector kernels ------------------------------------------------------
def _qmul(
    aw: Any, ax: Any, ay: Any, az: Any, bw: Any, bx: Any, by: Any, bz: Any
) -> tuple[F64, F64, F64, F64]:
    """Hamilton product, the same expression as the scalar code's."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + bw * ax + ay * bz - az * by,
        aw * by + bw * ay + az * bx - ax * bz,
        aw * bz + bw * az + ax * by - ay * bx,
    )


def _qmul_into(
    o: F64, aw: Any, ax: Any, ay: Any, az: Any, bw: Any, bx: Any, by: Any, bz: Any, t: F64
) -> None:
    """o[:, 0..3] = a b (Hamilton), in `_qmul`'s order of operations (`t`: scratch of o's
    length, none of the inputs). Each component is summed in a contiguous array and then
    stored in its column of o: the 16 operations on o's strided columns took ~1.3x as
    long."""
    mul = np.multiply
    w, x, y, z = (np.empty_like(t) for _ in range(4))
    mul(aw, bw, out=w)
    w -= mul(ax, bx, out=t)
    w -= mul(ay, by, out=t)
    w -= mul(az, bz, out=t)
    mul(aw, bx, out=x)
    x += mul(bw, ax, out=t)
    x += mul(ay, bz, out=t)
    x -= mul(az, by, out=t)
    mul(aw, by, out=y)
    y += mul(bw, ay, out=t)
    y += mul(az, bx, out=t)
    y -= mul(ax, bz, out=t)
    mul(aw, bz, out=z)
    z += mul(bw, az, out=t)
    z += mul(ax, by, out=t)
    z -= mul(ay, bx, out=t)
    o[:, 0], o[:, 1], o[:, 2], o[:, 3] = w, x, y, z


def prefix_products(
    qw: F64, qx: F64, qy: F64, qz: F64, init: Sequence[float]
) -> tuple[F64, F64, F64, F64]:
    """Running products Q_i = q_i q_(i-1) ... q_0 init (newest on the left), blocked.

    Within blocks of _BLOCK the product runs left-folded over all blocks at
    once; the blocks' totals are scanned recursively and multiplied in on the
    right. Short inputs use the scalar fold, in the scalar code's order.
    """
    n = len(qw)
    iw, ix, iy, iz = (float(c) for c in init)
    if n <= 2 * _BLOCK:
        ow, ox, oy, oz = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        aw, ax, ay, az = iw, ix, iy, iz
        for i, (w, x, y, z) in enumerate(
            zip(qw.tolist(), qx.tolist(), qy.tolist(), qz.tolist(), strict=True)
        ):
            aw, ax, ay, az = (
                w * aw - x * ax - y * ay - z * az,
                w * ax + aw * x + y * az - z * ay,
                w * ay + aw * y + z * ax - x * az,
                w * az + aw * z + x * ay - y * ax,
            )
            ow[i], ox[i], oy[i], oz[i] = aw, ax, ay, az
        return ow, ox, oy, oz
    nb = -(-n // _BLOCK)
    pad = nb * _BLOCK - n

    def blocks(a: F64, fill: float) -> F64:
        if pad:
            a = np.concatenate([a, np.full(pad, fill)])
        return np.ascontiguousarray(a.reshape(nb, _BLOCK).T)  # (block position, block)

    pw, px, py, pz = blocks(qw, 1.0), blocks(qx, 0.0), blocks(qy, 0.0), blocks(qz, 0.0)
    for j in range(1, _BLOCK):
        pw[j], px[j], py[j], pz[j] = _qmul(
            pw[j], px[j], py[j], pz[j], pw[j - 1], px[j - 1], py[j - 1], pz[j - 1]
        )
    # X_b = T_(b-1) ... T_0 init: what block b's products multiply on the right
    xw, xx, xy, xz = np.empty(nb), np.empty(nb), np.empty(nb), np.empty(nb)
    xw[0], xx[0], xy[0], xz[0] = iw, ix, iy, iz
    if nb > 1:
        tw, tx, ty, tz = prefix_products(
            pw[-1, :-1], px[-1, :-1], py[-1, :-1], pz[-1, :-1], (iw, ix, iy, iz)
        )
        xw[1:], xx[1:], xy[1:], xz[1:] = tw, tx, ty, tz
    ow, ox, oy, oz = _qmul(pw, px, py, pz, xw, xx, xy, xz)
    return (
        ow.T.reshape(-1)[:n],
        ox.T.reshape(-1)[:n],
        oy.T.reshape(-1)[:n],
        oz.T.reshape(-1)[:n],
    )


_HUGE = 1 << 21  # a transparent huge page (x86-64; arm64 with 4 KiB pages)
_MADV_POPULATE_WRITE = 23  # Linux 5.14 (not in Python 3.11's mmap module)


def _prefaulted(nbytes: int) -> NDArray[np.uint8]:
    """A byte buffer whose pages are mapped up front.

    Outputs are ~80 bytes per reading; a page fault per 4 KiB costs ~9 us on
    the VMs this runs on (0.55 s for an hour of 1 kHz input, measured), and one
    populating mmap call (MAP_POPULATE) maps them ten times faster. Huge pages
    (`_huge_pages`) map them 2-4x faster again: the kernel's cost is per page.
    """
    if nbytes >= 1 << 20:
        buf = _huge_pages(nbytes)
        if buf is not None:
            return buf
        flags = getattr(mmap, "MAP_POPULATE", 0)
        if flags:
            try:
                mm = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | flags)
            except (OSError, ValueError):
                pass
            else:
                return np.frombuffer(mm, dtype=np.uint8)
    return np.empty(nbytes, np.uint8)


def _huge_pages(nbytes: int) -> NDArray[np.uint8] | None:
    """`nbytes` of anonymous memory, mapped up front in transparent huge pages where the
    kernel has them (`transparent_hugepage/enabled` "madvise" or "always"), else in
    pages of 4 KiB: an hour's 144 MB of poses in ~70 faults of 2 MiB instead of ~35 k
    of 4 KiB (MAP_POPULATE: 56-78 ms; this: 13-27 ms, same VM, same minute). The
    mapping is one huge page longer than asked, so its 2 MiB-aligned part can hold
    them; only whole huge pages are asked for (a partial one would be filled anyway:
    up to 2 MB more a batch, resident) and the rest, the tail, in small pages.
    None where the kernel cannot (no MADV_POPULATE_WRITE before Linux 5.14)."""
    hp = getattr(mmap, "MADV_HUGEPAGE", None)
    if hp is None:
        return None
    try:
        mm = mmap.mmap(-1, nbytes + _HUGE, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    except (OSError, ValueError):
        return None
    buf = np.frombuffer(mm, dtype=np.uint8)
    off = -buf.ctypes.data % _HUGE
    whole = nbytes // _HUGE * _HUGE
    try:
        if whole:
            mm.madvise(hp, off, whole)
        mm.madvise(_MADV_POPULATE_WRITE, off, -(-nbytes // mmap.PAGESIZE) * mmap.PAGESIZE)
    except OSError:
        return None
    return buf[off : off + nbytes]


class _Out:
    """Output rows in order, written into arrays preallocated for the rows expected
    (a reset can emit more; then the arrays grow)."""

    seq: I64
    t_ns: I64
    target: I64
    t: F64
    q: F64

    def __init__(self, capacity: int, device_id: str) -> None:
        self.device_id = device_id
        self.n = 0
        self.free: list[Any] = []  # free drags' spans whose rotations wait (_free_poses)
        self._alloc(max(capacity, 16))

    def _alloc(self, cap: int) -> None:
        old = self.n if hasattr(self, "seq") else None
        buf = _prefaulted(80 * cap)  # seq, t_ns, target: 8 bytes each; t: 24; q: 32
        seq = buf[: 8 * cap].view(np.int64)
        t_ns = buf[8 * cap : 16 * cap].view(np.int64)
        target = buf[16 * cap : 24 * cap].view(np.int64)
        t = buf[24 * cap : 48 * cap].view(np.float64).reshape(cap, 3)
        q = buf[48 * cap : 80 * cap].view(np.float64).reshape(cap, 4)
        if old is not None:
            k = self.n
            seq[:k], t_ns[:k], target[:k] = self.seq[:k], self.t_ns[:k], self.target[:k]
            t[:k], q[:k] = self.t[:k], self.q[:k]
        self.seq, self.t_ns, self.target, self.t, self.q = seq, t_ns, target, t, q
        # flat views for `add_poses`: a Python number stored through a memoryview costs
        # ~40 ns, through numpy's indexing ~1 us (a row of t or q from a tuple: more)
        self._views: tuple[Any, ...] = (t_ns.data, target.data, t.reshape(-1).data,
                                        q.reshape(-1).data)  # fmt: skip

    def reserve(self, k: int) -> slice:
        if self.n + k > len(self.seq):
            self._alloc(max(2 * len(self.seq), self.n + k))
        sl = slice(self.n, self.n + k)
        self.n += k
        return sl

    def add_poses(self, poses: list[Pose]) -> None:
        if not poses:
            return
        sl = self.reserve(len(poses))
        t_ns, target, tv, qv = self._views
        for i, p in zip(range(sl.start, sl.stop), poses, strict=True):
            # (seq: `result` numbers every row)
            t_ns[i] = p.t_ns
            target[i] = p.target
            (tv[3 * i], tv[3 * i + 1], tv[3 * i + 2]), r = p.rbt
            qv[4 * i], qv[4 * i + 1], qv[4 * i + 2], qv[4 * i + 3] = r

    def result(self, last_seq: int) -> PoseBatch:
        """Every row took the pipeline's next seq in order: number them in one pass."""
        k = self.n
        self.seq[:k] = np.arange(last_seq - k + 1, last_seq + 1, dtype=np.int64)
        cols = self.seq[:k], self.t_ns[:k], self.target[:k], self.t[:k], self.q[:k]
        if 2 * k < len(self.seq) and len(self.seq) > 4096:
            # far fewer rows than expected: copies, so a sink that keeps the poses (they
            # are its own, see PoseBatch) does not keep the unused rows alive too
            cols = tuple(c.copy() for c in cols)  # type: ignore[assignment]
        return PoseBatch(*cols, self.device_id)


class _Run:
    """One chunk of the batch: its counts (swapped as the mapping says) and their cumulative
    sums, local to the chunk (cx[k] is the sum of the chunk's first k readings)."""

    def __init__(self, batch: RelativeBatch, swap: bool, c0: int, c1: int) -> None:
        self.batch = batch
        self.c0 = c0
        dx, dy = batch.dx[c0:c1], batch.dy[c0:c1]
        if swap:
            dx, dy = dy, dx
        self.dx, self.dy = dx, dy
        self.cx = np.zeros(c1 - c0 + 1, np.int64)
        self.cy = np.zeros(c1 - c0 + 1, np.int64)
        np.cumsum(dx, out=self.cx[1:])
        np.cumsum(dy, out=self.cy[1:])
        self.cxv = self.cx.data  # indexing gives Python ints (faster than .item)
        self.cyv = self.cy.data
        self.moving = (dx != 0) | (dy != 0)
        self.t_ns = batch.t_ns[c0:c1]
        self._lens: memoryview = memoryview(b"")
        self._lens_gain: float | None = None

    def lengths(self, gain: float) -> memoryview:
        """The cursor's path length from the chunk's start to each position (k = 0..c1-c0:
        after k readings), in pixels, for a cursor moving `gain` pixels a count on either
        axis; made once a chunk (the gain cannot change within a batch). A memoryview:
        indexing it gives floats, so bisect works on it, and it is made without a float
        per reading (`tolist` was a third of the crossing search; a crossing probes a
        dozen). Its rounding, ~1e-16 of the running sum per reading, is within the margin
        `_crossings` keeps (1e-11 of the sum at the span's end)."""
        if self._lens_gain != gain:
            dx, dy = self.dx, self.dy
            x = dx * dx
            x += dy * dy
            a = np.empty(len(dx) + 1)
            a[0] = 0.0
            np.cumsum(np.sqrt(x), out=a[1:])
            a *= gain
            self._lens, self._lens_gain = a.data, gain
        return self._lens

    def reading(self, j: int) -> RelativeMotion:
        return self.batch.reading(self.c0 + j)


class Offload(Protocol):
    """Where a chunk's free-drag rotations (`_free_poses`, the batch path's vector pass)
    may be computed instead of here: record/forked.py's parser process, which has a core
    and time to spare. `submit` takes a chunk's `out.free` jobs with the chunk's counts
    (or returns False: then they are computed here, at once); `bind` names the array
    the rotations of the jobs submitted since the last `bind` go to (the batch's q, in
    the rows the jobs name). The owner fills them in before anything reads them."""

    def submit(self, jobs: list[Any], run: _Run) -> bool: ...
    def bind(self, q: F64) -> None: ...


class _Cols:
    """What `_free_poses` reads of an `_Out` and a `_Run`, on plain arrays."""

    def __init__(self, **kw: Any) -> None:
        self.__dict__.update(kw)


def free_rotations(q: F64, cx: I64, cy: I64, moving: NDArray[np.bool_], jobs: list[Any]) -> None:
    """`_free_poses` for `jobs` (`out.free`'s tuples) on plain arrays: the chunk's counts
    `cx`, `cy` at each position and which readings moved, the rotations into `q` at the
    rows the jobs name. What an `Offload` runs elsewhere, to the bit what runs here."""
    _free_poses(_Cols(q=q, free=list(jobs)), _Cols(cx=cx, cy=cy, moving=moving))  # type: ignore[arg-type]


def run_batch(pl: Pipeline, batch: RelativeBatch, offload: Offload | None = None) -> PoseBatch:
    """`Pipeline.feed_batch` (without a pivot). With `offload`, the free drags' rotations
    may be left to it (see `Offload`): the poses' q is then the caller's to complete."""
    n = len(batch)
    dev = pl._device(batch.device_id)
    # rows: one per moving reading with a button held (any moving one with always_drag) or
    # wheel click, plus one per button edge; more (a reset press emits every target) grow
    # the arrays. A close estimate matters: the rows' pages are mapped up front.
    n_edges = int(np.count_nonzero(batch.buttons[1:] != batch.buttons[:-1])) + 1
    n_wheel = int(np.count_nonzero(batch.wheel))
    mv = (batch.dx != 0) | (batch.dy != 0)
    if not dev.mapping.always_drag:
        mv &= batch.buttons != 0  # motion with no button held moves nothing
    moving = int(np.count_nonzero(mv))
    out = _Out(moving + n_wheel + n_edges, batch.device_id)
    if n == 0:
        return out.result(pl._seq)
    for c0 in range(0, n, _CHUNK):
        c1 = min(c0 + _CHUNK, n)
        # swap_xy and the gain cannot change within a batch (only modes do)
        run = _Run(batch, dev.swap, c0, c1)
        buttons = batch.buttons[c0:c1]
        prev = np.empty_like(buttons)
        prev[0] = dev.buttons
        prev[1:] = buttons[:-1]
        breaks = np.flatnonzero((buttons != prev) | (batch.wheel[c0:c1] != 0)).tolist()
        breaks.append(c1 - c0)
        i = 0
        for b in breaks:
            if i < b:
                _run_span(pl, dev, run, i, b, out)
            if b < c1 - c0:
                out.add_poses(pl.feed(run.reading(b)))
            i = b + 1
        if out.free:
            if offload is not None and offload.submit(out.free, run):
                out.free.clear()
            else:
                _free_poses(out, run)
    pb = out.result(pl._seq)
    if offload is not None:
        offload.bind(pb.q)
    return pb


def _run_span(pl: Pipeline, dev: _Dev, run: _Run, i0: int, i1: int, out: _Out) -> None:
    """Readings i0..i1-1 of a chunk: constant buttons, no wheel."""
    while i0 < i1:
        d = dev.drag
        if d is None or d is not pl._m._drag:
            # motion might start a drag (always_drag, a drag another device ended,
            # a target switch): let feed handle the first moving reading
            mv = np.flatnonzero(run.moving[i0:i1])
            if not len(mv):
                break
            j = i0 + int(mv[0])
            out.add_poses(pl.feed(run.reading(j)))
            i0 = j + 1
            if dev.drag is None:
                break  # nothing to drag with these buttons: the rest moves nothing
            continue
        step = dev.step
        r0 = out.n
        if step == pl._step_free:
            _rotate_span(pl, dev, d, run, i0, i1, out)
            if d.trk is not None:
                _sample(d.trk, out, r0)
        elif step == pl._step_roll and d.axis is None:
            _roll_span(pl, dev, d, run, i0, i1, out)
            if d.trk is not None:
                _sample(d.trk, out, r0)
        elif step == pl._step_turn and d.pv is None:
            _turn_span(pl, dev, d, run, i0, i1, out)
        elif step == pl._step_translate:
            _translate_span(pl, dev, d, run, i0, i1, out)
        else:
            for j in range(i0, i1):
                if run.moving[j]:
                    out.add_poses(pl.feed(run.reading(j)))
        break
    pl._last_t = int(run.t_ns[i1 - 1])


def _turn_span(pl: Pipeline, dev: _Dev, d: _Drag, run: _Run, i0: int, i1: int, out: _Out) -> None:
    """Turntable drag of a relative device: the yaw and clamped pitch run sequentially on
    floats (the clamp depends on the path), with math's cos and sin as feed's; the
    quaternion products are vectorised in feed's order of operations (bit for bit)."""
    k = d.inv_r
    lo, hi = pl._m._pitch
    eye = d.target == 0
    sx, sy = dev.sx, dev.sy
    psi, th = d.psi, d.theta
    cos, sin = math.cos, math.sin
    psis: list[float] = []
    ths: list[float] = []
    trig: list[tuple[float, float, float, float]] = []
    for a, b in zip(run.dx[i0:i1].tolist(), run.dy[i0:i1].tolist(), strict=True):
        if not (a or b):
            continue
        px = sx * a
        py = sy * b
        theta = th
        if eye:
            psi = psi - px * k
            th = theta + py * k
        else:
            psi = psi + px * k
            th = theta - py * k
        if th > hi:
            th = hi if theta <= hi else min(th, theta)
        elif th < lo:
            th = lo if theta >= lo else max(th, theta)
        hp = 0.5 * psi
        ht = 0.5 * th
        trig.append((cos(hp), sin(hp), cos(ht), sin(ht)))
        psis.append(psi)
        ths.append(th)
    d.psi, d.theta = psi, th
    sl, _ = _rows(pl, d, run, i0, i1, out)
    if sl.stop == sl.start:
        return
    c = np.asarray(trig, np.float64)
    cy, sy_, cx, sx_ = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
    frame = d.frame
    assert frame is not None
    if frame.eye:  # Ry(psi) Rx(theta)
        kw, kx, ky, kz = cy * cx, cy * sx_, sy_ * cx, -sy_ * sx_
    else:  # Rx(theta) Ry(psi)
        kw, kx, ky, kz = cx * cy, sx_ * cy, cx * sy_, sx_ * sy_
    if not frame.lid:
        aw, ax, ay, az = frame.left
        kw, kx, ky, kz = (
            aw * kw - ax * kx - ay * ky - az * kz,
            aw * kx + kw * ax + ay * kz - az * ky,
            aw * ky + kw * ay + az * kx - ax * kz,
            aw * kz + kw * az + ax * ky - ay * kx,
        )
    if not frame.rid:
        bw, bx, by, bz = frame.right
        kw, kx, ky, kz = (
            kw * bw - kx * bx - ky * by - kz * bz,
            kw * bx + bw * kx + ky * bz - kz * by,
            kw * by + bw * ky + kz * bx - kx * bz,
            kw * bz + bw * kz + kx * by - ky * bx,
        )
    out.t[sl] = d.t0
    q = out.q[sl]
    q[:, 0], q[:, 1], q[:, 2], q[:, 3] = kw, kx, ky, kz
    _set_last(pl, d, out, sl)
    if d.trk is not None:
        _sample(d.trk, out, sl.start, psis, ths)


def _sample(
    trk: list[tuple[int, RigTForm, float, float]],
    out: _Out,
    r0: int,
    psis: list[float] | None = None,
    ths: list[float] | None = None,
) -> None:
    """Inertia: the span's poses (rows r0..) as release-velocity samples, as feed appends
    them, but only those a release can still use: the last 2 windows and one before
    (release_spin picks the latest sample at least one window before the release)."""
    r1 = out.n
    if r1 <= r0:
        return
    t_ns = out.t_ns
    cut = int(t_ns[r1 - 1]) - 2 * WINDOW_NS
    k = r0 + int(np.searchsorted(t_ns[r0:r1], cut, side="right"))
    k = max(r0, k - 1)
    if k > r0:
        trk.clear()  # every earlier sample is older than the one kept before the cut
    ts = t_ns[k:r1].tolist()
    tt = out.t[k:r1].tolist()
    qq = out.q[k:r1].tolist()
    n = r1 - k
    ps = [0.0] * n if psis is None else psis[k - r0 :]
    th = [0.0] * n if ths is None else ths[k - r0 :]
    for t, (x, y, z), q, a, b in zip(ts, tt, qq, ps, th, strict=True):
        trk.append((t, _new(RigTForm, ((x, y, z), _new(Quat, q))), a, b))


def _rows(pl: Pipeline, d: _Drag, run: _Run, i0: int, i1: int, out: _Out) -> tuple[slice, Any]:
    """Reserve output rows for the readings of i0..i1-1 that moved (the others move nothing);
    returns the rows and the mask of moving readings (None: all moved)."""
    mask: Any = run.moving[i0:i1]
    if mask.all():
        m = i1 - i0
        t_ns = run.t_ns[i0:i1]
        mask = None
    else:
        t_ns = run.t_ns[i0:i1][mask]
        m = len(t_ns)
    sl = out.reserve(m)
    pl._seq += m  # seq is numbered at the end: every row takes the next one
    out.t_ns[sl] = t_ns
    out.target[sl] = d.target
    return sl, mask


def _set_last(pl: Pipeline, d: _Drag, out: _Out, sl: slice) -> None:
    """The manipulator's current pose: the last row, as feed would have left it."""
    if sl.stop == sl.start:
        return
    lt = out.t[sl.stop - 1].tolist()
    lq = out.q[sl.stop - 1].tolist()
    pl._m._set_pose(
        d.target, _new(RigTForm, ((lt[0], lt[1], lt[2]), _new(Quat, (lq[0], lq[1], lq[2], lq[3]))))
    )


def commit_chain(d: _Drag, rims: Sequence[float]) -> list[float]:
    """`Pipeline._commit_free(d, rx, ry)` for the rim points (rims[2i], rims[2i + 1]) in
    order, bit for bit (its operations in its order, on floats, without a call, a Quat and
    a pose per point): returns b after every commit, flat (4 a commit; for the eye,
    whose frame turns with b, 13: b and then d.m9), and leaves d.b and d.m9 as the last
    commit leaves them. The manipulator's pose is the caller's."""
    assert d.pv is None  # turning about a pivot moves the origin: only feed does that
    hyper = d.hyper
    radius = d.radius
    trackball = d.mode == "trackball"
    eye = d.target == EYE_TARGET
    nat = _native
    if nat is not None:
        out, b, d.m9 = nat.commit(rims, d.b, d.m9, radius, hyper, trackball, eye)
        d.b = _new(Quat, b)
        return out
    sqrt = math.sqrt
    m = d.m9
    m0, m1, _, m3, m4, _, m6, m7, _ = m  # (locals: the frame only turns for the eye)
    bw, bx, by, bz = d.b
    bs: list[float] = []
    put = bs.extend
    it = iter(rims)
    for rx, ry in zip(it, it, strict=True):
        if hyper:
            vx, vy, vz = sphere_point(rx, ry, radius, True)
        else:
            rr = 1.0 / sqrt(rx * rx + ry * ry)
            vx = rx * rr
            vy = ry * rr
            vz = 0.0
        if trackball:
            hz = vz + 1.0
            n = 1.0 / sqrt(vx * vx + vy * vy + hz * hz)
            mw = hz * n
            mx = -vy * n
            my = vx * n
        else:
            mw = vz
            mx = -vy
            my = vx
        wx = m0 * mx + m1 * my
        wy = m3 * mx + m4 * my
        wz = m6 * mx + m7 * my
        qw = mw * bw - wx * bx - wy * by - wz * bz
        qx = mw * bx + bw * wx + wy * bz - wz * by
        qy = mw * by + bw * wy + wz * bx - wx * bz
        qz = mw * bz + bw * wz + wx * by - wy * bx
        n = 1.0 / sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        bw = qw * n
        bx = qx * n
        by = qy * n
        bz = qz * n
        if eye:  # the eye's frame turns with it
            m = _matrix((bw, bx, by, bz), -1.0)
            m0, m1, _, m3, m4, _, m6, m7, _ = m
            put((bw, bx, by, bz, *m))
        else:
            put((bw, bx, by, bz))
    d.b = _new(Quat, (bw, bx, by, bz))
    d.m9 = m
    return bs


def _crossings(
    pl: Pipeline, dev: _Dev, d: _Drag, run: _Run, i0: int, i1: int
) -> tuple[list[float], list[float]]:
    """Pass 1 of `_rotate_span`, in 2-D: every re-anchoring of readings i0..i1-1, as
    `feed` would make them. Returns the segments between them, 6 numbers each, flat: the
    anchor's counts cx, cy and offset ux, uy; the segment's first reading (the crossing's,
    from i0; 0 for the first segment, which starts where the span does); how many rim
    points were committed before it. Then the rim points rx, ry, in order. Leaves the
    device's cursor as feed leaves it."""
    sx, sy, r2 = dev.sx, dev.sy, d.r2
    # A crossing is the first reading whose cursor u + s * (integer counts), feed's exact
    # formula, leaves the sphere. The path length L bounds how far the cursor can have
    # moved (|o_k - o_m| <= L_k - L_m), so from a cursor at distance D inside the rim
    # every position before the first with L_k >= L_m + D is inside: the search jumps
    # there (bisect) and tests it exactly; a few jumps per re-anchoring, none missed.
    # The margin covers the rounding of L and of |o_m|. (|sx| = |sy|: the gain.)
    lens = run.lengths(abs(sx))  # lens[p]: from the chunk's start to position p
    rad = d.radius - (1e-6 + 1e-11 * lens[i1] + 1e-12 * d.radius)
    ux, uy = dev.ux, dev.uy
    cxs = run.cxv  # the counts at each position of the chunk, as Python ints
    cys = run.cyv
    bx = cxs[i0] - dev.nx  # the anchor's counts
    by = cys[i0] - dev.ny
    segs: list[float] = [bx, by, ux, uy, 0, 0]
    rims: list[float] = []
    omx = ux + sx * dev.nx  # the cursor at i0
    omy = uy + sy * dev.ny
    nat = _native
    walk = _walk if nat is None else nat.walk
    ux, uy, bx, by = walk(
        lens,
        cxs,
        cys,
        i0,
        i1,
        sx,
        sy,
        r2,
        rad,
        ux,
        uy,
        bx,
        by,
        omx,
        omy,
        dev.ox,
        dev.oy,
        segs,
        rims,
    )
    # the scalar state after the span, exactly as feed leaves it
    nx = cxs[i1] - bx
    ny = cys[i1] - by
    if rims:
        dev.ux, dev.uy = ux, uy
    dev.nx, dev.ny = nx, ny
    dev.ox = ux + sx * nx
    dev.oy = uy + sy * ny
    return segs, rims


def _walk(
    lens: memoryview,
    cxs: memoryview,
    cys: memoryview,
    i0: int,
    i1: int,
    sx: float,
    sy: float,
    r2: float,
    rad: float,
    ux: float,
    uy: float,
    bx: int,
    by: int,
    omx: float,
    omy: float,
    ox0: float,
    oy0: float,
    segs: list[float],
    rims: list[float],
) -> tuple[float, float, int, int]:
    """`_crossings`' loop: from the anchor (counts bx, by; offset ux, uy) and the cursor
    (omx, omy) at position i0 (ox0, oy0: the device's cursor there, as feed has it),
    appends each re-anchoring's segment to `segs` and its rim points to `rims`, and
    returns the last anchor's (ux, uy, bx, by). controller/_native.c's `walk` is this
    loop in C, to the bit; this one runs without a compiler and is its oracle."""
    put = segs.extend
    rim = rims.append
    sqrt = math.sqrt
    bisect = bisect_left
    end = i1 + 1  # positions i0..i1 of the chunk: after 0..i1-i0 of the span's readings
    pos = i0
    while True:
        # (bounded first: the next crossing is nearly always within a few dozen readings)
        x = lens[pos] + (rad - sqrt(omx * omx + omy * omy))
        hi = pos + 64
        if hi < end:
            k = bisect(lens, x, pos + 1, hi)
            if k == hi:
                k = bisect(lens, x, hi, end)
        else:
            k = bisect(lens, x, pos + 1, end)
        if k == end:
            break  # the rest of the span stays inside
        bx_ = cxs[k]
        by_ = cys[k]
        ox = ux + sx * (bx_ - bx)
        oy = uy + sy * (by_ - by)
        if ox * ox + oy * oy <= r2:
            pos = k  # near the rim but inside: not a crossing
            omx = ox
            omy = oy
            continue
        j = k - 1  # the position before the reading that crossed
        if j != i0:
            px = ux + sx * (cxs[j] - bx)
            py = uy + sy * (cys[j] - by)
        else:
            px = ox0
            py = oy0
        # Pipeline._rim_walk (feed's `_reanchor` runs it), its operations in its order,
        # here without the call (the batch path's most frequent step on a fast spin;
        # tests/controller/test_batch_rim.py holds the two to the bit)
        while True:
            ddx = ox - px
            ddy = oy - py
            a = ddx * ddx + ddy * ddy
            b = 2.0 * (px * ddx + py * ddy)
            c = px * px + py * py - r2
            disc = b * b - 4.0 * a * c
            sq = sqrt(0.0 if disc < 0.0 else disc)
            if b >= 0.0:
                q = -0.5 * (b + sq)
                s = c / q if q != 0.0 else 0.0
            else:
                s = 0.5 * (sq - b) / a
            if s < 0.0:
                s = 0.0
            elif s > 1.0:
                s = 1.0
            rx = px + s * ddx
            ry = py + s * ddy
            rim(rx)
            rim(ry)
            ox -= rx
            oy -= ry
            if ox * ox + oy * oy <= r2:
                break
            px = py = 0.0
        ux = ox
        uy = oy
        bx = bx_
        by = by_
        put((bx, by, ux, uy, j - i0, len(rims) >> 1))
        pos = k
        omx = ux
        omy = uy
    return ux, uy, bx, by


def _rotate_span(pl: Pipeline, dev: _Dev, d: _Drag, run: _Run, i0: int, i1: int, out: _Out) -> None:
    """Free arcball / trackball drag of a relative device, with re-anchoring.

    Three passes: the crossings and their rim points, in 2-D (where the cursor leaves
    the sphere does not depend on the rotation: `_crossings`), the commits at all rim
    points (`commit_chain`), then the poses of all readings, all segments at once. The
    last pass waits for the chunk's other free drags (`_free_poses`, one pass for all:
    numpy's cost per call was most of it for a span of a few thousand readings); the
    manipulator gets the span's last pose now (`_set_last_free`), as feed would leave it,
    for the feed calls between spans. With inertia the poses are made at once (the
    release samples them)."""
    b0 = d.b
    m0 = d.m9
    segs, rims = _crossings(pl, dev, d, run, i0, i1)
    bs = commit_chain(d, rims) if len(segs) > 6 else []
    sl, _ = _rows(pl, d, run, i0, i1, out)
    if sl.stop == sl.start:
        return
    out.t[sl] = d.t0  # rotation about the target's origin keeps its translation
    eye = d.target == EYE_TARGET
    key = (d.hyper, d.mode == "trackball", eye, d.r2, d.inv_r, dev.sx, dev.sy, () if eye else m0)
    bl = [*b0, *m0, *bs] if eye else [*b0, *bs]
    out.free.append((key, sl.start, sl.stop, i0, i1, segs, bl))
    if d.trk is not None:
        _free_poses(out, run)
    _set_last_free(pl, d, dev)


def _set_last_free(pl: Pipeline, d: _Drag, dev: _Dev) -> None:
    """The manipulator's pose after a free drag's span: feed's own arithmetic
    (`_free_rbt`) at the cursor the span left (`dev.ox`, `dev.oy`), so it is the span's
    last row to the bit."""
    ox, oy = dev.ox, dev.oy
    pl._m._set_pose(d.target, _free_rbt(d, ox, oy, ox * ox + oy * oy))


def _free_poses(out: _Out, run: _Run) -> None:
    """The rotations of the free drags' spans waiting in `out.free` (all of `run`'s chunk),
    into their rows: one vector pass for the spans that share their constants (the
    sphere, the mapping, the gain, and the frame unless it is the eye's, which turns)."""
    groups: dict[Any, list[Any]] = {}
    for job in out.free:
        groups.setdefault(job[0], []).append(job)
    out.free.clear()
    for key, jobs in groups.items():
        _free_group(out, run, key, jobs)


def _floats(parts: list[Any]) -> F64:
    """Lists of floats (a job as `_rotate_span` makes it) or float64 arrays (as the forked
    parser unpacks one: views of its ring), joined into one float64 array."""
    if parts and isinstance(parts[0], np.ndarray):
        return parts[0] if len(parts) == 1 else np.concatenate(parts)
    flat: list[float] = []
    for x in parts:
        flat += x
    return np.fromiter(flat, np.float64, len(flat))


def _free_group(out: _Out, run: _Run, key: Any, jobs: list[Any]) -> None:
    hyper, trackball, eye, r2, inv_r, sx, sy, m0 = key
    w = 13 if eye else 4
    sgs = [j[5] for j in jobs]
    bls = [j[6] for j in jobs]
    nsegs = [len(x) // 6 for x in sgs]
    nbs = [len(x) // w for x in bls]
    segs = _floats(sgs)
    bl = _floats(bls)
    nat = _native
    if nat is not None:  # the passes below, one reading at a time, to the bit
        spec = [(*j[1:5], ns, nb) for j, ns, nb in zip(jobs, nsegs, nbs, strict=True)]
        nat.rotations(
            out.q, run.cx, run.cy, run.moving, segs, bl, np.array(spec, np.int64),
            hyper, trackball, eye, r2, inv_r, sx, sy, m0,
        )  # fmt: skip
        return
    nj = len(jobs)
    cols = np.array([j[1:5] for j in jobs], np.intp).T  # row start, stop, i0, i1
    r0s, r1s, i0s, i1s = cols[0], cols[1], cols[2], cols[3]
    nseg = len(segs) // 6
    # A table of each segment's values (a row each): the anchor's counts and offset,
    # b (and the eye's frame, which turns with b) before the segment, repeated over its
    # rows (its moving readings). The counts are exact in float64, so (counts - anchor)
    # is the integer feed multiplies by s.
    sg = segs.reshape(nseg, 6)
    jid = np.repeat(np.arange(nj), nsegs)
    base = np.zeros(nj, np.intp)
    np.cumsum(nbs[:-1], out=base[1:])
    tab = np.empty((nseg, 4 + w))
    tab[:, :4] = sg[:, :4]
    tab[:, 4:] = bl.reshape(-1, w)[base[jid] + sg[:, 5].astype(np.intp)]
    starts = i0s[jid] + sg[:, 4].astype(np.intp)
    ends = np.empty_like(starts)
    ends[:-1] = starts[1:]
    ends[np.cumsum(nsegs) - 1] = i1s
    moving = run.moving
    cm = np.zeros(len(moving) + 1, np.intp)  # moving readings before each position
    np.cumsum(moving, out=cm[1:])
    cnt = cm[ends] - cm[starts]
    if nj == 1:
        idx = np.flatnonzero(moving[i0s[0] : i1s[0]])
        idx += i0s[0]
    else:
        marks = np.zeros(len(moving) + 1, np.int8)
        marks[i0s] = 1
        marks[i1s] -= 1
        inside = np.cumsum(marks[:-1], dtype=np.int8).view(np.bool_)
        idx = np.flatnonzero(moving & inside)
    nrows = len(idx)
    assert nrows == int((r1s - r0s).sum())
    idx += 1  # the counts after each reading
    rep = np.repeat(tab.T, cnt, axis=1)
    ox = np.subtract(run.cx[idx], rep[0])
    ox *= sx
    ox += rep[2]
    oy = np.subtract(run.cy[idx], rep[1])
    oy *= sy
    oy += rep[3]
    # ego motion (the eye's drag): the frame turns with the eye
    m = rep[8:] if eye else m0
    contiguous = int(r1s[-1] - r0s[0]) == nrows
    q = out.q[int(r0s[0]) : int(r1s[-1])] if contiguous else np.empty((nrows, 4))
    _free_quats(ox, oy, hyper, trackball, r2, inv_r, m, rep[4:8], q)
    if not contiguous:  # feed's rows (button edges) between the spans: a copy a span
        k = 0
        for r0, r1 in zip(r0s.tolist(), r1s.tolist(), strict=True):
            out.q[r0:r1] = q[k : k + r1 - r0]
            k += r1 - r0


def _free_quats(
    ox: F64, oy: F64, hyper: bool, trackball: bool, r2: float, inv_r: float, m: Any, bq: Any,
    q: F64,
) -> None:  # fmt: skip
    """q = the free drag's rotations at cursor offsets (ox, oy) from the anchor (the sphere
    point, the arcball or trackball rotation to it in the frame `m`, then b `bq`), in
    feed's operations in feed's order (a product's or a sum's two operands may swap: IEEE
    rounding is commutative), mostly in place (ox and oy are used up)."""
    tmp: F64 = np.empty_like(ox)
    rho2 = ox * ox
    np.multiply(oy, oy, out=tmp)
    rho2 += tmp
    if hyper:
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(
                rho2 <= 0.5 * r2,
                np.sqrt(np.maximum(r2 - rho2, 0.0)),
                0.5 * r2 / np.sqrt(rho2),
            )
        nn = z * z
        nn += rho2
        np.sqrt(nn, out=nn)
        np.divide(1.0, nn, out=nn)
        vx = ox
        vx *= nn
        vy = oy
        vy *= nn
        vz = z
        vz *= nn
    else:
        vx = ox
        vx *= inv_r
        vy = oy
        vy *= inv_r
        vz = np.subtract(r2, rho2, out=rho2)
        np.sqrt(vz, out=vz)
        vz *= inv_r
    if trackball:
        hz = vz
        hz += 1.0
        nn = vx * vx
        np.multiply(vy, vy, out=tmp)
        nn += tmp
        np.multiply(hz, hz, out=tmp)
        nn += tmp
        np.sqrt(nn, out=nn)
        np.divide(1.0, nn, out=nn)
        mw = hz
        mw *= nn
        mx = np.negative(vy, out=vy)
        mx *= nn
        my = vx
        my *= nn
    else:
        mw = vz
        mx = np.negative(vy, out=vy)
        my = vx
    # w = M (mx, my, 0): the drag's frame applied to the sphere point's vector part
    wx = m[0] * mx
    np.multiply(m[1], my, out=tmp)
    wx += tmp
    wy = m[3] * mx
    np.multiply(m[4], my, out=tmp)
    wy += tmp
    wz = m[6] * mx
    np.multiply(m[7], my, out=tmp)
    wz += tmp
    _qmul_into(q, mw, wx, wy, wz, bq[0], bq[1], bq[2], bq[3], tmp)


def _roll_span(pl: Pipeline, dev: _Dev, d: _Drag, run: _Run, i0: int, i1: int, out: _Out) -> None:
    """Rolling drag: per-reading rotations, accumulated by a prefix product."""
    sl, mask = _rows(pl, d, run, i0, i1, out)
    if sl.stop == sl.start:
        return
    rdx = run.dx[i0:i1]
    rdy = run.dy[i0:i1]
    if mask is not None:
        rdx = rdx[mask]
        rdy = rdy[mask]
    mx = dev.rsx * rdx
    my = dev.rsy * rdy
    dist = np.sqrt(mx * mx + my * my)
    ux = mx / dist
    uy = my / dist
    h = 0.5 * (dist * dev.roll_k)
    s = np.sin(h)
    qw = np.cos(h)
    qx = -uy * s
    qy = ux * s
    qz = np.zeros_like(qw)
    aw, ax, ay, az = prefix_products(qw, qx, qy, qz, d.acc)
    d.acc = _new(Quat, (float(aw[-1]), float(ax[-1]), float(ay[-1]), float(az[-1])))
    m = d.m9
    wx = m[0] * ax + m[1] * ay + m[2] * az
    wy = m[3] * ax + m[4] * ay + m[5] * az
    wz = m[6] * ax + m[7] * ay + m[8] * az
    bw, bx, by, bz = d.b
    q = out.q
    q[sl, 0] = aw * bw - wx * bx - wy * by - wz * bz
    q[sl, 1] = aw * bx + bw * wx + wy * bz - wz * by
    q[sl, 2] = aw * by + bw * wy + wz * bx - wx * bz
    q[sl, 3] = aw * bz + bw * wz + wx * by - wy * bx
    out.t[sl] = d.t0
    _set_last(pl, d, out, sl)


def _translate_span(
    pl: Pipeline, dev: _Dev, d: _Drag, run: _Run, i0: int, i1: int, out: _Out
) -> None:
    """Translate / zoom drag: the offset is linear in the exact counts."""
    nx = run.cx[i0 + 1 : i1 + 1] - (int(run.cx[i0]) - dev.nx)
    ny = run.cy[i0 + 1 : i1 + 1] - (int(run.cy[i0]) - dev.ny)
    ox = dev.sx * nx
    oy = dev.sy * ny
    dev.nx = int(nx[-1])
    dev.ny = int(ny[-1])
    dev.ox = float(ox[-1])
    dev.oy = float(oy[-1])
    zero = np.zeros_like(ox)
    if d.action == "translate":
        px, py, pz = ox, oy, zero
    else:
        px, py, pz = zero, zero, -oy
    sl, mask = _rows(pl, d, run, i0, i1, out)
    if sl.stop == sl.start:
        return
    if mask is not None:
        px, py, pz = px[mask], py[mask], pz[mask]
    k = d.k9
    t0x, t0y, t0z = d.t0
    t = out.t
    t[sl, 0] = t0x + (k[0] * px + k[1] * py + k[2] * pz)
    t[sl, 1] = t0y + (k[3] * px + k[4] * py + k[5] * pz)
    t[sl, 2] = t0z + (k[6] * px + k[7] * py + k[8] * pz)
    out.q[sl] = d.b
    _set_last(pl, d, out, sl)
