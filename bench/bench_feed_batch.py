"""`Pipeline.feed_batch` alone on an hour of 1 kHz relative input (issue #18's replay goal:
the whole hour's feed_batch <= 0.3 s), per free drag configuration.

The input is `bench_replay`'s hour (`synthesize(HOUR, seed=2)`: drags of 0.2-3 s, hover
between them, a wheel click now and then), cut into the runs `Replayer` hands to
feed_batch (`MAX_RUN` readings). A 120 px sphere, so the cursor crosses the rim every few
dozen readings: most of the Python per reading was then per crossing (`_crossings`,
`commit_chain`; now in C, controller/_native.c, with the free drags' rotations, and the
table gives batch.py's own Python loops beside them). CPU time of this thread
(`time.process_time`), median of 5 after a warm-up, each configuration in a fresh
Pipeline.

    python -m bench feed_batch                       # the table, as `make bench` runs it
    python -m bench.bench_feed_batch --against main  # beside batch.py of another revision

`--against REV` loads `src/trackballd/controller/batch.py` as it was at git revision REV
into this process (against today's pipeline.py, so only revisions whose batch.py calls
what pipeline.py still has) and times both on the same input, interleaved, checking that
both give the same poses bit for bit.
"""

from __future__ import annotations

import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from bench.bench_replay import HOUR, synthesize
from bench.common import table
from trackballd.controller import EYE_TARGET, MappingConfig, Pipeline, PipelineConfig
from trackballd.controller import RelativeBatch as RB
from trackballd.controller import batch as batch_mod
from trackballd.record.replayer import MAX_RUN

REPEAT = 5
CONFIGS = {
    "arcball, object (the replay default)": PipelineConfig(),
    "trackball, object": PipelineConfig(mapping=MappingConfig(mode="trackball")),
    "arcball, hyperbolic sphere": PipelineConfig(sphere_mapping="hyperbolic"),
    "arcball, the eye": PipelineConfig(target=EYE_TARGET),
}


def hour_runs() -> list[RB]:
    rows = synthesize(HOUR, seed=2)
    return [
        RB("bench", r[:, 0], r[:, 2], r[:, 3], r[:, 4], r[:, 6])
        for r in (rows[i : i + MAX_RUN] for i in range(0, len(rows), MAX_RUN))
    ]


def feed_all(cfg: PipelineConfig, runs: list[RB], engine: ModuleType = batch_mod) -> list[Any]:
    pl = Pipeline(cfg)
    if engine is batch_mod:
        return [pl.feed_batch(b) for b in runs]
    return [engine.run_batch(pl, b) for b in runs]


def cpu(fn: Callable[[], object]) -> float:
    c0 = time.process_time()
    fn()
    return time.process_time() - c0


def crossings(cfg: PipelineConfig, runs: list[RB]) -> int:
    """Re-anchorings feed_batch makes on this input (counted on a pass not timed): the
    segments `_crossings` cuts a span into, less one a span."""
    pl = Pipeline(cfg)
    find = batch_mod._crossings
    n = 0

    def counting(*a: Any) -> tuple[list[float], list[float]]:
        nonlocal n
        segs, rims = find(*a)
        n += len(segs) // 6 - 1
        return segs, rims

    batch_mod._crossings = counting  # type: ignore[assignment]
    try:
        for b in runs:
            pl.feed_batch(b)
    finally:
        batch_mod._crossings = find  # type: ignore[assignment]
    return n


COLUMNS = [
    "configuration", "median", "min", "readings/s", "loops in Python", "bit-identical",
    "poses", "crossings",
]  # fmt: skip


def _with_loops(native: Any, fn: Callable[[], Any]) -> Any:
    """fn() with batch.py's C loops (controller/_native.c) or, for None, its Python ones."""
    saved = batch_mod._native
    batch_mod._native = native
    try:
        return fn()
    finally:
        batch_mod._native = saved


def run() -> str:
    runs = hour_runs()
    native = batch_mod._native
    peers = {"C": native, "Python": None} if native is not None else {"Python": None}
    rows = []
    for name, cfg in CONFIGS.items():
        outs = {k: _with_loops(n, lambda cfg=cfg: feed_all(cfg, runs)) for k, n in peers.items()}
        ref = outs["Python"]
        same = all(
            np.array_equal(a.q.view(np.int64), b.q.view(np.int64))
            and np.array_equal(a.t.view(np.int64), b.t.view(np.int64))
            for out in outs.values()
            for a, b in zip(out, ref, strict=True)
        )
        ts: dict[str, list[float]] = {k: [] for k in peers}
        for i in range(REPEAT):  # interleaved, the order reversed every round
            for k in list(peers)[:: 1 if i % 2 else -1]:
                ts[k].append(
                    _with_loops(peers[k], lambda cfg=cfg: cpu(lambda: feed_all(cfg, runs)))
                )
        med = {k: statistics.median(v) for k, v in ts.items()}
        first = next(iter(peers))
        n_poses = sum(len(p) for p in outs[first])
        rows.append(
            [
                name,
                f"{med[first]:.3f} s",
                f"{min(ts[first]):.3f} s",
                f"{HOUR / med[first] / 1e6:.1f} M/s",
                f"{med['Python']:.3f} s ({med['Python'] / med[first]:.2f}x)",
                "yes" if same else "NO",
                f"{n_poses:,}",
                f"{crossings(cfg, runs):,}",
            ]
        )
    loops = (
        "batch.py's loops in C (controller/_native.c), beside the same loops in Python "
        "and numpy (`TRACKBALLD_NATIVE=0`, as without a C compiler), interleaved"
        if native is not None
        else "controller/_native.c is not built here: batch.py's loops in Python and numpy"
    )
    return "\n".join(
        [
            f"An hour of 1 kHz input ({HOUR / 1e6:.1f} M readings, {len(runs)} runs of "
            f"{MAX_RUN}), CPU time of `feed_batch` alone, median and min of {REPEAT}; "
            f"{loops}. Goal: <= 0.3 s for the default configuration.",
            "",
            table(COLUMNS, rows),
        ]
    )


def load_revision(rev: str) -> ModuleType:
    """batch.py at git revision `rev`, as module trackballd.controller._batch_at_rev."""
    root = Path(__file__).resolve().parent.parent
    src = subprocess.run(
        ["git", "-C", str(root), "show", f"{rev}:src/trackballd/controller/batch.py"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    path = Path(tempfile.mkdtemp(prefix="bench_feed_batch_")) / "batch.py"
    path.write_text(src)
    name = "trackballd.controller._batch_at_rev"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def against(rev: str, repeat: int = 2 * REPEAT) -> str:
    """This tree's feed_batch beside `rev`'s batch.py, same input, same process, interleaved."""
    old = load_revision(rev)
    runs = hour_runs()
    lines = [f"feed_batch on the hour, CPU s, median (min) of {repeat}, interleaved:", ""]
    body = []
    for name, cfg in CONFIGS.items():
        engines = {rev: old, "this tree": batch_mod}
        outs = {k: feed_all(cfg, runs, e) for k, e in engines.items()}
        same = all(
            np.array_equal(a.q.view(np.int64), b.q.view(np.int64))
            and np.array_equal(a.t.view(np.int64), b.t.view(np.int64))
            for a, b in zip(outs[rev], outs["this tree"], strict=True)
        )
        ts: dict[str, list[float]] = {k: [] for k in engines}
        for i in range(repeat):
            for k in list(engines)[:: 1 if i % 2 else -1]:
                ts[k].append(cpu(lambda e=engines[k], c=cfg: feed_all(c, runs, e)))
        a, b = (statistics.median(ts[k]) for k in engines)
        body.append(
            [
                name,
                f"{a:.3f} ({min(ts[rev]):.3f})",
                f"{b:.3f} ({min(ts['this tree']):.3f})",
                f"{a / b:.2f}x",
                "yes" if same else "NO",
            ]
        )
    return "\n".join(
        [*lines, table(["configuration", rev, "this tree", "speed-up", "bit-identical"], body)]
    )


if __name__ == "__main__":
    if sys.argv[1:2] == ["--against"] and len(sys.argv) == 3:
        print(against(sys.argv[2]))
    else:
        print(run())
