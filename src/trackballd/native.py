"""The project's optional C extensions, loaded in one way: controller/_native.c (the
batch path's loops and `new_pose`) and stream/_wire.c (the stream client's per-pose
decode and the publisher's `publish_pose_now`).

Each is the Python code beside it, to the bit, built by setup.py when a C compiler and
Python's headers are there; without them, or with TRACKBALLD_NATIVE=0 (benchmarks
compare the two), or when a stale build is not the source's version, the Python runs.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

# The only modules `load` imports: a fixed name, never one from input.
EXTENSIONS = frozenset({"trackballd.controller._native", "trackballd.stream._wire"})


def load(name: str, version: int) -> ModuleType | None:
    """The extension module `name` when it is built, wanted and of `version`; else None."""
    if name not in EXTENSIONS:
        raise ValueError(f"{name} is not one of trackballd's C extensions")
    if os.environ.get("TRACKBALLD_NATIVE", "1") == "0":
        return None
    try:
        mod = importlib.import_module(name)
    except ImportError:
        return None
    return mod if getattr(mod, "VERSION", None) == version else None
