"""Serial trackballs over pyserial's `serial_for_url`: local ports, RFC 2217 and raw sockets.

    serial:///dev/ttyUSB0?protocol=auto
    serial+socket://127.0.0.1:7000?protocol=microsoft
    serial+rfc2217://host:2217?protocol=logitech&baud=1200

A `SerialDevice` holds the port open with DTR and RTS asserted (the mouse is
powered from them), sets the line for its protocol, feeds what arrives to a
sans-I/O decoder and stamps each chunk with the clock. `protocol=auto`
toggles RTS and reads the mouse's identification first (`detect.py`).
pyserial's `SerialException` while reading means the device went away:
`DeviceLost`, which `ReconnectingSource` turns into `lost` / reopen /
`connected`. URL syntax and options: docs/serial.md.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import termios
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import serial

from ...errors import DeviceError, DeviceLost
from ..base import Clock, SystemClock
from ..readings import DeviceInfo, Reading
from ..urls import DeviceURL, url_flag
from .decoders import PROTOCOLS, Decoder, decoder_for, decoder_options
from .detect import (
    FALLBACK_PROTOCOL,
    PNP_BEGIN_ID_WAIT_S,
    PNP_CHAR_WAIT_S,
    Identification,
    begin_id_seen,
    guess_protocol,
    identification_complete,
    parse_identification,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class LineSettings:
    baudrate: int
    bytesize: int
    parity: str  # serial.PARITY_*
    stopbits: float


LINE_SETTINGS: dict[str, LineSettings] = {
    "microsoft": LineSettings(1200, 7, serial.PARITY_NONE, 1),
    "logitech": LineSettings(1200, 7, serial.PARITY_NONE, 1),
    "intellimouse": LineSettings(1200, 7, serial.PARITY_NONE, 1),
    # inputattach and CuteMouse say 8N1, gpm and X.org open 8N2. A receiver needs only
    # one stop bit, so 1 reads mice that send either; `stopbits=2` is there for gpm parity.
    "mousesystems": LineSettings(1200, 8, serial.PARITY_NONE, 1),
    "sun": LineSettings(1200, 8, serial.PARITY_NONE, 1),
    "text": LineSettings(115200, 8, serial.PARITY_NONE, 1),
}

DETECT_SETTINGS = LineSettings(1200, 7, serial.PARITY_NONE, 1)

_DECODER_OPTIONS = frozenset().union(*(decoder_options(p) for p in PROTOCOLS))
TRANSPORT_OPTIONS = frozenset(
    {"protocol", "baud", "bits", "stopbits", "parity", "dtr", "rts", "detect_ms", "fallback"}
)
KNOWN_OPTIONS = TRANSPORT_OPTIONS | _DECODER_OPTIONS

_PORT_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError, termios.error)
"""What pyserial lets through when a port misbehaves: its own, the OS's and termios'."""

UNDECODED_WARN_NS = 1_000_000_000
UNDECODED_SAMPLE = 512  # bytes kept to guess the protocol from

_PARITY = {"n": serial.PARITY_NONE, "e": serial.PARITY_EVEN, "o": serial.PARITY_ODD}


class SerialDevice:
    """One serial pointing device. Open, read and close from one thread."""

    def __init__(
        self,
        port: str,
        *,
        device_id: str,
        protocol: str = "auto",
        line: LineSettings | None = None,
        dtr: bool = True,
        rts: bool = True,
        detect_ms: float = 200.0,
        fallback: str = FALLBACK_PROTOCOL,
        decoder_opts: dict[str, object] | None = None,
        clock: Clock | None = None,
        url: str = "",
        serial_factory: Callable[..., Any] = serial.serial_for_url,
    ) -> None:
        if protocol != "auto" and protocol not in PROTOCOLS:
            raise DeviceError(
                f"unknown serial protocol {protocol!r}; use auto or one of {', '.join(PROTOCOLS)}"
            )
        if fallback not in PROTOCOLS:
            raise DeviceError(f"fallback={fallback!r}: use one of {', '.join(PROTOCOLS)}")
        self.port = port
        self.device_id = device_id
        self.requested_protocol = protocol
        self.protocol: str | None = None if protocol == "auto" else protocol
        self._line_override = line
        self.dtr = dtr
        self.rts = rts
        self.detect_s = detect_ms / 1000.0
        self.fallback = fallback
        self.decoder_opts = dict(decoder_opts or {})
        if self.protocol is not None:
            decoder_for(self.protocol, **self._opts_for(self.protocol))  # validate early
        self.clock: Clock = clock or SystemClock()
        self.url = url
        self._factory = serial_factory
        self._ser: Any = None
        self._decoder: Decoder | None = None
        self._timeout: float | None = None
        self._reported_drops = 0
        self.identification: Identification | None = None
        self.forced_8bit = False  # the port refused 7 data bits
        self._pending: list[Reading] = []  # decoded from bytes that came with the ID
        # protocol=auto fell back to an assumption: bytes that decode to nothing are
        # watched, and one warning names the likely protocol (see _watch_undecoded).
        self._assumed = False
        self._undecoded = bytearray()
        self._undecoded_since: int | None = None
        self._warned_undecoded = False
        # Raw tap for recording (serialrec files): called with (t_ns, bytes) per chunk read.
        self.raw_sink: Callable[[int, bytes], None] | None = None
        self.line: LineSettings | None = None  # the line settings in use once open
        self._info = DeviceInfo(
            device_id, self._name(), "relative", path=port, url=url or f"serial://{port}"
        )

    # -- Device protocol --------------------------------------------------

    @property
    def info(self) -> DeviceInfo:
        return self._info

    @property
    def decoder(self) -> Decoder | None:
        return self._decoder

    def open(self) -> None:
        if self._ser is not None:
            return
        first = self.protocol or "auto"
        line = self._line_for(first)
        try:
            ser = self._factory(self.port, do_not_open=True)
            ser.baudrate = line.baudrate
            ser.bytesize = line.bytesize
            ser.parity = line.parity
            ser.stopbits = line.stopbits
            ser.xonxoff = False
            ser.rtscts = False
            ser.dsrdtr = False
            ser.dtr = self.dtr  # applied by open(): the mouse's power comes up with the port
            ser.rts = self.rts
            ser.timeout = 0
            local = not self.port.count("://")
            if local:
                # pyserial's exclusive is flock(LOCK_EX): advisory, only other flock users
                # (not gpm, inputattach or a plain open) are kept out.
                ser.exclusive = True
            self._open_with_fallback(ser, line)
            if local:
                self._set_exclusive(ser, True)
        except serial.SerialException as e:
            raise DeviceError(self._open_hint(e)) from e
        except (ValueError, OSError, termios.error) as e:
            raise DeviceError(f"cannot open serial port {self.port!r}: {e}") from e
        self._ser = ser
        self._timeout = 0
        leftover = b""
        try:
            if self.protocol is None:
                self.protocol, leftover = self._detect(ser)
                self._apply_line(ser, self._line_for(self.protocol))
            proto = self.protocol
            self.line = self._line_for(proto)
            self._decoder = decoder_for(proto, device_id=self.device_id, **self._opts_for(proto))
        except _PORT_ERRORS as e:
            self.close()
            raise DeviceError(f"serial port {self.port!r} failed during setup: {e}") from e
        except DeviceError:
            self.close()
            raise
        self._info = replace(self._info, name=self._name())
        if leftover:
            t = self.clock.monotonic_ns()
            if self.raw_sink is not None:
                self.raw_sink(t, leftover)
            self._pending = list(self._decoder.feed(leftover, t))
        log.info("%s: %s", self.device_id, self._info.name)

    def read(self, timeout_s: float) -> list[Reading]:
        ser, dec = self._ser, self._decoder
        if ser is None or dec is None:
            raise DeviceError(f"serial port {self.port!r} is not open; call open() first")
        if self._pending:
            pending, self._pending = self._pending, []
            return pending
        try:
            if timeout_s <= 0.0:
                # A drain (the daemon's coalescing asks for one): what is buffered, no
                # wait, and no timeout change, since each change reprograms termios.
                waiting = ser.in_waiting
                data = ser.read(waiting) if waiting else b""
            else:
                if self._timeout != timeout_s:
                    ser.timeout = timeout_s  # pyserial reprograms termios on every set
                    self._timeout = timeout_s
                data = ser.read(1)
                if data:
                    waiting = ser.in_waiting
                    if waiting:
                        data += ser.read(waiting)
        except _PORT_ERRORS as e:
            raise DeviceLost(f"serial port {self.port!r}: {e}") from e
        if not data:
            return []
        t_ns = self.clock.monotonic_ns()
        if self.raw_sink is not None:
            self.raw_sink(t_ns, bytes(data))
        out: list[Reading] = list(dec.feed(data, t_ns))
        if self._assumed and not self._warned_undecoded:
            self._watch_undecoded(data, out, t_ns)
        if dec.dropped != self._reported_drops:
            log.debug(
                "%s: %d garbage byte(s) skipped (%d in all)",
                self.device_id,
                dec.dropped - self._reported_drops,
                dec.dropped,
            )
            self._reported_drops = dec.dropped
        return out

    def _watch_undecoded(self, data: bytes, out: list[Reading], t_ns: int) -> None:
        """With an assumed protocol: bytes arriving for a second with nothing decoded mean
        the guess is wrong (a `text` or `sun` device says nothing when RTS rises)."""
        if out:
            self._assumed = False  # the assumption holds: stop watching
            self._undecoded.clear()
            return
        if self._undecoded_since is None:
            self._undecoded_since = t_ns
        if len(self._undecoded) < UNDECODED_SAMPLE:
            self._undecoded += data[: UNDECODED_SAMPLE - len(self._undecoded)]
        if t_ns - self._undecoded_since < UNDECODED_WARN_NS:
            return
        self._warned_undecoded = True
        others = tuple(p for p in PROTOCOLS if p != self.protocol)
        likely = guess_protocol(bytes(self._undecoded), others)
        hint = (
            f"it looks like {likely}: say so in the URL (serial://{self.port}?protocol={likely})"
            if likely
            else f"set ?protocol= to one of {', '.join(PROTOCOLS)}"
        )
        log.warning(
            "%s: %d byte(s) in %.1f s and none decode as %s (assumed: the device gave no "
            "identification); %s",
            self.device_id,
            len(self._undecoded),
            (t_ns - self._undecoded_since) / 1e9,
            self.protocol,
            hint,
        )

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            if not self.port.count("://"):
                self._set_exclusive(ser, False)
            try:
                ser.close()
            except _PORT_ERRORS as e:
                log.debug("%s: close: %s", self.device_id, e)

    def __enter__(self) -> SerialDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- helpers ----------------------------------------------------------

    def _name(self) -> str:
        proto = self.protocol or "auto-detected"
        name = f"serial {proto} mouse on {self.port}"
        if self.identification is not None:
            name += f" ({self.identification.describe()})"
        return name

    def _opts_for(self, protocol: str) -> dict[str, Any]:
        known = decoder_options(protocol)
        # With protocol=auto the options may name several candidates' settings; each
        # decoder takes its own.
        opts = {k: v for k, v in self.decoder_opts.items() if k in known}
        if self.requested_protocol != "auto":
            bad = sorted(set(self.decoder_opts) - known)
            if bad:
                raise DeviceError(
                    f"option(s) {', '.join(bad)} do not apply to protocol {protocol!r}; "
                    f"its decoder options: {', '.join(sorted(known)) or 'none'}"
                )
        return opts

    def _line_for(self, protocol: str) -> LineSettings:
        base = DETECT_SETTINGS if protocol == "auto" else LINE_SETTINGS[protocol]
        o = self._line_override
        if o is not None:
            # The override holds only what the URL set; 0 / "" mean "protocol default".
            base = LineSettings(
                o.baudrate or base.baudrate,
                o.bytesize or base.bytesize,
                o.parity or base.parity,
                o.stopbits or base.stopbits,
            )
        if self.forced_8bit and base.bytesize == 7:
            base = replace(base, bytesize=8)
        return base

    def _open_with_fallback(self, ser: Any, line: LineSettings) -> None:
        """Open; if the port refuses 7 data bits, read at 8 and let the decoder mask bit 7.

        Ptys on current Linux kernels and several USB adapters reject CS7 (some
        take it once and refuse every later reconfiguration), so the probe
        reprograms the port once more right away.
        """
        try:
            ser.open()
            if line.bytesize == 7:
                ser.timeout = 0.001
                ser.timeout = 0
        except (ValueError, termios.error) as e:
            if line.bytesize != 7:
                raise
            log.info(
                "%s: %s takes no 7 data bits (%s); reading 8 and masking bit 7",
                self.device_id,
                self.port,
                e,
            )
            self.forced_8bit = True
            ser.bytesize = 8
            if not ser.is_open:
                ser.open()

    def _set_exclusive(self, ser: Any, on: bool) -> None:
        """TIOCEXCL: the kernel refuses any further open of the tty with EBUSY (root
        excepted: CAP_SYS_ADMIN bypasses it), so no second reader splits the bytes.
        TIOCNXCL on close, since the tty may stay open elsewhere (a pty's other side)."""
        fd = getattr(ser, "fd", None)
        if not isinstance(fd, int) or fd < 0:
            return
        with contextlib.suppress(OSError):  # not a tty (a test double, a FIFO)
            fcntl.ioctl(fd, termios.TIOCEXCL if on else termios.TIOCNXCL)
            return
        if on:
            log.debug("%s: %s takes no TIOCEXCL; not exclusive", self.device_id, self.port)

    @staticmethod
    def _apply_line(ser: Any, line: LineSettings) -> None:
        for attr, value in (
            ("baudrate", line.baudrate),
            ("bytesize", line.bytesize),
            ("parity", line.parity),
            ("stopbits", line.stopbits),
        ):
            if getattr(ser, attr) != value:
                setattr(ser, attr, value)

    def _set_rts(self, ser: Any, value: bool) -> bool:
        try:
            ser.rts = value
            return True
        except _PORT_ERRORS as e:
            # ptys and some adapters have no modem lines: listen anyway.
            log.debug("%s: cannot set RTS (%s); listening without a reset", self.device_id, e)
            return False

    def _detect(self, ser: Any) -> tuple[str, bytes]:
        """Toggle RTS, read the answer, pick a protocol. Returns it and any data after the ID."""
        self._set_rts(ser, False)
        self.clock.sleep(self.detect_s)  # the mouse loses power and resets
        ser.reset_input_buffer()
        self._set_rts(ser, True)
        answer = self._read_answer(ser)
        ident = parse_identification(answer)
        self.identification = ident
        if ident.protocol is None:
            log.info(
                "%s: no identification on %s (%d byte(s)); assuming %s",
                self.device_id,
                self.port,
                len(answer),
                self.fallback,
            )
            self._assumed = True
            return self.fallback, b""
        if ident.pnp is not None and ident.pnp.checksum_ok is False:
            log.info("%s: PnP ID %s has a bad checksum (ignored)", self.device_id, ident.pnp.id)
        log.info("%s: %s -> %s", self.device_id, ident.describe(), ident.protocol)
        return ident.protocol, answer[ident.end :]

    def _read_answer(self, ser: Any) -> bytes:
        ser.timeout = self.detect_s
        buf = bytearray(ser.read(1))
        if not buf:
            return b""
        # Up to 256 characters of PnP ID at 1200 bps take ~2 s; stop on a quiet gap. Before
        # the Begin ID a PnP mouse may take up to 240 ms (after its "M"), within the string
        # 200 ms a character: stopping sooner takes a PnP mouse for a plain Microsoft one.
        deadline = self.clock.monotonic_ns() + 3_000_000_000
        while not identification_complete(bytes(buf)) and self.clock.monotonic_ns() < deadline:
            gap = PNP_CHAR_WAIT_S if begin_id_seen(bytes(buf)) else PNP_BEGIN_ID_WAIT_S
            gap = max(gap, self.detect_s / 4)
            if ser.timeout != gap:
                ser.timeout = gap
            chunk = ser.read(max(1, ser.in_waiting))
            if not chunk:
                break
            buf += chunk
        return bytes(buf)

    def _open_hint(self, e: serial.SerialException) -> str:
        # pyserial's text repeats the path twice ("could not open port P: [Errno 2] ...:
        # 'P'"); with an errno the OS's words say it once.
        why = os.strerror(e.errno) if isinstance(e.errno, int) else str(e)
        msg = f"cannot open serial port {self.port!r}: {why}"
        if e.errno == errno.EACCES:
            msg += (
                " (add your user to the group that owns it, usually 'dialout': "
                "sudo usermod -aG dialout $USER, then log in again; or give the seat user "
                "this one port with the serial section of trackballd's udev rule: "
                "trackballd devices --udev-rules, docs/serial.md)"
            )
        elif e.errno == errno.ENOENT:
            msg += " (is it plugged in? see ls /dev/serial/by-id/)"
        elif e.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EBUSY) or "lock" in str(e).lower():
            msg += " (another program, e.g. gpm, holds it)"
        return msg


def _number(key: str, value: str, choices: tuple[float, ...] | None = None) -> float:
    try:
        v = float(value)
    except ValueError:
        raise DeviceError(f"serial option {key}={value!r} is not a number") from None
    if choices is not None and v not in choices:
        raise DeviceError(
            f"serial option {key}={value!r}: use one of {', '.join(f'{c:g}' for c in choices)}"
        )
    if v < 0:
        raise DeviceError(f"serial option {key}={value!r} must not be negative")
    return v


def port_from_url(scheme: str, netloc: str, path: str) -> str:
    """The pyserial port string: a device path, or `socket://`, `rfc2217://`, `loop://`..."""
    if scheme == "serial":
        port = netloc + path
        if not port:
            raise DeviceError("serial:// needs a port, e.g. serial:///dev/ttyUSB0")
        return port if port.startswith("/") else "/" + port
    handler = scheme.split("+", 1)[1]
    if not handler:
        raise DeviceError(f"{scheme}:// has no pyserial URL handler after '+'")
    return f"{handler}://{netloc}{path}"


def device_from_url(parsed: DeviceURL, device_id: str) -> SerialDevice:
    """Build (not open) the device of a `serial://` or `serial+HANDLER://` URL."""
    opts: dict[str, str] = dict(parsed.options)
    unknown = sorted(set(opts) - KNOWN_OPTIONS)
    if unknown:
        raise DeviceError(
            f"unknown serial option(s) {', '.join(unknown)} in {parsed.raw!r}; "
            f"known: {', '.join(sorted(KNOWN_OPTIONS))}"
        )
    port = port_from_url(parsed.scheme, parsed.netloc, parsed.path)
    protocol = opts.pop("protocol", "auto").lower()
    baud = int(_number("baud", opts.pop("baud"))) if "baud" in opts else 0
    bits = int(_number("bits", opts.pop("bits"), (7, 8))) if "bits" in opts else 0
    stop = _number("stopbits", opts.pop("stopbits"), (1, 2)) if "stopbits" in opts else 0
    parity = ""
    if "parity" in opts:
        p = opts.pop("parity").lower()[:1]
        if p not in _PARITY:
            raise DeviceError(f"serial option parity={p!r}: use N, E or O")
        parity = _PARITY[p]
    line = LineSettings(baud, bits, parity, stop) if (baud or bits or stop or parity) else None
    dtr = _serial_flag("dtr", opts.pop("dtr")) if "dtr" in opts else True
    rts = _serial_flag("rts", opts.pop("rts")) if "rts" in opts else True
    detect_ms = _number("detect_ms", opts.pop("detect_ms")) if "detect_ms" in opts else 200.0
    fallback = opts.pop("fallback", FALLBACK_PROTOCOL).lower()
    dec: dict[str, object] = {}
    for key, value in opts.items():
        if key in ("mask7", "mshack", "hwheel"):
            dec[key] = _serial_flag(key, value)
        elif key == "resync_ms":
            dec[key] = _number(key, value)
        elif key == "max_line":
            dec[key] = int(_number(key, value))
        elif key == "packet_bytes":
            dec[key] = int(_number(key, value, (3, 5)))
        elif key == "deltas":
            if value not in ("split", "sum"):
                raise DeviceError(f"serial option deltas={value!r}: use split or sum")
            dec[key] = value
    return SerialDevice(
        port,
        device_id=device_id,
        protocol=protocol,
        line=line,
        dtr=dtr,
        rts=rts,
        detect_ms=detect_ms,
        fallback=fallback,
        decoder_opts=dec,
        url=parsed.raw,
    )


def _serial_flag(key: str, value: str) -> bool:
    return url_flag("serial", key, value)
