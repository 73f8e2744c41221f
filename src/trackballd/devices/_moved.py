"""The module paths before the per-backend layout, kept importable for scripts written
against them (`import trackballd.devices.logfile` gives `trackballd.devices.formats.logfile`
itself, with a DeprecationWarning naming the new path). No code of ours uses them.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Sequence
from types import ModuleType

# The import system takes any object with these methods: deriving from importlib.abc's
# classes only for the type checker keeps that module (it imports importlib.resources)
# out of every start-up, as `TYPE_CHECKING = False` keeps typing out (trackballd._lazy).
TYPE_CHECKING = False
if TYPE_CHECKING:
    import importlib.machinery
    from importlib.abc import Loader as _LoaderBase
    from importlib.abc import MetaPathFinder as _FinderBase
else:
    _LoaderBase = _FinderBase = object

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


class _Alias(_LoaderBase):
    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{spec.name} is now {self.new}", DeprecationWarning, stacklevel=2)
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        pass  # the real module ran when it was imported under its own name


class _Finder(_FinderBase):
    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        import importlib.util  # here: only an old path needs it, not every start-up

        return importlib.util.spec_from_loader(fullname, _Alias(new))


def install() -> None:
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
