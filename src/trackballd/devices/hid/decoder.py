"""Raw HID input reports -> `Reading`s, generically, from the report descriptor (sans-I/O).

`HidDecoder(descriptor).feed(report_bytes, t_ns)` returns the readings one
report produces. What is decoded, per application collection of the
descriptor (the rules hid-input applies, reduced to a pointer):

* Generic Desktop Mouse / Pointer applications with X/Y: `RelativeMotion`
  (dx, dy, Wheel, Consumer AC Pan -> hwheel, Button page -> buttons) when X is
  flagged Relative, else `AbsolutePosition` (a wheel beside absolute X/Y comes
  out as an extra `RelativeMotion` when it moves).
* Digitizer applications (pen, touch screen, touch pad, ...): `AbsolutePosition`
  from X/Y (raw, with their logical ranges), Tip Switch -> touching, Tip
  Pressure -> pressure normalised to 0..1 over its logical range, In Range,
  Barrel Switch -> button bit 1, Secondary Barrel Switch -> bit 2, Button page
  (clickpads) -> buttons. When In Range drops with the tip up, one last reading
  (touching False) is sent, then nothing until the tool is back in range.
* Multi-touch digitizers (Windows Precision Touchpads, touch screens: a
  digitizer application with a Contact Identifier, a Contact Count or more than
  one contact in a report): `Contacts` instead, with every finger. The contact
  fields are grouped as hid-multitouch groups them: one group per collection
  inside the application (the Finger logical collections; any collection, named
  or not), and a new group where a usage repeats. A frame is what the Contact
  Count of its first report says: reports with Contact Count 0 that follow
  carry the frame's further contacts (hybrid mode: one or a few contacts per
  report), and only the first `count` groups of a report are read (the others
  are stale). A count-0 report with no frame open is a frame of no contacts (a
  button-only report; every finger up). A device without Contact Count sends a
  whole frame in each report. A contact is down while Tip Switch (else Touch,
  else In Range) is set and Confidence (if the device has it) is: a palm is not
  a contact, as in hid-multitouch. Each new Contact Identifier gets the lowest
  free slot and a new tracking id (0, 1, 2, ... as the kernel numbers them),
  kept while the contact stays down and dropped when a complete frame no
  longer lists it (a device without Contact Identifier: its place in the
  frame). Buttons (a clickpad's Button 1) are read from a frame's first report
  only, as hid-multitouch does for Win8 touchpads. x/y are raw, in the first
  contact's X/Y logical ranges, Tip Pressure normalised to 0..1. A `Contacts`
  is sent when a frame changes a contact or the buttons. A frame cut short (a
  new count before the expected contacts came) is dropped, counted in
  `incomplete_frames`.
* Multi-axis Controller applications (3D mice): `MultiAxis` from X, Y, Z, Rx,
  Ry, Rz. Devices that split the axes across reports (SpaceMouse: X,Y,Z in
  report 1, Rx,Ry,Rz in report 2, buttons in report 3) are merged: absolute
  axes keep their last value until the next report carrying them, relative
  axes count only in their own report. A `Profile` can declare the axes
  absolute (the SpaceNavigator flags them relative but sends displacement).

Button N of the Button page is bit N-1 (HID order: 1 left, 2 right, 3
middle). Buttons are state: a report without them keeps the last state.
Constant fields are ignored; a Null-state field whose value is out of its
logical range counts as absent (hid-input ignores those values too).

A pointer application whose input data lives only in vendor-defined pages
(the Wacom PenPartner's pen report, the Magic Trackpad 2's touch report), or
an application on a known vendor pointer page (`profiles.VENDOR_POINTER_PAGES`),
makes the device `unsupported`; its standard reports still decode.

Short reports are zero-padded to their declared size, as hid-core's
`hid_report_raw_event` does, unless `pad_short=False` (then `ReportError`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from ..readings import AbsolutePosition, Contact, Contacts, Motion, MultiAxis, RelativeMotion
from . import usages as U
from .descriptor import CollectionKind, Field, ReportDescriptor
from .profiles import Profile, is_vendor_pointer_application

KIND_RELATIVE = "relative"
KIND_ABSOLUTE = "absolute"
KIND_MULTIAXIS = "multiaxis"
KIND_UNSUPPORTED = "unsupported"
KIND_NONE = "none"

KIND_LABELS = {
    KIND_RELATIVE: "relative",
    KIND_ABSOLUTE: "absolute",
    KIND_MULTIAXIS: "6-DOF",
    KIND_UNSUPPORTED: "unsupported",
    KIND_NONE: "not a pointer",
}

# HID 1.11 Appendix B.2 boot mouse, plus the wheel byte most mice append; used
# when no descriptor can be read. Bytes after the wheel are ignored.
BOOT_MOUSE_DESCRIPTOR = bytes.fromhex(
    "05010902a1010901a100"  # Generic Desktop Mouse, Pointer
    "05091901290515002501950575018102"  # 5 buttons
    "950175038101"  # 3 bits padding
    "05010930093109381581257f750895038106"  # X, Y, Wheel: int8 relative
    "c0c0"
)

_PRIORITY = (KIND_MULTIAXIS, KIND_ABSOLUTE, KIND_RELATIVE)
MAX_CONTACTS = 64  # per frame: more than any device's Contact Count Maximum

HidReading = Motion | Contacts
"""What the decoder makes of reports."""
_set = object.__setattr__
A4_WHEEL_ORIENTATION = 0x000100B8  # hid-a4tech.c: Generic Desktop usage 0xB8


class _Src:
    """One value of one field: where it sits in the report's bits, read per report.

    The shift, mask, sign bit and null-state range are worked out once here, not on
    every report (this is the per-report path: an 8 kHz mouse reads it 8000 times a
    second)."""

    __slots__ = ("_hi", "_lo", "_mask", "_null", "_shift", "_sign", "field", "index")

    def __init__(self, field: Field, index: int) -> None:
        self.field = field
        self.index = index
        self._shift = field.bit_offset + index * field.size
        self._mask = (1 << field.size) - 1
        self._sign = 1 << (field.size - 1) if field.logical_min < 0 and field.size else 0
        self._null = field.has_null_state
        self._lo, self._hi = field.logical_min, field.logical_max

    def get(self, bits: int) -> int | None:
        v = (bits >> self._shift) & self._mask
        if v & self._sign:
            v -= self._mask + 1
        if self._null and not self._lo <= v <= self._hi:
            return None
        return v


@dataclass(slots=True)
class _Buttons:
    """Button-page and pen-switch sources of one application in one report."""

    bits: list[tuple[_Src, int]] = field(default_factory=list)  # variable: (src, bit)
    arrays: list[Field] = field(default_factory=list)  # array fields of button usages
    # (shift, width, first bit) when the variable buttons are one run of 1-bit values
    # for consecutive buttons (nearly every mouse): one shift and mask per report.
    _run: tuple[int, int, int] | None = None
    _planned: int = -1  # len(bits) when _run was worked out

    def __bool__(self) -> bool:
        return bool(self.bits or self.arrays)

    def _plan_run(self) -> tuple[int, int, int] | None:
        self._planned = len(self.bits)
        srcs = self.bits
        if not srcs or any(s.field.size != 1 or s._null for s, _ in srcs):
            return None
        shift0, bit0 = srcs[0][0]._shift, srcs[0][1]
        for k, (src, bit) in enumerate(srcs):
            if src._shift != shift0 + k or bit != bit0 + k:
                return None
        return (shift0, len(srcs), bit0)

    def get(self, bits: int) -> int:
        if self._planned != len(self.bits):
            self._run = self._plan_run()
        mask = 0
        run = self._run
        if run is not None:
            shift, width, bit0 = run
            mask = ((bits >> shift) & ((1 << width) - 1)) << bit0
        else:
            for src, bit in self.bits:
                v = src.get(bits)
                if v:
                    mask |= 1 << bit
        for f in self.arrays:
            for i in range(f.count):
                v = f.extract(bits, i)
                k = v - f.logical_min
                if f.in_range(v) and 0 <= k < len(f.usages):
                    b = _button_bit(f.usages[k])
                    if b is not None:
                        mask |= 1 << b
        return mask


def _button_bit(u: int) -> int | None:
    if U.page_of(u) == U.PAGE_BUTTON and U.id_of(u) >= 1:
        return U.id_of(u) - 1
    if u == U.DIG_BARREL_SWITCH:
        return 1
    if u == U.DIG_SECONDARY_BARREL_SWITCH:
        return 2
    return None


@dataclass(slots=True)
class _Contact:
    x: _Src | None = None
    y: _Src | None = None
    tip: _Src | None = None
    touch: _Src | None = None
    in_range: _Src | None = None
    pressure: _Src | None = None
    confidence: _Src | None = None
    cid: _Src | None = None

    def has(self, u: int) -> bool:
        return getattr(self, _CONTACT_ATTR[u]) is not None

    def pressure_of(self, bits: int) -> float:
        """Tip Pressure normalised to 0..1 over its logical range (0 without one)."""
        src = self.pressure
        if src is None:
            return 0.0
        pv = src.get(bits)
        f = src.field
        span = f.logical_max - f.logical_min
        if pv is None or span <= 0:
            return 0.0
        return min(1.0, max(0.0, (pv - f.logical_min) / span))


_CONTACT_ATTR = {
    U.GD_X: "x",
    U.GD_Y: "y",
    U.DIG_TIP_SWITCH: "tip",
    U.DIG_TOUCH: "touch",
    U.DIG_IN_RANGE: "in_range",
    U.DIG_TIP_PRESSURE: "pressure",
    U.DIG_CONFIDENCE: "confidence",
    U.DIG_CONTACT_ID: "cid",
}


@dataclass(slots=True)
class _Touch:
    """A multi-touch application's frame being assembled and its contacts' slots."""

    expected: int = 0
    got: list[tuple[int, int, int, float]] = field(default_factory=list)  # cid, x, y, p
    open: bool = False
    slots: dict[int, tuple[int, int]] = field(default_factory=dict)  # cid -> (slot, id)
    next_id: int = 0
    last: tuple[tuple[Contact, ...], int] | None = None  # what the last Contacts said


@dataclass(slots=True)
class _Plan:
    """How to read one application's values out of one input report."""

    kind: str
    app_index: int
    x: _Src | None = None
    y: _Src | None = None
    wheel: _Src | None = None
    hwheel: _Src | None = None
    buttons: _Buttons = field(default_factory=_Buttons)
    contact: _Contact | None = None
    contacts: list[_Contact] = field(default_factory=list)  # multi-touch: every group
    contact_count: _Src | None = None
    multitouch: bool = False
    axes: list[_Src | None] = field(default_factory=lambda: [None] * 6)
    axes_absolute: list[bool] = field(default_factory=lambda: [True] * 6)

    def has_sources(self) -> bool:
        return bool(
            self.x
            or self.y
            or self.wheel
            or self.hwheel
            or self.buttons
            or self.contact
            or any(a is not None for a in self.axes)
        )


@dataclass(slots=True)
class _AppState:
    buttons: int = 0
    axes: list[int] = field(default_factory=lambda: [0] * 6)
    x: int = 0
    y: int = 0
    in_range: bool = False
    touching: bool = False
    x_range: tuple[int, int] = (0, 1)
    y_range: tuple[int, int] = (0, 1)
    touch: _Touch = field(default_factory=_Touch)


@dataclass(frozen=True, slots=True)
class ApplicationInfo:
    """One pointer application collection of a descriptor and what we make of it."""

    index: int
    usage: int
    kind: str
    report_ids: tuple[int, ...]
    fields: tuple[str, ...]
    reason: str = ""

    @property
    def name(self) -> str:
        return U.usage_name(self.usage)


@dataclass(frozen=True, slots=True)
class Classification:
    """What kind of pointer a descriptor describes.

    `kind`: "multiaxis" > "absolute" > "relative" by the decodable applications;
    "unsupported" when some pointer application cannot be decoded (pointer data
    in a vendor page), even if others can (`decodable` tells); "none" when the
    descriptor has no pointer at all (a keyboard interface).
    """

    kind: str
    applications: tuple[ApplicationInfo, ...]

    @property
    def decodable(self) -> tuple[ApplicationInfo, ...]:
        return tuple(a for a in self.applications if a.kind in _PRIORITY)

    @property
    def unsupported(self) -> tuple[ApplicationInfo, ...]:
        return tuple(a for a in self.applications if a.kind == KIND_UNSUPPORTED)

    @property
    def decodable_kind(self) -> str:
        """The best kind among the decodable applications, else "none"."""
        kinds = {a.kind for a in self.decodable}
        return next((k for k in _PRIORITY if k in kinds), KIND_NONE)

    @property
    def label(self) -> str:
        return KIND_LABELS.get(self.kind, self.kind)

    def fields(self) -> list[str]:
        out: list[str] = []
        for a in self.applications:
            out.extend(f for f in a.fields if f not in out)
        return out

    def summary(self) -> str:
        """One line: what decodes and what does not."""
        parts = []
        for a in self.applications:
            ids = ",".join(str(r) for r in a.report_ids) or "-"
            what = KIND_LABELS.get(a.kind, a.kind)
            line = f"{a.name} (report {ids}): {what}"
            if a.reason:
                line += f" ({a.reason})"
            parts.append(line)
        return "; ".join(parts) if parts else "no pointer collection"


_INTERESTING = frozenset(
    {
        U.GD_X,
        U.GD_Y,
        U.GD_Z,
        U.GD_RX,
        U.GD_RY,
        U.GD_RZ,
        U.GD_WHEEL,
        U.CONSUMER_AC_PAN,
        U.DIG_TIP_SWITCH,
        U.DIG_IN_RANGE,
        U.DIG_TIP_PRESSURE,
        U.DIG_TOUCH,
        U.DIG_BARREL_SWITCH,
        U.DIG_SECONDARY_BARREL_SWITCH,
        U.DIG_CONTACT_COUNT,
        U.DIG_CONTACT_ID,
    }
)


def _data_usages(f: Field) -> list[tuple[int, int]]:
    """(index, usage) of a non-constant variable field's values; arrays give (-1, usage)."""
    if f.is_constant or not f.usages:
        return []
    if f.is_variable:
        return [(i, f.usage_at(i)) for i in range(f.count)]
    return [(-1, u) for u in f.usages]


def _field_names(fs: Sequence[Field]) -> tuple[str, ...]:
    names: list[str] = []
    buttons: set[int] = set()
    for f in fs:
        for _, u in _data_usages(f):
            b = _button_bit(u)
            if U.page_of(u) == U.PAGE_BUTTON and b is not None:
                buttons.add(b + 1)
            elif u in _INTERESTING:
                n = U.usage_name(u)
                if n not in names:
                    names.append(n)
    if buttons:
        names.append(f"{len(buttons)} button" + ("s" if len(buttons) != 1 else ""))
    return tuple(names)


class HidDecoder:
    """Stateful decoder of one device's input reports (see the module docstring)."""

    def __init__(
        self,
        descriptor: ReportDescriptor,
        *,
        device_id: str = "",
        profile: Profile | None = None,
        pad_short: bool = True,
    ) -> None:
        self.descriptor = descriptor
        self.device_id = device_id
        self.profile = profile
        self.pad_short = pad_short
        self._seq = 0
        self.reports = 0
        self.padded = 0
        self.ignored = 0  # reports of no pointer application
        self.incomplete_frames = 0  # multi-touch frames cut short (a report lost)
        self._state: dict[int, _AppState] = {}
        self._report_id = 0
        # Looked up on every report, so not recomputed from the descriptor each time.
        self._numbered = descriptor.numbered
        self._inputs = descriptor.input_reports
        # Two-wheel mice whose second wheel the kernel's hid-a4tech undoes (profiles.py).
        quirk = profile.wheel if profile else ""
        self._hwheel_button = 1 << 6 if quirk == "button7" else 0
        self._orientation: dict[int, _Src] = {}  # report id -> its usage 0x000100B8 (b8)
        if quirk == "b8":
            for f in descriptor.fields:
                if f.report_kind == "input" and f.is_variable and A4_WHEEL_ORIENTATION in f.usages:
                    k = f.usages.index(A4_WHEEL_ORIENTATION)
                    self._orientation.setdefault(f.report_id, _Src(f, k))
        app_kinds, apps = self._classify()
        self._plans: dict[int, list[_Plan]] = {}
        for rid in descriptor.input_reports:
            plans = [p for p in self._plan_report(rid, app_kinds) if p.has_sources()]
            if plans:
                self._plans[rid] = plans
        # An axis's relativity is the application's, whichever report carries it:
        # report 1 of a split 3D mouse must know that report 2's axes are relative.
        absolute: dict[int, list[bool]] = {}
        for plans in self._plans.values():
            for p in plans:
                for k, src in enumerate(p.axes):
                    if src is not None:
                        absolute.setdefault(p.app_index, [True] * 6)[k] = p.axes_absolute[k]
        for plans in self._plans.values():
            for p in plans:
                if p.app_index in absolute:
                    p.axes_absolute = absolute[p.app_index]
        self.classification = self._summarise(apps)
        # a touchpad at rest sends nothing, like a mouse: the daemon needs to know
        self.yields_contacts = any(p.multitouch for ps in self._plans.values() for p in ps)
        self.multiaxis_relative = any(
            not all(p.axes_absolute)
            for plans in self._plans.values()
            for p in plans
            if p.kind == KIND_MULTIAXIS
        )

    @classmethod
    def boot_mouse(cls, *, device_id: str = "", pad_short: bool = True) -> HidDecoder:
        """The fallback decoder for a mouse whose descriptor cannot be read."""
        return cls(
            ReportDescriptor.from_bytes(BOOT_MOUSE_DESCRIPTOR),
            device_id=device_id,
            pad_short=pad_short,
        )

    # -- classification ---------------------------------------------------

    def _axes_relative(self, f: Field) -> bool:
        mode = self.profile.axes if self.profile else "flags"
        if mode == "absolute":
            return False
        if mode == "relative":
            return True
        return f.is_relative

    def _classify(self) -> tuple[dict[int, str], list[ApplicationInfo]]:
        d = self.descriptor
        by_app: dict[int, list[Field]] = {}
        for f in d.fields:
            if f.report_kind == "input" and f.application_index >= 0:
                by_app.setdefault(f.application_index, []).append(f)
        apps: list[ApplicationInfo] = []
        kinds: dict[int, str] = {}
        for c in d.collections:
            if c.kind != CollectionKind.APPLICATION:
                continue
            fs = by_app.get(c.index, [])
            vendor_page = is_vendor_pointer_application(c.usage)
            if not (U.is_pointer_application(c.usage) or vendor_page):
                continue
            data = [(f, i, u) for f in fs for i, u in _data_usages(f)]
            if not data:
                continue  # feature-only collections (touchpad configuration)
            present = {u for _, _, u in data}
            rids = tuple(sorted({f.report_id for f in fs}))
            reason = ""
            if vendor_page:
                kind = KIND_UNSUPPORTED
                reason = f"pointer data in vendor page 0x{U.page_of(c.usage):04x}"
            elif c.usage == U.GD_MULTI_AXIS and present & set(U.MULTI_AXES):
                kind = KIND_MULTIAXIS
            elif U.GD_X in present or U.GD_Y in present:
                xf = next(f for f, _, u in data if u in (U.GD_X, U.GD_Y))
                kind = KIND_RELATIVE if self._axes_relative(xf) else KIND_ABSOLUTE
            elif any(U.is_vendor_page(U.page_of(u)) for u in present):
                kind = KIND_UNSUPPORTED
                vpages = sorted({U.page_of(u) for u in present if U.is_vendor_page(U.page_of(u))})
                reason = "pointer data in vendor page " + ",".join(f"0x{p:04x}" for p in vpages)
            else:
                continue  # e.g. a Mouse collection with buttons only
            kinds[c.index] = kind
            apps.append(ApplicationInfo(c.index, c.usage, kind, rids, _field_names(fs), reason))
        return kinds, apps

    def _summarise(self, apps: list[ApplicationInfo]) -> Classification:
        final: list[ApplicationInfo] = []
        for a in apps:
            if a.kind in _PRIORITY:
                rids = tuple(
                    sorted(
                        rid
                        for rid, plans in self._plans.items()
                        if any(p.app_index == a.index for p in plans)
                    )
                )
                if not rids:
                    continue
                a = replace(a, report_ids=rids)
            final.append(a)
        # Vendor data in a pointer collection beside a decodable collection of the
        # same page (a touchpad's firmware channel next to its touch collection) is a
        # side channel, not the pointer: it does not make the device unsupported.
        decodable_pages = {U.page_of(a.usage) for a in final if a.kind in _PRIORITY}
        final = [
            replace(a, kind=KIND_NONE, reason="vendor-defined side channel, ignored")
            if a.kind == KIND_UNSUPPORTED
            and not is_vendor_pointer_application(a.usage)
            and U.page_of(a.usage) in decodable_pages
            else a
            for a in final
        ]
        found = {a.kind for a in final}
        if KIND_UNSUPPORTED in found:
            kind = KIND_UNSUPPORTED
        else:
            kind = next((k for k in _PRIORITY if k in found), KIND_NONE)
        return Classification(kind, tuple(final))

    # -- plans --------------------------------------------------------------

    def _group_key(self, f: Field) -> int:
        """The collection directly inside `f`'s application that holds it (-1: none)."""
        cols = self.descriptor.collections
        i = f.collection
        while 0 <= i < len(cols) and cols[i].parent != f.application_index:
            if cols[i].parent < 0:
                return -1
            i = cols[i].parent
        return i if 0 <= i < len(cols) and i != f.application_index else -1

    def _plan_report(self, rid: int, app_kinds: dict[int, str]) -> list[_Plan]:
        d = self.descriptor
        plans: dict[int, _Plan] = {}
        # per application: its contact groups in report order, with their collection
        groups: dict[int, list[tuple[int, _Contact]]] = {}
        for f in d.input_reports[rid].fields:
            kind = app_kinds.get(f.application_index)
            if kind not in _PRIORITY:
                continue
            plan = plans.get(f.application_index)
            if plan is None:
                plan = plans[f.application_index] = _Plan(kind, f.application_index)
            key = self._group_key(f) if kind == KIND_ABSOLUTE else -1
            for i, u in _data_usages(f):
                if i < 0:  # array field
                    is_buttons = any(_button_bit(x) is not None for x in f.usages)
                    if is_buttons and f not in plan.buttons.arrays:
                        plan.buttons.arrays.append(f)
                    continue
                src = _Src(f, i)
                bit = _button_bit(u)
                if bit is not None:
                    plan.buttons.bits.append((src, bit))
                elif u == U.GD_WHEEL:
                    plan.wheel = plan.wheel or src
                elif u == U.CONSUMER_AC_PAN:
                    plan.hwheel = plan.hwheel or src
                elif kind == KIND_MULTIAXIS and u in U.MULTI_AXES:
                    k = U.MULTI_AXES.index(u)
                    if plan.axes[k] is None:
                        plan.axes[k] = src
                        plan.axes_absolute[k] = not self._axes_relative(f)
                elif kind == KIND_ABSOLUTE and u == U.DIG_CONTACT_COUNT:
                    plan.contact_count = plan.contact_count or src
                elif kind == KIND_ABSOLUTE and u in _CONTACT_ATTR:
                    gs = groups.setdefault(f.application_index, [])
                    # a new contact: another collection, or a usage the current one has
                    if not gs or (key >= 0 and gs[-1][0] != key) or gs[-1][1].has(u):
                        gs.append((key, _Contact()))
                    _set_contact(gs[-1][1], u, src)
                elif kind == KIND_RELATIVE and u in (U.GD_X, U.GD_Y):
                    if u == U.GD_X:
                        plan.x = plan.x or src
                    else:
                        plan.y = plan.y or src
        for app, gs in groups.items():
            plan = plans[app]
            contacts = [c for _, c in gs]
            multi = (
                len(contacts) > 1
                or plan.contact_count is not None
                or any(c.cid is not None for c in contacts)
            )
            if multi:
                plan.multitouch = True
                plan.contacts = [c for c in contacts if c.x is not None or c.y is not None]
                plan.contact = plan.contacts[0] if plan.contacts else None
            else:
                plan.contact = contacts[0]
        return list(plans.values())

    # -- decoding -----------------------------------------------------------

    def _stamp(self, r: HidReading) -> HidReading:
        # `r` was made a moment ago in this call and has not escaped: setting its slots
        # is replace() without the copy (~5 us a reading on this path).
        self._seq += 1
        _set(r, "seq", self._seq)
        _set(r, "device_id", self.device_id)
        return r

    def feed(self, data: bytes, t_ns: int = 0) -> list[HidReading]:
        """Readings from one raw input report (report ID first when the device uses IDs).

        Raises `ReportError` for an empty report, an undeclared report ID, or (with
        `pad_short=False`) a report shorter than its layout."""
        data = bytes(data)
        report = (
            (self._inputs.get(data[0]) if self._numbered else self._inputs.get(0)) if data else None
        )
        if report is None:  # empty or undeclared: split() raises the documented error
            report, payload = self.descriptor.split(data)
        else:
            payload = data[1:] if self._numbered else data
        if len(payload) < report.byte_size:
            payload = report.check(payload, pad=self.pad_short)
            self.padded += 1
        self._report_id = report.report_id
        self.reports += 1
        plans = self._plans.get(report.report_id, [])
        if not plans:
            self.ignored += 1
            return []
        bits = int.from_bytes(payload, "little")
        out: list[HidReading] = []
        for plan in plans:
            st = self._state.get(plan.app_index)
            if st is None:  # not setdefault: it would build an _AppState every report
                st = self._state[plan.app_index] = _AppState()
            if plan.multitouch:
                out.extend(self._touch(plan, st, bits, t_ns))
                continue
            if plan.buttons:
                st.buttons = plan.buttons.get(bits)
            if plan.kind == KIND_RELATIVE:
                out.append(self._relative(plan, st, bits, t_ns))
            elif plan.kind == KIND_MULTIAXIS:
                out.append(self._multiaxis(plan, st, bits, t_ns))
            else:
                out.extend(self._absolute(plan, st, bits, t_ns))
        return [self._stamp(r) for r in out]

    @staticmethod
    def _val(src: _Src | None, bits: int) -> int:
        if src is None:
            return 0
        v = src.get(bits)
        return 0 if v is None else v

    def _relative(self, p: _Plan, st: _AppState, bits: int, t_ns: int) -> RelativeMotion:
        wheel, hwheel, buttons = self._val(p.wheel, bits), self._val(p.hwheel, bits), st.buttons
        if self._hwheel_button:  # hid-a4tech's HACK_7: button 7 held turns the wheel
            if buttons & self._hwheel_button:
                hwheel, wheel = hwheel + wheel, 0
            buttons &= ~self._hwheel_button
        elif self._orientation and wheel:  # HACK_B8: usage 0xB8 says which wheel moved
            src = self._orientation.get(self._report_id)
            if src is not None and src.get(bits):
                hwheel, wheel = hwheel + wheel, 0
        return RelativeMotion(
            self._val(p.x, bits), self._val(p.y, bits), wheel, hwheel, buttons, t_ns=t_ns
        )

    def _multiaxis(self, p: _Plan, st: _AppState, bits: int, t_ns: int) -> MultiAxis:
        axes = []
        for k in range(6):
            src = p.axes[k]
            v = src.get(bits) if src is not None else None
            if v is None:
                v = st.axes[k] if p.axes_absolute[k] else 0
            axes.append(v)
        st.axes = axes
        tx, ty, tz, rx, ry, rz = axes
        return MultiAxis(tx, ty, tz, rx, ry, rz, st.buttons, t_ns=t_ns)

    def _touch(self, p: _Plan, st: _AppState, bits: int, t_ns: int) -> list[HidReading]:
        """One report of a multi-touch application (see the module docstring)."""
        tc = st.touch
        groups = p.contacts
        n = p.contact_count.get(bits) if p.contact_count is not None else None
        if n is None:  # no count (or a null one): the report is the frame
            first, expected = True, len(groups)
        elif n > 0:
            if tc.open:
                self.incomplete_frames += 1
            first, expected = True, min(n, MAX_CONTACTS)
        elif tc.open:
            first, expected = False, tc.expected  # a hybrid-mode continuation report
        else:
            first, expected = True, 0
        if first:
            tc.got, tc.expected = [], expected
            if p.buttons:
                st.buttons = p.buttons.get(bits)
        for c in groups[: max(0, tc.expected - len(tc.got))]:
            if c.tip is not None:
                down = bool(c.tip.get(bits))
            elif c.touch is not None:
                down = bool(c.touch.get(bits))
            else:
                down = c.in_range is None or bool(c.in_range.get(bits))
            if c.confidence is not None and not c.confidence.get(bits):
                down = False  # a palm
            cid = c.cid.get(bits) if c.cid is not None else len(tc.got)
            if not down or cid is None:
                tc.got.append((-1, 0, 0, 0.0))  # counted toward the frame, not a contact
                continue
            tc.got.append((cid, self._val(c.x, bits), self._val(c.y, bits), c.pressure_of(bits)))
        if len(tc.got) < tc.expected:
            tc.open = True
            return []
        tc.open = False
        if groups and groups[0].x is not None:
            st.x_range = (groups[0].x.field.logical_min, groups[0].x.field.logical_max)
        if groups and groups[0].y is not None:
            st.y_range = (groups[0].y.field.logical_min, groups[0].y.field.logical_max)
        held = {cid: (x, y, pr) for cid, x, y, pr in tc.got if cid >= 0}
        # a slot freed in this frame is not given to another contact before the next one
        # (input_mt_get_slot_by_key: the slots used in the frame are not free)
        taken = {s for s, _ in tc.slots.values()}
        for cid in [k for k in tc.slots if k not in held]:
            del tc.slots[cid]  # lifted, or no longer listed
        contacts = []
        for cid, (x, y, pr) in held.items():
            if cid not in tc.slots:
                slot = next(k for k in range(len(taken) + 1) if k not in taken)
                taken.add(slot)
                tc.slots[cid] = (slot, tc.next_id)
                tc.next_id = (tc.next_id + 1) & 0xFFFF  # the kernel's TRKID_MAX
            slot, tid = tc.slots[cid]
            contacts.append(Contact(slot, tid, x, y, pr))
        contacts.sort(key=lambda c: c.slot)
        now = (tuple(contacts), st.buttons)
        if now == tc.last:
            return []
        tc.last = now
        return [Contacts(now[0], *st.x_range, *st.y_range, st.buttons, t_ns=t_ns)]

    def _absolute(self, p: _Plan, st: _AppState, bits: int, t_ns: int) -> list[Motion]:
        out: list[Motion] = []
        c = p.contact or _Contact()
        x = c.x.get(bits) if c.x else None
        y = c.y.get(bits) if c.y else None
        if x is not None:
            st.x = x
        if y is not None:
            st.y = y
        pressure = c.pressure_of(bits)
        if c.tip is not None:
            touching = bool(c.tip.get(bits))
        elif c.touch is not None:
            touching = bool(c.touch.get(bits))
        elif c.pressure is not None:
            touching = pressure > 0.0
        else:
            touching = False
        in_range = True
        if c.in_range is not None:
            in_range = bool(c.in_range.get(bits)) or touching
        send = in_range or st.in_range or st.touching
        st.in_range, st.touching = in_range, touching
        # Ranges stay those of the last report that carried X/Y (a report with only
        # buttons must not reset them).
        if c.x:
            st.x_range = (c.x.field.logical_min, c.x.field.logical_max)
        if c.y:
            st.y_range = (c.y.field.logical_min, c.y.field.logical_max)
        if send:
            out.append(
                AbsolutePosition(
                    st.x,
                    st.y,
                    *st.x_range,
                    *st.y_range,
                    pressure,
                    touching,
                    st.buttons,
                    t_ns=t_ns,
                )
            )
        wheel, hwheel = self._val(p.wheel, bits), self._val(p.hwheel, bits)
        if wheel or hwheel:
            out.append(RelativeMotion(0, 0, wheel, hwheel, st.buttons, t_ns=t_ns))
        return out

    def coalesce(self, readings: Sequence[HidReading]) -> list[HidReading]:
        return coalesce(readings, sum_multiaxis=self.multiaxis_relative)


def _set_contact(c: _Contact, u: int, src: _Src) -> None:
    if u == U.GD_X:
        c.x = c.x or src
    elif u == U.GD_Y:
        c.y = c.y or src
    elif u == U.DIG_TIP_SWITCH:
        c.tip = c.tip or src
    elif u == U.DIG_TOUCH:
        c.touch = c.touch or src
    elif u == U.DIG_IN_RANGE:
        c.in_range = c.in_range or src
    elif u == U.DIG_TIP_PRESSURE:
        c.pressure = c.pressure or src
    elif u == U.DIG_CONFIDENCE:
        c.confidence = c.confidence or src
    elif u == U.DIG_CONTACT_ID:
        c.cid = c.cid or src


def coalesce(readings: Sequence[HidReading], *, sum_multiaxis: bool = False) -> list[HidReading]:
    """Merge runs of readings that differ only in motion, losing no relative motion.

    Consecutive readings of one kind with the same buttons (and, for absolute
    ones, the same touching state and ranges) become one: relative dx, dy,
    wheel and hwheel are summed; absolute positions and 3D-mouse displacement
    keep the newest value (summed instead when `sum_multiaxis`, for devices
    whose axes really are relative). Button and touch transitions are never
    merged away. The merged reading has the newest `t_ns` and `seq`. `Contacts` pass
    through unmerged.
    """
    out: list[HidReading] = []
    # A run of relative readings is summed in locals and built once at its end: a
    # replace() per reading costs more than decoding it.
    run: RelativeMotion | None = None  # the newest reading of the open relative run
    sums = [0, 0, 0, 0]
    merged = 0

    def close_run() -> None:
        nonlocal run, merged
        if run is not None:
            if merged:
                dx, dy, w, hw = sums
                out.append(replace(run, dx=dx, dy=dy, wheel=w, hwheel=hw))
            else:
                out.append(run)
            run, merged = None, 0

    for r in readings:
        if type(r) is RelativeMotion:
            if run is not None and run.buttons == r.buttons:
                sums[0] += r.dx
                sums[1] += r.dy
                sums[2] += r.wheel
                sums[3] += r.hwheel
                run = r
                merged += 1
                continue
            close_run()
            run, sums = r, [r.dx, r.dy, r.wheel, r.hwheel]
            continue
        close_run()
        last = out[-1] if out else None
        if last is None or type(last) is not type(r) or last.buttons != r.buttons:
            out.append(r)
            continue
        if isinstance(r, AbsolutePosition) and isinstance(last, AbsolutePosition):
            same = (last.touching, last.x_min, last.x_max, last.y_min, last.y_max) == (
                r.touching,
                r.x_min,
                r.x_max,
                r.y_min,
                r.y_max,
            )
            if same:
                out[-1] = r
            else:
                out.append(r)
        elif isinstance(r, MultiAxis) and isinstance(last, MultiAxis):
            if sum_multiaxis:
                out[-1] = replace(
                    r,
                    tx=last.tx + r.tx,
                    ty=last.ty + r.ty,
                    tz=last.tz + r.tz,
                    rx=last.rx + r.rx,
                    ry=last.ry + r.ry,
                    rz=last.rz + r.rz,
                )
            else:
                out[-1] = r
        else:
            out.append(r)
    close_run()
    return out
