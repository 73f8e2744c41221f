"""Scripts written against the flat devices/ layout keep working, and are told the new path."""

from __future__ import annotations

import importlib
import sys

import pytest

from trackballd.devices._moved import MOVED


@pytest.mark.parametrize(("old", "new"), sorted(MOVED.items()))
def test_an_old_module_path_is_the_new_module(old: str, new: str) -> None:
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=new.replace(".", r"\.")):
        mod = importlib.import_module(old)
    assert mod is importlib.import_module(new)
    sys.modules.pop(old, None)


def test_from_import_of_an_old_name_works() -> None:
    sys.modules.pop("trackballd.devices.logfile", None)
    with pytest.warns(DeprecationWarning):
        from trackballd.devices.logfile import LogWriter  # type: ignore[import-not-found]
    from trackballd.devices.formats.logfile import LogWriter as New

    assert LogWriter is New
    sys.modules.pop("trackballd.devices.logfile", None)


def test_an_unknown_module_is_still_an_import_error() -> None:
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("trackballd.devices.no_such_module")
