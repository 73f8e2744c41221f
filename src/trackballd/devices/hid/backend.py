"""hidapi backend: enumerate HID pointing devices, open one, drain and decode its reports.

URLs (`devices/urls.py`; options after `?`, unknown ones are rejected):

    hid://VID:PID[:SERIAL]        hex ids, e.g. hid://046d:c52b or hid://256f:c635:ABC123
    hid:///dev/hidrawN            a hidraw node (hidapi's Linux path)
    hid://path/<hidapi path>      any hidapi path, percent-encoded
    hid://profile/NAME            the first device a built-in profile names (profiles.py)

    ?index=N      the N-th (0-based) of several matching devices, in path order
    ?profile=NAME|none            force a profile, or none (default: by VID:PID)
    ?partial=1    open a device classified unsupported and decode its standard reports
    ?boot=1       decode as a boot-protocol mouse, ignoring the descriptor

The hidapi module is reached only through the two calls the `HidApi` protocol
names (`enumerate()`, `device()`), so tests drive this code with a fake at
the hardware boundary. The report descriptor comes from hidapi's
`get_report_descriptor` when it has one, else from
`/sys/class/hidraw/hidrawN/device/report_descriptor`, else, for a device that
enumerates as a mouse, the boot-protocol layout is assumed.

`read()` blocks up to the timeout for the first report, then drains every
pending one without blocking (PySpaceMouse #57: a reader that takes one report
per wake-up falls minutes behind) and coalesces them (`decoder.coalesce`):
relative motion is summed, absolute values keep the newest, and button or
touch changes are kept in order. A failing read means the device is gone:
`DeviceLost`, which `ReconnectingSource` turns into `lost`, re-enumeration
with backoff and `connected`.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import re
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import Any, Protocol, cast
from urllib.parse import unquote

from ...errors import DescriptorError, DeviceError, DeviceLost, ReportError, UnsupportedDevice
from ..base import Clock, SystemClock
from ..readings import DeviceInfo, Motion, Reading
from ..urls import DeviceURL, url_flag
from . import usages as U
from .decoder import KIND_NONE, KIND_UNSUPPORTED, Classification, HidDecoder
from .descriptor import ReportDescriptor
from .profiles import VENDOR_POINTER_PAGES, Profile, get_profile, profile_for

log = logging.getLogger(__name__)

UDEV_RULE_PATH = "config/70-trackballd.rules"
SYSFS_HIDRAW = "/sys/class/hidraw"
MAX_DESCRIPTOR = 4096  # HID_MAX_DESCRIPTOR_SIZE
URL_OPTIONS = ("index", "profile", "partial", "boot")


class HidHandle(Protocol):
    """The part of `hid.device` we use."""

    def open_path(self, path: bytes) -> None: ...
    def set_nonblocking(self, v: int) -> int: ...
    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]: ...
    def close(self) -> None: ...


class HidApi(Protocol):
    """The part of the `hid` module (hidapi) we use."""

    def enumerate(self, vendor_id: int = 0, product_id: int = 0) -> list[dict[str, Any]]: ...
    def device(self) -> HidHandle: ...


def load_hidapi() -> HidApi:
    # The hidapi wheel ships two modules: `hid` is its libusb backend (USB only, and it
    # detaches the kernel's driver) and, on Linux, `hidraw` is its hidraw backend, which
    # sees what the kernel sees (USB, Bluetooth, I2C, uhid) as /dev/hidrawN.
    name = "hidraw" if sys.platform.startswith("linux") else "hid"
    try:
        module = importlib.import_module(name)
    except ImportError as e:  # the wheel is missing, or libhidapi is
        raise DeviceError(
            f"hidapi's {name} module is not usable ({e}); install it with 'pip install hidapi'"
        ) from e
    return cast("HidApi", module)


def is_pointer_usage(page: int, usage: int) -> bool:
    """Top-level usages we list: mouse, pointer, multi-axis, any digitizer, and
    the vendor pages known to carry pointer data (listed as unsupported)."""
    if page == U.PAGE_GENERIC_DESKTOP:
        return usage in (0x01, 0x02, 0x08)
    return page == U.PAGE_DIGITIZER or page in VENDOR_POINTER_PAGES


@dataclass(frozen=True, slots=True)
class HidEntry:
    """One HID device (one hidraw node), merged from hidapi's per-collection entries."""

    path: str
    vid: int
    pid: int
    serial: str = ""
    manufacturer: str = ""
    product: str = ""
    interface: int = -1
    usages: tuple[tuple[int, int], ...] = ()

    @property
    def vidpid(self) -> str:
        return f"{self.vid:04x}:{self.pid:04x}"

    @property
    def name(self) -> str:
        parts = [p for p in (self.manufacturer.strip(), self.product.strip()) if p]
        if len(parts) == 2 and parts[1].startswith(parts[0]):
            parts = parts[1:]
        return " ".join(parts) or f"HID device {self.vidpid}"

    @property
    def is_pointer(self) -> bool:
        return any(is_pointer_usage(p, u) for p, u in self.usages)

    @property
    def is_mouse(self) -> bool:
        return (U.PAGE_GENERIC_DESKTOP, 0x02) in self.usages


def _text(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return str(v)


def enumerate_devices(api: HidApi | None = None, *, pointing_only: bool = True) -> list[HidEntry]:
    """HID devices, one per path, sorted by VID:PID, serial and path.

    hidapi on Linux lists each top-level collection of a device as its own entry
    with the same path; they are merged here."""
    api = api or load_hidapi()
    try:
        raw = api.enumerate()
    except Exception as e:  # hidapi raises plain exceptions on enumeration failures
        raise DeviceError(f"cannot enumerate HID devices: {e}") from e
    merged: dict[str, HidEntry] = {}
    for d in raw:
        path = _text(d.get("path"))
        if not path:
            continue
        usage = (int(d.get("usage_page") or 0), int(d.get("usage") or 0))
        known = merged.get(path)
        if known is None:
            iface = d.get("interface_number")
            merged[path] = HidEntry(
                path=path,
                vid=int(d.get("vendor_id") or 0),
                pid=int(d.get("product_id") or 0),
                serial=_text(d.get("serial_number")),
                manufacturer=_text(d.get("manufacturer_string")),
                product=_text(d.get("product_string")),
                interface=int(iface) if iface is not None else -1,
                usages=(usage,),
            )
        elif usage not in known.usages:
            merged[path] = replace(known, usages=(*known.usages, usage))
    out = sorted(merged.values(), key=lambda e: (e.vid, e.pid, e.serial, e.path))
    if pointing_only:
        out = [e for e in out if e.is_pointer]
    return out


def entry_url(entry: HidEntry, entries: Iterable[HidEntry]) -> str:
    """The URL that names this device again after a replug (its stable id)."""
    same = [e for e in entries if (e.vid, e.pid) == (entry.vid, entry.pid)]
    if entry.serial and sum(1 for e in same if e.serial == entry.serial) == 1:
        return f"hid://{entry.vidpid}:{entry.serial}"
    if len(same) <= 1:
        return f"hid://{entry.vidpid}"
    return f"hid://{entry.vidpid}?index={same.index(entry)}"


def udev_rule_line(entry: HidEntry) -> str:
    """A udev rule granting the seat user this one device (matches any bus)."""
    return f'SUBSYSTEM=="hidraw", KERNELS=="*:{entry.vid:04X}:{entry.pid:04X}.*", TAG+="uaccess"'


_HIDRAW = re.compile(r"^/dev/(hidraw\d+)$")


def sysfs_descriptor(path: str, sysfs_root: str = SYSFS_HIDRAW) -> bytes | None:
    """The descriptor the kernel exposes for a hidraw node (readable without access
    to the node itself), or None."""
    m = _HIDRAW.match(path)
    if not m:
        return None
    try:
        with open(os.path.join(sysfs_root, m.group(1), "device", "report_descriptor"), "rb") as f:
            return f.read(MAX_DESCRIPTOR + 1)[:MAX_DESCRIPTOR] or None
    except OSError:
        return None


def handle_descriptor(handle: Any) -> bytes | None:
    """hidapi >= 0.14's get_report_descriptor, or None when missing or failing."""
    get = getattr(handle, "get_report_descriptor", None)
    if get is None:
        return None
    try:
        data = bytes(get())  # cython-hidapi's method takes no size: it asks for the maximum
    except (OSError, ValueError, TypeError):
        return None
    return data or None


def access_problem(path: str) -> str:
    """Why we may not open a device node, with the fix; "" if nothing is visibly wrong."""
    if not path.startswith("/"):
        return ""  # not a device node (a libusb-style hidapi path): nothing to check
    if not os.path.exists(path):
        return f"{path} does not exist"
    if os.access(path, os.R_OK | os.W_OK):
        return ""
    return (
        f"permission denied on {path}; install the udev rule {UDEV_RULE_PATH} "
        "(see docs/devices.md) or add your user to the group that owns the node"
    )


@dataclass(frozen=True, slots=True)
class Selector:
    """Which device a hid:// URL names."""

    path: str | None = None
    vid: int | None = None
    pid: int | None = None
    serial: str | None = None
    profile_name: str | None = None  # hid://profile/NAME
    index: int = 0

    def describe(self) -> str:
        if self.path is not None:
            return self.path
        if self.profile_name is not None:
            return f"profile {self.profile_name}"
        s = f"{self.vid or 0:04x}:{self.pid or 0:04x}"
        return s + (f":{self.serial}" if self.serial else "")

    def matches(self, e: HidEntry, profile: Profile | None) -> bool:
        if self.path is not None:
            return e.path == self.path
        if self.profile_name is not None:
            return profile is not None and profile.matches(e.vid, e.pid)
        if (e.vid, e.pid) != (self.vid, self.pid):
            return False
        return self.serial is None or e.serial == self.serial


def _hex_id(s: str, what: str, raw: str) -> int:
    s = s.lower().removeprefix("0x")
    if not re.fullmatch(r"[0-9a-f]{1,4}", s):
        raise DeviceError(f"bad {what} {s!r} in {raw!r}: want 1-4 hex digits (hid://046d:c52b)")
    return int(s, 16)


def parse_hid_url(parsed: DeviceURL) -> tuple[Selector, dict[str, str]]:
    unknown = sorted(set(parsed.options) - set(URL_OPTIONS))
    if unknown:
        raise DeviceError(
            f"unknown hid:// option(s) {', '.join(unknown)} in {parsed.raw!r}; "
            f"known: {', '.join(URL_OPTIONS)}"
        )
    opts = dict(parsed.options)
    index = 0
    if "index" in opts:
        if not opts["index"].isdigit():
            raise DeviceError(f"hid:// option index={opts['index']!r}: want 0, 1, 2, ...")
        index = int(opts["index"])
    netloc, path = unquote(parsed.netloc), unquote(parsed.path)
    if not netloc:
        if not path:
            raise DeviceError(f"{parsed.raw!r} names no device; e.g. hid://046d:c52b")
        return Selector(path=path, index=index), opts
    if netloc == "path":
        p = path[1:] if path.startswith("/") else path
        if p.startswith("dev/"):
            p = "/" + p
        if not p:
            raise DeviceError(f"{parsed.raw!r}: hid://path/ needs a hidapi path after it")
        return Selector(path=p, index=index), opts
    if netloc == "profile":
        name = path.strip("/")
        get_profile(name)  # reject unknown names now
        return Selector(profile_name=name, index=index), opts
    if path not in ("", "/"):
        raise DeviceError(f"{parsed.raw!r}: unexpected path {path!r} after VID:PID")
    parts = netloc.split(":", 2)
    if len(parts) < 2:
        raise DeviceError(
            f"{parsed.raw!r}: want hid://VID:PID[:SERIAL] (hex), e.g. hid://046d:c52b"
        )
    vid = _hex_id(parts[0], "vendor id", parsed.raw)
    pid = _hex_id(parts[1], "product id", parsed.raw)
    serial = parts[2] if len(parts) == 3 and parts[2] else None
    return Selector(vid=vid, pid=pid, serial=serial, index=index), opts


@dataclass(frozen=True, slots=True)
class Inspection:
    """What `trackballd devices` shows about one device."""

    entry: HidEntry
    url: str
    classification: Classification | None
    descriptor_source: str  # "hidapi" | "sysfs" | "boot" | ""
    openable: bool
    problem: str  # why it cannot be opened or decoded, "" if fine


def _classify_bytes(desc: bytes, entry: HidEntry) -> Classification:
    return HidDecoder(
        ReportDescriptor.from_bytes(desc), profile=profile_for(entry.vid, entry.pid)
    ).classification


def inspect_devices(
    api: HidApi | None = None,
    *,
    pointing_only: bool = True,
    sysfs_root: str = SYSFS_HIDRAW,
) -> list[Inspection]:
    """Enumerate, try to open each device and classify its descriptor."""
    api = api or load_hidapi()
    entries = enumerate_devices(api, pointing_only=pointing_only)
    out = []
    for e in entries:
        url = entry_url(e, entries)
        desc: bytes | None = None
        source = ""
        openable = False
        problem = ""
        handle = api.device()
        try:
            handle.open_path(e.path.encode())
            openable = True
            desc = handle_descriptor(handle)
            source = "hidapi" if desc else ""
        except (OSError, ValueError) as ex:
            problem = access_problem(e.path) or f"hidapi cannot open {e.path}: {ex}"
        finally:
            with contextlib.suppress(Exception):  # a handle that never opened
                handle.close()
        if desc is None:
            desc = sysfs_descriptor(e.path, sysfs_root)
            source = "sysfs" if desc else ""
        cls: Classification | None = None
        if desc is not None:
            try:
                cls = _classify_bytes(desc, e)
            except DescriptorError as ex:
                problem = problem or f"malformed report descriptor ({ex})"
        elif not problem:
            problem = "its report descriptor cannot be read" + (
                " (it would be read as a boot-protocol mouse)" if e.is_mouse else ""
            )
        if cls is not None and cls.kind == KIND_UNSUPPORTED and not problem:
            problem = "pointer data in a vendor-defined format: " + "; ".join(
                f"{a.name} {a.reason}" for a in cls.unsupported
            )
        out.append(Inspection(e, url, cls, source, openable, problem))
    return out


class HidDevice:
    """One HID pointing device read through hidapi (see the module docstring)."""

    def __init__(
        self,
        selector: Selector,
        device_id: str,
        *,
        api: HidApi | None = None,
        clock: Clock | None = None,
        profile: Profile | str | None = "auto",
        partial: bool = False,
        boot: bool = False,
        sysfs_root: str = SYSFS_HIDRAW,
        max_drain: int = 4096,
        url: str = "",
    ) -> None:
        self.selector = selector
        self.device_id = device_id
        self._api = api
        self.clock: Clock = clock or SystemClock()
        self._profile_opt = profile
        self.partial = partial
        self.boot = boot
        self.sysfs_root = sysfs_root
        self.max_drain = max_drain
        self.url = url
        self._handle: HidHandle | None = None
        self.decoder: HidDecoder | None = None
        self.entry: HidEntry | None = None
        self.descriptor_source = ""
        self.read_size = 64
        self.bad_reports = 0
        self.reports = 0
        self._seq = 0
        self._info = DeviceInfo(device_id, selector.describe(), "unknown", url=url)
        # Raw tap for recording (hid-recorder files): called with (t_ns, report) per report.
        self.raw_sink: Callable[[int, bytes], None] | None = None

    @property
    def info(self) -> DeviceInfo:
        return self._info

    def _resolve_profile(self, e: HidEntry) -> Profile | None:
        if isinstance(self._profile_opt, Profile) or self._profile_opt is None:
            return self._profile_opt
        if self._profile_opt == "auto":
            return profile_for(e.vid, e.pid)
        if self._profile_opt == "none":
            return None
        return get_profile(self._profile_opt)

    def _find(self, api: HidApi) -> HidEntry:
        sel = self.selector
        entries = enumerate_devices(api, pointing_only=False)
        auto = {e.path: profile_for(e.vid, e.pid) for e in entries}
        found = [e for e in entries if sel.matches(e, auto[e.path])]
        if sel.path is None and len(found) > 1:
            # One physical device can have a keyboard interface beside its mouse.
            pointing = [e for e in found if e.is_pointer]
            found = pointing or found
        if not found:
            if sel.path is not None:
                return HidEntry(path=sel.path, vid=0, pid=0)  # not listed: try it anyway
            raise DeviceError(
                f"no HID device {sel.describe()} is connected; 'trackballd devices' lists them"
            )
        if sel.index >= len(found):
            raise DeviceError(
                f"{sel.describe()}: index={sel.index} but only {len(found)} such device(s)"
            )
        return found[sel.index]

    def open(self) -> None:
        if self._handle is not None:
            return
        api = self._api or load_hidapi()
        e = self._find(api)
        profile = self._resolve_profile(e)
        handle = api.device()
        try:
            handle.open_path(e.path.encode())
        except (OSError, ValueError) as ex:
            why = access_problem(e.path) or str(ex) or "open failed"
            raise DeviceError(f"cannot open {e.name} ({e.path}): {why}") from ex
        try:
            decoder = self._make_decoder(handle, e, profile)
            handle.set_nonblocking(1)
        except BaseException:
            handle.close()
            raise
        self._handle, self.decoder, self.entry = handle, decoder, e
        d = decoder.descriptor
        self.read_size = max(64, d.max_input_size)
        kind = decoder.classification.decodable_kind
        self._info = DeviceInfo(
            self.device_id,
            e.name,
            kind if kind != KIND_NONE else "unknown",
            vid=e.vid,
            pid=e.pid,
            serial=e.serial,
            path=e.path,
            url=self.url,
        )
        log.info(
            "%s: %s %s via %s descriptor: %s",
            self.device_id,
            e.vidpid,
            e.name,
            self.descriptor_source,
            decoder.classification.summary(),
        )

    def _make_decoder(self, handle: HidHandle, e: HidEntry, profile: Profile | None) -> HidDecoder:
        desc: bytes | None = None
        if self.boot:
            self.descriptor_source = "boot"
            return HidDecoder.boot_mouse(device_id=self.device_id)
        if profile is not None and profile.descriptor:
            desc, self.descriptor_source = profile.descriptor, f"profile {profile.name}"
        if desc is None:
            desc, self.descriptor_source = handle_descriptor(handle), "hidapi"
        if desc is None:
            desc, self.descriptor_source = sysfs_descriptor(e.path, self.sysfs_root), "sysfs"
        if desc is None:
            if not e.is_mouse:
                raise UnsupportedDevice(
                    f"{e.name} ({e.path}): its report descriptor cannot be read and it does "
                    "not enumerate as a mouse; add ?boot=1 to decode it as a boot mouse"
                )
            log.warning("%s: no report descriptor; assuming a boot-protocol mouse", e.name)
            self.descriptor_source = "boot"
            return HidDecoder.boot_mouse(device_id=self.device_id)
        try:
            decoder = HidDecoder(
                ReportDescriptor.from_bytes(desc), device_id=self.device_id, profile=profile
            )
        except DescriptorError as ex:
            raise UnsupportedDevice(
                f"{e.name} ({e.path}): malformed report descriptor ({ex}); "
                "add ?boot=1 to decode it as a boot mouse"
            ) from ex
        cls = decoder.classification
        if cls.kind == KIND_NONE:
            raise UnsupportedDevice(f"{e.name} ({e.path}) has no pointer in its report descriptor")
        if cls.kind == KIND_UNSUPPORTED:
            what = "; ".join(f"{a.name}: {a.reason}" for a in cls.unsupported)
            if not cls.decodable:
                raise UnsupportedDevice(f"{e.name} ({e.path}) is not supported: {what}")
            if not self.partial:
                std = ", ".join(f"{a.name} report {a.report_ids}" for a in cls.decodable)
                raise UnsupportedDevice(
                    f"{e.name} ({e.path}) is not supported: {what}. Its standard reports "
                    f"({std}) can be decoded: add ?partial=1 to the URL"
                )
            log.warning("%s: %s is not decoded (%s)", self.device_id, e.name, what)
        return decoder

    def read(self, timeout_s: float) -> list[Reading]:
        handle, decoder = self._handle, self.decoder
        if handle is None or decoder is None:
            raise DeviceError(f"{self.device_id}: read() before open()")
        timeout_ms = max(0, round(timeout_s * 1000))
        got: list[Motion] = []
        for n in range(self.max_drain):
            try:
                data = handle.read(self.read_size, timeout_ms if n == 0 else 0)
            except (OSError, ValueError) as ex:
                raise DeviceLost(f"{self.info.name}: read failed ({ex}); unplugged?") from ex
            if not data:
                break
            self.reports += 1
            raw, t_ns = bytes(data), self.clock.monotonic_ns()
            if self.raw_sink is not None:
                self.raw_sink(t_ns, raw)
            try:
                got.extend(decoder.feed(raw, t_ns))
            except ReportError as ex:
                self.bad_reports += 1
                if self.bad_reports == 1 or self.bad_reports % 1000 == 0:
                    log.warning(
                        "%s: skipped %d bad report(s): %s", self.device_id, self.bad_reports, ex
                    )
        out: list[Reading] = []
        for r in decoder.coalesce(got):
            self._seq += 1
            out.append(replace(r, seq=self._seq))
        return out

    def close(self) -> None:
        h, self._handle = self._handle, None
        if h is not None:
            try:
                h.close()
            except Exception as ex:  # an unplugged device may fail to close; nothing to do
                log.debug("%s: close: %s", self.device_id, ex)

    def __enter__(self) -> HidDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def device_from_url(
    parsed: DeviceURL, device_id: str, *, api: HidApi | None = None, clock: Clock | None = None
) -> HidDevice:
    """The `urls.open_url` hook for hid:// URLs (built, not yet opened)."""
    sel, opts = parse_hid_url(parsed)
    profile: Profile | str | None = "auto"
    if "profile" in opts:
        name = opts["profile"]
        profile = "none" if name.lower() == "none" else get_profile(name)
    elif sel.profile_name is not None:
        profile = get_profile(sel.profile_name)
    return HidDevice(
        sel,
        device_id,
        api=api,
        clock=clock,
        profile=profile,
        partial=url_flag("hid://", "partial", opts.get("partial", "0")),
        boot=url_flag("hid://", "boot", opts.get("boot", "0")),
        url=parsed.raw,
    )


def factory_for(url: str, device_id: str | None = None, **kw: Any) -> Callable[[], HidDevice]:
    """A `ReconnectingSource` factory: a fresh device (and enumeration) per attempt."""
    from ..urls import parse_device_url

    parsed = parse_device_url(url)
    return lambda: device_from_url(parsed, device_id or url, **kw)
