"""Gesture scripts for the simulated device: a small TOML format and the built-in gestures.

A script is a sequence of timed steps that move a virtual hand: a cursor
position in pixels (+x right, +y toward the user, as HID counts), the buttons
held, cumulative wheel notches and the six deflections of a 3D mouse cap.
`Script.frame(t_ns)` says where the hand is at any time; the simulated device
samples it at its rate and turns it into readings of its kind. The format,
every step and its parameters are documented in docs/simulated.md.

    name = "my gesture"
    kind = "relative"        # relative | absolute | multiaxis
    loop = true
    [[step]]
    type = "circle"
    radius = 120             # pixels
    duration = 2.0           # seconds (or ms = 2000)
    button = "left"          # held for the whole circle
"""

from __future__ import annotations

import math
import random
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ...errors import ConfigError

Kind = Literal["relative", "absolute", "multiaxis"]
KINDS: tuple[Kind, ...] = ("relative", "absolute", "multiaxis")
Mode = Literal["", "stall", "unplug", "garbage", "extreme"]

BUTTONS: dict[str, int] = {"none": 0, "left": 1, "right": 2, "middle": 4, "fourth": 8}
NS = 1_000_000_000
ZERO6: tuple[float, float, float, float, float, float] = (0.0,) * 6
AXES = ("tx", "ty", "tz", "rx", "ry", "rz")
Pos = tuple[float, float, float, float]
"""A hand's x, y, wheel and hwheel: what a relative device's readings are made of."""
_ZERO4: Pos = (0.0, 0.0, 0.0, 0.0)
_EDGE_SLOP = 2  # ns either side of an edge's nominal time to look for its change


@dataclass(frozen=True, slots=True)
class Frame:
    """The virtual hand at one instant."""

    x: float = 0.0
    y: float = 0.0
    buttons: int = 0
    wheel: float = 0.0  # cumulative notches, +1 = away from the user (scroll up)
    hwheel: float = 0.0  # cumulative notches, +1 = right
    axes: tuple[float, float, float, float, float, float] = ZERO6
    drag: bool = False  # the buttons are held to drag (a 3D mouse deflects instead)
    mode: Mode = ""


def _ease(name: str, u: float) -> float:
    u = min(1.0, max(0.0, u))
    if name == "smooth":
        return u * u * (3.0 - 2.0 * u)
    return u


# -- steps ---------------------------------------------------------------------
# Each step reports its state at local time t (seconds, 0..duration) as offsets
# from where it started, so steps chain wherever the previous one ended.


@dataclass(frozen=True, slots=True)
class Local:
    x: float = 0.0
    y: float = 0.0
    wheel: float = 0.0
    hwheel: float = 0.0
    buttons: int = 0
    axes: tuple[float, float, float, float, float, float] = ZERO6
    drag: bool = False
    mode: Mode = ""


@dataclass(frozen=True, slots=True)
class Step:
    type: str
    duration: float
    params: Mapping[str, Any] = field(default_factory=dict)
    sample: Callable[[float], Local] = field(default=lambda t: Local(), compare=False)
    edges: tuple[float, ...] = ()  # local times (s) where the buttons change inside the step
    # For a step whose buttons are `held` throughout (and no fault mode): `sample`'s
    # (x, y, wheel, hwheel) alone, which its `sample` is built on. `Script.positions`
    # samples those without a Local each (the simulated device's 8 kHz runs).
    pos: Callable[[float], Pos] | None = field(default=None, compare=False)
    held: int = 0


def _moving(typ: str, d: float, p: Mapping[str, Any], pos: Callable[[float], Pos], b: int) -> Step:
    """A step whose buttons are `b` throughout and whose hand is at `pos(t)`."""
    drag = bool(b)

    def sample(t: float) -> Local:
        x, y, w, h = pos(t)
        return Local(x, y, w, h, buttons=b, drag=drag)

    return Step(typ, d, p, sample, pos=pos, held=b)


def _pause(p: Mapping[str, Any], d: float) -> Step:
    b = p["buttons"]
    return Step("pause", d, p, lambda t: Local(buttons=b), pos=lambda t: _ZERO4, held=b)


def _move(p: Mapping[str, Any], d: float, *, typ: str) -> Step:
    dx, dy, ease = p["dx"], p["dy"], p["easing"]
    b = p["buttons"] if typ == "drag" else 0

    def pos(t: float) -> Pos:
        e = _ease(ease, t / d)
        return dx * e, dy * e, 0.0, 0.0

    return _moving(typ, d, p, pos, b)


def _circle(p: Mapping[str, Any], d: float) -> Step:
    r, turns, ease, b = p["radius"], p["turns"], p["easing"], p["buttons"]
    sign = 1.0 if p["direction"] == "ccw" else -1.0
    a0 = math.radians(p["start_angle"])

    def pt(a: float) -> tuple[float, float]:
        return r * math.cos(a), -r * math.sin(a)  # screen y grows downward

    x0, y0 = pt(a0)

    def pos(t: float) -> Pos:
        e = _ease(ease, t / d)
        if e >= 1.0:
            return _ZERO4  # exactly closed, whatever the float error of cos(2*pi*n)
        x, y = pt(a0 + sign * 2.0 * math.pi * turns * e)
        return x - x0, y - y0, 0.0, 0.0

    return _moving("circle", d, p, pos, b)


def _figure8(p: Mapping[str, Any], d: float) -> Step:
    a, loops, ease, b = p["size"], p["loops"], p["easing"], p["buttons"]

    def pos(t: float) -> Pos:
        e = _ease(ease, t / d)
        if e >= 1.0:
            return _ZERO4
        phi = 2.0 * math.pi * loops * e
        # Gerono's lemniscate: starts and ends at the crossing point.
        return a * math.sin(phi), 0.5 * a * math.sin(2.0 * phi), 0.0, 0.0

    return _moving("figure8", d, p, pos, b)


def _spin(p: Mapping[str, Any], d: float) -> Step:
    n, length, b = p["strokes"], p["length"], p["buttons"]
    ang = math.radians(p["angle"])
    ux, uy = math.cos(ang), -math.sin(ang)
    per = d / n
    push = 0.6 * per  # drag phase of each stroke; the rest returns with the button up

    def sample(t: float) -> Local:
        k = min(n - 1, int(t // per))
        s = t - k * per
        if t >= d:
            return Local()
        if s < push:
            e = _ease("smooth", s / push)
            return Local(ux * length * e, uy * length * e, buttons=b, drag=bool(b))
        e = 1.0 - _ease("smooth", (s - push) / (per - push))
        return Local(ux * length * e, uy * length * e)

    edges = tuple(sorted({k * per for k in range(1, n)} | {k * per + push for k in range(n)}))
    return Step("spin", d, p, sample, edges)


def _click(p: Mapping[str, Any], d: float) -> Step:
    n, hold, interval, b = p["count"], p["hold"], p["interval"], p["buttons"]

    def sample(t: float) -> Local:
        k = int(t // interval)
        pressed = k < n and (t - k * interval) < hold
        return Local(buttons=b if pressed else 0)

    edges = tuple(
        sorted({k * interval for k in range(1, n)} | {k * interval + hold for k in range(n)})
    )
    return Step("click", d, p, sample, edges)


def _wheel(p: Mapping[str, Any], d: float) -> Step:
    v, h = p["clicks"], p["hclicks"]

    def pos(t: float) -> Pos:
        # Rounding the ramp places each notch in the middle of its share of the time.
        u = min(1.0, t / d)
        return 0.0, 0.0, v * u, h * u

    return _moving("wheel", d, p, pos, 0)


def _push(p: Mapping[str, Any], d: float) -> Step:
    target = tuple(float(p[a]) for a in AXES)
    ramp = min(p["ramp"], d / 2.0)

    def sample(t: float) -> Local:
        if ramp <= 0:
            f = 1.0 if t < d else 0.0
        elif t < ramp:
            f = _ease("smooth", t / ramp)
        elif t > d - ramp:
            f = _ease("smooth", (d - t) / ramp)
        else:
            f = 1.0
        tx, ty, tz, rx, ry, rz = (v * f for v in target)
        return Local(axes=(tx, ty, tz, rx, ry, rz))

    return Step("push", d, p, sample)


def _fault(p: Mapping[str, Any], d: float, *, typ: Mode) -> Step:
    return Step(typ, d, p, lambda t: Local(mode=typ))


# Per type: defaults (None = required), and the builder.
_NUM = (int, float)
_SPECS: dict[str, tuple[dict[str, Any], Callable[[Mapping[str, Any], float], Step]]] = {
    "pause": ({"duration": 0.5, "button": "none"}, _pause),
    "move": (
        {"dx": 0.0, "dy": 0.0, "duration": 0.5, "easing": "smooth"},
        lambda p, d: _move(p, d, typ="move"),
    ),
    "drag": (
        {"dx": 0.0, "dy": 0.0, "duration": 1.0, "easing": "smooth", "button": "left"},
        lambda p, d: _move(p, d, typ="drag"),
    ),
    "circle": (
        {
            "radius": 100.0,
            "turns": 1.0,
            "duration": 2.0,
            "direction": "ccw",
            "start_angle": 0.0,
            "easing": "linear",
            "button": "left",
        },
        _circle,
    ),
    "figure8": (
        {"size": 100.0, "loops": 1, "duration": 3.0, "easing": "linear", "button": "left"},
        _figure8,
    ),
    "spin": (
        {"strokes": 3, "length": 200.0, "angle": 0.0, "duration": 2.0, "button": "left"},
        _spin,
    ),
    "click": ({"button": "left", "count": 1, "hold": 0.08, "interval": 0.25}, _click),
    "wheel": ({"clicks": 3, "hclicks": 0, "duration": None}, _wheel),
    "push": ({**dict.fromkeys(AXES, 0.0), "duration": 1.0, "ramp": 0.2}, _push),
    "unplug": ({"duration": 0.3}, lambda p, d: _fault(p, d, typ="unplug")),
    "stall": ({"duration": 0.2}, lambda p, d: _fault(p, d, typ="stall")),
    "garbage": ({"duration": 0.05}, lambda p, d: _fault(p, d, typ="garbage")),
    "extreme": ({"duration": 0.05}, lambda p, d: _fault(p, d, typ="extreme")),
}
STEP_TYPES: tuple[str, ...] = tuple(_SPECS)

_TOP_KEYS = ("name", "kind", "loop", "rate", "faults", "step")
FAULT_KEYS = ("unplug_every_ms", "unplug_ms", "stall_every_ms", "stall_ms", "garbage", "extreme")


@dataclass(frozen=True, slots=True)
class Faults:
    """Faults laid over any script: periodic windows and per-reading probabilities."""

    unplug_every_ms: float = 0.0  # an unplug starts every N ms (0 = never) ...
    unplug_ms: float = 300.0  # ... and lasts this long
    stall_every_ms: float = 0.0  # the device stops reporting every N ms ...
    stall_ms: float = 200.0  # ... for this long; motion meanwhile arrives afterwards
    garbage: float = 0.0  # probability that a reading is replaced by random values
    extreme: float = 0.0  # probability that a reading carries the extreme legal values

    def merged(self, **overrides: float) -> Faults:
        vals = {k: getattr(self, k) for k in FAULT_KEYS}
        vals.update(overrides)
        return Faults(**vals)


def faults_from_mapping(m: Mapping[str, Any], where: str) -> Faults:
    unknown = sorted(set(m) - set(FAULT_KEYS))
    if unknown:
        raise ConfigError(
            f"{where}: unknown fault key(s) {', '.join(unknown)}; known: {', '.join(FAULT_KEYS)}"
        )
    vals: dict[str, float] = {}
    for k, v in m.items():
        if isinstance(v, bool) or not isinstance(v, _NUM) or v < 0:
            raise ConfigError(f"{where}: {k} = {v!r} must be a non-negative number")
        if k in ("garbage", "extreme") and v > 1:
            raise ConfigError(f"{where}: {k} = {v!r} is a probability (0..1)")
        if k in ("unplug_ms", "stall_ms") and v <= 0:
            raise ConfigError(f"{where}: {k} must be > 0")
        vals[k] = float(v)
    return Faults().merged(**vals)


@dataclass(frozen=True)
class Script:
    """A compiled gesture: steps laid end to end on one timeline."""

    name: str
    steps: tuple[Step, ...]
    kind: Kind = "relative"
    loop: bool = True
    rate: float | None = None
    faults: Faults = field(default_factory=Faults)
    source: str = ""
    _starts: tuple[int, ...] = field(init=False, repr=False)
    _origins: tuple[Local, ...] = field(init=False, repr=False)
    _edges: tuple[int, ...] = field(init=False, repr=False)
    total_ns: int = field(init=False)

    def __post_init__(self) -> None:
        if not self.steps:
            raise ConfigError(f"{self.source or self.name}: a script needs at least one step")
        starts: list[int] = []
        origins: list[Local] = []
        t = 0
        x = y = w = h = 0.0
        for s in self.steps:
            starts.append(t)
            origins.append(Local(x, y, w, h))
            end = s.sample(s.duration)
            x, y, w, h = x + end.x, y + end.y, w + end.wheel, h + end.hwheel
            t += max(1, round(s.duration * NS))
        object.__setattr__(self, "_starts", tuple(starts))
        object.__setattr__(self, "_origins", (*origins, Local(x, y, w, h)))
        object.__setattr__(self, "total_ns", t)
        cands: set[int] = set(starts)
        for st, s in zip(starts, self.steps, strict=True):
            cands.update(st + round(e * NS) for e in s.edges)
        # A step's own edges are local times in float seconds, so the change its sample
        # makes can fall a nanosecond either side of the candidate (the demo's spin, 6.8 s
        # in): the edge is where the change is, or a release would wait for the next tick.
        found = {
            e
            for c in cands
            for e in range(max(0, c - _EDGE_SLOP), min(t, c + _EDGE_SLOP + 1))
            if self._changes_at(e)
        }
        object.__setattr__(self, "_edges", tuple(sorted(found)))

    # -- evaluation --------------------------------------------------------

    def _index(self, t: int) -> int:
        """The step playing at a time inside [0, total)."""
        starts = self._starts
        lo, hi = 0, len(starts) - 1
        while lo < hi:  # last start <= t
            mid = (lo + hi + 1) // 2
            if starts[mid] <= t:
                lo = mid
            else:
                hi = mid - 1
        return lo

    def _local(self, t: int) -> tuple[int, Local]:
        """(index, state) for a time inside [0, total)."""
        i = self._index(t)
        return i, self.steps[i].sample((t - self._starts[i]) / NS)

    def _state(self, t: int) -> tuple[float, float, float, float, Local]:
        i, loc = self._local(t)
        o = self._origins[i]
        return o.x + loc.x, o.y + loc.y, o.wheel + loc.wheel, o.hwheel + loc.hwheel, loc

    def _changes_at(self, t: int) -> bool:
        if t == 0:
            if not self.loop:
                return False
            before = self._state(self.total_ns - 1)[4]
        else:
            before = self._state(t - 1)[4]
        after = self._state(t)[4]
        return (before.buttons, before.mode) != (after.buttons, after.mode)

    def frame(self, t_ns: int, *, accumulate: bool = True) -> Frame:
        """The hand at program time `t_ns` (>= 0). Looping scripts repeat; each lap's
        motion adds to the last (`accumulate`), as a hand that keeps moving would."""
        total = self.total_ns
        laps = 0
        if t_ns >= total:
            if not self.loop:
                # Finished: the hand rests where it ended, buttons up.
                end = self._origins[-1]
                return Frame(end.x, end.y, 0, end.wheel, end.hwheel)
            laps, t_ns = divmod(t_ns, total)
        x, y, w, h, loc = self._state(t_ns)
        if laps and accumulate:
            e = self._origins[-1]
            x, y, w, h = x + laps * e.x, y + laps * e.y, w + laps * e.wheel, h + laps * e.hwheel
        return Frame(x, y, loc.buttons, w, h, loc.axes, loc.drag, loc.mode)

    def positions(self, t_ns: int, period_ns: int, n: int, buttons: int) -> list[Pos]:
        """`frame(t)`'s (x, y, wheel, hwheel) for t = t_ns, t_ns + period_ns, ... (up to n
        times, t_ns >= 0, laps accumulating) while the hand is in steps that hold `buttons`
        throughout: the simulated device's plain motion, sampled without a binary search
        or a Frame each (this runs 8000 times a second). It stops short at the first
        time in any other step (a click, a spin's strokes, a push, a fault, other
        buttons), whose buttons are for `frame` to say. The sums are `frame`'s, so the
        values are too, to the bit. A script that does not loop must not be asked past
        its end."""
        total, starts, steps, origins = self.total_ns, self._starts, self.steps, self._origins
        last = len(steps) - 1
        end = origins[-1]
        ex, ey, ew, eh = end.x, end.y, end.wheel, end.hwheel
        laps, t = divmod(t_ns, total)
        nxt = 0  # where the step being sampled ends (none yet: t >= 0 finds the first)
        out: list[Pos] = []
        for _ in range(n):
            if t >= nxt:  # into the next step, or the next lap: once a step, not a sample
                if t >= total:
                    laps, t = laps + t // total, t % total
                i = self._index(t)
                s = steps[i]
                if s.pos is None or s.held != buttons:
                    break
                pos = s.pos
                nxt = starts[i + 1] if i < last else total
                o, st = origins[i], starts[i]
                ox, oy, ow, oh = o.x, o.y, o.wheel, o.hwheel
            x, y, w, h = pos((t - st) / NS)
            x, y, w, h = ox + x, oy + y, ow + w, oh + h
            if laps:
                x, y, w, h = x + laps * ex, y + laps * ey, w + laps * ew, h + laps * eh
            out.append((x, y, w, h))
            t += period_ns
        return out

    def next_edge(self, after_ns: int) -> int | None:
        """The first time > `after_ns` where the buttons or the fault mode change."""
        edges = self._edges
        if not edges:
            return None
        total = self.total_ns
        if after_ns < 0:
            laps, local = 0, -1
        else:
            laps, local = divmod(after_ns, total)
            if not self.loop and laps:
                return None
        lo, hi = 0, len(edges)
        while lo < hi:
            mid = (lo + hi) // 2
            if edges[mid] <= local:
                lo = mid + 1
            else:
                hi = mid
        if lo < len(edges):
            return laps * total + edges[lo]
        if not self.loop:
            return None
        return (laps + 1) * total + edges[0]


# -- parsing -------------------------------------------------------------------


def _buttons(p: dict[str, Any], where: str) -> int:
    if "buttons" in p:
        v = p.pop("buttons")
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 255:
            raise ConfigError(f"{where}: buttons = {v!r} must be a bitmask 0..255 (bit 0 = left)")
        p.pop("button", None)
        return v
    name = p.pop("button", "none")
    if not isinstance(name, str) or name.lower() not in BUTTONS:
        raise ConfigError(f"{where}: button = {name!r}; use one of {', '.join(BUTTONS)}")
    return BUTTONS[name.lower()]


def build_step(raw: Mapping[str, Any], where: str) -> Step:
    """Validate one step table and build it. Errors name `where` and the key."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: a step must be a table")
    typ = raw.get("type")
    if typ not in _SPECS:
        raise ConfigError(f"{where}: type = {typ!r}; use one of {', '.join(STEP_TYPES)}")
    defaults, builder = _SPECS[typ]
    known = {"type", "ms", *defaults}
    if "button" in defaults:
        known.add("buttons")
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ConfigError(
            f"{where} ({typ}): unknown key(s) {', '.join(unknown)}; "
            f"known: {', '.join(sorted(known - {'type'}))}"
        )
    p: dict[str, Any] = {**defaults, **{k: v for k, v in raw.items() if k != "type"}}
    if "ms" in p:
        if "duration" in raw:
            raise ConfigError(f"{where} ({typ}): give duration (s) or ms, not both")
        p["duration"] = _number(p.pop("ms"), where, "ms") / 1000.0
    if "button" in defaults:
        p["buttons"] = _buttons(p, where)
    else:
        p["buttons"] = 0
    for k in ("easing", "direction"):
        if k in p:
            allowed = ("smooth", "linear") if k == "easing" else ("ccw", "cw")
            if p[k] not in allowed:
                raise ConfigError(f"{where} ({typ}): {k} = {p[k]!r}; use {' or '.join(allowed)}")
    for k, v in list(p.items()):
        if k in ("easing", "direction", "buttons", "duration"):
            continue
        p[k] = _number(v, where, k)
    for k in ("count", "strokes", "loops"):
        if k in p:
            if p[k] != int(p[k]) or p[k] < 1:
                raise ConfigError(f"{where} ({typ}): {k} = {p[k]!r} must be a whole number >= 1")
            p[k] = int(p[k])
    for k in ("radius", "size", "length", "turns", "hold", "interval"):
        if k in p and p[k] <= 0:
            raise ConfigError(f"{where} ({typ}): {k} must be > 0")
    if typ == "click":
        if p["hold"] >= p["interval"]:
            raise ConfigError(f"{where} (click): hold must be shorter than interval")
        if "duration" in raw or "ms" in raw:
            raise ConfigError(f"{where} (click): the duration is count x interval; give those")
        p["duration"] = p["count"] * p["interval"]
    if typ == "wheel" and p["duration"] is None:
        p["duration"] = 0.12 * max(1.0, abs(p["clicks"]), abs(p["hclicks"]))
    d = _number(p["duration"], where, "duration")
    if d <= 0 or d > 3600:
        raise ConfigError(f"{where} ({typ}): duration = {d!r} must be in (0, 3600] seconds")
    p["duration"] = d
    return builder(p, d)


def _number(v: Any, where: str, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, _NUM) or not math.isfinite(v):
        raise ConfigError(f"{where}: {key} = {v!r} must be a number")
    return float(v)


def script_from_mapping(doc: Mapping[str, Any], source: str, default_name: str = "") -> Script:
    """Validate a parsed TOML document into a `Script`."""
    unknown = sorted(set(doc) - set(_TOP_KEYS))
    if unknown:
        raise ConfigError(
            f"{source}: unknown key(s) {', '.join(unknown)}; known: {', '.join(_TOP_KEYS)}"
        )
    name = doc.get("name", default_name or Path(source).stem)
    if not isinstance(name, str):
        raise ConfigError(f"{source}: name must be a string")
    kind = doc.get("kind", "relative")
    if kind not in KINDS:
        raise ConfigError(f"{source}: kind = {kind!r}; use one of {', '.join(KINDS)}")
    loop = doc.get("loop", True)
    if not isinstance(loop, bool):
        raise ConfigError(f"{source}: loop must be true or false")
    rate = doc.get("rate")
    if rate is not None:
        rate = _number(rate, source, "rate")
        if not 1 <= rate <= 8000:
            raise ConfigError(f"{source}: rate = {rate:g} must be within 1..8000 Hz")
    faults_raw = doc.get("faults", {})
    if not isinstance(faults_raw, Mapping):
        raise ConfigError(f"{source}: [faults] must be a table")
    faults = faults_from_mapping(faults_raw, f"{source} [faults]")
    steps_raw = doc.get("step")
    if not isinstance(steps_raw, list) or not steps_raw:
        raise ConfigError(f'{source}: no steps; add [[step]] tables (type = "circle", ...)')
    steps = tuple(build_step(s, f"{source}: step {i}") for i, s in enumerate(steps_raw, 1))
    return Script(name, steps, kind, loop, rate, faults, source)


def parse_script(text: str, source: str = "<script>") -> Script:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{source}: not valid TOML: {e}") from None
    return script_from_mapping(doc, source)


def load_script(path: str | Path) -> Script:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: gesture script not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: cannot read gesture script: {e}") from None
    return parse_script(text, str(p))


# -- built-in gestures ---------------------------------------------------------

BUILTIN_TOML: dict[str, str] = {
    "circle": """
name = "circle"
[[step]]
type = "circle"
radius = 120
duration = 2.0
button = "left"
[[step]]
type = "pause"
duration = 0.5
""",
    "figure8": """
name = "figure8"
[[step]]
type = "figure8"
size = 140
duration = 3.0
button = "left"
[[step]]
type = "pause"
duration = 0.5
""",
    "spin": """
name = "spin"
[[step]]
type = "spin"
strokes = 4
length = 220
duration = 2.4
button = "left"
[[step]]
type = "pause"
duration = 0.4
""",
    "drag": """
name = "drag"
# A square of four drags: press, move, release, each way; the arcball ends where it began.
[[step]]
type = "drag"
dx = 200
duration = 0.8
[[step]]
type = "pause"
duration = 0.2
[[step]]
type = "drag"
dy = 200
duration = 0.8
[[step]]
type = "pause"
duration = 0.2
[[step]]
type = "drag"
dx = -200
duration = 0.8
[[step]]
type = "pause"
duration = 0.2
[[step]]
type = "drag"
dy = -200
duration = 0.8
[[step]]
type = "pause"
duration = 0.5
""",
    "sixdof": """
name = "sixdof"
kind = "multiaxis"
rate = 60
[[step]]
type = "push"
rz = 300
duration = 1.5
[[step]]
type = "pause"
duration = 0.3
[[step]]
type = "push"
rx = 250
ry = -150
duration = 1.5
[[step]]
type = "pause"
duration = 0.3
[[step]]
type = "push"
tx = 200
tz = -250
duration = 1.2
[[step]]
type = "click"
button = "left"
[[step]]
type = "pause"
duration = 0.5
""",
    "tablet": """
name = "tablet"
kind = "absolute"
# Pen strokes: the left button is the pen tip (touching), released between strokes.
[[step]]
type = "circle"
radius = 150
duration = 2.0
button = "left"
[[step]]
type = "move"
dx = -150
dy = 100
duration = 0.5
[[step]]
type = "figure8"
size = 120
duration = 3.0
button = "left"
[[step]]
type = "move"
dx = 150
dy = -100
duration = 0.5
[[step]]
type = "pause"
duration = 0.5
""",
    "demo": """
name = "demo"
# A pleasant looping mix: what trackballd shows when no device is configured.
[[step]]
type = "circle"
radius = 110
duration = 2.5
[[step]]
type = "pause"
duration = 0.4
[[step]]
type = "figure8"
size = 120
duration = 3.5
[[step]]
type = "pause"
duration = 0.4
[[step]]
type = "spin"
strokes = 3
length = 180
angle = 90
duration = 2.1
[[step]]
type = "wheel"
clicks = 4
duration = 0.6
[[step]]
type = "drag"
dx = 160
dy = 60
duration = 1.0
[[step]]
type = "drag"
dx = -160
dy = -60
duration = 1.0
[[step]]
type = "wheel"
clicks = -4
duration = 0.6
[[step]]
type = "click"
button = "right"
[[step]]
type = "pause"
duration = 0.8
""",
}

BUILTINS: tuple[str, ...] = (*BUILTIN_TOML, "random")


def random_script(seed: int, steps: int = 10) -> Script:
    """A seeded jumble of strokes, circles, clicks and wheel turns (`sim://random`)."""
    rng = random.Random(seed)
    raw: list[dict[str, Any]] = []
    for _ in range(steps):
        pick = rng.choice(("drag", "drag", "circle", "figure8", "wheel", "click", "pause", "move"))
        if pick in ("drag", "move"):
            a = rng.uniform(0, 2 * math.pi)
            length = rng.uniform(40, 240)
            raw.append(
                {
                    "type": pick,
                    "dx": round(length * math.cos(a), 1),
                    "dy": round(length * math.sin(a), 1),
                    "duration": round(rng.uniform(0.3, 1.2), 3),
                }
            )
        elif pick == "circle":
            raw.append(
                {
                    "type": "circle",
                    "radius": round(rng.uniform(40, 160), 1),
                    "duration": round(rng.uniform(1.0, 3.0), 3),
                    "direction": rng.choice(("ccw", "cw")),
                    "start_angle": round(rng.uniform(0, 360), 1),
                }
            )
        elif pick == "figure8":
            raw.append(
                {
                    "type": "figure8",
                    "size": round(rng.uniform(50, 150), 1),
                    "duration": round(rng.uniform(2.0, 4.0), 3),
                }
            )
        elif pick == "wheel":
            raw.append({"type": "wheel", "clicks": rng.choice((-3, -2, -1, 1, 2, 3))})
        elif pick == "click":
            raw.append({"type": "click", "button": rng.choice(("left", "right", "middle"))})
        else:
            raw.append({"type": "pause", "duration": round(rng.uniform(0.1, 0.6), 3)})
    return script_from_mapping(
        {"name": f"random-{seed}", "step": raw}, f"builtin:random?seed={seed}"
    )


def builtin(name: str, *, seed: int = 0) -> Script:
    """A named built-in gesture (`sim://NAME`)."""
    if name == "random":
        return random_script(seed)
    text = BUILTIN_TOML.get(name)
    if text is None:
        raise ConfigError(
            f"no built-in gesture {name!r}; use one of {', '.join(BUILTINS)} or script/PATH.toml"
        )
    return parse_script(text, f"builtin:{name}")


def describe_steps(steps: Sequence[Step]) -> str:
    return ", ".join(s.type for s in steps)
