"""`trackballd record` and `trackballd replay` (docs/recording.md).

    trackballd record [DEVICE_URL] -o FILE [--duration S] [--format auto|log|hid|serial]
    trackballd replay LOG [--speed X|max] [--out poses.jsonl|poses.npz|-] [--skip-bad]
                          [--config FILE] [--engine auto|batch|feed] [--check]
                          [--parallel auto|on|off]

`record` reads the device (default: the simulated one) until Ctrl-C, SIGTERM
or `--duration`. `replay` plays any recording (trackballd log, hid-recorder,
serialrec) through the pipeline: paced to stdout by default, as fast as
possible with `--speed max` or `--out FILE`.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress

from ..devices.formats import DEFAULT_MAX_PAUSE_MS
from ..errors import ConfigError

TYPE_CHECKING = False  # not typing's, as in main.py
if TYPE_CHECKING:
    from typing import IO, Any

    from ..controller import PipelineConfig
    from ..devices.formats.replay import Recording
    from ..devices.readings import DeviceInfo

DEFAULT_RECORD_URL = "sim://demo"


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser(
        "record",
        description=(
            "Read a device until Ctrl-C, SIGTERM or --duration and record it. The trackballd "
            "log (default) holds the decoded readings, the poses the pipeline made of them and "
            "the pipeline's config, so 'trackballd replay' reproduces the poses bit for bit. "
            "--format hid writes the raw reports in hid-recorder text (hid-tools, libinput bug "
            "reports); --format serial the raw bytes of a serial mouse (serialrec)."
        ),
    )
    r.add_argument(
        "device",
        nargs="?",
        default=DEFAULT_RECORD_URL,
        metavar="DEVICE_URL",
        help=f"hid://, serial://, evdev://, sim:// or replay:// URL (default {DEFAULT_RECORD_URL})",
    )
    r.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="FILE",
        help="file to write (strftime %%Y%%m%%d-%%H%%M%%S placeholders are filled in); "
        "an existing file is not replaced unless --overwrite",
    )
    r.add_argument("--overwrite", action="store_true", help="replace FILE if it exists")
    r.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    r.add_argument(
        "--format",
        choices=("auto", "log", "hid", "serial", "evemu"),
        default="auto",
        help="auto (default): by the extension (.hid, .serialrec, .evemu), else the trackballd "
        "log; evemu: the events of an evdev:// device as evemu-record writes them",
    )
    r.add_argument("--config", default=None, metavar="FILE", help="config file (mappings, scene)")
    r.add_argument("--id", default=None, help="the device id to record under (default: its URL)")
    r.add_argument(
        "--readable",
        action="store_true",
        help="one JSON object per reading and pose (default: compact blocks, ~4x smaller "
        "and ~25x faster to replay)",
    )
    r.add_argument(
        "--status-every",
        type=float,
        default=None,
        metavar="S",
        help="print a status line on stderr every S seconds (default: 1 s on a terminal)",
    )
    r.set_defaults(func=run_record)

    p = sub.add_parser(
        "replay",
        description=(
            "Replay a trackballd log, a hid-recorder file or a serialrec file through the "
            "pipeline and write the poses as JSON lines. Without --out the poses go to stdout "
            "at the recorded pace; --out FILE (.jsonl, or .npz for NumPy arrays) replays "
            "offline as fast as possible. A log is replayed with the pipeline config recorded "
            "in it unless --config is given."
        ),
    )
    p.add_argument("log", metavar="LOG", help="the recording")
    p.add_argument(
        "--speed",
        default=None,
        help="1 = real time (default without --out), 2.5, ..., or max (default with --out)",
    )
    p.add_argument(
        "--out", default=None, metavar="FILE", help="pose file (.jsonl or .npz; - = stdout)"
    )
    p.add_argument("--skip-bad", action="store_true", help="skip bad lines (counted) and go on")
    p.add_argument("--config", default=None, metavar="FILE", help="use this config, not the log's")
    p.add_argument(
        "--engine",
        choices=("auto", "batch", "feed"),
        default="auto",
        help="offline: auto (batch path where it equals feed bit for bit), batch, feed",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="compare the poses with those recorded in LOG, bit for bit; exit 1 if they differ",
    )
    p.add_argument(
        "--max-pause-ms",
        type=float,
        default=DEFAULT_MAX_PAUSE_MS,
        help=f"paced: cap recorded pauses at this (default {DEFAULT_MAX_PAUSE_MS:g}; 0 = no cap)",
    )
    p.add_argument(
        "--parallel",
        choices=("auto", "on", "off"),
        default="auto",
        help="offline: parse the log in a second process while this one runs the pipeline "
        "(writing .npz, it also takes part of the pipeline's vector work; auto, the default: "
        "for a log of 4 MB or more unless the cores are busy); the poses are the same either "
        "way",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run_replay)


# ----- shared ---------------------------------------------------------------------------


def _load_config(path: str | None) -> Any:
    from pathlib import Path

    from ..config import load_config

    return load_config(Path(path) if path else None)


@contextmanager
def _stop_on_signals(stop: Callable[[], None]) -> Iterator[list[int]]:
    """SIGTERM and SIGINT end the loop cleanly (the file is flushed and closed); the
    list yielded holds the signals that came."""
    got: list[int] = []

    def handler(sig: int, _frame: Any) -> None:
        got.append(sig)
        stop()

    old = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        with suppress(ValueError):  # not the main thread (main() called from a thread)
            old[sig] = signal.signal(sig, handler)
    try:
        yield got
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


# ----- record ---------------------------------------------------------------------------


def run_record(args: argparse.Namespace) -> int:
    from ..config import derived_device_id
    from ..record.capture import Capture, CaptureStats

    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration {args.duration}: must be > 0 seconds")
    from ..record.recorder import recording_path

    output = recording_path(args.output, overwrite=args.overwrite)
    cfg = _load_config(args.config)
    url = args.device
    device_id = args.id
    if device_id is None:
        entry = next((d for d in cfg.devices if d.url == url), None)
        device_id = entry.device_id if entry is not None else derived_device_id(url)

    def pipeline_config(info: DeviceInfo) -> PipelineConfig:
        known = {info.device_id: (info.vid, info.pid)} if (info.vid or info.pid) else {}
        pc: PipelineConfig = cfg.pipeline_config(known)
        return pc

    cap = Capture(
        url,
        output,
        args.format,
        device_id=device_id,
        pipeline_config=pipeline_config,
        compact=not args.readable,
    )
    tty = sys.stderr.isatty()
    every = args.status_every if args.status_every is not None else (1.0 if tty else None)

    def status(st: CaptureStats) -> None:
        what = f"{st.raw} raw chunk(s)" if st.format != "log" else f"{st.poses} poses"
        line = f"recording {st.path}: {st.elapsed_s:.1f} s, {st.readings} readings, {what}"
        if tty and args.status_every is None:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    print(f"recording {url} ({cap.format}) to {output}; Ctrl-C stops", file=sys.stderr)
    with _stop_on_signals(cap.stop):
        st = cap.run(
            args.duration,
            on_status=status if every else None,
            status_every_s=every or 1.0,
        )
    if tty and every and args.status_every is None:
        print(file=sys.stderr)
    what = f"{st.raw} raw chunk(s)" if st.format != "log" else f"{st.poses} poses"
    print(
        f"recorded {st.readings} readings and {what} in {st.elapsed_s:.1f} s to {st.path}",
        file=sys.stderr,
    )
    return 0


# ----- replay ---------------------------------------------------------------------------


def replay_config(rec: Recording, config_path: str | None) -> tuple[PipelineConfig, str]:
    """The pipeline config to replay with, and where it came from."""
    known = {d.device_id: (d.vid, d.pid) for d in rec.devices if d.vid or d.pid}
    if config_path is not None:
        pc: PipelineConfig = _load_config(config_path).pipeline_config(known)
        return pc, f"--config {config_path}"
    recorded = rec.meta.get("pipeline_config")
    if recorded is not None:
        from ..record.configjson import pipeline_config_from_json

        return pipeline_config_from_json(recorded, rec.path), "the recording's header"
    pc = _load_config(None).pipeline_config(known)
    return pc, "the configuration files (the recording has none)"


class _Progress:
    """A one-line progress bar on a terminal, redrawn at most 10 times a second."""

    def __init__(self, stream: IO[str], label: str) -> None:
        self.stream = stream
        self.label = label
        self.t0 = time.monotonic()
        self.last = 0.0
        self.shown = False

    def __call__(self, fraction: float, readings: int) -> None:
        now = time.monotonic()
        if now - self.last < 0.1 and fraction < 1.0:
            return
        self.last = now
        width = 24
        full = round(fraction * width)
        rate = readings / max(now - self.t0, 1e-9)
        eta = (now - self.t0) * (1 - fraction) / fraction if fraction > 0 else 0.0
        bar = "#" * full + "." * (width - full)
        self.stream.write(
            f"\r{self.label} [{bar}] {fraction * 100:5.1f}%  {readings / 1e6:.2f} M readings  "
            f"{rate / 1e6:.2f} M/s  ETA {eta:.0f} s "
        )
        self.stream.flush()
        self.shown = True

    def done(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()


def run_replay(args: argparse.Namespace) -> int:
    if "numpy" not in sys.modules:
        # The replay calls no BLAS routine (its numpy is elementwise), and OpenBLAS's
        # thread per core, started when numpy is imported, spun ~0.09 s of CPU on the
        # other core through the imports (docs/architecture.md).
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from ..devices.formats.replay import open_recording, parse_speed
    from ..record.replayer import (
        JsonlPoseSink,
        MemorySink,
        NpzPoseSink,
        PoseColumns,
        PoseSink,
        Replayer,
        TeeSink,
        compare_poses,
    )

    try:
        speed = None if args.speed is None else parse_speed(args.speed)
    except ValueError as e:
        raise ConfigError(f"--speed: {e}") from None
    if args.max_pause_ms < 0:
        raise ConfigError("--max-pause-ms must be >= 0")
    # every file is closed and stdout flushed before the command returns: no need for the
    # interpreter to free an hour's poses one array at a time (main._exit_now)
    args.exit_now = True
    if args.speed is None:
        speed = None if args.out is not None else 1.0
    rec = open_recording(args.log, skip_bad=args.skip_bad)
    config, source = replay_config(rec, args.config)
    if args.check and rec.format != "log":
        raise ConfigError(f"--check needs a trackballd log with poses; {args.log} is {rec.format}")

    out_file: IO[str] | None = None
    sink: PoseSink
    if args.out is None or args.out == "-":
        sink = JsonlPoseSink(sys.stdout, flush_each=speed is not None)
    elif args.out.endswith(".npz"):
        sink = NpzPoseSink(args.out)
    else:
        try:
            out_file = open(args.out, "w", encoding="utf-8")  # noqa: SIM115
        except OSError as e:
            raise ConfigError(f"--out {args.out}: {e.strerror}") from None
        sink = JsonlPoseSink(out_file, close_out=True)
    replayed = MemorySink() if args.check else None
    recorded = PoseColumns() if args.check else None
    if replayed is not None:
        sink = TeeSink(sink, replayed)

    progress = None
    if speed is None and not args.no_progress and sys.stderr.isatty():
        progress = _Progress(sys.stderr, os.path.basename(args.log))
    rp = Replayer(rec, config, engine=args.engine, recorded=recorded, progress=progress)
    stopped: list[int] = []
    try:
        with _stop_on_signals(lambda: None) as stopped:
            if speed is None:
                par = args.parallel
                overlap: bool | str = (
                    False if par == "off" else "process" if par == "on" else "auto"
                )
                st = rp.run_offline(sink, should_stop=lambda: bool(stopped), overlap=overlap)
            else:
                mp = round(args.max_pause_ms * 1e6) if args.max_pause_ms > 0 else None
                st = rp.run_paced(
                    sink, speed=speed, max_pause_ns=mp, should_stop=lambda: bool(stopped)
                )
    finally:
        if progress is not None:
            progress.done()
        with suppress(BrokenPipeError):
            sink.close()
    err = sys.stderr
    where = f" to {args.out}" if args.out not in (None, "-") else ""
    path_note = ""
    if speed is None:
        path_note = f" (batch path {st.batched}, feed {st.fed})"
    interrupted = ""
    if stopped:
        interrupted = f"interrupted by {signal.Signals(stopped[0]).name}: "
    print(
        f"{interrupted}replayed {st.readings} readings and {st.controls} control(s) -> "
        f"{st.poses} poses{where} in {st.elapsed_s:.2f} s{path_note}; config from {source}",
        file=err,
    )
    if st.skipped:
        lines = ", ".join(str(n) for n, _ in st.skipped[:10])
        more = "" if len(st.skipped) <= 10 else f" and {len(st.skipped) - 10} more"
        print(
            f"skipped {len(st.skipped)} bad line(s) of {args.log}: line {lines}{more} "
            f"(first: {st.skipped[0][1]})",
            file=err,
        )
    if st.bad_reports:
        print(
            f"{st.bad_reports} report(s) did not fit the descriptor and were skipped "
            f"({rec.stats.first_bad_report})",
            file=err,
        )
    if st.feed_errors:
        print(f"{st.feed_errors} reading(s) rejected by the pipeline were skipped", file=err)
    if stopped:
        # The shell's convention (128 + the signal): a script sees the replay did not
        # finish (and a --check of half the poses would only mislead).
        return 128 + stopped[0]
    if recorded is not None and replayed is not None:
        n, _i, what = compare_poses(replayed.columns, recorded)
        if st.recorded_poses == 0:
            print(f"check: {args.log} holds no poses to compare with", file=err)
            return 1
        if n:
            print(f"check: {n} of {st.recorded_poses} poses differ; first: {what}", file=err)
            return 1
        print(f"check: all {st.recorded_poses} poses identical to the recording", file=err)
    return 0


__all__ = ["register", "replay_config", "run_record", "run_replay"]
