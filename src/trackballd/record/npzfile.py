"""Writing a NumPy .npz from arrays in pieces, fast: what `np.savez` writes (stored .npy
members in a zip, the local headers with zip64 sizes as `force_zip64` makes them), each
member streamed from its pieces (joining them would copy every pose once more).

Where the time of an hour's 158 MB went, and what this does about it (2-core ext4 VM):

- The CRC-32 of every member (~0.05 s an hour) is computed in a second thread while this
  one writes the bytes (`zlib.crc32` releases the GIL); each local header's CRC field is
  filled in with `pwrite` once its member is written.
- An existing file is unlinked first and the new one created, rather than truncated:
  ext4 makes a truncate wait for the old blocks' writeback (a replay run a second time
  waited 0.05-0.2 s in `open(O_TRUNC)`), and on closing a file truncated and written
  again it starts the new blocks' writeback at once (`auto_da_alloc`, 0.03-0.08 s).
  Only a regular file with one link is replaced so (a symlink's target, a hard-linked
  file or a device is written in place, as `open(path, "wb")` would).
- The bytes go to the kernel with `os.write`, a member's pieces one call each, into
  blocks allocated up front (`_reserve`: ext4 otherwise reserves its delayed allocation
  page by page as they are written; the hour's 158 MB in 33 ms against 46, median of 8).

The zip format: PKWARE's APPNOTE.TXT (4.3.7 local header, 4.3.12 central directory,
4.3.14-16 zip64 end records, 4.5.3 the zip64 extra field), as CPython's zipfile writes it.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import stat
import struct
import sys
import threading
import time
import zlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.lib import format as npformat
from numpy.typing import NDArray

ZIP64_LIMIT = (1 << 31) - 1  # as zipfile: sizes and offsets past this take zip64 fields
_VERSION = 45  # "made by" / "needed": 4.5 (zip64)
_LOCAL = struct.Struct("<4s2B4HL2L2H")
_CENTRAL = struct.Struct("<4s4B4HL2L5H2L")
_END = struct.Struct("<4s4H2LH")
_END64 = struct.Struct("<4sQ2H2L4Q")
_LOCATOR = struct.Struct("<4sLQL")
_CRC_AT = 14  # the CRC field's offset in a local header


def _replace_fresh(path: str | os.PathLike[str]) -> None:
    """Unlink an existing regular, singly linked file at `path` (see the module doc)."""
    try:
        st = os.lstat(path)
    except OSError:
        return
    if stat.S_ISREG(st.st_mode) and st.st_nlink == 1:
        with contextlib.suppress(OSError):  # then it is truncated, as before
            os.unlink(path)


_FALLOC_FL_KEEP_SIZE = 1  # linux/falloc.h: blocks past the end, the size unchanged
_fallocate: list[Any] = []  # libc's fallocate(2), once looked up (or None)


def _reserve(fd: int, nbytes: int) -> None:
    """Allocate the file's first `nbytes` of blocks (Linux fallocate(2), keeping its size:
    what is not written stays out of it). Best effort: libc's `fallocate` does not fall
    back to writing zeros as `posix_fallocate` does, and anything it refuses (a file
    system or a device without it, no space: the writes then say so) is left to them."""
    if nbytes < 1 << 20 or not sys.platform.startswith("linux"):
        return
    if not _fallocate:
        fn: Any = None
        with contextlib.suppress(OSError, AttributeError):
            fn = ctypes.CDLL(None).fallocate
            fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64]
            fn.restype = ctypes.c_int
        _fallocate.append(fn)
    fn = _fallocate[0]
    if fn is not None:
        fn(fd, _FALLOC_FL_KEEP_SIZE, 0, nbytes)


def _write_all(fd: int, data: Any) -> None:
    view = memoryview(data).cast("B")
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _npy_header(parts: Sequence[NDArray[Any]]) -> bytes:
    dtype = parts[0].dtype
    shape = (sum(len(p) for p in parts), *parts[0].shape[1:])
    header = {"descr": npformat.dtype_to_descr(dtype), "fortran_order": False, "shape": shape}
    buf = io.BytesIO()
    npformat.write_array_header_1_0(buf, header)
    return buf.getvalue()


def write_npz(path: str | os.PathLike[str], members: dict[str, list[NDArray[Any]]]) -> None:
    """Write `members` (name -> pieces joined along their first axis; all of one dtype and
    trailing shape) to `path` as `np.savez(path, **joined)` would. OSError on failure,
    after removing the partial file."""
    names = list(members)
    heads: list[bytes] = []
    datas: list[list[NDArray[Any]]] = []
    for name in names:
        parts = members[name]
        dtype = parts[0].dtype
        # (empty pieces hold no bytes, and a memoryview cannot cast an empty 2-D one)
        datas.append([np.ascontiguousarray(p, dtype).reshape(-1) for p in parts if p.size])
        heads.append(_npy_header(parts))
    crcs: list[int | None] = [None] * len(names)
    ready = [threading.Event() for _ in names]

    def crc_all() -> None:
        for k, (head, parts) in enumerate(zip(heads, datas, strict=True)):
            c = zlib.crc32(head)
            for p in parts:
                c = zlib.crc32(p.data.cast("B"), c)
            crcs[k] = c
            ready[k].set()

    th = threading.Thread(target=crc_all, name="npz crc", daemon=True)
    th.start()
    y, mo, d, h, mi, s = time.localtime()[:6]
    dostime = (h << 11) | (mi << 5) | (s // 2)
    dosdate = ((y - 1980) << 9) | (mo << 5) | d
    _replace_fresh(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0), 0o666)
    try:
        _reserve(fd, sum(50 + len(n) + 4 + len(h) + sum(p.nbytes for p in d)
                         for n, h, d in zip(names, heads, datas, strict=True)))  # fmt: skip
        central: list[bytes] = []
        pos = 0
        for k, name in enumerate(names):
            fname = (name + ".npy").encode("ascii")
            size = len(heads[k]) + sum(p.nbytes for p in datas[k])
            extra = struct.pack("<HHQQ", 1, 16, size, size)
            local = _LOCAL.pack(
                b"PK\x03\x04", _VERSION, 0, 0, 0, dostime, dosdate, 0,
                0xFFFFFFFF, 0xFFFFFFFF, len(fname), len(extra),
            )  # fmt: skip
            _write_all(fd, local + fname + extra + heads[k])
            for p in datas[k]:
                _write_all(fd, p)
            ready[k].wait()
            crc = crcs[k]
            assert crc is not None
            os.pwrite(fd, struct.pack("<L", crc), pos + _CRC_AT)
            zext: list[int] = []
            csize = size
            if size > ZIP64_LIMIT:
                zext += [size, size]
                csize = 0xFFFFFFFF
            offset = pos
            if pos > ZIP64_LIMIT:
                zext.append(pos)
                offset = 0xFFFFFFFF
            cextra = struct.pack(f"<HH{len(zext)}Q", 1, 8 * len(zext), *zext) if zext else b""
            entry = _CENTRAL.pack(
                b"PK\x01\x02", _VERSION, 3, _VERSION, 0, 0, 0, dostime, dosdate, crc,
                csize, csize, len(fname), len(cextra), 0, 0, 0, 0o600 << 16, offset,
            )  # fmt: skip
            central.append(entry + fname + cextra)
            pos += len(local) + len(fname) + len(extra) + size
        cdir = b"".join(central)
        count, cd_size, cd_at = len(names), len(cdir), pos
        tail = b""
        if count >= 0xFFFF or cd_size > ZIP64_LIMIT or cd_at > ZIP64_LIMIT:
            end64_at = cd_at + cd_size
            tail = _END64.pack(
                b"PK\x06\x06", 44, _VERSION, _VERSION, 0, 0, count, count, cd_size, cd_at
            ) + _LOCATOR.pack(b"PK\x06\x07", 0, end64_at, 1)
            count, cd_size, cd_at = min(count, 0xFFFF), min(cd_size, 0xFFFFFFFF), 0xFFFFFFFF
        end = _END.pack(b"PK\x05\x06", 0, 0, count, count, cd_size, cd_at, 0)
        _write_all(fd, cdir + tail + end)
    except BaseException:
        th.join()
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(path)  # no half-written .npz left behind
        raise
    th.join()
    os.close(fd)


__all__ = ["write_npz"]
