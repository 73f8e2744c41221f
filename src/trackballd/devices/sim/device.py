"""The simulated device: scripted gestures as real-looking readings, on any clock.

`SimulatedDevice` implements the `Device` protocol. It samples a gesture
`Script` (see `gestures.py`) at a fixed rate (1 Hz .. 8 kHz) and emits the
readings a device of its kind would: `RelativeMotion` (a mouse or trackball:
integer count deltas), `AbsolutePosition` (a tablet: positions in
0..32767, the left button is the pen tip) or `MultiAxis` (a 3D mouse: cap
deflections). A button change is reported at the exact time it happens,
after any motion still owed with the old buttons, so a drag's motion all
carries the drag button and the release comes last.

Time comes from an injectable `Clock`: with the system clock `read()` paces
itself to real time; with a `VirtualClock` a test runs instantly. Every
reading is stamped with its scheduled time, so the same script, rate and
seed give the same readings however `read()` is called; `stamp="read"`
stamps them instead when `read()` takes them, as the HID and serial backends
stamp real hardware's. `generate()` runs the same engine without threads or
clocks.

URL: `sim://NAME?rate=1000&seed=1&loop=1&kind=relative` or
`sim://script/PATH.toml` (docs/simulated.md).
"""

from __future__ import annotations

import logging
import math
import random
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from ...errors import ConfigError, DeviceError, DeviceLost
from ..base import Clock, SystemClock
from ..readings import (
    AbsolutePosition,
    DeviceInfo,
    DeviceStatus,
    MultiAxis,
    Reading,
    RelativeMotion,
    Status,
)
from ..urls import DeviceURL, url_flag
from .gestures import (
    BUILTINS,
    FAULT_KEYS,
    KINDS,
    NS,
    Faults,
    Frame,
    Kind,
    Script,
    builtin,
    load_script,
)

log = logging.getLogger(__name__)

DEFAULT_URL = "sim://demo"
"""The device trackballd uses when none is configured."""

DEFAULT_RATE_HZ = 125.0
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 8000.0

ABS_MAX = 32767  # tablet logical range 0..ABS_MAX on both axes
ABS_UNITS_PER_PX = 32.0  # the hand's pixels on the tablet: +-512 px from the centre
MULTI_FULL_SCALE = 350  # a 3D mouse cap's full deflection (raw units)
MULTI_PER_PX_S = 350 / 800  # deflection per px/s of drag: full scale at 800 px/s
MULTI_PER_NOTCH_S = 50.0  # tz deflection per wheel notch/s
INT16_MAX = 32767

_VELOCITY_WINDOW_NS = 10_000_000
STAMPS = ("schedule", "read")
_NO_EDGE = 1 << 62  # "no edge ahead": later than any program time


class VirtualClock:
    """A clock that only moves when told: `sleep()` advances it instantly."""

    def __init__(self, start_ns: int = 0) -> None:
        self._now = start_ns
        self._lock = threading.Lock()

    def monotonic_ns(self) -> int:
        return self._now

    def sleep(self, seconds: float) -> None:
        self.advance(round(max(0.0, seconds) * NS))

    def advance(self, ns: int) -> None:
        with self._lock:
            self._now += max(0, ns)


@dataclass(frozen=True, slots=True)
class _Lost:
    at_ns: int  # program time
    until_ns: int  # first program time with the device back


_Maker = Callable[[tuple[int, ...], tuple[int, ...], int], Reading]
"""make(current, previous, buttons) -> the reading of one event."""


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class _Engine:
    """Turns a script into readings, event by event, on program time (ns from t0)."""

    def __init__(
        self,
        script: Script,
        *,
        kind: Kind,
        rate_hz: float,
        seed: int,
        faults: Faults,
        device_id: str,
        idle: bool,
        noise: float,
        t0: int,
    ) -> None:
        self.script = script
        self.kind = kind
        self.period = max(1, round(NS / rate_hz))
        self.faults = faults
        self.device_id = device_id
        self.idle = idle
        self.noise = noise
        self.t0 = t0
        # Separate streams, so turning on a fault does not change the noise.
        self._noise_rng = random.Random(f"{seed}:noise")
        self._fault_rng = random.Random(f"{seed}:faults")
        self.last_t = -1  # program time of the last event handled
        self.seq = 0
        self.skipped_ns = 0
        self._prev: tuple[int, ...] | None = None
        self._prev_buttons: int | None = None
        self._unplugged = False
        self._windows = [
            (round(faults.unplug_every_ms * 1e6), round(faults.unplug_ms * 1e6), "unplug"),
            (round(faults.stall_every_ms * 1e6), round(faults.stall_ms * 1e6), "stall"),
        ]
        self._windows = [w for w in self._windows if w[0] > 0]
        self._accumulate = kind != "absolute"
        self._corrupting = faults.garbage > 0 or faults.extreme > 0
        # Runs of plain motion between edges go through `_plain_run`: for a relative
        # device without fault windows or corruption (those look at every event).
        self._plain = kind == "relative" and not self._windows and not self._corrupting
        self._last_mode: str = "?"  # the last event's mode (none yet)
        self._edge_cache = (0, -1)  # (after, next edge after it): empty to start

    # -- schedule ----------------------------------------------------------

    def _overlay(self, t: int) -> str:
        for every, dur, mode in self._windows:
            if t >= every and t - (t // every) * every < dur:
                return mode
        return ""

    def mode_at(self, t: int) -> str:
        if t < 0:
            return ""
        return self._overlay(t) or self.script.frame(t).mode

    def _next_edge(self, after: int) -> int | None:
        best = self.script.next_edge(after)
        for every, dur, _mode in self._windows:
            k = max(0, after) // every
            for cand in (k * every + dur, (k + 1) * every):
                if cand > after and cand >= every and (best is None or cand < best):
                    best = cand
        return best

    def _edge_after_last(self) -> int:
        last = self.last_t
        # The next edge after `last` is the same for every `last` up to it: keep it.
        lo, te = self._edge_cache
        if not lo <= last < te:
            nxt = self._next_edge(last)
            te = _NO_EDGE if nxt is None else nxt
            self._edge_cache = (last, te)
        return te

    def next_time(self) -> int:
        last = self.last_t
        k = last // self.period + 1 if last >= 0 else 0
        ts = k * self.period
        te = self._edge_after_last()
        return ts if ts < te else te

    def unplug_end(self, t: int) -> int:
        """The first time after `t` when the device is back."""
        for _ in range(10_000):
            nxt = self._next_edge(t)
            if nxt is None:
                return t + 1
            t = nxt
            if self.mode_at(t) != "unplug":
                return t
        return t

    # -- driving -----------------------------------------------------------

    def skip_to(self, t: int) -> None:
        """Jump over events up to `t` without emitting; motion owed arrives with the next."""
        if t > self.last_t:
            self.skipped_ns += t - max(0, self.last_t)
            self.last_t = t

    def resume(self, t: int) -> None:
        """Reconnect at `t`: motion while away is lost, the buttons are reported afresh."""
        self.last_t = max(self.last_t, t)
        self._prev = None
        self._prev_buttons = None
        self._unplugged = False

    def advance(self, t_end: int) -> tuple[list[Reading], _Lost | None]:
        out: list[Reading] = []
        plain = self._plain
        while True:
            if plain and self._last_mode == "" and self._prev is not None:
                self._plain_run(t_end, out)
            tau = self.next_time()
            if tau > t_end:
                return out, None
            lost = self._event(tau, out)
            if lost is not None:
                return out, lost

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    # -- one event ---------------------------------------------------------

    def _plain_run(self, t_end: int, out: list[Reading]) -> None:
        """The events up to `t_end` before the next edge, while the last one was plain
        motion and the hand stays in steps that hold its buttons: only the hand's
        position changes, and `_relative`'s common case is all there is to do (this runs
        8000 times a second; `_event` for each costs ~3x as much). The readings are
        `_event`'s; whatever else comes is left to it."""
        script, period, last = self.script, self.period, self.last_t
        ts = (last // period + 1) * period
        stop = min(t_end, self._edge_after_last() - 1)
        if not script.loop:
            stop = min(stop, script.total_ns - 1)  # past the end the buttons are let go
        if stop < ts:
            return
        prev, b, seq, idle = self._prev, self._prev_buttons, self.seq, self.idle
        assert prev is not None and b is not None
        run = script.positions(ts, period, (stop - ts) // period + 1, b)
        if not run:
            return
        px, py, pw, ph = prev
        nz, gauss = self.noise, self._noise_rng.gauss
        t_ns, dev = self.t0 + ts, self.device_id
        for fx, fy, fw, fh in run:
            if nz > 0:
                x, y = round(fx + gauss(0.0, nz)), round(fy + gauss(0.0, nz))
            else:
                x, y = round(fx), round(fy)
            w, h = round(fw), round(fh)
            if x != px or y != py or w != pw or h != ph or idle:
                seq += 1
                out.append(RelativeMotion(
                    x - px, y - py, w - pw, h - ph, b, t_ns=t_ns, seq=seq, device_id=dev
                ))  # fmt: skip
            px, py, pw, ph = x, y, w, h
            t_ns += period
        self.seq = seq
        self._prev = (px, py, pw, ph)
        self.last_t = ts + (len(run) - 1) * period

    def _event(self, tau: int, out: list[Reading]) -> _Lost | None:
        self.last_t = tau
        # mode_at(tau), without sampling the script twice (this runs 8000 times a second)
        mode = self._overlay(tau) if self._windows else ""
        frame = None
        if not mode:
            frame = self.script.frame(tau, accumulate=self._accumulate)
            mode = frame.mode
        self._last_mode = mode
        if mode == "unplug":
            if self._unplugged:
                return None
            self._unplugged = True
            return _Lost(tau, self.unplug_end(tau))
        if mode == "stall":
            return None
        if frame is None:
            frame = self.script.frame(tau, accumulate=self._accumulate)
        start = len(out)
        if self.kind == "relative":
            self._relative(tau, frame, out)
        elif self.kind == "absolute":
            self._absolute(tau, frame, out)
        else:
            self._multiaxis(tau, frame, out)
        if mode or self._corrupting:
            self._corrupt(out, start, mode)
        return None

    def _noise(self) -> float:
        return self._noise_rng.gauss(0.0, self.noise) if self.noise > 0 else 0.0

    def _emit_pattern(
        self, cur: tuple[int, ...], buttons: int, make: _Maker, out: list[Reading]
    ) -> None:
        prev, pb = self._prev, self._prev_buttons
        if prev is None:
            # Relative: nothing owed yet. Others: the first state is news.
            prev = cur if self.kind == "relative" else ()
        changed = cur != prev
        if pb is not None and buttons != pb and changed:
            # Motion owed with the old buttons first, then the change on its own.
            out.append(make(cur, prev, pb))
            out.append(make(cur, cur, buttons))
        elif changed or buttons != pb or self.idle:
            out.append(make(cur, prev, buttons))
        self._prev = cur
        self._prev_buttons = buttons

    def _relative(self, tau: int, f: Frame, out: list[Reading]) -> None:
        nz = self.noise
        if nz > 0:
            gauss = self._noise_rng.gauss
            x = round(f.x + gauss(0.0, nz))
            y = round(f.y + gauss(0.0, nz))
        else:
            x, y = round(f.x), round(f.y)
        cur = (x, y, round(f.wheel), round(f.hwheel))
        t_ns = self.t0 + tau
        prev, b = self._prev, f.buttons
        if prev is not None and b == self._prev_buttons:
            # _emit_pattern's common case, inline: this runs 8000 times a second.
            if cur != prev or self.idle:
                self.seq += 1
                r = RelativeMotion(
                    x - prev[0], y - prev[1], cur[2] - prev[2], cur[3] - prev[3], b,
                    t_ns=t_ns, seq=self.seq, device_id=self.device_id,
                )  # fmt: skip
                out.append(r)
            self._prev = cur
            return

        def make(c: tuple[int, ...], p: tuple[int, ...], b: int) -> Reading:
            return RelativeMotion(
                c[0] - p[0],
                c[1] - p[1],
                c[2] - p[2],
                c[3] - p[3],
                b,
                t_ns=t_ns,
                seq=self.next_seq(),
                device_id=self.device_id,
            )

        self._emit_pattern(cur, f.buttons, make, out)

    def _absolute(self, tau: int, f: Frame, out: list[Reading]) -> None:
        c = ABS_MAX / 2
        cur = (
            round(_clamp(c + (f.x + self._noise()) * ABS_UNITS_PER_PX, 0, ABS_MAX)),
            round(_clamp(c + (f.y + self._noise()) * ABS_UNITS_PER_PX, 0, ABS_MAX)),
        )
        t_ns = self.t0 + tau

        def make(cc: tuple[int, ...], _p: tuple[int, ...], b: int) -> Reading:
            touching = bool(b & 1)
            return AbsolutePosition(
                cc[0],
                cc[1],
                0,
                ABS_MAX,
                0,
                ABS_MAX,
                0.7 if touching else 0.0,
                touching,
                b,
                t_ns=t_ns,
                seq=self.next_seq(),
                device_id=self.device_id,
            )

        self._emit_pattern(cur, f.buttons, make, out)

    def _multiaxis(self, tau: int, f: Frame, out: list[Reading]) -> None:
        axes = list(f.axes)
        if f.drag or f.wheel:
            back = self.script.frame(max(0, tau - _VELOCITY_WINDOW_NS))
            dt = min(tau, _VELOCITY_WINDOW_NS) / NS
            if dt > 0:
                if f.drag:
                    axes[4] += (f.x - back.x) / dt * MULTI_PER_PX_S  # ry: right = about +y
                    axes[3] += (f.y - back.y) / dt * MULTI_PER_PX_S  # rx: toward the user
                axes[2] -= (f.wheel - back.wheel) / dt * MULTI_PER_NOTCH_S  # tz: up = away
        fs = MULTI_FULL_SCALE
        cur = tuple(round(_clamp(v + self._noise(), -fs, fs)) for v in axes)
        buttons = 0 if f.drag else f.buttons
        t_ns = self.t0 + tau

        def make(c: tuple[int, ...], _p: tuple[int, ...], b: int) -> Reading:
            tx, ty, tz, rx, ry, rz = c
            return MultiAxis(
                tx, ty, tz, rx, ry, rz, b, t_ns=t_ns, seq=self.next_seq(), device_id=self.device_id
            )

        self._emit_pattern(cur, buttons, make, out)

    def _corrupt(self, out: list[Reading], start: int, mode: str) -> None:
        fz = self.faults
        rng = self._fault_rng
        for i in range(start, len(out)):
            r = out[i]
            if mode == "garbage" or (fz.garbage > 0 and rng.random() < fz.garbage):
                out[i] = self._garbage(r)
            elif mode == "extreme" or (fz.extreme > 0 and rng.random() < fz.extreme):
                out[i] = self._extreme(r)

    def _garbage(self, r: Reading) -> Reading:
        """Type-valid nonsense: what a corrupted report or a confused firmware sends."""
        rng = self._fault_rng

        def i16() -> int:
            return rng.randint(-INT16_MAX - 1, INT16_MAX)

        if isinstance(r, RelativeMotion):
            return replace(
                r, dx=i16(), dy=i16(), wheel=rng.randint(-127, 127),
                hwheel=rng.randint(-127, 127), buttons=rng.randrange(256),
            )  # fmt: skip
        if isinstance(r, AbsolutePosition):
            return replace(
                r, x=rng.randint(-ABS_MAX, 2 * ABS_MAX), y=rng.randint(-ABS_MAX, 2 * ABS_MAX),
                pressure=rng.uniform(-1.0, 2.0), touching=rng.random() < 0.5,
                buttons=rng.randrange(256),
            )  # fmt: skip
        if isinstance(r, MultiAxis):
            return replace(
                r, tx=i16(), ty=i16(), tz=i16(), rx=i16(), ry=i16(), rz=i16(),
                buttons=rng.randrange(256),
            )  # fmt: skip
        return r

    def _extreme(self, r: Reading) -> Reading:
        """The largest values the reading's fields can legally carry."""
        rng = self._fault_rng

        def s() -> int:
            return INT16_MAX if rng.random() < 0.5 else -INT16_MAX - 1

        if isinstance(r, RelativeMotion):
            return replace(r, dx=s(), dy=s())
        if isinstance(r, AbsolutePosition):
            x = ABS_MAX if rng.random() < 0.5 else 0
            y = ABS_MAX if rng.random() < 0.5 else 0
            return replace(r, x=x, y=y, pressure=1.0)
        if isinstance(r, MultiAxis):
            return replace(r, tx=s(), ty=s(), tz=s(), rx=s(), ry=s(), rz=s())
        return r


class SimulatedDevice:
    """A virtual pointing device playing a gesture script. Open, read and close from one thread.

    Closing and reopening continues the same timeline, as replugging real
    hardware does: motion while closed is lost.
    """

    def __init__(
        self,
        script: Script | str = "demo",
        *,
        device_id: str = "sim",
        rate_hz: float | None = None,
        seed: int = 0,
        loop: bool | None = None,
        kind: Kind | None = None,
        faults: Faults | None = None,
        idle: bool = True,
        noise: float = 0.0,
        clock: Clock | None = None,
        url: str = "",
        max_backlog_s: float = 0.5,
        stamp: str = "schedule",
    ) -> None:
        if isinstance(script, str):
            script = builtin(script, seed=seed)
        if loop is not None and loop != script.loop:
            script = Script(
                script.name,
                script.steps,
                script.kind,
                loop,
                script.rate,
                script.faults,
                script.source,
            )
        self.script = script
        self.kind: Kind = kind or script.kind
        if self.kind not in KINDS:
            raise DeviceError(f"kind={self.kind!r}: use one of {', '.join(KINDS)}")
        rate = rate_hz if rate_hz is not None else (script.rate or DEFAULT_RATE_HZ)
        if not MIN_RATE_HZ <= rate <= MAX_RATE_HZ:
            raise DeviceError(f"rate={rate:g} Hz is outside {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g}")
        self.rate_hz = float(rate)
        self.seed = seed
        self.faults = faults if faults is not None else script.faults
        for every, dur, what in (
            (self.faults.unplug_every_ms, self.faults.unplug_ms, "unplug"),
            (self.faults.stall_every_ms, self.faults.stall_ms, "stall"),
        ):
            if every and dur >= every:
                raise DeviceError(
                    f"{what}_ms ({dur:g}) must be shorter than {what}_every_ms ({every:g})"
                )
        if stamp not in STAMPS:
            raise DeviceError(f"stamp={stamp!r}: use one of {', '.join(STAMPS)}")
        self.stamp = stamp
        self.idle = idle
        self.noise = noise
        self.clock: Clock = clock or SystemClock()
        self.max_backlog_ns = round(max_backlog_s * NS)
        self._info = DeviceInfo(
            device_id,
            f"simulated {self.kind} device ({script.name}, {self.rate_hz:g} Hz)",
            self.kind,
            url=url or f"sim://{script.name}",
        )
        self._engine: _Engine | None = None
        self._skip_unlogged = 0
        self._skip_logged_at = -NS
        self._open = False
        self._lost_pending: str | None = None

    @property
    def info(self) -> DeviceInfo:
        return self._info

    @property
    def device_id(self) -> str:
        return self._info.device_id

    def _new_engine(self, t0: int) -> _Engine:
        return _Engine(
            self.script,
            kind=self.kind,
            rate_hz=self.rate_hz,
            seed=self.seed,
            faults=self.faults,
            device_id=self.device_id,
            idle=self.idle,
            noise=self.noise,
            t0=t0,
        )

    # -- Device protocol ---------------------------------------------------

    def open(self) -> None:
        if self._open:
            return
        now = self.clock.monotonic_ns()
        eng = self._engine
        if eng is None:
            self._engine = self._new_engine(now)
            self._open = True
            return
        t = now - eng.t0
        if eng.mode_at(t) == "unplug":
            back_ms = (eng.unplug_end(t) - t) / 1e6
            raise DeviceError(
                f"{self.device_id}: unplugged (fault injection); back in {back_ms:.0f} ms"
            )
        eng.resume(t - 1)  # what is due at this very instant is read
        self._open = True

    def read(self, timeout_s: float) -> list[Reading]:
        eng = self._engine
        if not self._open or eng is None:
            raise DeviceError(f"{self.device_id}: not open; call open() first")
        if self._lost_pending is not None:
            msg, self._lost_pending = self._lost_pending, None
            raise DeviceLost(msg)
        now = self.clock.monotonic_ns() - eng.t0
        nxt = eng.next_time()
        if nxt > now:
            wait = min(nxt - now, round(max(0.0, timeout_s) * NS))
            if wait > 0:
                self.clock.sleep(wait / NS)
            now = self.clock.monotonic_ns() - eng.t0
        if eng.last_t >= 0 and now - eng.last_t > self.max_backlog_ns:
            # A reader this far behind would be handed a flood; like a device's own
            # buffer, keep only the newest and let the skipped motion arrive summed.
            before = eng.skipped_ns
            eng.skip_to(now - self.max_backlog_ns)
            self._log_skip(eng.skipped_ns - before, now)
        out, lost = eng.advance(now)
        if self.stamp == "read" and out:
            # One stamp for all a read takes, taken when they are in hand, as a backend
            # stamps the reports it drained when the read returns: making a reading is the
            # device's part, which real hardware does before its report arrives.
            t_read = self.clock.monotonic_ns()
            # In place: this read made these readings and nothing holds them yet, and
            # `dataclasses.replace` (~4 us a reading here) would count against the daemon's
            # latency as no real backend's stamping does.
            setattr_ = object.__setattr__
            for r in out:
                if not isinstance(r, DeviceStatus):
                    setattr_(r, "t_ns", t_read)
        if lost is not None:
            ms = (lost.until_ns - lost.at_ns) / 1e6
            msg = f"{self.device_id}: unplugged (fault injection) for {ms:.0f} ms"
            if out:
                self._lost_pending = msg
                return out
            raise DeviceLost(msg)
        return out

    def _log_skip(self, skipped_ns: int, now: int, *, force: bool = False) -> None:
        self._skip_unlogged += skipped_ns
        if not self._skip_unlogged or (now - self._skip_logged_at < NS and not force):
            return  # at most one line a second; close() tells the rest
        n = self._skip_unlogged * self.rate_hz / NS
        log.warning(
            "%s: the reader fell over %.1f s behind: ~%.0f readings (%.0f ms) skipped, "
            "their motion arrives summed",
            self.device_id,
            self.max_backlog_ns / NS,
            n,
            self._skip_unlogged / 1e6,
        )
        self._skip_logged_at = now
        self._skip_unlogged = 0

    def close(self) -> None:
        if self._engine is not None:
            self._log_skip(0, self.clock.monotonic_ns() - self._engine.t0, force=True)
        self._open = False
        self._lost_pending = None

    def __enter__(self) -> SimulatedDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- without threads ---------------------------------------------------

    def generate(self, duration_s: float, *, start_ns: int = 0) -> Iterator[Reading]:
        """Every reading of the first `duration_s` seconds on a virtual clock from `start_ns`.

        Independent of `open()`/`read()`. An unplug shows as `DeviceStatus`
        `lost`, then `connected` when the device is back (what
        `ReconnectingSource` would add around a real unplug).
        """
        eng = self._new_engine(start_ns)
        end = round(duration_s * NS)
        while True:
            t = eng.next_time()
            if t > end:
                return
            out, lost = eng.advance(t)
            yield from out
            if lost is None:
                continue
            yield DeviceStatus(
                Status.LOST, "unplugged (fault injection)", t_ns=start_ns + lost.at_ns,
                seq=eng.next_seq(), device_id=self.device_id,
            )  # fmt: skip
            if lost.until_ns > end:
                return
            eng.resume(lost.until_ns - 1)
            yield DeviceStatus(
                Status.CONNECTED, self.info.name, t_ns=start_ns + lost.until_ns,
                seq=eng.next_seq(), device_id=self.device_id,
            )  # fmt: skip


# -- URLs ------------------------------------------------------------------------

URL_OPTIONS = ("rate", "seed", "loop", "kind", "idle", "noise", "stamp", *FAULT_KEYS)

_REGISTRY: dict[tuple[str, str], SimulatedDevice] = {}
_REGISTRY_LOCK = threading.Lock()


def forget_devices() -> None:
    """Drop the per-process sim:// devices (tests; a fresh start for every URL)."""
    with _REGISTRY_LOCK:
        _REGISTRY.clear()


def _num(key: str, value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise DeviceError(f"sim option {key}={value!r} is not a number") from None
    if not math.isfinite(v) or v < 0:
        raise DeviceError(f"sim option {key}={value!r} must be a non-negative number")
    return v


def script_for_target(target: str, seed: int = 0) -> Script:
    """`circle` -> the built-in; `script/rel.toml` or `script//abs.toml` -> that file."""
    target = target.strip("/") if not target.startswith("script/") else target
    if not target:
        return builtin("demo")
    if target.startswith("script/"):
        path = target[len("script/") :]
        if not path:
            raise DeviceError("sim://script/ needs a path: sim://script/gesture.toml")
        p = Path(path)
        if not p.exists():
            hint = "" if p.is_absolute() else f" (an absolute path is sim://script//{path})"
            raise DeviceError(f"gesture script {path!r} not found{hint}")
        return load_script(p)
    try:
        return builtin(target, seed=seed)
    except ConfigError as e:
        raise DeviceError(str(e)) from None


def build_from_url(
    parsed: DeviceURL, device_id: str, *, clock: Clock | None = None
) -> SimulatedDevice:
    """A new `SimulatedDevice` for a `sim://` URL (no registry)."""
    opts = dict(parsed.options)
    unknown = sorted(set(opts) - set(URL_OPTIONS))
    if unknown:
        raise DeviceError(
            f"unknown sim option(s) {', '.join(unknown)} in {parsed.raw!r}; "
            f"known: {', '.join(URL_OPTIONS)}"
        )
    seed_s = opts.get("seed", "0")
    try:
        seed = int(seed_s)
    except ValueError:
        raise DeviceError(f"sim option seed={seed_s!r} must be an integer") from None
    script = script_for_target(parsed.target(), seed)
    kind = opts.get("kind")
    if kind is not None and kind not in KINDS:
        raise DeviceError(f"sim option kind={kind!r}: use one of {', '.join(KINDS)}")
    stamp = opts.get("stamp", "schedule")
    if stamp not in STAMPS:
        raise DeviceError(f"sim option stamp={stamp!r}: use one of {', '.join(STAMPS)}")
    fault_over = {k: _num(k, opts[k]) for k in FAULT_KEYS if k in opts}
    for k in ("garbage", "extreme"):
        if fault_over.get(k, 0) > 1:
            raise DeviceError(f"sim option {k}={opts[k]} is a probability (0..1)")
    for k in ("unplug_ms", "stall_ms"):
        if k in fault_over and fault_over[k] <= 0:
            raise DeviceError(f"sim option {k} must be > 0")
    return SimulatedDevice(
        script,
        device_id=device_id,
        rate_hz=_num("rate", opts["rate"]) if "rate" in opts else None,
        seed=seed,
        loop=_sim_flag("loop", opts["loop"]) if "loop" in opts else None,
        kind=kind,
        faults=script.faults.merged(**fault_over),
        idle=_sim_flag("idle", opts["idle"]) if "idle" in opts else True,
        noise=_num("noise", opts["noise"]) if "noise" in opts else 0.0,
        clock=clock,
        url=parsed.raw,
        stamp=stamp,
    )


def device_from_url(parsed: DeviceURL, device_id: str) -> SimulatedDevice:
    """The process's virtual device for this URL and id: built on first use, then the same one,
    so a reconnect continues its timeline (and an unplug fault lasts its N ms)."""
    key = (parsed.raw, device_id)
    with _REGISTRY_LOCK:
        dev = _REGISTRY.get(key)
        if dev is None:
            dev = build_from_url(parsed, device_id)
            _REGISTRY[key] = dev
        return dev


__all__ = [
    "BUILTINS",
    "DEFAULT_URL",
    "SimulatedDevice",
    "VirtualClock",
    "build_from_url",
    "device_from_url",
    "forget_devices",
    "script_for_target",
]


def _sim_flag(key: str, value: str) -> bool:
    return url_flag("sim", key, value)
