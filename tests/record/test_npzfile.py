"""`record/npzfile.write_npz`: what np.savez writes (np.load and zipfile are the oracles:
both check every member's CRC), from pieces, with zip64 fields past the limits, and how an
existing file is replaced."""

from __future__ import annotations

import os
import zipfile

import numpy as np
import pytest

from trackballd.record import npzfile
from trackballd.record.npzfile import write_npz


def _members(rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    return {
        "devices": [np.array(["a", "mouse/2"], dtype=str)],
        "seq": [np.arange(5, dtype=np.int64), np.arange(5, 9, dtype=np.int64)],
        "t": [rng.normal(size=(3, 3)), np.empty((0, 3)), rng.normal(size=(7, 3))],
        "q": [rng.normal(size=(10, 4))],
        "empty": [np.empty((0, 4))],
    }


def _check(path, members) -> None:
    with zipfile.ZipFile(path) as z:
        assert z.testzip() is None  # every member's CRC
        assert z.namelist() == [k + ".npy" for k in members]
    with np.load(path) as got:
        assert list(got.keys()) == list(members)
        for k, parts in members.items():
            want = np.concatenate(parts)
            assert got[k].dtype == want.dtype and got[k].shape == want.shape, k
            assert got[k].tobytes() == want.tobytes(), k


def test_pieces_load_as_their_join(tmp_path) -> None:
    m = _members(np.random.default_rng(1))
    write_npz(tmp_path / "x.npz", m)
    _check(tmp_path / "x.npz", m)


def test_zip64_fields_past_the_limit(tmp_path, monkeypatch) -> None:
    # sizes and offsets past the limit take zip64 fields in the central directory and a
    # zip64 end record: a small limit makes this file need them all
    monkeypatch.setattr(npzfile, "ZIP64_LIMIT", 100)
    m = _members(np.random.default_rng(2))
    write_npz(tmp_path / "x.npz", m)
    data = (tmp_path / "x.npz").read_bytes()
    assert b"PK\x06\x06" in data and b"PK\x06\x07" in data
    _check(tmp_path / "x.npz", m)


def test_an_existing_file_is_replaced_by_a_new_one(tmp_path) -> None:
    out = tmp_path / "x.npz"
    out.write_bytes(b"old" * 100_000)
    reader = open(out, "rb")  # noqa: SIM115 (held open across the write)
    try:
        old_inode = os.fstat(reader.fileno()).st_ino
        m = _members(np.random.default_rng(3))
        write_npz(out, m)
        _check(out, m)
        # a reader of the old file still reads the old bytes, not a truncated file
        assert reader.read(3) == b"old"
        assert os.stat(out).st_ino != old_inode
    finally:
        reader.close()


def test_through_a_symlink_and_to_a_hard_linked_file_in_place(tmp_path) -> None:
    target = tmp_path / "real.npz"
    target.write_bytes(b"x")
    link = tmp_path / "link.npz"
    link.symlink_to(target)
    m = _members(np.random.default_rng(4))
    write_npz(link, m)
    assert link.is_symlink()
    _check(target, m)
    other = tmp_path / "other.npz"
    os.link(target, other)
    write_npz(target, m)
    assert os.stat(target).st_ino == os.stat(other).st_ino  # one file, written in place
    _check(other, m)


def test_a_failed_write_leaves_no_partial_file(tmp_path, monkeypatch) -> None:
    calls = []
    real = os.write

    def failing(fd: int, data) -> int:
        calls.append(len(data))
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(npzfile.os, "write", failing)
    out = tmp_path / "x.npz"
    with pytest.raises(OSError, match="No space"):
        write_npz(out, _members(np.random.default_rng(5)))
    assert not out.exists()


def test_blocks_are_reserved_for_a_big_file_and_the_size_is_what_was_written(tmp_path) -> None:
    # fallocate keeps the size: the file is exactly the zip written, its blocks allocated
    rng = np.random.default_rng(6)
    m = {"q": [rng.normal(size=(40_000, 4)), rng.normal(size=(30_000, 4))], "devices": [
        np.array(["a"], dtype=str)]}  # fmt: skip
    out = tmp_path / "big.npz"
    write_npz(out, m)
    _check(out, m)
    st = os.stat(out)
    ref = tmp_path / "ref.npz"
    np.savez(ref, q=np.concatenate(m["q"]), devices=m["devices"][0])
    assert st.st_size == os.stat(ref).st_size
    # the blocks reserved are the members' (no more: the estimate is their exact size)
    assert st.st_size <= st.st_blocks * 512 < st.st_size + (16 << 10)


@pytest.mark.skipif(os.uname().sysname != "Linux", reason="fallocate(2) is Linux's")
def test_reserve_allocates_blocks_and_keeps_the_size(tmp_path) -> None:
    path = tmp_path / "r.bin"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT)
    try:
        npzfile._reserve(fd, 4 << 20)
        st = os.fstat(fd)
    finally:
        os.close(fd)
    assert st.st_size == 0 and st.st_blocks * 512 >= 4 << 20


def test_reserving_is_best_effort(tmp_path) -> None:
    # a device (and anything else fallocate refuses) is written as before
    fd = os.open(os.devnull, os.O_WRONLY)
    try:
        npzfile._reserve(fd, 8 << 20)
    finally:
        os.close(fd)
    r, w = os.pipe()
    try:
        npzfile._reserve(w, 8 << 20)  # a pipe: ESPIPE
    finally:
        os.close(r)
        os.close(w)
