"""The report-descriptor parser: real descriptors, every item kind, malformed input."""

from __future__ import annotations

import random
import re

import pytest

from trackballd.devices.formats.hidrecorder import parse_hid_recording
from trackballd.devices.hid import usages as U
from trackballd.devices.hid.descriptor import ReportDescriptor, sign_extend
from trackballd.errors import DescriptorError, ReportError

from .fakehid import DATA

ALL_FILES = sorted(
    [
        *DATA.glob("descriptors/*.rdesc"),
        *DATA.glob("recordings/*.hid"),
        *DATA.glob("spacemouse/*.rdesc"),
    ]
)


def h(s: str) -> bytes:
    """Hex with '#' comments, as descriptor listings are written."""
    return bytes.fromhex(re.sub(r"#[^\n]*", "", s))


def load(path):
    return parse_hid_recording(path.read_text(), str(path)).device


@pytest.mark.parametrize("path", ALL_FILES, ids=lambda p: p.name)
def test_every_real_descriptor_parses(path):
    dev = load(path)
    d = ReportDescriptor.from_bytes(dev.descriptor)
    assert d.fields and d.input_reports
    # Every layout is contiguous: fields tile their report exactly.
    for r in d.input_reports.values():
        pos = 0
        for f in r.fields:
            assert f.bit_offset == pos
            pos += f.size * f.count
        assert pos == r.bit_size
    # A recording's reports have the size the descriptor gives them.
    for ev in dev.events:
        report, payload = d.split(ev.data)
        assert len(payload) == report.byte_size


def test_documented_report_sizes():
    syn = ReportDescriptor.from_bytes(
        load(DATA / "recordings/synaptics_touchpad_06cb_7f28_lenovo_legion5.hid").descriptor
    )
    assert syn.input_reports[3].byte_size + 1 == 30  # "report 3 ... is 29 bytes + ID = 30"
    contour = ReportDescriptor.from_bytes(
        load(DATA / "recordings/contour_rollermouse_red_0b33_1004.leftclick.hid").descriptor
    )
    assert contour.input_reports[1].byte_size + 1 == 16  # "report 1 is 16 bytes"
    huion = ReportDescriptor.from_bytes(
        load(DATA / "descriptors/huion_tablet_256c_006d.rdesc").descriptor
    )
    f = {x.usages[0]: x for x in huion.input_reports[8].fields if x.usages}
    # "X 0..68840, Y 0..38720 (24-bit), pressure 0..8191"
    assert (f[U.GD_X].size, f[U.GD_X].logical_max) == (24, 68840)
    assert (f[U.GD_Y].size, f[U.GD_Y].logical_max) == (24, 38720)
    assert f[U.DIG_TIP_PRESSURE].logical_max == 8191
    # Pressure is back on the Digitizer page after Pop restored the page pushed before X/Y.
    assert U.page_of(f[U.DIG_TIP_PRESSURE].usages[0]) == U.PAGE_DIGITIZER


# -- every item kind, on small hand-written descriptors ---------------------------

MOUSE = h(
    """
    05 01 09 02 a1 01 09 01 a1 00          # GD Mouse, Pointer
    05 09 19 01 29 03 15 00 25 01 95 03 75 01 81 02   # 3 buttons
    95 01 75 05 81 01                      # padding
    05 01 09 30 09 31 09 38 15 81 25 7f 75 08 95 03 81 06   # X Y Wheel rel
    c0 c0
    """
)


def test_variable_fields_padding_and_signed_values():
    d = ReportDescriptor.from_bytes(MOUSE)
    assert not d.numbered and set(d.input_reports) == {0}
    r = d.input_reports[0]
    assert r.byte_size == 4
    buttons, pad, xyw = r.fields
    assert buttons.usages == (0x90001, 0x90002, 0x90003) and buttons.is_variable
    assert pad.is_padding and pad.is_constant and pad.bit_offset == 3
    assert xyw.usages == (U.GD_X, U.GD_Y, U.GD_WHEEL) and xyw.is_relative and xyw.signed
    assert d.parse_input(bytes([0b101, 0xFB, 0x05, 0x81])) == [
        (0x90001, 1),
        (0x90002, 0),
        (0x90003, 1),
        (U.GD_X, -5),
        (U.GD_Y, 5),
        (U.GD_WHEEL, -127),
    ]
    assert [c.usage for c in d.collections] == [U.GD_MOUSE, U.GD_POINTER]
    assert d.collections[1].parent == 0 and d.collections[1].kind == 0
    assert xyw.application == U.GD_MOUSE and xyw.collection == 1


def test_report_ids_give_per_id_layouts():
    d = ReportDescriptor.from_bytes(
        h(
            """
            05 01 09 02 a1 01
              85 01 09 30 15 00 26 ff 00 75 08 95 01 81 02
              85 02 09 31 09 32 75 10 95 02 81 02
              85 01 09 38 75 08 95 01 81 06      # report 1 continues after report 2
            c0
            """
        )
    )
    assert d.numbered and set(d.input_reports) == {1, 2}
    assert d.input_reports[1].byte_size == 2 and d.input_reports[2].byte_size == 4
    assert d.parse_input(bytes([1, 200, 0xFF])) == [(U.GD_X, 200), (U.GD_WHEEL, 255)]
    assert d.parse_input(bytes([2, 1, 2, 3, 4])) == [(U.GD_Y, 0x0201), (U.GD_Z, 0x0403)]
    assert d.max_input_size == 5
    with pytest.raises(ReportError, match="report ID 9"):
        d.parse_input(bytes([9, 0, 0]))


def test_push_pop_restores_globals_including_report_id():
    d = ReportDescriptor.from_bytes(
        h(
            """
            05 0d 09 02 a1 01 85 07
              09 42 15 00 25 01 75 01 95 01 81 02      # tip, digitizer page
              a4                                       # push
                85 08 05 01 09 30 26 ff 7f 75 10 81 02 # report 8, GD X, 16 bits
              b4                                       # pop: page 0x0D, 1 bit, report 7
              09 32 81 02                              # in range
              75 06 81 03
            c0
            """
        )
    )
    r7 = d.input_reports[7]
    assert [f.usages for f in r7.fields] == [(U.DIG_TIP_SWITCH,), (U.DIG_IN_RANGE,), ()]
    assert r7.fields[1].size == 1 and r7.fields[1].logical_max == 1
    assert d.input_reports[8].fields[0].usages == (U.GD_X,)


def test_extended_usage_and_usage_page_after_usage():
    d = ReportDescriptor.from_bytes(
        h(
            """
            05 01 09 02 a1 01
              0b 38 02 0c 00 15 81 25 7f 75 08 95 01 81 06   # 4-byte usage: Consumer AC Pan
              09 30 05 01 81 06                          # usage, then page: still GD X
              05 09 09 31 05 01 81 06                    # Button page usage 0x31 re-paged to GD Y
            c0
            """
        )
    )
    us = [f.usages for f in d.input_reports[0].fields]
    # Like hid-core's hid_concatenate_last_usage_page: a Usage Page given after
    # 1-2 byte usages (before the main item) applies to them.
    assert us == [(U.CONSUMER_AC_PAN,), (U.GD_X,), (U.GD_Y,)]


def test_usage_min_max_arrays_and_kernel_array_semantics():
    d = ReportDescriptor.from_bytes(
        h(
            """
            05 0c 09 01 a1 01
              19 00 2a 3c 02 15 00 26 3c 02 75 10 95 02 81 00   # array of 2 consumer usages
            c0
            """
        )
    )
    f = d.input_reports[0].fields[0]
    assert f.is_array and len(f.usages) == 0x23D and f.usages[0x238] == U.CONSUMER_AC_PAN
    # value 0 names usage 0 (unassigned, skipped); 0x238 names AC Pan.
    assert d.parse_input(bytes([0x38, 0x02, 0, 0])) == [(U.CONSUMER_AC_PAN, 1)]
    # Out-of-range array values are ignored, as hid-input does.
    assert d.parse_input(bytes([0xFF, 0x7F, 0, 0])) == []


def test_usage_list_shorter_than_count_repeats_the_last_usage():
    d = ReportDescriptor.from_bytes(
        h("05 01 09 02 a1 01 09 30 09 31 15 81 25 7f 75 08 95 04 81 06 c0")
    )
    f = d.input_reports[0].fields[0]
    assert [f.usage_at(i) for i in range(4)] == [U.GD_X, U.GD_Y, U.GD_Y, U.GD_Y]


def test_signed_logical_ranges_follow_the_kernel():
    d = ReportDescriptor.from_bytes(
        h(
            """
            05 01 09 02 a1 01
              09 30 16 01 80 26 ff 7f 75 10 95 01 81 06   # -32767..32767
              09 31 15 00 26 ff ff 75 10 81 02            # 0..65535: unsigned max
              09 32 17 00 00 00 80 27 ff ff ff 7f 75 20 81 02   # int32 range
              09 33 15 ff 25 00 75 01 81 02               # -1..0 on one bit: sign-extended
              75 07 81 03
            c0
            """
        )
    )
    x, y, z, rx, _pad = d.input_reports[0].fields
    assert (x.logical_min, x.logical_max) == (-32767, 32767)
    assert (y.logical_min, y.logical_max) == (0, 65535)
    assert (z.logical_min, z.logical_max) == (-(2**31), 2**31 - 1)
    payload = bytes.fromhex("ffff ffff 00000080 01")
    assert x.values(payload) == (-1,)
    assert y.values(payload) == (65535,)
    assert z.values(payload) == (-(2**31),)
    assert rx.values(payload) == (-1,)


def test_physical_range_and_unit_exponent_both_encodings():
    d = ReportDescriptor.from_bytes(
        h(
            """
            05 0d 09 05 a1 01 05 01
              09 30 15 00 26 c8 04 35 00 46 fc 03 55 0e 65 11 75 10 95 01 81 02  # nibble -2
              09 31 55 fd 81 02                                                  # signed -3
              09 32 35 00 45 00 55 00 81 02                                      # no physical
            c0
            """
        )
    )
    x, y, z = d.input_reports[0].fields
    assert (x.physical_min, x.physical_max, x.unit_exponent, x.unit) == (0, 1020, -2, 0x11)
    assert x.to_physical(1224) == pytest.approx(10.20)  # 1020 x 10^-2 cm
    assert y.unit_exponent == -3
    assert z.physical_range() == (0, 1224)


def test_nested_collections_and_application_of_fields():
    d = ReportDescriptor.from_bytes(
        h(
            """
            05 0d 09 05 a1 01                  # Touch Pad application
              09 22 a1 02                      # Finger, logical
                09 42 15 00 25 01 75 01 95 01 81 02
                75 07 81 03
              c0
              09 22 a1 02 09 42 75 01 81 02 75 07 81 03 c0
              09 54 25 05 75 08 81 02          # contact count
            c0
            """
        )
    )
    tips = [f for f in d.input_reports[0].fields if f.usages == (U.DIG_TIP_SWITCH,)]
    assert [d.collections[f.collection].usage for f in tips] == [U.DIG_FINGER, U.DIG_FINGER]
    assert tips[0].collection != tips[1].collection
    assert all(f.application == U.DIG_TOUCH_PAD for f in d.input_reports[0].fields)
    assert [c.depth for c in d.collections] == [0, 1, 1]
    assert d.field_in(tips[0], U.DIG_FINGER) == tips[0].collection
    assert d.field_in(tips[0], U.GD_MOUSE) == -1


def test_long_items_and_unknown_local_items_are_skipped():
    d = ReportDescriptor.from_bytes(
        h("fe 03 10 aa bb cc") + MOUSE[:-2] + h("f9 00 c0 c0")  # long item; local tag 0xF
    )
    assert d.input_reports[0].byte_size == 4
    assert any("long item" in w for w in d.warnings)


def test_delimiters_use_only_the_first_usage_set():
    d = ReportDescriptor.from_bytes(
        h("05 01 09 02 a1 01 a9 01 09 30 a9 00 a9 01 09 31 a9 00 15 81 25 7f 75 08 95 01 81 06 c0")
    )
    assert d.input_reports[0].fields[0].usages == (U.GD_X,)


def test_output_and_feature_reports_are_kept_apart():
    d = ReportDescriptor.from_bytes(
        h("05 08 09 4b a1 01 85 04 15 00 25 01 75 01 95 01 91 02 95 07 91 03 09 4b b1 02 c0")
    )
    assert d.input_reports == {} and set(d.output_reports) == {4} and set(d.feature_reports) == {4}


@pytest.mark.parametrize(
    ("data", "offset", "what"),
    [
        ("", 0, "empty"),
        ("05 01 09", 2, "needs 1 data bytes"),
        ("05 01 27 ff ff", 2, "needs 4"),
        ("05 01 fe 05 00 01", 2, "long item"),
        ("05 01 b4", 2, "Pop without"),
        ("05 01 c0", 2, "End Collection without"),
        ("05 01 09 02 a1 01 09 01 a1 00 c0", 4, "not closed"),
        ("05 01 85 00", 2, "Report ID 0"),
        ("05 01 86 00 01", 2, "Report ID 256"),
        ("05 01 76 01 01", 2, "Report Size 257"),
        ("05 01 96 01 30", 2, "Report Count 12289"),
        ("05 01 c4", 2, "unknown global item tag 0xc"),
        ("a9 01 a9 01", 2, "nested Delimiter"),
        ("a9 00", 0, "close Delimiter"),
        ("a9 01 09 30", 4, "Delimiter not closed"),
        ("a4 " * 33, 32, "Push"),
        ("75 ff 96 00 30 81 02", 5, "longer than"),
    ],
)
def test_malformed_descriptors_name_the_offset(data, offset, what):
    with pytest.raises(DescriptorError, match=what) as ei:
        ReportDescriptor.from_bytes(h(data))
    assert ei.value.offset == offset
    assert f"at byte {offset}" in str(ei.value)


def test_reports_that_do_not_fit_raise_report_error():
    d = ReportDescriptor.from_bytes(MOUSE)
    r = d.input_reports[0]
    with pytest.raises(ReportError, match="has 2 data bytes; the descriptor says 4"):
        r.field_values(b"\x01\x02")
    with pytest.raises(ReportError, match="empty"):
        d.split(b"")
    # hid-core zero-pads a short report: available on request.
    assert r.usage_values(b"\x01", pad=True)[3:] == [(U.GD_X, 0), (U.GD_Y, 0), (U.GD_WHEEL, 0)]
    # Longer reports are fine: trailing bytes are ignored, as in the kernel.
    assert len(r.usage_values(b"\x01\x02\x03\x04\x05\x06")) == 6


def test_sign_extend():
    assert sign_extend(0xFF, 8) == -1
    assert sign_extend(0x7F, 8) == 127
    assert sign_extend(0x800, 12) == -2048
    assert sign_extend(1, 1) == -1
    assert sign_extend(5, 0) == 0


# -- hid-tools (the Linux HID maintainers' parser) as an independent oracle --------


def _hidtools():
    try:
        from hidtools.hid import ReportDescriptor as HT
    except ImportError:  # hid-tools is GPL and optional: a test-only oracle
        pytest.skip("hid-tools is not installed (pip install hid-tools): oracle tests skipped")
    return HT


@pytest.mark.parametrize("path", ALL_FILES, ids=lambda p: p.name)
def test_field_values_match_hid_tools(path):
    HT = _hidtools()
    dev = load(path)
    ours = ReportDescriptor.from_bytes(dev.descriptor)
    theirs = HT.from_bytes(dev.descriptor)
    rng = random.Random(path.name)
    for rid, report in ours.input_reports.items():
        n = report.byte_size + (1 if ours.numbered else 0)
        samples = [e.data for e in dev.events if ours.split(e.data)[0] is report][:20]
        samples += [
            bytes([rid] if ours.numbered else []) + rng.randbytes(report.byte_size)
            for _ in range(20)
        ]
        ht = theirs.get(rid if ours.numbered else -1, n)
        assert ht is not None, f"hid-tools has no input report {rid}"
        base = 8 if ours.numbered else 0
        for data in samples:
            expected = {}
            for f in ht.fields:
                if f.is_const or f.is_array:
                    continue
                for i, v in enumerate(f.get_values(list(data))):
                    start = f.start + f.size * i
                    # hid-tools does not sign-extend 1-bit fields; the kernel does.
                    if f.size > 1 or f.logical_min >= 0:
                        expected[start] = v
            got = {}
            for f, vals in report.field_values(data[1:] if ours.numbered else data):
                if f.is_constant or f.is_array or not f.usages:
                    continue
                for i, v in enumerate(vals):
                    got[base + f.bit_offset + i * f.size] = v
            assert {k: got[k] for k in expected} == expected
            assert set(expected) <= set(got)
