"""Sans-I/O parsing of what a serial mouse says when RTS is toggled.

After RTS rises (1200 bps, 7 data bits) a mouse answers with a short ID and
possibly a Plug and Play COM ID string (Microsoft/Hayes PnP External COM
Device Specification 1.00):

    M              Microsoft 2-button
    M3             Logitech 3-button (MS packet + optional 4th byte)
    MZ@ 00 00 00   IntelliMouse / wheel mouse
    (nothing)      Mouse Systems mode
    ... ( RevHi RevLo EISA(3) Product(4) [\\Serial] [\\Class] [\\DriverIDs] [\\UserName] [CK] )

The PnP ID, when present and known, wins over the short ID (an `M` mouse
whose PnP ID is MSH0001 is an IntelliMouse). The transport does the I/O;
this module only looks at bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...errors import DeviceError

# X.org pnp.c / FreeBSD moused table, restricted to the protocols we decode.
PNP_PROTOCOLS: dict[str, str] = {
    "PNP0F01": "microsoft",
    "PNP0F09": "microsoft",
    "PNP0F0A": "microsoft",
    "PNP0F0B": "microsoft",
    "PNP0F0C": "microsoft",
    "PNP0F0F": "microsoft",
    "KYE0001": "microsoft",
    "KYEEZ00": "microsoft",
    "PNP0F04": "mousesystems",
    "PNP0F05": "mousesystems",
    "PNP0F08": "logitech",
    "PNP0F17": "logitech",
    "LGI8001": "logitech",
    # The ThinkingMouse protocol is not decoded; its serial packets are MS-compatible
    # and Kensington's 3rd/4th buttons come in a Logitech-style 4th byte (see the capture).
    "KML0001": "logitech",
    "MSH0001": "intellimouse",
    "MSH0004": "intellimouse",
    "KYE0003": "intellimouse",
    "LGI800C": "intellimouse",
    "LGI8033": "intellimouse",
    "LGI8050": "intellimouse",
    "LGI8051": "intellimouse",
}

FALLBACK_PROTOCOL = "mousesystems"
"""A mouse that says nothing at all is in Mouse Systems mode (CuteMouse PROTOCOL.TXT)."""

MAX_ID_BYTES = 256

PNP_BEGIN_ID_WAIT_S = 0.24
"""How long a quiet line may last before the Begin ID: "the mouse must send `Begin ID'
within 200msec" (PnP COM spec 2.1.7, quoted in X.org's xf86-input-mouse pnp.c, which
waits 200 ms, and FreeBSD's moused.c, which waits 240 ms)."""

PNP_CHAR_WAIT_S = 0.2
"""Quiet time allowed between characters of the PnP string (X.org pnp.c waits 200 ms
for each one until the End ID)."""


@dataclass(frozen=True, slots=True)
class PnpId:
    """A parsed PnP COM ID string."""

    revision: int  # e.g. 100 for 1.00
    eisa: str  # 3-letter manufacturer, e.g. "MSH"
    product: str  # 4 hex digits, e.g. "0001"
    serial: str = ""
    device_class: str = ""
    driver_ids: tuple[str, ...] = ()
    user_name: str = ""
    checksum_ok: bool | None = None  # None: the string carries no checksum

    @property
    def id(self) -> str:
        return self.eisa + self.product


@dataclass(frozen=True, slots=True)
class Identification:
    """What the mouse said. `protocol` is None when nothing was recognised."""

    protocol: str | None
    short_id: str = ""  # "M", "M3", "MZ" or ""
    pnp: PnpId | None = None
    end: int = 0  # bytes of the answer; any that follow are already mouse data

    def describe(self) -> str:
        parts = []
        if self.short_id:
            parts.append(f"ID {self.short_id!r}")
        if self.pnp is not None:
            parts.append(f"PnP {self.pnp.id}")
            if self.pnp.user_name:
                parts.append(repr(self.pnp.user_name))
        return ", ".join(parts) or "no identification"


def _find_begin(data: bytes, start: int) -> int:
    """Index of a PnP Begin ID ('(' or its 6-bit form 0x08), or -1."""
    for i in range(start, len(data)):
        if data[i] in (0x28, 0x08):
            return i
    return -1


def parse_pnp(raw: bytes) -> PnpId:
    """Parse one PnP ID from Begin to End inclusive (7-bit or 6-bit characters).

    Raises `DeviceError` when the string is too short or not an ID. A wrong
    checksum does not raise (real mice get it wrong; X.org ignores it); it
    shows as `checksum_ok=False`.
    """
    if len(raw) < 2 or raw[0] not in (0x28, 0x08):
        raise DeviceError("PnP ID does not start with a Begin ID '('")
    # Mouse-compatible devices send 6-bit characters (no bit 6, so old drivers
    # never see a header); shifting by Begin's offset restores ASCII.
    shift = 0x28 - raw[0]
    s = bytes((b + shift) & 0x7F for b in raw)
    if s[-1] != 0x29:
        raise DeviceError("PnP ID has no End ID ')'")
    body = s[1:-1]
    if len(body) < 9:
        raise DeviceError(f"PnP ID is {len(body)} characters; needs at least 9")
    revision = ((body[0] & 0x3F) << 6) | (body[1] & 0x3F)
    text = body[2:].decode("ascii", "replace")
    eisa, product, rest = text[:3], text[3:7], text[7:]
    if not (eisa.isalpha() and eisa.isupper()):
        raise DeviceError(f"PnP ID has a bad EISA id {eisa!r}")
    fields: list[str] = []
    checksum_ok: bool | None = None
    if rest:
        # The checksum (two hex digits) is present only with optional fields.
        ck, rest = rest[-2:], rest[:-2]
        total = (sum(s) - sum(ck.encode("ascii", "replace"))) & 0xFF
        try:
            checksum_ok = int(ck, 16) == total
        except ValueError:
            checksum_ok = False
        fields = rest.split("\\")[1:] if rest.startswith("\\") else []
    fields += [""] * (4 - len(fields))
    serial, device_class, drivers, user = fields[:4]
    driver_ids = tuple(d.strip() for d in drivers.split(",") if d.strip())
    return PnpId(revision, eisa, product, serial, device_class, driver_ids, user, checksum_ok)


def _pnp_protocol(pnp: PnpId) -> str | None:
    for ident in (pnp.id, *pnp.driver_ids):
        proto = PNP_PROTOCOLS.get(ident.upper()[:7])
        if proto is not None:
            return proto
    return None


def parse_identification(data: bytes) -> Identification:
    """Classify the bytes read after raising RTS (read at 7 bits or masked here)."""
    d = bytes(b & 0x7F for b in data[:MAX_ID_BYTES])
    short = ""
    short_proto: str | None = None
    end = 0
    first_begin = _find_begin(d, 0)
    # An 'M' inside the PnP string ("MSH0001") is not a short ID.
    m = d.find(b"M", 0, first_begin if first_begin >= 0 else len(d))
    pnp_from = 0
    if m >= 0:
        nxt = d[m + 1 : m + 2]
        if nxt == b"3":
            short, short_proto, end = "M3", "logitech", m + 2
        elif nxt == b"Z":
            short, short_proto, end = "MZ", "intellimouse", m + 2
            if d[end : end + 1] == b"@":
                end += 1
                while end < len(d) and end < m + 6 and d[end] == 0:
                    end += 1
        else:
            short, short_proto, end = "M", "microsoft", m + 1
        pnp_from = end
    pnp: PnpId | None = None
    begin = _find_begin(d, pnp_from)
    if begin >= 0:
        end_id = 0x29 - (0x28 - d[begin])
        stop = d.find(bytes([end_id]), begin + 1)
        if stop >= 0:
            try:
                pnp = parse_pnp(d[begin : stop + 1])
                end = stop + 1
            except DeviceError:
                pnp = None
    if pnp is None and short:
        # Some mice add version bytes (bit 6 clear) after the ID: they are not motion.
        skipped = 0
        while end < len(d) and not d[end] & 0x40 and skipped < 11:
            end += 1
            skipped += 1
    proto = (_pnp_protocol(pnp) if pnp is not None else None) or short_proto
    return Identification(proto, short, pnp, end)


def begin_id_seen(data: bytes) -> bool:
    """True once a PnP Begin ID has arrived (not counting one inside a short ID)."""
    return _find_begin(bytes(b & 0x7F for b in data), 0) >= 0


def identification_complete(data: bytes) -> bool:
    """True once `data` holds an answer that nothing more can change (stop listening).

    A bare `M` or `M3` may still be followed by a PnP string, so those are
    never complete by themselves: the caller waits for a quiet gap.
    """
    d = bytes(b & 0x7F for b in data)
    if len(d) >= MAX_ID_BYTES:
        return True
    begin = _find_begin(d, 0)
    if begin >= 0:
        return d.find(bytes([0x29 - (0x28 - d[begin])]), begin + 1) >= 0
    ident = parse_identification(d)
    if ident.short_id == "MZ" and d[ident.end - 1 : ident.end] == b"\x00":
        return True  # "MZ@" + 00 00 00 is the whole answer
    # A packet header after the ID: the mouse has moved on to reporting motion.
    return bool(ident.short_id) and ident.end < len(d) and bool(d[ident.end] & 0x40)


def guess_protocol(sample: bytes, candidates: tuple[str, ...]) -> str | None:
    """The protocol among `candidates` whose decoder makes the most readings of
    `sample` (bytes a mouse sent that the assumed protocol could not decode), or None
    when none makes any: the hint a warning gives for `protocol=auto`."""
    from .decoders import decoder_for  # the decoders import this module

    best, best_n = None, 0
    for proto in candidates:
        n = len(list(decoder_for(proto).feed(sample, 0)))
        if n > best_n:
            best, best_n = proto, n
    return best
