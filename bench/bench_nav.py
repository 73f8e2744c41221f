"""Navigation modes: Pipeline.feed per reading and batch replay rate for turntable and inertia.

* feed: the same hand-like relative drag readings as bench_controller (every reading
  moves), timed in groups of 1000 calls, the configurations in turn (so a machine whose
  load changes during the run loads every row alike), median of the per-call means
  (goal <= 3 us, as the seed's modes). Arcball without extras is the row for scale;
  then turntable for an object and for the eye, arcball and turntable with inertia
  (each motion is also sampled for the release velocity), arcball about a pivot.
* feed(Tick) while a released drag spins: the cost of one spin step.
* feed_batch: ten minutes of 1 kHz input (600 k readings, 1.5 s drags with 0.2 s
  pauses; with inertia every release starts a spin, and ticks are not part of the
  input here). Arcball with inertia is vectorised (the spans' poses are sampled for
  the release velocity); turntable runs its yaw and pitch clamp as a float loop and
  vectorises the quaternions; a pivot goes through feed (not measured here).
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import replace

from bench.bench_controller import GROUP, GROUPS, _config, _workload
from bench.common import fmt_rate, fmt_us, table

N_BATCH = 600_000


def _cfg(name: str):
    from trackballd.controller import EYE_TARGET

    base = _config("turntable" if "turntable" in name else "arcball")
    if "eye" in name:
        base = replace(base, target=EYE_TARGET)
    if "inertia" in name:
        base = replace(base, inertia=True)
    if "pivot" in name:
        base = replace(base, pivot=(0.5, 0.2, -1.0))
    return base


def _feed_costs(names, data) -> dict[str, float]:
    """Median per-call cost of each configuration, the groups of 1000 calls timed in turn
    (round robin), so a machine whose load changes during the run loads every row alike."""
    from trackballd.controller import Pipeline
    from trackballd.devices.readings import RelativeMotion

    t_ns, dx, dy, _, _ = data
    n = GROUP * GROUPS
    readings = [
        RelativeMotion(dx=int(a), dy=int(b), buttons=1, t_ns=int(t), device_id="tb")
        for a, b, t in zip(dx[:n].tolist(), dy[:n].tolist(), t_ns[:n].tolist(), strict=True)
    ]
    feeds = {}
    for name in names:
        pl = Pipeline(_cfg(name))
        pl.feed(RelativeMotion(buttons=1, device_id="tb"))
        feeds[name] = pl.feed
    means: dict[str, list[float]] = {name: [] for name in names}
    for g in range(GROUPS):
        chunk = readings[g * GROUP : (g + 1) * GROUP]
        for name in names:
            feed = feeds[name]
            t0 = time.perf_counter()
            for r in chunk:
                feed(r)
            means[name].append((time.perf_counter() - t0) / GROUP)
    return {name: statistics.median(m) for name, m in means.items()}


def _tick_cost(name: str) -> float:
    from trackballd.controller import Pipeline
    from trackballd.devices.readings import RelativeMotion, Tick

    pl = Pipeline(replace(_cfg(name), damping_s=1e3))  # a spin that outlasts the bench
    pl.feed(RelativeMotion(buttons=1, t_ns=0, device_id="tb"))
    for i in range(1, 60):
        pl.feed(RelativeMotion(3, 1, buttons=1 if i < 59 else 0, t_ns=i * 1_000_000,
                               device_id="tb"))  # fmt: skip
    assert pl.spin is not None
    ticks = [Tick(t_ns=10**8 + i * 1_000_000) for i in range(GROUP * GROUPS)]
    feed = pl.feed
    means = []
    for g in range(GROUPS):
        chunk = ticks[g * GROUP : (g + 1) * GROUP]
        t0 = time.perf_counter()
        for r in chunk:
            feed(r)
        means.append((time.perf_counter() - t0) / GROUP)
    return statistics.median(means)


def _batch(name: str, data) -> tuple[float, int]:
    from trackballd.controller import Pipeline, RelativeBatch

    batch = RelativeBatch("tb", *(a[:N_BATCH] for a in data))
    best = math.inf
    rows = 0
    for _ in range(2):
        pl = Pipeline(_cfg(name))
        t0 = time.perf_counter()
        out = pl.feed_batch(batch)
        best = min(best, time.perf_counter() - t0)
        rows = len(out)
    return best, rows


def run() -> str:
    fast = _workload(N_BATCH, speed=1.0, every_moves=True)
    slow = _workload(N_BATCH, speed=0.3)
    names = (
        "arcball, object (the seed's mode, for scale)",
        "turntable, object",
        "turntable, eye",
        "turntable + inertia, object",
        "arcball + inertia, object",
        "arcball about a pivot, object",
    )
    costs = _feed_costs(names, fast)
    rows = [[f"trackballd Pipeline.feed, {n}", fmt_us(costs[n])] for n in names]
    for n in ("arcball + inertia, object", "turntable + inertia, object"):
        rows.append([f"trackballd Pipeline.feed(Tick) while spinning, {n}", fmt_us(_tick_cost(n))])
    feed_table = table(["per moving reading (every reading moves)", "median"], rows)
    brows = []
    for label, data in (
        ("~300 px/s, 70 % of readings zero", slow),
        ("~1200 px/s, every reading moves", fast),
    ):
        for n in (
            "arcball, object (vectorised, for scale)",
            "turntable, object",
            "turntable + inertia, object",
            "arcball + inertia, object",
        ):
            secs, nrows = _batch(n, data)
            brows.append(
                [f"feed_batch, {n}, {label}", f"{secs:.3f} s", fmt_rate(N_BATCH / secs),
                 f"{nrows:,}"]
            )  # fmt: skip
    batch_table = table(
        ["10 min of 1 kHz input (600 k readings)", "time (best of 2)", "rate", "poses"], brows
    )
    return (
        "Relative-device drags, 640x480 viewport, sphere radius 120 px, gain 1 "
        "(the workload of bench_controller).\n\n"
        + feed_table
        + "\n\n"
        + batch_table
        + "\n\nGoal: feed <= 3 us median per reading, as the seed's modes."
    )
