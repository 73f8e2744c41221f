"""`trackballd tail`: print the poses a running daemon streams."""

from __future__ import annotations

import argparse
import sys

from ..controller import Pose
from ..errors import ProtocolError, TrackballdError
from ..stream.client import PoseClient
from ..stream.jsonfmt import pose_to_json
from .options import TOKEN_ENV, add_token_options, read_token, tcp_arg

__all__ = ["TOKEN_ENV", "register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tail",
        help="print the poses a running daemon streams",
        description=(
            "Connect to a running 'trackballd run' and print its poses, one per line. "
            "With --json each line is an object: seq, t_ns, device, target, "
            "t [x, y, z], q [w, x, y, z]. Device status changes go to stderr."
        ),
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--socket", metavar="PATH", help="Unix socket (default $XDG_RUNTIME_DIR/trackballd.sock)"
    )
    where.add_argument("--tcp", metavar="HOST:PORT", type=tcp_arg, help="connect over TCP instead")
    add_token_options(p)
    p.add_argument("--count", type=int, metavar="N", help="exit after N poses")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument(
        "--timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds to wait for the daemon at start (default 5)",
    )
    p.set_defaults(func=run)


def _human(p: Pose) -> str:
    (x, y, z), (qw, qx, qy, qz) = p.rbt
    return (
        f"{p.seq:>10} {p.t_ns / 1e9:14.6f}s {p.device_id:<12} target {p.target:<3} "
        f"t=({x:+.6f}, {y:+.6f}, {z:+.6f}) q=({qw:+.6f}, {qx:+.6f}, {qy:+.6f}, {qz:+.6f})"
    )


def run(args: argparse.Namespace) -> int:
    if args.count is not None and args.count < 0:
        raise TrackballdError("--count must be >= 0")
    client = PoseClient(args.socket, tcp=args.tcp, token=read_token(args), reconnect=True)
    fmt = pose_to_json if args.json else _human
    out = sys.stdout
    shown: dict[str, str] = {}
    n = 0
    try:
        client.connect(timeout=args.timeout)
        while args.count is None or n < args.count:
            pose = client.recv(timeout=1.0)
            for dev, st in client.status.items():
                if shown.get(dev) != st.status:
                    shown[dev] = st.status
                    detail = f" ({st.detail})" if st.detail else ""
                    print(f"# {dev}: {st.status}{detail}", file=sys.stderr, flush=True)
            if pose is None:
                continue
            try:
                line = fmt(pose)
            except ValueError as e:  # a non-finite pose cannot be JSON
                raise ProtocolError(f"pose {pose.seq} cannot be printed: {e}") from e
            out.write(line + "\n")
            out.flush()
            n += 1
    finally:
        client.close()
    return 0
