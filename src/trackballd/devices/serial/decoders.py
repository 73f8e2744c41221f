"""Sans-I/O decoders for classic serial mouse / trackball protocols and a DIY text protocol.

Bytes in, `RelativeMotion` out; no ports, threads or clocks inside. The
caller passes the arrival time of each chunk (`t_ns`), which also drives the
silence resync (a partial packet older than `resync_ms` is dropped, as Linux
sermouse does after 100 ms).

Every decoder, whatever the wire says, emits the HID convention: +x right,
+y toward the user (down the screen), buttons bit 0 = left, bit 1 = right,
bit 2 = middle, bit 3 = fourth; wheel +1 = one notch away from the user
(scroll up), as HID and evdev count it. Bytes that fit no packet are counted
in `dropped` and never raise. The layouts, sync rules and the choices made
where sources disagree are in docs/serial.md.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any, Protocol

from ...errors import DeviceError
from ..readings import RelativeMotion

LEFT, RIGHT, MIDDLE, FOURTH = 1, 2, 4, 8

PROTOCOLS: tuple[str, ...] = (
    "microsoft",
    "logitech",
    "intellimouse",
    "mousesystems",
    "sun",
    "text",
)

SEVEN_BIT: frozenset[str] = frozenset({"microsoft", "logitech", "intellimouse"})
"""Protocols whose mice send 7 data bits; read at 8 bits, bit 7 is noise (a 2nd stop bit)."""


class Decoder(Protocol):
    protocol: str
    device_id: str
    dropped: int
    """Bytes discarded because they fit no packet (garbage, torn packets, bad lines)."""
    packets: int
    """Complete packets (or lines) decoded."""

    def feed(self, data: bytes, t_ns: int = 0) -> list[RelativeMotion]: ...

    def reset(self) -> None: ...


def _int8(v: int) -> int:
    return v - 256 if v & 0x80 else v


class _Base:
    protocol = ""

    def __init__(self, *, device_id: str = "", resync_ms: float = 100.0, mask7: bool = True):
        self.device_id = device_id
        self.resync_ns = int(resync_ms * 1_000_000)
        self.mask7 = mask7
        self.dropped = 0
        self.packets = 0
        self.seq = 0
        self._last_t: int | None = None

    # subclasses
    def _pending(self) -> int:
        """Bytes of an incomplete packet held right now."""
        return 0

    def _drop_partial(self) -> None:
        """Forget the incomplete packet (its bytes are counted by the caller)."""

    def _byte(self, b: int, t_ns: int, out: list[RelativeMotion]) -> None:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget any partial packet (e.g. after a reopen); counters and seq continue."""
        self.dropped += self._pending()
        self._drop_partial()
        self._last_t = None

    def feed(self, data: bytes, t_ns: int = 0) -> list[RelativeMotion]:
        out: list[RelativeMotion] = []
        if not data:
            return out
        self._resync(t_ns)
        for b in data:
            self._byte(b, t_ns, out)
        return out

    def _resync(self, t_ns: int) -> None:
        if (
            self.resync_ns > 0
            and self._last_t is not None
            and t_ns - self._last_t > self.resync_ns
            and self._pending()
        ):
            # A packet torn by silence: its tail is gone, the next byte starts afresh.
            self.dropped += self._pending()
            self._drop_partial()
        self._last_t = t_ns

    def _emit(
        self,
        out: list[RelativeMotion],
        t_ns: int,
        dx: int = 0,
        dy: int = 0,
        buttons: int = 0,
        wheel: int = 0,
        hwheel: int = 0,
    ) -> None:
        self.seq += 1
        out.append(
            RelativeMotion(
                dx, dy, wheel, hwheel, buttons, t_ns=t_ns, seq=self.seq, device_id=self.device_id
            )
        )


class MicrosoftDecoder(_Base):
    """Microsoft 2-button, Logitech M+ (optional 4th byte) and IntelliMouse (4 bytes).

    Sync: a byte with bit 6 set starts a packet; data bytes have bit 6 clear.
    Logitech's 4th byte (bit 6 clear right after a complete packet) is handled
    without waiting for it: the 3-byte packet is emitted at once with the
    middle/4th state last reported, and a 4th byte that changes that state
    emits a zero-motion reading with the new buttons. So a packet never waits
    for a byte that may not come, at the cost of a middle press landing one
    reading after the motion it was sent with.
    """

    def __init__(
        self,
        protocol: str = "microsoft",
        *,
        device_id: str = "",
        resync_ms: float = 100.0,
        mask7: bool = True,
        mshack: bool = False,
        hwheel: bool = False,
    ) -> None:
        super().__init__(device_id=device_id, resync_ms=resync_ms, mask7=mask7)
        self.protocol = protocol
        self.mshack = mshack and protocol == "microsoft"
        self.hwheel = hwheel and protocol == "intellimouse"
        self._len = 4 if protocol == "intellimouse" else 3
        self._buf: list[int] = []
        self._fourth_ok = False  # a Logitech 4th byte may follow now
        self._ext = 0  # middle / fourth as last reported by a 4th byte (or the MS hack)
        self._buttons = 0  # last emitted button state
        self._prev_header: int | None = None

    def _pending(self) -> int:
        return len(self._buf)

    def _drop_partial(self) -> None:
        self._buf.clear()
        self._fourth_ok = False

    def _byte(self, b: int, t_ns: int, out: list[RelativeMotion]) -> None:
        if b & 0x80:
            if not self.mask7:
                # Strict mode: a set bit 7 means the line settings are wrong; the packet is torn.
                self.dropped += 1 + len(self._buf)
                self._drop_partial()
                return
            b &= 0x7F
        if b & 0x40:
            if self._buf:
                self.dropped += len(self._buf)
            self._buf = [b]
            self._fourth_ok = False
            return
        if not self._buf:
            if self._fourth_ok:
                self._fourth_ok = False
                self._logitech_fourth(b, t_ns, out)
            else:
                self.dropped += 1
            return
        self._buf.append(b)
        if len(self._buf) == self._len:
            self._packet(t_ns, out)
            self._buf = []
            self._fourth_ok = self.protocol == "logitech"

    def _packet(self, t_ns: int, out: list[RelativeMotion]) -> None:
        b0, b1, b2 = self._buf[0], self._buf[1], self._buf[2]
        self.packets += 1
        dx = _int8(((b0 & 0x03) << 6) | (b1 & 0x3F))
        dy = _int8(((b0 & 0x0C) << 4) | (b2 & 0x3F))
        lr = (LEFT if b0 & 0x20 else 0) | (RIGHT if b0 & 0x10 else 0)
        wheel = hwheel = 0
        if self.protocol == "intellimouse":
            b3 = self._buf[3]
            self._ext = (MIDDLE if b3 & 0x10 else 0) | (FOURTH if b3 & 0x20 else 0)
            nib = b3 & 0x0F
            raw = nib - 16 if nib & 0x08 else nib  # +1 = toward the user on the wire
            if self.hwheel and raw in (2, -2):
                hwheel = -raw // 2  # gpm's horizontal reading of 0x0E / 0x02
            else:
                wheel = -raw  # HID: +1 = away from the user
        elif self.mshack:
            # A repeated header with no motion is how 3-button mice in MS mode say "middle".
            if dx == 0 and dy == 0 and self._prev_header is not None and self._prev_header == b0:
                self._ext ^= MIDDLE
            self._prev_header = b0
        buttons = lr | self._ext
        self._buttons = buttons
        self._emit(out, t_ns, dx, dy, buttons, wheel, hwheel)

    def _logitech_fourth(self, b: int, t_ns: int, out: list[RelativeMotion]) -> None:
        if (b >> 2) & 3:
            return  # a wireless-extension byte: valid, but not ours to decode
        ext = (MIDDLE if b & 0x20 else 0) | (FOURTH if b & 0x10 else 0)
        self._ext = ext
        buttons = (self._buttons & (LEFT | RIGHT)) | ext
        if buttons != self._buttons:
            self._buttons = buttons
            self._emit(out, t_ns, 0, 0, buttons)


class MouseSystemsDecoder(_Base):
    """Mouse Systems 5-byte (two deltas per packet) and Sun 3-byte (one delta).

    Sync: header `(b & 0xF8) == 0x80`, buttons active low, +y up on the wire.
    Out of sync (at start or after a bad header) a candidate packet whose
    data bytes also look like headers is rejected (X.org's MPF_SAFE rule), so
    a -128 data byte cannot fake a sync; in sync only the header is checked.
    `deltas="split"` (default) emits the first delta as soon as bytes 0-2
    are in (lower latency, what Linux does) and the second, if non-zero, at
    byte 4; `"sum"` emits one reading per packet with both summed.
    """

    def __init__(
        self,
        protocol: str = "mousesystems",
        *,
        device_id: str = "",
        resync_ms: float = 100.0,
        deltas: str = "split",
        packet_bytes: int | None = None,
    ) -> None:
        super().__init__(device_id=device_id, resync_ms=resync_ms, mask7=False)
        self.protocol = protocol
        if deltas not in ("split", "sum"):
            raise DeviceError(f"deltas={deltas!r}: use 'split' or 'sum'")
        self.deltas = deltas
        n = packet_bytes if packet_bytes is not None else (3 if protocol == "sun" else 5)
        if n not in (3, 5):
            raise DeviceError(f"packet_bytes={n}: use 3 (gpm's Sun framing) or 5 (Linux's)")
        self._len = n
        self._buf: list[int] = []
        self._in_sync = False
        self._half_sent = False

    @staticmethod
    def _is_header(b: int) -> bool:
        return (b & 0xF8) == 0x80

    def _pending(self) -> int:
        return len(self._buf)

    def _drop_partial(self) -> None:
        self._buf.clear()
        self._in_sync = False
        self._half_sent = False

    def _buttons(self, b0: int) -> int:
        return (
            (0 if b0 & 0x04 else LEFT) | (0 if b0 & 0x01 else RIGHT) | (0 if b0 & 0x02 else MIDDLE)
        )

    def _byte(self, b: int, t_ns: int, out: list[RelativeMotion]) -> None:
        if not self._buf:
            if self._is_header(b):
                self._buf.append(b)
            else:
                self.dropped += 1
                self._in_sync = False
            return
        self._buf.append(b)
        if self._in_sync:
            if self.deltas == "split" and self._len == 5 and len(self._buf) == 3:
                b0, x1, y1 = self._buf
                self._emit(out, t_ns, _int8(x1), -_int8(y1), self._buttons(b0))
                self._half_sent = True
            if len(self._buf) == self._len:
                self._complete(t_ns, out)
            return
        if len(self._buf) < self._len:
            return
        if any(self._is_header(x) for x in self._buf[1:]):
            # Could be a -128 data byte, or we started inside a packet: slide to the next
            # header-looking byte and try again from there.
            rest = self._buf[1:]
            self._buf = []
            self.dropped += 1
            for i, x in enumerate(rest):
                if self._is_header(x):
                    self.dropped += i
                    self._buf = []
                    for y in rest[i:]:
                        self._byte(y, t_ns, out)
                    return
            self.dropped += len(rest)
            return
        self._in_sync = True
        self._complete(t_ns, out)

    def _complete(self, t_ns: int, out: list[RelativeMotion]) -> None:
        buf = self._buf
        self._buf = []
        self.packets += 1
        buttons = self._buttons(buf[0])
        x1, y1 = _int8(buf[1]), _int8(buf[2])
        if self._len == 3:
            self._emit(out, t_ns, x1, -y1, buttons)
        else:
            x2, y2 = _int8(buf[3]), _int8(buf[4])
            if self.deltas == "sum":
                self._emit(out, t_ns, x1 + x2, -(y1 + y2), buttons)
            else:
                if not self._half_sent:
                    self._emit(out, t_ns, x1, -y1, buttons)
                if x2 or y2:
                    self._emit(out, t_ns, x2, -y2, buttons)
        self._half_sent = False


_MASK7 = bytes(b & 0x7F for b in range(256))
# A text line of 2-5 fields as `TextDecoder._parse` reads them after `strip` and `split`
# (a sign, 1-6 ASCII digits; runs of whitespace and commas between and around them);
# anything else, and any value out of range, goes the long way, which says what is wrong.
_SEP = rb"[ \t\n\r\x0b\x0c,]"
_FIELD = rb"([+-]?[0-9]{1,6})"
_GOOD_LINE = re.compile(
    _SEP + b"*" + _FIELD
    + b"(?:" + _SEP + b"+" + _FIELD
    + b"(?:" + _SEP + b"+" + _FIELD
    + b"(?:" + _SEP + b"+" + _FIELD
    + b"(?:" + _SEP + b"+" + _FIELD + b")?)?)?)" + _SEP + b"*"
).fullmatch  # fmt: skip


class TextDecoder(_Base):
    """The `text` line protocol for DIY trackballs (docs/serial.md#text).

    One ASCII line per report: `dx dy [buttons [wheel [hwheel]]]`, decimal
    integers separated by spaces, tabs or commas, ended by LF (CR ignored).
    Blank lines and lines starting with `#` are skipped (boot banners, debug
    prints). A malformed or out-of-range line is dropped and counted.
    """

    protocol = "text"

    def __init__(
        self,
        protocol: str = "text",
        *,
        device_id: str = "",
        resync_ms: float = 0.0,
        mask7: bool = False,
        max_line: int = 128,
    ) -> None:
        super().__init__(device_id=device_id, resync_ms=resync_ms, mask7=mask7)
        self.max_line = max_line
        self.bad_lines = 0
        self.comments = 0
        self._line = bytearray()
        self._overflow = False

    def _pending(self) -> int:
        return len(self._line)

    def _drop_partial(self) -> None:
        self._line.clear()
        self._overflow = False

    def feed(self, data: bytes, t_ns: int = 0) -> list[RelativeMotion]:
        """`_byte` for each byte, a line at a time: a trackball sending this at 8 kHz
        sends ~100 k bytes a second, and a Python call a byte cost more than the rest of
        a reading's way to the client. Same readings, same counts."""
        out: list[RelativeMotion] = []
        if not data:
            return out
        self._resync(t_ns)
        if self.mask7:
            data = data.translate(_MASK7)
        *ended, tail = data.split(b"\n")
        line, max_line = self._line, self.max_line
        for seg in ended:
            if self._overflow:  # the rest of a line already too long, and its LF
                self._overflow = False
                self.dropped += len(seg) + 1
                self.bad_lines += 1
            elif len(line) + len(seg) > max_line:
                self.dropped += len(line) + len(seg) + 1
                self.bad_lines += 1
                line.clear()
            elif line:
                line += seg
                whole = bytes(line)
                line.clear()
                self._line_done(whole, t_ns, out)
            else:
                self._line_done(seg, t_ns, out)
        if tail:
            if self._overflow:
                self.dropped += len(tail)
            elif len(line) + len(tail) > max_line:
                self.dropped += len(line) + len(tail)
                line.clear()
                self._overflow = True
            else:
                line += tail
        return out

    def _byte(self, b: int, t_ns: int, out: list[RelativeMotion]) -> None:
        """One byte: the reference `feed` keeps to (tests/devices/serial)."""
        if self.mask7:
            b &= 0x7F
        if b == 0x0A:
            line = bytes(self._line)
            self._line.clear()
            if self._overflow:
                self._overflow = False
                self.dropped += 1
                self.bad_lines += 1
                return
            self._line_done(line, t_ns, out)
            return
        if self._overflow:
            self.dropped += 1
            return
        self._line.append(b)
        if len(self._line) > self.max_line:
            # A line this long is not ours (wrong baud rate, binary noise): skip to the next LF.
            self.dropped += len(self._line)
            self._line.clear()
            self._overflow = True

    _LIMITS = ((-32768, 32767), (-32768, 32767), (0, 255), (-127, 127), (-127, 127))

    def _line_done(self, line: bytes, t_ns: int, out: list[RelativeMotion]) -> None:
        m = _GOOD_LINE(line)
        if m is not None:  # the usual line, in one match: the same fields `_parse` finds
            dx, dy, buttons, wheel, hwheel = m.groups(b"0")
            v = int(dx), int(dy), int(buttons), int(wheel), int(hwheel)
            if (
                -32768 <= v[0] <= 32767
                and -32768 <= v[1] <= 32767
                and 0 <= v[2] <= 255
                and -127 <= v[3] <= 127
                and -127 <= v[4] <= 127
            ):
                self.packets += 1
                self.seq += 1
                out.append(
                    RelativeMotion(
                        v[0], v[1], v[3], v[4], v[2], t_ns=t_ns, seq=self.seq,
                        device_id=self.device_id,
                    )
                )  # fmt: skip
                return
        self._line_parsed(line, t_ns, out)

    def _line_parsed(self, line: bytes, t_ns: int, out: list[RelativeMotion]) -> None:
        """Any line, field by field: what `_GOOD_LINE` shortcuts, and everything else."""
        s = line.rstrip(b"\r").strip()
        if not s:
            return
        if s.startswith(b"#"):
            self.comments += 1
            return
        fields = s.replace(b",", b" ").split()
        vals = self._parse(fields)
        if vals is None:
            self.dropped += len(line) + 1
            self.bad_lines += 1
            return
        vals += [0] * (5 - len(vals))
        self.packets += 1
        dx, dy, buttons, wheel, hwheel = vals
        self._emit(out, t_ns, dx, dy, buttons, wheel, hwheel)

    def _parse(self, fields: list[bytes]) -> list[int] | None:
        if not 2 <= len(fields) <= 5:
            return None
        vals: list[int] = []
        for f, (lo, hi) in zip(fields, self._LIMITS, strict=False):
            body = f[1:] if f[:1] in (b"+", b"-") else f
            if not body or not body.isdigit() or len(body) > 6:
                return None
            v = int(f)
            if not lo <= v <= hi:
                return None
            vals.append(v)
        return vals


_FACTORIES: dict[str, tuple[Callable[..., Decoder], frozenset[str]]] = {
    "microsoft": (MicrosoftDecoder, frozenset({"resync_ms", "mask7", "mshack"})),
    "logitech": (MicrosoftDecoder, frozenset({"resync_ms", "mask7"})),
    "intellimouse": (MicrosoftDecoder, frozenset({"resync_ms", "mask7", "hwheel"})),
    # No mask7 for the 8-bit protocols: their header has bit 7 set.
    "mousesystems": (MouseSystemsDecoder, frozenset({"resync_ms", "deltas"})),
    "sun": (MouseSystemsDecoder, frozenset({"resync_ms", "deltas", "packet_bytes"})),
    "text": (TextDecoder, frozenset({"resync_ms", "mask7", "max_line"})),
}


def decoder_options(protocol: str) -> frozenset[str]:
    """The keyword options `decoder_for(protocol, ...)` accepts (besides device_id)."""
    if protocol not in _FACTORIES:
        raise DeviceError(
            f"unknown serial protocol {protocol!r}; use one of {', '.join(PROTOCOLS)}"
        )
    return _FACTORIES[protocol][1]


def decoder_for(protocol: str, *, device_id: str = "", **options: Any) -> Decoder:
    """A fresh decoder for `protocol`. Unknown protocols or options raise `DeviceError`."""
    known = decoder_options(protocol)
    bad = sorted(set(options) - known)
    if bad:
        raise DeviceError(
            f"protocol {protocol!r} has no option {', '.join(bad)}; "
            f"known: {', '.join(sorted(known)) or 'none'}"
        )
    factory = _FACTORIES[protocol][0]
    return factory(protocol, device_id=device_id, **options)
