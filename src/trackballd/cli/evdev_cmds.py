"""The evdev parts of `trackballd devices` and `trackballd decode`.

Registered after hid_cmds (cli/main.py): it adds an evdev section to `devices` (after the
HID one) and lets `decode` read evemu and libinput-record files, by wrapping those
commands' functions, so the two backends' listings stay in their own modules.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

Command = Callable[[argparse.Namespace], int]


def register(sub: argparse._SubParsersAction) -> None:
    devices = sub.choices.get("devices")
    if devices is not None:
        devices.add_argument(
            "--probe-grab",
            action="store_true",
            help="try EVIOCGRAB on each readable evdev node and release it at once (says "
            "whether another program, e.g. spacenavd, holds it)",
        )
        devices.set_defaults(func=_with_evdev_devices(devices.get_default("func")))
    decode = sub.choices.get("decode")
    if decode is not None:
        decode.description = (decode.description or "") + (
            " evemu (evemu-record) and libinput-record files are decoded with the evdev "
            "decoder, from the capabilities in the file."
        )
        decode.set_defaults(func=_with_evdev_decode(decode.get_default("func")))


# -- devices ------------------------------------------------------------------


def _with_evdev_devices(hid_devices: Command) -> Command:
    def run(args: argparse.Namespace) -> int:
        rc = hid_devices(args)
        if not getattr(args, "udev_rules", False):  # --udev-rules prints the hidraw rule file
            print_evdev_devices(args)
        return rc

    return run


def _url_for(node: Any, nodes: list[Any]) -> str:
    same = [n for n in nodes if n.vidpid == node.vidpid]
    if len(same) == 1 and (node.caps.vid or node.caps.pid):
        return f"evdev://{node.vidpid}"
    by_id = [p for p in node.by_id if "/by-id/" in p]
    return f"evdev://{by_id[0] if by_id else node.path}"


def print_evdev_devices(args: argparse.Namespace) -> None:
    from ..devices.evdev.listing import (
        UDEV_CLASS_RULE,
        UDEV_RULE_PATH,
        access,
        count_event_nodes,
        enumerate_nodes,
        probe_grab,
        recommend,
        udev_rule_line,
    )

    nodes = enumerate_nodes(pointing_only=not getattr(args, "all", False))
    rows = []
    for n in nodes:
        ok, problem = access(n)
        if ok:
            grab = probe_grab(n.path) if getattr(args, "probe_grab", False) else "possible"
        else:
            grab = "no (cannot open)"
        rows.append((n, ok, problem, grab))
    if getattr(args, "json", False):
        for n, ok, problem, grab in rows:
            print(
                json.dumps(
                    {
                        "backend": "evdev",
                        "vid": f"{n.caps.vid:04x}",
                        "pid": f"{n.caps.pid:04x}",
                        "name": n.caps.name,
                        "path": n.path,
                        "by_id": list(n.by_id),
                        "url": _url_for(n, nodes),
                        "kind": n.caps.kind,
                        "capabilities": n.caps.summary(),
                        "udev": n.udev_kinds,
                        "driver": n.driver,
                        "can_open": ok,
                        "grab": grab,
                        "problem": problem,
                    }
                )
            )
        return
    print()
    if not nodes:
        total = count_event_nodes()
        why = (
            "no /sys/class/input here"
            if total is None
            else "no input event nodes at all: a container or VM without input devices?"
            if total == 0
            else f"none of the {total} event nodes is a pointing device; --all lists them"
        )
        print(f"No evdev pointing devices found ({why}).")
        return
    print(f"{len(nodes)} evdev {'node' if len(nodes) == 1 else 'nodes'}:")
    denied = False
    for n, ok, problem, grab in rows:
        print(f"  {n.vidpid}  {n.caps.name}")
        links = "".join(f"  ({p})" for p in n.by_id if "/by-id/" in p)
        print(f"      node:   {n.path}{links}")
        print(f"      url:    {_url_for(n, nodes)}" + ("  (?grab=1: exclusive)" if ok else ""))
        udev = f"  [udev: {', '.join(n.udev_kinds)}]" if n.udev_kinds else ""
        print(f"      kind:   {n.caps.summary()}{udev}")
        if n.driver:
            print(f"      driver: {n.driver}")
        print(f"      use:    {recommend(n)}")
        if ok:
            print(f"      open:   yes; grab: {grab}")
        else:
            print(f"      open:   no: {problem}")
            if "permission" in problem:
                denied = True
                print(f"      fix:    {udev_rule_line(n)}")
    if denied:
        print()
        print(f"To let the seat's user open evdev mice and trackballs, install {UDEV_RULE_PATH}")
        print(f"  ({UDEV_CLASS_RULE}):")
        print(f"  sudo install -m 0644 {UDEV_RULE_PATH} /etc/udev/rules.d/")
        print("  sudo udevadm control --reload-rules && sudo udevadm trigger")
        print("and add the 'fix:' lines above to it for other devices (docs/devices.md).")


# -- decode ---------------------------------------------------------------------


def _with_evdev_decode(hid_decode: Command) -> Command:
    def run(args: argparse.Namespace) -> int:
        fmt = _evdev_format(args.file)
        if fmt is None:
            return hid_decode(args)
        return decode_evdev_file(args.file, fmt, skip_bad=args.skip_bad)

    return run


def _evdev_format(path: str) -> str | None:
    if path == "-":
        return None  # standard input is read by the hid-recorder decoder
    from ..devices.formats.evdevrec import sniff

    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            head = f.read(65536)
    except OSError:
        return None  # let the HID decoder report it as it does
    return sniff(head)


def decode_evdev_file(path: str, fmt: str, *, skip_bad: bool = False) -> int:
    from ..devices.formats.evdevrec import open_evdev_recording
    from ..devices.readings import AbsolutePosition, Contacts, MultiAxis, RelativeMotion
    from ..errors import LogFormatError
    from .hid_cmds import reading_json

    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except UnicodeDecodeError as e:
        raise LogFormatError(f"not a text file (bad UTF-8 at byte {e.start})", path) from None
    except OSError as e:
        raise LogFormatError(f"cannot read: {e.strerror}", path) from None
    rec = open_evdev_recording(path, text, fmt, skip_bad=skip_bad)
    many = len(rec.devices) > 1
    out = sys.stdout
    for _line, r in rec.records():
        if isinstance(r, RelativeMotion | AbsolutePosition | MultiAxis | Contacts):
            obj = reading_json(r)
            if many:
                obj["device"] = r.device_id
            out.write(json.dumps(obj) + "\n")
    out.flush()
    if rec.stats.skipped:
        print(
            f"trackballd decode: {path}: skipped {len(rec.stats.skipped)} bad line(s)",
            file=sys.stderr,
        )
    return 0


__all__ = ["decode_evdev_file", "print_evdev_devices", "register"]
