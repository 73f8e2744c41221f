"""`trackballd run`: the daemon."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError
from .options import host_port

if TYPE_CHECKING:
    from ..config import Config

EPILOG = """\
device URLs (repeat --device for several; default: the simulated device sim://demo):
  hid://VID:PID[:SERIAL]            a HID mouse, trackball, tablet or 3D mouse
                                    (list them with 'trackballd devices')
  hid:///dev/hidrawN                one hidraw node
  serial:///dev/ttyUSB0?protocol=auto   a serial trackball (microsoft, logitech, intellimouse,
                                    mousesystems, sun, text, or auto-detect)
  sim://circle?rate=1000&seed=1     the simulated device
                                    ({builtins})
  replay://session.jsonl            a recording, replayed in real time
  URL#ID                            any of them under the device id ID (default: the URL
                                    without its options), e.g. two of one kind:
                                    --device 'sim://circle#left' --device 'sim://circle#right'

configuration layers: defaults < /etc/trackballd/config.toml < ~/.config/trackballd/config.toml
  < --config FILE < these flags. SIGHUP reloads it; SIGTERM/SIGINT stop cleanly.
"""


def register(sub: argparse._SubParsersAction) -> None:
    from ..devices.sim.gestures import BUILTINS

    p = sub.add_parser(
        "run",
        description="Read the configured pointing devices, turn their motion into rigid-body "
        "poses and stream them to clients (trackballd view, trackballd tail, opentrack, "
        "libspnav applications, web pages, OSC tools).",
        epilog=EPILOG.format(builtins=", ".join(BUILTINS)),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, metavar="FILE", help="configuration file (TOML)")
    p.add_argument(
        "--device",
        action="append",
        metavar="URL",
        help="a device to read, URL or URL#ID (replaces the configured devices; repeatable)",
    )
    p.add_argument("--socket", metavar="PATH", help="Unix socket for the pose stream")
    p.add_argument("--tcp", metavar="HOST:PORT", help="also serve the stream on TCP (loopback)")
    p.add_argument(
        "--record",
        metavar="FILE",
        help="record readings, controls and poses to FILE (strftime %%Y%%m%%d-%%H%%M%%S "
        "placeholders give each run its own file); an existing file is kept: the daemon "
        "refuses to start unless --overwrite",
    )
    p.add_argument("--overwrite", action="store_true", help="let --record replace an existing file")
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


def _device_entry(spec: str) -> dict[str, str]:
    """`--device URL` or `--device URL#ID` (device URLs have no fragment of their own)."""
    url, sep, dev_id = spec.rpartition("#")
    if not sep:
        return {"url": spec}
    if not dev_id or not url:
        raise ConfigError(f"--device {spec}: URL#ID needs both, e.g. sim://circle#left")
    return {"url": url, "id": dev_id}


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    flags: dict[str, Any] = {
        "daemon.socket": args.socket,
        "daemon.record": args.record,
        "daemon.record_overwrite": True if args.overwrite else None,
        "outputs.stream.tcp": args.tcp,
    }
    if args.device:
        flags["devices"] = [_device_entry(u) for u in args.device]
    if args.opentrack:
        flags["outputs.opentrack.enabled"] = True
        spec = args.opentrack if ":" in args.opentrack else f":{args.opentrack}"
        host, port = host_port(spec, "--opentrack", default_host="")
        if host:
            flags["outputs.opentrack.host"] = host
        flags["outputs.opentrack.port"] = port
    if args.spnav_socket:
        flags["outputs.spnav.enabled"] = True
        flags["outputs.spnav.socket"] = args.spnav_socket
    if args.web:
        flags["outputs.websocket.enabled"] = True
        flags["outputs.websocket.listen"] = args.web
    if args.osc:
        flags["outputs.osc.enabled"] = True
        flags["outputs.osc.send_to"] = args.osc if ":" in args.osc else f"127.0.0.1:{args.osc}"
    from ..config import overrides_from_dotted

    return overrides_from_dotted(flags)


def load(args: argparse.Namespace) -> Config:
    from ..config import load_config

    return load_config(args.config, _overrides(args))


def run(args: argparse.Namespace) -> int:
    import asyncio
    import logging

    from ..daemon import Daemon

    config = load(args)
    level = getattr(logging, config.daemon.log_level.upper(), logging.INFO)
    if not args.verbose and not args.quiet:
        logging.getLogger().setLevel(level)
    for src in config.sources:
        logging.getLogger("trackballd").info("configuration: %s", src)
    daemon = Daemon(
        config, reload=lambda: load(args), follow_log_level=not args.verbose and not args.quiet
    )
    return asyncio.run(daemon.run())
