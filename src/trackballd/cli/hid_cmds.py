"""`trackballd devices` (HID pointing devices) and `trackballd decode FILE` (hid-recorder -> JSON).

`decode` prints one JSON object per reading, one per line, with the values as
the device reports them (HID convention, before any profile or mapping):

    {"t_ns": 0, "kind": "relative", "dx": 0, "dy": -5, "wheel": 0, "hwheel": 0, "buttons": 0}
    {"t_ns": ..., "kind": "absolute", "x": .., "y": .., "x_min": .., "x_max": .., "y_min": ..,
     "y_max": .., "pressure": 0.0, "touching": true, "buttons": 0}
    {"t_ns": ..., "kind": "multiaxis", "tx": .., "ty": .., "tz": .., "rx": .., "ry": .., "rz": ..,
     "buttons": 0}

Recordings of several devices (`D:` lines) add `"device": N` to each object.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import TYPE_CHECKING, Any

from ..errors import DescriptorError, DeviceError, LogFormatError, ReportError

if TYPE_CHECKING:
    from ..devices.readings import Contacts, Motion

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    from ..devices.hid.backend import BACKEND_MODULES, DEFAULT_BACKEND

    p = sub.add_parser(
        "devices",
        description=(
            "List HID pointing devices (mice, trackballs, touchpads, tablets, 3D mice) with "
            "VID:PID, name, path, kind, the fields their report descriptor declares, the URL "
            "to use, and whether this user may open them (with the fix when not)."
        ),
    )
    p.add_argument("--all", action="store_true", help="list every HID device, not only pointers")
    p.add_argument("--json", action="store_true", help="one JSON object per device")
    p.add_argument(
        "--backend",
        choices=sorted(BACKEND_MODULES),
        default=DEFAULT_BACKEND,
        help=f"which hidapi backend to list with (default {DEFAULT_BACKEND}: /dev/hidraw* "
        "nodes on any bus; libusb: USB only, see docs/devices.md)",
    )
    p.add_argument(
        "--udev-rules",
        action="store_true",
        help="print the udev rule file that lets the user at the seat open pointing devices "
        "(install: trackballd devices --udev-rules | sudo tee "
        "/etc/udev/rules.d/70-trackballd.rules)",
    )
    p.set_defaults(func=run_devices)

    d = sub.add_parser(
        "decode",
        description=(
            "Decode a hid-recorder file (R:, N:, I:, E: lines as the Linux HID tools write "
            "them) with its own report descriptor and print one JSON reading per line. "
            "Exits 1 when it holds reports but none decodes (stderr says why: a vendor-defined "
            "report, say); other recordings are for 'trackballd replay'."
        ),
    )
    d.add_argument("file", help="the recording ('-' reads standard input)")
    d.add_argument(
        "--skip-bad",
        action="store_true",
        help="skip malformed lines (counted on stderr) instead of stopping at the first",
    )
    d.add_argument(
        "--strict",
        action="store_true",
        help="a report shorter than its layout or with an undeclared report ID is an error "
        "(default: short reports are zero-padded as the kernel does; undeclared ones ignored)",
    )
    d.add_argument(
        "--quirks",
        "--profile",  # the old name, still read
        dest="profile",
        metavar="NAME",
        help="apply a device's decoding quirks ('auto' picks them by VID:PID; default: none, "
        "so values are as the device declares them)",
    )
    d.add_argument(
        "--boot",
        action="store_true",
        help="decode as a boot-protocol mouse (for recordings without an R: line)",
    )
    d.set_defaults(func=run_decode)


# -- devices ------------------------------------------------------------------


def run_devices(args: argparse.Namespace) -> int:
    from ..devices.hid.backend import (
        UDEV_RULE_INSTALL,
        hidapi_version,
        inspect_devices,
        udev_rule_line,
        udev_rules_text,
    )
    from ..devices.hid.decoder import KIND_LABELS

    if args.udev_rules:
        sys.stdout.write(udev_rules_text())
        return 0
    found = inspect_devices(pointing_only=not args.all, backend=args.backend)
    if args.json:
        for i in found:
            c = i.classification
            print(
                json.dumps(
                    {
                        "vid": f"{i.entry.vid:04x}",
                        "pid": f"{i.entry.pid:04x}",
                        "name": i.entry.name,
                        "backend": i.entry.backend,
                        "path": i.entry.path,
                        "interface": i.entry.interface,
                        "parent": i.entry.parent,
                        "serial": i.entry.serial,
                        "url": i.url,
                        "kind": c.kind if c else "unknown",
                        "fields": c.fields() if c else [],
                        "descriptor": i.descriptor_source,
                        "can_open": i.openable,
                        "problem": i.problem,
                        "note": i.note,
                    }
                )
            )
        return 0
    backend = f"hidapi {hidapi_version(args.backend)}, {args.backend} backend"
    if not found:
        what = "HID devices" if args.all else "HID pointing devices"
        print(f"No {what} found ({backend}).")
        if args.backend == "hidraw":
            print(
                "  The hidraw backend lists /dev/hidraw* nodes; none is visible here. Is a "
                "device plugged in, and is this a machine (not a container) with the hidraw "
                "driver?"
            )
        return 0
    print(f"{len(found)} HID {'device' if len(found) == 1 else 'devices'} ({backend}):")
    denied = False
    for i in found:
        e, c = i.entry, i.classification
        kind = KIND_LABELS.get(c.kind, c.kind) if c else "unknown (descriptor not readable)"
        print(f"  {e.vidpid}  {e.name}")
        iface = f"  interface: {e.interface}" if e.interface >= 0 else ""
        print(
            f"      path:   {e.path}  [{e.backend}]{iface}"
            + (f"  serial: {e.serial}" if e.serial else "")
        )
        print(f"      url:    {i.url}")
        print(f"      kind:   {kind}" + (f"  ({c.summary()})" if c and c.applications else ""))
        if c is not None:
            print(f"      fields: {', '.join(c.fields()) or '-'}  [{i.descriptor_source}]")
        if i.note:
            print(f"      note:   {i.note}")
        if c is not None and c.unsupported and c.decodable:
            sep = "&" if "?" in i.url else "?"
            print(f"      partial: {i.url}{sep}partial=1 decodes its standard reports")
        if i.openable:
            print("      open:   yes" + (f" (but {i.problem})" if i.problem else ""))
        else:
            denied = denied or "permission" in i.problem or "libusb could not" in i.problem
            print(f"      open:   no: {i.problem}")
            if "permission" in i.problem or "libusb could not" in i.problem:
                print(f"      fix:    {udev_rule_line(e)}")
    if denied:
        print()
        print("To let your user open HID pointing devices, install trackballd's udev rule:")
        print(f"  {UDEV_RULE_INSTALL}")
        print("  sudo udevadm control --reload-rules && sudo udevadm trigger")
        print(
            "For a device the rule does not cover, add its 'fix:' line to that file, before "
            "its 'Your devices' line. Without systemd-logind, use GROUP=\"input\", "
            'MODE="0660" instead of TAG+="uaccess".'
        )
    return 0


# -- decode ---------------------------------------------------------------------


def reading_json(r: Motion | Contacts) -> dict[str, Any]:
    """The JSON object `trackballd decode` prints for one reading."""
    from ..devices.readings import AbsolutePosition, Contacts, MultiAxis, RelativeMotion

    if isinstance(r, Contacts):
        return {
            "t_ns": r.t_ns,
            "kind": "contacts",
            "contacts": [
                {"slot": c.slot, "id": c.tracking_id, "x": c.x, "y": c.y, "pressure": c.pressure}
                for c in r.contacts
            ],
            "x_min": r.x_min,
            "x_max": r.x_max,
            "y_min": r.y_min,
            "y_max": r.y_max,
            "buttons": r.buttons,
        }
    if isinstance(r, RelativeMotion):
        return {
            "t_ns": r.t_ns,
            "kind": "relative",
            "dx": r.dx,
            "dy": r.dy,
            "wheel": r.wheel,
            "hwheel": r.hwheel,
            "buttons": r.buttons,
        }
    if isinstance(r, AbsolutePosition):
        return {
            "t_ns": r.t_ns,
            "kind": "absolute",
            "x": r.x,
            "y": r.y,
            "x_min": r.x_min,
            "x_max": r.x_max,
            "y_min": r.y_min,
            "y_max": r.y_max,
            "pressure": r.pressure,
            "touching": r.touching,
            "buttons": r.buttons,
        }
    if isinstance(r, MultiAxis):
        return {
            "t_ns": r.t_ns,
            "kind": "multiaxis",
            "tx": r.tx,
            "ty": r.ty,
            "tz": r.tz,
            "rx": r.rx,
            "ry": r.ry,
            "rz": r.rz,
            "buttons": r.buttons,
        }
    raise TypeError(f"not a motion reading: {r!r}")


def _read_text(path: str) -> str:
    try:
        if path == "-":
            return sys.stdin.read()
        with open(path, encoding="utf-8") as f:
            return f.read()
    except UnicodeDecodeError as e:
        raise LogFormatError(f"not a text file ({e.reason} at byte {e.start})", path) from None
    except OSError as e:
        raise LogFormatError(f"cannot read: {e.strerror or e}", path) from None


def run_decode(args: argparse.Namespace) -> int:
    from ..devices.formats.hidrecorder import HidRecording, parse_hid_recording
    from ..devices.formats.replay import detect_format
    from ..devices.hid.decoder import HidDecoder
    from ..devices.hid.descriptor import ReportDescriptor
    from ..devices.hid.profiles import get_profile, profile_for

    path = args.file
    text = _read_text(path)
    fmt = detect_format(path, text[:65536])
    if fmt != "hid":
        what = {"serial": "a serialrec file (raw serial bytes)", "log": "a trackballd log"}[fmt]
        raise LogFormatError(
            f"{what}, not a hid-recorder file; 'trackballd replay {path}' plays it "
            "through the pipeline",
            path,
        )
    rec: HidRecording = parse_hid_recording(text, path, skip_bad=args.skip_bad)
    skipped = len(rec.skipped)
    for line, msg in rec.skipped:
        log.debug("skipped line %d: %s", line, msg)
    many = len(rec.devices) > 1
    out = sys.stdout
    undeclared = padded = 0
    decoders: dict[int, HidDecoder] = {}
    for dev in rec.devices:
        if not dev.events:
            continue
        profile = None
        if args.profile:
            try:
                profile = (
                    profile_for(dev.vid, dev.pid)
                    if args.profile == "auto"
                    else get_profile(args.profile)
                )
            except DeviceError as e:
                raise LogFormatError(str(e), path) from None
        if args.boot:
            decoders[dev.number] = HidDecoder.boot_mouse(pad_short=not args.strict)
        elif not dev.descriptor:
            raise LogFormatError(
                "no R: (report descriptor) line before the E: lines; pass --boot to decode "
                "them as a boot-protocol mouse",
                path,
                dev.events[0].line,
            )
        else:
            try:
                desc = ReportDescriptor.from_bytes(dev.descriptor)
            except DescriptorError as e:
                raise LogFormatError(
                    f"report descriptor: {e}", path, dev.descriptor_line or None
                ) from None
            decoders[dev.number] = HidDecoder(desc, profile=profile, pad_short=not args.strict)
    # Events in file order (hid-recorder writes them as they came), whatever the device.
    events = sorted(
        ((ev, dev.number) for dev in rec.devices for ev in dev.events), key=lambda x: x[0].line
    )
    printed: dict[int, int] = {}
    for ev, number in events:
        decoder = decoders[number]
        data = ev.data
        if len(data) > ev.declared_len:
            msg = f"E: declares {ev.declared_len} bytes but has {len(data)}"
            if args.skip_bad:
                skipped += 1
                continue
            raise LogFormatError(msg, path, ev.line)
        if len(data) < ev.declared_len:
            # A line cut short (a mail quote, a trimmed paste): the bytes the device
            # sent but the file lost are taken as zeros, as hid-core pads a short report.
            if args.strict:
                raise LogFormatError(
                    f"E: declares {ev.declared_len} bytes but has only {len(data)}",
                    path,
                    ev.line,
                )
            data = data + bytes(ev.declared_len - len(data))
            padded += 1
        before = decoder.padded
        try:
            readings = decoder.feed(data, ev.t_ns)
        except ReportError as e:
            if args.strict:
                raise LogFormatError(str(e), path, ev.line) from None
            if args.skip_bad or not data:
                skipped += 1
            else:
                undeclared += 1
            log.debug("line %d: %s", ev.line, e)
            continue
        padded += decoder.padded - before
        printed[number] = printed.get(number, 0) + len(readings)
        for r in readings:
            obj = reading_json(r)
            if many:
                obj["device"] = number
            out.write(json.dumps(obj) + "\n")
    out.flush()

    def note(msg: str) -> None:
        print(f"trackballd decode: {path}: {msg}", file=sys.stderr)

    if skipped:
        note(f"skipped {skipped} bad line(s)")
    if padded:
        note(f"{padded} short report(s) zero-padded, as the kernel does")
    if undeclared:
        note(f"{undeclared} report(s) with a report ID the descriptor does not declare: ignored")
    for dev in rec.devices:
        if dev.events and not printed.get(dev.number):
            # Exit 0 with nothing on stdout would leave the user guessing why.
            cls = decoders[dev.number].classification
            why = (
                "its pointer data is in a vendor-defined report, which a driver decodes "
                "by its own protocol, not by HID usages"
                if cls.unsupported
                else "no report held motion, buttons or a position"
            )
            note(
                f"{'device ' + str(dev.number) + ': ' if many else ''}{len(dev.events)} "
                f"report(s), no readings: {why} ({cls.summary()})"
            )
    if events and not any(printed.values()):
        return 1
    return 0
