"""`trackballd run`: the daemon."""

from __future__ import annotations

import argparse
import asyncio
import logging
from pathlib import Path
from typing import Any

from ..config import Config, load_config, overrides_from_dotted

log = logging.getLogger("trackballd")

EPILOG = """\
device URLs (repeat --device for several; default: the simulated device sim://demo):
  hid://VID:PID[:SERIAL]            a HID mouse, trackball, tablet or 3D mouse
                                    (list them with 'trackballd devices')
  serial:///dev/ttyUSB0?protocol=auto   a serial trackball (microsoft, logitech, intellimouse,
                                    mousesystems, sun, text, or auto-detect)
  sim://circle?rate=1000&seed=1     the simulated device
                                    (circle, figure8, spin, drag, sixdof, tablet, demo)
  replay://session.jsonl            a recording, replayed in real time

configuration layers: defaults < /etc/trackballd/config.toml < ~/.config/trackballd/config.toml
  < --config FILE < these flags. SIGHUP reloads it; SIGTERM/SIGINT stop cleanly.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run the daemon: read devices, stream poses",
        description="Read the configured pointing devices, turn their motion into rigid-body "
        "poses and stream them to clients (trackballd view, trackballd tail, opentrack, "
        "libspnav applications, web pages, OSC tools).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, metavar="FILE", help="configuration file (TOML)")
    p.add_argument(
        "--device",
        action="append",
        metavar="URL",
        help="a device to read (replaces the configured devices; repeatable)",
    )
    p.add_argument("--socket", metavar="PATH", help="Unix socket for the pose stream")
    p.add_argument("--tcp", metavar="HOST:PORT", help="also serve the stream on TCP (loopback)")
    p.add_argument("--record", metavar="FILE", help="record readings, controls and poses to FILE")
    p.add_argument(
        "--opentrack",
        metavar="[HOST:]PORT",
        help="send the target's pose to opentrack's UDP input (default port 4242)",
    )
    p.add_argument("--spnav-socket", metavar="PATH", help="serve libspnav clients on PATH")
    p.add_argument(
        "--web",
        nargs="?",
        const="127.0.0.1:8765",
        metavar="HOST:PORT",
        help="serve the live page, trackballd.js and the /ws pose stream (default "
        "127.0.0.1:8765; open http://127.0.0.1:8765/)",
    )
    p.add_argument(
        "--osc",
        metavar="[HOST:]PORT",
        help="send poses as OSC (/trackballd/pose) over UDP (host default 127.0.0.1)",
    )
    p.set_defaults(func=run)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    flags: dict[str, Any] = {
        "daemon.socket": args.socket,
        "daemon.record": args.record,
        "outputs.stream.tcp": args.tcp,
    }
    if args.device:
        flags["devices"] = [{"url": u} for u in args.device]
    if args.opentrack:
        host, _, port = args.opentrack.rpartition(":")
        flags["outputs.opentrack.enabled"] = True
        if host:
            flags["outputs.opentrack.host"] = host
        flags["outputs.opentrack.port"] = int(port) if port.isdigit() else port
    if args.spnav_socket:
        flags["outputs.spnav.enabled"] = True
        flags["outputs.spnav.socket"] = args.spnav_socket
    if args.web:
        flags["outputs.websocket.enabled"] = True
        flags["outputs.websocket.listen"] = args.web
    if args.osc:
        flags["outputs.osc.enabled"] = True
        flags["outputs.osc.send_to"] = args.osc if ":" in args.osc else f"127.0.0.1:{args.osc}"
    return overrides_from_dotted(flags)


def load(args: argparse.Namespace) -> Config:
    return load_config(args.config, _overrides(args))


def run(args: argparse.Namespace) -> int:
    from ..daemon import Daemon

    config = load(args)
    level = getattr(logging, config.daemon.log_level.upper(), logging.INFO)
    if not args.verbose and not args.quiet:
        logging.getLogger().setLevel(level)
    for src in config.sources:
        log.info("configuration: %s", src)
    daemon = Daemon(config, reload=lambda: load(args))
    return asyncio.run(daemon.run())
