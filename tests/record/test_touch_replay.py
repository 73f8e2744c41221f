"""`trackballd record` of a touchpad (Contacts readings) and `trackballd replay`: the same
poses, bit for bit; the log keeps the fingers in readable `touch` lines."""

from __future__ import annotations

import json
import math

from trackballd.cli.main import main
from trackballd.controller import MappingConfig, PipelineConfig
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import Contact, Contacts, DeviceInfo
from trackballd.devices.sim.device import VirtualClock
from trackballd.record.capture import Capture
from trackballd.record.configjson import pipeline_config_from_json
from trackballd.record.replayer import compare_poses, replay_to_columns

from .helpers import recorded_poses

PAD = 4000


class FakeTouchpad:
    """A touchpad at the device boundary, on a virtual clock: one finger circles, a second
    comes down and the two pinch and twist, then they lift; 125 frames a second."""

    def __init__(self, clock: VirtualClock, device_id: str) -> None:
        self.clock = clock
        self.device_id = device_id
        self.i = 0

    @property
    def info(self) -> DeviceInfo:
        return DeviceInfo(self.device_id, "Fake Touchpad", "contacts")

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def _fingers(self, i: int) -> tuple[Contact, ...]:
        k = i % 400
        a = 2 * math.pi * k / 200
        if k < 150:  # one finger, a circle
            return (Contact(0, 10 + i // 400, round(2000 + 600 * math.cos(a)),
                            round(2000 + 600 * math.sin(a))),)  # fmt: skip
        if k < 350:  # two: turning and spreading
            r = 500 + 3 * (k - 150)
            dx, dy = r * math.cos(a / 3), r * math.sin(a / 3)
            return (
                Contact(0, 10 + i // 400, round(2000 - dx), round(2000 - dy), 0.4),
                Contact(1, 50 + i // 400, round(2000 + dx), round(2000 + dy), 0.6),
            )
        return ()

    def read(self, timeout_s: float) -> list:
        self.clock.advance(8_000_000)
        self.i += 1
        cs = self._fingers(self.i)
        buttons = 1 if self.i % 400 in range(60, 70) else 0  # a clickpad press mid-drag
        return [Contacts(cs, 0, PAD, 0, PAD, buttons, t_ns=self.clock.monotonic_ns(),
                         seq=self.i, device_id=self.device_id)]  # fmt: skip


def _capture(tmp_path, cfg: PipelineConfig, name: str = "pad.jsonl"):
    clock = VirtualClock(10**12)
    out = tmp_path / name
    cap = Capture(
        "evdev://fake",
        out,
        device_id="evdev://fake",
        pipeline_config=lambda _info: cfg,
        clock=clock,
        device_factory=lambda: FakeTouchpad(clock, "evdev://fake"),
        autoflush=False,
    )
    cap.run(6.0)
    return out


def test_recorded_touchpad_replays_bit_for_bit(tmp_path, capsys) -> None:
    for touch in ("absolute", "relative"):
        cfg = PipelineConfig(inertia=True, mapping=MappingConfig(touch=touch))
        log = _capture(tmp_path, cfg, f"{touch}.jsonl")
        lines = log.read_text().splitlines()
        touch_lines = [json.loads(x) for x in lines[1:] if '"k":"touch"' in x]
        assert len(touch_lines) > 600
        assert {len(t["c"]) for t in touch_lines} == {0, 1, 2}
        rec = open_recording(log)
        assert pipeline_config_from_json(rec.meta["pipeline_config"]).mapping.touch == touch
        recorded = recorded_poses(log)
        assert recorded.n > 500
        cols, _ = replay_to_columns(rec, cfg, engine="auto")
        assert compare_poses(cols, recorded)[0] == 0
        assert main(["-q", "replay", str(log), "--check", "--speed", "max"]) == 0
        assert "identical" in capsys.readouterr().err
