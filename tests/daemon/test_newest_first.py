"""The direct path sends a batch's newest pose before feeding the batch (`Pipeline.newest`).

What must not change, on the real daemon with the simulated trackball at 8 kHz (batches
of ~5 readings), newest pose first and, the same checks, as before (`newest_first` off,
as TRACKBALLD_NEWEST_FIRST=0 sets it): the recording holds every pose, exactly the poses
feeding the recorded readings again gives, bit for bit; the client gets one pose per
batch, in order, each equal to the recorded pose of its seq, bit for bit. (Two live runs
do not get the same readings: the simulator starts its script when the device opens and
skips what it was late for, so each run is checked against its own.)
"""

from __future__ import annotations

import asyncio
import tempfile
from pathlib import Path

import pytest

from trackballd.config import Config
from trackballd.controller import Pipeline, Pose
from trackballd.daemon.service import Daemon
from trackballd.devices.formats.logfile import PoseRecord, iter_log
from trackballd.devices.readings import DeviceStatus, RelativeMotion, Tick
from trackballd.stream.client import PoseClient

POSES = 1500
# A circle fast enough that every 8 kHz reading moves (the built-in one's mostly do not).
SCRIPT = """
name = "fast"
loop = true
[[step]]
type = "circle"
radius = 3000
turns = 1
duration = 1.0
"""


@pytest.fixture
def sock_dir():
    with tempfile.TemporaryDirectory(prefix="tbd", dir="/tmp") as t:
        yield Path(t)


def _session(
    d_path: Path, name: str, monkeypatch, *, ahead: bool, skew: int = 0, record: bool = True
) -> dict:
    """One run until a client has POSES poses: what the client got, what the recording
    holds (without one: every reading the device thread handed on, in order), and how
    many times `newest` was asked and answered (with `advance`: fed the batch)."""
    sock = str(d_path / f"{name}.sock")
    rec = d_path / f"{name}.jsonl"
    script = d_path / "fast.toml"
    script.write_text(SCRIPT)
    cfg = Config.model_validate(
        {
            "devices": [{"url": f"sim://script/{script}?rate=8000&seed=7", "id": "sim"}],
            "daemon": {"socket": sock, **({"record": str(rec)} if record else {})},
            "scene": {"sphere_radius": 1.0},
        }
    )
    answered = [0, 0]  # batches asked, answered
    orig = Pipeline.newest

    def counted(self: Pipeline, batch: list, *, advance: bool = False) -> tuple[Pose, int] | None:
        got = orig(self, batch, advance=advance)
        if got is not None and skew:  # a wrong answer, as a bug in `newest` would give
            p = got[0]
            got = (Pose(p.seq, p.t_ns + skew, p.device_id, p.target, p.rbt), got[1])
        answered[0] += 1
        answered[1] += got is not None
        return got

    monkeypatch.setattr(Pipeline, "newest", counted)
    handed: list = []  # every batch the device thread handed on, in order
    orig_push = Daemon._push

    def push(self: Daemon, batch: list) -> None:
        handed.extend(batch)
        orig_push(self, batch)

    monkeypatch.setattr(Daemon, "_push", push)
    d = Daemon(cfg)
    d.newest_first = ahead  # False: as TRACKBALLD_NEWEST_FIRST=0, the path as before
    got: list[Pose] = []

    def client() -> None:
        with PoseClient(sock, reconnect=False) as c:
            while len(got) < POSES:
                p = c.recv(10)
                assert p is not None, f"only {len(got)} poses"
                got.append(p)

    async def main() -> None:
        task = asyncio.create_task(d.run())
        while d.server is None or not d.runners:
            await asyncio.sleep(0.01)
        try:
            await asyncio.to_thread(client)
        finally:
            d.stop()
            await task

    asyncio.run(main())
    monkeypatch.setattr(Pipeline, "newest", orig)
    monkeypatch.setattr(Daemon, "_push", orig_push)
    records = handed
    if record:
        with open(rec) as f:
            _, recs = iter_log(f, str(rec))
            records = [r for _, r in recs]
    return {"client": got, "records": records, "asked": answered[0], "answered": answered[1]}


def _poses_of(records: list) -> list[tuple]:
    return [
        (r.seq, r.t_ns, r.device_id, r.target, r.t, r.q) for r in records if type(r) is PoseRecord
    ]


def _refed(records: list) -> list[tuple]:
    """The recording's readings fed again, offline, through a fresh pipeline."""
    cfg = Config.model_validate({"devices": [], "scene": {"sphere_radius": 1.0}})
    pl = Pipeline(cfg.pipeline_config())
    out = []
    for r in records:
        if isinstance(r, RelativeMotion | DeviceStatus | Tick):
            out += [
                (p.seq, p.t_ns, p.device_id, p.target, tuple(p.rbt.t), tuple(p.rbt.r))
                for p in pl.feed(r)
            ]
    return out


def test_newest_first_changes_no_pose(sock_dir, monkeypatch) -> None:
    new = _session(sock_dir, "new", monkeypatch, ahead=True)
    old = _session(sock_dir, "old", monkeypatch, ahead=False)
    # the new path was taken for most batches; the old one never
    assert new["answered"] > 0.8 * new["asked"] > 100
    assert old["answered"] == 0
    for run in (new, old):
        rec = _poses_of(run["records"])
        assert len(rec) > POSES
        # every pose recorded, exactly what feeding the recorded readings gives
        assert rec == _refed(run["records"])
        # the client: in order, each its seq's recorded pose, bit for bit
        by_seq = {p[0]: p for p in rec}
        seqs = [p.seq for p in run["client"]]
        assert seqs == sorted(set(seqs))
        for p in run["client"]:
            assert by_seq[p.seq] == (
                p.seq,
                p.t_ns,
                p.device_id,
                p.target,
                tuple(p.rbt.t),
                tuple(p.rbt.r),
            )
        # one pose per batch of ~5 readings: latest wins, not every pose
        assert len(seqs) < 0.6 * (seqs[-1] - seqs[0])


def test_a_wrong_pose_sent_ahead_is_said_and_followed_by_the_fed_one(
    sock_dir, monkeypatch, caplog
) -> None:
    run = _session(sock_dir, "skew", monkeypatch, ahead=True, skew=1)
    assert run["answered"] > 100
    assert "sent ahead of its batch is not what feeding the batch gave" in caplog.text
    by_seq = {p[0]: p for p in _poses_of(run["records"])}
    got = [
        (p.seq, p.t_ns, p.device_id, p.target, tuple(p.rbt.t), tuple(p.rbt.r))
        for p in run["client"]
    ]
    wrong = [p for p in got if p != by_seq[p[0]]]
    assert wrong and all(p[1] == by_seq[p[0]][1] + 1 for p in wrong)
    # each wrong one is followed by its seq's recorded pose, and nothing is out of order
    for i, p in enumerate(got[:-1]):
        if p in wrong:
            assert got[i + 1] == by_seq[p[0]]
    assert [p[0] for p in got] == sorted(p[0] for p in got)


def test_without_a_recording_the_older_poses_are_not_made_and_nothing_changes(
    sock_dir, monkeypatch
) -> None:
    """No recorder, no inertia: `newest(advance=True)` feeds the batch without making
    the poses it supersedes. The client's poses are still each its seq's pose from
    feeding every reading the device thread handed on, offline, one by one (a pipeline
    left anywhere else by the skip would make every later pose differ)."""
    run = _session(sock_dir, "norec", monkeypatch, ahead=True, record=False)
    assert run["answered"] > 0.8 * run["asked"] > 100
    fed = {p[0]: p for p in _refed(run["records"])}
    got = [
        (p.seq, p.t_ns, p.device_id, p.target, tuple(p.rbt.t), tuple(p.rbt.r))
        for p in run["client"]
    ]
    assert len(got) == POSES and [p[0] for p in got] == sorted({p[0] for p in got})
    assert all(fed[p[0]] == p for p in got)
    assert len(got) < 0.6 * (got[-1][0] - got[0][0])  # one a batch: the rest superseded
