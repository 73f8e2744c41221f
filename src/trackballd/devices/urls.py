"""Device URLs: one scheme per backend, each documented in docs/devices.md.

    hid://VID:PID[:SERIAL] | hid:///dev/hidrawN | hid://path/<hidapi path>
    serial:///dev/ttyUSB0?protocol=auto   (also serial+socket://host:port, serial+rfc2217://...)
    sim://circle?rate=1000&seed=1 | sim://script/path/to/gesture.toml
    replay://path/to/log
    evdev:///dev/input/eventN | evdev://VID:PID | evdev://name/<substring>  (?index=N&grab=1)

Backends are imported lazily so that a machine without hidapi can still run
the simulated device.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from urllib.parse import parse_qsl, urlsplit

from ..errors import DeviceError
from .base import Device

BACKENDS: dict[str, str] = {
    "hid": "trackballd.devices.hid.backend",
    "serial": "trackballd.devices.serial.transport",
    "sim": "trackballd.devices.sim.device",
    "replay": "trackballd.devices.formats.replay",
    "evdev": "trackballd.devices.evdev.backend",
}


@dataclass(frozen=True)
class DeviceURL:
    """A parsed device URL: `scheme://netloc/path?options`."""

    raw: str
    scheme: str
    netloc: str
    path: str
    options: dict[str, str] = field(default_factory=dict)

    def target(self) -> str:
        """netloc and path joined: 'circle', '046d:c52b', '/dev/ttyUSB0', 'script/x.toml'."""
        return (self.netloc + self.path) if self.netloc else self.path


_TRUE = ("1", "true", "yes", "on", "")
_FALSE = ("0", "false", "no", "off")


def url_flag(what: str, key: str, value: str) -> bool:
    """A boolean URL option (`?loop=1`, `?partial`); `what` names the backend in errors."""
    v = value.strip().lower()
    if v in _TRUE:
        return True
    if v in _FALSE:
        return False
    raise DeviceError(f"{what} option {key}={value!r}: use 1 or 0")


_PATH_SCHEMES = (("/dev/tty", "serial"), ("/dev/hidraw", "hid"), ("/dev/input/event", "evdev"))


def _path_hint(url: str) -> str:
    """A device path given where a URL belongs: the URL it means."""
    for prefix, scheme in _PATH_SCHEMES:
        if url.startswith(prefix) and scheme in BACKENDS:
            return f" (a device path goes in a URL: {scheme}://{url})"
    if url.startswith("/") and url.endswith((".jsonl", ".hid", ".serialrec", ".ser", ".log")):
        return f" (a recording: replay://{url})"
    return ""


def parse_device_url(url: str) -> DeviceURL:
    parts = urlsplit(url)
    scheme = parts.scheme.lower()
    base = scheme.split("+", 1)[0]
    if base not in BACKENDS:
        known = ", ".join(f"{s}://" for s in BACKENDS)
        raise DeviceError(
            f"unknown device URL scheme in {url!r}; use one of {known}{_path_hint(url)}"
        )
    opts = dict(parse_qsl(parts.query, keep_blank_values=True))
    return DeviceURL(url, scheme, parts.netloc, parts.path, opts)


def open_url(url: str, *, device_id: str | None = None) -> Device:
    """Build (not yet open) the device a URL names. Each backend exposes
    `device_from_url(parsed: DeviceURL, device_id: str) -> Device` and rejects
    options it does not know with a `DeviceError` listing the ones it does."""
    parsed = parse_device_url(url)
    mod = importlib.import_module(BACKENDS[parsed.scheme.split("+", 1)[0]])
    return mod.device_from_url(parsed, device_id or url)
