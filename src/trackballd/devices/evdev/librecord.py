"""The `libinput record` YAML format (attached to libinput bug reports). Sans-I/O:
`parse_libinput_record(text)` returns one `EvdevRecording` per recorded device.

What is read (libinput-record(1), FILE FORMAT; parsers must ignore unknown keys):

    version: 1
    ndevices: 1
    devices:
      - node: /dev/input/event9
        evdev:
          name: "Logitech G903"
          id: [3, 1133, 49297, 273]          bus, vendor, product, version (decimal)
          codes: {1: [272, 273], 2: [0, 1, 8, 11]}      type: [codes]
          absinfo: {0: [0, 4089, 0, 0, 42]}  code: [min, max, fuzz, flat, resolution]
          properties: [0, 2]
        events:
          - evdev:
            - [  0,      0,   2,   0,    -1]  # sec, usec, type, code, value
            - [  0,      0,   0,   0,     0]  # SYN_REPORT
          - libinput: ...                     (--with-libinput: not input; skipped)

Times are relative to the start of the recording, the same for every device of a
`--multiple` recording. Errors name the file line (PyYAML's node marks).
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from ...errors import LogFormatError
from . import codes as C
from .caps import AbsInfo, Capabilities
from .evemu import EvdevRecording, RecordedEvent

SUPPORTED_VERSIONS = (1,)
_TOP_KEYS = re.compile(r"^(version|ndevices|libinput|system|devices):", re.M)

try:  # the C composer is ~10x faster on a long recording
    _Loader: Any = yaml.CSafeLoader
except AttributeError:  # pragma: no cover - PyYAML built without libyaml
    _Loader = yaml.SafeLoader


def is_libinput_record(head: str) -> bool:
    """True when the file's first key is one of libinput record's top-level keys."""
    for raw in head.splitlines()[:200]:
        line = raw.rstrip()
        if not line or line.lstrip().startswith("#") or line == "---":
            continue
        return _TOP_KEYS.match(line) is not None
    return False


class _Bad(ValueError):
    def __init__(self, msg: str, node: yaml.Node | None) -> None:
        super().__init__(msg)
        self.line = node.start_mark.line + 1 if node is not None else None


def _line(node: yaml.Node) -> int:
    return int(node.start_mark.line) + 1


def _mapping(node: yaml.Node, what: str) -> dict[str, yaml.Node]:
    if not isinstance(node, yaml.MappingNode):
        raise _Bad(f"{what} must be a mapping", node)
    out: dict[str, yaml.Node] = {}
    for k, v in node.value:
        if isinstance(k, yaml.ScalarNode):
            out[str(k.value)] = v
    return out


def _seq(node: yaml.Node, what: str) -> list[yaml.Node]:
    if isinstance(node, yaml.ScalarNode) and node.tag.endswith(":null"):
        return []
    if not isinstance(node, yaml.SequenceNode):
        raise _Bad(f"{what} must be a list", node)
    return list(node.value)


def _int(node: yaml.Node, what: str) -> int:
    v = node.value if isinstance(node, yaml.ScalarNode) else None
    if not isinstance(v, str) or not re.fullmatch(r"[-+]?[0-9]{1,20}", v):
        raise _Bad(
            f"{what} must be an integer, got {v if v is not None else 'a collection'!r}", node
        )
    return int(v)


def _ints(node: yaml.Node, what: str, n: int | None = None) -> list[int]:
    items = _seq(node, what)
    if n is not None and len(items) != n:
        raise _Bad(f"{what} must be a list of {n} integers, got {len(items)}", node)
    return [_int(i, what) for i in items]


def _str(node: yaml.Node, what: str) -> str:
    if not isinstance(node, yaml.ScalarNode):
        raise _Bad(f"{what} must be a string", node)
    return str(node.value)


def _caps(ev: dict[str, yaml.Node]) -> Capabilities:
    name = _str(ev["name"], "evdev name") if "name" in ev else ""
    ids = _ints(ev["id"], "evdev id", 4) if "id" in ev else [0, 0, 0, 0]
    codes: dict[int, frozenset[int]] = {}
    if "codes" in ev:
        for k, v in _mapping(ev["codes"], "evdev codes").items():
            t = _int_key(k, ev["codes"], "event type")
            codes[t] = frozenset(_ints(v, f"codes of type {t}"))
    absinfo: dict[int, AbsInfo] = {}
    if "absinfo" in ev:
        for k, v in _mapping(ev["absinfo"], "evdev absinfo").items():
            code = _int_key(k, ev["absinfo"], "absinfo code")
            absinfo[code] = AbsInfo(*_ints(v, f"absinfo of axis {code}", 5))
    props = frozenset(_ints(ev["properties"], "properties")) if "properties" in ev else frozenset()
    bus, vid, pid, version = ids
    return Capabilities(name, bus, vid, pid, version, codes, absinfo, props)


def _int_key(k: str, node: yaml.Node, what: str) -> int:
    if not re.fullmatch(r"[0-9]{1,5}", k):
        raise _Bad(f"{what} {k!r} must be a number", node)
    return int(k)


def _events(node: yaml.Node, skip_bad: bool, skipped: list[tuple[int, str]]) -> list[RecordedEvent]:
    out: list[RecordedEvent] = []
    for item in _seq(node, "events"):
        if isinstance(item, yaml.ScalarNode) and item.tag.endswith(":null"):
            continue
        frame = _mapping(item, "an events entry")
        if "evdev" not in frame:
            continue  # libinput: (--with-libinput) events, or keys from a newer libinput
        for e in _seq(frame["evdev"], "an evdev frame"):
            try:
                sec, usec, t, code, value = _ints(e, "an event [sec, usec, type, code, value]", 5)
                if sec < 0 or not 0 <= usec < 1_000_000:
                    raise _Bad(f"bad event time {sec}.{usec:06d}", e)
                if not (0 <= t < C.EV_CNT and 0 <= code < C.KEY_CNT and -(2**31) <= value < 2**31):
                    raise _Bad(f"event type {t} code {code} value {value} out of range", e)
            except _Bad as b:
                if not skip_bad:
                    raise
                skipped.append((b.line or 0, str(b)))
                continue
            out.append(RecordedEvent(sec * 1_000_000_000 + usec * 1000, t, code, value, _line(e)))
    return out


def parse_libinput_record(
    text: str, path: str | None = None, *, skip_bad: bool = False
) -> list[EvdevRecording]:
    """Parse a libinput record file; one recording per device. `LogFormatError` names the
    line of a YAML error or of a malformed value (with `skip_bad` a bad event is collected
    in the device's `skipped` instead)."""
    try:
        root = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        n_lines = text.count("\n") + (0 if text.endswith("\n") else 1)
        line = min(mark.line + 1, max(1, n_lines)) if mark is not None else None
        why = f"not valid YAML: {e.problem or e.context}"
        if line == n_lines and not text.endswith("\n"):
            why = f"truncated last line ({why}); the recording was cut off"
        elif line == n_lines:
            why += " (at the end of the file: was it cut off?)"
        raise LogFormatError(why, path, line) from None
    except yaml.YAMLError as e:
        raise LogFormatError(f"not valid YAML: {e}", path) from None
    except RecursionError:
        raise LogFormatError("not valid YAML: nested too deeply", path) from None
    try:
        if root is None:
            raise _Bad("empty file", None)
        top = _mapping(root, "a libinput recording")
        if "version" not in top:
            raise _Bad("no 'version' key: not a libinput recording", root)
        v = _int(top["version"], "version")
        if v not in SUPPORTED_VERSIONS:
            raise _Bad(
                f"unsupported libinput record version {v}; this trackballd reads "
                f"{', '.join(map(str, SUPPORTED_VERSIONS))}",
                top["version"],
            )
        if "devices" not in top:
            raise _Bad("no 'devices' list", root)
        out: list[EvdevRecording] = []
        for dn in _seq(top["devices"], "devices"):
            d = _mapping(dn, "a device")
            if "evdev" not in d:
                raise _Bad("a device without its 'evdev' description", dn)
            caps = _caps(_mapping(d["evdev"], "evdev"))
            skipped: list[tuple[int, str]] = []
            events = _events(d["events"], skip_bad, skipped) if "events" in d else []
            node = _str(d["node"], "node") if "node" in d else ""
            out.append(EvdevRecording(caps, events, node=node, skipped=skipped))
    except _Bad as e:
        raise LogFormatError(str(e), path, e.line) from None
    if not out:
        raise LogFormatError("no devices in the recording", path)
    return out


__all__ = ["is_libinput_record", "parse_libinput_record"]
