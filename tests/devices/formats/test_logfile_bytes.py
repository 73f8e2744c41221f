"""`iter_log_file` (the binary reader offline replay uses) against `iter_log_lines` (the
text reader, the reference): the same items, line numbers, stats and errors on good and
bad logs, wherever its read chunks happen to end, block by block and grouped into runs
(`runs=True`, `RelRun`)."""

from __future__ import annotations

import io

import numpy as np
import pytest

from trackballd.devices.formats import logfile
from trackballd.devices.formats.logfile import (
    LogReadStats,
    PoseBlock,
    RelBlock,
    RelRun,
    decode_rel_blocks,
    decode_rel_columns,
    encode_pose_block,
    encode_rel_block,
    header_line,
    iter_log_file,
    iter_log_lines,
    render_records,
)
from trackballd.devices.readings import RelativeMotion
from trackballd.errors import LogFormatError


def _rows(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    r = np.zeros((n, 7), np.int64)
    r[:, 0] = 10**12 + np.cumsum(rng.integers(1, 2_000_000, n))
    r[:, 1] = np.arange(n) + seed
    r[:, 2:6] = rng.integers(-40, 41, (n, 4))
    r[:, 6] = rng.integers(0, 8, n)
    return r


def _pose_data(n: int) -> np.ndarray:
    a = np.zeros(n, dtype=logfile.POSE_DTYPE)
    a["seq"] = np.arange(n)
    a["t"] = np.linspace(0, 1, 3 * n).reshape(n, 3)
    a["q"] = np.linspace(-1, 1, 4 * n).reshape(n, 4)
    return a


GOOD = [
    encode_rel_block("mouse", _rows(50, 1)),
    encode_rel_block("mouse", _rows(7, 2)),
    render_records([RelativeMotion(1, 2, t_ns=5, seq=3, device_id="mouse")], compact=False),
    "\n",  # a blank line
    encode_pose_block("mouse", _pose_data(9)),
    encode_rel_block("b\u00e9ta", _rows(3, 3)),  # a non-ASCII device id
    '{"k":"tick","t":7,"s":1}\r\n',  # CRLF: not the fast path, still a record
]
_block = encode_rel_block("mouse", _rows(12, 6))
MORE = [
    encode_rel_block("mouse", _rows(50, 7)),
    encode_rel_block("pad", _rows(50, 8)),  # another device: a new run
    encode_rel_block("mouse", _rows(50, 9)),
    '{"k":"ctl","t":9,"op":"reset"}\n',  # a control between blocks of one device
    encode_rel_block("mouse", _rows(4, 10)),
    encode_rel_block("mouse", _rows(50, 11)).replace("\n", "\r\n"),  # a run goes on
    encode_rel_block("a\\b", _rows(2, 12)),  # a backslash in the id: the JSON way
    _block.replace('"}', '=="}'),  # padding too much: strict base64 says no, json yes
    encode_rel_block("mouse", _rows(1, 13)).replace('"n":1,', '"n":01,'),  # \d+ allows it
    "\n",
    encode_rel_block("mouse", _rows(3, 14)),  # the run goes on across the blank line
]
bad_n = encode_rel_block("mouse", _rows(5, 4)).replace('"n":5', '"n":6')
bad_b64 = encode_rel_block("mouse", _rows(5, 5)).replace('"z":"', '"z":"A')
bomb = logfile._block_line("rels", "mouse", 1, bytes(56 * 1000))  # holds 1000, says 1
_z = bad_n.split('"z":"')[1]
quote = bad_n.replace(_z, _z[:8] + '"' + _z[8:])  # not JSON; base64 that skipped it would be
BAD = [
    bad_n,
    quote.replace('"n":6', '"n":5'),
    bad_b64,
    bomb,
    '{"k":"rels","d":"mouse","n":0,"z":""}\n',
    '{"this is": not json\n',
    b"\xff\xfe not utf-8 \x80\n".decode("latin-1"),  # written as raw bytes below
]


def _log(lines: list[str], last_newline: bool = True) -> bytes:
    text = header_line({"producer": "test"}) + "".join(lines)
    b = text.encode("utf-8")
    # the non-UTF-8 line goes in as the bytes it names
    b = b.replace(BAD[-1].encode("utf-8"), b"\xff\xfe not utf-8 \x80\n")
    return b if last_newline else b.rstrip(b"\n")


def _items(data: bytes, reader: str, skip_bad: bool):
    """(line, item) as the reader gives them; a `RelRun` (reader "runs") as its blocks, the
    first with the run's line and the others with the line of the text reader's block
    (the run does not say), after checking that they are the same device's blocks."""
    st = LogReadStats()
    out = []
    try:
        if reader == "text":
            f = io.TextIOWrapper(io.BytesIO(data), encoding="utf-8", errors="replace", newline="\n")
            _, it = iter_log_lines(f, "x.log", skip_bad=skip_bad, stats=st)
        else:
            _, it = iter_log_file(
                io.BytesIO(data), "x.log", skip_bad=skip_bad, stats=st, runs=reader == "runs"
            )
        for n, rec in it:
            if isinstance(rec, RelRun):
                assert reader == "runs" and len(rec.raws) == len(rec.lengths) > 0
                assert rec.n == sum(rec.lengths) == sum(len(r) // 56 for r in rec.raws)
                out.append((n, "RelBlock", rec.device_id, rec.raws[0]))
                out += [(None, "RelBlock", rec.device_id, r) for r in rec.raws[1:]]
            elif isinstance(rec, RelBlock | PoseBlock):
                assert not (reader == "runs" and isinstance(rec, RelBlock))
                out.append((n, type(rec).__name__, rec.device_id, rec.raw))
            else:
                out.append((n, rec))
    except LogFormatError as e:
        out.append(("error", str(e)))
    return out, st.records, st.skipped


# runs of lines alike (one device and size), which the reader inflates a comprehension at
# a time, with lines of that head that are bad in each way between them
LIKE = [encode_rel_block("mouse", _rows(5, 20 + k)) for k in range(30)]
_zl = LIKE[3].split('"z":"')[1][:-3]
LIKE_BAD = [
    bad_b64,  # the head of LIKE's lines: strict base64 says no
    logfile._block_line("rels", "mouse", 5, bytes(56 * 4)),  # says 5, holds 4
    LIKE[3].replace(_zl, _zl[:-4]),  # the zlib stream cut short
]

CASES = {
    "good, a long run of blocks alike": _log(LIKE),
    **{
        f"bad {i} in a long run": _log([*LIKE[:12], b, *LIKE[12:20], LIKE_BAD[1], *LIKE[20:]])
        for i, b in enumerate(LIKE_BAD)
    },
    "good": _log(GOOD),
    "good, devices and controls between blocks": _log([*GOOD, *MORE, *GOOD]),
    **{f"bad {i} in a run": _log([*MORE[:3], b, *MORE[2:]]) for i, b in enumerate(BAD)},
    "good, last line without its newline": _log(GOOD[:2], last_newline=False),
    **{f"bad {i}": _log([*GOOD[:2], b, *GOOD[2:]]) for i, b in enumerate(BAD)},
    "bad last line": _log([*GOOD[:2], '{"k":"rel","t":1'], last_newline=False),
    "block cut off": _log([*GOOD[:2], GOOD[0][:70]], last_newline=False),
    "good, a run without its last newline": _log(MORE[:3], last_newline=False),
}


@pytest.mark.parametrize("reader", ["bytes", "runs"])
@pytest.mark.parametrize("chunk", [1 << 20, 64, 1])
@pytest.mark.parametrize("skip_bad", [False, True])
@pytest.mark.parametrize("case", list(CASES))
def test_binary_reader_gives_what_the_text_reader_gives(monkeypatch, case, skip_bad, chunk, reader):
    monkeypatch.setattr(logfile, "_READ_CHUNK", chunk)
    data = CASES[case]
    want = _items(data, "text", skip_bad)
    got = _items(data, reader, skip_bad)
    if reader == "runs" and len(got[0]) == len(want[0]):
        # a run's later blocks: their lines are the reference's
        fixed = [
            g if g[0] is not None else (w[0], *g[1:]) for g, w in zip(got[0], want[0], strict=True)
        ]
        got = (fixed, *got[1:])
    assert got == want
    if case.startswith("good"):
        assert want[1] > 50 and not want[2]  # the reference did read the blocks
    elif not skip_bad:
        assert want[0][-1][0] == "error"


def test_an_empty_file_and_a_bad_header_are_named() -> None:
    with pytest.raises(LogFormatError, match="empty file"):
        iter_log_file(io.BytesIO(b""), "x.log")
    with pytest.raises(LogFormatError, match="not a trackballd log"):
        iter_log_file(io.BytesIO(b'{"k":"rel"}\n'), "x.log")


@pytest.mark.parametrize("sizes", [[50], [50, 7, 1, 300], [1]])
def test_rel_columns_are_the_blocks_rows_transposed(sizes) -> None:
    raws = []
    for i, n in enumerate(sizes):
        line = encode_rel_block("d", _rows(n, i))
        _, items = iter_log_file(io.BytesIO((header_line({}) + line).encode()))
        raws += [rec.raw for _, rec in items]
    cols = decode_rel_columns(raws)
    assert cols.flags.c_contiguous and cols.shape == (7, sum(sizes))
    assert (decode_rel_blocks(raws) == cols.T).all()
    assert (np.concatenate([_rows(n, i) for i, n in enumerate(sizes)]) == cols.T).all()


def test_runs_group_one_devices_blocks_and_end_at_anything_else() -> None:
    data = _log([*MORE[:3], *MORE[2:4], MORE[2]])
    _, it = iter_log_file(io.BytesIO(data), "x.log", runs=True)
    got = [(n, type(r).__name__, getattr(r, "device_id", None), len(r.raws)) for n, r in it
           if isinstance(r, RelRun)]  # fmt: skip
    # mouse | pad | mouse mouse | (reset) | mouse
    assert got == [(2, "RelRun", "mouse", 1), (3, "RelRun", "pad", 1),
                   (4, "RelRun", "mouse", 2), (7, "RelRun", "mouse", 1)]  # fmt: skip


def test_a_long_block_goes_the_limited_way(monkeypatch) -> None:
    """Past `_ONE_SHOT_B64` a block is inflated with the size+1 limit: the same items."""
    monkeypatch.setattr(logfile, "_ONE_SHOT_B64", 8)
    for case in ("good", "bad 2", "good, devices and controls between blocks"):
        for reader in ("bytes", "runs"):
            want = _items(CASES[case], "text", True)
            got = _items(CASES[case], reader, True)
            assert [g[1:] for g in got[0]] == [w[1:] for w in want[0]] and got[1:] == want[1:]
