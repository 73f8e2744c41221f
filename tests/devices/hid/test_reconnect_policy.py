"""ReconnectingSource's policy with the HID backend: log changes only, back off a device
that opens and then fails, start the backoff again only after the device stayed up."""

from __future__ import annotations

import logging

from trackballd.devices.base import STABLE_S, Backoff, ReconnectingSource
from trackballd.devices.hid import backend as B
from trackballd.devices.readings import DeviceStatus, Status
from trackballd.errors import DeviceLost

from .fakehid import FakeApi, FakeClock, from_recording

NS = 1_000_000_000


def mouse(path: str = "/dev/hidraw0"):
    return from_recording(
        "descriptors/logitech_m105_usb_optical_mouse_046d_c077.rdesc", path, [(1, 2)]
    )


def test_a_missing_device_is_logged_once_not_every_attempt(caplog):
    dev = mouse()
    dev.plugged = False
    api = FakeApi([dev])
    attempts = 40

    def on_sleep(n: int) -> None:
        if n == attempts:
            dev.plugged = True

    clock = FakeClock(on_sleep)
    src = ReconnectingSource(B.factory_for("hid://046d:c077", "m", api=api), "m", clock=clock)
    with caplog.at_level(logging.DEBUG, logger="trackballd.devices.base"):
        for batch in src.readings():
            if any(isinstance(r, DeviceStatus) and r.status is Status.CONNECTED for r in batch):
                src.stop()
    infos = [r for r in caplog.records if r.levelno >= logging.INFO]
    # the first failure, the retries reaching their pace, and the open: not 40 lines
    assert len(infos) == 3
    assert infos[0].getMessage().startswith("m: cannot open (no HID device 046d:c077")
    assert infos[1].getMessage().endswith("retrying in 0.50s from now on, quietly")
    assert infos[2].getMessage().startswith("m: opened ")
    assert f"after {attempts + 1} attempts" in infos[-1].getMessage()
    assert max(clock.sleeps) == src.backoff.maximum_s  # it kept trying, at the cap


class FailingAfterOpen:
    """Opens fine, then the first read fails (a node that is there but broken)."""

    def __init__(self, clock: FakeClock, up_s: float = 0.0) -> None:
        self.clock = clock
        self.up_s = up_s
        self.info = B.DeviceInfo("f", "flaky", "relative")

    def open(self) -> None:
        pass

    def read(self, timeout_s: float) -> list:
        self.clock.t += round(self.up_s * NS)  # how long it worked before failing
        raise DeviceLost("read failed")

    def close(self) -> None:
        pass


def _lost_cycles(clock: FakeClock, up_s: list[float]) -> list[float]:
    """Run one cycle per entry (the device stays up that long, then fails); the sleeps."""
    devs = iter(up_s)
    src = ReconnectingSource(
        lambda: FailingAfterOpen(clock, next(devs)), "f", clock=clock, backoff=Backoff(0.05, 0.5)
    )
    lost = 0
    for batch in src.readings():
        lost += sum(1 for r in batch if isinstance(r, DeviceStatus) and r.status is Status.LOST)
        if lost == len(up_s):
            src.stop()
            break
    return clock.sleeps


def test_a_device_that_opens_then_fails_backs_off():
    sleeps = _lost_cycles(FakeClock(), [0.0] * 6)
    assert sleeps == [0.05, 0.1, 0.2, 0.4, 0.5]  # not a spin, not a reset on each open


def test_the_backoff_starts_again_only_after_the_device_stayed_up():
    sleeps = _lost_cycles(FakeClock(), [0.0, 0.0, 0.0, STABLE_S + 1, 0.0, 0.0])
    # three quick failures back off; the long session resets; then from the start again
    assert sleeps == [0.05, 0.1, 0.2, 0.05]


class VanishingSysfs:
    """A device whose open reads sysfs as the node goes: the first opens fail with the
    OSError the filesystem gives (the kernel tier's hotplug burst crashed the evdev
    reader thread on a `device/driver` link gone between its check and its readlink)."""

    def __init__(self, fails: list[int]) -> None:
        self.fails = fails
        self.info = B.DeviceInfo("v", "vanishing", "relative")

    def open(self) -> None:
        if self.fails:
            self.fails.pop()
            raise FileNotFoundError(2, "No such file or directory", "/sys/class/input/event1")

    def read(self, timeout_s: float) -> list:
        return []

    def close(self) -> None:
        pass


def test_an_oserror_out_of_an_open_is_a_failed_open_to_retry_not_a_crash(caplog):
    fails = [1, 1]
    src = ReconnectingSource(lambda: VanishingSysfs(fails), "v", clock=FakeClock())
    statuses = []
    with caplog.at_level(logging.INFO, logger="trackballd.devices.base"):
        for batch in src.readings():
            statuses += [r.status for r in batch if isinstance(r, DeviceStatus)]
            if Status.CONNECTED in statuses:
                src.stop()
    assert statuses[-1] is Status.CONNECTED and not fails
    said = [r.getMessage() for r in caplog.records]
    assert any("cannot open (FileNotFoundError: [Errno 2]" in m for m in said), said
