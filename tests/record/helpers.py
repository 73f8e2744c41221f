"""Shared pieces of the record/replay tests: the simulated device on a virtual clock,
and fakes at the hardware boundary that replay real devices' bytes through a raw tap."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from trackballd.controller import PipelineConfig
from trackballd.devices.formats.hidrecorder import parse_hid_recording
from trackballd.devices.formats.logfile import PoseBlock, PoseRecord, iter_log_lines
from trackballd.devices.hid.decoder import HidDecoder
from trackballd.devices.hid.descriptor import ReportDescriptor
from trackballd.devices.readings import DeviceInfo, Reading
from trackballd.devices.serial.decoders import decoder_for
from trackballd.devices.sim.device import VirtualClock, build_from_url
from trackballd.devices.urls import parse_device_url
from trackballd.record.capture import Capture
from trackballd.record.replayer import PoseColumns

DATA = Path(__file__).resolve().parents[1] / "data"
HID_RECORDINGS = DATA / "hid" / "recordings"


def capture_sim(
    tmp_path: Path,
    url: str = "sim://demo?rate=1000",
    seconds: float = 3.0,
    config: PipelineConfig | None = None,
    *,
    name: str = "run.jsonl",
    compact: bool = True,
) -> Path:
    """`trackballd record URL` on a virtual clock: instant, deterministic."""
    clock = VirtualClock(10**12)
    dev_id = url.split("?")[0]
    out = tmp_path / name
    cap = Capture(
        url,
        out,
        device_id=dev_id,
        pipeline_config=lambda _info: config or PipelineConfig(),
        compact=compact,
        clock=clock,
        device_factory=lambda: build_from_url(parse_device_url(url), dev_id, clock=clock),
        autoflush=False,
    )
    cap.run(seconds)
    return out


def recorded_poses(path: Path) -> PoseColumns:
    cols = PoseColumns()
    with open(path) as f:
        _, items = iter_log_lines(f, str(path))
        for _, it in items:
            if isinstance(it, PoseBlock):
                cols.add_block(it)
            elif isinstance(it, PoseRecord):
                cols.add_records([it])
    return cols


def pose_record_list(path: Path) -> list[PoseRecord]:
    from trackballd.devices.formats.logfile import iter_log

    with open(path) as f:
        _, recs = iter_log(f, str(path))
        return [r for _, r in recs if isinstance(r, PoseRecord)]


class FakeHidDevice:
    """A HID device at the hardware boundary: the reports of a real hid-recorder file,
    decoded by our decoder, each handed to `raw_sink` first (the backend hook's contract)."""

    T0 = 5_000_000_000  # the recording's time 0 on the clock

    def __init__(self, recording: str, device_id: str = "hid://fake", clock=None) -> None:
        rec = parse_hid_recording((HID_RECORDINGS / recording).read_text(), recording)
        self.rec = rec.device
        self.device_id = device_id
        self.clock = clock
        self.raw_sink = None
        self.decoder: HidDecoder | None = None
        self._i = 0
        self.t0 = self.T0
        d = self.rec
        self.info = DeviceInfo(
            device_id, d.name, "relative", vid=d.vid, pid=d.pid, path="/dev/hidraw9", url=device_id
        )

    def open(self) -> None:
        if self.decoder is None:
            self.decoder = HidDecoder(
                ReportDescriptor.from_bytes(self.rec.descriptor), device_id=self.device_id
            )

    def read(self, timeout_s: float) -> list[Reading]:
        if self._i >= len(self.rec.events):
            if self.clock is not None:
                self.clock.sleep(timeout_s)
            return []
        e = self.rec.events[self._i]
        self._i += 1
        t = self.t0 + e.t_ns
        if self.clock is not None and self.clock.monotonic_ns() < t:
            self.clock.advance(t - self.clock.monotonic_ns())
        if self.raw_sink is not None:
            self.raw_sink(t, bytes(e.data))
        assert self.decoder is not None
        return list(self.decoder.feed(bytes(e.data), t))

    def close(self) -> None:
        pass


class FakeSerialDevice:
    """A serial mouse at the hardware boundary: given chunks of bytes, each handed to
    `raw_sink` and then to the protocol's real decoder."""

    def __init__(self, protocol: str, chunks: list[tuple[int, bytes]], clock=None) -> None:
        self.protocol = protocol
        self.chunks = chunks
        self.clock = clock
        self.raw_sink = None
        self.decoder_opts = {"resync_ms": 100.0}
        self.info = DeviceInfo(
            "serial:///dev/ttyS9", f"serial {protocol} mouse", "relative",
            path="/dev/ttyS9", url="serial:///dev/ttyS9?protocol=" + protocol,
        )  # fmt: skip
        self._dec = None
        self._i = 0

    def open(self) -> None:
        if self._dec is None:
            self._dec = decoder_for(self.protocol, device_id=self.info.device_id, resync_ms=100.0)

    def read(self, timeout_s: float) -> list[Reading]:
        if self._i >= len(self.chunks):
            if self.clock is not None:
                self.clock.sleep(timeout_s)
            return []
        t, data = self.chunks[self._i]
        self._i += 1
        if self.clock is not None and self.clock.monotonic_ns() < t:
            self.clock.advance(t - self.clock.monotonic_ns())
        if self.raw_sink is not None:
            self.raw_sink(t, data)
        return list(self._dec.feed(data, t))

    def close(self) -> None:
        pass


def strip(r: Reading) -> Reading:
    """A reading without its source's bookkeeping (seq, device id)."""
    return replace(r, seq=0, device_id="")
