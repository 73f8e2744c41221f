"""Serial mice and trackballs: sans-I/O protocol decoders, RTS identification, pyserial transport.

`decoder_for(protocol)` turns bytes into `RelativeMotion`s for the classic
Microsoft, Logitech, IntelliMouse, Mouse Systems and Sun protocols and the
`text` line protocol of DIY trackballs; `SerialDevice` / `device_from_url`
read them from `serial://` URLs. docs/serial.md describes it all. The names below
are imported on first use (`trackballd._lazy`): the decoders need no pyserial.
"""

from __future__ import annotations

from ... import _lazy

TYPE_CHECKING = False  # not typing's: see trackballd._lazy
if TYPE_CHECKING:
    from .decoders import PROTOCOLS, Decoder, decoder_for, decoder_options
    from .detect import Identification, PnpId, parse_identification, parse_pnp
    from .encode import IDENTIFICATION, PacketEncoder, encoder_for
    from .transport import LINE_SETTINGS, LineSettings, SerialDevice, device_from_url

__getattr__, __dir__ = _lazy.exports(
    __name__,
    {
        "decoders": "PROTOCOLS Decoder decoder_for decoder_options",
        "detect": "Identification PnpId parse_identification parse_pnp",
        "encode": "IDENTIFICATION PacketEncoder encoder_for",
        "transport": "LINE_SETTINGS LineSettings SerialDevice device_from_url",
    },
)

__all__ = [
    "IDENTIFICATION",
    "LINE_SETTINGS",
    "PROTOCOLS",
    "Decoder",
    "Identification",
    "LineSettings",
    "PacketEncoder",
    "PnpId",
    "SerialDevice",
    "decoder_for",
    "decoder_options",
    "device_from_url",
    "encoder_for",
    "parse_identification",
    "parse_pnp",
]
