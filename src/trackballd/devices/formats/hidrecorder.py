"""The hid-recorder text format of the Linux HID tools (hid-tools, libinput bug reports).

Sans-I/O: `parse_hid_recording(text)` and `format_*` work on strings; callers
open files. Lines:

    # comment
    D: <n>                              device number (multi-device recordings)
    R: <len> <hex bytes>                report descriptor
    N: <name>
    P: <phys>
    I: <bus> <vid> <pid>                hex ids; bus 3 USB, 5 Bluetooth, 18 I2C
    E: <sec>.<usec> <len> <hex bytes>   one input report, report ID first if used

A recording may hold several devices (each starts with `D: n` or a new `R:`);
events after a `D: n` line belong to device n.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ...errors import LogFormatError


@dataclass(frozen=True, slots=True)
class HidEvent:
    t_ns: int
    data: bytes
    declared_len: int
    line: int


@dataclass(slots=True)
class HidRecordingDevice:
    number: int = 0
    name: str = ""
    phys: str = ""
    bus: int = 0
    vid: int = 0
    pid: int = 0
    descriptor: bytes = b""
    events: list[HidEvent] = field(default_factory=list)
    comments: list[str] = field(default_factory=list)
    descriptor_line: int = 0  # 1-based line of the R: line, 0 if none


@dataclass(slots=True)
class HidRecording:
    devices: list[HidRecordingDevice]
    skipped: list[tuple[int, str]] = field(default_factory=list)

    @property
    def device(self) -> HidRecordingDevice:
        return self.devices[0]


def _hex_bytes(tokens: list[str], line_no: int, path: str | None) -> bytes:
    try:
        return bytes(int(t, 16) for t in tokens)
    except ValueError:
        bad = next(t for t in tokens if not _is_hex_byte(t))
        raise LogFormatError(f"not a hex byte: {bad!r}", path, line_no) from None


def _is_hex_byte(t: str) -> bool:
    try:
        return 0 <= int(t, 16) <= 0xFF and len(t) <= 2
    except ValueError:
        return False


def parse_timestamp(token: str, line_no: int = 0, path: str | None = None) -> int:
    """'SEC.USEC' -> integer nanoseconds (exact: no float rounding)."""
    sec, dot, frac = token.partition(".")
    if not sec.isdigit() or (dot and not frac.isdigit()):
        raise LogFormatError(f"bad timestamp {token!r} (want SEC.USEC)", path, line_no)
    frac = (frac + "000000000")[:9]
    return int(sec) * 1_000_000_000 + int(frac)


def parse_hid_recording(
    text: str, path: str | None = None, *, skip_bad: bool = False
) -> HidRecording:
    """Parse a hid-recorder file. Malformed lines raise `LogFormatError` naming the line,
    or with `skip_bad` are collected in `skipped` and left out."""
    devices: dict[int, HidRecordingDevice] = {}
    order: list[int] = []
    current: HidRecordingDevice | None = None
    skipped: list[tuple[int, str]] = []

    def dev(n: int) -> HidRecordingDevice:
        if n not in devices:
            devices[n] = HidRecordingDevice(number=n)
            order.append(n)
        return devices[n]

    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        try:
            if line.startswith("#"):
                (current or dev(0)).comments.append(line[1:].strip())
                continue
            tag, sep, rest = line.partition(":")
            if not sep or len(tag) != 1:
                raise LogFormatError(f"not a hid-recorder line: {raw[:60]!r}", path, line_no)
            rest = rest.strip()
            if tag == "D":
                if not rest.isdigit():
                    raise LogFormatError(f"bad device number {rest!r}", path, line_no)
                current = dev(int(rest))
            elif tag == "R":
                toks = rest.split()
                if not toks or not toks[0].isdigit():
                    raise LogFormatError("R: needs '<len> <hex bytes>'", path, line_no)
                data = _hex_bytes(toks[1:], line_no, path)
                if len(data) != int(toks[0]):
                    raise LogFormatError(
                        f"R: declares {toks[0]} bytes but has {len(data)}", path, line_no
                    )
                if current is None:
                    current = dev(0)
                elif current.descriptor:
                    # A second descriptor without D: starts the next device.
                    current = dev(max(order) + 1)
                current.descriptor = data
                current.descriptor_line = line_no
            elif tag == "N":
                (current or dev(0)).name = rest
            elif tag == "P":
                (current or dev(0)).phys = rest
            elif tag == "I":
                toks = rest.split()
                if len(toks) != 3:
                    raise LogFormatError("I: needs '<bus> <vid> <pid>'", path, line_no)
                try:
                    d = current or dev(0)
                    d.bus, d.vid, d.pid = (int(t, 16) for t in toks)
                except ValueError:
                    raise LogFormatError(
                        f"I: ids must be hex, got {rest!r}", path, line_no
                    ) from None
            elif tag == "E":
                toks = rest.split()
                if len(toks) < 2 or not toks[1].isdigit():
                    raise LogFormatError("E: needs '<sec.usec> <len> <hex bytes>'", path, line_no)
                t_ns = parse_timestamp(toks[0], line_no, path)
                data = _hex_bytes(toks[2:], line_no, path)
                (current or dev(0)).events.append(
                    HidEvent(t_ns=t_ns, data=data, declared_len=int(toks[1]), line=line_no)
                )
            else:
                # Unknown tags (hid-recorder adds some over time) are not an error.
                continue
        except LogFormatError as e:
            if not skip_bad:
                raise
            skipped.append((line_no, str(e)))
    if not order:
        raise LogFormatError("no hid-recorder content (no R:, N:, I: or E: lines)", path)
    return HidRecording(devices=[devices[n] for n in order], skipped=skipped)


def format_header(
    descriptor: bytes, name: str, bus: int, vid: int, pid: int, phys: str = ""
) -> str:
    lines = [
        f"R: {len(descriptor)} " + " ".join(f"{b:02x}" for b in descriptor),
        f"N: {name}",
    ]
    if phys:
        lines.append(f"P: {phys}")
    lines.append(f"I: {bus:x} {vid:04x} {pid:04x}")
    return "\n".join(lines) + "\n"


def format_event(t_ns: int, data: bytes) -> str:
    """One `E:` line; time relative to the recording's start, microsecond resolution."""
    sec, ns = divmod(max(0, t_ns), 1_000_000_000)
    return f"E: {sec:06d}.{ns // 1000:06d} {len(data)} " + " ".join(f"{b:02x}" for b in data) + "\n"
