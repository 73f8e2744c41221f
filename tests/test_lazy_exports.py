"""The packages whose re-exports load on first use (`trackballd._lazy`): the table, the
`TYPE_CHECKING` imports and `__all__` agree, every name resolves to the submodule's own
object, and importing one light submodule does not run the others."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "trackballd"


def _lazy_packages() -> list[Path]:
    return sorted(
        p for p in SRC.rglob("__init__.py") if "_lazy.exports(" in p.read_text(encoding="utf-8")
    )


def _declared(path: Path) -> tuple[dict[str, str], dict[str, str], list[str]]:
    """(name -> submodule) from the TYPE_CHECKING imports, the same from the exports()
    table, and __all__."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    typed: dict[str, str] = {}
    table: dict[str, str] = {}
    names: list[str] = []
    for node in tree.body:
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom) and imp.level == 1, ast.dump(imp)
                typed.update({a.name: str(imp.module) for a in imp.names})
        elif isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
            arg = node.value.args[1]
            assert isinstance(arg, ast.Dict)
            for k, v in zip(arg.keys, arg.values, strict=True):
                assert isinstance(k, ast.Constant) and isinstance(v, ast.Constant)
                table.update({name: k.value for name in v.value.split()})
        elif isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "__all__":
            names = list(ast.literal_eval(node.value))
    return typed, table, names


def _package(path: Path) -> str:
    return ".".join(("trackballd", *path.parent.relative_to(SRC).parts))


PACKAGES = _lazy_packages()


def test_the_lazy_packages_are_found() -> None:
    found = {_package(p) for p in PACKAGES}
    assert {"trackballd.stream", "trackballd.devices", "trackballd.viewer"} <= found


@pytest.mark.parametrize("path", PACKAGES, ids=_package)
def test_table_type_checking_imports_and_all_agree(path: Path) -> None:
    typed, table, names = _declared(path)
    assert typed == table
    assert sorted(names) == sorted(table)


@pytest.mark.parametrize("path", PACKAGES, ids=_package)
def test_every_name_resolves_to_the_submodules_object(path: Path) -> None:
    pkg = importlib.import_module(_package(path))
    _typed, table, _names = _declared(path)
    for name, sub in table.items():
        if pkg.__name__ == "trackballd.viewer":
            pytest.importorskip("moderngl")
        value = getattr(pkg, name)
        assert value is getattr(importlib.import_module(f"{pkg.__name__}.{sub}"), name)
        assert name in dir(pkg)
    assert not hasattr(pkg, "no_such_name")
    with pytest.raises(ImportError, match="no_such_name"):
        exec(f"from {pkg.__name__} import no_such_name", {})


def test_one_light_submodule_costs_only_itself() -> None:
    code = (
        "import sys, trackballd.stream.paths, trackballd.devices.serial.decoders; "
        "from trackballd.devices.formats import DEFAULT_MAX_PAUSE_MS; "
        "print(' '.join(sorted(sys.modules)))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mods = set(p.stdout.split())
    assert "trackballd.stream.paths" in mods and "trackballd.devices.serial.decoders" in mods
    for heavy in ("asyncio", "serial", "numpy", "trackballd.stream.server", "importlib.abc"):
        assert heavy not in mods, heavy
    # and the old module paths still import (devices/_moved.py), as the new modules
    code = "import trackballd.devices.gestures as g, trackballd.devices.sim.gestures as n; "
    code += "print(g is n)"
    strict = [sys.executable, "-W", "error::DeprecationWarning", "-c", code]
    p = subprocess.run(strict, capture_output=True, text=True)
    assert p.returncode != 0 and "is now trackballd.devices.sim.gestures" in p.stderr
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.strip() == "True"
