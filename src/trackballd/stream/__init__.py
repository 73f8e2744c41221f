"""The pose stream: wire format, server, client, JSON lines and opentrack output.

See docs/protocol.md for the wire format. The names below are imported on first use
(`trackballd._lazy`): `trackballd tail` loads the client, not the asyncio server.
"""

from __future__ import annotations

from .. import _lazy

TYPE_CHECKING = False  # not typing's: see trackballd._lazy
if TYPE_CHECKING:
    from .client import DeviceState, PoseClient
    from .jsonfmt import pose_from_json, pose_to_json, read_pose_lines, read_poses
    from .opentrack import OPENTRACK_PORT, OpenTrackOutput, opentrack_packet, yaw_pitch_roll_deg
    from .paths import default_socket_path, parse_hostport
    from .protocol import (
        PROTOCOL_VERSION,
        ControlMessage,
        ErrorCode,
        Navigate,
        Reset,
        SelectTarget,
        SetMode,
        SetViewport,
        Subscribe,
    )
    from .server import ClientInfo, ControlHandler, PoseServer

__getattr__, __dir__ = _lazy.exports(
    __name__,
    {
        "client": "DeviceState PoseClient",
        "jsonfmt": "pose_from_json pose_to_json read_pose_lines read_poses",
        "opentrack": "OPENTRACK_PORT OpenTrackOutput opentrack_packet yaw_pitch_roll_deg",
        "paths": "default_socket_path parse_hostport",
        "protocol": "PROTOCOL_VERSION ControlMessage ErrorCode Navigate Reset SelectTarget "
        "SetMode SetViewport Subscribe",
        "server": "ClientInfo ControlHandler PoseServer",
    },
)

__all__ = [
    "OPENTRACK_PORT",
    "PROTOCOL_VERSION",
    "ClientInfo",
    "ControlHandler",
    "ControlMessage",
    "DeviceState",
    "ErrorCode",
    "Navigate",
    "OpenTrackOutput",
    "PoseClient",
    "PoseServer",
    "Reset",
    "SelectTarget",
    "SetMode",
    "SetViewport",
    "Subscribe",
    "default_socket_path",
    "opentrack_packet",
    "parse_hostport",
    "pose_from_json",
    "pose_to_json",
    "read_pose_lines",
    "read_poses",
    "yaw_pitch_roll_deg",
]
