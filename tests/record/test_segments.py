"""`Replayer._segments` (the offline replay's parser: the binary reader's runs of blocks,
decoded to (7, N) columns, cut into runs of at most `max_run`) against the text reader
(`iter_log_lines`, the reference) with the cutting rule applied block by block and each
block decoded on its own here: the same columns, records, line numbers, skipped lines
and errors, wherever the read chunks end and whatever `max_run` is."""

from __future__ import annotations

import numpy as np
import pytest

from trackballd.controller import PipelineConfig
from trackballd.devices.formats import logfile
from trackballd.devices.formats.logfile import (
    LogReadStats,
    PoseBlock,
    PoseRecord,
    RelBlock,
    encode_pose_block,
    encode_rel_block,
    header_line,
    iter_log_lines,
    render_records,
)
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import DeviceStatus, RelativeMotion, Status, Tick
from trackballd.errors import LogFormatError
from trackballd.record.recorder import reset_control, target_control
from trackballd.record.replayer import MemorySink, Replayer


def _rows(rng: np.random.Generator, n: int, t0: int, seq0: int) -> np.ndarray:
    r = np.zeros((n, 7), np.int64)
    r[:, 0] = t0 + np.cumsum(rng.integers(1, 3_000_000, n))
    r[:, 1] = seq0 + np.arange(n)
    r[:, 2:6] = rng.integers(-50, 51, (n, 4))
    r[:, 6] = rng.integers(0, 4, n)
    return r


def _pose_block(dev: str, n: int) -> str:
    a = np.zeros(n, dtype=logfile.POSE_DTYPE)
    a["seq"] = np.arange(n)
    a["q"][:, 0] = 1.0
    return encode_pose_block(dev, a)


def _lines(seed: int = 3) -> list[str]:
    """Three devices' blocks of 1..300 readings, loose readings, pose blocks, controls,
    a status and a tick between them, in a random order."""
    rng = np.random.default_rng(seed)
    out: list[str] = []
    t, seq = 10**12, 1
    for k in range(120):
        dev = ("mouse", "mouse", "ball", "pad\u00e9")[int(rng.integers(0, 4))]
        kind = int(rng.integers(0, 12))
        if kind < 7:
            rows = _rows(rng, int(rng.integers(1, 300)), t, seq)
            out.append(encode_rel_block(dev, rows))
            t, seq = int(rows[-1, 0]), int(rows[-1, 1]) + 1
        elif kind == 7:
            out.append(
                render_records(
                    [
                        RelativeMotion(int(d), -1, 0, 0, 1, t_ns=t + i, seq=seq + i, device_id=dev)
                        for i, d in enumerate(rng.integers(-3, 4, int(rng.integers(1, 4))))
                    ],
                    compact=False,
                )
            )
        elif kind == 8:
            out.append(_pose_block(dev, int(rng.integers(1, 20))))
        elif kind == 9:
            out.append(render_records([reset_control(t), target_control(t, 1)]))
        elif kind == 10:
            out.append(
                render_records([DeviceStatus(Status.STALE, "x", t_ns=t, seq=seq, device_id=dev)])
            )
        else:
            out.append(render_records([Tick(t_ns=t, seq=seq)]))
        if k == 60:  # a long run: 100 blocks of one device (decoded 32 at a time)
            for _ in range(100):
                rows = _rows(rng, int(rng.integers(1, 60)), t, seq)
                out.append(encode_rel_block("ball", rows))
                t, seq = int(rows[-1, 0]), int(rows[-1, 1]) + 1
    return out


def _bad(rng_seed: int = 9) -> list[str]:
    rng = np.random.default_rng(rng_seed)
    blk = encode_rel_block("mouse", _rows(rng, 40, 5, 5))
    z = blk.split('"z":"')[1]
    return [
        blk.replace('"n":40', '"n":41'),  # says more than it holds
        blk.replace(z, z[:20] + "!!" + z[24:]),  # corrupt base64
        blk.replace(z, z[:12] + '"' + z[12:]),  # not JSON
        '{"k":"rels","d":"mouse","n":3,"z":"eJzLSM3JyQcABiwCFQ=="}\n',  # wrong size
    ]


def _write(tmp_path, lines: list[str], *, last_newline: bool = True):
    p = tmp_path / "mixed.jsonl"
    text = header_line({"producer": "test"}) + "".join(lines)
    p.write_bytes(text.encode() if last_newline else text.rstrip("\n").encode())
    return p


def _reference(path, max_run: int, skip_bad: bool):
    """The segments from the text reader, cut block by block: a run ends at another
    device's readings or any other input (not at poses) and after the block or reading
    that brings it to `max_run` or more."""
    out: list[tuple] = []
    st = LogReadStats()
    cur: list[np.ndarray] = []
    dev = ""
    n = 0

    def flush() -> None:
        nonlocal n
        if cur:
            out.append(("rows", dev, np.concatenate(cur).T))
            cur.clear()
        n = 0

    with open(path, encoding="utf-8", errors="replace", newline="\n") as f:
        _, it = iter_log_lines(f, str(path), skip_bad=skip_bad, stats=st)
        try:
            for line, item in it:
                if isinstance(item, RelBlock | RelativeMotion):
                    if item.device_id != dev:
                        flush()
                        dev = item.device_id
                    if isinstance(item, RelBlock):
                        r = np.frombuffer(item.raw, "<i8").reshape(-1, 7).astype(np.int64)
                        r[:, :2] = np.cumsum(r[:, :2], axis=0)  # the deltas, block alone
                    else:
                        m = item
                        r = np.array([[m.t_ns, m.seq, m.dx, m.dy, m.wheel, m.hwheel, m.buttons]])
                    cur.append(r)
                    n += len(r)
                    if n >= max_run:
                        flush()
                elif isinstance(item, PoseBlock | PoseRecord):
                    out.append(("item", line, item))
                else:
                    flush()
                    out.append(("item", line, item))
        except LogFormatError as e:
            return out, st.skipped, str(e)  # (what was pending is not replayed)
    flush()
    return out, st.skipped, None


def _segments(path, max_run: int, skip_bad: bool, **kw):
    rec = open_recording(path, skip_bad=skip_bad)
    out: list[tuple] = []
    try:
        for kind, a, b in Replayer(rec, PipelineConfig(), max_run=max_run)._segments(**kw):
            if kind == "rows":
                assert b.dtype == np.int64 and b.shape[0] == 7 and b.flags.c_contiguous
            out.append((kind, a, b))
    except LogFormatError as e:
        return out, rec.stats.skipped, str(e)
    return out, rec.stats.skipped, None


def _same(got, want) -> None:
    assert [(k, a) for k, a, _ in got[0]] == [(k, a) for k, a, _ in want[0]]
    for (kind, _, g), (_, _, w) in zip(got[0], want[0], strict=True):
        if kind == "rows":
            assert g.shape == w.shape and (g == w).all()
        elif isinstance(w, PoseBlock):
            assert (g.device_id, g.raw) == (w.device_id, w.raw)
        else:
            assert g == w
    assert got[1:] == want[1:]


@pytest.mark.parametrize("chunk", [1 << 20, 997, 1])
@pytest.mark.parametrize("max_run", [1 << 16, 300, 120, 1])
def test_columns_are_the_text_readers(tmp_path, monkeypatch, max_run, chunk) -> None:
    monkeypatch.setattr(logfile, "_READ_CHUNK", chunk)
    p = _write(tmp_path, _lines())
    want = _reference(p, max_run, False)
    assert sum(w[2].shape[1] for w in want[0] if w[0] == "rows") > 5000
    if max_run < 1 << 16:
        assert max(w[2].shape[1] for w in want[0] if w[0] == "rows") >= max_run  # cut
    _same(_segments(p, max_run, False), want)


@pytest.mark.parametrize("chunk", [1 << 20, 997])
@pytest.mark.parametrize("max_run", [1 << 16, 120])
def test_bad_blocks_skipped_and_named_at_their_lines(tmp_path, monkeypatch, max_run, chunk):
    monkeypatch.setattr(logfile, "_READ_CHUNK", chunk)
    lines = _lines(4)
    for i, b in zip((5, 6, 30, 31, 77, 200), [*_bad(), *_bad()[:2]], strict=False):
        lines.insert(i, b)
    p = _write(tmp_path, lines)
    bad = set(_bad())
    at = [i for i, x in enumerate(p.read_text().splitlines(keepends=True), 1) if x in bad]
    assert len(at) == 6
    want = _reference(p, max_run, True)
    assert [n for n, _ in want[1]] == at
    _same(_segments(p, max_run, True), want)
    want = _reference(p, max_run, False)
    assert want[2] is not None and want[2].startswith(f"{p}:{at[0]}: block says n=41")
    _same(_segments(p, max_run, False), want)


@pytest.mark.parametrize("cut", [0, 30])
def test_the_last_line_without_its_newline(tmp_path, cut) -> None:
    """A block line complete but for its newline is read; one cut short is a truncated last
    line (skipped with skip_bad)."""
    lines = _lines(5)
    lines.append(encode_rel_block("mouse", _rows(np.random.default_rng(1), 60, 9, 9)))
    if cut:
        lines[-1] = lines[-1][:cut]
    p = _write(tmp_path, lines, last_newline=False)
    for skip_bad in (False, True):
        want = _reference(p, 1 << 16, skip_bad)
        assert (want[2] is None) == (not cut or skip_bad)
        _same(_segments(p, 1 << 16, skip_bad), want)


def test_stopping_early_still_hands_out_what_was_read(tmp_path, monkeypatch) -> None:
    """`should_stop` is asked after every run of blocks (at most a read chunk): Ctrl-C
    during an offline replay stops it soon, and what was read is replayed."""
    monkeypatch.setattr(logfile, "_READ_CHUNK", 4096)
    rng = np.random.default_rng(2)
    lines = [encode_rel_block("mouse", _rows(rng, 50, 10**12 + i * 10**8, 1 + 50 * i))
             for i in range(400)]  # fmt: skip
    p = _write(tmp_path, lines)
    asked = []

    def stop() -> bool:
        asked.append(1)
        return len(asked) >= 3

    st = Replayer(open_recording(p), PipelineConfig()).run_offline(MemorySink(), should_stop=stop)
    assert 0 < st.readings < 20_000
    assert st.readings % 50 == 0  # whole blocks


def test_progress_counts_the_bytes_read(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(logfile, "_READ_CHUNK", 4096)
    p = _write(tmp_path, _lines(6))
    rec = open_recording(p)
    seen: list[float] = []
    Replayer(rec, PipelineConfig(), progress=lambda f, n: seen.append(f)).run_offline(MemorySink())
    assert seen[-1] == 1.0 and len({round(f, 3) for f in seen}) > 5
    assert seen == sorted(seen)


def test_a_run_of_blocks_is_one_item(tmp_path) -> None:
    """What makes it fast: `items(runs=True)` hands a read chunk's blocks of one device
    over as one `RelRun`, not one object per block."""
    rng = np.random.default_rng(2)
    lines = [encode_rel_block("m", _rows(rng, 50, i, i)) for i in range(1000)]
    items = list(open_recording(_write(tmp_path, lines)).items(runs=True))
    assert len(items) < 10 and sum(len(r) for _, r in items) == 50_000
    assert items[0][0] == 2  # the line of the run's first block


def test_blocks_one_by_one_give_the_same_columns(tmp_path) -> None:
    """A recording whose items come block by block (`RelBlock`, as `items()` without runs
    gives them) is cut and decoded the same way."""
    p = _write(tmp_path, _lines(7))
    rec = open_recording(p)
    items = rec._items
    assert items is not None
    rec._items = lambda runs: items(False)
    assert any(isinstance(r, RelBlock) for _, r in rec.items(runs=True))
    segs = []
    for kind, a, b in Replayer(rec, PipelineConfig(), max_run=120)._segments():
        segs.append((kind, a, b))
    _same((segs, rec.stats.skipped, None), _reference(p, 120, False))


@pytest.mark.parametrize("max_run", [1 << 16, 120])
def test_runs_decoded_into_the_callers_arrays(tmp_path, max_run) -> None:
    """`alloc(n)` (the forked parser's shared slot): a run made only of blocks is decoded
    into the array it returns and handed out as that array; other runs, and any when it
    returns None, come as new arrays; the columns are the text reader's either way."""
    p = _write(tmp_path, _lines(6))
    want = _reference(p, max_run, False)
    given: list[np.ndarray] = []

    def alloc(n: int) -> np.ndarray:
        given.append(np.full((7, n), -1, np.int64))
        return given[-1]

    got = _segments(p, max_run, False, alloc=alloc)
    _same(got, want)
    rows = [b for k, _, b in got[0] if k == "rows"]
    assert len(given) > 10
    assert sum(any(b is g for g in given) for b in rows) == len(given)  # each one handed out
    assert len(given) < len(rows)  # runs with loose readings: not through alloc
    _same(_segments(p, max_run, False, alloc=lambda n: None), want)


def test_decode_rel_columns_into_an_array() -> None:
    rng = np.random.default_rng(8)
    blocks = [_rows(rng, n, 10**12 + 10**9 * i, 1 + 1000 * i) for i, n in enumerate((3, 50, 1))]
    raws = []
    for b in blocks:  # a block's bytes, as `encode_rel_block` packs them before zlib
        a = b.astype("<i8")
        a[1:, :2] = a[1:, :2] - a[:-1, :2]
        raws.append(a.tobytes())
    want = logfile.decode_rel_columns(raws)
    assert (want == np.concatenate(blocks).T).all()
    out = np.zeros((7, 54), np.int64)
    assert logfile.decode_rel_columns(raws, [3, 50, 1], out=out) is out
    assert (out == want).all()
    for bad in (np.zeros((7, 53), np.int64), np.zeros((7, 54), np.float64)):
        with pytest.raises(ValueError, match="decode to int64"):
            logfile.decode_rel_columns(raws, out=bad)
