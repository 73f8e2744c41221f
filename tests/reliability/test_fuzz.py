"""Fuzz, in process: hostile input at each seam raises only trackballd.errors classes.

Each test runs a few hundred cases in the normal tier and TRACKBALLD_SOAK_EXAMPLES
(default 10^4) under `make soak`. A hang is caught by the per-test timeout.
Where the daemon's own contract is wider than one class (its reader loop and its
control handler both treat `TrackballdError` and `ValueError` as "skip and log"),
the test holds the code to that contract, since anything else is a traceback in
the daemon's log.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import get_args

import pytest
from hypothesis import strategies as st

from trackballd.config import config_from_toml, load_config
from trackballd.controller import Pipeline, Pose
from trackballd.daemon import Daemon
from trackballd.devices.formats.hidrecorder import parse_hid_recording
from trackballd.devices.formats.logfile import ControlRecord, PoseRecord, iter_log
from trackballd.devices.hid.decoder import HidDecoder, HidReading
from trackballd.devices.hid.descriptor import ReportDescriptor
from trackballd.devices.readings import (
    AbsolutePosition,
    Contact,
    Contacts,
    DeviceStatus,
    MultiAxis,
    RelativeMotion,
    Status,
)
from trackballd.devices.serial.decoders import decoder_for
from trackballd.devices.urls import open_url
from trackballd.errors import (
    ConfigError,
    DescriptorError,
    DeviceError,
    LogFormatError,
    ProtocolError,
    ReportError,
    TrackballdError,
)
from trackballd.stream import protocol as P
from trackballd.stream.server import PoseServer

from . import strategies as S
from .helpers import TIERS, run_fuzz

DAEMON_SKIPS = (TrackballdError, ValueError)
"""What the daemon's reader loop and control handler catch and log as a skipped input."""

PIPELINE_CONFIG = config_from_toml("").pipeline_config()

tiers = pytest.mark.parametrize(
    "tier", [pytest.param(t, marks=[pytest.mark.soak] if t == "soak" else []) for t in TIERS]
)


def check_poses(poses: list[Pose]) -> None:
    for p in poses:
        t, q = p.rbt
        assert all(math.isfinite(c) for c in (*t, *q)), p
        assert abs(math.sqrt(sum(c * c for c in q)) - 1.0) < 1e-12, p


# One device id, two kinds of reading: what a touchpad's HID decoder emits (its mouse
# collection is relative, its touch collection absolute; e.g. tests/data/hid/descriptors/
# synaptics_i2c_touchpad_06cb_7f28.rdesc). test_bugs.py::test_one_device_with_two_kinds.
MIXED_KIND_REPRO = [
    RelativeMotion(0, 0, buttons=1, device_id="a"),
    AbsolutePosition(0, 0, 0, 100, 0, 100, 0.5, False, 2, device_id="a"),
    RelativeMotion(0, 1, device_id="a"),
]


def _mixed_kinds_crash() -> bool:
    """Probe for that known bug: while it is open the fuzz keeps each kind of reading on
    its own pipeline, so that it goes on looking for other bugs; once fixed, they mix."""
    p = Pipeline(PIPELINE_CONFIG)
    try:
        for r in MIXED_KIND_REPRO:
            p.feed(r)
    except DAEMON_SKIPS:
        return False
    except Exception:
        return True
    return False


MIXED_KIND_BUG = _mixed_kinds_crash()


class Pipelines:
    """The pipeline(s) a fuzz case feeds: one, or one per reading kind (see above)."""

    def __init__(self) -> None:
        self._by_kind: dict[str, Pipeline] = {}

    def feed(self, reading: object) -> None:
        kind = getattr(reading, "kind", "") if MIXED_KIND_BUG else ""
        if kind == "status":
            for p in self._by_kind.values():
                feed(p, reading)
            return
        p = self._by_kind.get(kind)
        if p is None:
            p = self._by_kind[kind] = Pipeline(PIPELINE_CONFIG)
        feed(p, reading)

    def control(self, rec: ControlRecord) -> None:
        """A recorded control, redone the way replay does (`record.apply_control`)."""
        from trackballd.record.recorder import apply_control

        if not self._by_kind:
            self._by_kind[""] = Pipeline(PIPELINE_CONFIG)
        for kind, p in list(self._by_kind.items()):
            try:
                self._by_kind[kind], poses = apply_control(p, rec)
            except DAEMON_SKIPS as e:
                assert str(e)
                continue
            check_poses(poses)


def feed(pipeline: Pipeline, reading: object) -> None:
    try:
        poses = pipeline.feed(reading)  # type: ignore[arg-type]
    except DAEMON_SKIPS as e:
        assert str(e)
        return
    check_poses(poses)


# ----- HID ------------------------------------------------------------------------------
@tiers
@pytest.mark.timeout(900)
def test_hid_descriptors_and_reports(tier: str) -> None:
    def check(case: tuple[bytes, st.DataObject]) -> None:
        data, draw = case
        try:
            desc = ReportDescriptor.from_bytes(data)
        except DescriptorError as e:
            assert str(e)
            return
        dec = HidDecoder(desc, device_id="fz")
        ids = sorted(desc.input_reports)
        size = desc.max_input_size
        pipelines = Pipelines()
        reports = draw.draw(st.lists(S.hid_reports(ids, desc.numbered, size), max_size=8))
        for rep in reports:
            try:
                readings = dec.feed(rep, 1_000_000)
            except ReportError as e:
                assert str(e)
                continue
            for r in readings:
                # (a touchpad's reports give Contacts: HidReading, the decoder's own union)
                assert isinstance(r, get_args(HidReading))
                pipelines.feed(r)

    run_fuzz(tier, st.tuples(S.hid_descriptors, st.data()), check, "fuzz hid descriptors+reports")


@tiers
@pytest.mark.timeout(900)
def test_pipeline_on_any_readings(tier: str) -> None:
    """Readings of every kind, as any decoder could emit them, in any order, from two
    devices: the pipeline takes them all (poses unit and finite) or skips with an error."""
    dev = st.sampled_from(["a", "b"])
    i = st.integers(-(2**15), 2**15 - 1)
    buttons = st.one_of(st.sampled_from([0, 1, 2, 4]), st.integers(0, 31))
    rel = st.builds(
        lambda dx, dy, w, b, d: RelativeMotion(dx, dy, w, 0, b, device_id=d),
        st.one_of(st.integers(-50, 50), i), st.one_of(st.integers(-50, 50), i),
        st.integers(-3, 3), buttons, dev,
    )  # fmt: skip

    def absolute(x: int, y: int, lo: int, hi: int, b: int, t: bool, d: str) -> AbsolutePosition:
        return AbsolutePosition(x, y, lo, hi, lo, hi, 0.5, t, b, device_id=d)

    ab = st.builds(
        absolute,
        i, i, st.integers(-5, 5), st.integers(-5, 4096), buttons, st.booleans(), dev,
    )  # fmt: skip
    mx = st.builds(
        lambda v, b, d: MultiAxis(*v, buttons=b, device_id=d),
        st.lists(st.one_of(st.integers(-400, 400), i), min_size=6, max_size=6),
        st.integers(0, 3), dev,
    )  # fmt: skip
    stat = st.builds(lambda s, d: DeviceStatus(s, device_id=d), st.sampled_from(list(Status)), dev)
    # fingers from a small pool of tracking ids (so gestures go on across readings), at
    # hostile places and ranges, repeated ids included
    finger = st.builds(
        Contact, st.integers(0, 3), st.integers(-1, 3), st.one_of(st.integers(0, 4096), i),
        st.one_of(st.integers(0, 4096), i),
    )  # fmt: skip
    touch = st.builds(
        lambda cs, hi, b, d: Contacts(tuple(cs), 0, hi, 0, hi, b, device_id=d),
        st.lists(finger, max_size=3), st.integers(-5, 4096), buttons, dev,
    )  # fmt: skip
    t_step = st.integers(0, 20_000_000)

    def check(case: list[tuple[int, object]]) -> None:
        pipelines = Pipelines()
        t = 0
        for dt, r in case:
            t += dt
            pipelines.feed(replace(r, t_ns=t))  # type: ignore[type-var]

    readings = st.lists(
        st.tuples(t_step, st.one_of(rel, rel, ab, mx, stat, touch, touch)), max_size=40
    )
    run_fuzz(tier, readings, check, "fuzz pipeline readings")


# ----- serial -----------------------------------------------------------------------------
@tiers
@pytest.mark.parametrize("protocol", S.SERIAL_PROTOCOLS)
@pytest.mark.timeout(900)
def test_serial_byte_streams(tier: str, protocol: str) -> None:
    def check(chunks: list[tuple[int, bytes]]) -> None:
        dec = decoder_for(protocol, device_id="fz")
        pipeline = Pipeline(PIPELINE_CONFIG)
        t, fed, last_dropped = 1_000_000_000, 0, 0
        for gap, chunk in chunks:
            t += gap
            out = dec.feed(chunk, t)
            fed += len(chunk)
            assert last_dropped <= dec.dropped <= fed  # counted, never more than arrived
            last_dropped = dec.dropped
            for r in out:
                assert isinstance(r, RelativeMotion) and r.t_ns == t
                assert all(type(v) is int for v in (r.dx, r.dy, r.wheel, r.hwheel, r.buttons))
                feed(pipeline, r)

    run_fuzz(tier, S.serial_stream(protocol), check, f"fuzz serial {protocol}")


def _per_packet(dec, packets: list[bytes]) -> list[list[tuple[int, ...]]]:
    out = [[(r.dx, r.dy, r.buttons, r.wheel) for r in dec.feed(p, 0)] for p in packets]
    if dec.protocol == "logitech":
        # Only the 3-byte part: what a 4th byte adds depends on the middle / 4th state
        # before it, which noise can change (see LOGITECH_NOTE).
        out = [o[:1] for o in out]
    return out


LOGITECH_NOTE = """Logitech's middle / 4th button state travels in an optional 4th byte,
sent when it changes (and, by MouseMen, with each packet while held). A noise byte right
after a packet is indistinguishable from one, so noise can press or release middle / 4th
until the mouse sends its next 4th byte, as with Linux's sermouse. Motion and left / right
resynchronise like the other protocols; the tests compare those."""


@tiers
@pytest.mark.parametrize("protocol", S.SERIAL_PROTOCOLS)
@pytest.mark.timeout(900)
def test_serial_resynchronises_within_one_packet(tier: str, protocol: str) -> None:
    """Line noise between two runs of packets: from the second packet after it on,
    every packet decodes exactly as without the noise."""
    # Logitech: motion and left / right only (LOGITECH_NOTE).
    button_mask = 0b0011 if protocol == "logitech" else 0xFF

    def check(case: tuple[list, bytes, list]) -> None:
        before, noise, after = case
        a = b"".join(S.encode_motions(protocol, before))
        b = S.encode_motions(protocol, after)
        ref = decoder_for(protocol)
        ref.feed(a, 0)
        want = _per_packet(ref, b)
        dec = decoder_for(protocol)
        dec.feed(a + noise, 0)
        got = _per_packet(dec, b)
        for i in range(1, len(b)):
            g = [(dx, dy, bt & button_mask, w) for dx, dy, bt, w in got[i]]
            e = [(dx, dy, bt & button_mask, w) for dx, dy, bt, w in want[i]]
            assert g == e, f"packet {i} after {noise!r}: {got[i]} != {want[i]}"

    strategy = st.tuples(
        st.lists(S.motions(protocol, small=True), max_size=4),
        st.binary(min_size=1, max_size=40),
        st.lists(S.motions(protocol, small=True), min_size=2, max_size=5),
    )
    run_fuzz(tier, strategy, check, f"fuzz serial resync {protocol}")


@tiers
@pytest.mark.parametrize("protocol", S.SERIAL_PROTOCOLS)
@pytest.mark.timeout(900)
def test_serial_garbage_is_counted_exactly(tier: str, protocol: str) -> None:
    """Bytes that cannot be part of any packet are all dropped, all counted, and the very
    next packet decodes (resynchronised within zero packets)."""

    def check(case: tuple[list, bytes, list]) -> None:
        before, noise, after = case
        dec = decoder_for(protocol)
        dec.feed(b"".join(S.encode_motions(protocol, before)), 0)
        d0 = dec.dropped
        dec.feed(noise, 0)
        # Logitech: the first data byte after a packet is a legal (optional) 4th byte.
        slack = 1 if protocol == "logitech" and before else 0
        assert len(noise) - slack <= dec.dropped - d0 <= len(noise)
        ref = decoder_for(protocol)
        ref.feed(b"".join(S.encode_motions(protocol, before)), 0)
        pk = S.encode_motions(protocol, after)
        mask = 0b0011 if protocol == "logitech" else 0xFF
        got = [[(dx, dy, b & mask, w) for dx, dy, b, w in o] for o in _per_packet(dec, pk)]
        want = [[(dx, dy, b & mask, w) for dx, dy, b, w in o] for o in _per_packet(ref, pk)]
        assert got == want

    strategy = st.tuples(
        st.lists(S.motions(protocol, small=True), max_size=3),
        S.invalid_garbage(protocol),
        st.lists(S.motions(protocol, small=True), min_size=1, max_size=3),
    )
    run_fuzz(tier, strategy, check, f"fuzz serial garbage count {protocol}")


# ----- log lines and recordings -----------------------------------------------------------
def _replay_into_pipeline(records) -> None:
    pipelines = Pipelines()
    for _line, rec in records:
        if isinstance(rec, (RelativeMotion, AbsolutePosition, MultiAxis, Contacts, DeviceStatus)):
            pipelines.feed(rec)
        elif isinstance(rec, ControlRecord):
            pipelines.control(rec)
        else:
            assert isinstance(rec, PoseRecord)


@tiers
@pytest.mark.timeout(900)
def test_log_lines(tier: str) -> None:
    def check(case: tuple[str, bool]) -> None:
        text, skip_bad = case
        try:
            _header, recs = iter_log(io.StringIO(text), "fuzz.jsonl", skip_bad=skip_bad)
            _replay_into_pipeline(recs)
        except LogFormatError as e:
            assert "fuzz.jsonl" in str(e)

    run_fuzz(tier, st.tuples(S.log_files(), st.booleans()), check, "fuzz log lines")


def _write(text: str, suffix: str) -> str:
    fd, path = tempfile.mkstemp(suffix=suffix, dir="/tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    return path


@tiers
@pytest.mark.timeout(900)
def test_recordings_of_every_format(tier: str) -> None:
    """hid-recorder and serialrec files through the replay reader (and the log format)."""
    from trackballd.devices.formats.replay import open_recording

    def check(case: tuple[str, bool]) -> None:
        text, skip_bad = case
        with contextlib.suppress(LogFormatError):
            parse_hid_recording(text, "fuzz.hid")
        path = _write(text, ".rec")
        try:
            rec = open_recording(path, skip_bad=skip_bad)
            _replay_into_pipeline(rec.records())
        except LogFormatError as e:
            assert path in str(e)
        finally:
            os.unlink(path)

    files = st.one_of(S.hid_recorder_files(), S.serialrec_files(), S.log_files())
    run_fuzz(
        tier,
        st.tuples(files, st.booleans()),
        check,
        "fuzz recordings (hid-recorder, serialrec, log)",
    )


# ----- control messages, sans-I/O ------------------------------------------------------------
_SERVER_EVENTS = (
    P.Opened,
    P.ErrorOut,
    P.Reset,
    P.SelectTarget,
    P.SetMode,
    P.SetViewport,
    P.Subscribe,
)


@tiers
@pytest.mark.timeout(900)
def test_control_messages_sans_io(tier: str) -> None:
    """The server's decoder never raises; replies are well-formed ERROR frames; what it
    accepts is valid; and the daemon's real control handler takes what it accepts."""
    daemon = Daemon(config_from_toml(""))

    def check(case: tuple[list[bytes], bool]) -> None:
        chunks, with_token = case
        conn = P.ServerConnection(token=b"secret-token-0123456" if with_token else None)
        for chunk in chunks:
            was_closed = conn.closed
            evs = conn.receive_data(chunk)
            if was_closed:
                assert evs == []  # after a fatal error nothing more is read
            # the cap: never more than one (incomplete) small frame is held
            assert len(conn._buf) < P.HEADER_SIZE + P.MAX_CONTROL_PAYLOAD
            for ev in evs:
                assert isinstance(ev, _SERVER_EVENTS), ev
                if isinstance(ev, P.ErrorOut):
                    (reply,) = P.ClientConnection().receive_data(ev.frame)
                    assert isinstance(reply, P.ErrorReply) and reply.code == ev.code
                    assert reply.fatal == ev.fatal and ev.message
                elif isinstance(ev, P.SetViewport):
                    assert P.viewport_problem(ev.width, ev.height, ev.fovy_deg, ev.eye) is None
                    if ev.eye is not None:
                        n = math.sqrt(sum(c * c for c in ev.eye.r))
                        assert abs(n - 1.0) < 1e-12
                if isinstance(ev, (P.Reset, P.SelectTarget, P.SetMode, P.SetViewport)):
                    try:
                        daemon._on_control(ev)  # the handler PoseServer calls in the daemon
                    except DAEMON_SKIPS as e:
                        assert str(e)

    run_fuzz(tier, st.tuples(S.client_streams(), st.booleans()), check, "fuzz control sans-io")


@tiers
@pytest.mark.timeout(900)
def test_server_bytes_at_the_client(tier: str) -> None:
    def check(data: bytes) -> None:
        conn = P.ClientConnection()
        try:
            conn.receive_data(data)
        except ProtocolError as e:
            assert str(e)

    run_fuzz(tier, S.server_streams(), check, "fuzz server bytes at client")


# ----- config files ------------------------------------------------------------------------
# A config that loads must also start: everything the daemon builds from it before
# running takes it (pipeline, stream server, device URLs), or fails with a DeviceError
# that the CLI reports in one line.
KNOWN_BUGS: list[tuple[str, object]] = [
    (
        "token over 128 bytes passes the config but not PoseServer "
        "(test_security.py::test_config_token_limit_matches_the_server)",
        lambda cfg: (
            cfg.outputs.stream.token is not None
            and len(cfg.outputs.stream.token.encode()) > P.MAX_TOKEN_BYTES
        ),
    ),
]


@tiers
@pytest.mark.timeout(900)
def test_config_files(tier: str, short_dir: Path) -> None:
    none = short_dir / "none.toml"
    f = short_dir / "c.toml"

    def check(text: str) -> None:
        f.write_text(text)
        try:
            cfg = load_config(f, system_path=none, user_path=none)
        except ConfigError as e:
            assert str(f) in str(e) or "command line" in str(e), e
            return
        if any(pred(cfg) for _why, pred in KNOWN_BUGS):  # type: ignore[operator]
            return
        Daemon(cfg)
        s = cfg.outputs.stream
        PoseServer(unix_path=short_dir / "s.sock", tcp=s.tcp_address, token=s.token)
        for e in cfg.devices:
            try:
                open_url(e.url, device_id=e.device_id)
            except DeviceError as err:
                assert str(err)

    run_fuzz(tier, S.config_texts(), check, "fuzz config files")
