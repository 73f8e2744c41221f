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
          codes:
            1: [272, 273]                    type: [codes]
          absinfo:
            0: [0, 4089, 0, 0, 42]           code: [min, max, fuzz, flat, resolution]
          properties: [0, 2]
        events:
          - evdev:
            - [  0,      0,   2,   0,    -1]  # sec, usec, type, code, value
            - [  0,      0,   0,   0,     0]  # SYN_REPORT
          - libinput: ...                     (--with-libinput: not input; skipped)

Times are relative to the start of the recording, the same for every device of a
`--multiple` recording.

Not a general YAML parser (the project loads no YAML library: see the security tests): the
block structure libinput writes, by indentation, with flow lists and mappings on one line,
plain and quoted scalars and comments. Anything else is a `LogFormatError` naming the line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ...errors import LogFormatError
from ..evdev import codes as C
from ..evdev.caps import AbsInfo, Capabilities
from .evemu import EvdevRecording, RecordedEvent

SUPPORTED_VERSIONS = (1,)
_TOP_KEYS = re.compile(r"^(version|ndevices|libinput|system|devices):")
_INT = re.compile(r"[-+]?[0-9]{1,20}")
MAX_DEPTH = 32


def is_libinput_record(head: str) -> bool:
    """True when the file's first key is one of libinput record's top-level keys."""
    for raw in head.splitlines()[:200]:
        line = raw.rstrip()
        if not line or line.lstrip().startswith("#") or line == "---":
            continue
        return _TOP_KEYS.match(line) is not None
    return False


# ----- the YAML subset ---------------------------------------------------------------


Value = str | None | list["Node"] | dict[str, "Node"]


@dataclass(slots=True)
class Node:
    value: Value
    line: int


class _Bad(ValueError):
    def __init__(self, msg: str, line: int | None) -> None:
        super().__init__(msg)
        self.line = line


def _strip_comment(s: str) -> str:
    """The line without its comment (a '#' at the start or after a space, outside quotes)."""
    q = ""
    for i, c in enumerate(s):
        if q:
            if c == q:
                q = ""
            elif c == "\\" and q == '"':
                continue
        elif c in "\"'" and (i == 0 or s[i - 1] in " [{,:"):
            q = c
        elif c == "#" and (i == 0 or s[i - 1] in " \t"):
            return s[:i].rstrip()
    return s.rstrip()


def _unquote(s: str, line: int) -> str:
    if len(s) >= 2 and s[0] == s[-1] and s[0] in "\"'":
        return s[1:-1]
    if s[:1] in "\"'":
        raise _Bad(f"unterminated quoted string {s[:40]!r}", line)
    return s


def _flow(s: str, line: int) -> Node:
    """A scalar, or a flow list / mapping on one line."""
    s = s.strip()
    if not s or s in ("~", "null"):
        return Node(None, line)
    if s[0] not in "[{":
        return Node(_unquote(s, line), line)
    node, rest = _flow_at(s, 0, line, 0)
    if s[rest:].strip():
        raise _Bad(
            f"unexpected {s[rest:].strip()[:20]!r} after {s[0]}...{']' if s[0] == '[' else '}'}",
            line,
        )
    return node


def _scalar_at(s: str, i: int, stops: str, line: int) -> tuple[Node, int]:
    j = i
    if s[i] in "\"'":
        j = s.find(s[i], i + 1)
        if j < 0:
            raise _Bad(f"unterminated quoted string {s[i : i + 40]!r}", line)
        return Node(s[i + 1 : j], line), j + 1
    while j < len(s) and s[j] not in stops:
        j += 1
    return Node(_unquote(s[i:j].strip(), line), line), j


def _flow_at(s: str, i: int, line: int, depth: int) -> tuple[Node, int]:
    if depth > MAX_DEPTH:
        raise _Bad("nested too deeply", line)
    opener = s[i]
    closer = "]" if opener == "[" else "}"
    items: list[Node] = []
    mapping: dict[str, Node] = {}
    i += 1
    while True:
        while i < len(s) and s[i] == " ":
            i += 1
        if i >= len(s):
            raise _Bad(f"unterminated {opener} (libinput writes each list on one line)", line)
        if s[i] == closer:
            i += 1
            break
        if opener == "{":
            key, i = _scalar_at(s, i, ":,}", line)
            if i >= len(s) or s[i] != ":":
                raise _Bad("a flow mapping needs 'key: value' entries", line)
            i += 1
            while i < len(s) and s[i] == " ":
                i += 1
        if i < len(s) and s[i] in "[{":
            item, i = _flow_at(s, i, line, depth + 1)
        elif i < len(s):
            item, i = _scalar_at(s, i, ",]}", line)
        else:
            raise _Bad(f"unterminated {opener}", line)
        if opener == "{":
            mapping[str(key.value)] = item
        else:
            items.append(item)
        while i < len(s) and s[i] == " ":
            i += 1
        if i < len(s) and s[i] == ",":
            i += 1
        elif i < len(s) and s[i] != closer:
            raise _Bad(f"expected ',' or {closer!r} in a flow collection", line)
    return (Node(items, line) if opener == "[" else Node(mapping, line)), i


_Line = tuple[int, int, str]  # line number, indent, content


def _lines(text: str) -> list[_Line]:
    out = []
    for n, raw in enumerate(text.splitlines(), start=1):
        if "\t" in raw[: len(raw) - len(raw.lstrip())]:
            raise _Bad("a tab in the indentation (YAML indents with spaces)", n)
        s = _strip_comment(raw)
        if not s.strip() or s.strip() in ("---", "..."):
            continue
        out.append((n, len(s) - len(s.lstrip(" ")), s.strip()))
    return out


def _key(content: str) -> tuple[str, str] | None:
    """('key', 'rest') for 'key: rest' or 'key:', else None."""
    if content[:1] in "[{\"'" or content.startswith("- ") or content == "-":
        return None
    k, sep, rest = content.partition(":")
    if not sep or (rest and rest[0] != " ") or not k.strip():
        return None
    return k.strip(), rest.strip()


class _Parser:
    def __init__(self, lines: list[_Line]) -> None:
        self.lines = lines
        self.i = 0

    def node(self, indent: int, depth: int = 0) -> Node:
        if depth > MAX_DEPTH:
            raise _Bad("nested too deeply", self.lines[self.i][0])
        n, ind, content = self.lines[self.i]
        if content.startswith("- ") or content == "-":
            return self.sequence(ind, depth)
        if _key(content) is not None:
            return self.mapping(ind, depth)
        self.i += 1
        return _flow(content, n)

    def _child(self, parent_indent: int, line: int, depth: int, allow_same: bool) -> Node:
        if self.i < len(self.lines):
            _, ind, content = self.lines[self.i]
            if ind > parent_indent or (allow_same and ind == parent_indent and content[:1] == "-"):
                return self.node(ind, depth + 1)
        return Node(None, line)

    def mapping(self, indent: int, depth: int) -> Node:
        out: dict[str, Node] = {}
        first = self.lines[self.i][0]
        while self.i < len(self.lines):
            n, ind, content = self.lines[self.i]
            if ind < indent:
                break
            if ind > indent:
                raise _Bad(f"unexpected indentation ({content[:30]!r})", n)
            kv = _key(content)
            if kv is None:
                if content[:1] == "-":
                    break
                raise _Bad(f"expected 'key: value', got {content[:40]!r}", n)
            k, rest = kv
            self.i += 1
            if rest:
                out[k] = _flow(rest, n)
            else:
                out[k] = self._child(indent, n, depth, allow_same=True)
        return Node(out, first)

    def sequence(self, indent: int, depth: int) -> Node:
        items: list[Node] = []
        first = self.lines[self.i][0]
        while self.i < len(self.lines):
            n, ind, content = self.lines[self.i]
            if ind != indent or not (content.startswith("- ") or content == "-"):
                if ind > indent:
                    raise _Bad(f"unexpected indentation ({content[:30]!r})", n)
                break
            rest = content[1:].lstrip()
            if not rest:
                self.i += 1
                items.append(self._child(indent, n, depth, allow_same=False))
                continue
            inner = ind + len(content) - len(rest)
            if rest.startswith("- ") or rest == "-":
                self.lines[self.i] = (n, inner, rest)
                items.append(self.sequence(inner, depth + 1))
            elif _key(rest) is not None:
                # '- key: ...' opens a mapping whose keys line up with 'key'
                self.lines[self.i] = (n, inner, rest)
                items.append(self.mapping(inner, depth + 1))
            else:
                self.i += 1
                items.append(_flow(rest, n))
        return Node(items, first)


def parse_yaml_subset(text: str) -> Node | None:
    """The document's root node (None for an empty document)."""
    lines = _lines(text)
    if not lines:
        return None
    p = _Parser(lines)
    root = p.node(lines[0][1])
    if p.i < len(lines):
        n, _, content = lines[p.i]
        raise _Bad(f"unexpected {content[:40]!r} after the document's top level", n)
    return root


# ----- libinput record ---------------------------------------------------------------


def _mapping(node: Node, what: str) -> dict[str, Node]:
    if not isinstance(node.value, dict):
        raise _Bad(f"{what} must be a mapping", node.line)
    return node.value


def _seq(node: Node, what: str) -> list[Node]:
    if node.value is None:
        return []
    if not isinstance(node.value, list):
        raise _Bad(f"{what} must be a list", node.line)
    return node.value


def _int(node: Node, what: str) -> int:
    v = node.value
    if not isinstance(v, str) or not _INT.fullmatch(v):
        shown = v if isinstance(v, str) else "a collection" if v is not None else "nothing"
        raise _Bad(f"{what} must be an integer, got {shown!r}", node.line)
    return int(v)


def _ints(node: Node, what: str, n: int | None = None) -> list[int]:
    items = _seq(node, what)
    if n is not None and len(items) != n:
        raise _Bad(f"{what} must be a list of {n} integers, got {len(items)}", node.line)
    return [_int(i, what) for i in items]


def _str(node: Node, what: str) -> str:
    if node.value is None:
        return ""
    if not isinstance(node.value, str):
        raise _Bad(f"{what} must be a string", node.line)
    return node.value


def _int_key(k: str, node: Node, what: str) -> int:
    if not re.fullmatch(r"[0-9]{1,5}", k):
        raise _Bad(f"{what} {k!r} must be a number", node.line)
    return int(k)


def _caps(ev: dict[str, Node]) -> Capabilities:
    name = _str(ev["name"], "evdev name") if "name" in ev else ""
    ids = _ints(ev["id"], "evdev id", 4) if "id" in ev else [0, 0, 0, 0]
    codes: dict[int, frozenset[int]] = {}
    if "codes" in ev:
        for k, v in _mapping(ev["codes"], "evdev codes").items():
            t = _int_key(k, v, "event type")
            codes[t] = frozenset(_ints(v, f"codes of type {t}"))
    absinfo: dict[int, AbsInfo] = {}
    if "absinfo" in ev:
        for k, v in _mapping(ev["absinfo"], "evdev absinfo").items():
            code = _int_key(k, v, "absinfo code")
            absinfo[code] = AbsInfo(*_ints(v, f"absinfo of axis {code}", 5))
    props = frozenset(_ints(ev["properties"], "properties")) if "properties" in ev else frozenset()
    bus, vid, pid, version = ids
    return Capabilities(name, bus, vid, pid, version, codes, absinfo, props)


def _events(node: Node, skip_bad: bool, skipped: list[tuple[int, str]]) -> list[RecordedEvent]:
    out: list[RecordedEvent] = []
    for item in _seq(node, "events"):
        if item.value is None:
            continue
        frame = _mapping(item, "an events entry")
        if "evdev" not in frame:
            continue  # libinput: (--with-libinput) events, or keys from a newer libinput
        for e in _seq(frame["evdev"], "an evdev frame"):
            try:
                sec, usec, t, code, value = _ints(e, "an event [sec, usec, type, code, value]", 5)
                if sec < 0 or not 0 <= usec < 1_000_000:
                    raise _Bad(f"bad event time {sec}.{usec:06d}", e.line)
                if not (0 <= t < C.EV_CNT and 0 <= code < C.KEY_CNT and -(2**31) <= value < 2**31):
                    raise _Bad(f"event type {t} code {code} value {value} out of range", e.line)
            except _Bad as b:
                if not skip_bad:
                    raise
                skipped.append((b.line or 0, str(b)))
                continue
            out.append(RecordedEvent(sec * 1_000_000_000 + usec * 1000, t, code, value, e.line))
    return out


def parse_libinput_record(
    text: str, path: str | None = None, *, skip_bad: bool = False
) -> list[EvdevRecording]:
    """Parse a libinput record file; one recording per device. `LogFormatError` names the
    line of a malformed value (with `skip_bad` a bad event is collected in the device's
    `skipped` instead); a file cut off in its last line says so."""
    n_lines = text.count("\n") + (0 if text.endswith("\n") else 1)
    try:
        root = parse_yaml_subset(text)
        if root is None:
            raise _Bad("empty file", None)
        top = _mapping(root, "a libinput recording")
        if "version" not in top:
            raise _Bad("no 'version' key: not a libinput recording", root.line)
        v = _int(top["version"], "version")
        if v not in SUPPORTED_VERSIONS:
            raise _Bad(
                f"unsupported libinput record version {v}; this trackballd reads "
                f"{', '.join(map(str, SUPPORTED_VERSIONS))}",
                top["version"].line,
            )
        if "devices" not in top:
            raise _Bad("no 'devices' list", root.line)
        out: list[EvdevRecording] = []
        for dn in _seq(top["devices"], "devices"):
            d = _mapping(dn, "a device")
            if "evdev" not in d:
                raise _Bad("a device without its 'evdev' description", dn.line)
            caps = _caps(_mapping(d["evdev"], "evdev"))
            skipped: list[tuple[int, str]] = []
            events = _events(d["events"], skip_bad, skipped) if "events" in d else []
            node = _str(d["node"], "node") if "node" in d else ""
            out.append(EvdevRecording(caps, events, node=node, skipped=skipped))
    except _Bad as e:
        why = str(e)
        if e.line is not None and e.line == n_lines and not text.endswith("\n"):
            why = f"truncated last line ({why}); the recording was cut off"
        raise LogFormatError(why, path, e.line) from None
    except RecursionError:
        raise LogFormatError("nested too deeply", path) from None
    if not out:
        raise LogFormatError("no devices in the recording", path)
    return out


__all__ = ["is_libinput_record", "parse_libinput_record", "parse_yaml_subset"]
