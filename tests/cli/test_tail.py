"""`trackballd tail` shows every device status change as it arrives."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.daemon.conftest import start_daemon

from .conftest import cli_env

# A pose every 100 ms and, every 1.5 s, a short unplug between two of them.
SLOW_UNPLUG = (
    '[[devices]]\nurl = "sim://circle?rate=10&unplug_every_ms=1500&unplug_ms=60"\nid = "sim"\n'
)


def _tail(tmp_path, config: str, *args: str) -> subprocess.CompletedProcess[str]:
    """`trackballd tail ARGS` against a real daemon started on `config`, then stopped."""
    d = start_daemon(tmp_path, config)
    try:
        return subprocess.run(
            [sys.executable, "-m", "trackballd", "tail", "--socket", str(d.socket), *args],
            capture_output=True, text=True, env=cli_env(tmp_path), timeout=60,
        )  # fmt: skip
    finally:
        d.proc.kill()
        d.proc.wait(10)


def test_json_prints_every_status_change_between_poses(tmp_path) -> None:
    r = _tail(tmp_path, SLOW_UNPLUG, "--json", "--count", "25")
    assert r.returncode == 0, r.stderr
    objs = [json.loads(line) for line in r.stdout.splitlines()]  # JSON Lines: every line
    statuses = [o["status"] for o in objs if o.get("event") == "status"]
    poses = [o for o in objs if "seq" in o]
    assert len(poses) == 25
    # Each unplug shows as lost then connected, though no pose came in between.
    assert "lost" in statuses and statuses.count("connected") >= 2, statuses
    i = statuses.index("lost")
    assert statuses[i + 1] == "connected"


def test_human_output_shows_a_short_unplug_on_stderr(tmp_path) -> None:
    r = _tail(tmp_path, SLOW_UNPLUG, "--count", "25")
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("# sim: ")]
    kinds = [ln.split()[2] for ln in lines]
    i = kinds.index("lost")
    assert kinds[i + 1] == "connected", lines


def test_json_prints_the_daemons_state_once_it_is_known(tmp_path) -> None:
    conf = (
        "[scene]\ntarget = 2\n[[scene.objects]]\ntranslation = [0, 0, 0]\n"
        "[[scene.objects]]\ntranslation = [1.5, 0, 0]\n"
        '[profiles.default]\nmode = "turntable"\n'
        '[[devices]]\nurl = "sim://circle?rate=50"\nid = "sim"\n'
    )
    r = _tail(tmp_path, conf, "--json", "--count", "5")
    assert r.returncode == 0, r.stderr
    objs = [json.loads(line) for line in r.stdout.splitlines()]
    states = [o for o in objs if o.get("event") == "state"]
    assert len(states) == 1, objs  # sent on connect; nothing changed after
    (st,) = states
    assert (st["target"], st["n_targets"], st["mode"], st["pivot"]) == (2, 3, "turntable", None)
    assert sum("seq" in o for o in objs) == 5
