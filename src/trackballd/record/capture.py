"""`trackballd record`: read a device and write a log, a hid-recorder, serialrec or evemu file.

Raw capture needs a tap in the backend: `HidDevice` and `SerialDevice` call
`device.raw_sink(t_ns, data)` (when set) with every raw report / chunk they
read, before decoding it. After `open()` the device says what the file's
header needs: HID `decoder.descriptor.data` (or `report_descriptor`),
`info.name`, `info.vid`, `info.pid`; serial `protocol`, `line` (or the
protocol's standard line settings), `decoder_opts`; evdev `caps` (the raw tap
hands on each event packed as `evdev.backend.RAW_EVENT`). A `RawTap` is set as the
sink before `open()` and keeps what arrives until the header can be written.

Every writer flushes complete lines at least every 50 ms from a thread, so
`kill -9` loses at most that.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..controller import Pipeline, PipelineConfig
from ..devices.base import Clock, Device, ReconnectingSource, SystemClock
from ..devices.formats.hidrecorder import format_event
from ..devices.formats.hidrecorder import format_header as hid_header
from ..devices.formats.logfile import DEFAULT_FLUSH_INTERVAL_NS, BufferedFileWriter
from ..devices.formats.serialrec import SerialLine, format_chunk
from ..devices.formats.serialrec import format_header as serial_header
from ..devices.readings import DeviceInfo
from ..devices.urls import open_url
from ..errors import DeviceError, RecordingError
from .recorder import Recorder, RecordingPipeline

log = logging.getLogger(__name__)

CAPTURE_FORMATS = ("auto", "log", "hid", "serial", "evemu")
_EXT_FORMAT = {".hid": "hid", ".serialrec": "serial", ".ser": "serial", ".evemu": "evemu"}
_RAW_SCHEME = {"hid": "hid", "serial": "serial", "evemu": "evdev"}


def format_for(path: str | os.PathLike[str], requested: str = "auto") -> str:
    """The capture format: as requested, or by the file's extension (.hid, .serialrec / .ser,
    .evemu), else the trackballd log."""
    if requested not in CAPTURE_FORMATS:
        raise DeviceError(f"unknown format {requested!r}; use one of {', '.join(CAPTURE_FORMATS)}")
    if requested != "auto":
        return requested
    return _EXT_FORMAT.get(Path(path).suffix.lower(), "log")


class _RawWriter(BufferedFileWriter):
    """Text lines of raw data; the header goes first, once the device has said what it is."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        header: str,
        line: Callable[[int, bytes], str],
        *,
        flush_interval_ns: int = DEFAULT_FLUSH_INTERVAL_NS,
        clock: Callable[[], int] | None = None,
        autoflush: bool = True,
    ) -> None:
        import time

        super().__init__(
            path, flush_interval_ns=flush_interval_ns, clock=clock or time.monotonic_ns
        )
        with self._lock:
            self._write(header.encode(), 0)
        self._line = line
        self._t0: int | None = None
        if autoflush:
            self._thread = threading.Thread(target=self._autoflush, daemon=True)
            self._thread.start()

    def add(self, t_ns: int, data: bytes) -> None:
        if self._t0 is None:
            self._t0 = t_ns
        self._append(self._line(t_ns - self._t0, data))


def hid_recording_writer(
    path: str | os.PathLike[str],
    *,
    descriptor: bytes,
    name: str,
    vid: int,
    pid: int,
    bus: int = 3,
    phys: str = "",
    comments: tuple[str, ...] = (),
    **kw: Any,
) -> _RawWriter:
    """A hid-recorder file: `R:`, `N:`, `P:`, `I:` then one `E:` line per report."""
    head = "".join(f"# {c}\n" for c in comments)
    head += hid_header(descriptor, name, bus, vid, pid, phys)
    return _RawWriter(path, head, format_event, **kw)


def serial_recording_writer(
    path: str | os.PathLike[str],
    *,
    protocol: str,
    line: SerialLine,
    url: str = "",
    name: str = "",
    options: dict[str, object] | None = None,
    comments: tuple[str, ...] = (),
    **kw: Any,
) -> _RawWriter:
    head = serial_header(protocol, line, url=url, name=name, options=options, comments=comments)
    return _RawWriter(path, head, format_chunk, **kw)


class RawTap:
    """The `raw_sink` of a device: keeps (t_ns, bytes) until `start(writer)`, then writes them."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._early: list[tuple[int, bytes]] = []
        self.writer: _RawWriter | None = None
        self.count = 0

    def __call__(self, t_ns: int, data: bytes) -> None:
        with self._lock:
            self.count += 1
            if self.writer is None:
                self._early.append((t_ns, bytes(data)))
            else:
                self.writer.add(t_ns, bytes(data))

    def start(self, writer: _RawWriter) -> None:
        with self._lock:
            self.writer = writer
            early, self._early = self._early, []
            for t, d in early:
                writer.add(t, d)


def _raw_hook(dev: Device, what: str) -> None:
    if not hasattr(dev, "raw_sink"):
        fmt = {"HID": "hid", "evdev": "evemu"}.get(what, "serial")
        raise DeviceError(
            f"this {what} backend has no raw tap (a 'raw_sink' attribute) yet, so --format "
            f"{fmt} cannot capture its bytes; record a trackballd log (--format log) instead"
        )


def evemu_writer_for(dev: Any, path: str | os.PathLike[str], **kw: Any) -> _RawWriter:
    """The evemu writer for an opened evdev device: its capabilities, then one E: line per
    event (the raw tap hands on `RAW_EVENT`-packed type, code, value)."""
    from ..devices.evdev.backend import RAW_EVENT
    from ..devices.formats.evemu import format_event as evemu_event
    from ..devices.formats.evemu import format_header as evemu_header

    caps = getattr(dev, "caps", None)
    if caps is None:
        raise DeviceError(f"{dev.info.device_id}: the device does not say its capabilities")
    info: DeviceInfo = dev.info

    def line(t_ns: int, data: bytes) -> str:
        return evemu_event(t_ns, *RAW_EVENT.unpack(data))

    head = evemu_header(caps, [f"recorded by trackballd from {info.url or info.device_id}"])
    return _RawWriter(path, head, line, **kw)


def hid_writer_for(dev: Any, path: str | os.PathLike[str], **kw: Any) -> _RawWriter:
    """The hid-recorder writer for an opened HID device (what its header needs, from it)."""
    desc = getattr(dev, "report_descriptor", None)
    if desc is None:
        decoder = getattr(dev, "decoder", None)
        desc = getattr(getattr(decoder, "descriptor", None), "data", None)
    if not desc:
        raise DeviceError(f"{dev.info.device_id}: the device does not say its report descriptor")
    info: DeviceInfo = dev.info
    entry = getattr(dev, "entry", None)
    bus = getattr(dev, "bus", None) or getattr(entry, "bus", None) or 3  # hidapi: USB unless told
    return hid_recording_writer(
        path,
        descriptor=bytes(desc),
        name=info.name,
        vid=info.vid,
        pid=info.pid,
        bus=int(bus),
        phys=info.path,
        comments=(f"recorded by trackballd from {info.url or info.device_id}",),
        **kw,
    )


def serial_writer_for(dev: Any, path: str | os.PathLike[str], **kw: Any) -> _RawWriter:
    protocol = getattr(dev, "protocol", None)
    if not protocol:
        raise DeviceError(f"{dev.info.device_id}: the device does not say its protocol")
    ls = getattr(dev, "line", None)
    if ls is None:
        from ..devices.serial.transport import LINE_SETTINGS

        ls = LINE_SETTINGS.get(protocol)
    if ls is None:
        raise DeviceError(f"{dev.info.device_id}: no line settings for protocol {protocol!r}")
    parity = {"N": "N", "E": "E", "O": "O", "M": "M", "S": "S"}.get(str(ls.parity)[:1].upper(), "N")
    line = SerialLine(int(ls.baudrate), int(ls.bytesize), parity, ls.stopbits)
    info: DeviceInfo = dev.info
    return serial_recording_writer(
        path,
        protocol=protocol,
        line=line,
        url=info.url,
        name=info.name,
        options=dict(getattr(dev, "decoder_opts", {}) or {}),
        comments=(f"recorded by trackballd from {info.url or info.device_id}",),
        **kw,
    )


class _Until:
    """A device that stops the capture once the clock passes `end` (an idle device yields
    nothing, so the capture loop alone would not see the time pass)."""

    def __init__(self, dev: Device, end: int, clock: Clock, stop: Callable[[], None]) -> None:
        self.dev = dev
        self.end = end
        self.clock = clock
        self._stop = stop

    @property
    def info(self) -> DeviceInfo:
        return self.dev.info

    def open(self) -> None:
        self.dev.open()

    def read(self, timeout_s: float) -> list[Any]:
        if self.clock.monotonic_ns() >= self.end:
            self._stop()
            return []
        return self.dev.read(timeout_s)

    def close(self) -> None:
        self.dev.close()


@dataclass
class CaptureStats:
    readings: int = 0
    poses: int = 0
    raw: int = 0
    elapsed_s: float = 0.0
    path: str = ""
    format: str = "log"


class Capture:
    """Read one device until `stop()` (or `duration_s`), recording it to `path`.

    `fmt` "log": every reading goes through a `Pipeline` built from
    `pipeline_config` (a callable given the opened device's info, so device
    profiles by VID:PID apply) and is recorded with its poses. "hid" /
    "serial": the backend's raw bytes (see the module docstring). The device
    is opened before `run()` returns control, so a bad URL or a missing
    device fails at once; after that an unplug is ridden out by
    `ReconnectingSource`.
    """

    def __init__(
        self,
        url: str,
        path: str | os.PathLike[str],
        fmt: str = "auto",
        *,
        device_id: str | None = None,
        pipeline_config: Callable[[DeviceInfo], PipelineConfig] | None = None,
        compact: bool = True,
        clock: Clock | None = None,
        device_factory: Callable[[], Device] | None = None,
        flush_interval_ns: int = DEFAULT_FLUSH_INTERVAL_NS,
        autoflush: bool = True,
    ) -> None:
        self.url = url
        self.path = Path(path)
        self.format = format_for(path, fmt)
        self.device_id = device_id or url.split("?", 1)[0]
        self.pipeline_config = pipeline_config or (lambda _info: PipelineConfig())
        self.compact = compact
        self.clock: Clock = clock or SystemClock()
        self._factory = device_factory or (lambda: open_url(url, device_id=self.device_id))
        self.flush_interval_ns = flush_interval_ns
        self.autoflush = autoflush
        if device_factory is None and self.format in _RAW_SCHEME:
            scheme = url.split("://", 1)[0].split("+", 1)[0].lower()
            want = _RAW_SCHEME[self.format]
            what = "events" if want == "evdev" else "bytes"
            if scheme != want:
                raise DeviceError(
                    f"--format {self.format} records the raw {what} of a {want}:// "
                    f"device; {url!r} has none (record a trackballd log: --format log)"
                )
        self.tap = RawTap()
        self.source: ReconnectingSource | None = None
        self.recorder: Recorder | None = None
        self.pipeline: RecordingPipeline | None = None
        self.raw_writer: _RawWriter | None = None
        self.stats = CaptureStats(path=str(self.path), format=self.format)
        self._stop = threading.Event()

    def stop(self) -> None:
        self._stop.set()
        if self.source is not None:
            self.source.stop()

    def _make_device(self) -> Device:
        dev = self._factory()
        if self.format == "hid":
            _raw_hook(dev, "HID")
        elif self.format == "serial":
            _raw_hook(dev, "serial")
        elif self.format == "evemu":
            _raw_hook(dev, "evdev")
        if self.format != "log":
            dev.raw_sink = self.tap  # type: ignore[attr-defined]
        return dev

    def _start_output(self, dev: Device) -> None:
        kw: dict[str, Any] = {
            "flush_interval_ns": self.flush_interval_ns,
            "clock": self.clock.monotonic_ns,
            "autoflush": self.autoflush,
        }
        if self.format == "hid":
            self.raw_writer = hid_writer_for(dev, self.path, **kw)
            self.tap.start(self.raw_writer)
        elif self.format == "serial":
            self.raw_writer = serial_writer_for(dev, self.path, **kw)
            self.tap.start(self.raw_writer)
        elif self.format == "evemu":
            self.raw_writer = evemu_writer_for(dev, self.path, **kw)
            self.tap.start(self.raw_writer)
        else:
            cfg = self.pipeline_config(dev.info)
            self.recorder = Recorder(self.path, cfg, devices=[dev.info], compact=self.compact, **kw)
            self.pipeline = RecordingPipeline(Pipeline(cfg), self.recorder)

    def run(
        self,
        duration_s: float | None = None,
        *,
        on_status: Callable[[CaptureStats], None] | None = None,
        status_every_s: float = 1.0,
    ) -> CaptureStats:
        first = self._make_device()
        first.open()  # fails now, with the backend's message, on a missing device
        if self.format in _RAW_SCHEME and not hasattr(first, "raw_sink"):
            raise DeviceError("the device has no raw tap")
        try:
            self._start_output(first)
        except BaseException:
            first.close()
            raise
        handed = [first]
        clock = self.clock
        start = clock.monotonic_ns()
        end = None if duration_s is None else start + round(duration_s * 1e9)

        def factory() -> Device:
            dev = handed.pop() if handed else self._make_device()
            return dev if end is None else _Until(dev, end, clock, self.stop)

        self.source = src = ReconnectingSource(
            factory, self.device_id, clock=clock, read_timeout_s=0.02
        )
        if self._stop.is_set():
            src.stop()
        next_status = start + round(status_every_s * 1e9)
        st = self.stats
        gen = src.readings()  # a generator: close() runs its finally (closes the device)
        try:
            for batch in gen:
                if self.pipeline is not None:
                    for r in batch:
                        st.poses += len(self.pipeline.feed(r))
                st.readings += len(batch)
                st.raw = self.tap.count
                now = clock.monotonic_ns()
                st.elapsed_s = (now - start) / 1e9
                if on_status is not None and now >= next_status:
                    next_status = now + round(status_every_s * 1e9)
                    on_status(st)
                if end is not None and now >= end:
                    break
        finally:
            src.stop()
            gen.close()  # type: ignore[attr-defined]
            for d in handed:  # stopped before the source ever took it
                d.close()
            st.elapsed_s = (clock.monotonic_ns() - start) / 1e9
            st.raw = self.tap.count
            self.close()
        return st

    def close(self) -> None:
        err: RecordingError | None = None
        if self.recorder is not None:
            self.recorder.close()
            if self.recorder.failed:
                err = RecordingError(self.recorder.failed)
        if self.raw_writer is not None:
            try:
                self.raw_writer.close()
            except RecordingError as e:
                err = e
        if err is not None:
            raise err


__all__ = [
    "CAPTURE_FORMATS",
    "Capture",
    "CaptureStats",
    "RawTap",
    "format_for",
    "hid_recording_writer",
    "hid_writer_for",
    "serial_recording_writer",
    "serial_writer_for",
]
