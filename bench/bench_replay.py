"""Offline replay: readings/s from a relative-device log to poses, batch path vs feed,
beside the same computation with scipy's Rotation, in the same run.

The log: 1.2 M readings of a synthetic 1 kHz trackball session (20 minutes:
drags of 0.2-3 s with the rotate button held, hover motion between them, a
wheel click now and then), written as `LogWriter` writes it (compact `rels`
blocks of 50 readings, one per 50 ms flush). The default config: arcball,
an object target, a 120 px sphere, so drags go round and round and
re-anchor at the rim every few dozen readings.

Rows:
- parse: the log file -> (7, N) arrays of readings, as the replay parses it
  (`Replayer._segments`: the binary reader's runs of blocks, decoded; no pipeline);
- pipeline only: `feed_batch` on the parsed arrays, and `feed` on
  `RelativeMotion` objects (what the daemon runs live);
- end to end: `Replayer.run_offline` (parse + pipeline, poses kept in memory),
  engine auto (= batch here) and feed;
- scipy: the same arcball drags (cursor integration, re-anchoring at the rim
  crossing, composition with the segment's start rotation) with the
  composition done by `scipy.spatial.transform.Rotation`, vectorised per
  segment, and its largest angle from our poses;
- writing the poses out: JSON lines and .npz;
- parsing a readable log (one JSON object per reading), on a 100 k slice.
"""

from __future__ import annotations

import io
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import fmt_rate, table
from trackballd.controller import Pipeline, PipelineConfig, RelativeBatch
from trackballd.devices.formats.logfile import encode_rel_block, header_line, render_records
from trackballd.devices.formats.replay import open_recording
from trackballd.devices.readings import RelativeMotion
from trackballd.record.configjson import pipeline_config_to_json
from trackballd.record.replayer import (
    JsonlPoseSink,
    MemorySink,
    NpzPoseSink,
    PoseColumns,
    Replayer,
)

N = 1_200_000
BLOCK = 50  # readings per flush at 1 kHz and 50 ms


def synthesize(n: int = N, seed: int = 1) -> np.ndarray:
    """(n, 7) int64 rows t_ns, seq, dx, dy, wheel, hwheel, buttons."""
    rng = np.random.default_rng(seed)
    rows = np.zeros((n, 7), np.int64)
    rows[:, 0] = 10**12 + np.arange(n, dtype=np.int64) * 1_000_000
    rows[:, 1] = np.arange(1, n + 1)
    # smooth hand velocity: a random walk, saturating at +-4 counts per reading (4000
    # counts/s: a brisk spin of a 400 cpi ball); the cursor crosses the rim every ~50 readings
    v = np.cumsum(rng.normal(0.0, 0.25, (n, 2)), axis=0)
    v = 4.0 * np.tanh(v / 4.0)
    rows[:, 2:4] = np.rint(v).astype(np.int64)
    # alternating drag / hover spans
    b = np.zeros(n, np.int64)
    i = 0
    hold = True
    while i < n:
        k = int(rng.integers(200, 3000))
        if hold:
            b[i : i + k] = 1
        i += k
        hold = not hold
    rows[:, 6] = b
    # wheel clicks (zoom; a break for the batch path) on moving readings within drags, so
    # each still makes exactly one pose, as the scipy version counts them
    cand = np.flatnonzero((b == 1) & ((rows[:, 2] != 0) | (rows[:, 3] != 0)))
    clicks = rng.choice(cand, n // 10_000, replace=False)
    rows[clicks, 4] = rng.choice([-1, 1], len(clicks))
    return rows


def write_log(path: Path, rows: np.ndarray, cfg: PipelineConfig) -> None:
    meta = {"producer": "bench", "pipeline_config": pipeline_config_to_json(cfg)}
    with open(path, "w") as f:
        f.write(header_line(meta))
        for i in range(0, len(rows), BLOCK):
            f.write(encode_rel_block("bench", rows[i : i + BLOCK]))


def _best(fn, repeat: int = 3) -> tuple[float, object]:
    best = math.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


# ----- scipy: the same drags, composed with Rotation ----------------------------------


def scipy_replay(rows: np.ndarray, cfg: PipelineConfig) -> np.ndarray:
    """Quaternions (w, x, y, z) after every moving reading of every drag, as the pipeline's
    free arcball on an object target with the default eye; composition by scipy."""
    from scipy.spatial.transform import Rotation

    vp = cfg.viewport
    r = cfg.sphere_radius * min(vp.width, vp.height)
    r2 = r * r
    g = cfg.mapping.gain
    sx, sy = g, -g
    dx, dy, b = rows[:, 2], rows[:, 3], rows[:, 6]
    prev = np.concatenate([[0], b[:-1]])
    held = ((b | prev) & 1).astype(bool)
    starts = np.flatnonzero(held & ~np.concatenate([[False], held[:-1]]))
    ends = np.flatnonzero(held & ~np.concatenate([held[1:], [False]])) + 1
    pose = Rotation.identity()
    out = []
    for s0, e0 in zip(starts.tolist(), ends.tolist(), strict=True):
        ddx, ddy = dx[s0:e0], dy[s0:e0]
        moving = (ddx != 0) | (ddy != 0)
        cx = np.concatenate([[0], np.cumsum(ddx)])
        cy = np.concatenate([[0], np.cumsum(ddy)])
        ux = uy = 0.0
        base = 0
        j = 0  # readings of this drag done
        n = e0 - s0
        px = py = 0.0  # the cursor after the last reading
        while j < n:
            ox = ux + sx * (cx[j + 1 : n + 1] - cx[base])
            oy = uy + sy * (cy[j + 1 : n + 1] - cy[base])
            out_ = ox * ox + oy * oy > r2
            k = int(np.argmax(out_)) if out_.any() else n - j
            # readings j .. j+k-1 stay inside: compose their arcball rotations at once
            if k:
                vx, vy = ox[:k] / r, oy[:k] / r
                vz = np.sqrt(np.maximum(r2 - (ox[:k] ** 2 + oy[:k] ** 2), 0.0)) / r
                m = moving[j : j + k]
                q = np.stack([-vy, vx, np.zeros_like(vx), vz], axis=1)[m]  # x, y, z, w
                if len(q):
                    out.append((Rotation.from_quat(q) * pose).as_quat())
                px, py = float(ox[k - 1]), float(oy[k - 1])
            if j + k >= n:
                break
            # reading j+k crosses the rim: commit there, re-anchor, carry the rest on
            qx, qy = float(ox[k]), float(oy[k])
            while True:
                ddx_, ddy_ = qx - px, qy - py
                a = ddx_ * ddx_ + ddy_ * ddy_
                bb = 2.0 * (px * ddx_ + py * ddy_)
                c = px * px + py * py - r2
                sq = math.sqrt(max(bb * bb - 4.0 * a * c, 0.0))
                t = c / (-0.5 * (bb + sq)) if bb >= 0.0 else 0.5 * (sq - bb) / a
                t = min(max(t, 0.0), 1.0)
                rx, ry = px + t * ddx_, py + t * ddy_
                rr = math.hypot(rx, ry)
                pose = Rotation.from_quat([-ry / rr, rx / rr, 0.0, 0.0]) * pose
                qx, qy = qx - rx, qy - ry
                px = py = 0.0
                if qx * qx + qy * qy <= r2:
                    break
            ux, uy = qx, qy
            base = j + k + 1
            vz = math.sqrt(max(r2 - (qx * qx + qy * qy), 0.0)) / r
            out.append((Rotation.from_quat([-qy / r, qx / r, 0.0, vz]) * pose).as_quat()[None])
            px, py = qx, qy
            j = j + k + 1
        # the drag ends: its last pose is where the next one starts
        if out:
            last = out[-1][-1]
            pose = Rotation.from_quat(last)
    q = np.concatenate(out) if out else np.empty((0, 4))
    return q[:, [3, 0, 1, 2]]


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Largest rotation angle of a^-1 b (w-first rows), accurate near zero (atan2, not acos)."""
    a = a / np.linalg.norm(a, axis=1)[:, None]
    b = b / np.linalg.norm(b, axis=1)[:, None]
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    # conj(a) * b
    w = aw * bw + ax * bx + ay * by + az * bz
    x = aw * bx - ax * bw - ay * bz + az * by
    y = aw * by + ax * bz - ay * bw - az * bx
    z = aw * bz - ax * by + ay * bx - az * bw
    return float(np.max(2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), np.abs(w))))


HOUR = 3_600_000
PY_LOOPS = {"TRACKBALLD_NATIVE": "0"}  # controller/_native.c's loops run in Python


def _cli_replay(
    log: Path, out: Path, *extra: str, env: dict[str, str] | None = None
) -> tuple[float, float, str]:
    """`trackballd replay LOG --speed max --out OUT` in a fresh process (`env` added to
    this one's): wall seconds, CPU seconds, the command's own summary line (its timer
    starts after the imports and stops before the poses are written out)."""
    import resource
    import subprocess
    import sys

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime

    c0 = cpu()
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "trackballd.cli.main", "replay", str(log), "--speed", "max",
         "--out", str(out), "--no-progress", *extra],
        capture_output=True, text=True, check=True, env={**os.environ, **(env or {})},
    )  # fmt: skip
    return time.perf_counter() - t0, cpu() - c0, p.stderr.strip().splitlines()[0]


def _stages(log: Path, cfg: PipelineConfig, tmp: Path) -> tuple[list[list[str]], int, int]:
    """The hour's stages one by one: CPU seconds of this thread, best of 2 (the parse:
    best of 5, and its median; feed_batch: median of 5; JSON: 1)."""
    from trackballd.record.replayer import _floats_json, _rows_json

    def cpu(fn, repeat: int = 2) -> tuple[float, object]:
        best, out = math.inf, None
        for _ in range(repeat):
            c0 = time.process_time()
            out = fn()
            best = min(best, time.process_time() - c0)
        return best, out

    def lines() -> int:
        return sum(1 for _ in open_recording(log).items(runs=True))

    def segments() -> list:
        return list(Replayer(open_recording(log), cfg)._segments())

    def parse() -> int:
        # each run's columns dropped as the pipeline drops them (keeping 200 MB of them
        # would time the kernel handing out fresh pages)
        segs = Replayer(open_recording(log), cfg)._segments()
        return sum(r.shape[1] for kind, _, r in segs if kind == "rows")

    def parse_cpu(fn) -> tuple[float, float, object]:
        ts, out = [], None
        for _ in range(5):
            t, out = cpu(fn, 1)
            ts.append(t)
        return min(ts), statistics.median(ts), out

    t_items, m_items, _ = parse_cpu(lines)
    t_segs, m_segs, n = parse_cpu(parse)
    assert n == HOUR
    segs = segments()
    runs = [(d, r) for kind, d, r in segs if kind == "rows"]  # type: ignore[union-attr]

    def feed() -> list:
        pl = Pipeline(cfg)
        return [pl.feed_batch(RelativeBatch(d, r[0], r[2], r[3], r[4], r[6])) for d, r in runs]

    # the stage issue #18 sets a goal for (<= 0.3 s): a median of 5, not a best of 2
    pbs = feed()
    feeds = []
    for _ in range(5):
        c0 = time.process_time()
        feed()
        feeds.append(time.process_time() - c0)
    t_feed = statistics.median(feeds)

    def keep() -> MemorySink:
        m = MemorySink()
        for p in pbs:
            m.add_batch(p)
        return m

    t_mem, mem = cpu(keep)

    def npz() -> None:
        s = NpzPoseSink(tmp / "stage.npz")
        s.columns = mem.columns  # type: ignore[attr-defined]
        s.close()

    t_npz, _ = cpu(npz)
    q = np.concatenate([p.q for p in pbs])
    t3 = np.concatenate([p.t for p in pbs])
    t_q, _ = cpu(lambda: [_floats_json(q[i : i + 16384]) for i in range(0, len(q), 16384)], 1)
    t_t, _ = cpu(lambda: [_rows_json(t3[i : i + 16384]) for i in range(0, len(q), 16384)], 1)
    t_json, text = cpu(lambda: _jsonl_text(pbs), 1)
    t_write, _ = cpu(lambda: (tmp / "w.jsonl").write_text(text), 1)  # type: ignore[arg-type]
    rows = [
        [
            "read the log: block lines -> runs of block bytes (`Recording.items(runs=True)`)",
            f"{t_items:.2f} s (median {m_items:.2f})",
        ],
        [
            "the whole parse: + the bytes -> (7, N) reading columns (`Replayer._segments`)",
            f"{t_segs:.2f} s (median {m_segs:.2f}), {HOUR / t_segs / 1e6:.1f} M readings/s",
        ],
        ["pipeline: feed_batch on those columns (median of 5)", f"{t_feed:.2f} s"],
        ["keep the poses (MemorySink, no copy)", f"{t_mem:.2f} s"],
        ["write them as .npz (`NpzPoseSink.close`, streamed)", f"{t_npz:.2f} s"],
        ["JSON lines: format the poses' q (repr of 4 floats a pose)", f"{t_q:.2f} s"],
        ["JSON lines: format t (each run of equal rows once)", f"{t_t:.2f} s"],
        ["JSON lines: all of the formatting (q, t, the lines)", f"{t_json:.2f} s"],
        ["JSON lines: write the text", f"{t_write:.2f} s"],
    ]
    return rows, sum(len(p) for p in pbs), len(runs)


_E2E = """
import resource, sys, time
from trackballd.controller import PipelineConfig
from trackballd.devices.formats.replay import open_recording
from trackballd.record.replayer import MemorySink, Replayer
mode = {"0": False, "thread": "thread", "process": "process"}[sys.argv[2]]
cfg = PipelineConfig()
t0, c0 = time.perf_counter(), time.process_time()
Replayer(open_recording(sys.argv[1]), cfg).run_offline(MemorySink(), overlap=mode)
r = resource.getrusage(resource.RUSAGE_CHILDREN)
print(time.perf_counter() - t0, time.process_time() - c0 + r.ru_utime + r.ru_stime)
"""


def _e2e_process(log: Path, mode: bool | str) -> tuple[float, float]:
    """`Replayer.run_offline` (poses kept in memory) in a fresh process, as the command
    line runs it (not in this one, whose heap is big by now): wall and CPU seconds."""
    import subprocess
    import sys

    arg = "0" if mode is False else str(mode)
    p = subprocess.run(
        [sys.executable, "-c", _E2E, str(log), arg], capture_output=True, text=True, check=True
    )
    wall, cpu = map(float, p.stdout.split())
    return wall, cpu


_STARTUP = (
    "import logging, trackballd.cli.main, trackballd.cli.record_cmds, "
    "trackballd.devices.formats.replay, trackballd.record.replayer, trackballd.record.configjson"
)


def _startup() -> float:
    """Wall seconds of a fresh Python importing what `trackballd replay` imports (with
    OpenBLAS's one thread, as the command sets it)."""
    import subprocess
    import sys

    env = {**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", _STARTUP], check=True, env=env)
    return time.perf_counter() - t0


def batch_loops_native() -> bool:
    from trackballd.controller import batch

    return batch._native is not None


def breakdown(tmp: Path, cfg: PipelineConfig) -> list[str]:
    """An hour of 1 kHz input: its stages (`_stages`), then end to end: the replay with the
    parser in this thread, a second thread and a forked child, and the real command line
    to .npz (with its parser in a child and not), to JSON lines and with the feed
    engine; and where the .npz command's time goes."""
    log = tmp / "hour.jsonl"
    write_log(log, synthesize(HOUR, seed=2), cfg)
    mb = os.path.getsize(log) / 1e6
    rows_b, n_poses, n_runs = _stages(log, cfg, tmp)

    modes: list[bool | str] = [False, "thread", "process"]
    walls: dict[bool | str, list[tuple[float, float]]] = {m: [] for m in modes}
    npz: dict[str, list[tuple[float, float, str]]] = {"off": [], "on": [], "python": []}
    starts: list[float] = []
    loads: list[float] = []
    for _ in range(5):  # interleaved, so all see the same load
        for m in modes:
            walls[m].append(_e2e_process(log, m))
        for k in npz:
            if k == "python":  # the batch path's sequential loops in Python, not C
                run = _cli_replay(log, tmp / "poses.npz", "--parallel", "on", env=PY_LOOPS)
            else:
                run = _cli_replay(log, tmp / "poses.npz", "--parallel", k)
            npz[k].append(run)
        starts.append(_startup())
        loads.append(os.getloadavg()[0])
    w = {m: statistics.median(x for x, _ in v) for m, v in walls.items()}
    c = {m: statistics.median(y for _, y in v) for m, v in walls.items()}
    wn = {k: statistics.median(x for x, _, _ in v) for k, v in npz.items()}
    cn = {k: statistics.median(y for _, y, _ in v) for k, v in npz.items()}
    own = {
        k: statistics.median(float(line.split(" in ")[1].split(" s")[0]) for _, _, line in v)
        for k, v in npz.items()
    }
    t_start = statistics.median(starts)
    w_seq = w[False]
    cli = {
        "jsonl": _cli_replay(log, tmp / "poses.jsonl"),
        "feed": _cli_replay(log, tmp / "feed.npz", "--engine", "feed"),
    }
    rows_e = [
        ["run_offline, parser in this thread", f"{w_seq:.2f} s", f"{c[False]:.2f} s", "1.00x"],
        ['run_offline, parser in a second thread (`overlap="thread"`)',
         f"{w['thread']:.2f} s", f"{c['thread']:.2f} s", f"{w['thread'] / w_seq:.2f}x"],
        ['run_offline, parser and free drags\' rotations in a forked child (`overlap="process"`)',
         f"{w['process']:.2f} s", f"{c['process']:.2f} s", f"{w['process'] / w_seq:.2f}x"],
        *[
            [f"`trackballd replay --speed max --out poses.npz --parallel {k}` (whole process)",
             f"{wn[k]:.2f} s", f"{cn[k]:.2f} s", f"{wn[k] / w_seq:.2f}x"]
            for k in ("off", "on")
        ],
        ["the same, `--parallel on`, with the batch path's C loops in Python and numpy "
         "(`TRACKBALLD_NATIVE=0`, as without a C compiler)",
         f"{wn['python']:.2f} s", f"{cn['python']:.2f} s", f"{wn['python'] / w_seq:.2f}x"],
        *[
            [f"`trackballd replay --speed max --out {what}` (whole process, 1 run)",
             f"{cli[k][0]:.2f} s", f"{cli[k][1]:.2f} s", f"{cli[k][0] / w_seq:.2f}x"]
            for k, what in (("jsonl", "poses.jsonl"), ("feed", "poses.npz --engine feed"))
        ],
    ]  # fmt: skip
    rows_w = [
        [
            k,
            f"{wn[k]:.2f} s",
            f"{t_start:.2f} s",
            f"{own[k]:.2f} s",
            f"{wn[k] - t_start - own[k]:.2f} s",
        ]
        for k in ("off", "on")
    ]
    return [
        "",
        "### Breakdown: an hour of 1 kHz input",
        "",
        f"{HOUR / 1e6:.1f} M readings, {n_poses / 1e6:.2f} M poses, log {mb:.1f} MB, "
        f"{n_runs} runs through feed_batch. Stages: CPU time of one thread, best of 2 "
        "(the parse: best and median of 5; feed_batch: median of 5; JSON: 1). The batch "
        "path's loops (the rim crossings, the commits and the free drags' rotations) run "
        + ("in C (controller/_native.c)" if batch_loops_native() else "in Python (not built)")
        + ".",
        "",
        table(["stage", "CPU"], rows_b),
        "",
        "End to end, same run, each in a fresh process: wall time and CPU time (a forked "
        "child's included), median of 5 interleaved (their time includes starting Python "
        "and the imports); load average "
        f"{min(loads):.1f}-{max(loads):.1f} (median {statistics.median(loads):.1f}) on "
        f"{os.cpu_count()} cores, so a second thread or process finds a free core only "
        "some of the time:",
        "",
        table(["what", "wall", "CPU", "x sequential"], rows_e),
        "",
        "Where the .npz command's wall time goes (medians of the 5): starting Python and "
        "the imports (a fresh `python -c` of the replay's imports), the command's own "
        "clock (`run_offline`: parse and pipeline), and the rest (opening the log, "
        "writing the .npz, exiting):",
        "",
        table(["--parallel", "whole", "start + imports", "run_offline", "rest"], rows_w),
        "",
        *[f"- npz --parallel {k}: {npz[k][-1][2]}" for k in ("off", "on")],
        *[f"- {k}: {cli[k][2]}" for k in cli],
    ]


def _jsonl_text(pbs: list) -> str:
    buf = io.StringIO()
    sink = JsonlPoseSink(buf)
    for p in pbs:
        sink.add_batch(p)
    return buf.getvalue()


def run() -> str:
    cfg = PipelineConfig()
    rows = synthesize()
    n = len(rows)
    tmp = Path(tempfile.mkdtemp(prefix="bench_replay_"))
    log = tmp / "run.jsonl"
    write_log(log, rows, cfg)
    size_mb = os.path.getsize(log) / 1e6

    def parse() -> int:
        segs = Replayer(open_recording(log), cfg)._segments()
        return sum(r.shape[1] for kind, _, r in segs if kind == "rows")

    t_parse, k = _best(parse)
    assert k == n

    batch = RelativeBatch("bench", rows[:, 0], rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 6])
    t_batch, pb = _best(lambda: Pipeline(cfg).feed_batch(batch))
    objs = [
        RelativeMotion(dx_, dy_, w, hw, bt, t_ns=t, seq=s, device_id="bench")
        for t, s, dx_, dy_, w, hw, bt in rows.tolist()
    ]

    def feed_all() -> int:
        pl = Pipeline(cfg)
        c = 0
        for r in objs:
            c += len(pl.feed(r))
        return c

    t_feed, n_feed = _best(feed_all, repeat=2)
    assert n_feed == len(pb)  # type: ignore[arg-type]
    objs.clear()  # free the 1.2 M objects before the next rows

    def e2e(engine: str):
        sink = MemorySink()
        st = Replayer(open_recording(log), cfg, engine=engine).run_offline(sink)
        return st, sink.columns

    t_auto, (st_auto, cols_auto) = _best(lambda: e2e("auto"))
    t_fe, (st_fe, cols_fe) = _best(lambda: e2e("feed"), repeat=1)
    a, f_ = cols_auto.arrays(), cols_fe.arrays()
    identical = bool(
        len(a["q"]) == len(f_["q"]) and (a["q"].view(np.int64) == f_["q"].view(np.int64)).all()
    )

    t_sp, q_sp = _best(lambda: scipy_replay(rows, cfg), repeat=1)
    ours_q = pb.q  # type: ignore[attr-defined]
    agree = _angle(q_sp, ours_q) if len(q_sp) == len(ours_q) else float("nan")

    cols = PoseColumns()
    cols.add_batch(pb)  # type: ignore[arg-type]
    n_poses = len(pb)  # type: ignore[arg-type]

    def write_jsonl() -> None:
        with open(tmp / "poses.jsonl", "w") as fh:
            JsonlPoseSink(fh).add_batch(pb)  # type: ignore[arg-type]

    def write_npz() -> None:
        s = NpzPoseSink(tmp / "poses.npz")
        s.columns = cols
        s.close()

    t_jsonl, _ = _best(write_jsonl, repeat=1)
    t_npz, _ = _best(write_npz)

    sl = rows[:100_000]
    readable = io.StringIO()
    readable.write(header_line({}))
    readable.write(
        render_records(
            [
                RelativeMotion(dx_, dy_, w, hw, bt, t_ns=t, seq=s, device_id="bench")
                for t, s, dx_, dy_, w, hw, bt in sl.tolist()
            ],
            compact=False,
        )
    )
    rpath = tmp / "readable.jsonl"
    rpath.write_text(readable.getvalue())
    t_readable, k2 = _best(lambda: sum(1 for _ in open_recording(rpath).items()), repeat=2)
    assert k2 == len(sl)
    hour = breakdown(tmp, cfg)
    for p in tmp.iterdir():
        p.unlink()
    tmp.rmdir()

    rows_out = [
        ["parse the compact log (no pipeline)", fmt_rate(n / t_parse), f"{t_parse:.2f} s"],
        ["pipeline only: feed_batch", fmt_rate(n / t_batch), f"{t_batch:.2f} s"],
        ["pipeline only: feed", fmt_rate(n / t_feed), f"{t_feed:.2f} s"],
        ["end to end, engine auto (batch here)", fmt_rate(n / t_auto), f"{t_auto:.2f} s"],
        ["end to end, engine feed", fmt_rate(n / t_fe), f"{t_fe:.2f} s"],
        ["scipy Rotation, vectorised per segment", fmt_rate(n / t_sp), f"{t_sp:.2f} s"],
        ["write poses as JSON lines", fmt_rate(n_poses / t_jsonl) + " poses", f"{t_jsonl:.2f} s"],
        ["write poses as .npz", fmt_rate(n_poses / t_npz) + " poses", f"{t_npz:.2f} s"],
        [
            "parse a readable log (100 k slice)",
            fmt_rate(len(sl) / t_readable),
            f"{t_readable:.2f} s",
        ],
    ]
    return "\n".join(
        [
            f"{n / 1e6:.1f} M readings (synthetic 1 kHz trackball, {n / 1000 / 60:.0f} min), "
            f"{n_poses / 1e6:.2f} M poses; compact log {size_mb:.1f} MB "
            f"({size_mb * 1e6 / n:.1f} bytes/reading). Best of 3 (feed and scipy: 2 and 1).",
            "",
            table(["what", "rate", "time"], rows_out),
            "",
            f"- batch vs feed poses bit-identical (engine auto vs feed): {identical}; "
            f"auto sent {st_auto.batched} readings through feed_batch, {st_auto.fed} through feed "
            f"(feed engine: {st_fe.fed}).",
            f"- scipy vs ours: {len(q_sp)} vs {len(ours_q)} poses, largest angle between them "
            f"{agree:.2e} rad.",
            f"- an hour at 1 kHz (3.6 M readings): end to end {3.6e6 / (n / t_auto):.2f} s "
            f"(auto), {3.6e6 / (n / t_fe):.2f} s (feed); pipeline alone "
            f"{3.6e6 / (n / t_batch):.2f} s (batch).",
            *hour,
        ]
    )


def against(other: str, n: int = 7) -> str:
    """The whole `trackballd replay HOUR --speed max --out X.npz` of this tree (with
    `--parallel off`, `on` and `auto`) beside the command `other` (another checkout's
    `.venv/bin/trackballd`), fresh processes, interleaved (the order reversed every
    round), median of `n`; the .npz files compared array by array."""
    import resource
    import subprocess
    import sys

    tmp = Path(tempfile.mkdtemp(prefix="bench_replay_vs_"))
    log = tmp / "hour.jsonl"
    write_log(log, synthesize(HOUR, seed=2), PipelineConfig())
    script = Path(sys.executable).parent / "trackballd"  # the console script, as `other`
    this = [str(script)] if script.exists() else [sys.executable, "-m", "trackballd.cli.main"]
    cmds = {"other": ([other], []), **{k: (this, ["--parallel", k]) for k in ("off", "on", "auto")}}
    res: dict[str, list[tuple[float, float]]] = {k: [] for k in cmds}
    loads = []
    order = list(cmds)

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime

    for i in range(n):
        for k in order if i % 2 == 0 else order[::-1]:
            exe, extra = cmds[k]
            c0, t0 = cpu(), time.perf_counter()
            subprocess.run(
                [*exe, "replay", str(log), "--speed", "max", "--out", str(tmp / f"{k}.npz"),
                 "--no-progress", *extra],
                capture_output=True, check=True,
            )  # fmt: skip
            res[k].append((time.perf_counter() - t0, cpu() - c0))
            loads.append(os.getloadavg()[0])
    same = {}
    with np.load(tmp / "other.npz") as ref:
        for k in ("off", "on", "auto"):
            with np.load(tmp / f"{k}.npz") as got:
                same[k] = list(got.keys()) == list(ref.keys()) and all(
                    got[a].dtype == ref[a].dtype and np.array_equal(got[a], ref[a]) for a in ref
                )
    for p in tmp.iterdir():
        p.unlink()
    tmp.rmdir()
    rows = [
        [
            f"`{other}`" if k == "other" else f"this tree, `--parallel {k}`",
            f"{statistics.median(w for w, _ in v):.2f} s",
            f"{min(w for w, _ in v):.2f}-{max(w for w, _ in v):.2f} s",
            f"{statistics.median(c for _, c in v):.2f} s",
            "" if k == "other" else ("yes" if same[k] else "NO"),
        ]
        for k, v in res.items()
    ]
    return "\n".join(
        [
            f"An hour of 1 kHz input, `trackballd replay --speed max --out x.npz` whole, "
            f"fresh processes, interleaved, median of {n}; load average "
            f"{min(loads):.1f}-{max(loads):.1f} (median {statistics.median(loads):.1f}) on "
            f"{os.cpu_count()} cores:",
            "",
            table(["command", "wall", "range", "CPU", "poses bit-identical"], rows),
        ]
    )


if __name__ == "__main__":
    import sys

    if sys.argv[1:2] == ["--against"]:
        # python -m bench.bench_replay --against ../main/.venv/bin/trackballd
        print(against(sys.argv[2]))
    else:
        print(run())
