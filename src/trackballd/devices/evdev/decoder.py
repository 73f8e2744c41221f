"""evdev events -> `Reading`s (sans-I/O): `(type, code, value, t_ns)` in, readings out at each
SYN_REPORT, for the kind of pointer the device's `Capabilities` describe.

What a frame (the events up to a SYN_REPORT) gives:

* relative (mice, trackballs): one `RelativeMotion` with the frame's REL_X / REL_Y, the wheels
  and the buttons, when anything moved or a button changed. A device with REL_WHEEL_HI_RES
  (or REL_HWHEEL_HI_RES) is read from the hi-res axis only, 120 units to a notch, the
  remainder carried to the next frame; its legacy REL_WHEEL events (the kernel sends both)
  are ignored, so nothing is counted twice. `wheel` stays in notches, as hidraw gives it.
* absolute (tablets, touchpads, touch screens): an `AbsolutePosition` from ABS_X / ABS_Y with
  the axes' absinfo ranges, ABS_PRESSURE normalised to 0..1 over its range, `touching` from
  BTN_TOUCH, when an axis or a key changed. A device with BTN_TOOL_* codes is in range while a
  tool is down; when the tool leaves, one last reading (touching False) is sent, then nothing
  until it is back (the hidraw decoder's In Range rule). A wheel gives an extra
  `RelativeMotion`.
* multiaxis (3D mice): a `MultiAxis` from X, Y, Z, RX, RY, RZ: ABS axes keep their last value
  (raw, as hidraw gives them; spacenavd maps them to -500..500 by the absinfo range), REL axes
  count only in their own frame (the kernel drops zero REL events, so an absent axis is 0).

* multitouch (a device with ABS_MT_POSITION_X/Y: touchpads, touch screens): a `Contacts`
  (every finger down, in slot order, x/y in the ABS_MT_POSITION ranges, ABS_MT_PRESSURE
  normalised to 0..1, the buttons) at each frame that changed a contact or a button,
  *instead of* the single-touch `AbsolutePosition` the kernel also sends (ABS_X/ABS_Y of the
  first finger), so a touchpad does not drive the pipeline twice. A wheel still gives a
  `RelativeMotion`. `single_touch=True` (the URL's `?multitouch=0`) keeps the old reading:
  the `AbsolutePosition` only, for a profile that wants a touchpad as a plain absolute
  pointer. Pens and tablets (no ABS_MT axes) are `AbsolutePosition` as above.

  - Protocol B (ABS_MT_SLOT): ABS_MT_SLOT selects a slot, ABS_MT_TRACKING_ID -1 empties it,
    a new id occupies it; the other axes change the selected slot's values. A contact's
    `slot` is the kernel's, its `tracking_id` the kernel's (stable while the finger stays
    down, new for every touch).
  - Protocol A (no slots: old drivers such as bcm5974 before 3.x, some touch screens): each
    frame lists every contact, the events of one ending in SYN_MT_REPORT. A contact with
    ABS_MT_TRACKING_ID keeps it (and the slot its id had); without one, contacts are matched
    to the previous frame's nearest contact (greedy, by squared distance; a new contact gets
    a new id and the lowest free slot), as the kernel's input_mt_assign_slots does for
    in-kernel protocol-A drivers. The ids of one frame are distinct: a named id the frame
    already has (two contacts named alike, or one named as we numbered another) is
    replaced by a new one. The limit: two fingers that cross between two frames can
    swap ids, and a finger lifted while another lands nearby in the same frame continues
    its id; a gesture mapper sees a jump there, not a new touch.

Buttons: `caps.button_bit` (BTN_LEFT bit 0, BTN_RIGHT bit 1, BTN_MIDDLE bit 2, ...; a 3D
mouse's BTN_0 bit 0), as state: a frame without key events keeps them.

SYN_DROPPED (the client's buffer overflowed; Documentation/input/event-codes.rst): every event
up to and including the next SYN_REPORT is dropped, then the decoder takes the keys and axis
values from `state()` (EVIOCGKEY / EVIOCGABS on a live device) as libevdev does, and sends a
reading if that changed what the last one said (a button released during the gap is not left
held). Relative motion lost in the gap is lost. `dropped` counts the SYN_DROPPEDs, `resyncs`
the state reads. Without a `state` (a recording) the state stays as it was. Multitouch: in
protocol B the slots are re-read too (EVIOCGMTSLOTS, `KernelState.slots`); without them (a
recording, or a kernel that refuses the ioctl) every contact is dropped (one `Contacts`
says so) and a slot comes back when it next reports: with its old tracking id if it only
moves (the finger stayed down through the gap), with the new one if it reports an id. In
protocol A the next frame lists every contact anyway: the frame cut by the drop is
discarded and the next one is complete.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable

from ..readings import AbsolutePosition, Contact, Contacts, MultiAxis, Reading, RelativeMotion
from . import codes as C
from .caps import (
    KIND_ABSOLUTE,
    KIND_MULTIAXIS,
    KIND_RELATIVE,
    SIX_AXES,
    TOOL_CODES,
    Capabilities,
    KernelState,
    button_bit,
)

log = logging.getLogger(__name__)

Event = tuple[int, int, int, int]
"""(type, code, value, t_ns)."""

_ABS_WATCHED = frozenset({C.ABS_X, C.ABS_Y, C.ABS_PRESSURE})
MT_AXES = (C.ABS_MT_TRACKING_ID, C.ABS_MT_POSITION_X, C.ABS_MT_POSITION_Y, C.ABS_MT_PRESSURE)
MAX_SLOTS = 64  # more than any device has; a bogus absinfo cannot make the decoder huge


def _notches(acc: int) -> tuple[int, int]:
    """Whole notches in `acc` hi-res units (toward zero) and the remainder carried."""
    n = abs(acc) // C.HIRES_PER_NOTCH
    n = n if acc >= 0 else -n
    return n, acc - n * C.HIRES_PER_NOTCH


class EvdevDecoder:
    """Decodes one evdev device's events (see the module docstring). One thread."""

    def __init__(
        self,
        caps: Capabilities,
        *,
        device_id: str = "",
        state: Callable[[], KernelState] | None = None,
        single_touch: bool = False,
    ) -> None:
        self.caps = caps
        self.kind = caps.kind
        self.device_id = device_id
        self._state_fn = state
        self.keys: set[int] = set()
        self.abs: dict[int, int] = {c: a.value for c, a in caps.absinfo.items()}
        self._multiaxis = self.kind == KIND_MULTIAXIS
        self._bits: dict[int, int | None] = {}
        rel = caps.codes.get(C.EV_REL, frozenset())
        self._hires_v = C.REL_WHEEL_HI_RES in rel
        self._hires_h = C.REL_HWHEEL_HI_RES in rel
        self._acc_v = 0
        self._acc_h = 0
        self._has_tools = any(k in TOOL_CODES for k in caps.key_codes())
        self._has_touch = caps.has(C.EV_KEY, C.BTN_TOUCH)
        ab = caps.codes.get(C.EV_ABS, frozenset())
        self._abs_axes = tuple(a in ab and a not in rel for a in SIX_AXES)
        self._x_range = self._range(C.ABS_X)
        self._y_range = self._range(C.ABS_Y)
        p = caps.absinfo.get(C.ABS_PRESSURE)
        self._p_range = (p.minimum, p.maximum) if p is not None else None
        # multitouch: "B" slots, "A" contact lists, "" none
        self.mt_protocol = caps.mt_protocol
        self.single_touch = single_touch
        self._mt_a = self.mt_protocol == "A"
        self._contacts_mode = bool(self.mt_protocol) and not single_touch
        self.yields_contacts = self._contacts_mode
        sl = caps.absinfo.get(C.ABS_MT_SLOT)
        mt_b = self.mt_protocol == "B" and sl is not None
        self._n_slots = min(MAX_SLOTS, max(1, sl.maximum + 1)) if mt_b and sl is not None else 0
        self._slot = sl.value if sl is not None else 0
        # protocol B: per MT axis, its value in each slot
        self._mt: dict[int, list[int]] = {
            a: [-1 if a == C.ABS_MT_TRACKING_ID else 0] * self._n_slots for a in MT_AXES
        }
        # a slot's tracking id from before a SYN_DROPPED that could not be resynced
        self._suspended = [-1] * self._n_slots
        self._mt_range = (self._range(C.ABS_MT_POSITION_X), self._range(C.ABS_MT_POSITION_Y))
        mp = caps.absinfo.get(C.ABS_MT_PRESSURE)
        self._mt_p_range = (mp.minimum, mp.maximum) if mp is not None else None
        self._mt_dirty = False
        # protocol A: the contact being collected, the frame's contacts, the last frame's
        self._a_cur: dict[int, int] = {}
        self._a_frame: list[dict[int, int]] = []
        self._a_prev: tuple[Contact, ...] = ()
        self._a_next_id = 0
        self._last_contacts: Contacts | None = None
        # the frame being collected
        self._rel = [0] * C.REL_CNT
        self._moved = False
        self._dirty = False
        self._keys_changed = False
        self._dropping = False
        # what the last reading said
        self._buttons = 0
        self._in_range = False
        self._touching = False
        self.dropped = 0
        self.resyncs = 0
        self.frames = 0

    def _range(self, code: int) -> tuple[int, int]:
        a = self.caps.absinfo.get(code)
        return (a.minimum, a.maximum) if a is not None else (0, 1)

    # -- state ---------------------------------------------------------------------
    def set_state(self, st: KernelState) -> None:
        """Take the kernel's state (at open) without sending anything."""
        self.keys = set(st.keys)
        self.abs.update(st.abs)
        self._buttons = self._button_mask()
        self._resync_slots(st)  # fingers already down at open

    def _bit(self, code: int) -> int | None:
        b = self._bits.get(code, -1)
        if b == -1:
            b = button_bit(code, multiaxis=self._multiaxis)
            self._bits[code] = b
        return b

    def _button_mask(self) -> int:
        mask = 0
        for k in self.keys:
            b = self._bit(k)
            if b is not None:
                mask |= 1 << b
        return mask

    # -- events --------------------------------------------------------------------
    def feed_many(self, events: Iterable[Event]) -> list[Reading]:
        out: list[Reading] = []
        for ev_type, code, value, t_ns in events:
            if ev_type == C.EV_SYN:
                out.extend(self.feed(ev_type, code, value, t_ns))
            else:
                self.feed(ev_type, code, value, t_ns)
        return out

    def feed(self, ev_type: int, code: int, value: int, t_ns: int) -> list[Reading]:
        """One event; the readings a SYN_REPORT completes (none for other events)."""
        if ev_type == C.EV_SYN:
            if code == C.SYN_REPORT:
                if self._dropping:
                    return self._resync(t_ns)
                return self._frame(t_ns)
            if code == C.SYN_DROPPED:
                if not self._dropping:
                    self.dropped += 1
                    log.info("%s: SYN_DROPPED: events lost; resyncing", self.device_id or "evdev")
                self._dropping = True
                self._clear()
            if code == C.SYN_MT_REPORT and self._mt_a and not self._dropping:
                self._a_end_contact()
            return []  # SYN_CONFIG
        if self._dropping:
            return []
        if ev_type == C.EV_REL:
            if 0 <= code < C.REL_CNT and value:
                self._rel[code] += value
                self._moved = True
        elif ev_type == C.EV_KEY:
            down = value != 0  # 2 is autorepeat: still down
            if (code in self.keys) != down:
                if down:
                    self.keys.add(code)
                else:
                    self.keys.discard(code)
                self._keys_changed = True
        elif ev_type == C.EV_ABS and self._n_slots and (code == C.ABS_MT_SLOT or code in self._mt):
            self._slot_event(code, value)
        elif ev_type == C.EV_ABS and self._mt_a and C.ABS_MT_FIRST <= code <= C.ABS_MT_LAST:
            self._a_cur[code] = value
        elif ev_type == C.EV_ABS and self.abs.get(code) != value:
            self.abs[code] = value
            if code in _ABS_WATCHED or (self._multiaxis and code in SIX_AXES):
                self._dirty = True
        return []

    def _slot_event(self, code: int, value: int) -> None:
        if code == C.ABS_MT_SLOT:
            self._slot = value
            return
        s = self._slot
        if not 0 <= s < self._n_slots:
            return  # a slot beyond the absinfo range: the kernel never sends one
        tids = self._mt[C.ABS_MT_TRACKING_ID]
        if code == C.ABS_MT_TRACKING_ID:
            self._suspended[s] = -1
        elif tids[s] < 0 and self._suspended[s] >= 0:
            # a finger that stayed down through an unresynced SYN_DROPPED moves again
            tids[s], self._suspended[s] = self._suspended[s], -1
            self._mt_dirty = True
        if self._mt[code][s] != value:
            self._mt[code][s] = value
            self._mt_dirty = True

    # -- protocol A ----------------------------------------------------------------
    def _a_end_contact(self) -> None:
        cur, self._a_cur = self._a_cur, {}
        if C.ABS_MT_POSITION_X in cur or C.ABS_MT_POSITION_Y in cur:
            self._a_frame.append(cur)
        # an empty SYN_MT_REPORT is how a driver says "no contacts"

    def _a_end_frame(self) -> None:
        """The frame's contact list -> contacts with slots and ids (see the module docstring)."""
        self._a_end_contact()
        frame, self._a_frame = self._a_frame, []
        prev = self._a_prev
        lo, hi = self._mt_p_range or (0, 0)
        pts = []
        for ev in frame[:MAX_SLOTS]:
            pv = ev.get(C.ABS_MT_PRESSURE, lo)
            p = min(1.0, max(0.0, (pv - lo) / (hi - lo))) if hi > lo else 0.0
            pts.append(
                (ev.get(C.ABS_MT_POSITION_X, 0), ev.get(C.ABS_MT_POSITION_Y, 0), p,
                 ev.get(C.ABS_MT_TRACKING_ID, -1))
            )  # fmt: skip
        assigned: list[tuple[int, int] | None] = [None] * len(pts)  # (slot, id)
        free = list(prev)
        # contacts that name their id keep the slot that id had
        for i, (_x, _y, _p, tid) in enumerate(pts):
            if tid >= 0:
                old = next((c for c in free if c.tracking_id == tid), None)
                if old is not None:
                    free.remove(old)
                    assigned[i] = (old.slot, tid)
        # the others: the nearest previous contact first (greedy over all pairs)
        pairs = sorted(
            ((pts[i][0] - c.x) ** 2 + (pts[i][1] - c.y) ** 2, i, k)
            for i in range(len(pts))
            if assigned[i] is None and pts[i][3] < 0
            for k, c in enumerate(free)
        )
        used: set[int] = set()
        for _d, i, k in pairs:
            if assigned[i] is None and k not in used:
                used.add(k)
                assigned[i] = (free[k].slot, free[k].tracking_id)
        taken = {a[0] for a in assigned if a is not None}
        ids = {a[1] for a in assigned if a is not None}
        out = []
        for i, (x, y, p, tid) in enumerate(pts):
            a = assigned[i]
            if a is None:
                slot = next(n for n in range(MAX_SLOTS + 1) if n not in taken)
                taken.add(slot)
                # An id the frame already has (a driver naming two contacts alike, or
                # naming one as we numbered another) would merge two fingers downstream.
                while tid < 0 or tid in ids:
                    tid, self._a_next_id = self._a_next_id, (self._a_next_id + 1) & 0x7FFFFFFF
                ids.add(tid)
                a = (slot, tid)
            out.append(Contact(a[0], a[1], x, y, p))
        cur = tuple(sorted(out, key=lambda c: c.slot))
        if cur != prev:
            self._mt_dirty = True
        self._a_prev = cur

    def _clear(self) -> None:
        self._rel = [0] * C.REL_CNT
        self._moved = self._dirty = self._keys_changed = self._mt_dirty = False
        self._a_cur, self._a_frame = {}, []

    def _resync(self, t_ns: int) -> list[Reading]:
        """The SYN_REPORT that ends a dropped stretch: take the kernel's state."""
        self._dropping = False
        self._clear()
        if self._state_fn is None:
            if self._suspend_slots():
                self._mt_dirty = True
                return self._frame(t_ns, mt_frame=False)
            return []
        st = self._state_fn()
        self.resyncs += 1
        keys = set(st.keys)
        changed_keys = keys != self.keys
        changed_abs = any(
            self.abs.get(c) != v
            for c, v in st.abs.items()
            if c in _ABS_WATCHED or (self._multiaxis and c in SIX_AXES)
        )
        self.keys = keys
        self.abs.update(st.abs)
        changed_mt = self._resync_slots(st)
        self._keys_changed = changed_keys
        self._dirty = changed_abs
        self._mt_dirty = changed_mt
        if not (changed_keys or changed_abs or changed_mt):
            return []
        return self._frame(t_ns, mt_frame=False)

    def _suspend_slots(self) -> bool:
        """No slot state to resync from: drop every contact until its slot reports again."""
        tids = self._mt.get(C.ABS_MT_TRACKING_ID, [])
        changed = False
        for s in range(self._n_slots):
            if tids[s] >= 0:
                self._suspended[s], tids[s] = tids[s], -1
                changed = True
        return changed

    def _resync_slots(self, st: KernelState) -> bool:
        if not self._n_slots:
            return False
        self._slot = st.abs.get(C.ABS_MT_SLOT, self._slot)
        if C.ABS_MT_TRACKING_ID not in st.slots:
            return self._suspend_slots()
        self._suspended = [-1] * self._n_slots
        changed = False
        for a, values in st.slots.items():
            cur = self._mt.get(a)
            if cur is None:
                continue
            new = list(values[: self._n_slots]) + cur[len(values) :]
            if new != cur:
                self._mt[a] = new
                changed = True
        return changed

    # -- frames --------------------------------------------------------------------
    def _wheels(self) -> tuple[int, int]:
        r = self._rel
        if self._hires_v or r[C.REL_WHEEL_HI_RES]:
            self._hires_v = True  # seen without the capability bits (a bare event stream)
            wheel, self._acc_v = _notches(self._acc_v + r[C.REL_WHEEL_HI_RES])
        else:
            wheel = r[C.REL_WHEEL]
        if self._hires_h or r[C.REL_HWHEEL_HI_RES]:
            self._hires_h = True
            hwheel, self._acc_h = _notches(self._acc_h + r[C.REL_HWHEEL_HI_RES])
        else:
            hwheel = r[C.REL_HWHEEL]
        return wheel, hwheel

    def _frame(self, t_ns: int, *, mt_frame: bool = True) -> list[Reading]:
        self.frames += 1
        if self._mt_a and mt_frame:  # (a resync's frame lists no contacts: not a lift)
            self._a_end_frame()
        if self._contacts_mode:
            return self._contacts_frame(t_ns)
        if not (self._moved or self._dirty or self._keys_changed):
            return []  # e.g. a frame of MSC_SCAN / MSC_TIMESTAMP or of MT axes only
        r = self._rel
        wheel, hwheel = self._wheels() if self._moved else (0, 0)
        buttons = self._button_mask() if self._keys_changed else self._buttons
        changed = buttons != self._buttons
        self._buttons = buttons
        out: list[Reading] = []
        did = self.device_id
        if self.kind == KIND_RELATIVE:
            dx, dy = r[C.REL_X], r[C.REL_Y]
            if dx or dy or wheel or hwheel or changed:
                out.append(RelativeMotion(dx, dy, wheel, hwheel, buttons, t_ns=t_ns, device_id=did))
        elif self.kind == KIND_ABSOLUTE:
            out.extend(self._absolute(buttons, t_ns))
            if wheel or hwheel:
                out.append(RelativeMotion(0, 0, wheel, hwheel, buttons, t_ns=t_ns, device_id=did))
        elif self.kind == KIND_MULTIAXIS:
            moved = self._dirty or any(r[a] for a in SIX_AXES)
            if moved or changed:
                tx, ty, tz, rx, ry, rz = (
                    self.abs.get(a, 0) if self._abs_axes[a] else r[a] for a in SIX_AXES
                )
                out.append(MultiAxis(tx, ty, tz, rx, ry, rz, buttons, t_ns=t_ns, device_id=did))
        self._clear()
        return out

    def _contacts_frame(self, t_ns: int) -> list[Reading]:
        out: list[Reading] = []
        buttons = self._button_mask() if self._keys_changed else self._buttons
        self._buttons = buttons
        if self._mt_dirty or self._keys_changed:
            c = self.contacts(t_ns)
            last = self._last_contacts
            if last is None or (last.contacts, last.buttons) != (c.contacts, c.buttons):
                out.append(c)
                self._last_contacts = c
        if self._moved:
            wheel, hwheel = self._wheels()
            if wheel or hwheel:
                did = self.device_id
                out.append(RelativeMotion(0, 0, wheel, hwheel, buttons, t_ns=t_ns, device_id=did))
        self._clear()
        return out

    def _absolute(self, buttons: int, t_ns: int) -> list[Reading]:
        pressure = 0.0
        if self._p_range is not None:
            lo, hi = self._p_range
            if hi > lo:
                pv = self.abs.get(C.ABS_PRESSURE, lo)
                pressure = min(1.0, max(0.0, (pv - lo) / (hi - lo)))
        if self._has_touch:
            touching = C.BTN_TOUCH in self.keys
        elif self._p_range is not None:
            touching = pressure > 0.0
        else:
            touching = False
        in_range = (not self._has_tools or any(k in TOOL_CODES for k in self.keys)) or touching
        send = in_range or self._in_range or self._touching
        self._in_range, self._touching = in_range, touching
        if not send:
            return []
        return [
            AbsolutePosition(
                self.abs.get(C.ABS_X, 0),
                self.abs.get(C.ABS_Y, 0),
                *self._x_range,
                *self._y_range,
                pressure,
                touching,
                buttons,
                t_ns=t_ns,
                device_id=self.device_id,
            )
        ]

    def contacts(self, t_ns: int = 0) -> Contacts:
        """The fingers down now (protocol B: the occupied slots; A: the last frame's)."""
        out: list[Contact] | tuple[Contact, ...]
        if self.mt_protocol == "A":
            out = self._a_prev
        else:
            tid = self._mt[C.ABS_MT_TRACKING_ID]
            xs, ys, ps = (self._mt[a] for a in MT_AXES[1:])
            lo, hi = self._mt_p_range or (0, 0)
            out = []
            for s in range(self._n_slots):
                if tid[s] < 0:
                    continue
                p = min(1.0, max(0.0, (ps[s] - lo) / (hi - lo))) if hi > lo else 0.0
                out.append(Contact(s, tid[s], xs[s], ys[s], p))
        (x0, x1), (y0, y1) = self._mt_range
        return Contacts(
            tuple(out),
            x0,
            x1,
            y0,
            y1,
            self._button_mask(),
            t_ns=t_ns,
            device_id=self.device_id,
        )

    @property
    def multiaxis_relative(self) -> bool:
        """True when a 3D mouse's axes are REL (their values sum when readings are merged)."""
        return self._multiaxis and not any(self._abs_axes)


__all__ = ["EvdevDecoder", "Event"]
