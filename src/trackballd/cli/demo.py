"""`trackballd demo` (what `make run` runs): the daemon on the built-in simulated device,
watched through the real pose stream — in a window when there is a display, else
rendered headless to an animated GIF."""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from ..errors import TrackballdError

log = logging.getLogger("trackballd.demo")


DEFAULT_OUT = Path("out/demo.gif")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        description="Start 'trackballd run' on the simulated device (sim://demo) and watch its "
        "pose stream: in a viewer window when a display exists, otherwise rendered "
        "headless (EGL) to an animated GIF.",
    )
    p.add_argument("--device", default="sim://demo", metavar="URL", help="default sim://demo")
    p.add_argument(
        "--seconds", type=float, default=6.0, help="headless: seconds of stream to render (6)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"headless: OUT.gif or a directory for PNG frames, in a directory that exists "
        f"(default {DEFAULT_OUT}; its directory is created)",
    )
    p.add_argument("--headless", action="store_true", help="render the GIF even with a display")
    p.set_defaults(func=run)


@contextlib.contextmanager
def _daemon(device: str, socket_path: str) -> Iterator[subprocess.Popen[bytes]]:
    cmd = [sys.executable, "-m", "trackballd", "-q", "run", "--device", device]
    cmd += ["--socket", socket_path]
    proc = subprocess.Popen(cmd)
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def _connect(socket_path: str, proc: subprocess.Popen[bytes]) -> object:
    from ..stream import PoseClient

    deadline = time.monotonic() + 15.0
    while True:
        if proc.poll() is not None:
            raise TrackballdError(f"the daemon exited with status {proc.returncode}")
        client = PoseClient(socket_path, reconnect=True)
        try:
            client.connect(timeout=1.0)
            return client
        except (TrackballdError, OSError):
            client.close()
            if time.monotonic() > deadline:
                raise TrackballdError(f"the daemon did not open {socket_path} in 15 s") from None
            time.sleep(0.05)


def run(args: argparse.Namespace) -> int:
    from ..viewer.headless import check_frames_out
    from ..viewer.window import has_display

    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise TrackballdError(f"--seconds {args.seconds:g}: must be > 0")
    headless = args.headless or not has_display()
    if headless:
        # Checked before the daemon starts, by the rule render follows.
        if args.out is None:
            DEFAULT_OUT.parent.mkdir(exist_ok=True)
        args.out = check_frames_out(args.out or DEFAULT_OUT)
    with tempfile.TemporaryDirectory(prefix="trackballd-demo-") as tmp:
        sock = os.path.join(tmp, "trackballd.sock")
        with _daemon(args.device, sock) as proc:
            client = _connect(sock, proc)
            print(f"trackballd demo: daemon on {args.device}, pose stream on {sock}")
            try:
                if not headless:
                    return _window(client)
                return _headless(client, args.seconds, args.out)
            finally:
                client.close()  # type: ignore[attr-defined]


def _window(client: object) -> int:
    from ..viewer.scene import default_scene
    from ..viewer.sources import StreamSource
    from ..viewer.window import ViewerWindow

    print("viewer window open: o/Tab next target, m arcball/trackball, r reset, q quit")
    win = ViewerWindow(StreamSource(client, name="demo daemon"), default_scene())  # type: ignore[arg-type]
    with win:
        win.run()
    return 0


def _headless(client: object, seconds: float, out: Path) -> int:
    from ..viewer.render import render_poses

    poses = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        p = client.recv(timeout=0.5)  # type: ignore[attr-defined]
        if p is not None:
            poses.append(p)
    if len(poses) < 2:
        raise TrackballdError(f"the daemon streamed only {len(poses)} pose(s) in {seconds} s")
    seqs = [p.seq for p in poses]
    span = (poses[-1].t_ns - poses[0].t_ns) / 1e9
    print(
        f"no display: received {len(poses)} poses (seq {seqs[0]}..{seqs[-1]}) over {span:.1f} s; "
        "rendering headless (EGL)"
    )
    n = render_poses(poses, out, size=(480, 360), fps=15.0, progress=sys.stderr)
    print(f"wrote {n} frames to {out.resolve()}")
    return 0
