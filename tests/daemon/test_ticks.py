"""The daemon feeds Tick readings while the pipeline animates, and only then; ticks are
recorded, so the real replayer reproduces a fling's spin bit for bit.

In process, on a real asyncio loop and a real recording file; the end of the spin is
awaited as an event, not a sleep."""

from __future__ import annotations

import asyncio
import itertools
import time
from pathlib import Path

import numpy as np

from trackballd.config import config_from_toml
from trackballd.daemon.service import Daemon
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import RelativeMotion, Tick
from trackballd.record.configjson import pipeline_config_from_json
from trackballd.record.replayer import MemorySink, Replayer

from ..record.helpers import recorded_poses

MS = 1_000_000


class _Watched(Daemon):
    """Sets `idle` when a tick finds nothing left to animate (the daemon stops ticking)."""

    idle: asyncio.Event

    def _on_tick(self) -> None:
        super()._on_tick()
        if not self.pipeline.animating and self._tick_handle is None:
            self.idle.set()


def test_ticks_only_while_spinning_recorded_and_replayed(tmp_path: Path) -> None:
    rec = tmp_path / "fling.jsonl"
    cfg = config_from_toml(
        f"""
        [daemon]
        record = "{rec}"
        [controller]
        inertia = true
        damping = 0.05
        tick_hz = 200
        [[devices]]
        url = "sim://demo"
        id = "m"
        """
    )

    async def main() -> _Watched:
        d = _Watched(cfg)
        d.idle = asyncio.Event()
        d._loop = asyncio.get_running_loop()
        d._start_recording()
        d._push([RelativeMotion(buttons=0, t_ns=1, device_id="m")])
        await asyncio.sleep(0)
        assert d.ticks == 0 and d._tick_handle is None  # idle: no ticks
        t = time.monotonic_ns()  # the daemon's own clock: its ticks come after
        batch = [RelativeMotion(buttons=1, t_ns=t, device_id="m")]
        for i in range(40):
            batch.append(RelativeMotion(4, 1, buttons=0 if i == 39 else 1, t_ns=t + (i + 1) * MS,
                                        device_id="m"))  # fmt: skip
        d._push(batch)
        await asyncio.wait_for(d.idle.wait(), 20.0)
        assert d.recorder is not None
        d.recorder.close()
        return d

    d = asyncio.run(main())
    assert d.ticks > 5
    assert not d.pipeline.animating

    recording = open_recording(rec)
    ticks = [r for _, r in recording.records() if isinstance(r, Tick)]
    assert len(ticks) == d.ticks
    assert all(a.t_ns < b.t_ns for a, b in itertools.pairwise(ticks))
    sink = MemorySink()
    Replayer(recording, pipeline_config_from_json(recording.meta["pipeline_config"])).run_offline(
        sink
    )
    got, want = sink.columns.arrays(), recorded_poses(rec).arrays()
    n = len(want["seq"])
    assert n > 40 + 5 and len(got["seq"]) == n
    assert (got["q"].view(np.int64) == want["q"].view(np.int64)).all()
    assert (got["t"].view(np.int64) == want["t"].view(np.int64)).all()
    # the poses after the release came from ticks: the spin is in the recording
    assert (want["t_ns"] > ticks[0].t_ns - 1).sum() >= len(ticks)


def test_navigate_control_animates_on_ticks_and_replays(tmp_path: Path) -> None:
    from trackballd.stream import protocol as P

    rec = tmp_path / "snap.jsonl"
    cfg = config_from_toml(
        f"""
        [daemon]
        record = "{rec}"
        [controller]
        snap_duration_s = 0.1
        tick_hz = 200
        pivot = [0.0, 0.5, 0.0]
        [[devices]]
        url = "sim://demo"
        id = "m"
        """
    )

    async def main() -> _Watched:
        d = _Watched(cfg)
        d.idle = asyncio.Event()
        d._loop = asyncio.get_running_loop()
        d._start_recording()
        d._on_control(P.Navigate(1, "snap", view="iso"))
        assert d.pipeline.animating
        await asyncio.wait_for(d.idle.wait(), 20.0)
        d._on_control(P.Navigate(2, "clear_pivot"))
        d._on_control(P.Navigate(3, "undo"))
        assert d.recorder is not None
        d.recorder.close()
        return d

    d = asyncio.run(main())
    assert d.ticks >= 10  # 0.1 s at 200 Hz (and no more than that: it stopped)
    assert d.pipeline.pivot is None
    recording = open_recording(rec)
    sink = MemorySink()
    Replayer(recording, pipeline_config_from_json(recording.meta["pipeline_config"])).run_offline(
        sink
    )
    got, want = sink.columns.arrays(), recorded_poses(rec).arrays()
    assert len(want["seq"]) >= 10 and len(got["seq"]) == len(want["seq"])
    assert (got["q"].view(np.int64) == want["q"].view(np.int64)).all()
    assert (got["t"].view(np.int64) == want["t"].view(np.int64)).all()
