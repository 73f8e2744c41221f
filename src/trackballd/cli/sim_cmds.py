"""`trackballd simulate-serial`: a virtual serial trackball on a pty, to try the serial path.

Opens a pseudo-terminal, prints its tty path (and the URL to read it with),
then plays a gesture of the simulated device in the chosen protocol's
bytes until interrupted:

    $ trackballd simulate-serial --protocol logitech
    /dev/pts/7
    # read it with: trackballd run --device 'serial:///dev/pts/7?protocol=logitech'

It answers a port reset (pyserial's open, `protocol=auto` detection) with
the protocol's identification, as a real mouse answers RTS.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
from pathlib import Path

from ..errors import DeviceError

# 1200 bps 7N1: 9 bit times a byte, 3-4 bytes a packet -> ~40 packets/s at most.
_DEFAULT_RATE = {"text": 100.0, "mousesystems": 24.0}


def register(sub: argparse._SubParsersAction) -> None:
    from ..devices.serial.decoders import PROTOCOLS
    from ..devices.sim.gestures import BUILTINS

    p = sub.add_parser(
        "simulate-serial",
        description=(
            "Open a pseudo-terminal and play a simulated gesture on it in a serial mouse "
            "protocol, so the serial path can be tried without hardware. Prints the tty path "
            "on the first line of stdout."
        ),
    )
    p.add_argument("--protocol", choices=PROTOCOLS, default="microsoft", help="wire protocol")
    p.add_argument(
        "--gesture",
        default="demo",
        help=f"built-in gesture ({', '.join(BUILTINS)}) or a gesture script .toml (default demo)",
    )
    p.add_argument(
        "--rate", type=float, default=None, help="packets per second (default 40; text 100)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed for random gestures and garbage")
    p.add_argument("--once", action="store_true", help="play the gesture once, then exit")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--link", default=None, help="also make a symlink to the tty at this path")
    p.add_argument(
        "--garbage",
        type=float,
        default=0.0,
        help="probability per packet of a burst of line noise before it (0..1)",
    )
    p.add_argument(
        "--no-id", action="store_true", help="do not answer port resets with an identification"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..devices.base import SystemClock
    from ..devices.readings import RelativeMotion
    from ..devices.serial.virtual import VirtualSerialTrackball
    from ..devices.sim.device import SimulatedDevice
    from ..devices.sim.gestures import BUILTINS, builtin, load_script

    if not 0.0 <= args.garbage <= 1.0:
        raise DeviceError(f"--garbage {args.garbage}: a probability, 0..1")
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        raise DeviceError(f"--rate {args.rate:g}: packets per second, > 0 (default 40; text 100)")
    if args.link is not None:
        parent = Path(args.link).absolute().parent
        if not parent.is_dir():
            raise DeviceError(f"--link {args.link}: directory {parent} does not exist")
    g = args.gesture
    script = load_script(g) if g.endswith(".toml") or Path(g).is_file() else g
    kind = (builtin(g, seed=args.seed) if isinstance(script, str) else script).kind
    if kind != "relative":
        relative = [b for b in BUILTINS if b == "random" or builtin(b).kind == "relative"]
        raise DeviceError(
            f"--gesture {g} is {kind}: a serial mouse sends relative motion only; "
            f'use one of {", ".join(relative)} or a script with kind = "relative"'
        )
    rate = args.rate if args.rate is not None else _DEFAULT_RATE.get(args.protocol, 40.0)
    clock = SystemClock()
    dev = SimulatedDevice(
        script,
        device_id="simulate-serial",
        rate_hz=rate,
        seed=args.seed,
        loop=not args.once,
        kind="relative",
        idle=False,
        clock=clock,
    )
    rng = random.Random(args.seed)
    mouse = VirtualSerialTrackball(args.protocol, link=args.link, answer_id=not args.no_id)
    try:
        mouse.start()
    except OSError as e:
        raise DeviceError(f"cannot make the virtual trackball: {e}") from None
    with mouse:
        print(mouse.tty_path, flush=True)
        print(f"# read it with: serial://{mouse.path}?protocol={args.protocol}", file=sys.stderr)
        dev.open()
        start = clock.monotonic_ns()
        end_ns = None if args.duration is None else start + int(args.duration * 1e9)
        total_ns = dev.script.total_ns
        try:
            while True:
                now = clock.monotonic_ns()
                if end_ns is not None and now >= end_ns:
                    break
                if args.once and now - start > total_ns:
                    break
                for r in dev.read(0.1):
                    if not isinstance(r, RelativeMotion):
                        continue
                    if args.garbage and rng.random() < args.garbage:
                        noise = bytes(rng.randrange(256) for _ in range(rng.randint(1, 4)))
                        mouse.write(noise, timeout_s=0)
                    # Nobody reading yet: the bytes fall on the floor, as with a real mouse.
                    mouse.write(mouse.encoder.encode(r), timeout_s=0)
        except KeyboardInterrupt:
            pass
        finally:
            dev.close()
    return 0
