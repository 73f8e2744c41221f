"""evemu and libinput-record files as `replay.Recording`s: each device's events through its
own `EvdevDecoder`, built from the file's capability bits and absinfo.

Devices are named `evdev://VID:PID` (`#2`, ... for a second one with the same ids, as
hid-recorder files are). A frame the file ends in the middle of (no SYN_REPORT) gives
nothing, as the kernel would not have delivered it either.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Iterator

from ...errors import LogFormatError
from ..evdev.caps import KIND_NONE
from ..evdev.decoder import EvdevDecoder
from ..readings import DeviceInfo
from .evemu import EvdevRecording, is_evemu, parse_evemu
from .librecord import is_libinput_record, parse_libinput_record
from .logfile import Record
from .replay import ReadStats, Recording

FORMATS = ("evemu", "libinput")

log = logging.getLogger(__name__)


def sniff(head: str) -> str | None:
    """'libinput', 'evemu' or None from a file's first characters."""
    if is_libinput_record(head):
        return "libinput"
    if is_evemu(head):
        return "evemu"
    return None


def parse(
    text: str, fmt: str, path: str | None = None, *, skip_bad: bool = False
) -> list[EvdevRecording]:
    if fmt == "evemu":
        return [parse_evemu(text, path, skip_bad=skip_bad)]
    if fmt == "libinput":
        return parse_libinput_record(text, path, skip_bad=skip_bad)
    raise LogFormatError(f"unknown evdev recording format {fmt!r} (use {', '.join(FORMATS)})", path)


def device_ids(recs: list[EvdevRecording]) -> list[str]:
    taken: set[str] = set()
    out = []
    for r in recs:
        base = f"evdev://{r.caps.vid:04x}:{r.caps.pid:04x}"
        did, n = base, 1
        while did in taken:
            n += 1
            did = f"{base}#{n}"
        taken.add(did)
        out.append(did)
    return out


def open_evdev_recording(path: str, text: str, fmt: str, *, skip_bad: bool = False) -> Recording:
    """The `Recording` of an evemu or libinput-record file (`text` is its content)."""
    recs = parse(text, fmt, path, skip_bad=skip_bad)
    ids = device_ids(recs)
    plan = [(r, did) for r, did in zip(recs, ids, strict=True) if r.events]
    if not plan:
        raise LogFormatError("no input events in the recording", path)
    infos = [
        DeviceInfo(
            did,
            r.caps.name or did,
            r.caps.kind if r.caps.kind != KIND_NONE else "unknown",
            vid=r.caps.vid,
            pid=r.caps.pid,
            path=r.node,
            url=did,
        )
        for r, did in plan
    ]
    stats = ReadStats(skipped=sorted(s for r in recs for s in r.skipped))
    last_line = max(r.events[-1].line for r, _ in plan)
    pos = [0]
    decoders: dict[str, EvdevDecoder] = {}

    def records() -> Iterator[tuple[int, Record]]:
        decoders.clear()
        for r, did in plan:
            decoders[did] = EvdevDecoder(r.caps, device_id=did)
        streams = [((e.t_ns, e.line, e, did) for e in r.events) for r, did in plan]
        stats.records = 0
        # in time order across devices (a --multiple recording shares one clock)
        for _t, line, e, did in heapq.merge(*streams, key=lambda x: (x[0], x[1])):
            pos[0] = line
            for reading in decoders[did].feed(e.type, e.code, e.value, e.t_ns):
                stats.records += 1
                yield line, reading
        for did, dec in decoders.items():
            if dec.dropped:
                # the recorder's own buffer overflowed: what the kernel threw away is not
                # in the file, and a recording has no kernel state to resync from
                log.warning("%s: %s: %d SYN_DROPPED in the recording", path, did, dec.dropped)

    meta = {
        "evdev_format": fmt,
        "evdev_comments": recs[0].comments,
        "devices": [{"id": i.device_id, "name": i.name, "kind": i.kind} for i in infos],
    }
    return Recording(
        path, fmt, meta, infos, stats, records, None, lambda: min(1.0, pos[0] / max(1, last_line))
    )


__all__ = ["FORMATS", "device_ids", "open_evdev_recording", "parse", "sniff"]
