"""The import rules of docs/architecture.md, checked on the source (no import needed).

Top level: geometry < devices < controller < stream < (daemon, viewer) < cli, with config
and record beside. Inside devices: a backend's subpackage (hid, serial, evdev, sim) uses
only the core modules and itself, and formats/ parses files with the backends' sans-I/O
decoders, never their I/O modules.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "trackballd"

# What each top-level package may import (besides itself, errors, __version__, _lazy,
# the helper packages use to load their re-exports on first use, and native, which loads
# the C extensions beside the Python they stand in for).
ALLOWED = {
    "geometry": set(),
    "devices": set(),
    "controller": {"geometry", "devices"},
    "config": {"geometry", "devices", "controller"},
    "record": {"geometry", "devices", "controller"},
    "stream": {"geometry", "controller"},
    "viewer": {"geometry", "devices", "controller", "stream"},
    "daemon": {"geometry", "devices", "controller", "stream", "config", "record"},
    "cli": {"geometry", "devices", "controller", "stream", "config", "record", "daemon", "viewer"},
}
ALWAYS = {"errors", "__version__", "_lazy", "native"}
BACKENDS = {"hid", "serial", "evdev", "sim"}
DEVICE_CORE = {"readings", "base", "urls"}
IO_MODULES = {"backend", "transport", "device", "virtual", "listing"}


def _imports(path: Path) -> list[tuple[int, list[str]]]:
    """(line, absolute module path split on dots) for every trackballd import in a file."""
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    pkg = parts[:-1]  # a module's package; an __init__'s own package is parts[:-1] too
    out: list[tuple[int, list[str]]] = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)]
                mod = base + (node.module.split(".") if node.module else [])
            else:
                mod = (node.module or "").split(".")
            if mod[0] != "trackballd":
                continue
            if node.module is None or (node.level == 0 and len(mod) < 3):
                out.extend((node.lineno, [*mod, a.name]) for a in node.names)
            else:
                out.append((node.lineno, mod))
        elif isinstance(node, ast.Import):
            out.extend(
                (node.lineno, a.name.split("."))
                for a in node.names
                if a.name.startswith("trackballd.")
            )
    return out


SOURCES = sorted(p for p in SRC.rglob("*.py") if "__pycache__" not in p.parts)


def test_the_source_tree_is_found() -> None:
    assert len(SOURCES) > 50
    assert {p.relative_to(SRC).parts[0] for p in SOURCES} >= set(ALLOWED)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(SRC)))
def test_imports_point_down(path: Path) -> None:
    here = path.relative_to(SRC).parts
    top = here[0] if len(here) > 1 else None
    if top is None:  # __main__, errors, __init__: entry points and the exception tree
        return
    bad = []
    for line, mod in _imports(path):
        target = mod[1] if len(mod) > 1 else ""
        if target in ALWAYS or target == top:
            continue
        if target not in ALLOWED.get(top, set()):
            bad.append(f"line {line}: {top} imports {'.'.join(mod)}")
    assert not bad, "\n".join(bad)


DEVICE_SOURCES = [p for p in SOURCES if p.relative_to(SRC).parts[0] == "devices"]


@pytest.mark.parametrize("path", DEVICE_SOURCES, ids=lambda p: str(p.relative_to(SRC)))
def test_devices_backends_and_formats_stay_apart(path: Path) -> None:
    here = path.relative_to(SRC).parts
    sub = here[1] if len(here) > 2 else None
    bad = []
    for line, mod in _imports(path):
        if mod[:2] != ["trackballd", "devices"] or len(mod) < 3:
            continue
        target = mod[2]
        if sub in BACKENDS and target != sub and target not in DEVICE_CORE:
            bad.append(f"line {line}: backend {sub} imports {'.'.join(mod)}")
        if sub == "formats" and target in BACKENDS and len(mod) > 3 and mod[3] in IO_MODULES:
            bad.append(f"line {line}: formats/ imports the I/O module {'.'.join(mod)}")
    assert not bad, "\n".join(bad)
