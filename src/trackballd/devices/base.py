"""The one small interface every input backend implements, and reconnection around it.

A `Device` is opened, read and closed from one thread (hidapi and pyserial
block). `read()` drains every report that is pending and returns the decoded
readings (possibly none when `timeout_s` passes with no data); it raises
`DeviceLost` when the hardware went away. `ReconnectingSource` turns that into
`DeviceStatus` readings (`lost`, then `connected` again) with backoff, so the
pipeline's pose is never touched by an unplug.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from ..errors import DeviceError, DeviceLost, UnsupportedDevice
from .readings import DeviceInfo, DeviceStatus, Reading, Status

if TYPE_CHECKING:  # (hotplug's sockets are imported where a watcher is opened)
    from .hotplug import HotplugWatcher

log = logging.getLogger(__name__)


@runtime_checkable
class Device(Protocol):
    """An input source. Backends: hid, serial, simulated, replay."""

    @property
    def info(self) -> DeviceInfo: ...

    def open(self) -> None:
        """Acquire the hardware. Raises `DeviceError` with a message that says what to do."""

    def read(self, timeout_s: float) -> list[Reading]:
        """Everything pending (or [] after `timeout_s`); raises `DeviceLost` on unplug."""

    def close(self) -> None:
        """Release; idempotent."""


@runtime_checkable
class BufferedDevice(Protocol):
    """A device whose OS queue holds at most `report_buffer` reports and drops the rest
    (hidraw: 63), with a running count of the `reports` it has read."""

    report_buffer: int
    reports: int


class Clock(Protocol):
    def monotonic_ns(self) -> int: ...
    def sleep(self, seconds: float) -> None: ...


class SystemClock:
    """The real clock; tests pass their own."""

    # The builtins themselves, not methods that call them: the coalescing reads the clock
    # on every batch's way to the client, where a Python call costs ~1 us with the caches
    # cold (bench/results/daemon.md).
    monotonic_ns = staticmethod(time.monotonic_ns)
    sleep = staticmethod(time.sleep)


class Backoff:
    """Exponential reconnect delays: initial, x2 each try, capped.

    The cap is 0.5 s so a device plugged back in is read again within 1 s however long
    it was away; an open attempt on a missing device costs microseconds.
    """

    def __init__(self, initial_s: float = 0.05, maximum_s: float = 0.5) -> None:
        self.initial_s = initial_s
        self.maximum_s = maximum_s
        self._next = initial_s

    def next_delay(self) -> float:
        d = self._next
        self._next = min(self.maximum_s, self._next * 2.0)
        return d

    def reset(self) -> None:
        self._next = self.initial_s


HOTPLUG_POLL_S = 2.0
"""With a hotplug watcher, the slow poll that still looks for the device in case an
event was missed (a device whose node appears in a subsystem nobody named, say).
`TRACKBALLD_HOTPLUG_POLL_S` in the environment overrides it; 0 turns the watcher off
(polling with the backoff, as without one)."""


def _hotplug_poll_s() -> float:
    raw = os.environ.get("TRACKBALLD_HOTPLUG_POLL_S", "")
    try:
        v = float(raw) if raw else HOTPLUG_POLL_S
    except ValueError:
        log.warning("TRACKBALLD_HOTPLUG_POLL_S=%r is not a number; using %s", raw, HOTPLUG_POLL_S)
        return HOTPLUG_POLL_S
    return v if v >= 0 else HOTPLUG_POLL_S


HOTPLUG_SETTLE_S = 2.0
"""After an add event, reopen attempts follow the backoff (50 ms doubling) for this long
before the source goes back to waiting: a node can be announced while its driver is
still probing (seen in the kernel tier), or before udevd has granted access."""

STABLE_S = 5.0
"""A device counts as back (the backoff starts again from its first delay) only after it
has stayed open this long: one that opens and then fails at once keeps backing off."""

# A coalescing window up to this long is slept out plainly (`_wait_window`).
_SHORT_WAIT_S = 0.002


class ReconnectingSource:
    """Reads a device forever: `lost` on failure, reopen with backoff, `connected` again.

    `factory` builds a fresh `Device` for each attempt (a re-enumeration for
    HID, a reopen for serial). Iterate `readings()` from the device's thread;
    call `stop()` from anywhere.

    Logging says what changed: the first failure to open (and each different
    reason) at INFO, once more when the retries reach their steady pace, repeats
    at DEBUG, and on success how many attempts it took.
    Hotplug: a device that names the kernel subsystems its nodes live in
    (`hotplug_subsystems`, e.g. ("hidraw",)) is waited for on a `HotplugWatcher`
    (devices/hotplug.py: udev or kernel uevents): an `add` there reopens at once
    (but never sooner after the previous attempt than the backoff delay, so a burst
    of events cannot spin), with a slow poll every `hotplug_poll_s` as a safety net.
    Without a watcher (none can be opened, the device names no subsystems, a test's
    clock, `hotplug=None`) it polls with the backoff as before.

    A `BufferedDevice` (hidraw) is drained often enough that its OS queue never
    fills: the coalescing window is cut to the time the device takes to send half
    its `report_buffer`, at its observed report rate.
    """

    def __init__(
        self,
        factory: Callable[[], Device],
        device_id: str,
        *,
        backoff: Backoff | None = None,
        clock: Clock | None = None,
        read_timeout_s: float = 0.1,
        coalesce_s: float = 0.0,
        hotplug: Callable[[tuple[str, ...]], HotplugWatcher | None] | str | None = "auto",
        hotplug_poll_s: float | None = None,
    ) -> None:
        self.factory = factory
        self.device_id = device_id
        self.backoff = backoff or Backoff()
        self.clock: Clock = clock or SystemClock()
        self.read_timeout_s = read_timeout_s
        # Batches closer together than this are merged (see _read_coalesced).
        self._coalesce_ns = round(coalesce_s * 1e9)
        self._stop = threading.Event()
        self._seq = 0
        self.device: Device | None = None
        self.reconnects = 0
        self._last_yield_ns = 0
        self._next_due_ns = 0
        self._busy = False  # batches are coming faster than one per coalesce window
        self._pending_lost: DeviceLost | None = None
        # Observed report rate of a BufferedDevice: (reports, t_ns) at the last sample,
        # and the shortest ns per report seen recently (decays toward slower rates).
        self._mark: tuple[int, int] | None = None
        self._ns_per_report = 0.0
        self._buffered: tuple[Device, bool] | None = None  # (device, is a BufferedDevice)
        # "auto": the system's watcher, on the real clock only (a test's virtual clock
        # cannot be woken by the kernel).
        poll_s = _hotplug_poll_s() if hotplug_poll_s is None else hotplug_poll_s
        if hotplug == "auto":
            from .hotplug import open_watcher  # (sockets: not for what has no device)

            real = isinstance(self.clock, SystemClock)
            hotplug = open_watcher if real and poll_s > 0 else None
        assert not isinstance(hotplug, str), hotplug
        self._open_watcher = hotplug
        self.hotplug_poll_s = poll_s
        self._subsystems: tuple[str, ...] = ()  # of the device, once one was built
        self.watcher: HotplugWatcher | None = None
        self.hotplug_wakeups = 0  # reopen attempts an event started

    def stop(self) -> None:
        self._stop.set()
        w = self.watcher
        if w is not None:
            w.wake()

    def _watch(self, dev: Device | None = None) -> None:
        """Open the watcher for the device's subsystems before the next attempt (on a
        loss: before the retry's enumeration), so an add after it is queued, not missed."""
        if dev is not None and not self._subsystems:
            self._subsystems = tuple(getattr(dev, "hotplug_subsystems", ()))
        if self.watcher is not None or self._open_watcher is None:
            return
        subs = self._subsystems
        if subs:
            try:
                self.watcher = self._open_watcher(subs)
            except Exception as e:  # a watcher is an optimisation: poll instead
                log.debug("%s: no hotplug watcher (%s)", self.device_id, e)

    def _unwatch(self) -> None:
        w, self.watcher = self.watcher, None
        if w is not None:
            w.close()

    def _wait_hotplug(
        self, w: HotplugWatcher, delay: float, last_try_ns: int, *, settling: bool
    ) -> str | None:
        """Until an add event (then no sooner than `delay` after the last attempt), the
        safety-net poll (`delay` while `settling` after an event), or stop(): the event's
        description, "" for the poll, None for stop.
        """
        if self._stop.is_set():  # stop() came before the watcher existed to be woken
            return None
        timeout = delay if settling else max(delay, self.hotplug_poll_s)
        # Other devices' events (an input node, a module load: a desktop has many) wake
        # the select too but match nothing: wait on for the rest of the time, not try.
        # Real time, as the select's own timeout is.
        deadline = time.monotonic() + timeout
        while True:
            evs = w.wait(timeout)
            if self._stop.is_set():
                return None
            if evs:
                break
            timeout = deadline - time.monotonic()
            if timeout <= 0.0:
                return ""
        ev = evs[0]
        due_ns = last_try_ns + round(delay * 1e9)
        now = self.clock.monotonic_ns()
        if now < due_ns and self._wait((due_ns - now) / 1e9):
            return None
        return ev.describe()

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    def _status(self, status: Status, detail: str) -> DeviceStatus:
        self._seq += 1
        return DeviceStatus(
            status, detail, t_ns=self.clock.monotonic_ns(), seq=self._seq, device_id=self.device_id
        )

    def _wait(self, seconds: float) -> bool:
        """Sleep on the source's clock; True when stop() was called (it ends a real wait)."""
        if isinstance(self.clock, SystemClock):
            return self._stop.wait(seconds)
        self.clock.sleep(seconds)
        return self._stop.is_set()

    def _wait_window(self, seconds: float) -> bool:
        """`_wait` for a coalescing window: a plain sleep when it is short, since
        `Event.wait` costs several us of Python a call, once per batch, and a stop() then
        waits at most `_SHORT_WAIT_S` for the sleep to end."""
        if seconds <= _SHORT_WAIT_S and type(self.clock) is SystemClock:
            time.sleep(seconds)
            return self._stop.is_set()
        return self._wait(seconds)

    def _window_ns(self, dev: Device) -> int:
        """The coalescing window for this device now: `coalesce_s`, or less for a device
        that would otherwise overflow its OS queue within one window."""
        c = self._coalesce_ns
        buffered = self._buffered
        if buffered is None or buffered[0] is not dev:
            # Once per opened device: isinstance on a runtime Protocol costs microseconds,
            # a tenth of a reading's whole way to the client.
            buffered = self._buffered = (dev, isinstance(dev, BufferedDevice))
        if not buffered[1]:
            return c
        bdev: BufferedDevice = dev  # type: ignore[assignment]  # checked just above
        if bdev.report_buffer <= 0:
            return c
        now, n = self.clock.monotonic_ns(), bdev.reports
        if self._mark is not None:
            dn, dt = n - self._mark[0], now - self._mark[1]
            if dn > 0 and dt > 0:
                rate = dt / dn
                # React at once to a faster device, slowly to a slower one.
                old = self._ns_per_report
                self._ns_per_report = rate if old <= 0 or rate < old else old + (rate - old) / 8
        self._mark = (n, now)
        if self._ns_per_report <= 0:
            return c
        return min(c, int(self._ns_per_report * (bdev.report_buffer // 2)))

    def _read_coalesced(self, dev: Device) -> list[Reading]:
        """One batch, at most one per `coalesce_s` while the device is busy.

        A batch that comes within half a window of the previous one (a device
        reporting faster than 2/coalesce_s; half, so one reporting once a window is
        never held for its jitter) is held until a window after the previous batch (or
        after its own first reading, if later), merged with everything the device has
        by then, and the source turns *busy*.
        While busy it sleeps out each window first and then takes all that is pending
        in one read: one wakeup per window, here and in the consumer, however fast the
        device (8 kHz costs 1/coalesce_s wakeups a second, not 8000). A read that then
        has to wait for data means the burst is over, and the next batch is passed on
        as soon as it comes. Windows are measured from the newest reading handed on,
        so a device on a fixed schedule is drained just as a reading falls due.
        """
        c = self._coalesce_ns
        if c <= 0:
            return dev.read(self.read_timeout_s)
        c = self._window_ns(dev)
        if self._busy:
            now = self.clock.monotonic_ns()
            if now < self._next_due_ns and self._wait_window((self._next_due_ns - now) / 1e9):
                return []
        batch = dev.read(self.read_timeout_s)
        now = self.clock.monotonic_ns()
        if not batch:
            self._busy = False
            return batch
        if self._busy:
            if now - self._next_due_ns > c // 2:  # the read waited: nothing was pending
                self._busy = False
        elif now < self._last_yield_ns + c // 2:
            due = self._last_yield_ns + c
            first = batch[0].t_ns
            if now - c < first <= now:  # stamped on this clock (not a test's virtual one)
                due = max(due, first + c)
            if not self._wait_window((due - now) / 1e9):
                try:
                    batch.extend(dev.read(0.0))
                except DeviceLost as e:
                    self._pending_lost = e  # deliver what is held first, then the loss
            self._busy = True
            now = self.clock.monotonic_ns()
        newest = batch[-1].t_ns
        self._last_yield_ns = now
        self._next_due_ns = (newest if now - c < newest <= now else now) + c
        return batch

    def readings(self) -> Iterator[list[Reading]]:
        """Batches of readings; status changes arrive as `DeviceStatus` in the batches."""
        try:
            yield from self._loop()
        finally:
            self._unwatch()

    def _loop(self) -> Iterator[list[Reading]]:
        ever_connected = False
        waiting_said = False
        failures = 0  # open attempts since the device was last open
        last_reason = ""
        prev_delay = 0.0
        hotplug_said = False
        woken_by = ""  # the hotplug event that started these attempts, if one did
        event_ns = settle_until_ns = -(1 << 62)
        while not self._stop.is_set():
            tried_ns = self.clock.monotonic_ns()
            try:
                dev = self.factory()
                self._watch(dev)
                dev.open()
            except UnsupportedDevice as e:
                # Retrying cannot help: the device is there but we cannot decode it.
                log.error("%s: %s", self.device_id, e)
                yield [self._status(Status.LOST, f"unsupported: {e}")]
                return
            except (DeviceError, OSError) as e:
                # An OSError out of an open is the device's I/O failing (sysfs or a node
                # going in the middle of an unplug), not a bug to end the reader thread on.
                failures += 1
                delay = self.backoff.next_delay()
                reason = str(e) if isinstance(e, DeviceError) else f"{type(e).__name__}: {e}"
                w = self.watcher
                if w is not None:
                    if not ever_connected and not waiting_said:
                        waiting_said = True
                        log.warning("%s: cannot open (%s); waiting for it", self.device_id, reason)
                    elif reason != last_reason:
                        log.info("%s: cannot open (%s)", self.device_id, reason)
                    else:
                        log.debug(
                            "%s: still cannot open (%s) after %s",
                            self.device_id,
                            reason,
                            woken_by or "the poll",
                        )
                    last_reason = reason
                    if not hotplug_said:
                        hotplug_said = True
                        log.info(
                            "%s: waiting for the device (hotplug: %s; a look every %.0f s too)",
                            self.device_id,
                            w.name,
                            self.hotplug_poll_s,
                        )
                    settling = self.clock.monotonic_ns() < settle_until_ns
                    woke = self._wait_hotplug(w, delay, tried_ns, settling=settling)
                    if woke is None:
                        return
                    if woke:
                        now = self.clock.monotonic_ns()
                        if now - event_ns > round(HOTPLUG_SETTLE_S * 1e9):
                            self.backoff.reset()  # the first event after a quiet spell
                        event_ns, settle_until_ns = now, now + round(HOTPLUG_SETTLE_S * 1e9)
                        woken_by = woke
                        self.hotplug_wakeups += 1
                    elif not settling:
                        woken_by = ""  # the safety-net poll
                    continue
                if not ever_connected and not waiting_said:
                    # Once at WARNING, so that even -q says the device is awaited, not
                    # silently absent (a wrong VID:PID, an unplugged cable).
                    waiting_said = True
                    last_reason = reason
                    log.warning("%s: cannot open (%s); waiting for it", self.device_id, reason)
                elif reason != last_reason:
                    log.info(
                        "%s: cannot open (%s); retrying in %.2fs", self.device_id, reason, delay
                    )
                    last_reason = reason
                elif delay >= self.backoff.maximum_s > prev_delay:
                    # The one other change worth a line: the retries have reached their pace.
                    log.info(
                        "%s: cannot open (%s); retrying in %.2fs from now on, quietly",
                        self.device_id,
                        reason,
                        delay,
                    )
                else:
                    log.debug("%s: still cannot open; retrying in %.2fs", self.device_id, delay)
                prev_delay = delay
                if self._wait(delay):
                    return
                continue
            self.device = dev
            self._busy = False  # a reopened device starts as a new one: passed on at once
            self._mark, self._ns_per_report = None, 0.0
            opened_ns = self.clock.monotonic_ns()
            tries = f" after {failures + 1} attempts" if failures else ""
            if woken_by:
                tries += f", on hotplug event {woken_by}"
            woken_by = ""
            settle_until_ns = -(1 << 62)  # a new outage waits for a new event
            self._unwatch()  # while the device is open, events would only pile up
            if ever_connected:
                self.reconnects += 1
                log.info("%s: reconnected (%s)%s", self.device_id, dev.info.name, tries)
            else:
                log.info("%s: opened %s%s", self.device_id, dev.info.name, tries)
            ever_connected = True
            failures, last_reason, prev_delay = 0, "", 0.0
            yield [self._status(Status.CONNECTED, dev.info.name)]
            retry_in = 0.0
            try:
                while not self._stop.is_set():
                    batch = self._read_coalesced(dev)
                    if batch:
                        yield batch
                    if self._pending_lost is not None:
                        lost, self._pending_lost = self._pending_lost, None
                        raise lost
            except DeviceLost as e:
                self._watch()
                log.warning("%s: lost (%s)", self.device_id, e)
                yield [self._status(Status.LOST, str(e))]
                up_s = (self.clock.monotonic_ns() - opened_ns) / 1e9
                if up_s >= STABLE_S:
                    self.backoff.reset()  # it was fine for a while: look again at once
                else:
                    retry_in = self.backoff.next_delay()  # opens, then fails: do not spin
                    log.debug(
                        "%s: it was up only %.2f s; reopening in %.2f s",
                        self.device_id,
                        up_s,
                        retry_in,
                    )
            finally:
                dev.close()
                self.device = None
            if retry_in and self._wait(retry_in):
                return
