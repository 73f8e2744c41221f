"""Recordings as input: read any of the three formats, and `replay://` as a device source.

    replay:///abs/path/to/run.jsonl?speed=1&loop=0&max_pause_ms=1000
    replay://relative/path.hid?speed=max
    replay://capture.serialrec?speed=2.5&device=sim://demo

Formats (`detect_format` tells them apart by their first lines; docs/recording.md):
- the trackballd log (`logfile.py`): decoded readings, controls and poses;
- hid-recorder text (`hidrecorder.py`, from hid-tools, libinput bug reports or
  `trackballd record --format hid`): each device's reports are decoded by our
  HID decoder built from the file's `R:` descriptor (and the profile of its
  VID:PID), one report at a time;
- serialrec (`serialrec.py`): raw serial bytes fed to the protocol's decoder
  in the chunks and at the times they arrived;
- evemu and libinput record (`evdev/evemu.py`, `evdev/librecord.py`): evdev events
  through the evdev decoder, built from the file's capability bits and absinfo.

`open_recording(path)` validates the file's head and returns a `Recording`
whose `records()` yields (line, record) in file order, with the recorded
timestamps; readings keep their original device ids.

The device (`ReplayDevice`) yields the readings only (a log's control records
and poses are not input: the daemon's pipeline takes controls from its own
clients). Timestamps are re-based so the first reading is stamped "now";
recorded gaps longer than `max_pause_ms` are shortened to it (0: no cap);
with `speed=X` the gaps are divided by X and every reading is handed out
when the clock reaches its new stamp; with `speed=max` readings come as fast
as `read()` is called, stamped with the (capped) recorded spacing. `loop=1`
starts over at the end (a `connected` status first, so a drag held at the
end of the file does not carry over); otherwise the end is reported once as
a `stale` status and the device then idles. Several devices in one file:
the first keeps the device id, the others become `ID/original-id`;
`device=ORIG` replays only that one.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

from ...errors import DescriptorError, DeviceError, LogFormatError, ReportError, UnsupportedDevice
from ..base import Clock, SystemClock
from ..readings import DeviceInfo, DeviceStatus, Reading, Status
from . import DEFAULT_MAX_PAUSE_MS
from .logfile import (
    Block,
    ControlRecord,
    LogReadStats,
    PoseRecord,
    Record,
    RelRun,
    is_trackballd_log,
    iter_log,
    iter_log_file,
)

# hid-recorder and serialrec are read only when a file is one, and URLs only for the
# replay:// device: imported where they are used (an offline replay's start-up is ~10 ms
# shorter without them)
TYPE_CHECKING = False  # not typing's: see trackballd._lazy
if TYPE_CHECKING:
    from ..urls import DeviceURL
    from .hidrecorder import HidRecording, HidRecordingDevice
    from .serialrec import SerialRecording

log = logging.getLogger(__name__)

FORMATS = ("log", "hid", "serial", "evemu", "libinput")
URL_OPTIONS = ("speed", "loop", "max_pause_ms", "device", "skip_bad")
_MAX_BATCH = 4096  # readings one read() hands out at speed=max
_HID_TAGS = frozenset("DRNPIE")


# ----- formats ---------------------------------------------------------------------


def detect_format(path: str | os.PathLike[str], head: str | None = None) -> str:
    """'log', 'hid', 'serial', 'evemu' or 'libinput' from the file's first lines.
    Raises `LogFormatError`."""
    p = str(path)
    if head is None:
        try:
            with open(p, encoding="utf-8", errors="replace") as f:
                head = f.read(65536)
        except OSError as e:
            raise LogFormatError(f"cannot read: {e.strerror}", p) from None
    first = head.split("\n", 1)[0]
    if first.lstrip().startswith("{"):
        if is_trackballd_log(first):
            return "log"
        # a JSON first line that is not our header: let the log reader say why
        return "log"
    from .serialrec import is_serial_recording

    if is_serial_recording(head):
        return "serial"
    from .evdevrec import sniff  # evemu and libinput record: before hid (E:, N:, I:)

    evdev_fmt = sniff(head)
    if evdev_fmt is not None:
        return evdev_fmt
    for raw in head.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        tag, sep, _ = line.partition(":")
        if sep and tag in _HID_TAGS:
            return "hid"
        break
    raise LogFormatError(
        "not a recording: want a trackballd log (JSON header line), a hid-recorder file "
        "(R:/N:/I:/E: lines), a serialrec file (F: trackballd-serialrec), an evemu file "
        "(# EVEMU, B:/A:/E: lines) or a libinput record file (version:, devices:)",
        p,
        1,
    )


@dataclass
class ReadStats:
    """What reading a recording skipped: bad lines (with --skip-bad) and undecodable reports."""

    records: int = 0
    skipped: list[tuple[int, str]] = field(default_factory=list)
    bad_reports: int = 0
    first_bad_report: str = ""

    def bad_report(self, line: int, why: str) -> None:
        self.bad_reports += 1
        if self.bad_reports == 1:
            self.first_bad_report = f"line {line}: {why}"


@dataclass
class Recording:
    """An opened recording: what its head says, and its records (re-read on every call)."""

    path: str
    format: str
    meta: dict[str, Any]
    devices: list[DeviceInfo]
    stats: ReadStats
    _records: Callable[[], Iterator[tuple[int, Record]]]
    _items: Callable[[bool], Iterator[tuple[int, Record | Block | RelRun]]] | None = None
    _fraction: Callable[[], float] = lambda: 0.0

    def fraction(self) -> float:
        """How far the last `records()` / `items()` pass has got, 0..1 (for progress bars)."""
        return self._fraction()

    def records(self) -> Iterator[tuple[int, Record]]:
        """(line, record) in file order, with the recorded timestamps and device ids."""
        return self._records()

    def items(self, *, runs: bool = False) -> Iterator[tuple[int, Record | Block | RelRun]]:
        """As `records`, but a log's blocks stay packed (for the fast offline path); with
        `runs`, consecutive `rels` blocks of one device come as one `RelRun`."""
        if self._items is not None:
            return self._items(runs)
        return iter(self._records())


def open_recording(
    path: str | os.PathLike[str], *, skip_bad: bool = False, fmt: str = "auto"
) -> Recording:
    """Open any recording. Errors (unknown format or version, a bad head) raise
    `LogFormatError` naming the file and line; bad lines later raise it when reached
    (or, with `skip_bad`, are counted in `recording.stats.skipped`)."""
    p = str(path)
    if fmt == "auto":
        fmt = detect_format(p)
    if fmt == "log":
        return _open_log(p, skip_bad)
    if fmt == "hid":
        return _open_hid(p, skip_bad)
    if fmt == "serial":
        return _open_serial(p, skip_bad)
    if fmt in ("evemu", "libinput"):
        from .evdevrec import open_evdev_recording

        return open_evdev_recording(p, _read_text(p), fmt, skip_bad=skip_bad)
    raise LogFormatError(f"unknown recording format {fmt!r} (use {', '.join(FORMATS)})", p)


def _read_text(path: str) -> str:
    try:
        with open(path, encoding="utf-8", errors="strict") as f:
            return f.read()
    except UnicodeDecodeError as e:
        raise LogFormatError(f"not a text file (bad UTF-8 at byte {e.start})", path) from None
    except OSError as e:
        raise LogFormatError(f"cannot read: {e.strerror}", path) from None


def _log_lines(path: str, done: list[int] | None = None) -> Iterator[str]:
    try:
        f = open(path, encoding="utf-8", errors="replace", newline="\n")  # noqa: SIM115
    except OSError as e:
        raise LogFormatError(f"cannot read: {e.strerror}", path) from None
    with f:
        if done is None:
            yield from f
            return
        done[0] = 0
        for line in f:
            done[0] += len(line)
            yield line


def _open_log(path: str, skip_bad: bool) -> Recording:
    stats = ReadStats()
    head = _log_lines(path)
    try:
        header, _ = iter_log(head, path)  # validates the header now
    finally:
        head.close()  # type: ignore[attr-defined]
    meta = header.get("meta", {})
    devices = []
    for d in meta.get("devices", []) if isinstance(meta.get("devices"), list) else []:
        if isinstance(d, dict) and isinstance(d.get("id"), str):
            devices.append(
                DeviceInfo(
                    d["id"],
                    str(d.get("name", d["id"])),
                    str(d.get("kind", "unknown")),
                    vid=int(d.get("vid", 0) or 0),
                    pid=int(d.get("pid", 0) or 0),
                    url=str(d.get("url", "")),
                )
            )

    done = [0]
    try:
        size = max(1, os.path.getsize(path))
    except OSError:
        size = 1

    def records() -> Iterator[tuple[int, Record]]:
        ls = LogReadStats()
        stats.skipped = ls.skipped  # filled as lines are skipped (a forked parser sends them)
        _, recs = iter_log(_log_lines(path, done), path, skip_bad=skip_bad, stats=ls)
        try:
            yield from recs
        finally:
            stats.records, stats.skipped = ls.records, ls.skipped

    def items(runs: bool = False) -> Iterator[tuple[int, Record | Block | RelRun]]:
        ls = LogReadStats()
        stats.skipped = ls.skipped
        try:
            f = open(path, "rb")  # noqa: SIM115
        except OSError as e:
            raise LogFormatError(f"cannot read: {e.strerror}", path) from None
        done[0] = 0
        with f:
            _, recs = iter_log_file(f, path, skip_bad=skip_bad, stats=ls, done=done, runs=runs)
            try:
                yield from recs
            finally:
                stats.records, stats.skipped = ls.records, ls.skipped

    return Recording(
        path, "log", meta, devices, stats, records, items, lambda: min(1.0, done[0] / size)
    )


def hid_device_id(dev: HidRecordingDevice, taken: set[str]) -> str:
    base = f"hid://{dev.vid:04x}:{dev.pid:04x}"
    did = base
    n = 1
    while did in taken:
        did = f"{base}#{n}"
        n += 1
    taken.add(did)
    return did


def _open_hid(path: str, skip_bad: bool) -> Recording:
    # imported here: the HID decoder is only needed for HID recordings
    from ..hid.decoder import KIND_NONE, HidDecoder
    from ..hid.descriptor import ReportDescriptor
    from ..hid.profiles import profile_for
    from .hidrecorder import parse_hid_recording

    text = _read_text(path)
    stats = ReadStats()
    rec: HidRecording = parse_hid_recording(text, path, skip_bad=skip_bad)
    stats.skipped = list(rec.skipped)
    taken: set[str] = set()
    plan: list[tuple[HidRecordingDevice, str, bytes]] = []
    infos: list[DeviceInfo] = []
    for d in rec.devices:
        if not d.events:
            continue  # a device listed without events (e.g. the keyboard of a combo)
        if not d.descriptor:
            raise LogFormatError(
                f"device {d.number} has {len(d.events)} event(s) but no 'R:' descriptor line",
                path,
                d.events[0].line,
            )
        try:
            desc = ReportDescriptor.from_bytes(d.descriptor)
        except DescriptorError as e:
            raise LogFormatError(
                f"malformed report descriptor: {e}", path, d.descriptor_line or None
            ) from None
        did = hid_device_id(d, taken)
        kind = HidDecoder(desc, profile=profile_for(d.vid, d.pid)).classification.decodable_kind
        infos.append(
            DeviceInfo(
                did,
                d.name or did,
                kind if kind != KIND_NONE else "unknown",
                vid=d.vid,
                pid=d.pid,
                url=did,
            )
        )
        plan.append((d, did, d.descriptor))
    if not plan:
        raise LogFormatError("no input events (no 'E:' lines)", path)
    n_lines = text.count("\n") + (0 if text.endswith("\n") else 1)
    cut_last = not text.endswith("\n")
    pos = [0]

    def records() -> Iterator[tuple[int, Record]]:
        events = []
        decoders = {}
        for d, did, desc_bytes in plan:
            decoders[did] = HidDecoder(
                ReportDescriptor.from_bytes(desc_bytes),
                device_id=did,
                profile=profile_for(d.vid, d.pid),
            )
            events += [(e.line, e, did) for e in d.events]
        events.sort(key=lambda x: x[0])
        stats.records = 0
        for line, e, did in events:
            pos[0] = line
            if len(e.data) != e.declared_len:
                why = f"E: declares {e.declared_len} bytes but has {len(e.data)}"
                if cut_last and line == n_lines:
                    why = f"truncated last line ({why}); the recording was cut off"
                if not skip_bad:
                    raise LogFormatError(why + "; --skip-bad replays the rest", path, line)
                stats.skipped.append((line, why))
                continue
            try:
                out = decoders[did].feed(e.data, e.t_ns)
            except ReportError as ex:
                # as the live backend does: a report that does not fit is counted, not fatal
                stats.bad_report(line, str(ex))
                continue
            for r in out:
                stats.records += 1
                yield line, r

    meta = {"hid_comments": rec.devices[0].comments}
    return Recording(
        path, "hid", meta, infos, stats, records, None, lambda: min(1.0, pos[0] / max(1, n_lines))
    )


_BOOL_OPTS = ("mask7", "mshack", "hwheel")
_FLOAT_OPTS = ("resync_ms",)
_INT_OPTS = ("max_line", "packet_bytes")


def _serial_options(rec: SerialRecording, path: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in rec.options.items():
        try:
            if k in _BOOL_OPTS:
                if v not in ("0", "1"):
                    raise ValueError
                out[k] = v == "1"
            elif k in _FLOAT_OPTS:
                out[k] = float(v)
            elif k in _INT_OPTS:
                out[k] = int(v)
            else:
                out[k] = v
        except ValueError:
            raise LogFormatError(f"O: bad value {k}={v!r}", path) from None
    return out


def _open_serial(path: str, skip_bad: bool) -> Recording:
    from ..serial.decoders import decoder_for
    from .serialrec import parse_serial_recording

    text = _read_text(path)
    rec = parse_serial_recording(text, path, skip_bad=skip_bad)
    stats = ReadStats(skipped=list(rec.skipped))
    opts = _serial_options(rec, path)
    did = rec.url.split("?", 1)[0] if rec.url else "serial"
    try:
        decoder_for(rec.protocol, device_id=did, **opts)
    except DeviceError as e:
        raise LogFormatError(str(e), path) from None
    info = DeviceInfo(did, rec.name or f"serial {rec.protocol} mouse", "relative", url=rec.url)
    pos = [0]

    def records() -> Iterator[tuple[int, Record]]:
        dec = decoder_for(rec.protocol, device_id=did, **opts)
        stats.records = 0
        for c in rec.chunks:
            pos[0] = c.line
            for r in dec.feed(c.data, c.t_ns):
                stats.records += 1
                yield c.line, r

    meta = {"protocol": rec.protocol, "url": rec.url, "options": dict(rec.options)}
    last = rec.chunks[-1].line if rec.chunks else 1
    return Recording(
        path, "serial", meta, [info], stats, records, None, lambda: min(1.0, pos[0] / last)
    )


# ----- pacing --------------------------------------------------------------------------


class Pacer:
    """Recorded times -> replay times: the first at `start_ns`, each recorded gap capped at
    `max_pause_ns` (None: uncapped) and divided by `speed` (None: "max", not scaled).

    Time going backwards in a file (a merged recording) counts as no gap, so the
    replay's stamps never decrease.
    """

    def __init__(self, start_ns: int, speed: float | None = 1.0, max_pause_ns: int | None = None):
        if speed is not None and not (speed > 0.0 and math.isfinite(speed)):
            raise ValueError(f"speed must be a positive number or max, got {speed!r}")
        self.start_ns = start_ns
        self.speed = speed
        self.max_pause_ns = max_pause_ns
        self._prev: int | None = None
        self.elapsed_ns = 0  # recorded time so far, pauses capped

    def restart(self, gap_ns: int = 0) -> None:
        """The next recorded time starts a new pass `gap_ns` (recorded time) after the last."""
        self._prev = None
        self.elapsed_ns += max(0, gap_ns)

    def stamp(self, t_ns: int) -> int:
        """The replay timestamp of a record recorded at `t_ns` (call in file order)."""
        if self._prev is not None:
            gap = t_ns - self._prev
            if gap > 0:
                if self.max_pause_ns is not None and gap > self.max_pause_ns:
                    gap = self.max_pause_ns
                self.elapsed_ns += gap
        self._prev = t_ns
        if self.speed is None or self.speed == 1.0:
            return self.start_ns + self.elapsed_ns
        return self.start_ns + round(self.elapsed_ns / self.speed)


def parse_speed(value: str) -> float | None:
    """'1', '2.5', 'max' -> 1.0, 2.5, None. Raises ValueError."""
    v = value.strip().lower()
    if v in ("max", "inf"):
        return None
    try:
        s = float(v)
    except ValueError:
        raise ValueError(f"speed must be a positive number or max, got {value!r}") from None
    if not (s > 0.0 and math.isfinite(s)):
        raise ValueError(f"speed must be a positive number or max, got {value!r}")
    return s


# ----- the device ------------------------------------------------------------------------


class ReplayDevice:
    """A recording played back as a `Device` (see the module docstring). One thread."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        device_id: str = "replay",
        *,
        speed: float | None = 1.0,
        loop: bool = False,
        max_pause_ms: float = DEFAULT_MAX_PAUSE_MS,
        source_device: str | None = None,
        skip_bad: bool = False,
        clock: Clock | None = None,
        url: str = "",
    ) -> None:
        if speed is not None and not (speed > 0.0 and math.isfinite(speed)):
            raise DeviceError(f"replay speed must be a positive number or max, got {speed!r}")
        if not (max_pause_ms >= 0.0 and math.isfinite(max_pause_ms)):
            raise DeviceError(f"max_pause_ms must be >= 0, got {max_pause_ms!r}")
        self.path = str(path)
        self.device_id = device_id
        self.speed = speed
        self.loop = loop
        self.max_pause_ns = round(max_pause_ms * 1e6) if max_pause_ms > 0 else None
        self.source_device = source_device
        self.skip_bad = skip_bad
        self.clock: Clock = clock or SystemClock()
        self.url = url or f"replay://{self.path}"
        self.recording: Recording | None = None
        self._it: Iterator[tuple[int, Record]] | None = None
        self._pending: Reading | None = None
        self._pending_t = 0
        self._pacer: Pacer | None = None
        self._ids: dict[str, str] = {}
        self._seq = 0
        self.passes = 0
        self._pass_readings = 0
        self.finished = False
        self._end_reported = False
        self._last_stamp = 0
        self._info = DeviceInfo(
            device_id, f"replay of {os.path.basename(self.path)}", "unknown", url=self.url
        )

    @property
    def info(self) -> DeviceInfo:
        return self._info

    # -- Device protocol ----------------------------------------------------------
    def open(self) -> None:
        if self.recording is not None:
            return
        if not os.path.exists(self.path):
            raise DeviceError(f"replay: no such file {self.path!r}")
        rec = open_recording(self.path, skip_bad=self.skip_bad)
        known = [d.device_id for d in rec.devices]
        if self.source_device is not None and known and self.source_device not in known:
            # Retrying cannot help: the recording holds no such device (0 readings forever).
            raise UnsupportedDevice(
                f"replay: {os.path.basename(self.path)} has no device {self.source_device!r}; "
                f"it holds {', '.join(known)}"
            )
        kinds = [d.kind for d in rec.devices if d.kind != "unknown"]
        if self.source_device is not None:
            kinds = [
                d.kind
                for d in rec.devices
                if d.device_id == self.source_device and d.kind != "unknown"
            ]
        name = f"replay of {os.path.basename(self.path)} ({rec.format}"
        name += (
            ")"
            if self.speed == 1.0
            else f", speed {'max' if self.speed is None else f'{self.speed:g}'})"
        )
        self._info = DeviceInfo(
            self.device_id, name, kinds[0] if kinds else "unknown", url=self.url
        )
        self.recording = rec
        self._pacer = Pacer(self.clock.monotonic_ns(), self.speed, self.max_pause_ns)
        self._it = rec.records()
        self.passes = 1
        log.info("%s: %s", self.device_id, name)

    def _map_id(self, orig: str) -> str:
        did = self._ids.get(orig)
        if did is None:
            did = self.device_id if not self._ids else f"{self.device_id}/{orig}"
            self._ids[orig] = did
        return did

    def _next(self) -> Reading | None:
        """The next reading to hand out (re-stamped), or None at the end of the recording."""
        if self._pending is not None:
            return self._pending
        it, pacer = self._it, self._pacer
        if it is None or pacer is None:
            return None
        while True:
            item = next(it, None)
            if item is None:
                if not self.loop or not self._pass_readings:
                    return None  # (a recording without readings is not looped forever)
                self._pass_readings = 0
                # start over: a `connected` status resets the pipeline's state of this device
                pacer.restart(1_000_000)
                assert self.recording is not None
                self._it = it = self.recording.records()
                self.passes += 1
                self._seq += 1
                stamp = pacer.start_ns + pacer.elapsed_ns
                stamp = self._last_stamp if stamp < self._last_stamp else stamp
                self._pending = DeviceStatus(
                    Status.CONNECTED,
                    f"replay pass {self.passes}",
                    t_ns=stamp,
                    seq=self._seq,
                    device_id=self.device_id,
                )
                return self._pending
            _, r = item
            if isinstance(r, ControlRecord | PoseRecord):
                continue
            if self.source_device is not None and r.device_id != self.source_device:
                continue
            stamp = pacer.stamp(r.t_ns)
            self._pass_readings += 1
            self._seq += 1
            self._pending = replace(
                r, t_ns=stamp, seq=self._seq, device_id=self._map_id(r.device_id)
            )
            return self._pending

    def read(self, timeout_s: float) -> list[Reading]:
        if self.recording is None:
            raise DeviceError(f"{self.device_id}: read() before open()")
        out: list[Reading] = []
        now = self.clock.monotonic_ns()
        waited = False
        while len(out) < _MAX_BATCH:
            r = self._next()
            if r is None:
                break
            if self.speed is not None and r.t_ns > now:
                if out or waited:
                    break
                wait_ns = min(r.t_ns - now, round(max(0.0, timeout_s) * 1e9))
                if wait_ns > 0:
                    self.clock.sleep(wait_ns / 1e9)
                waited = True
                now = self.clock.monotonic_ns()
                continue
            out.append(r)
            self._last_stamp = r.t_ns
            self._pending = None
        if not out and self._next() is None:
            self.finished = True
            if not self._end_reported:
                self._end_reported = True
                self._seq += 1
                rec = self.recording
                note = ""
                if self.source_device is not None and self.passes == 1 and not self._ids:
                    note = f"; it holds no reading of device {self.source_device!r}"
                    log.warning("%s: %s: %s", self.device_id, os.path.basename(self.path), note[2:])
                if rec.stats.skipped or rec.stats.bad_reports:
                    note += (
                        f"; {len(rec.stats.skipped)} bad line(s) skipped, "
                        f"{rec.stats.bad_reports} undecodable report(s)"
                    )
                return [
                    DeviceStatus(
                        Status.STALE,
                        f"end of recording {os.path.basename(self.path)}{note}",
                        t_ns=max(self._last_stamp, now if self.speed is not None else 0),
                        seq=self._seq,
                        device_id=self.device_id,
                    )
                ]
            if not waited and timeout_s > 0:
                self.clock.sleep(timeout_s)  # idle like a device with nothing to say
        return out

    def close(self) -> None:
        it, self._it = self._it, None
        if it is not None and hasattr(it, "close"):
            it.close()
        self.recording = None
        self._pending = None

    def __enter__(self) -> ReplayDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def device_from_url(
    parsed: DeviceURL, device_id: str, *, clock: Clock | None = None
) -> ReplayDevice:
    """The `urls.open_url` hook for replay:// URLs (built, not yet opened)."""
    opts = dict(parsed.options)
    unknown = sorted(set(opts) - set(URL_OPTIONS))
    if unknown:
        raise DeviceError(
            f"unknown replay option(s) {', '.join(unknown)} in {parsed.raw!r}; "
            f"known: {', '.join(URL_OPTIONS)}"
        )
    path = parsed.target()
    if not path:
        raise DeviceError(f"{parsed.raw!r} names no file; e.g. replay:///home/me/run.jsonl")
    try:
        speed = parse_speed(opts.get("speed", "1"))
    except ValueError as e:
        raise DeviceError(f"replay option speed: {e}") from None
    try:
        max_pause = float(opts.get("max_pause_ms", str(DEFAULT_MAX_PAUSE_MS)))
    except ValueError:
        raise DeviceError(
            f"replay option max_pause_ms={opts['max_pause_ms']!r} is not a number"
        ) from None
    if not os.path.exists(path):
        # An error now, not a device to wait for: a recording does not get plugged in.
        raise DeviceError(
            f"replay: no such file {path!r}"
            + ("" if os.path.isabs(path) else f" (relative to {os.getcwd()})")
        )
    return ReplayDevice(
        path,
        device_id,
        speed=speed,
        loop=_replay_flag("loop", opts.get("loop", "0")),
        max_pause_ms=max_pause,
        source_device=opts.get("device"),
        skip_bad=_replay_flag("skip_bad", opts.get("skip_bad", "0")),
        clock=clock,
        url=parsed.raw,
    )


__all__ = [
    "FORMATS",
    "Pacer",
    "ReadStats",
    "Recording",
    "ReplayDevice",
    "detect_format",
    "device_from_url",
    "open_recording",
    "parse_speed",
]


def _replay_flag(key: str, value: str) -> bool:
    from ..urls import url_flag

    return url_flag("replay", key, value)
