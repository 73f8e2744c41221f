"""The evemu text format (`evemu-record`, `evemu-describe`; attached to kernel and libinput bug
reports). Sans-I/O: `parse_evemu(text)` and the `format_*` functions work on strings.

The format, as evemu's README and src/evemu.c (github:bentiss/evemu) define it:

    # EVEMU 1.3                                   version (optional; 1.0 without it)
    # comment                                     anywhere; also after data (not after N:)
    N: <name>                                     the rest of the line, '#' included
    I: <bus> <vendor> <product> <version>         hex
    P: <8 hex bytes>                              property bits, repeated for more
    B: <type> <8 hex bytes>                       code bits of a type, repeated for more
    A: <code> <min> <max> <fuzz> <flat> [<res>]   code hex, the rest decimal (res since 1.2)
    L: <led> <state>, S: <switch> <state>         (1.3; ignored here)
    E: <sec>.<usec> <type> <code> <value>         type and code hex, value decimal

One device per file. Times are the kernel's event times (CLOCK_MONOTONIC or the real-time
clock, as the recorder had it).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from ...errors import LogFormatError
from ..evdev import codes as C
from ..evdev.caps import AbsInfo, Capabilities

# the highest code of each type (input-event-codes.h *_MAX): how many B: bytes a type has
TYPE_MAX = {1: 0x2FF, 2: 0x0F, 3: 0x3F, 4: 0x07, 5: 0x10, 0x11: 0x0F, 0x12: 0x07, 0x15: 0x7F}
VERSION = "1.3"


@dataclass(frozen=True, slots=True)
class RecordedEvent:
    """One input event of a recording: (type, code, value) at `t_ns`, from file line `line`."""

    t_ns: int
    type: int
    code: int
    value: int
    line: int


@dataclass(slots=True)
class EvdevRecording:
    """A parsed evemu or libinput-record device: its capabilities and its events in order."""

    caps: Capabilities
    events: list[RecordedEvent] = field(default_factory=list)
    node: str = ""
    comments: list[str] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)


def is_evemu(head: str) -> bool:
    """True for an evemu file: a '# EVEMU' version line, a B:/A: line, or E: lines whose type
    and code are 4 hex digits (a hid-recorder E: line has a decimal length and 2-digit bytes)."""
    for raw in head.splitlines()[:4000]:
        line = raw.strip()
        if line.startswith("# EVEMU"):
            return True
        if line.startswith(("B:", "A:")):
            return True
        if line.startswith("E:"):
            toks = line[2:].split("#", 1)[0].split()
            return len(toks) == 4 and all(len(t) == 4 and _is_hex(t) for t in toks[1:3])
    return False


def _is_hex(t: str) -> bool:
    return bool(t) and len(t) <= 16 and all(c in "0123456789abcdefABCDEF" for c in t)


class BadLine(ValueError):
    """A malformed line; the caller adds the file and line number."""


def _hex(tok: str, what: str) -> int:
    if not _is_hex(tok):
        raise BadLine(f"{what}: {tok!r} is not a hex number")
    return int(tok, 16)


def _dec(tok: str, what: str) -> int:
    t = tok[1:] if tok[:1] in "+-" else tok
    if not t.isdigit() or len(t) > 20 or not t.isascii():
        raise BadLine(f"{what}: {tok!r} is not a decimal number")
    return int(tok, 10)


def parse_time(tok: str) -> int:
    """'SEC.USEC' -> integer nanoseconds (exact)."""
    sec, dot, frac = tok.partition(".")
    if not (sec.isascii() and sec.isdigit()) or (dot and not (frac.isascii() and frac.isdigit())):
        raise BadLine(f"bad timestamp {tok!r} (want SEC.USEC)")
    return int(sec) * 1_000_000_000 + int((frac + "000000000")[:9])


def _bits(data: Iterable[int], base: int) -> set[int]:
    out = set()
    for i, byte in enumerate(data):
        for b in range(8):
            if byte >> b & 1:
                out.add(base + i * 8 + b)
    return out


def parse_evemu(text: str, path: str | None = None, *, skip_bad: bool = False) -> EvdevRecording:
    """Parse an evemu file. A malformed line raises `LogFormatError` naming it (with
    `skip_bad`: collected in `skipped`); a last line cut off says so."""
    name = ""
    ids = (0, 0, 0, 0)
    codes: dict[int, set[int]] = {}
    filled: dict[int, int] = {}  # bytes of B: data seen per type (B: lines append)
    props: set[int] = set()
    props_len = 0
    absinfo: dict[int, AbsInfo] = {}
    events: list[RecordedEvent] = []
    comments: list[str] = []
    skipped: list[tuple[int, str]] = []
    lines = text.splitlines()
    cut = bool(text) and not text.endswith("\n")
    seen_any = False
    for line_no, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        try:
            if line.startswith("#"):
                comments.append(line[1:].strip())
                continue
            tag, sep, rest = line.partition(":")
            if not sep or len(tag) != 1:
                raise BadLine(f"not an evemu line: {raw[:60]!r}")
            if tag == "N":
                name = rest.strip()  # '#' may be part of a name
                seen_any = True
                continue
            toks = rest.split("#", 1)[0].split()
            if tag == "E":
                if len(toks) != 4:
                    raise BadLine("E: needs '<sec>.<usec> <type> <code> <value>'")
                t_ns = parse_time(toks[0])
                ev_type = _hex(toks[1], "event type")
                code = _hex(toks[2], "event code")
                value = _dec(toks[3], "event value")
                if ev_type >= C.EV_CNT or code >= C.KEY_CNT or not -(2**31) <= value < 2**31:
                    raise BadLine(f"E: type {ev_type:#x} code {code:#x} value {value} out of range")
                events.append(RecordedEvent(t_ns, ev_type, code, value, line_no))
            elif tag == "I":
                if len(toks) != 4:
                    raise BadLine("I: needs '<bus> <vendor> <product> <version>'")
                b, v, p, ver = (_hex(t, "I:") for t in toks)
                ids = (b, v, p, ver)
            elif tag in ("B", "P"):
                data_toks = toks[1:] if tag == "B" else toks
                if (tag == "B" and not toks) or not data_toks:
                    raise BadLine(f"{tag}: needs hex bytes")
                data = [_hex(t, f"{tag}:") for t in data_toks]
                if any(d > 0xFF for d in data):
                    raise BadLine(f"{tag}: bytes must be 00..ff")
                if tag == "P":
                    props |= _bits(data, props_len * 8)
                    props_len += len(data)
                else:
                    ev_type = _hex(toks[0], "B: type")
                    if ev_type >= C.EV_CNT:
                        raise BadLine(f"B: type {ev_type:#x} out of range")
                    base = filled.get(ev_type, 0)
                    filled[ev_type] = base + len(data)
                    if ev_type != 0:  # B: 00 is the type mask evemu writes as a constant
                        codes.setdefault(ev_type, set()).update(_bits(data, base * 8))
            elif tag == "A":
                if len(toks) not in (5, 6):
                    raise BadLine("A: needs '<code> <min> <max> <fuzz> <flat> [<resolution>]'")
                code = _hex(toks[0], "A: code")
                if code >= C.ABS_CNT:
                    raise BadLine(f"A: code {code:#x} out of range")
                nums = [_dec(t, "A:") for t in toks[1:]]
                absinfo[code] = AbsInfo(*nums)
                codes.setdefault(C.EV_ABS, set()).add(code)
            elif tag in ("L", "S"):
                pass
            else:
                raise BadLine(f"unknown evemu tag {tag!r}")
            seen_any = True
        except BadLine as e:
            why = str(e)
            if cut and line_no == len(lines):
                why = f"truncated last line ({why}); the recording was cut off"
            if not skip_bad:
                raise LogFormatError(why, path, line_no) from None
            skipped.append((line_no, why))
    if not seen_any:
        raise LogFormatError("no evemu content (no N:, I:, B:, A: or E: lines)", path)
    bus, vid, pid, version = ids
    caps = Capabilities(
        name,
        bus,
        vid,
        pid,
        version,
        codes={t: frozenset(c) for t, c in codes.items()},
        absinfo=absinfo,
        properties=frozenset(props),
    )
    return EvdevRecording(caps, events, comments=comments, skipped=skipped)


# ----- writing ------------------------------------------------------------------------


def format_header(caps: Capabilities, comments: Iterable[str] = ()) -> str:
    """The description evemu-record writes before the events (without its comment block)."""
    out = [f"# EVEMU {VERSION}"]
    out += [f"# {c}" for c in comments]
    out.append(f"N: {caps.name}")
    out.append(f"I: {caps.bus:04x} {caps.vid:04x} {caps.pid:04x} {caps.version:04x}")
    out.append(_mask_line("P: ", caps.properties, C.INPUT_PROP_CNT - 1))
    out.append("B: 00 0b 00 00 00 00 00 00 00")  # as evemu writes it, whatever the types
    for t in sorted(caps.codes):
        if t == C.EV_SYN or t not in TYPE_MAX:
            continue
        out.append(_mask_line(f"B: {t:02x} ", caps.codes[t], TYPE_MAX[t]))
    for code in sorted(caps.absinfo):
        a = caps.absinfo[code]
        out.append(f"A: {code:02x} {a.minimum} {a.maximum} {a.fuzz} {a.flat} {a.resolution}")
    return "\n".join(out) + "\n"


def _mask_line(prefix: str, bits: Iterable[int], max_code: int) -> str:
    n = (max_code + 1 + 7) // 8
    n = (n + 7) // 8 * 8  # whole lines of 8 bytes
    mask = bytearray(n)
    for b in bits:
        if 0 <= b < n * 8:
            mask[b // 8] |= 1 << (b % 8)
    return "\n".join(prefix + " ".join(f"{x:02x}" for x in mask[i : i + 8]) for i in range(0, n, 8))


def format_event(t_ns: int, ev_type: int, code: int, value: int) -> str:
    """One E: line as evemu writes it, with its comment (the event's names)."""
    sec, ns = divmod(max(0, t_ns), 1_000_000_000)
    if ev_type == C.EV_SYN:
        desc = f"------------ {C.code_name(ev_type, code)} ({value}) ----------"
    else:
        desc = f"{C.type_name(ev_type)} / {C.code_name(ev_type, code):<20} {value}"
    return f"E: {sec}.{ns // 1000:06d} {ev_type:04x} {code:04x} {value:04d}\t# {desc}\n"


__all__ = [
    "EvdevRecording",
    "RecordedEvent",
    "format_event",
    "format_header",
    "is_evemu",
    "parse_evemu",
]
