"""Hotplug through the kernel's uevents: the watchers, and the daemon reconnecting.

The guest has no udevd, so the daemon's watcher is the kernel's uevent socket (the
fallback `open_watcher` picks without udevd). The proof that an event, not the
safety-net poll, reopened the device is the timing: the poll is pushed out to 600 s.

The daemon here is `trackballd run`'s own `Daemon`, configured by the command's own
parser and loader, run in this process (a new interpreter costs ~15 s under TCG);
tests/kernel/test_daemon.py runs the real command as a subprocess.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from pathlib import Path

from trackballd.cli import daemon_cmds
from trackballd.cli.main import build_parser
from trackballd.daemon import Daemon
from trackballd.devices.hotplug import HotplugWatcher, KernelUevents, UdevMonitor
from trackballd.stream.client import PoseClient

from .conftest import data_files

M90 = next(f for f in data_files("descriptors") if f.id.startswith("logitech_m90_"))


def test_watchers_see_the_nodes_of_a_new_device(make_uhid) -> None:
    """Both event sources without udevd: our socket and pyudev's monitor on the same
    kernel group (the daemon uses pyudev only when udevd runs)."""
    subs = ("hidraw", "input")
    watchers = [
        HotplugWatcher(KernelUevents(), subs),
        HotplugWatcher(UdevMonitor(subs, source="kernel"), subs),
    ]
    try:
        make_uhid(M90).create()
        for w in watchers:
            seen: set[str] = set()
            deadline = time.monotonic() + 30
            while seen != {"hidraw", "input/event"}:
                assert time.monotonic() < deadline, (w.name, seen)
                for ev in w.wait(1.0):
                    assert ev.action == "add", ev
                    seen.add(ev.devname.rstrip("0123456789"))
    finally:
        for w in watchers:
            w.close()


class InlineDaemon(logging.Handler):
    """The log lines of a daemon running in this process, as `start_daemon` gives a
    subprocess's (same format), and a wait for one of them."""

    def __init__(self, socket: Path) -> None:
        super().__init__(logging.DEBUG)
        self.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        self.socket = socket
        self.log_lines: list[str] = []
        self.finished = False
        self._cv = threading.Condition()

    def emit(self, record: logging.LogRecord) -> None:
        line = self.format(record) + "\n"
        with self._cv:
            self.log_lines.append(line)
            self._cv.notify_all()

    def end(self) -> None:
        with self._cv:
            self.finished = True
            self._cv.notify_all()

    def wait_log(self, needle: str, timeout: float = 10.0) -> str:
        with self._cv:
            self._cv.wait_for(
                lambda: self.finished or any(needle in ln for ln in self.log_lines), timeout
            )
            hit = [ln for ln in self.log_lines if needle in ln]
        if not hit:
            raise AssertionError(
                f"daemon never logged {needle!r}; log:\n" + "".join(self.log_lines)
            )
        return hit[-1]


def run_daemon_inline(tmp_path: Path, args: list[str], body) -> None:
    """`trackballd run ARGS` on this (the main) thread, where its signal handlers can be
    installed, and `body(daemon)` on another; stopped as SIGTERM would stop it."""
    cfg = tmp_path / "config.toml"
    cfg.write_text("")
    sock = tmp_path / "tb.sock"
    ns = build_parser().parse_args(["run", "--config", str(cfg), "--socket", str(sock), *args])
    daemon = Daemon(daemon_cmds.load(ns), follow_log_level=False)
    d = InlineDaemon(sock)
    root = logging.getLogger()
    old_level = root.level
    root.addHandler(d)
    root.setLevel(logging.DEBUG)  # -vv
    failed: list[BaseException] = []

    def worker() -> None:
        try:
            d.wait_log("running:", 120)
            body(d)
        except BaseException as e:
            failed.append(e)
        finally:
            loop = daemon._loop
            if loop is not None and not d.finished:
                loop.call_soon_threadsafe(daemon.stop)

    t = threading.Thread(target=worker, name="test body")
    try:
        t.start()
        try:
            asyncio.run(daemon.run())
        finally:
            d.end()
            t.join(60)
    finally:
        root.removeHandler(d)
        root.setLevel(old_level)
    if failed:
        raise failed[0]
    assert not t.is_alive(), "the daemon stopped while the test was still running"


def _status(client: PoseClient, url: str) -> str:
    st = client.status.get(url)
    return st.status if st is not None else ""


def _until(client: PoseClient, cond, timeout: float, what: str):
    """Until `cond()` is true, reading poses meanwhile (the pause is the client's recv)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        client.recv(timeout=0.05)
        if got := cond():
            return got
    raise AssertionError(f"no {what} within {timeout:.0f} s; status {client.status}")


def _lines(d, url: str, needle: str) -> list[str]:
    return [ln for ln in list(d.log_lines) if f"{url}: " in ln and needle in ln]


URLS = {"hid://046d:c05a": "hidraw", "evdev://046d:c05a": "input/event"}


def test_daemon_reopens_on_the_add_event(make_uhid, tmp_path, monkeypatch) -> None:
    """One daemon reads the same uhid mouse through both backends. Its safety-net poll
    is pushed out to 10 minutes: every reconnect here is an event's doing."""
    monkeypatch.setenv("TRACKBALLD_HOTPLUG_POLL_S", "600")
    monkeypatch.setenv("HOME", str(tmp_path))  # no user config leaks in
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    first = make_uhid(M90)
    first.create()
    args = [a for url in URLS for a in ("--device", url)]
    run_daemon_inline(tmp_path, args, lambda d: _reopens(d, first, make_uhid))


def _reopens(d: InlineDaemon, first, make_uhid) -> None:
    with PoseClient(d.socket, backoff_s=(0.02, 0.2)) as client:
        client.connect(timeout=60)

        def all_status(want: str) -> bool:
            # "stale": open but silent (this mouse sends nothing unless moved)
            ok = {"connected", "stale"} if want == "connected" else {want}
            return all(_status(client, url) in ok for url in URLS)

        _until(client, lambda: all_status("connected"), 60, "'connected'")
        first.destroy()
        _until(client, lambda: all_status("lost"), 60, "'lost'")
        for url in URLS:
            d.wait_log(
                f"{url}: waiting for the device (hotplug: kernel uevents; a look every 600 s",
                60,
            )

        # A burst of plugs and unplugs: whatever the daemon catches of it, it tries
        # to open no more often than the events and its backoff allow.
        before = {url: len(_lines(d, url, "cannot open")) for url in URLS}
        t0 = time.monotonic()
        for _ in range(3):
            u = make_uhid(M90)
            u.create()
            u.destroy()

        def waiting(url: str) -> bool:
            """Lost again and back to waiting: its newest line is a failed open."""
            mine = _lines(d, url, "")
            lost = [i for i, ln in enumerate(mine) if ": lost (" in ln]
            tried = [i for i, ln in enumerate(mine) if "cannot open" in ln]
            ups = [i for i, ln in enumerate(mine) if "reconnected" in ln]
            return bool(lost and tried) and tried[-1] > lost[-1] > max(ups, default=-1)

        def settled() -> bool:  # every open it got during the burst is lost again
            return all(waiting(url) for url in URLS)

        _until(client, settled, 60, "the end of the burst")
        burst_s = time.monotonic() - t0
        for url in URLS:
            tried = len(_lines(d, url, "cannot open")) - before[url]
            print(f"{url}: {tried} failed opens during a {burst_s:.1f} s burst (TCG)")
            # Per create: one wake per drain of its adds (hidraw0; mouse0, event1), then
            # retries on the backoff for 2 s (<= 6). A reopen that spun: thousands.
            assert tried <= 3 * 8 + 2, (url, tried, burst_s)

        # An event's retries run on the backoff for 2 s after it: wait until they are
        # over (no failed open for 3 s), so the next reconnect can only be the add's.
        seen, quiet_since = len(_lines(d, "", "cannot open")), time.monotonic()
        while time.monotonic() - quiet_since < 3.0:
            client.recv(timeout=0.05)
            now_seen = len(_lines(d, "", "cannot open"))
            if now_seen != seen:
                seen, quiet_since = now_seen, time.monotonic()
        n = {url: len(_lines(d, url, "reconnected")) for url in URLS}
        make_uhid(M90).create()
        named = []
        for url, node in URLS.items():
            what = f"{url} reconnect"
            # Within 60 s while the safety-net poll is 600 s away: the add's doing.
            line = _until(client, lambda u=url: _lines(d, u, "reconnected")[n[u] :], 60, what)
            named += [f"on hotplug event add {node}" in line[0]]
            print(line[0])
        # Both reconnected within 60 s with the poll 600 s away, so an event did it. The
        # line names the event only when the attempt it started is the one that opened;
        # when the node comes before its driver is bound, a retry opens it and the
        # line does not say why (a logging gap noted in the closing note).
        print("reconnect lines naming the event:", named)
        _until(client, lambda: all_status("connected"), 60, "'connected'")
