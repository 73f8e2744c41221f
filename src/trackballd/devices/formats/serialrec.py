"""serialrec: a text format for the raw bytes of a serial mouse, the analogue of hid-recorder.

Sans-I/O: `parse_serial_recording(text)` and the `format_*` functions work on
strings; callers open files. docs/recording.md documents it. Lines:

    F: trackballd-serialrec 1           format and version (the first line that is not a comment)
    # comment                           anywhere
    N: <name>                           what the device called itself (optional)
    U: <url>                            the device URL it was read from (optional)
    P: <protocol>                       microsoft, logitech, intellimouse, mousesystems, sun, text
    L: <baud> <bits> <parity> <stop>    line settings, e.g. `L: 1200 7 N 1`
    O: <key>=<value> ...                decoder options (mask7=1 resync_ms=100 ...; optional)
    S: <sec>.<usec> <len> <hex bytes>   one chunk as read from the port, time from the first chunk

Bytes are as the port delivered them (before any 7-bit masking), in the
chunks one `read()` returned, so a replay feeds the decoder exactly what the
live run did, at the same times (to the microsecond).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ...errors import LogFormatError
from .hidrecorder import parse_timestamp

FORMAT = "trackballd-serialrec"
VERSION = 1
SUPPORTED_VERSIONS = (1,)
PARITIES = ("N", "E", "O", "M", "S")


@dataclass(frozen=True, slots=True)
class SerialLine:
    baudrate: int = 1200
    bytesize: int = 7
    parity: str = "N"  # N, E, O, M, S (pyserial's PARITY_* letters)
    stopbits: float = 1


@dataclass(frozen=True, slots=True)
class SerialChunk:
    t_ns: int
    data: bytes
    line: int  # 1-based line in the file


@dataclass(slots=True)
class SerialRecording:
    protocol: str = ""
    line_settings: SerialLine = field(default_factory=SerialLine)
    url: str = ""
    name: str = ""
    options: dict[str, str] = field(default_factory=dict)
    chunks: list[SerialChunk] = field(default_factory=list)
    comments: list[str] = field(default_factory=list)
    version: int = VERSION
    skipped: list[tuple[int, str]] = field(default_factory=list)


def is_serial_recording(text_start: str) -> bool:
    """True when the first non-comment line is this format's `F:` line."""
    for raw in text_start.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        return line.startswith("F:") and line[2:].split()[:1] == [FORMAT]
    return False


def _hex(tokens: list[str], line_no: int, path: str | None) -> bytes:
    for t in tokens:
        if len(t) > 2 or not all(c in "0123456789abcdefABCDEF" for c in t):
            raise LogFormatError(f"not a hex byte: {t!r}", path, line_no)
    return bytes(int(t, 16) for t in tokens)


def _parse_line_settings(rest: str, line_no: int, path: str | None) -> SerialLine:
    toks = rest.split()
    if len(toks) != 4:
        raise LogFormatError("L: needs '<baud> <bits> <parity> <stopbits>'", path, line_no)
    baud, bits, parity, stop = toks
    if not baud.isdigit() or bits not in ("5", "6", "7", "8"):
        raise LogFormatError(f"L: bad baud rate or data bits in {rest!r}", path, line_no)
    if parity.upper() not in PARITIES:
        raise LogFormatError(f"L: parity must be one of {', '.join(PARITIES)}", path, line_no)
    if stop not in ("1", "1.5", "2"):
        raise LogFormatError(f"L: stop bits must be 1, 1.5 or 2, got {stop!r}", path, line_no)
    return SerialLine(
        int(baud), int(bits), parity.upper(), float(stop) if stop == "1.5" else int(stop)
    )


def parse_serial_recording(
    text: str, path: str | None = None, *, skip_bad: bool = False
) -> SerialRecording:
    """Parse a serialrec file. Malformed lines raise `LogFormatError` naming the line, or
    with `skip_bad` are collected in `skipped` and left out. A missing or unknown
    `F:` line and a missing `P:` line are errors either way."""
    rec = SerialRecording()
    seen_format = False
    lines = text.split("\n")
    last = len(lines)
    if lines and lines[-1] == "":
        lines.pop()
        last = 0  # the file ends with a newline: no line is cut off
    for line_no, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            rec.comments.append(line[1:].strip())
            continue
        try:
            tag, sep, rest = line.partition(":")
            rest = rest.strip()
            if not sep or len(tag) != 1:
                raise LogFormatError(f"not a serialrec line: {raw[:60]!r}", path, line_no)
            if not seen_format:
                if tag != "F" or rest.split()[:1] != [FORMAT]:
                    raise LogFormatError(
                        f"not a serial recording (the first line must be 'F: {FORMAT} {VERSION}')",
                        path,
                        line_no,
                    )
                toks = rest.split()
                if (
                    len(toks) != 2
                    or not toks[1].isdigit()
                    or int(toks[1]) not in SUPPORTED_VERSIONS
                ):
                    raise LogFormatError(
                        f"unsupported serialrec version {' '.join(toks[1:])!r}; this trackballd "
                        f"reads version(s) {', '.join(map(str, SUPPORTED_VERSIONS))}",
                        path,
                        line_no,
                    )
                rec.version = int(toks[1])
                seen_format = True
            elif tag == "S":
                toks = rest.split()
                if len(toks) < 2 or not toks[1].isdigit():
                    raise LogFormatError("S: needs '<sec.usec> <len> <hex bytes>'", path, line_no)
                t_ns = parse_timestamp(toks[0], line_no, path)
                data = _hex(toks[2:], line_no, path)
                if len(data) != int(toks[1]):
                    why = f"S: declares {toks[1]} bytes but has {len(data)}"
                    if line_no == last:
                        why = f"truncated last line ({why}); the recording was cut off"
                    raise LogFormatError(why, path, line_no)
                rec.chunks.append(SerialChunk(t_ns, data, line_no))
            elif tag == "P":
                rec.protocol = rest
            elif tag == "L":
                rec.line_settings = _parse_line_settings(rest, line_no, path)
            elif tag == "U":
                rec.url = rest
            elif tag == "N":
                rec.name = rest
            elif tag == "O":
                for tok in rest.split():
                    k, eq, v = tok.partition("=")
                    if not eq or not k:
                        raise LogFormatError(f"O: want key=value, got {tok!r}", path, line_no)
                    rec.options[k] = v
            elif tag == "F":
                raise LogFormatError("a second F: line", path, line_no)
            # Other tags are reserved for later versions: not an error.
        except LogFormatError as e:
            if not seen_format or not skip_bad:
                raise
            rec.skipped.append((line_no, str(e)))
    if not seen_format:
        raise LogFormatError(f"empty serial recording (no 'F: {FORMAT}' line)", path)
    if not rec.protocol:
        raise LogFormatError(
            "no 'P: <protocol>' line: the recording does not say its protocol", path
        )
    return rec


def format_header(
    protocol: str,
    line: SerialLine,
    *,
    url: str = "",
    name: str = "",
    options: dict[str, object] | None = None,
    comments: tuple[str, ...] = (),
) -> str:
    out = [f"F: {FORMAT} {VERSION}"]
    out += [f"# {c}" for c in comments]
    if name:
        out.append(f"N: {name}")
    if url:
        out.append(f"U: {url}")
    out.append(f"P: {protocol}")
    stop = f"{line.stopbits:g}"
    out.append(f"L: {line.baudrate} {line.bytesize} {line.parity.upper()[:1]} {stop}")
    if options:
        out.append("O: " + " ".join(f"{k}={_opt(v)}" for k, v in sorted(options.items())))
    return "\n".join(out) + "\n"


def _opt(v: object) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    s = str(v)
    if not s or any(c.isspace() for c in s) or "=" in s:
        raise ValueError(f"decoder option value {s!r} cannot be written on an O: line")
    return s


def format_chunk(t_ns: int, data: bytes) -> str:
    """One `S:` line; `t_ns` relative to the recording's start, microsecond resolution."""
    sec, ns = divmod(max(0, t_ns), 1_000_000_000)
    return f"S: {sec:06d}.{ns // 1000:06d} {len(data)} " + " ".join(f"{b:02x}" for b in data) + "\n"
