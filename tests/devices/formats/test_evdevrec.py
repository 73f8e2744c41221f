"""evemu and libinput-record files: parsing real ones, detection, replay through the decoder,
the evemu writer (round trip), and bad files (a `LogFormatError` naming the line, never a crash).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trackballd.devices.evdev import codes as C
from trackballd.devices.evdev.caps import AbsInfo, Capabilities
from trackballd.devices.formats.evemu import (
    format_event,
    format_header,
    is_evemu,
    parse_evemu,
)
from trackballd.devices.formats.librecord import is_libinput_record, parse_libinput_record
from trackballd.devices.formats.replay import ReplayDevice, detect_format, open_recording
from trackballd.devices.readings import Contacts, RelativeMotion
from trackballd.errors import LogFormatError

DATA = Path(__file__).resolve().parents[2] / "data" / "evdev"
BCM = DATA / "bcm5974-touch.evemu"
G903 = DATA / "g903-wheel.libinput.yaml"
SYNAPTICS = DATA / "synaptics-manpage.libinput.yaml"
PROTO_A = DATA / "protocol-a-3finger.evemu"


def test_real_evemu_touchpad() -> None:
    rec = parse_evemu(BCM.read_text(), str(BCM))
    c = rec.caps
    assert (c.name, c.bus, c.vid, c.pid) == ("bcm5974 Virtual Device", 3, 0x05AC, 0x0223)
    # B: 01 ... "00 00 01 ..." and "20 e4": BTN_LEFT (0x110), BTN_TOOL_FINGER, BTN_TOUCH, ...
    assert c.key_codes() == {0x110, 0x145, 0x14A, 0x14D, 0x14E, 0x14F}
    assert c.codes[C.EV_ABS] >= {0, 1, 0x18, 0x30, 0x35, 0x36}
    assert c.absinfo[0] == AbsInfo(0, 1280, 5, 0)
    assert c.absinfo[0x34] == AbsInfo(-16384, 16384, 0, 0)
    assert c.kind == "absolute"
    assert len(rec.events) == 475 - 129
    assert rec.events[0].t_ns == 1284823489_327580000
    assert (rec.events[0].type, rec.events[0].code, rec.events[0].value) == (3, 0x30, 106)


def _protocol_a_frames(text: str) -> list[list[tuple[int, int]]]:
    """Each frame's MT contacts (x, y) as the evemu text lists them (an oracle for the decoder)."""
    frames, frame, cur = [], [], {}
    for line in text.splitlines():
        if not line.startswith("E:"):
            continue
        _, _, ty, code, value = line.split("#")[0].split()
        if ty == "0003" and code in ("0035", "0036"):
            cur[code] = int(value)
        elif ty == "0000" and code == "0002":
            if cur:
                frame.append((cur.get("0035", 0), cur.get("0036", 0)))
            cur = {}
        elif ty == "0000" and code == "0000":
            frames.append(frame)
            frame = []
    return frames


def test_real_evemu_replays_as_contacts() -> None:
    rec = open_recording(BCM)
    assert rec.format == "evemu"
    assert [d.device_id for d in rec.devices] == ["evdev://05ac:0223"]
    out = [r for _, r in rec.records()]
    # protocol A: one Contacts per frame whose contacts changed (here every frame: the one
    # finger moves in each), not the single-touch ABS_X/ABS_Y the driver sends beside them
    frames = _protocol_a_frames(BCM.read_text())
    assert len(frames) == 29
    changed = [f for k, f in enumerate(frames) if k == 0 or f != frames[k - 1]]
    assert all(isinstance(r, Contacts) for r in out)
    assert [[(c.x, c.y) for c in r.contacts] for r in out] == changed
    assert {c.tracking_id for r in out for c in r.contacts} == {0}  # one finger throughout
    first = out[0]
    assert (first.x_min, first.x_max, first.y_min, first.y_max) == (-4824, 5342, -172, 5820)


def test_protocol_a_evemu_file_with_three_fingers() -> None:
    rec = parse_evemu(PROTO_A.read_text(), str(PROTO_A))
    assert rec.caps.mt_protocol == "A" and rec.caps.kind == "absolute"
    out = [r for _, r in open_recording(PROTO_A).records()]
    listed = _protocol_a_frames(PROTO_A.read_text())
    assert len(out) == len(listed) == 10  # the click frame changes the buttons
    for r, pts in zip(out, listed, strict=True):
        assert isinstance(r, Contacts)
        assert sorted((c.x, c.y) for c in r.contacts) == sorted(pts)
    ids = [[c.tracking_id for c in r.contacts] for r in out]
    # the first finger keeps id 0 until it lifts; the second 1, the third 2, in any order
    # the driver lists them
    assert ids == [[0], [0], [0, 1], [0, 1], [0, 1, 2], [0, 1, 2], [0, 1, 2], [1, 2], [1], []]
    by_id = {c.tracking_id: (c.x, c.y) for c in out[5].contacts}
    assert by_id == {0: (150, 120), 1: (670, 470), 2: (400, 310)}
    assert [r.buttons for r in out] == [0] * 6 + [1, 1, 0, 0]
    assert out[0].contacts[0].pressure == pytest.approx(40 / 255)


def test_real_libinput_record_hires_wheel_not_double_counted() -> None:
    [rec] = parse_libinput_record(G903.read_text(), str(G903))
    assert (rec.caps.vid, rec.caps.pid, rec.node) == (0x046D, 0xC091, "/dev/input/event5")
    assert rec.caps.kind == "relative"
    assert len(rec.events) == 24
    assert rec.events[0].t_ns == 3_063_476_000
    r = open_recording(G903)
    assert r.format == "libinput"
    out = [x for _, x in r.records()]
    # the kernel sent both REL_WHEEL -1 and REL_WHEEL_HI_RES -120 for each: 8 notches, not 16
    assert [x.wheel for x in out] == [-1] * 8
    assert all(isinstance(x, RelativeMotion) for x in out)


def test_real_libinput_record_touchpad() -> None:
    [rec] = parse_libinput_record(SYNAPTICS.read_text(), str(SYNAPTICS))
    assert rec.caps.name == "Synaptics TM2668-002"
    assert rec.caps.absinfo[0] == AbsInfo(0, 4089, 0, 0, 42)
    assert rec.caps.properties == {0, 2, 4}
    assert rec.caps.multitouch
    out = [x for _, x in open_recording(SYNAPTICS).records()]
    assert all(isinstance(x, Contacts) for x in out)
    assert [[(c.tracking_id, c.x, c.y) for c in x.contacts] for x in out] == [
        [(1420, 1218, 1922)],
        [(1420, 1330, 1928)],
    ]


def test_detection() -> None:
    assert detect_format(BCM) == "evemu"
    assert detect_format(G903) == "libinput"
    assert is_evemu("E: 0.000001 0003 0011 -001\n")  # a pasted event stream, no header
    assert not is_evemu("E: 000000.000000 4 00 01 00 00\n")  # a hid-recorder report
    assert not is_libinput_record("R: 4 05 01 09 02\n")
    hid = DATA.parent / "hid"
    for f in sorted(hid.glob("*"))[:20]:
        if f.is_file() and f.suffix in (".hid", ".txt", ".rec", ""):
            assert detect_format(f) in ("hid", "log", "serial"), f


def test_replay_url_plays_an_evemu_file(tmp_path: Path) -> None:
    class Clock:
        t = 5_000_000_000

        def monotonic_ns(self) -> int:
            return self.t

        def sleep(self, s: float) -> None:
            self.t += round(s * 1e9)

    dev = ReplayDevice(BCM, "pad", speed=None, clock=Clock())
    dev.open()
    got = dev.read(0.0)
    dev.close()
    motions = [r for r in got if isinstance(r, Contacts)]
    assert len(motions) == 29 and motions[0].device_id == "pad"
    assert dev.info.kind == "absolute"


MOUSE_CAPS = Capabilities(
    "Test Mouse # with a hash",
    3,
    0x046D,
    0xC52B,
    0x111,
    codes={
        C.EV_KEY: frozenset({0x110, 0x111, 0x112}),
        C.EV_REL: frozenset({0, 1, 8, 11}),
        C.EV_ABS: frozenset({0x18}),
        C.EV_MSC: frozenset({4}),
    },
    absinfo={0x18: AbsInfo(0, 255, 1, 2, 3)},
    properties=frozenset({0, 5}),
)


def test_evemu_writer_round_trip() -> None:
    events = [
        (1_000, 2, 0, -3),
        (1_000, 2, 11, 120),
        (1_000, 0, 0, 0),
        (2_500_123_000, 1, 0x110, 1),
        (2_500_123_000, 0, 0, 0),
    ]
    text = format_header(MOUSE_CAPS, ["recorded by a test"])
    text += "".join(format_event(t, ty, c, v) for t, ty, c, v in events)
    assert text.startswith("# EVEMU 1.3\n# recorded by a test\nN: Test Mouse # with a hash\n")
    assert "I: 0003 046d c52b 0111\n" in text
    assert "E: 0.000001 0002 0000 -003\t# EV_REL / REL_X" in text  # evemu's own layout
    rec = parse_evemu(text)
    assert rec.caps == MOUSE_CAPS
    assert [(e.t_ns, e.type, e.code, e.value) for e in rec.events] == [
        (t // 1000 * 1000, ty, c, v) for t, ty, c, v in events
    ]


ERRORS = [
    ("E: 1.000000 0002 0000\n", 1, "E: needs"),
    ("N: x\nE: 1.000000 0002 zz00 0001\n", 2, "not a hex number"),
    ("N: x\nB: 01 00 00 00 00 00 00 00 100\n", 2, "00..ff"),
    ("N: x\nA: 00 0 10\n", 2, "A: needs"),
    ("N: x\nQ: what\n", 2, "unknown evemu tag"),
    ("N: x\nE: 1.000000 0002 0000 1\nE: 1.000000 0002 00", 3, "truncated last line"),
    ("N: x\nE: 1.0x 0002 0000 1\n", 2, "bad timestamp"),
    ("N: x\nE: 1.000000 0002 0000 99999999999\n", 2, "out of range"),
]


@pytest.mark.parametrize(("text", "line", "why"), ERRORS)
def test_evemu_errors_name_the_line(text: str, line: int, why: str) -> None:
    with pytest.raises(LogFormatError) as ei:
        parse_evemu(text, "f.evemu")
    assert ei.value.line == line and why in str(ei.value)
    assert str(ei.value).startswith(f"f.evemu:{line}: ")


def test_evemu_skip_bad_keeps_the_rest() -> None:
    rec = parse_evemu("N: x\nE: 1.0 0002 0000 1\nE: bad\nE: 2.0 0000 0000 0\n", skip_bad=True)
    assert [e.line for e in rec.events] == [2, 4]
    assert [n for n, _ in rec.skipped] == [3]


LIB_ERRORS = [
    ("version: 2\ndevices: []\n", 1, "unsupported libinput record version 2"),
    ("version: 1\ndevices:\n- evdev: {id: [1, 2]}\n", 3, "id must be a list of 4"),
    ("version: 1\ndevices:\n- evdev: {}\n  events:\n  - evdev:\n    - [0, 0, 2, 0]\n", 6, "of 5"),
    (
        "version: 1\ndevices:\n- evdev: {}\n  events:\n  - evdev:\n    - [0, 0, x, 0, 1]\n",
        6,
        "integer",
    ),
    ("version: 1\ndevices:\n- evdev: {}\n  events: [\n", 4, "unterminated ["),
    ("version: 1\ndevices:\n- evdev:\n    name: x\n   id: [1]\n", 5, "indentation"),
    ('version: 1\ndevices:\n- evdev: {name: "x}\n', 3, "unterminated quoted"),
    ("version: 1\ndevices:\n- evdev: {codes: {a: [1]}}\n", 3, "must be a number"),
    ("version: 1\ndevices:\n- {}\n", 3, "without its 'evdev'"),
]


WITH_LIBINPUT = """\
version: 1
ndevices: 1
libinput:
  version: "1.25.0"
  git: "unknown"
devices:
- node: /dev/input/event4
  evdev:
    name: "A # mouse"  # a name may hold a '#'
    id: [3, 1133, 49297, 273]
    codes:
      1: [272, 273, 274] # EV_KEY
      2: [0, 1, 8, 11] # EV_REL
  hid: {}
  events:
  - libinput:
    - {time: 0.000000, type: DEVICE_ADDED, seat: seat0, logical_seat: default}
  - evdev:
    - [  0,      0,   2,   0,       3] # EV_REL / REL_X                     3
    - [  0,      0,   1, 272,       1] # EV_KEY / BTN_LEFT                  1
    - [  0,      0,   0,   0,       0] # ------------ SYN_REPORT (0) ---------- +0ms
  - libinput:
    - {time: 0.000120, type: POINTER_MOTION, delta: [  3.00,  0.00], unaccel: [ 3.00, 0.00]}
  -
  - evdev:
    - [  0,   8004,   2,   1,      -2]
    - [  0,   8004,   0,   0,       0]
"""


def test_libinput_events_of_libinput_itself_are_skipped() -> None:
    [rec] = parse_libinput_record(WITH_LIBINPUT)
    assert rec.caps.name == "A # mouse"
    assert [(e.t_ns, e.type, e.code, e.value, e.line) for e in rec.events] == [
        (0, 2, 0, 3, 19),
        (0, 1, 272, 1, 20),
        (0, 0, 0, 0, 21),
        (8_004_000, 2, 1, -2, 26),
        (8_004_000, 0, 0, 0, 27),
    ]


def _plain(node: object) -> object:
    if node is None:
        return None
    v = node.value  # type: ignore[attr-defined]
    if isinstance(v, list):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def _strs(x: object) -> object:
    if isinstance(x, list):
        return [_strs(i) for i in x]
    if isinstance(x, dict):
        return {str(k): _strs(v) for k, v in x.items()}
    if isinstance(x, float):
        return repr(x)
    if isinstance(x, str) and x.replace(".", "", 1).isdigit() and "." in x:
        return repr(float(x))  # YAML reads 3.00 as a float; the subset keeps the text
    return None if x is None else str(x)


@pytest.mark.parametrize("text", [G903.read_text(), SYNAPTICS.read_text(), WITH_LIBINPUT])
def test_yaml_subset_agrees_with_pyyaml(text: str) -> None:
    yaml = pytest.importorskip("yaml")
    from trackballd.devices.formats.librecord import parse_yaml_subset

    assert _strs(_plain(parse_yaml_subset(text))) == _strs(yaml.safe_load(text))


@pytest.mark.parametrize(("text", "line", "why"), LIB_ERRORS)
def test_libinput_record_errors_name_the_line(text: str, line: int, why: str) -> None:
    with pytest.raises(LogFormatError) as ei:
        parse_libinput_record(text, "r.yml")
    assert ei.value.line == line, str(ei.value)
    assert why in str(ei.value)


def test_truncated_real_files(tmp_path: Path) -> None:
    for src in (BCM, G903, PROTO_A):
        text = src.read_text()
        cut = tmp_path / src.name
        cut.write_text(text[: len(text) * 2 // 3 + 7])
        try:
            rec = open_recording(cut)
            list(rec.records())
        except LogFormatError as e:
            assert e.line is not None and e.path == str(cut)


_REAL = {p.name: p.read_text() for p in (BCM, G903, SYNAPTICS, PROTO_A)}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(sorted(_REAL)),
    edits=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 12), st.text(max_size=6)), max_size=4),
    cut=st.floats(0.05, 1.0),
)
def test_fuzzed_files_give_log_format_errors(
    tmp_path_factory: pytest.TempPathFactory, name: str, edits: list, cut: float
) -> None:
    text = _REAL[name]
    for where, n, junk in edits:
        i = int(where * len(text))
        text = text[:i] + junk + text[i + n :]
    text = text[: max(1, int(len(text) * cut))]
    path = tmp_path_factory.mktemp("fuzz") / name
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        rec = open_recording(path)
        for _ in rec.records():
            pass
    except LogFormatError as e:
        assert e.path == str(path)


@settings(max_examples=300, deadline=None)
@given(
    st.text(
        alphabet=st.sampled_from("EBANIPLS:#- .0123456789abfx[]{},\n\t-versionvdeic"), max_size=300
    )
)
def test_any_text_parses_or_names_a_line(text: str) -> None:
    for parse in (parse_evemu, parse_libinput_record):
        try:
            parse(text, "t")
        except LogFormatError as e:
            assert e.path == "t"


_scalar = st.one_of(st.integers(-(2**40), 2**40), st.text("abcxyz_", min_size=1, max_size=6))
_key = st.text("abcdefgh", min_size=1, max_size=5)
_tree = st.recursive(
    st.lists(_scalar, max_size=5),
    lambda kids: st.one_of(
        st.lists(kids, min_size=1, max_size=4), st.dictionaries(_key, kids, min_size=1, max_size=4)
    ),
    max_leaves=25,
)


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(_key, _tree, min_size=1, max_size=4), st.booleans())
def test_yaml_subset_agrees_with_pyyaml_on_generated_documents(doc: dict, indent_seq: bool) -> None:
    yaml = pytest.importorskip("yaml")
    from trackballd.devices.formats.librecord import parse_yaml_subset

    class Dumper(yaml.SafeDumper):
        def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
            super().increase_indent(flow, False if indent_seq else indentless)

    text = yaml.dump(doc, Dumper=Dumper, default_flow_style=None, width=10**6, sort_keys=False)
    assert _strs(_plain(parse_yaml_subset(text))) == _strs(yaml.safe_load(text)), text


def test_real_touchpad_multitouch_slots() -> None:
    from trackballd.devices.evdev.decoder import EvdevDecoder

    [rec] = parse_libinput_record(SYNAPTICS.read_text())
    dec = EvdevDecoder(rec.caps)
    frames = [r for e in rec.events for r in dec.feed(e.type, e.code, e.value, e.t_ns)]
    got = [
        [(c.slot, c.tracking_id, c.x, c.y, round(c.pressure * 255)) for c in f.contacts]
        for f in frames
    ]
    assert got == [[(0, 1420, 1218, 1922, 47)], [(0, 1420, 1330, 1928, 46)]]
    assert frames[1].t_ns == 11_879_000
