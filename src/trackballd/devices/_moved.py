"""The module paths before the per-backend layout, kept importable for scripts written
against them (`import trackballd.devices.logfile` gives `trackballd.devices.formats.logfile`
itself, with a DeprecationWarning naming the new path). No code of ours uses them.

Every `import trackballd...` runs this file, so it costs no more than its table: the
finder and the loader follow importlib's protocols without importing `importlib.abc`
(which pulls in `importlib.resources`: ~20 ms on the host, half of `trackballd.devices`).
The finder is last on `sys.meta_path`, so only imports nothing else found ask it.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import TYPE_CHECKING, cast

if TYPE_CHECKING:
    from importlib.abc import Loader

MOVED = {
    "trackballd.devices.logfile": "trackballd.devices.formats.logfile",
    "trackballd.devices.hidrecorder": "trackballd.devices.formats.hidrecorder",
    "trackballd.devices.serialrec": "trackballd.devices.formats.serialrec",
    "trackballd.devices.replay": "trackballd.devices.formats.replay",
    "trackballd.devices.evdev.evemu": "trackballd.devices.formats.evemu",
    "trackballd.devices.evdev.librecord": "trackballd.devices.formats.librecord",
    "trackballd.devices.evdev.recordings": "trackballd.devices.formats.evdevrec",
    "trackballd.devices.simulated": "trackballd.devices.sim.device",
    "trackballd.devices.gestures": "trackballd.devices.sim.gestures",
}


class _Alias:
    """A loader: the module is the one at the new path."""

    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: ModuleSpec) -> ModuleType:
        warnings.warn(f"{spec.name} is now {self.new}", DeprecationWarning, stacklevel=2)
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        pass  # the real module ran when it was imported under its own name


class _Finder:
    """A meta path finder for the names in MOVED."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        new = MOVED.get(fullname)
        return None if new is None else ModuleSpec(fullname, cast("Loader", _Alias(new)))


def install() -> None:
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
