"""Package re-exports loaded on first use (PEP 562): importing one small module of a
package (`trackballd.stream.paths`) does not run the rest of it (the asyncio server), and
`from trackballd.stream import PoseClient` still works.

    TYPE_CHECKING = False
    if TYPE_CHECKING:  # what type checkers and readers see
        from .client import DeviceState, PoseClient
    __getattr__, __dir__ = _lazy.exports(__name__, {"client": "DeviceState PoseClient"})

`TYPE_CHECKING = False` rather than `typing.TYPE_CHECKING`: type checkers take any
constant of that name as true, and importing typing (~4 ms) is what a light module of
the package should not cost. tests/test_lazy_exports.py checks that the table, the
`TYPE_CHECKING` imports and `__all__` name the same things, and that each name resolves.
"""

from __future__ import annotations

import importlib
import sys

TYPE_CHECKING = False
if TYPE_CHECKING:
    from collections.abc import Callable, Mapping
    from typing import Any


def exports(
    package: str, table: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """`__getattr__` and `__dir__` for `package`, whose submodule `sub` holds the names
    `table[sub]` (separated by spaces). A name is imported on first use, then kept in
    the package."""
    where = {name: sub for sub, names in table.items() for name in names.split()}

    def __getattr__(name: str) -> Any:
        sub = where.get(name)
        if sub is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{sub}"), name)
        setattr(sys.modules[package], name, value)  # later lookups skip __getattr__
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *where})

    return __getattr__, __dir__
