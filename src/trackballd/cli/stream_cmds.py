"""`trackballd tail`: print the poses a running daemon streams."""

from __future__ import annotations

import argparse
import sys

from ..errors import ProtocolError, TrackballdError
from .options import TOKEN_ENV, add_token_options, read_token, tcp_arg

TYPE_CHECKING = False  # not typing's, as in main.py
if TYPE_CHECKING:
    from ..controller import Pose
    from ..stream.client import DeviceState

__all__ = ["TOKEN_ENV", "register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tail",
        description=(
            "Connect to a running 'trackballd run' and print its poses, one per line, and "
            "every device status change (connected, stale, lost) as it arrives: on stderr, "
            "or with --json as JSON Lines on stdout, one object per line (jq reads them; "
            "json.tool, which wants one document, does not): poses as {seq, t_ns, device, "
            "target, t [x, y, z], q [w, x, y, z]}, status changes as {event: status, device, "
            "status, detail, t_ns}, and the daemon's navigation state (on connect and when "
            "its target, mode, pivot or spin changes) as {event: state, target, n_targets, "
            "mode, pivot, spin_rad_s, animating, t_ns}."
        ),
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--socket", metavar="PATH", help="Unix socket (default $XDG_RUNTIME_DIR/trackballd.sock)"
    )
    where.add_argument("--tcp", metavar="HOST:PORT", type=tcp_arg, help="connect over TCP instead")
    add_token_options(p)
    p.add_argument("--count", type=int, metavar="N", help="exit after N poses")
    p.add_argument(
        "--json",
        action="store_true",
        help="JSON Lines on stdout: one object per pose, status or state change",
    )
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
    from ..stream.client import PoseClient
    from ..stream.jsonfmt import pose_to_json, state_to_json, status_to_json

    if args.count is not None and args.count < 0:
        raise TrackballdError("--count must be >= 0")
    fmt = pose_to_json if args.json else _human
    out = sys.stdout

    def on_status(st: DeviceState) -> None:
        # Every change as it is read: a short unplug between two poses shows as
        # `lost` then `connected`, not as nothing.
        if args.json:
            out.write(status_to_json(st.device, st.status, st.detail, st.t_ns) + "\n")
            out.flush()
        else:
            detail = f" ({st.detail})" if st.detail else ""
            print(f"# {st.device}: {st.status}{detail}", file=sys.stderr, flush=True)

    client = PoseClient(
        args.socket, tcp=args.tcp, token=read_token(args), reconnect=True, on_status=on_status
    )
    said: tuple[object, ...] | None = None

    def show_state() -> None:
        # The STATE message comes on connect and on each change; the stamp alone
        # changing (a re-send) is not news.
        nonlocal said
        st = client.state
        if st is None:
            return
        key = (st.target, st.n_targets, st.mode, st.pivot, st.spin_rad_s, st.animating)
        if key == said:
            return
        said = key
        if args.json:
            out.write(state_to_json(*key, st.t_ns) + "\n")
            out.flush()
        else:
            what = "the eye" if st.target == 0 else f"object {st.target}"
            pivot = "each target's origin" if st.pivot is None else str(list(st.pivot))
            spin = f", spinning {st.spin_rad_s:.3g} rad/s" if st.spin_rad_s else ""
            print(
                f"# state: target {what} (of {st.n_targets} targets), mode {st.mode}, "
                f"pivot {pivot}{spin}",
                file=sys.stderr,
                flush=True,
            )

    n = 0
    try:
        client.connect(timeout=args.timeout)
        show_state()
        while args.count is None or n < args.count:
            pose = client.recv(timeout=1.0)
            show_state()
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
