"""Hostile input: only DescriptorError escapes the parser, only ReportError the decoder."""

from __future__ import annotations

import contextlib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trackballd.devices.hid.decoder import HidDecoder
from trackballd.devices.hid.descriptor import ReportDescriptor
from trackballd.errors import DescriptorError, ReportError

from .fakehid import DATA
from .test_descriptor import load

SETTINGS = settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)

# Item prefixes (size bits cleared) that real descriptors use, so that generated
# descriptors get past the first items and exercise the deeper paths.
COMMON = [
    0x04, 0x08, 0x14, 0x24, 0x34, 0x44, 0x54, 0x64, 0x74, 0x84, 0x94, 0xA4, 0xB4,  # global
    0x80, 0x90, 0xB0, 0xA0, 0xC0,  # main
    0x08, 0x18, 0x28, 0xA8,  # local
]  # fmt: skip

SIZES = {0: 0, 1: 1, 2: 2, 3: 4}


@st.composite
def items(draw):
    if draw(st.integers(0, 9)) == 0:
        prefix = draw(st.integers(0, 255))  # anything at all, long items included
    else:
        prefix = draw(st.sampled_from(COMMON)) | draw(st.integers(0, 3))
    if prefix == 0xFE:
        n = draw(st.integers(0, 6))
        return bytes([prefix, n, draw(st.integers(0, 255))]) + draw(
            st.binary(min_size=n, max_size=n)
        )
    n = SIZES[prefix & 3]
    tag = prefix & 0xFC
    if tag in (0x74, 0x94):  # report size / count: mostly small, sometimes huge
        v = draw(st.one_of(st.integers(0, 40), st.integers(0, 2**32 - 1)))
        n = max(n, 1) if v < 256 else 4
        prefix = tag | {1: 1, 2: 2, 4: 3}[n]
        return bytes([prefix]) + (v % (1 << (8 * n))).to_bytes(n, "little")
    return bytes([prefix]) + draw(st.binary(min_size=n, max_size=n))


def structured():
    return st.lists(items(), min_size=1, max_size=40).map(b"".join)


def item(tag: int, value: int, size: int | None = None) -> bytes:
    """One short item with the smallest payload that holds `value` (two's complement)."""
    if size is None:
        size = next(n for n in (1, 2, 4) if -(1 << (8 * n - 1)) <= value < (1 << (8 * n)))
    return bytes([tag | {0: 0, 1: 1, 2: 2, 4: 3}[size]]) + (value % (1 << (8 * size))).to_bytes(
        size, "little"
    )


APPS = [(0x01, 0x02), (0x01, 0x01), (0x01, 0x08), (0x0D, 0x02), (0x0D, 0x05), (0x0D, 0x04)]
PAGES = {
    0x01: [0x30, 0x31, 0x32, 0x33, 0x34, 0x35, 0x38],
    0x09: [1, 2, 3, 4, 5],
    0x0C: [0x238, 0xB5],
    0x0D: [0x42, 0x32, 0x30, 0x33, 0x44, 0x5A, 0x51, 0x54, 0x47],
    0xFF00: [1, 2],
}


@st.composite
def pointer_field(draw):
    page = draw(st.sampled_from(sorted(PAGES)))
    out = item(0x04, page)
    if draw(st.booleans()):
        for u in draw(st.lists(st.sampled_from(PAGES[page]), max_size=4)):
            out += item(0x08, u)
    else:
        lo = draw(st.integers(0, 0x240))
        out += item(0x18, lo) + item(0x28, lo + draw(st.integers(-2, 8)))
    lmin = draw(st.integers(-(2**15), 2**15))
    out += item(0x14, lmin) + item(0x24, lmin + draw(st.integers(-3, 2**16)))
    if draw(st.booleans()):
        out += item(0x34, draw(st.integers(-500, 500))) + item(0x44, draw(st.integers(-500, 5000)))
        out += item(0x54, draw(st.integers(0, 15))) + item(0x64, 0x11)
    out += item(0x74, draw(st.integers(0, 33))) + item(0x94, draw(st.integers(0, 6)))
    if draw(st.integers(0, 3)) == 0:
        out += item(0x84, draw(st.integers(1, 4)))
    out += item(0x80, draw(st.integers(0, 0x1FF)))
    if draw(st.integers(0, 4)) == 0:
        out = b"\xa4" + out + b"\xb4"  # push / pop around it
    if draw(st.integers(0, 3)) == 0:
        out = item(0x04, 0x0D) + item(0x08, 0x22) + item(0xA0, 2) + out + b"\xc0"  # finger
    return out


@st.composite
def pointer_descriptors(draw):
    out = b""
    for _ in range(draw(st.integers(1, 3))):
        page, usage = draw(st.sampled_from(APPS))
        body = b"".join(draw(st.lists(pointer_field(), min_size=1, max_size=8)))
        if draw(st.booleans()):
            body = item(0x84, draw(st.integers(1, 4))) + body
        out += item(0x04, page) + item(0x08, usage) + item(0xA0, 1) + body + b"\xc0"
    return out


def _decode_all(desc: ReportDescriptor, reports: list[bytes]) -> None:
    for pad in (True, False):
        dec = HidDecoder(desc, pad_short=pad)
        for r in reports:
            with contextlib.suppress(ReportError):
                dec.feed(r, 0)


@SETTINGS
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_descriptor_error(data):
    try:
        ReportDescriptor.from_bytes(data)
    except DescriptorError as e:
        assert e.offset is not None and 0 <= e.offset <= len(data)


@SETTINGS
@given(structured(), st.lists(st.binary(max_size=40), max_size=8), st.data())
def test_structured_descriptors_and_reports(data, reports, draw):
    try:
        desc = ReportDescriptor.from_bytes(data)
    except DescriptorError as e:
        assert e.offset is not None and 0 <= e.offset <= len(data)
        return
    # Reports aimed at the declared IDs, of random lengths, plus raw noise.
    for rid, rep in list(desc.input_reports.items())[:4]:
        n = draw.draw(st.integers(0, min(rep.byte_size + 2, 64)))
        body = draw.draw(st.binary(min_size=n, max_size=n))
        reports.append((bytes([rid]) if desc.numbered else b"") + body)
    _decode_all(desc, reports)


@SETTINGS
@given(pointer_descriptors(), st.lists(st.binary(max_size=40), max_size=4), st.data())
def test_generated_pointer_descriptors_decode_or_raise_report_error(data, reports, draw):
    try:
        desc = ReportDescriptor.from_bytes(data)
    except DescriptorError as e:
        assert e.offset is not None
        return
    for rid, rep in desc.input_reports.items():
        for _ in range(3):
            n = draw.draw(st.integers(0, min(rep.byte_size + 2, 64)))
            body = draw.draw(st.binary(min_size=n, max_size=n))
            reports.append((bytes([rid]) if desc.numbered else b"") + body)
    _decode_all(desc, reports)
    dec = HidDecoder(desc)
    dec.classification.summary()
    dec.coalesce([r for rep in reports for r in _feed(dec, rep)])


def _feed(dec: HidDecoder, data: bytes) -> list:
    try:
        return dec.feed(data, 0)
    except ReportError:
        return []


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    st.sampled_from(sorted(DATA.glob("*/*.rdesc")) + sorted(DATA.glob("recordings/*.hid"))),
    st.data(),
)
def test_real_descriptors_with_random_reports(path, draw):
    desc = ReportDescriptor.from_bytes(load(path).descriptor)
    reports = draw.draw(st.lists(st.binary(max_size=80), max_size=10))
    rid = draw.draw(st.sampled_from(sorted(desc.input_reports)))
    reports.append((bytes([rid]) if desc.numbered else b"") + draw.draw(st.binary(max_size=80)))
    _decode_all(desc, reports)


@SETTINGS
@given(st.binary(min_size=1, max_size=120), st.integers(0, 119))
def test_mutated_real_descriptor(data, pos):
    base = bytearray(load(DATA / "descriptors/elan_i2c_touchpad_04f3_3052.rdesc").descriptor)
    base[pos % len(base) : pos % len(base) + len(data)] = data
    try:
        desc = ReportDescriptor.from_bytes(bytes(base))
    except DescriptorError:
        return
    _decode_all(desc, [bytes(base[:32]), bytes(base[32:64]), bytes([4]) + bytes(base[:11])])


TOUCHPADS = [
    ("descriptors/elan_i2c_touchpad_04f3_3052.rdesc", 4),
    ("descriptors/synaptics_i2c_touchpad_06cb_7a13.rdesc", 3),
    ("recordings/anton_touchpad_1130_3101.hid", 2),
]


@SETTINGS
@given(
    st.sampled_from(TOUCHPADS),
    st.lists(st.tuples(st.binary(max_size=40), st.booleans()), max_size=30),
)
def test_touchpad_reports_in_any_order_give_sane_contacts(pad, reports):
    from trackballd.devices.readings import Contacts

    path, rid = pad
    dec = HidDecoder(ReportDescriptor.from_bytes(load(DATA / path).descriptor))
    for body, aimed in reports:
        for r in _feed(dec, (bytes([rid]) + body) if aimed else body):
            if not isinstance(r, Contacts):
                continue
            slots = [c.slot for c in r.contacts]
            assert slots == sorted(set(slots)) and len(slots) <= 64
            assert len({c.tracking_id for c in r.contacts}) == len(slots)
            assert all(0.0 <= c.pressure <= 1.0 for c in r.contacts)
            assert r.x_min < r.x_max and r.y_min < r.y_max
