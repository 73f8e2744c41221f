"""The shipped udev rule, applied by the real udev rules engine to real device nodes.

The guest runs no udev daemon, but `udevadm test` evaluates every rules file against a
device's sysfs entry exactly as udevd would on a hotplug event (without running RUN
programs) and prints the resulting properties and tags. Our rule is installed in the
guest's /etc/udev/rules.d (a tmpfs overlay: the host is untouched) and must tag the
nodes of pointing devices `uaccess` (logind's ACL for the seat's user), never a
keyboard's: a keyboard's hidraw or event node carries every key typed.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from .conftest import data_files

REPO = Path(__file__).resolve().parent.parent.parent
RULES = sorted(p for d in ("src", "config") for p in (REPO / d).glob("**/70-trackballd.rules"))
FILES = {f.id: f for f in data_files("descriptors", "spacemouse")}
INSTALLED = Path("/etc/udev/rules.d/70-trackballd.rules")


def tags(node: str) -> set[str]:
    sysfs = "/sys/class/" + ("hidraw/" if "hidraw" in node else "input/") + node.split("/")[-1]
    out = subprocess.run(
        ["udevadm", "test", "--action=add", sysfs],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    # `udevadm test` stores what it found under the node's device number, and a later
    # device given that number would inherit it: forget it again.
    st = os.stat(node)
    dev = f"c{os.major(st.st_rdev)}:{os.minor(st.st_rdev)}"
    for stale in [Path("/run/udev/data") / dev, *Path("/run/udev/tags").glob(f"*/{dev}")]:
        stale.unlink(missing_ok=True)
    found: set[str] = set()
    for line in out.splitlines():
        if line.startswith(("TAGS=", "CURRENT_TAGS=")):
            found |= {t for t in line.split("=", 1)[1].split(":") if t}
    return found


@pytest.fixture(scope="module")
def rule() -> Iterator[Path]:
    if shutil.which("udevadm") is None:
        pytest.skip("no udevadm on this machine (Debian package udev)")
    assert RULES, "no 70-trackballd.rules in the repository"
    INSTALLED.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(RULES[0], INSTALLED)
    yield RULES[0]
    INSTALLED.unlink()


def test_rule_grants_a_3d_mouse_and_never_a_keyboard(rule: Path, make_uhid) -> None:
    mouse3d = make_uhid(FILES["3dconnexion_split_layout_abs_synthesized.rdesc"]).create()
    keyboard = make_uhid(FILES["logitech_g502_hero_kbd_iface_046d_c08b.rdesc"]).create()
    assert "uaccess" in tags(mouse3d.hidraw[0]), f"{rule} does not grant {mouse3d}"
    for node in keyboard.hidraw + keyboard.events:
        assert "uaccess" not in tags(node), f"{rule} grants the keyboard's {node}"


def test_rule_grants_a_mouse_event_node(rule: Path, make_uhid) -> None:
    """evdev nodes: a mouse's event node (ID_INPUT_MOUSE, set by udev's input_id) is
    granted when the rule covers evdev; without an evdev part, nothing is."""
    text = rule.read_text()
    mouse = make_uhid(FILES["logitech_m90_046d_c05a.rdesc"]).create()
    got = {n: "uaccess" in tags(n) for n in mouse.events}
    if "ID_INPUT_MOUSE" in text:
        assert all(got.values()), got
    else:
        assert not any(got.values()), got
