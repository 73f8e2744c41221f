"""The asyncio service: devices -> pipeline -> publishers.

Threads: one per device (hidapi and pyserial block), each running a
`ReconnectingSource`. With the pose stream as the only output a device thread
processes its own batches (the direct path: feed, record, write the newest pose
to the clients, that pose first when the pipeline knows it before feeding);
otherwise it hands whole batches to the loop. One lock around the `Pipeline`
gives poses one total order, deterministically, whatever the devices' timing.
Wakeups are coalesced: a device thread schedules at most one drain callback
while one is pending, so 8 kHz input costs far fewer than 8000 loop wakeups a
second.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import logging
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..config import Config, DeviceEntry, OpentrackOutput, SpnavOutput, diff_devices
from ..controller import EYE_TARGET, Pipeline, Pose
from ..devices.base import ReconnectingSource
from ..devices.formats.logfile import ControlRecord, LogWriter
from ..devices.readings import Contacts, DeviceStatus, Reading, RelativeMotion, Status, Tick
from ..devices.urls import open_url
from ..errors import ConfigError, RecordingError, TrackballdError
from ..geometry import RigTForm
from ..record.configjson import pipeline_config_to_json
from ..record.recorder import (
    config_control,
    mode_control,
    nav_control,
    pose_record,
    recording_path,
    reset_control,
    target_control,
    viewport_control,
)
from ..stream import protocol as P
from ..stream.opentrack import OpenTrackOutput
from ..stream.server import PoseServer

log = logging.getLogger("trackballd.daemon")

DEFAULT_DEVICE = "sim://demo"
RECORD_FLUSH_NS = 20_000_000


_PR_SET_TIMERSLACK = 29
TIMER_SLACK_NS = 1000


def tighten_timer_slack(ns: int = TIMER_SLACK_NS) -> bool:
    """Let this thread's timed sleeps end within `ns` of their deadline (Linux).

    The default slack is 50 us: the kernel may fire a sleeper's timer that late to
    batch wakeups, which is half a reading at 8 kHz. Threads started afterwards
    inherit the setting, so the daemon sets it once before starting its readers.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


# os.sched_yield is POSIX; elsewhere the client just waits for the feeding.
_yield: Callable[[], None] = getattr(os, "sched_yield", lambda: None)

DAEMON_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def block_daemon_signals() -> None:
    """In a reader thread: leave the daemon's signals to the main thread.

    A signal delivered to a thread blocked in hidapi's poll() makes it fail with
    EINTR, which hidapi reports as a read error: an unplug that never happened."""
    with contextlib.suppress(AttributeError, OSError):  # no pthread_sigmask off POSIX
        signal.pthread_sigmask(signal.SIG_BLOCK, DAEMON_SIGNALS)


@dataclass
class DeviceStats:
    readings: int = 0
    started_ns: int = field(default_factory=time.monotonic_ns)
    last_t_ns: int = 0
    status: str = "starting"
    stale: bool = False
    # The newest motion reading was relative (or a touchpad's contacts): a mouse or
    # trackball at rest sends nothing, nor does a touchpad nobody touches, so silence
    # means idle, not stale.
    relative: bool = False


@dataclass
class _Runner:
    entry: DeviceEntry
    source: ReconnectingSource
    stats: DeviceStats = field(default_factory=DeviceStats)
    thread: threading.Thread = field(init=False)  # reads for this runner: made right after


def config_meta(config: Config, pipeline: Pipeline) -> dict[str, Any]:
    """What a recording's header says about the run (enough to replay it exactly)."""
    return {
        "producer": "trackballd run",
        "devices": [{"id": d.device_id, "url": d.url} for d in config.devices],
        "pipeline_config": pipeline_config_to_json(pipeline.config),
    }


def reload_notes(old: Config, new: Config) -> list[str]:
    """What a reload from `old` to `new` cannot apply live, one line per key.

    Applied live: `[[devices]]`, profiles, the scene, `daemon.log_level`,
    `daemon.stale_after_ms`, `[outputs.opentrack]`, `[outputs.spnav]`."""
    notes = []
    for key in ("socket", "record", "record_overwrite"):
        if getattr(old.daemon, key) != getattr(new.daemon, key):
            notes.append(f"daemon.{key}: changed; takes effect at the next restart")
    if old.daemon.coalesce_us != new.daemon.coalesce_us:
        notes.append(
            "daemon.coalesce_us: changed; applies to devices opened from now on "
            "(the others at the next restart)"
        )
    for key in ("tcp", "token"):
        if getattr(old.outputs.stream, key) != getattr(new.outputs.stream, key):
            notes.append(f"outputs.stream.{key}: changed; takes effect at the next restart")
    for section in ("websocket", "osc"):
        if getattr(old.outputs, section) != getattr(new.outputs, section):
            notes.append(f"outputs.{section}: changed; takes effect at the next restart")
    return notes


class Daemon:
    """`trackballd run`. Build with a loaded `Config`; `await run()` until stopped.

    `reload` is called on SIGHUP and returns the new `Config` (raising
    `ConfigError` keeps the running one). With `follow_log_level` a reload applies
    `daemon.log_level` to the root logger.
    """

    def __init__(
        self,
        config: Config,
        *,
        reload: Callable[[], Config] | None = None,
        follow_log_level: bool = True,
    ) -> None:
        if not config.devices:
            config = config.model_copy(update={"devices": [DeviceEntry(url=DEFAULT_DEVICE)]})
        self.config = config
        self._reload = reload
        self._reloading: asyncio.Task[None] | None = None
        self._follow_log_level = follow_log_level  # False: -v/-q set the level
        self.pipeline = Pipeline(config.pipeline_config())
        self.server: PoseServer | None = None
        self.opentrack: OpenTrackOutput | None = None
        self.spnav: Any = None
        self.web: Any = None  # stream.webserver.WebServer, imported only when enabled
        self.osc: Any = None  # stream.osc.OscOutput, likewise
        self.recorder: LogWriter | None = None
        self.runners: dict[str, _Runner] = {}
        self._queue: deque[list[Reading]] = deque()
        self._wake_pending = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopping: asyncio.Event | None = None
        self._buttons: dict[str, int] = {}
        # Poses computed in the current drain: each target's newest, and how many it replaced.
        self._latest: dict[int, Pose] = {}
        self._superseded: dict[int, int] = {}
        self.skipped_readings = 0
        # The pipeline, the recorder and the drain state: taken by whichever thread
        # processes readings (a device thread on the direct path, else the loop) and by
        # the loop's controls, reload and housekeeping, so poses keep one total order.
        self._lock = threading.RLock()
        # Direct path: a device thread computes its batch's poses and writes them to the
        # pose stream's clients itself (PoseServer.publish_now), without waking the loop.
        # The web page's, OSC's and opentrack's code is loop-only: with one of them on,
        # each target's newest pose waits for them in `_for_loop` (latest wins,
        # superseded counted) and the loop is asked once to send them; with spnav on
        # (it follows every button edge), every batch goes through the loop (_push ->
        # _drain). TRACKBALLD_DIRECT_PATH=0 turns it off (benchmarks compare the two; a
        # way to bisect a problem).
        self.direct = os.environ.get("TRACKBALLD_DIRECT_PATH", "1") != "0"
        self._for_loop: dict[int, tuple[Pose, int]] = {}  # target -> (newest, superseded)
        self._for_loop_asked = False
        self.direct_batches = 0  # batches a device thread processed (the rest: the loop)
        # On the direct path a batch's newest pose goes out before the batch is fed, when
        # the pipeline knows it (`Pipeline.newest`). TRACKBALLD_NEWEST_FIRST=0: after, as
        # before (the benchmark's peer; the poses are the same either way).
        self.newest_first = os.environ.get("TRACKBALLD_NEWEST_FIRST", "1") != "0"
        # Ticks: the pipeline's clock while something moves on its own (spin, snap, held puck)
        self._tick_handle: asyncio.TimerHandle | None = None
        self._state_key: tuple[Any, ...] | None = None
        self._tick_seq = 0
        self.ticks = 0
        self._tick_asked = False  # a device thread asked the loop to schedule ticks

    # ----- lifecycle -----------------------------------------------------------
    async def run(self) -> int:
        self._loop = asyncio.get_running_loop()
        self._stopping = asyncio.Event()
        if not tighten_timer_slack():
            log.debug("timer slack left at the system default")
        for sig in (signal.SIGTERM, signal.SIGINT):
            self._loop.add_signal_handler(sig, self.stop)
        self._loop.add_signal_handler(signal.SIGHUP, self._on_sighup)
        try:
            # A bad device URL is a config error: say so before anything is listening.
            for i, entry in enumerate(self.config.devices):
                try:
                    open_url(entry.url, device_id=entry.device_id)
                except TrackballdError as e:
                    raise ConfigError(f"devices[{i}].url = {entry.url!r}: {e}") from None
            # Before anything listens: a run that was asked to record and cannot is
            # refused, not run without its recording.
            self._start_recording()
            await self._start_outputs()
            if self.server is not None:
                self.server.scene_provider = self._scene_poses
            self._publish_state()
            for entry in self.config.devices:
                self._start_device(entry)
            log.info(
                "running: %d device(s), stream on %s%s",
                len(self.runners),
                self.server.unix_path if self.server else "-",
                f" and tcp {self.server.tcp_address}"
                if self.server and self.server.tcp_address
                else "",
            )
            housekeeping = asyncio.create_task(self._housekeeping())
            await self._stopping.wait()
            housekeeping.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await housekeeping
        finally:
            await self._shutdown()
            for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                self._loop.remove_signal_handler(sig)
        return 0

    def stop(self) -> None:
        if self._stopping is not None and not self._stopping.is_set():
            log.info("stopping")
            self._stopping.set()

    async def _start_outputs(self) -> None:
        out = self.config.outputs
        self.server = PoseServer(
            unix_path=os.fspath(self.config.daemon.socket),
            tcp=out.stream.tcp_address,
            token=out.stream.token,
            control_handler=self._on_control_locked,
        )
        await self.server.start()
        if out.opentrack.enabled:
            self.opentrack = self._make_opentrack(out.opentrack, self.pipeline)
        if out.spnav.enabled:
            self.spnav = await self._make_spnav(out.spnav)
        if out.websocket.enabled:
            from ..stream.webserver import WebServer

            w = out.websocket
            host, port = w.address
            self.web = WebServer(
                host,
                port,
                token=w.token,
                origins=w.origins,
                allowed_hosts=w.allowed_hosts,
                control_handler=self._on_control,
                max_clients=w.max_clients,
            )
            await self.web.start()
            self._web_state()
        if out.osc.enabled:
            from ..stream.osc import OscOutput

            o2 = out.osc
            self.osc = OscOutput(
                *o2.address,
                max_rate_hz=o2.max_rate_hz,
                bridge_target=self.pipeline.target if o2.bridge_quat else None,
            )
            log.info("OSC output to %s", o2.send_to)

    @staticmethod
    def _make_opentrack(o: OpentrackOutput, pipeline: Pipeline) -> OpenTrackOutput:
        ot = OpenTrackOutput(
            o.host,
            o.port,
            target=pipeline.target if pipeline.target != EYE_TARGET else 1,
            cm_per_unit=o.cm_per_unit,
            max_rate_hz=o.max_rate_hz,
        )
        log.info("opentrack output to %s:%d", o.host, o.port)
        return ot

    @staticmethod
    async def _make_spnav(s: SpnavOutput) -> Any:
        from ..stream.spnav import SpnavServer

        server = SpnavServer(os.fspath(s.socket), rate_hz=s.rate_hz, sensitivity=s.sensitivity)
        await server.start()
        log.info("spacenavd-compatible output on %s", s.socket)
        return server

    def _osc_follow_target(self) -> None:
        """opentrack's /bridge/quat follows the selected target (when it is on)."""
        if self.osc is not None and self.config.outputs.osc.bridge_quat:
            self.osc.bridge_target = self.pipeline.target

    def _web_state(self) -> None:
        """What the web page shows beside the poses: mode, target, the scene's defaults."""
        if self.web is None:
            return
        cfg = self.pipeline.config
        vp = cfg.viewport

        def rbt(r: Any) -> dict[str, list[float]]:
            return {"t": list(r.t), "q": list(r.r)}

        self.web.publish_state(
            mode=self.pipeline.mode(),
            target=self.pipeline.target,
            scene={
                "eye": rbt(cfg.eye),
                "objects": [rbt(o) for o in cfg.objects],
                "fovy_deg": vp.fovy_deg,
                "z_near": vp.z_near,
                "z_far": vp.z_far,
                "sphere_radius": cfg.sphere_radius,
            },
        )

    def _start_recording(self) -> None:
        d = self.config.daemon
        if d.record is None:
            return
        path = recording_path(d.record, overwrite=d.record_overwrite)
        # 20 ms, not the 100 ms the guarantee allows: a loaded machine may starve the
        # loop for a while after a pose went out, and that time is lost on kill -9 too.
        # A RecordingError here ends the start-up (exit 2).
        self.recorder = LogWriter(
            path, config_meta(self.config, self.pipeline), flush_interval_ns=RECORD_FLUSH_NS
        )
        log.info("recording to %s", path)

    async def _shutdown(self) -> None:
        with self._lock:
            self.direct = False  # a reader that outlives its join must not feed from here on
        if self._reloading is not None and not self._reloading.done():
            await self._reloading  # a reload half applied would leave outputs open
        if self._tick_handle is not None:
            self._tick_handle.cancel()
            self._tick_handle = None
        for r in list(self.runners.values()):
            r.source.stop()
        for r in list(self.runners.values()):
            await asyncio.to_thread(r.thread.join, 2.0)
            if r.thread.is_alive():
                log.warning("%s: reader thread did not stop in 2 s", r.entry.device_id)
        self._drain()  # what the threads delivered last still reaches clients and the log
        for r in self.runners.values():
            self._log_totals(r)
        self.runners.clear()
        if self.recorder is not None:
            try:
                self.recorder.close()
                log.info("recording closed: %d records", self.recorder.written)
            except RecordingError as e:
                log.error("%s", e)
            self.recorder = None
        if self.spnav is not None:
            await self.spnav.close()
        if self.opentrack is not None:
            self.opentrack.close()
        if self.osc is not None:
            self.osc.close()
        if self.web is not None:
            await self.web.close()
        if self.server is not None:
            await self.server.close()

    def _log_totals(self, r: _Runner) -> None:
        st = r.stats
        secs = (time.monotonic_ns() - st.started_ns) / 1e9
        log.info(
            "%s: %d readings in %.1f s (%.0f/s), %d reconnect(s)",
            r.entry.device_id,
            st.readings,
            secs,
            st.readings / secs if secs > 0 else 0.0,
            r.source.reconnects,
        )

    # ----- devices ---------------------------------------------------------------
    def _start_device(self, entry: DeviceEntry) -> None:
        dev_id = entry.device_id
        url = entry.url
        open_url(url, device_id=dev_id)  # fail now on a bad URL, not in the thread

        source = ReconnectingSource(
            lambda: open_url(url, device_id=dev_id),
            dev_id,
            coalesce_s=self.config.daemon.coalesce_us / 1e6,
        )
        runner = _Runner(entry, source)
        runner.thread = threading.Thread(
            target=self._device_thread, args=(runner,), name=f"device {dev_id}", daemon=True
        )
        self.runners[dev_id] = runner
        runner.thread.start()

    def _device_thread(self, runner: _Runner) -> None:
        dev_id = runner.entry.device_id
        block_daemon_signals()
        try:
            for batch in runner.source.readings():
                self._push(batch)
        except TrackballdError as e:
            log.error("%s: stopped: %s", dev_id, e)
            self._push(
                [DeviceStatus(Status.LOST, str(e), t_ns=time.monotonic_ns(), device_id=dev_id)]
            )
        except Exception:  # a bug must not take the daemon down silently
            log.exception("%s: reader thread crashed", dev_id)
            self._push(
                [
                    DeviceStatus(
                        Status.LOST, "reader crashed", t_ns=time.monotonic_ns(), device_id=dev_id
                    )
                ]
            )

    def _push(self, batch: list[Reading]) -> None:
        """From a device thread: process the batch here (direct path) or queue it and wake
        the loop once per pending drain."""
        if self.direct and self._push_direct(batch):
            return
        self._queue.append(batch)
        if not self._wake_pending and self._loop is not None:
            self._wake_pending = True
            with contextlib.suppress(RuntimeError):  # the loop closed during shutdown
                self._loop.call_soon_threadsafe(self._drain)

    def _push_direct(self, batch: list[Reading]) -> bool:
        """The drain, in the device thread: feed, record, write each target's newest pose
        to the clients (before feeding, when `Pipeline.newest` knows it), and leave them
        for the web page, OSC and opentrack on the loop. Not while the loop has batches
        queued (they go first, in order), when the batch carries a status (the loop
        announces those), or with spnav on."""
        with self._lock:
            # Inline, not a helper: this runs once a batch, where a Python call costs ~1
            # us with the caches cold (bench/results/daemon.md).
            if self._queue or self._wake_pending or self.server is None or self.spnav is not None:
                return False
            server = self.server
            loop_side = self.web is not None or self.osc is not None or self.opentrack is not None
            if loop_side and batch:
                # A stale device's "data again" goes to the web page too, from the loop.
                feeder = self.runners.get(batch[0].device_id)
                if feeder is None or feeder.stats.stale:
                    return False
            # The newest pose first, when the pipeline knows it without feeding (a drag's
            # plain motion): the batch's older readings, whose poses it supersedes, are
            # fed after it went out (at 8 kHz ~5 a batch, ~5 us each), or, when nothing
            # would read their poses (no recording, no inertia), not made at all.
            ahead = None
            advanced = False
            if self.newest_first and batch:
                runner = self.runners.get(batch[0].device_id)
                # Not a stale device's batch: its "data again" goes out before its poses.
                if runner is not None and not runner.stats.stale:
                    pl = self.pipeline
                    if self.recorder is None:
                        ahead = pl.newest(batch, advance=True)
                        advanced = ahead is not None
                    if ahead is None:
                        ahead = pl.newest(batch)
            if ahead is None:
                for r in batch:
                    if type(r) is DeviceStatus:
                        return False
            else:  # (all of it motion: no status to leave to the loop)
                try:
                    server.publish_pose_now(ahead[0], ahead[1] - 1)
                except Exception:
                    log.exception("publishing poses failed")
                # The write woke the client, likely onto this CPU (a socket write is a
                # "sync" wakeup: the kernel expects the writer to sleep next). Let it
                # read before the feeding below, not after.
                _yield()
                if loop_side:  # (after the client: this wakes the loop thread)
                    self._hand_to_loop(ahead[0], ahead[1] - 1)
            if advanced:
                self._count(batch)  # fed already: what _process counts of a batch
            else:
                self._process(batch)
            latest = self._latest
            if ahead is not None and not advanced and self._ahead_was_right(ahead):
                latest.clear()
            if latest and server is not None:
                sup = self._superseded
                fed = [(p, sup.get(t, 0)) for t, p in latest.items()]
                try:
                    server.publish_now(fed)
                except Exception:  # as on the loop: logged, and the device reads on
                    log.exception("publishing poses failed")
                if loop_side:
                    for p, n in fed:
                        self._hand_to_loop(p, n)
            latest.clear()
            self._superseded.clear()
            if self.recorder is not None:
                self._flush_recording()
            self.direct_batches += 1
            if self._publish_state() and self._tick_handle is None and not self._tick_asked:
                # Ticks are timed on the loop: ask it once (a release that starts a spin).
                self._tick_asked = True
                loop = self._loop
                if loop is not None:
                    with contextlib.suppress(RuntimeError):
                        loop.call_soon_threadsafe(self._ask_tick)
            return True

    def _hand_to_loop(self, p: Pose, superseded: int) -> None:
        """A pose the device thread sent to the stream, for the loop-only outputs (the
        web page, OSC, opentrack): each target's newest waits in `_for_loop`, the ones it
        replaces counted as superseded, and the loop is woken once for all that wait."""
        box = self._for_loop
        old = box.get(p.target)
        if old is not None:
            superseded += old[1] + 1
        box[p.target] = (p, superseded)
        if not self._for_loop_asked:
            self._for_loop_asked = True
            loop = self._loop
            if loop is not None:
                with contextlib.suppress(RuntimeError):  # the loop closed during shutdown
                    loop.call_soon_threadsafe(self._send_for_loop)

    def _send_for_loop(self) -> None:
        """On the loop: the poses the device threads left for the loop-only outputs."""
        with self._lock:
            self._for_loop_asked = False
            if self._for_loop:
                self._catch_up()
                if self.web is not None:
                    self.web.flush()
                if self.osc is not None:
                    self.osc.flush()

    def _catch_up(self) -> None:
        """What the device threads left for the loop-only outputs goes to them before
        anything the loop sends them itself, so they see the stream's order of poses."""
        opentrack, web, osc = self.opentrack, self.web, self.osc
        for p, superseded in self._for_loop.values():
            if opentrack is not None:
                opentrack.publish(p)
            if web is not None:
                web.publish(p, superseded=superseded)
            if osc is not None:
                osc.publish(p)
        self._for_loop.clear()

    def _ahead_was_right(self, ahead: tuple[Pose, int]) -> bool:
        """Feeding gave the pose sent ahead, and nothing else to send. Otherwise (a bug in
        `Pipeline.newest`) say so; what feeding gave goes out after it."""
        pose, count = ahead
        latest = self._latest
        if (
            len(latest) == 1
            and latest.get(pose.target) == pose
            and self._superseded.get(pose.target, 0) == count - 1
        ):
            return True
        log.error(
            "pose %d sent ahead of its batch is not what feeding the batch gave; "
            "the fed poses follow",
            pose.seq,
        )
        return False

    def _drain(self) -> None:
        with self._lock:
            self._drain_locked()

    def _drain_locked(self) -> None:
        self._wake_pending = False
        if self._for_loop:
            self._catch_up()
        q = self._queue
        while q:
            self._process(q.popleft())
        self._publish_latest()
        if self.server is not None:
            # Now, not on the next loop iteration: that would cost every pose a loop turn.
            self.server.flush()
        if self.web is not None:
            self.web.flush()
        if self.osc is not None:
            self.osc.flush()  # one bundle per drain
        if self.recorder is not None:
            self._flush_recording()
        self._publish_state()
        self._schedule_tick()

    def _scene_poses(self) -> list[RigTForm]:
        """Every target's pose now, moved or not (the eye first): what a client that
        connects gets in SCENE frames, so it draws the daemon's scene, not its defaults."""
        poses = self.pipeline.poses()
        return [poses[t] for t in range(len(poses))]

    def _publish_state(self) -> bool:
        """Target, mode, pivot and spin to clients when one of them changed. Returns
        whether the pipeline animates (part of the state; the caller asks next)."""
        key = self.pipeline.state_key()
        if key != self._state_key and self.server is not None:
            self._state_key = key
            self.server.publish_state(P.State(*key, t_ns=time.monotonic_ns()))
        return key[5]

    def _schedule_tick(self) -> None:
        """Feed a Tick one output period from now while the pipeline animates (only then:
        an idle daemon wakes for nothing). Ticks go through _process like readings, so they
        are recorded and a replay reproduces a spin bit for bit."""
        if self._tick_handle is not None or self._loop is None or not self.pipeline.animating:
            return
        period = 1.0 / self.config.controller.tick_hz
        self._tick_handle = self._loop.call_later(period, self._on_tick)

    def _on_tick(self) -> None:
        with self._lock:  # stamped and queued while no device thread feeds (direct path)
            self._tick_handle = None
            if not self.pipeline.animating:
                return
            self._tick_seq += 1
            self.ticks += 1
            # queued behind what the devices delivered, so time never runs backwards in the log
            self._queue.append([Tick(t_ns=time.monotonic_ns(), seq=self._tick_seq)])
            self._drain_locked()

    def _ask_tick(self) -> None:
        """On the loop, for a device thread whose batch set something moving."""
        with self._lock:
            self._tick_asked = False
            self._schedule_tick()

    def _count(self, batch: list[Reading]) -> _Runner | None:
        """A batch's bookkeeping, once per batch (one device thread made it): readings,
        the time of the last, idle or not; "data again" if the device was stale."""
        runner = self.runners.get(batch[0].device_id)
        server = self.server
        if runner is not None:
            st = runner.stats
            st.readings += len(batch)
            st.last_t_ns = time.monotonic_ns()
            last = batch[-1]
            if not isinstance(last, DeviceStatus):
                # a touchpad with no finger on it sends nothing either
                st.relative = isinstance(last, RelativeMotion | Contacts)
            elif last.status is Status.CONNECTED:  # idle from the start if it is a mouse
                dev = runner.source.device
                st.relative = dev is not None and dev.info.kind in ("relative", "contacts")
            if st.stale:
                st.stale = False
                if server is not None:
                    server.publish_status(
                        runner.entry.device_id, Status.CONNECTED.value, "data again"
                    )
                if self.web is not None:
                    self.web.publish_status(
                        runner.entry.device_id, Status.CONNECTED.value, "data again"
                    )
        return runner

    def _process(self, batch: list[Reading]) -> None:
        if not batch:
            return
        runner = self._count(batch)
        pipeline = self.pipeline
        server = self.server
        spnav = self.spnav
        latest = self._latest
        feed = pipeline.feed
        superseded = self._superseded
        for r in batch:
            if self.recorder is not None:  # not cached: a write error mid-batch drops it
                self._record(r)
            if isinstance(r, DeviceStatus):
                if runner is not None:
                    runner.stats.status = r.status.value
                    runner.stats.readings -= 1  # a status is not a reading
                if server is not None:
                    server.publish_status(r.device_id, r.status.value, r.detail, r.t_ns)
                if self.web is not None:
                    self.web.publish_status(r.device_id, r.status.value, r.detail, r.t_ns)
            elif spnav is not None and not isinstance(r, Tick):
                self._buttons_changed(r.device_id, r.buttons)
            try:
                poses = feed(r)
            except Exception as e:  # one bad reading must not stop the stream
                self._skip(r, e)
                continue
            for p in poses:
                if self.recorder is not None:
                    self._record(pose_record(p))
                # Latest wins already here: of one drain's poses only each target's
                # newest is published; the ones it replaces are counted as superseded.
                t = p.target
                if latest.pop(t, None) is not None:
                    superseded[t] = superseded.get(t, 0) + 1
                latest[t] = p

    def _skip(self, r: Reading, e: Exception) -> None:
        self.skipped_readings += 1
        if self.skipped_readings == 1 or self.skipped_readings % 1000 == 0:
            log.warning(
                "%s: reading skipped (%d so far): %s: %s",
                r.device_id,
                self.skipped_readings,
                type(e).__name__,
                e,
            )

    def _publish_latest(self) -> None:
        latest = self._latest
        if not latest:
            return
        superseded = self._superseded
        for target, p in latest.items():
            self._publish(p, record=False, superseded=superseded.get(target, 0))
        latest.clear()
        superseded.clear()

    def _publish(self, p: Pose, *, record: bool = True, superseded: int = 0) -> None:
        if self._for_loop:
            self._catch_up()
        if self.server is not None:
            self.server.publish(p, superseded=superseded)
        if self.opentrack is not None:
            self.opentrack.publish(p)
        if self.web is not None:
            self.web.publish(p, superseded=superseded)
        if self.osc is not None:
            self.osc.publish(p)
        if self.spnav is not None and p.target == self.pipeline.target:
            eye = self.pipeline.manipulator.pose(EYE_TARGET)
            self.spnav.update(p.rbt, p.t_ns, frame=eye)
        if record and self.recorder is not None:
            self._record(pose_record(p))

    def _buttons_changed(self, dev_id: str, buttons: int) -> None:
        """Button edges to the spnav output (called only when it runs)."""
        assert self.spnav is not None
        old = self._buttons.get(dev_id, 0)
        if buttons == old:
            return
        self._buttons[dev_id] = buttons
        changed = old ^ buttons
        # The motion before the press goes out before it (spnav keeps that order).
        p = self._latest.get(self.pipeline.target)
        if p is not None:
            self.spnav.update(p.rbt, p.t_ns, frame=self.pipeline.manipulator.pose(EYE_TARGET))
        for i in range(changed.bit_length()):
            if changed >> i & 1:
                self.spnav.button(i, bool(buttons >> i & 1))

    def _flush_recording(self) -> None:
        assert self.recorder is not None
        try:
            self.recorder.maybe_flush()
        except RecordingError as e:
            log.error("%s; streaming goes on without recording", e)
            self.recorder = None

    def _record(self, rec: Any) -> None:
        assert self.recorder is not None
        try:
            self.recorder.append(rec)
        except RecordingError as e:
            log.error("%s; streaming goes on without recording", e)
            self.recorder = None

    # ----- control ---------------------------------------------------------------
    def _on_control_locked(self, msg: P.ControlMessage) -> None:
        with self._lock:  # a device thread may be feeding the pipeline (direct path)
            self._on_control(msg)

    def _on_control(self, msg: P.ControlMessage) -> None:
        pipeline = self.pipeline
        now = time.monotonic_ns()
        poses: list[Pose] = []
        ctl: ControlRecord
        if isinstance(msg, P.Reset):
            poses = pipeline.reset()
            ctl = reset_control(now)
            if self.spnav is not None:
                self.spnav.rebase()
        elif isinstance(msg, P.SelectTarget):
            pipeline.select_target(msg.target)
            ctl = target_control(now, msg.target)
            if self.spnav is not None:
                self.spnav.rebase()
        elif isinstance(msg, P.SetMode):
            pipeline.set_mode(msg.mode)
            ctl = mode_control(now, msg.mode)
        elif isinstance(msg, P.SetViewport):
            vp = msg.apply_to(pipeline.config.viewport)
            pipeline.set_viewport(vp)
            if msg.eye is not None:
                poses = pipeline.set_eye(msg.eye)
            ctl = viewport_control(now, vp, msg.eye)
        elif isinstance(msg, P.Navigate):
            # "clear_pivot" on the wire is navigate("pivot", pivot=None) here
            action = "pivot" if msg.action == "clear_pivot" else msg.action
            poses = pipeline.navigate(action, view=msg.view, pivot=msg.pivot, t_ns=now)
            ctl = nav_control(now, action, msg.view, msg.pivot)
        else:  # the protocol layer only hands us the kinds above
            raise ValueError(f"unsupported control message {type(msg).__name__}")
        log.info("control: %s", ctl.op)
        if self.recorder is not None:
            self._record(ctl)
        for p in poses:
            self._publish(p)
        self._publish_state()
        self._web_state()
        if self.osc is not None:
            self._osc_follow_target()
            self.osc.flush()
        self._schedule_tick()

    # ----- reload and housekeeping ---------------------------------------------
    def _on_sighup(self) -> None:
        if self._reload is None:
            log.info("SIGHUP: no configuration source to reload")
            return
        assert self._loop is not None
        if self._reloading is not None and not self._reloading.done():
            log.warning("SIGHUP: a reload is still in progress; this one is ignored")
            return
        self._reloading = self._loop.create_task(self._guarded_reload())

    async def _guarded_reload(self) -> None:
        try:
            await self._reload_config()
        except Exception:  # a bug in a reload must not end the daemon, nor pass unseen
            log.exception("SIGHUP: reload failed; the running configuration stays")

    async def _reload_config(self) -> None:
        """SIGHUP, all or nothing: the new configuration is checked whole (the file, every
        device URL, the pipeline, the outputs to start) before anything running is touched;
        on any error the running configuration stays, and the log says why."""
        assert self._reload is not None
        try:
            new = self._reload()
            if not new.devices:
                new = new.model_copy(update={"devices": [DeviceEntry(url=DEFAULT_DEVICE)]})
            for i, entry in enumerate(new.devices):
                try:
                    open_url(entry.url, device_id=entry.device_id)
                except TrackballdError as e:
                    raise ConfigError(f"devices[{i}].url = {entry.url!r}: {e}") from None
            pipeline = Pipeline(new.pipeline_config())
        except (TrackballdError, ValueError) as e:
            log.error("SIGHUP: configuration not reloaded, keeping the running one: %s", e)
            return
        old_cfg = self.config
        notes = reload_notes(old_cfg, new)
        # Outputs to (re)start are started before the switch, so that one that cannot
        # start (a socket in use) leaves everything as it was.
        o_old, o_new = old_cfg.outputs, new.outputs
        opentrack_changed = o_old.opentrack != o_new.opentrack
        spnav_changed = o_old.spnav != o_new.spnav
        new_spnav: Any = None
        try:
            if spnav_changed and o_new.spnav.enabled:
                if self.spnav is not None and o_old.spnav.socket == o_new.spnav.socket:
                    await self.spnav.close()  # the same path: the old one must let go first
                    self.spnav = None
                new_spnav = await self._make_spnav(o_new.spnav)
            new_opentrack = (
                self._make_opentrack(o_new.opentrack, pipeline)
                if opentrack_changed and o_new.opentrack.enabled
                else None
            )
        except (TrackballdError, OSError, ValueError) as e:
            if new_spnav is not None:
                await new_spnav.close()
            log.error(
                "SIGHUP: configuration not reloaded, keeping the running one: "
                "cannot start an output: %s",
                e,
            )
            if o_old.spnav.enabled and self.spnav is None:
                # Its socket had to be let go before the new one could take the path.
                log.error("SIGHUP: outputs.spnav: stopped (the new one could not start)")
            return
        with self._lock:  # a device thread may be feeding the old pipeline (direct path)
            self._switch(new, pipeline)
        if opentrack_changed:
            if self.opentrack is not None:
                self.opentrack.close()
            self.opentrack = new_opentrack
            log.info(
                "SIGHUP: outputs.opentrack: %s",
                "started" if new_opentrack is not None else "stopped",
            )
        if spnav_changed:
            if self.spnav is not None:
                await self.spnav.close()
            self.spnav = new_spnav
            self._buttons.clear()
            log.info("SIGHUP: outputs.spnav: %s", "started" if new_spnav is not None else "stopped")
        if old_cfg.daemon.log_level != new.daemon.log_level:
            if self._follow_log_level:
                logging.getLogger().setLevel(new.daemon.log_level.upper())
                log.info("SIGHUP: daemon.log_level: now %s", new.daemon.log_level)
            else:
                log.info("SIGHUP: daemon.log_level: not applied (-v/-q on the command line wins)")
        for note in notes:
            log.warning("SIGHUP: %s", note)

    def _switch(self, new: Config, pipeline: Pipeline) -> None:
        """Commit a checked configuration: the new pipeline (carrying the scene over) and
        the device changes."""
        diff = diff_devices(self.config, new)
        # The scene goes on from where it is; only the mappings and home poses change.
        old = self.pipeline
        poses = old.poses()
        n = len(pipeline.config.objects)
        carried = n == len(old.config.objects)
        selected = carried and old.target <= n
        if carried:
            # Current poses carry over; Pipeline.reset() still returns to the configured homes.
            pipeline.manipulator.reset(
                eye=poses[EYE_TARGET], objects=[poses[i] for i in range(1, n + 1)]
            )
            if selected:
                pipeline.select_target(old.target)
        if self.recorder is not None:
            # A replay redoes the reload at this point of the log (apply_control mirrors it).
            self._record(
                config_control(
                    time.monotonic_ns(),
                    new.pipeline_config(),
                    eye=poses[EYE_TARGET] if carried else None,
                    objects=[poses[i] for i in range(1, n + 1)] if carried else None,
                    target=old.target if selected else None,
                )
            )
        self.pipeline = pipeline
        self.config = new
        for dev_id in [*diff.removed, *diff.changed]:
            r = self.runners.pop(dev_id, None)
            if r is not None:
                r.source.stop()
                log.info("SIGHUP: closing %s", dev_id)
                self._log_totals(r)
        for dev_id, entry in [*diff.changed.items(), *diff.added.items()]:
            log.info("SIGHUP: opening %s (%s)", dev_id, entry.url)
            try:
                self._start_device(entry)
            except TrackballdError as e:  # checked above; a race with the filesystem
                log.error("SIGHUP: %s: %s", dev_id, e)
        self._web_state()
        self._osc_follow_target()
        self._publish_state()  # the new pipeline's target, mode and object count
        if self.server is not None:
            self.server.publish_scene()  # every target, the new homes where not carried
        log.info(
            "SIGHUP: reloaded (%d added, %d removed, %d changed, %d unchanged)",
            len(diff.added),
            len(diff.removed),
            len(diff.changed),
            len(diff.unchanged),
        )

    async def _housekeeping(self) -> None:
        while True:
            await asyncio.sleep(RECORD_FLUSH_NS / 1e9)
            with self._lock:
                if self.recorder is not None:
                    self._flush_recording()
                self._mark_stale(time.monotonic_ns())

    def _mark_stale(self, now: int) -> None:
        """`stale` after daemon.stale_after_ms without data, per kind: an absolute or 6-DOF
        device (and any replay, whose silence is its end) goes stale; a relative one is
        only idle (a mouse at rest sends nothing), so it is never marked."""
        stale_ns = self.config.daemon.stale_after_ms * 1_000_000
        for dev_id, r in self.runners.items():
            st = r.stats
            if (
                st.status == "connected"
                and not st.stale
                and st.last_t_ns
                and now - st.last_t_ns > stale_ns
                and (not st.relative or r.entry.url.startswith("replay:"))
            ):
                st.stale = True
                if self.server is not None:
                    self.server.publish_status(dev_id, Status.STALE.value, "no data")
                if self._for_loop:
                    self._catch_up()
                if self.web is not None:
                    self.web.publish_status(dev_id, Status.STALE.value, "no data")
