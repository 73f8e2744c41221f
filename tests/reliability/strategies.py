"""Hypothesis strategies for hostile input at each seam of trackballd.

Each strategy mixes three sources, so that the fuzzer reaches past the first
check: pure noise, structurally plausible input built from the format's own
pieces, and mutations of real data (the repository's real HID descriptors,
valid log records, valid protocol frames).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from hypothesis import strategies as st

from trackballd.devices.formats.hidrecorder import parse_hid_recording
from trackballd.devices.serial.decoders import PROTOCOLS
from trackballd.devices.serial.encode import PacketEncoder
from trackballd.stream import protocol as P

DATA = Path(__file__).resolve().parents[1] / "data"

REAL_DESCRIPTORS: list[bytes] = [
    parse_hid_recording(p.read_text(), str(p)).device.descriptor
    for p in sorted((DATA / "hid" / "descriptors").glob("*.rdesc"))
]

# ----- HID ----------------------------------------------------------------------------

# Item prefixes (size bits clear) that real descriptors use: global, main and local.
_PREFIXES = [
    0x04, 0x14, 0x24, 0x34, 0x44, 0x54, 0x64, 0x74, 0x84, 0x94, 0xA4, 0xB4,
    0x80, 0x90, 0xB0, 0xA0, 0xC0,
    0x08, 0x18, 0x28, 0xA8, 0x38, 0x48,
]  # fmt: skip
_NBYTES = {0: 0, 1: 1, 2: 2, 3: 4}

# Values that sit on the parser's limits (usage counts, report sizes, IDs, ranges).
_EDGE_VALUES = [
    0, 1, 2, 7, 8, 15, 16, 31, 32, 255, 256, 257, 12287, 12288, 12289, 0x7FFF, 0x8000,
    0xFFFF, 0x10000, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF,
]  # fmt: skip


@st.composite
def hid_item(draw: st.DrawFn) -> bytes:
    if draw(st.integers(0, 11)) == 0:
        prefix = draw(st.integers(0, 255))  # anything, long items (0xFE) included
    else:
        prefix = draw(st.sampled_from(_PREFIXES)) | draw(st.integers(0, 3))
    if prefix == 0xFE:
        n = draw(st.integers(0, 8))
        return bytes([0xFE, n, draw(st.integers(0, 255))]) + draw(st.binary(min_size=n, max_size=n))
    n = _NBYTES[prefix & 3]
    if n and draw(st.booleans()):
        v = draw(st.sampled_from(_EDGE_VALUES)) % (1 << (8 * n))
        return bytes([prefix]) + v.to_bytes(n, "little")
    return bytes([prefix]) + draw(st.binary(min_size=n, max_size=n))


def _mutate(data: bytes, ops: list[tuple[int, int, int]]) -> bytes:
    b = bytearray(data)
    for op, pos, val in ops:
        if not b:
            b.append(val)
            continue
        i = pos % len(b)
        if op == 0:
            b[i] ^= 1 << (val % 8)  # bit flip
        elif op == 1:
            b[i] = val  # byte overwrite
        elif op == 2:
            b.insert(i, val)
        elif op == 3:
            del b[i : i + 1 + val % 4]
        elif op == 4:
            del b[i:]  # truncation
        else:
            b[i:i] = b[i : i + 1 + val % 16]  # duplicate a slice (nesting, repeated items)
    return bytes(b)


_mutations = st.lists(
    st.tuples(st.integers(0, 5), st.integers(0, 1 << 16), st.integers(0, 255)),
    min_size=1,
    max_size=6,
)

hid_descriptors = st.one_of(
    st.binary(min_size=0, max_size=48),
    st.lists(hid_item(), min_size=1, max_size=48).map(b"".join),
    st.builds(_mutate, st.sampled_from(REAL_DESCRIPTORS), _mutations),
    st.sampled_from(REAL_DESCRIPTORS),
)


@st.composite
def hid_reports(draw: st.DrawFn, report_ids: list[int], numbered: bool, size: int) -> bytes:
    """A raw report: usually a declared ID and a plausible length, sometimes anything."""
    n = draw(st.one_of(st.integers(0, size + 4), st.integers(0, 64)))
    body = draw(
        st.one_of(
            st.binary(min_size=n, max_size=n),
            st.sampled_from([b"\x00", b"\xff", b"\x80", b"\x7f"]).map(lambda c: c * n),
        )
    )
    if numbered and report_ids and draw(st.integers(0, 5)):
        return bytes([draw(st.sampled_from(report_ids))]) + body
    return body


# ----- serial -------------------------------------------------------------------------

_LIMIT = {"text": 32767, "mousesystems": 254, "sun": 127}


def motions(protocol: str, small: bool = False) -> st.SearchStrategy[tuple[int, int, int, int]]:
    """(dx, dy, buttons, wheel) a mouse of `protocol` might send (small: one packet each)."""
    lim = 100 if small else _LIMIT.get(protocol, 127)
    # Small motions avoid -128..-121, which Mouse Systems' sync rule reads as header bytes.
    button_bits = 0b1111 if protocol in ("logitech", "intellimouse") else 0b0111
    if protocol == "microsoft":
        button_bits = 0b11
    if protocol == "text":
        button_bits = 0xFF
    wheel = st.integers(-7, 7) if protocol in ("intellimouse", "text") else st.just(0)
    return st.tuples(
        st.integers(-lim, lim),
        st.integers(-lim, lim),
        st.integers(0, button_bits),
        wheel,
    )


def encode_motions(protocol: str, ms: list[tuple[int, int, int, int]]) -> list[bytes]:
    enc = PacketEncoder(protocol)
    return [enc.encode_values(dx, dy, b, w) for dx, dy, b, w in ms]


@st.composite
def serial_stream(draw: st.DrawFn, protocol: str) -> list[tuple[int, bytes]]:
    """(gap_ns, chunk) pairs: valid packets, noise, text debris, cut at random points."""
    parts: list[bytes] = []
    for _ in range(draw(st.integers(1, 12))):
        kind = draw(st.integers(0, 4))
        if kind <= 1:
            parts += encode_motions(protocol, draw(st.lists(motions(protocol), max_size=6)))
        elif kind == 2:
            parts.append(draw(st.binary(max_size=24)))
        elif kind == 3:
            parts.append(
                draw(
                    st.sampled_from(
                        [b"M", b"M3", b"MZ@", b"\r\n", b"#x\n", b"1 2 3\n", b"-\n", b"\x80\x80\x80"]
                    )
                )
            )
        else:
            parts.append(bytes([draw(st.integers(0, 255))]) * draw(st.integers(1, 200)))
    data = b"".join(parts)
    cuts = sorted(draw(st.lists(st.integers(0, len(data)), max_size=8)))
    chunks, prev = [], 0
    for c in [*cuts, len(data)]:
        if c > prev:
            chunks.append(data[prev:c])
            prev = c
    # Gaps: mostly back to back, sometimes a silence past the 100 ms resync timeout.
    gaps = st.one_of(st.just(0), st.integers(0, 2_000_000), st.integers(90_000_000, 500_000_000))
    return [(draw(gaps), c) for c in chunks]


def invalid_garbage(protocol: str) -> st.SearchStrategy[bytes]:
    """Bytes that cannot start or complete a packet of `protocol` (all must be dropped)."""
    if protocol in ("microsoft", "logitech", "intellimouse"):
        # bit 6 clear (also after masking bit 7): a data byte with no header before it
        return st.lists(st.integers(0, 255).filter(lambda b: not b & 0x40), min_size=1).map(bytes)
    if protocol in ("mousesystems", "sun"):
        return st.lists(
            st.integers(0, 255).filter(lambda b: (b & 0xF8) != 0x80), min_size=1, max_size=40
        ).map(bytes)
    # text: whole lines that are not `dx dy [...]`
    bad_line = st.sampled_from([b"x", b"1", b"1 2 3 4 5 6", b"++1 2", b"99999999 1", b"1 2 256"])
    return st.lists(bad_line, min_size=1, max_size=6).map(lambda ls: b"\n".join(ls) + b"\n")


SERIAL_PROTOCOLS = list(PROTOCOLS)

# ----- log lines ------------------------------------------------------------------------

_HOSTILE = st.one_of(
    st.sampled_from(
        [None, True, False, "", "x", [], {}, 10**30, -(10**30), 2**63, -(2**63) - 1, 1e308, -0.0]
    ),
    st.integers(),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=8),
    st.lists(st.integers(-5, 5), max_size=8),
)


@st.composite
def valid_record(draw: st.DrawFn) -> dict:
    i = st.integers(-(2**15), 2**15)
    t = draw(st.integers(0, 2**62))
    k = draw(st.sampled_from(["rel", "abs", "6dof", "touch", "status", "ctl", "pose"]))
    base = {
        "k": k,
        "t": t,
        "s": draw(st.integers(0, 2**40)),
        "d": draw(st.sampled_from(["a", "b"])),
    }
    if k == "rel":
        base |= {
            "dx": draw(i),
            "dy": draw(i),
            "w": draw(st.integers(-3, 3)),
            "b": draw(st.integers(0, 31)),
        }
    elif k == "abs":
        base |= {
            "x": draw(i), "y": draw(i), "x0": 0, "x1": draw(st.integers(-1, 4096)),
            "y0": 0, "y1": draw(st.integers(-1, 4096)), "p": draw(st.floats(0, 1)),
            "touch": draw(st.booleans()), "b": draw(st.integers(0, 7)),
        }  # fmt: skip
    elif k == "6dof":
        base |= {"v": draw(st.lists(st.integers(-400, 400), min_size=6, max_size=6)), "b": 0}
    elif k == "touch":
        # fingers as the decoders give them; repeated tracking ids and coordinates outside
        # the range included (the pipeline must take them too)
        contact = st.tuples(st.integers(0, 9), st.integers(-1, 12), i, i, st.floats(0, 1)).map(list)
        base |= {
            "c": draw(st.lists(contact, max_size=4)), "x0": 0, "x1": draw(st.integers(-1, 4096)),
            "y0": 0, "y1": draw(st.integers(-1, 4096)), "b": draw(st.integers(0, 7)),
        }  # fmt: skip
    elif k == "status":
        base |= {"status": draw(st.sampled_from(["connected", "stale", "lost"])), "detail": "x"}
    elif k == "ctl":
        op = draw(st.sampled_from(["reset", "target", "mode", "viewport", "eye", "config"]))
        base = {"k": "ctl", "t": t, "op": op}
        if op == "target":
            base["target"] = draw(st.integers(-2, 5))
        elif op == "mode":
            base["mode"] = draw(st.sampled_from(["arcball", "trackball", "rolling", "spin"]))
        elif op == "viewport":
            base |= {
                "width": draw(st.integers(-1, 5000)), "height": draw(st.integers(-1, 5000)),
                "fovy": draw(st.floats(-10, 200, allow_nan=False)),
            }  # fmt: skip
        elif op == "eye":
            base |= {"t": [0.0, 0.0, draw(st.floats(-10, 10))], "q": [1.0, 0.0, 0.0, 0.0]}
        elif op == "config":
            base["pipeline_config"] = draw(st.sampled_from([{}, {"viewport": 3}, [], None]))
    else:
        base |= {
            "target": draw(st.integers(0, 3)),
            "p": [draw(st.floats(-1, 1)) for _ in range(3)],
            "q": [1.0, 0.0, 0.0, 0.0],
        }
    return base


@st.composite
def hostile_record(draw: st.DrawFn) -> str:
    rec = draw(valid_record())
    for _ in range(draw(st.integers(0, 3))):
        keys = sorted(rec)
        what = draw(st.integers(0, 2))
        if what == 0 and keys:
            del rec[draw(st.sampled_from(keys))]
        elif what == 1 and keys:
            rec[draw(st.sampled_from(keys))] = draw(_HOSTILE)
        else:
            rec[draw(st.sampled_from(["k", "n", "z", "v", "q", "c", "zz"]))] = draw(_HOSTILE)
    return json.dumps(rec, allow_nan=True)


def _huge_block_count_crashes() -> bool:
    """Probe for the known bug (test_recording_bugs.py::test_log_block_count_is_bounded): while
    a block's `n` reaches zlib unchecked, huge counts are left out of the fuzz so that it
    keeps looking for other bugs; once fixed, they are fuzzed again automatically."""
    from trackballd.devices.formats.logfile import decode_line

    try:
        decode_line(json.dumps({"k": "rels", "d": "a", "n": 2**62, "z": "eJwDAAAAAAE="}))
    except ValueError:
        return False
    except (MemoryError, OverflowError):
        return True
    return False


_BLOCK_COUNTS = [0, 1, 65] if _huge_block_count_crashes() else [0, 2**31, 2**40, 2**62, 2**70]


@st.composite
def hostile_block(draw: st.DrawFn) -> str:
    import base64
    import zlib

    k = draw(st.sampled_from(["rels", "poses"]))
    n = draw(st.one_of(st.integers(-2, 64), st.sampled_from(_BLOCK_COUNTS)))
    raw = draw(st.one_of(st.binary(max_size=600), st.integers(0, 4096).map(lambda m: b"\0" * m)))
    z = draw(
        st.one_of(
            st.just(base64.b64encode(zlib.compress(raw)).decode()),
            st.text(alphabet="ABCDabcd+/=0189", max_size=40),
            st.just("!!notbase64"),
        )
    )
    return json.dumps({"k": k, "d": "a", "n": n, "z": z})


log_lines = st.one_of(
    hostile_record(),
    valid_record().map(json.dumps),
    hostile_block(),
    st.text(max_size=40).map(lambda s: s.replace("\n", " ")),
    st.sampled_from(["{", "[]", "null", '{"k":', "\x00", "{}" * 40, "[" * 200 + "]" * 200]),
)

LOG_HEADER = '{"format":"trackballd-log","version":1,"created_ns":0,"meta":{}}'
log_headers = st.one_of(
    st.just(LOG_HEADER),
    st.sampled_from(
        [
            '{"format":"trackballd-log","version":2,"meta":{}}',
            '{"format":"trackballd-log","version":1,"meta":[]}',
            '{"format":"other","version":1}',
            "",
            "not json",
        ]
    ),
)


@st.composite
def log_files(draw: st.DrawFn) -> str:
    lines = [draw(log_headers), *draw(st.lists(log_lines, max_size=12))]
    text = "\n".join(lines)
    return text if draw(st.booleans()) else text + "\n"  # a truncated last line, or not


@st.composite
def hid_recorder_files(draw: st.DrawFn) -> str:
    desc = draw(st.one_of(st.sampled_from(REAL_DESCRIPTORS), hid_descriptors))
    lines = []
    if draw(st.integers(0, 4)):
        n = len(desc) if draw(st.integers(0, 4)) else draw(st.integers(-1, 400))
        lines.append(f"R: {n} " + " ".join(f"{b:02x}" for b in desc))
    for _ in range(draw(st.integers(0, 8))):
        kind = draw(st.integers(0, 5))
        if kind <= 2:
            rep = draw(st.binary(max_size=20))
            n = len(rep) if draw(st.integers(0, 4)) else draw(st.integers(-1, 40))
            ts = draw(st.sampled_from(["000000.000000", "1.5", "x", "-1.0", "99999999999.999999"]))
            lines.append(f"E: {ts} {n} " + " ".join(f"{b:02x}" for b in rep))
        elif kind == 3:
            lines.append(
                draw(st.sampled_from(["I: 3 046d c52b", "I: 3 zz", "N: x", "D: 1", "D: x"]))
            )
        elif kind == 4:
            lines.append(draw(st.text(max_size=20)).replace("\n", " "))
        else:
            lines.append("# comment")
    return "\n".join(lines) + "\n"


@st.composite
def serialrec_files(draw: st.DrawFn) -> str:
    lines = [
        draw(st.sampled_from(["F: trackballd-serialrec 1", "F: trackballd-serialrec 9", "F:"]))
    ]
    proto = draw(st.sampled_from([*PROTOCOLS, "bogus"]))
    lines.append(f"P: {proto}")
    if draw(st.booleans()):
        lines.append(
            draw(st.sampled_from(["L: 1200 7 N 1", "L: 0 9 Q 3", "L: x", "O: mask7=1", "O: zz"]))
        )
    for _ in range(draw(st.integers(0, 8))):
        data = draw(st.binary(max_size=16))
        n = len(data) if draw(st.integers(0, 4)) else draw(st.integers(-1, 30))
        ts = draw(st.sampled_from(["0.000001", "1.5", "x", "000000.100000"]))
        lines.append(f"S: {ts} {n} " + " ".join(f"{b:02x}" for b in data))
    return "\n".join(lines) + "\n"


# ----- control messages -------------------------------------------------------------------

_f64 = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1.0, 45.0, 179.9, 180.0, 1e6, 1e300, math.nan, math.inf]),
)


def _raw_frame(mtype: int, payload: bytes) -> bytes:
    return P.HEADER.pack(P.SYNC, mtype & 0xFF, len(payload) & 0xFFFF) + payload


@st.composite
def client_frame(draw: st.DrawFn) -> bytes:
    rid = draw(st.integers(0, 2**32 - 1))
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return P.encode_reset(rid)
    if kind == 1:
        return P.encode_select_target(rid, draw(st.integers(0, 0xFFFF)))
    if kind == 2:
        return _raw_frame(P.MsgType.SET_MODE, P._SET_MODE.pack(rid, draw(st.integers(0, 255))))
    if kind == 3:
        vals = [draw(_f64) for _ in range(8)]
        w, h, flags = (draw(st.integers(0, 2**32 - 1)) for _ in range(3))
        if draw(st.booleans()):
            w, h, flags = draw(st.integers(0, 20000)), draw(st.integers(0, 20000)), 1
        return _raw_frame(P.MsgType.SET_VIEWPORT, P._SET_VIEWPORT.pack(rid, w, h, flags, *vals))
    if kind == 4:
        rate = draw(st.integers(0, 2**32 - 1))
        return _raw_frame(
            P.MsgType.SUBSCRIBE, P._SUBSCRIBE.pack(rid, rate, draw(st.integers(0, 2**64 - 1)))
        )
    if kind == 5:
        return P.encode_hello(draw(st.binary(max_size=P.MAX_TOKEN_BYTES)))
    if kind == 6:  # a known type with the wrong size, or an unknown type
        mtype = draw(st.sampled_from([*list(P.MsgType), 0x00, 0x7F, 0x87, 0xFF]))
        return _raw_frame(mtype, draw(st.binary(max_size=80)))
    if kind == 7:  # a length field that lies (over the cap, or longer than what follows)
        length = draw(st.sampled_from([P.MAX_CONTROL_PAYLOAD + 1, 1000, 0xFFFF, 5, 300]))
        return P.HEADER.pack(P.SYNC, draw(st.integers(0x80, 0x86)), length) + draw(
            st.binary(max_size=400)
        )
    if kind == 8:
        return draw(st.binary(min_size=1, max_size=32))
    return P.encode_set_viewport(rid, draw(st.integers(1, 4000)), draw(st.integers(1, 4000)), 45.0)


@st.composite
def client_streams(draw: st.DrawFn) -> list[bytes]:
    """A client's bytes cut into the chunks it sends: HELLO first (usually), then frames."""
    frames = []
    start = draw(st.integers(0, 5))
    if start:
        frames.append(P.encode_hello(b"secret-token-0123456" if start == 1 else b""))
    frames += draw(st.lists(client_frame(), max_size=10))
    data = b"".join(frames)
    cuts = sorted(draw(st.lists(st.integers(0, len(data)), max_size=6)))
    out, prev = [], 0
    for c in [*cuts, len(data)]:
        if c > prev:
            out.append(data[prev:c])
            prev = c
    return out


@st.composite
def server_streams(draw: st.DrawFn) -> bytes:
    """What a (broken or hostile) server might send a client."""
    parts = []
    if draw(st.integers(0, 4)):
        parts.append(P.encode_welcome(1, 1000, 0))
    for _ in range(draw(st.integers(0, 8))):
        k = draw(st.integers(0, 5))
        if k == 0:
            parts.append(P.encode_device(draw(st.integers(0, 3)), draw(st.text(max_size=8))))
        elif k == 1:
            parts.append(
                _raw_frame(P.MsgType.POSE, draw(st.binary(min_size=0, max_size=80)))
                if draw(st.booleans())
                else P.encode_pose(1, 2, draw(st.integers(0, 3)), 1, (0, 0, 0), (1, 0, 0, 0))
            )
        elif k == 2:
            parts.append(_raw_frame(draw(st.integers(0, 255)), draw(st.binary(max_size=40))))
        elif k == 3:
            parts.append(_raw_frame(P.MsgType.STATUS, draw(st.binary(max_size=20))))
        elif k == 4:
            parts.append(P.HEADER.pack(P.SYNC, 2, draw(st.integers(0, 0xFFFF))))
        else:
            parts.append(draw(st.binary(max_size=16)))
    return b"".join(parts)


# ----- config files ------------------------------------------------------------------------

_toml_str = st.one_of(
    st.sampled_from(
        [
            "sim://circle?rate=1000", "sim://demo", "sim://nope", "sim://circle?rate=0",
            "sim://circle?bogus=1", "serial:///dev/ttyUSB0?protocol=auto",
            "serial:///dev/x?protocol=zz", "hid://046d:c52b", "hid://zz", "replay://nofile.jsonl",
            "replay://x?speed=fast", "x://y", "", "127.0.0.1:0", "0.0.0.0:7878", "[::1]:0",
            "localhost:99999", "info", "debug", "LOUD", "~/x", "/dev/full",
        ]
    ),
    st.text(max_size=12),
)  # fmt: skip


def _toml_value(v: object) -> str:
    return json.dumps(v) if not isinstance(v, bool) else ("true" if v else "false")


@st.composite
def config_texts(draw: st.DrawFn) -> str:
    """TOML documents over the sections the daemon acts on at start-up."""
    lines: list[str] = []
    scalar = st.one_of(_toml_str, st.integers(-5, 10**6), st.booleans(), st.floats(-1e3, 1e3))
    if draw(st.booleans()):
        lines.append("[daemon]")
        for k in draw(st.sets(st.sampled_from(["log_level", "record", "stale_after_ms", "x"]))):
            lines.append(f"{k} = {_toml_value(draw(scalar))}")
    for _ in range(draw(st.integers(0, 3))):
        lines.append("[[devices]]")
        lines.append(f"url = {_toml_value(draw(_toml_str))}")
        if draw(st.booleans()):
            lines.append(f"id = {_toml_value(draw(_toml_str))}")
    if draw(st.booleans()):
        lines.append("[outputs.stream]")
        if draw(st.booleans()):
            lines.append(f"tcp = {_toml_value(draw(_toml_str))}")
        if draw(st.booleans()):
            tok = draw(
                st.one_of(
                    st.text(st.characters(min_codepoint=33, max_codepoint=0x2FF), max_size=260),
                    st.integers(1, 300).map(lambda n: "t" * n),
                )
            )
            lines.append(f"token = {_toml_value(tok)}")
    if draw(st.booleans()):
        lines.append("[scene.viewport]")
        for k in draw(st.sets(st.sampled_from(["width", "height", "fovy_deg", "z_near", "z_far"]))):
            lines.append(f"{k} = {_toml_value(draw(scalar))}")
    if draw(st.integers(0, 5)) == 0:
        lines.append(draw(st.text(max_size=30)))
    return "\n".join(lines) + "\n"
