"""The JSON Lines log: round trips bit for bit, bad lines named, flush policy honoured."""

import contextlib
import json
import math
import os
import threading

import pytest
from hypothesis import given
from hypothesis import strategies as st

from trackballd.devices.formats.logfile import (
    ControlRecord,
    LogReadStats,
    LogWriter,
    PoseRecord,
    decode,
    decode_many,
    encode,
    header_line,
    iter_log,
    render_records,
)
from trackballd.devices.readings import (
    AbsolutePosition,
    Contact,
    Contacts,
    DeviceStatus,
    MultiAxis,
    RelativeMotion,
    Status,
)
from trackballd.errors import LogFormatError, RecordingError

ints = st.integers(-(2**31), 2**31 - 1)
t_ns = st.integers(0, 2**62)
dev = st.text(max_size=12)
finite = st.floats(allow_nan=False, allow_infinity=False)

readings = st.one_of(
    st.builds(
        RelativeMotion,
        ints,
        ints,
        ints,
        ints,
        st.integers(0, 0xFFFF),
        t_ns=t_ns,
        seq=ints,
        device_id=dev,
    ),
    st.builds(
        AbsolutePosition,
        ints,
        ints,
        ints,
        ints,
        ints,
        ints,
        finite,
        st.booleans(),
        st.integers(0, 0xFFFF),
        t_ns=t_ns,
        seq=ints,
        device_id=dev,
    ),
    st.builds(
        MultiAxis,
        ints,
        ints,
        ints,
        ints,
        ints,
        ints,
        st.integers(0, 0xFFFF),
        t_ns=t_ns,
        seq=ints,
        device_id=dev,
    ),
    st.builds(
        Contacts,
        st.lists(st.builds(Contact, st.integers(0, 15), ints, ints, ints, finite), max_size=5).map(
            tuple
        ),
        ints,
        ints,
        ints,
        ints,
        st.integers(0, 0xFFFF),
        t_ns=t_ns,
        seq=ints,
        device_id=dev,
    ),
    st.builds(
        DeviceStatus,
        st.sampled_from(list(Status)),
        st.text(max_size=20),
        t_ns=t_ns,
        seq=ints,
        device_id=dev,
    ),
    st.builds(
        PoseRecord,
        ints,
        t_ns,
        dev,
        st.integers(0, 100),
        st.tuples(finite, finite, finite),
        st.tuples(finite, finite, finite, finite),
    ),
)


@given(readings)
def test_every_record_round_trips_exactly(rec) -> None:
    line = encode(rec)
    assert line.endswith("\n") and "\n" not in line[:-1]
    back = decode(line)
    assert back == rec
    if isinstance(rec, PoseRecord):
        # Bit for bit, not just ==: compare the float64 bit patterns (and signed zeros).
        for a, b in zip(rec.t + rec.q, back.t + back.q, strict=True):
            assert math.copysign(1, a) == math.copysign(1, b) and a.hex() == b.hex()


@given(st.binary(max_size=200))
def test_garbage_lines_raise_only_value_error(data: bytes) -> None:
    with contextlib.suppress(ValueError):
        decode(data.decode("utf-8", "replace"))


def test_control_records_round_trip() -> None:
    rec = ControlRecord(5, "viewport", {"width": 800, "height": 600, "fovy": 45.0, "z_near": 0.5})
    assert decode(encode(rec)) == rec
    with pytest.raises(ValueError, match="unknown control op"):
        decode('{"k":"ctl","t":1,"op":"explode"}')


def _write(tmp_path, lines: list[str]) -> str:
    p = tmp_path / "x.jsonl"
    p.write_text("".join(lines))
    return str(p)


def _good() -> list[str]:
    return [header_line()] + [
        encode(RelativeMotion(i, -i, t_ns=i * 1000, seq=i, device_id="m")) for i in range(5)
    ]


def test_corrupt_line_names_file_and_line(tmp_path) -> None:
    lines = _good()
    lines[3] = '{"k": "rel", "t": oops}\n'
    path = _write(tmp_path, lines)
    with open(path) as f:
        _, recs = iter_log(f, path)
        with pytest.raises(LogFormatError) as e:
            list(recs)
    assert e.value.line == 4 and path in str(e.value)


def test_skip_bad_counts_and_replays_the_rest(tmp_path) -> None:
    lines = _good()
    lines[2] = "garbage\n"
    lines[-1] = lines[-1][:10]  # truncated last line, no newline
    path = _write(tmp_path, lines)
    stats = LogReadStats()
    with open(path) as f:
        _, recs = iter_log(f, path, skip_bad=True, stats=stats)
        got = [r for _, r in recs]
    assert [r.dx for r in got] == [0, 2, 3]
    assert [n for n, _ in stats.skipped] == [3, 6]
    assert "truncated" in stats.skipped[1][1]


def _touch(i: int) -> Contacts:
    cs = (Contact(0, 7, 100 + i, 200, 0.5), Contact(1, 8, 300, 400 - i, 0.25))
    return Contacts(cs, 0, 1000, -5, 900, 1, t_ns=i * 1000, seq=i, device_id="pad")


def test_touch_line_is_readable_json() -> None:
    line = encode(_touch(3))
    assert json.loads(line) == {
        "k": "touch", "t": 3000, "s": 3, "d": "pad",
        "c": [[0, 7, 103, 200, 0.5], [1, 8, 300, 397, 0.25]],
        "x0": 0, "x1": 1000, "y0": -5, "y1": 900, "b": 1,
    }  # fmt: skip
    assert decode(line) == _touch(3)
    assert decode('{"k":"touch","t":1,"c":[],"x0":0,"x1":9,"y0":0,"y1":9}') == Contacts(
        (), 0, 9, 0, 9, t_ns=1
    )


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("c", [[0, 7, 1, 2]], "contact 0 must be"),
        ("c", [[0, 7, 1.5, 2, 0.0]], "contact 0 must be"),
        ("c", [[0, 7, 1, 2, 0.0], "x"], "contact 1 must be"),
        ("c", {"0": 1}, "field 'c' must be a list"),
        ("c", [[0, 1, 2, 3, 0.0]] * 65, "at most 64"),
        ("x1", "9", "field 'x1' must be an integer"),
        ("t", None, "field 't' must be an integer"),
    ],
)
def test_bad_touch_fields_are_named(field: str, value: object, message: str) -> None:
    d = json.loads(encode(_touch(1)))
    d[field] = value
    with pytest.raises(ValueError, match=message):
        decode(json.dumps(d))


def test_truncated_touch_line_names_the_line_or_is_skipped(tmp_path) -> None:
    lines = [header_line()] + [encode(_touch(i)) for i in range(4)]
    lines[2] = lines[2][: len(lines[2]) // 2] + "\n"  # cut mid-contact
    path = _write(tmp_path, lines)
    with open(path) as f:
        _, recs = iter_log(f, path)
        with pytest.raises(LogFormatError) as e:
            list(recs)
    assert e.value.line == 3 and path in str(e.value)
    stats = LogReadStats()
    with open(path) as f:
        _, recs = iter_log(f, path, skip_bad=True, stats=stats)
        got = [r for _, r in recs]
    assert got == [_touch(0), _touch(2), _touch(3)]
    assert [n for n, _ in stats.skipped] == [3]


def test_unknown_version_is_rejected(tmp_path) -> None:
    path = _write(tmp_path, ['{"format":"trackballd-log","version":99}\n'])
    with open(path) as f, pytest.raises(LogFormatError, match="unsupported log version 99"):
        iter_log(f, path)


def test_not_a_log(tmp_path) -> None:
    path = _write(tmp_path, ["R: 3 01 02 03\n"])
    with open(path) as f, pytest.raises(LogFormatError, match="not a trackballd log"):
        iter_log(f, path)


class FakeClock:
    def __init__(self) -> None:
        self.now = 0

    def __call__(self) -> int:
        return self.now


def _count_records(path) -> int:
    with open(path) as f:
        _, recs = iter_log(f, str(path))
        return sum(1 for _ in recs)


@pytest.mark.parametrize("compact", [True, False])
def test_writer_flushes_by_interval(tmp_path, compact) -> None:
    clock = FakeClock()
    path = tmp_path / "rec.jsonl"
    w = LogWriter(path, flush_interval_ns=100, clock=clock, compact=compact)
    w.append(RelativeMotion(1, 1))
    assert _count_records(path) == 0  # header only: the record waits in the buffer
    clock.now = 100
    w.append(RelativeMotion(2, 2))
    assert _count_records(path) == 2
    w.append(RelativeMotion(3, 3))
    clock.now = 250
    w.maybe_flush()  # an idle recording is flushed by the daemon's timer
    assert _count_records(path) == 3
    w.close()
    assert path.read_text().endswith("\n")


def test_autoflush_thread_flushes_an_idle_recording(tmp_path) -> None:
    path = tmp_path / "rec.jsonl"
    w = LogWriter(path, flush_interval_ns=1_000_000, autoflush=True)
    w.append(RelativeMotion(1, 1))
    done = threading.Event()
    for _ in range(500):  # the thread wakes every 0.5 ms; wait on the file, bounded
        if _count_records(path) == 1:
            done.set()
            break
        done.wait(0.01)
    w.close()
    assert done.is_set()


@pytest.mark.skipif(
    not os.path.exists("/dev/full"), reason="needs /dev/full to simulate a full disk"
)
def test_disk_full_is_a_clear_error_once() -> None:
    with pytest.raises(RecordingError, match="No space left"):
        LogWriter("/dev/full")


# ----- compact blocks -------------------------------------------------------------

rel_records = st.builds(
    RelativeMotion,
    ints,
    ints,
    ints,
    ints,
    st.integers(0, 0xFFFF),
    t_ns=t_ns,
    seq=ints,
    device_id=st.sampled_from(["a", "b", "hid://046d:c52b"]),
)
pose_records = st.builds(
    PoseRecord,
    ints,
    t_ns,
    st.sampled_from(["a", "b", ""]),
    st.integers(0, 100),
    st.tuples(finite, finite, finite),
    st.tuples(finite, finite, finite, finite),
)
other_records = st.one_of(
    readings.filter(lambda r: not isinstance(r, PoseRecord | RelativeMotion)),
    st.just(ControlRecord(7, "target", {"target": 2})),
)


@given(st.lists(st.one_of(rel_records, pose_records, other_records), max_size=60))
def test_compact_blocks_keep_every_record_and_the_order_of_inputs(recs) -> None:
    text = header_line() + render_records(recs, compact=True)
    _, got = iter_log(iter(text.splitlines(keepends=True)))
    back = [r for _, r in got]
    # poses are outputs and may move after the readings of their block; inputs never move
    assert [r for r in back if not isinstance(r, PoseRecord)] == [
        r for r in recs if not isinstance(r, PoseRecord)
    ]
    assert [r for r in back if isinstance(r, PoseRecord)] == [
        r for r in recs if isinstance(r, PoseRecord)
    ]
    for a, b in zip(
        [r for r in back if isinstance(r, PoseRecord)],
        [r for r in recs if isinstance(r, PoseRecord)],
        strict=True,
    ):
        assert [x.hex() for x in a.t + a.q] == [x.hex() for x in b.t + b.q]


def test_compact_is_one_line_per_block() -> None:
    recs = [RelativeMotion(i, 1, t_ns=i, seq=i, device_id="m") for i in range(100)]
    text = render_records(recs, compact=True)
    assert text.count("\n") == 1 and text.startswith('{"k":"rels","d":"m","n":100,')


def test_values_beyond_int64_fall_back_to_plain_lines() -> None:
    recs = [RelativeMotion(2**70, 1, t_ns=1, device_id="m"), RelativeMotion(1, 1, device_id="m")]
    text = render_records(recs, compact=True)
    assert text.count('"k":"rel"') == 2
    assert [decode(x) for x in text.splitlines()] == recs


def test_corrupt_block_names_the_line(tmp_path) -> None:
    good = render_records([RelativeMotion(i, 1, device_id="m") for i in range(10)])
    bad = good.replace('"z":"', '"z":"AAAA')
    path = _write(tmp_path, [header_line(), good, bad])
    with open(path) as f:
        _, recs = iter_log(f, path)
        with pytest.raises(LogFormatError, match=r"x.jsonl:3: corrupt block data") as e:
            list(recs)
    assert e.value.line == 3


def test_truncated_block_is_reported_as_truncated(tmp_path) -> None:
    good = render_records([RelativeMotion(i, 1, device_id="m") for i in range(10)])
    path = _write(tmp_path, [header_line(), good, good[: len(good) // 2]])
    stats = LogReadStats()
    with open(path) as f:
        _, recs = iter_log(f, path, skip_bad=True, stats=stats)
        assert len(list(recs)) == 10
    assert stats.skipped[0][0] == 3 and "truncated last line" in stats.skipped[0][1]


def test_block_count_mismatch_is_an_error() -> None:
    line = render_records([RelativeMotion(1, 1)] * 3).replace('"n":3', '"n":4')
    with pytest.raises(ValueError, match="n=4"):
        decode_many(line)
    with pytest.raises(ValueError, match="block line"):
        decode(render_records([RelativeMotion(1, 1)] * 3))


def test_bad_control_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="'target' must be an integer"):
        decode('{"k":"ctl","t":1,"op":"target","target":"two"}')
    with pytest.raises(ValueError, match="'eye_t' and 'eye_q' go together"):
        decode('{"k":"ctl","t":1,"op":"viewport","width":1,"height":1,"fovy":45,"eye_t":[0,0,0]}')


@given(st.lists(st.lists(st.tuples(*[ints] * 7), min_size=1, max_size=20), min_size=1, max_size=8))
def test_consecutive_blocks_decode_at_once_as_one_by_one(blocks) -> None:
    import numpy as np

    from trackballd.devices.formats.logfile import RelBlock, decode_line, decode_rel_blocks

    lines = [render_records([RelativeMotion(dx, dy, w, hw, b & 0xFFFF, t_ns=t, seq=s)
                             for t, s, dx, dy, w, hw, b in rows]) for rows in blocks]  # fmt: skip
    decoded = [decode_line(x) for x in lines]
    assert all(isinstance(b, RelBlock) for b in decoded)
    together = decode_rel_blocks([b.raw for b in decoded])
    expected = np.array([(t, s, dx, dy, w, hw, b & 0xFFFF) for rows in blocks
                         for t, s, dx, dy, w, hw, b in rows], dtype=np.int64)  # fmt: skip
    assert (together == expected).all()
    assert (np.concatenate([b.rows for b in decoded]) == expected).all()


def _raw_block(n: int, raw: bytes) -> str:
    import base64
    import zlib

    z = base64.b64encode(zlib.compress(raw, 9)).decode()
    return f'{{"k":"rels","d":"a","n":{n},"z":"{z}"}}\n'


@pytest.mark.parametrize("n", [0, 2**31, 2**62])
def test_block_count_out_of_range_is_a_value_error(n) -> None:
    with pytest.raises(ValueError, match="field 'n' must be an integer"):
        decode_many(_raw_block(n, b"\0" * 56))


def test_a_block_that_inflates_beyond_its_count_is_refused_cheaply() -> None:
    import tracemalloc

    line = _raw_block(1, b"\0" * (32 << 20))
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match="more data"):
            decode_many(line)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20


def test_a_disk_filling_up_mid_flush_leaves_only_complete_lines(tmp_path, monkeypatch) -> None:
    import errno

    from trackballd.devices.formats import logfile

    path = tmp_path / "full.jsonl"
    w = LogWriter(path, flush_interval_ns=10**18, compact=False)
    w.extend(RelativeMotion(i, 1, device_id="m") for i in range(100))
    real_write = os.write
    calls = []

    def half_then_full(fd, data):  # what a filling disk does: a short write, then ENOSPC
        calls.append(len(data))
        if len(calls) == 1:
            return real_write(fd, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(logfile.os, "write", half_then_full)
    with pytest.raises(RecordingError, match="No space left"):
        w.flush()
    monkeypatch.undo()
    text = path.read_text()
    assert text.endswith("\n") and text.count("\n") == 1  # the header, not half a flush
    w.close()
