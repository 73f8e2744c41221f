"""`make bench`: runs every bench/bench_*.py, writes bench/results/<name>.md, prints them.

Each module defines `run() -> str` returning a Markdown section. Peers are
measured in the same run, side by side, so only ratios are compared across
machines. `python -m bench NAME ...` runs only the named modules.
"""

from __future__ import annotations

import importlib
import pkgutil
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"


def main(argv: list[str]) -> int:
    names = sorted(
        m.name[len("bench_") :]
        for m in pkgutil.iter_modules([str(HERE)])
        if m.name.startswith("bench_")
    )
    # Modules with DEFAULT = False (the kernel tier boots a VM) run only when named.
    wanted = argv or [
        n for n in names if getattr(importlib.import_module(f"bench.bench_{n}"), "DEFAULT", True)
    ]
    unknown = sorted(set(wanted) - set(names))
    if unknown:
        print(f"unknown benchmarks {unknown}; have {names}", file=sys.stderr)
        return 2
    RESULTS.mkdir(exist_ok=True)
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    for name in wanted:
        mod = importlib.import_module(f"bench.bench_{name}")
        t0 = time.perf_counter()
        body = mod.run()
        took = time.perf_counter() - t0
        text = (
            f"# bench: {name}\n\n{stamp}, {platform.python_implementation()} "
            f"{platform.python_version()}, {platform.machine()}, run took {took:.1f} s\n\n{body}\n"
        )
        (RESULTS / f"{name}.md").write_text(text)
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
