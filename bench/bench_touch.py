"""Touch gestures: Pipeline.feed per Contacts reading (docs/controller.md, "Touch gestures").

A finger moving in a circle on a 0..10000 pad (every reading moves): one finger, absolute
and relative (`touch` profile key), and two fingers turning and spreading about their
centroid (pan + pinch + twist at once). A relative mouse drag (bench_controller's workload)
is the row for scale. The configurations are timed in turn, groups of 1000 calls, median
of the per-call means. A touchpad reports ~100-200 frames/s, so even 20 us a reading would
be 0.4 % of one core; the row is here to see it stays near a mouse reading's cost.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import replace

from bench.bench_controller import GROUP, GROUPS, _config
from bench.common import fmt_us, table

PAD = 10_000


def _readings(name: str, n: int) -> list:
    from trackballd.devices.readings import Contact, Contacts, RelativeMotion

    out = []
    for i in range(n):
        a = 2 * math.pi * (i % 2000) / 2000
        t = (i + 1) * 5_000_000
        if name == "mouse":
            out.append(RelativeMotion(round(3 * math.cos(a)) or 1, round(3 * math.sin(a)),
                                      buttons=1, t_ns=t, device_id="m"))  # fmt: skip
            continue
        x, y = 5000 + 1500 * math.cos(a), 5000 + 1500 * math.sin(a)
        if name.startswith("one"):
            cs = (Contact(0, 1, round(x), round(y)),)
        else:
            r = 2000 + 500 * math.sin(3 * a)
            dx, dy = r * math.cos(a / 2), r * math.sin(a / 2)
            cs = (
                Contact(0, 1, round(5000 - dx), round(5000 - dy)),
                Contact(1, 2, round(5000 + dx), round(5000 + dy)),
            )
        out.append(Contacts(cs, 0, PAD, 0, PAD, t_ns=t, device_id="pad"))
    return out


def _pipeline(name: str):
    from trackballd.controller import MappingConfig, Pipeline

    cfg = _config("arcball")
    if name == "one, relative":
        cfg = replace(cfg, mapping=MappingConfig(touch="relative"))
    pl = Pipeline(cfg)
    return pl


def run() -> str:
    names = ["mouse", "one, absolute", "one, relative", "two"]
    n = GROUP * GROUPS
    data = {name: _readings(name, n) for name in names}
    feeds = {}
    for name in names:
        pl = _pipeline(name)
        pl.feed(data[name][0])
        feeds[name] = pl.feed
    means: dict[str, list[float]] = {name: [] for name in names}
    for g in range(GROUPS):
        for name in names:
            chunk = data[name][g * GROUP : (g + 1) * GROUP]
            feed = feeds[name]
            t0 = time.perf_counter()
            for r in chunk:
                feed(r)
            means[name].append((time.perf_counter() - t0) / GROUP)
    label = {
        "mouse": "relative mouse drag, arcball (for scale)",
        "one, absolute": "Contacts, one finger, touch = absolute (arcball)",
        "one, relative": "Contacts, one finger, touch = relative (virtual cursor, rim re-anchors)",
        "two": "Contacts, two fingers: pan + pinch + twist",
    }
    rows = [
        (f"trackballd Pipeline.feed, {label[k]}", fmt_us(statistics.median(v)))
        for k, v in means.items()
    ]
    return (
        "Every reading moves; 640x480 viewport, sphere radius 120 px, pad 0..10000.\n\n"
        + table(["per reading", "median"], rows)
        + "\n\nA touchpad sends ~100-200 frames/s: the cost is for scale, not a budget."
    )
