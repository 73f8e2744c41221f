"""`trackballd view` (the live window, or `--local` with the mouse) and `trackballd render`.

GL, glfw and the stream client are imported only when a command runs, so
`trackballd --help` works on a machine without them.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from pathlib import Path

from ..errors import ConfigError, LogFormatError, TrackballdError
from .options import add_token_options, read_token, tcp_arg

TYPE_CHECKING = False  # not typing's, as in main.py
if TYPE_CHECKING:
    from typing import Any


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480); argparse reports a ConfigError message as a usage error."""
    parts = text.lower().split("x")
    try:
        if len(parts) != 2:
            raise ValueError
        w, h = int(parts[0]), int(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}"
        ) from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"size {w}x{h} out of range (16..8192 per side)")
    return (w, h)


def parse_fps(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"fps must be a number, got {text!r}") from None
    if not (math.isfinite(v) and 0.0 <= v <= 1000.0):
        raise argparse.ArgumentTypeError(f"fps must be in [0, 1000], got {text!r}")
    return v


def register(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser(
        "view",
        description=(
            "Open a window drawing the newest pose from the daemon's stream every frame, "
            "with the arcball circle and a HUD. Keys: o/Tab next target, m arcball/trackball, "
            "t turntable, r reset, 1/3/7 front/right/top view (Ctrl: back/left/bottom), "
            "9 iso, n nearest axis-aligned view, z/y undo/redo, space stop spin, "
            "h HUD, q/Esc quit. With --local there is no daemon: left drag rotates, "
            "right drag translates, middle drag or the wheel zooms."
        ),
    )
    v.add_argument(
        "--socket", metavar="PATH", help="daemon's Unix socket (default: its standard path)"
    )
    v.add_argument("--tcp", metavar="HOST:PORT", type=tcp_arg, help="connect over TCP")
    add_token_options(v, allow_inline=True)
    v.add_argument(
        "--model", metavar="FILE", type=Path, help="OBJ/STL/PLY/GLB model instead of the cube"
    )
    v.add_argument(
        "--fps", type=parse_fps, default=60.0, help="frame-rate cap (default 60; 0 = vsync only)"
    )
    v.add_argument(
        "--size", type=parse_size, default=(960, 720), help="window size WxH (default 960x720)"
    )
    v.add_argument(
        "--local",
        action="store_true",
        help="no daemon: the mouse drives a local controller, on the scene of the "
        "configuration (the usual layers, or --config)",
    )
    v.add_argument(
        "--config", type=Path, metavar="FILE", help="--local: the configuration file (TOML)"
    )
    v.add_argument("--no-vsync", action="store_true", help="do not wait for vertical sync")
    v.add_argument("--no-hud", action="store_true", help="start with the HUD hidden (h toggles)")
    v.add_argument("--connect-timeout", type=float, default=5.0, help="seconds (default 5)")
    v.set_defaults(func=run_view)

    r = sub.add_parser(
        "render",
        description=(
            "Render poses (JSON lines as the stream writes them, or a trackballd log with pose "
            "records) to OUT: an animated GIF when it ends in .gif, else a directory of numbered "
            "PNGs. Frames are sampled from the poses' timestamps every 1/FPS seconds, each "
            "showing the newest pose of every target. Needs no display (EGL)."
        ),
    )
    r.add_argument(
        "poses",
        metavar="POSES",
        type=Path,
        help="pose file (.jsonl), or a recording to replay first (log, hid-recorder, ...)",
    )
    r.add_argument("--out", required=True, type=Path, help="out.gif or a directory for PNG frames")
    r.add_argument("--size", type=parse_size, default=(640, 480), help="WxH (default 640x480)")
    r.add_argument("--fps", type=parse_fps, default=30.0, help="frames per second (default 30)")
    r.add_argument(
        "--model", metavar="FILE", type=Path, help="OBJ/STL/PLY/GLB model instead of the cube"
    )
    r.add_argument("--no-hud", action="store_true", help="no text overlay")
    r.add_argument("--no-sphere", action="store_true", help="no arcball circle")
    r.add_argument("--samples", type=int, default=0, choices=(0, 2, 4, 8), help="MSAA samples")
    r.add_argument(
        "--config",
        metavar="FILE",
        help="for a recording of readings: replay it with this configuration (its mapping "
        "and device profiles, e.g. a dedicated trackball's) instead of the one recorded",
    )
    r.set_defaults(func=run_render)


def local_scene(config_path: Path | None) -> Any:
    """`view --local`'s pipeline config: the scene (eye, objects, target) and mapping the
    daemon would use, from the same configuration layers."""
    from ..config import load_config

    return load_config(config_path).pipeline_config()


def run_view(args: argparse.Namespace) -> int:
    from ..viewer.scene import default_scene, model_scene
    from ..viewer.window import ViewerWindow, has_display

    if not has_display():
        raise TrackballdError(
            "no display (DISPLAY / WAYLAND_DISPLAY unset); "
            "'trackballd render POSES --out out.gif' renders without one"
        )
    if args.socket and args.tcp:
        raise ConfigError("give --socket or --tcp, not both")
    source: object
    if args.local:
        from ..viewer.local import LocalSource

        config = local_scene(args.config)
        source = LocalSource(config)
        objects = config.objects
    else:
        source = _stream_source(args)
        objects = None
    scene = model_scene(args.model, objects) if args.model else default_scene(objects)
    win = ViewerWindow(
        source,  # type: ignore[arg-type]
        scene,
        size=args.size,
        fps=args.fps,
        vsync=not args.no_vsync,
        show_hud=not args.no_hud,
        title="trackballd (local)" if args.local else "trackballd",
    )
    try:
        with win:
            win.run()
    finally:
        source.close()  # type: ignore[attr-defined]
    return 0


def _stream_source(args: argparse.Namespace) -> object:
    # Integration point with the stream layer's client.
    from ..stream import PoseClient
    from ..viewer.sources import StreamSource

    # A window shows one pose per frame: ask the daemon for no more than that.
    client = PoseClient(
        args.socket,
        tcp=args.tcp,
        token=read_token(args),
        reconnect=True,
        max_rate_hz=max(1, round(args.fps)) if args.fps else 0,
    )
    client.connect(args.connect_timeout)
    name = f"tcp {args.tcp[0]}:{args.tcp[1]}" if args.tcp else (args.socket or "daemon")
    return StreamSource(client, name=name)


def poses_to_render(path: str, read_poses: Any, config_path: str | None = None) -> list[Any]:
    """Poses from a pose file (`tail --json`, `replay --out`), or from a recording's pose
    records; a recording without poses (a hid-recorder or serialrec file, a log of
    readings only) is replayed offline through the pipeline first."""
    from ..devices.formats.logfile import is_trackballd_log

    first = ""
    with contextlib.suppress(OSError, UnicodeDecodeError), open(path, encoding="utf-8") as f:
        first = f.readline()
    want = (
        "want pose JSON lines (what 'trackballd tail --json' and 'trackballd replay LOG "
        "--out FILE.jsonl' write) or a recording to replay"
    )
    if os.path.isfile(path) and os.path.getsize(path) == 0:
        raise LogFormatError(f"the file is empty; {want}", path=path)
    if first.lstrip().startswith("{") and config_path is None:
        try:
            return list(read_poses(path))
        except LogFormatError as e:
            if not is_trackballd_log(first) or "no pose" not in str(e):
                raise
    try:
        return replay_poses(path, config_path)
    except LogFormatError as e:
        if "not a recording" in str(e):
            raise LogFormatError(f"neither poses nor a recording; {want}", path=path) from None
        raise


def render_homes(path: str, config_path: str | None) -> Any:
    """The scene's pipeline config for `render`: --config's, else a recording's header
    (a trackballd log carries the daemon's), else None (a pose file has no scene)."""
    from ..devices.formats.replay import open_recording
    from .record_cmds import replay_config

    try:
        rec = open_recording(path)
    except (LogFormatError, OSError):
        return None  # pose JSON lines: no header
    if config_path is None and rec.meta.get("pipeline_config") is None:
        return None
    return replay_config(rec, config_path)[0]


def replay_poses(path: str, config_path: str | None = None) -> list[Any]:
    from ..devices.formats.replay import open_recording
    from ..record.replayer import Replayer
    from .record_cmds import replay_config

    class _Collect:
        def __init__(self) -> None:
            self.poses: list[Any] = []

        def add_poses(self, poses: list[Any]) -> None:
            self.poses.extend(poses)

        def add_batch(self, pb: Any) -> None:
            self.poses.extend(pb.to_poses())

        def close(self) -> None:
            pass

    rec = open_recording(path)
    config, source = replay_config(rec, config_path)
    sink = _Collect()
    Replayer(rec, config).run_offline(sink)
    if not sink.poses:
        raise LogFormatError(
            f"replaying it with {source} gives no poses: no drag under that mapping; pass "
            "--config FILE with the mapping the device is used with (docs/config.md)",
            path=path,
        )
    return sink.poses


def run_render(args: argparse.Namespace) -> int:
    import dataclasses

    from ..viewer.headless import check_frames_out
    from ..viewer.playback import read_poses
    from ..viewer.render import render_poses
    from ..viewer.scene import default_scene, model_scene

    if args.fps <= 0:
        raise ConfigError("--fps must be positive for render")
    check_frames_out(args.out)
    poses = poses_to_render(str(args.poses), read_poses, config_path=args.config)
    scene = model_scene(args.model) if args.model else default_scene()
    home = render_homes(str(args.poses), args.config)
    if home is not None:  # the eye and objects the recording's daemon had, moved or not
        scene = dataclasses.replace(scene, eye=home.eye, objects=home.objects)
    n = render_poses(
        poses,
        args.out,
        size=args.size,
        fps=args.fps,
        scene=scene,
        hud=not args.no_hud,
        sphere=not args.no_sphere,
        samples=args.samples,
        progress=sys.stderr,
    )
    kind = "GIF" if str(args.out).lower().endswith(".gif") else "PNG frames"
    print(f"wrote {n} frames ({kind}) to {args.out}")
    return 0
