"""Properties of every decoder: never raise, split-invariant, resync after garbage, count drops.

The packet builders here are written from the bit layouts in
tests/data/serial/serial-mouse-protocols.md, independently of
trackballd's own encoder, and serve as the oracle for round trips.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trackballd.devices.readings import RelativeMotion
from trackballd.devices.serial import PROTOCOLS, decoder_for
from trackballd.devices.serial.decoders import TextDecoder
from trackballd.devices.serial.encode import PacketEncoder
from trackballd.errors import DeviceError

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# -- oracle packet builders (from the spec notes, sections 2-6) ----------------


def ms_packet(dx: int, dy: int, left: bool, right: bool) -> bytes:
    x, y = dx & 0xFF, dy & 0xFF
    b0 = 0x40 | left << 5 | right << 4 | (y >> 6) << 2 | (x >> 6)
    return bytes([b0, x & 0x3F, y & 0x3F])


def im_packet(dx: int, dy: int, left: bool, right: bool, middle: bool, wire_wheel: int) -> bytes:
    return ms_packet(dx, dy, left, right) + bytes([middle << 4 | (wire_wheel & 0x0F)])


def msc_header(left: bool, middle: bool, right: bool) -> int:
    # Active low: a pressed button is a 0 bit.
    return 0x80 | (not left) << 2 | (not middle) << 1 | (not right)


def msc_packet(x1: int, y1_up: int, x2: int, y2_up: int, lmr: tuple[bool, bool, bool]) -> bytes:
    return bytes([msc_header(*lmr), x1 & 0xFF, y1_up & 0xFF, x2 & 0xFF, y2_up & 0xFF])


def sun_packet(x: int, y_up: int, lmr: tuple[bool, bool, bool]) -> bytes:
    return bytes([msc_header(*lmr), x & 0xFF, y_up & 0xFF])


i8 = st.integers(-128, 127)
flag = st.booleans()


# -- never raise, split invariance ---------------------------------------------


@FAST
@given(proto=st.sampled_from(PROTOCOLS), data=st.binary(max_size=300))
def test_arbitrary_bytes_never_raise_and_account_for_every_byte(proto: str, data: bytes) -> None:
    dec = decoder_for(proto)
    out = dec.feed(data)
    assert dec.dropped <= len(data)
    assert all(r.seq == i for i, r in enumerate(out, 1))


@FAST
@given(proto=st.sampled_from(PROTOCOLS), data=st.binary(max_size=40))
def test_splitting_at_every_boundary_gives_identical_readings(proto: str, data: bytes) -> None:
    whole_dec = decoder_for(proto)
    whole = whole_dec.feed(data)
    for k in range(len(data) + 1):
        d = decoder_for(proto)
        assert d.feed(data[:k]) + d.feed(data[k:]) == whole
        assert d.dropped == whole_dec.dropped


@FAST
@given(
    proto=st.sampled_from(PROTOCOLS),
    data=st.binary(max_size=200),
    cuts=st.lists(st.integers(0, 200), max_size=12),
)
def test_any_chunking_gives_identical_readings(proto: str, data: bytes, cuts: list[int]) -> None:
    whole = decoder_for(proto).feed(data)
    d = decoder_for(proto)
    got = []
    prev = 0
    for c in [*sorted(c for c in cuts if c <= len(data)), len(data)]:
        got += d.feed(data[prev:c])
        prev = c
    assert got == whole


# -- round trips against the oracle builders ----------------------------------


@FAST
@given(st.lists(st.tuples(i8, i8, flag, flag), min_size=1, max_size=30))
def test_microsoft_round_trip(packets) -> None:
    stream = b"".join(ms_packet(*p) for p in packets)
    out = decoder_for("microsoft").feed(stream)
    assert [(r.dx, r.dy, r.buttons) for r in out] == [
        (dx, dy, left | right << 1) for dx, dy, left, right in packets
    ]


@FAST
@given(st.lists(st.tuples(i8, i8, flag, flag, flag, st.integers(-8, 7)), min_size=1, max_size=30))
def test_intellimouse_round_trip(packets) -> None:
    stream = b"".join(im_packet(*p) for p in packets)
    out = decoder_for("intellimouse").feed(stream)
    assert [(r.dx, r.dy, r.buttons, r.wheel) for r in out] == [
        (dx, dy, left | right << 1 | middle << 2, -w) for dx, dy, left, right, middle, w in packets
    ]


@FAST
@given(st.lists(st.tuples(i8, i8, i8, i8, st.tuples(flag, flag, flag)), min_size=1, max_size=20))
def test_mousesystems_round_trip(packets) -> None:
    # Data bytes that look like headers (0x80..0x87) are fine once in sync: lead with idle.
    stream = msc_packet(0, 0, 0, 0, (False, False, False))
    stream += b"".join(msc_packet(*p) for p in packets)
    for deltas in ("split", "sum"):
        out = decoder_for("mousesystems", deltas=deltas).feed(stream)
        sums: list[tuple[int, int, int]] = []
        # Group readings per packet: in split mode a packet gives one or two, same buttons.
        dec = decoder_for("mousesystems", deltas=deltas)
        dec.feed(stream[:5])
        for p in packets:
            rs = dec.feed(msc_packet(*p))
            assert rs
            sums.append((sum(r.dx for r in rs), sum(r.dy for r in rs), rs[0].buttons))
        expect = [
            (x1 + x2, -(y1 + y2), left | right << 1 | middle << 2)
            for x1, y1, x2, y2, (left, middle, right) in packets
        ]
        assert sums == expect
        assert len(out) >= len(packets) + 1


@FAST
@given(st.lists(st.tuples(i8, i8, st.tuples(flag, flag, flag)), min_size=1, max_size=30))
def test_sun_round_trip(packets) -> None:
    stream = sun_packet(0, 0, (False, False, False)) + b"".join(sun_packet(*p) for p in packets)
    out = decoder_for("sun").feed(stream)[1:]
    assert [(r.dx, r.dy, r.buttons) for r in out] == [
        (x, -y, left | right << 1 | middle << 2) for x, y, (left, middle, right) in packets
    ]


@FAST
@given(st.lists(st.tuples(i8, i8, st.integers(0, 15), st.integers(-20, 20)), max_size=20))
def test_our_encoder_agrees_with_the_oracle_decode(packets) -> None:
    """encode.py (used by simulate-serial) produces what the decoders read back."""
    for proto in ("microsoft", "logitech", "intellimouse", "sun", "mousesystems", "text"):
        enc = PacketEncoder(proto)
        dec = decoder_for(proto)
        lead = enc.encode_values(0, 0, 0, 0)  # brings 8-bit decoders into sync
        dec.feed(lead)
        for dx, dy, buttons, wheel in packets:
            supported = {"microsoft": 0b11, "sun": 0b111, "mousesystems": 0b111}.get(proto, 0xF)
            out = dec.feed(enc.encode_values(dx, dy, buttons, wheel))
            assert sum(r.dx for r in out) == dx, proto
            assert sum(r.dy for r in out) == dy, proto
            if proto in ("intellimouse", "text"):
                assert sum(r.wheel for r in out) == wheel, proto
            assert out[-1].buttons == buttons & supported, proto


# -- resync, garbage, drops ----------------------------------------------------

ms_garbage = st.binary(max_size=5).map(lambda b: bytes(x & 0x3F for x in b))  # bit 6 clear


@FAST
@given(st.lists(st.tuples(st.tuples(i8, i8, flag, flag), ms_garbage), min_size=1, max_size=20))
def test_microsoft_resyncs_after_garbage_and_counts_it(items) -> None:
    stream = b"".join(g + ms_packet(*p) for p, g in items)
    dec = decoder_for("microsoft")
    out = dec.feed(stream)
    assert [(r.dx, r.dy) for r in out] == [(p[0], p[1]) for p, _ in items]
    assert dec.dropped == sum(len(g) for _, g in items)


def test_microsoft_torn_packet_is_dropped_at_the_next_header() -> None:
    dec = decoder_for("microsoft")
    good = ms_packet(5, -3, True, False)
    out = dec.feed(good[:2] + good)
    assert [(r.dx, r.dy, r.buttons) for r in out] == [(5, -3, 1)]
    assert dec.dropped == 2


def test_partial_packet_is_dropped_after_silence() -> None:
    good = ms_packet(7, 1, False, True)
    dec = decoder_for("microsoft")
    assert dec.feed(good[:2], t_ns=0) == []
    # 150 ms later the tail arrives: Linux's 100 ms rule says the packet is gone.
    assert dec.feed(good[2:], t_ns=150_000_000) == []
    assert dec.dropped == 3
    (r,) = dec.feed(good, t_ns=160_000_000)
    assert (r.dx, r.dy, r.buttons, r.t_ns) == (7, 1, 2, 160_000_000)
    # resync_ms=0 turns the rule off.
    dec = decoder_for("microsoft", resync_ms=0)
    dec.feed(good[:2], t_ns=0)
    assert len(dec.feed(good[2:], t_ns=10**10)) == 1


@FAST
@given(
    st.lists(
        st.tuples(
            st.tuples(st.integers(-120, 127), st.integers(-120, 127), st.tuples(flag, flag, flag)),
            st.binary(max_size=4).map(lambda b: bytes(x & 0x7F for x in b)),  # never a header
        ),
        min_size=1,
        max_size=20,
    )
)
def test_sun_resyncs_after_garbage(items) -> None:
    # Data bytes kept out of 0x80..0x87 so no candidate is ambiguous.
    stream = b"".join(g + sun_packet(*p) for p, g in items)
    dec = decoder_for("sun")
    out = dec.feed(stream)
    assert [(r.dx, r.dy) for r in out] == [(p[0], -p[1]) for p, _ in items]
    assert dec.dropped == sum(len(g) for _, g in items)


def test_readings_carry_device_id_time_and_sequence() -> None:
    dec = decoder_for("microsoft", device_id="tb0")
    a = dec.feed(ms_packet(1, 1, False, False), t_ns=1000)
    b = dec.feed(ms_packet(2, 2, False, False) * 2, t_ns=2000)
    assert [(r.seq, r.t_ns, r.device_id) for r in a + b] == [
        (1, 1000, "tb0"),
        (2, 2000, "tb0"),
        (3, 2000, "tb0"),
    ]


def test_unknown_protocol_and_option_name_the_known_ones() -> None:
    with pytest.raises(DeviceError, match=r"microsoft.*text"):
        decoder_for("ps2")
    with pytest.raises(DeviceError, match=r"known: .*mshack"):
        decoder_for("microsoft", wheel=True)


# -- the text protocol ---------------------------------------------------------


def test_text_lines_comments_and_bad_lines() -> None:
    dec = decoder_for("text")
    out = dec.feed(
        b"# PMW3360 trackball v1\r\n"
        b"3 -4\r\n"
        b"10,20,1\n"
        b"\n"
        b"-1 2 5 1\n"
        b"0 0 0 -1 2\n"
        b"hello\n"
        b"1 2 3 4 5 6\n"
        b"99999 0\n"
        b"1 2 256\n"
    )
    assert [(r.dx, r.dy, r.buttons, r.wheel, r.hwheel) for r in out] == [
        (3, -4, 0, 0, 0),
        (10, 20, 1, 0, 0),
        (-1, 2, 5, 1, 0),
        (0, 0, 0, -1, 2),
    ]
    assert dec.comments == 1
    assert dec.bad_lines == 4
    assert dec.dropped == len(b"hello\n1 2 3 4 5 6\n99999 0\n1 2 256\n")


def test_text_overlong_line_is_skipped_to_the_next_newline() -> None:
    dec = decoder_for("text", max_line=16)
    out = dec.feed(b"1" * 40 + b"\n2 3\n")
    assert [(r.dx, r.dy) for r in out] == [(2, 3)]
    assert dec.bad_lines == 1
    assert dec.dropped == 41


@FAST
@given(
    st.lists(
        st.tuples(st.integers(-32768, 32767), st.integers(-32768, 32767), st.integers(0, 255)),
        max_size=20,
    )
)
def test_text_round_trip_split_at_every_boundary(rows) -> None:
    stream = b"".join(f"{a} {b} {c}\n".encode() for a, b, c in rows)
    whole = decoder_for("text").feed(stream)
    assert [(r.dx, r.dy, r.buttons) for r in whole] == rows
    for k in range(0, len(stream) + 1, max(1, len(stream) // 25)):
        d = decoder_for("text")
        assert d.feed(stream[:k]) + d.feed(stream[k:]) == whole


def _text_counts(d: TextDecoder) -> tuple[int, int, int, int, int, bytes, bool]:
    return d.dropped, d.bad_lines, d.comments, d.packets, d.seq, bytes(d._line), d._overflow


_TEXTISH = st.lists(
    st.one_of(
        st.sampled_from([b"\n", b"\r\n", b"#", b" ", b",", b"-", b"+", b"12", b"300", b"\xca"]),
        st.binary(max_size=6),
        st.builds(lambda n: b"7" * n, st.integers(0, 40)),  # about the max_line
        st.builds(lambda a, b: f"{a} {b}\n".encode(), st.integers(-999, 999), i8),  # good lines
    ),
    max_size=40,
).map(b"".join)


@FAST
@given(
    chunks=st.lists(_TEXTISH, max_size=6),
    max_line=st.one_of(st.integers(3, 9), st.just(128)),  # about a good line's length
    mask7=st.booleans(),
    resync=st.booleans(),
)
def test_text_lines_at_once_are_the_bytes_one_by_one(
    chunks: list[bytes], max_line: int, mask7: bool, resync: bool
) -> None:
    """TextDecoder.feed takes a chunk a line at a time; `_byte` for each byte is the
    reference: the same readings and every counter the same, after every chunk (long
    lines torn across chunks, CRs, comments, high bits, silences that drop a partial)."""
    kw = {"max_line": max_line, "mask7": mask7, "resync_ms": 1.0 if resync else 0.0}
    fast, ref = TextDecoder(**kw), TextDecoder(**kw)  # type: ignore[arg-type]
    for i, chunk in enumerate(chunks):
        t = i * 3_000_000  # 3 ms apart: a resync drops a partial line each time
        got = fast.feed(chunk, t)
        want: list[RelativeMotion] = []
        if chunk:
            ref._resync(t)
            for b in chunk:
                ref._byte(b, t, want)
        assert got == want
        assert _text_counts(fast) == _text_counts(ref)


_NUMBER = st.one_of(
    st.sampled_from([-32769, -32768, 32767, 32768, -128, -127, -1, 0, 127, 128, 255, 256]),
    st.integers(-300, 300),
    st.integers(-999_999, 999_999),
).map(lambda v: str(v).encode())
_WEIRD = st.sampled_from(
    [b"+5", b"-0", b"+-1", b"007", b"0000001", b"1234567", b"12a", b"", b"#3", b"\xb2"]
)
_FIELDISH = st.one_of(_NUMBER, _NUMBER, _NUMBER, _WEIRD)


@settings(max_examples=500, deadline=None)
@given(
    fields=st.lists(_FIELDISH, min_size=1, max_size=6),
    seps=st.lists(st.sampled_from([b" ", b"\t", b",", b", ", b"  ", b"\r", b"\x0b"]), min_size=8),
    ends=st.tuples(st.sampled_from([b"", b" ", b",", b"\t"]), st.sampled_from([b"", b"\r", b" ,"])),
)
def test_text_good_line_shortcut_is_the_field_by_field_parse(
    fields: list[bytes], seps: list[bytes], ends: tuple[bytes, bytes]
) -> None:
    line = ends[0] + b"".join(f + sep for f, sep in zip(fields, seps, strict=False))[:-1] + ends[1]
    fast, ref = TextDecoder(device_id="d"), TextDecoder(device_id="d")
    got: list[RelativeMotion] = []
    want: list[RelativeMotion] = []
    fast._line_done(line, 9, got)
    ref._line_parsed(line, 9, want)
    assert got == want
    assert _text_counts(fast) == _text_counts(ref)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_text_good_line_shortcut_at_every_limit(n: int) -> None:
    """Each field at each side of its range, in lines of every length: the shortcut
    takes a line only when the field-by-field parse does, and reads it the same."""
    edges = [-32769, -32768, -128, -127, -1, 0, 127, 128, 255, 256, 32767, 32768]
    digits = [b"000001", b"0000001", b"+000001", b"-0000001"]  # at most 6 digits
    for i in range(n):
        for v in [str(e).encode() for e in edges] + digits:
            fields = [b"0"] * n
            fields[i] = v
            line = b" ".join(fields)
            fast, ref = TextDecoder(), TextDecoder()
            got: list[RelativeMotion] = []
            want: list[RelativeMotion] = []
            fast._line_done(line, 1, got)
            ref._line_parsed(line, 1, want)
            assert (got, _text_counts(fast)) == (want, _text_counts(ref)), line
