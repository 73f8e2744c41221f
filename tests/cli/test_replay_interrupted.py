"""An interrupted replay says so and exits 128 + the signal (docs/recording.md)."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from trackballd.controller import PipelineConfig
from trackballd.devices.formats.logfile import LogWriter
from trackballd.devices.readings import RelativeMotion
from trackballd.record.configjson import pipeline_config_to_json

from .conftest import cli_env


def _long_drag(path) -> None:
    """60 s of a held drag, one reading every 100 ms: a paced replay takes a minute."""
    meta = {"pipeline_config": pipeline_config_to_json(PipelineConfig())}
    with LogWriter(path, meta, compact=False) as w:
        for i in range(600):
            w.append(RelativeMotion(3, 1, buttons=1, t_ns=10**9 + i * 10**8, seq=i + 1,
                                    device_id="m"))  # fmt: skip


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_paced_replay_interrupted(tmp_path, sig, code) -> None:
    log = tmp_path / "long.jsonl"
    _long_drag(log)
    p = subprocess.Popen(
        [sys.executable, "-m", "trackballd", "replay", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=cli_env(tmp_path),
    )  # fmt: skip
    try:
        assert p.stdout is not None
        assert p.stdout.readline().startswith('{"seq"')  # replaying, paced
        p.send_signal(sig)
        _out, err = p.communicate(timeout=30)
    finally:
        p.kill()
        p.wait()
    assert p.returncode == code, err
    assert f"interrupted by {sig.name}: replayed" in err
    assert "Traceback" not in err


def test_offline_replay_stops_when_asked(tmp_path) -> None:
    from trackballd.devices.formats.replay import open_recording
    from trackballd.record.replayer import MemorySink, Replayer

    log = tmp_path / "long.jsonl"
    _long_drag(log)
    rec = open_recording(log)
    st = Replayer(rec, PipelineConfig()).run_offline(MemorySink(), should_stop=lambda: True)
    assert 0 < st.readings < 600


def test_replay_leaves_without_teardown_but_with_everything_written(tmp_path) -> None:
    # `replay` ends the process at once (main._exit_now): the pose lines in stdout's
    # buffer, the summary on stderr and the exit status must all still get out
    log = tmp_path / "long.jsonl"
    _long_drag(log)
    p = subprocess.run(
        [sys.executable, "-m", "trackballd", "replay", str(log), "--speed", "max",
         "--check"],
        capture_output=True, text=True, env=cli_env(tmp_path), timeout=60,
    )  # fmt: skip
    lines = p.stdout.splitlines()
    assert len(lines) == 600 and all(x.startswith('{"seq"') for x in lines)
    assert "replayed 600 readings" in p.stderr and "Traceback" not in p.stderr
    assert p.returncode == 1  # --check: the log holds no poses to compare with
    assert "holds no poses" in p.stderr
