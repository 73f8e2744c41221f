"""Viewer: frames per second on Mesa llvmpipe through EGL, and the pose age at draw time.

* fps: a 100 k-triangle torus at 1280x720 (goal >= 60) and a 10 k-triangle
  sphere at 640x480, batches of frames ended by glFinish (llvmpipe renders
  on worker threads; without it we would time the queueing). "draw +
  glReadPixels" reads every frame back, the headless `render` path. Closed
  meshes are drawn with back faces culled, which halves llvmpipe's triangle
  setup (about 10 ms -> 6 ms a frame for the torus).
* pose age: poses produced at 125 Hz (a USB mouse's rate) and 1 kHz by a thread, the
  renderer drawing the newest one at a 60 fps cap like the window does; age
  = frame finished - pose stamped (both time.monotonic_ns), through the real
  stream (PoseServer -> PoseClient over a Unix socket).
"""

from __future__ import annotations

import statistics
import tempfile
import threading
import time
from pathlib import Path

from bench.common import table

WARMUP = 10
BATCHES = 9
FRAMES = 15
SECONDS = 2.0  # of the pose-age run


def _mesh_scene(kind: str):
    import trimesh

    from trackballd.viewer.scene import model_scene

    if kind == "torus":
        mesh = trimesh.creation.torus(
            major_radius=1.0, minor_radius=0.35, major_sections=250, minor_sections=200
        )
    else:
        mesh = trimesh.creation.uv_sphere(radius=1.0, count=[51, 51])  # 9,996 triangles
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"{kind}.ply"
        mesh.export(path)
        return model_scene(path), len(mesh.faces)


def _fps(r, frame, readback: bool) -> tuple[float, float]:
    """(median, best) frames per second over BATCHES batches of FRAMES back-to-back frames.

    The machine is shared, so the best batch says what the renderer can do
    and the median what it did under the load of the moment.
    """
    for _ in range(WARMUP):
        r.draw(frame)
    r.finish()
    rates = []
    for _ in range(BATCHES):
        t0 = time.perf_counter()
        for _ in range(FRAMES):
            if readback:
                r.render_array(frame)
            else:
                r.draw(frame)
        r.finish()
        rates.append(FRAMES / (time.perf_counter() - t0))
    return statistics.median(rates), max(rates)


def _rotating(i: int):
    from trackballd.geometry import Quat, RigTForm

    return RigTForm(r=Quat.from_axis_angle((0.3, 1.0, 0.2), 0.01 * i))


def bench_fps() -> list[list[object]]:
    from trackballd.geometry import RigTForm
    from trackballd.viewer.headless import HeadlessRenderer, create_egl_context
    from trackballd.viewer.renderer import FrameState

    ctx = create_egl_context()
    rows: list[list[object]] = []
    try:
        for kind, size in (("torus", (1280, 720)), ("sphere", (640, 480))):
            scene, tris = _mesh_scene(kind)
            with HeadlessRenderer(scene, size, ctx=ctx) as r:
                sphere = (size[0] / 2, size[1] / 2, 0.25 * min(size))
                hud = ("fps 60.0   pose age    3.2 ms", "device sim (connected)", "mode arcball")
                frame = FrameState({1: _rotating(7), 0: RigTForm((0, 0, 4))}, sphere, hud)
                for readback in (False, True):
                    med, best = _fps(r, frame, readback)
                    rows.append(
                        [
                            f"{tris:,} triangles ({kind})",
                            f"{size[0]}x{size[1]}",
                            "draw + glReadPixels" if readback else "draw",
                            f"{med:.0f}",
                            f"{best:.0f}",
                            f"{1e3 / best:.2f} ms",
                        ]
                    )
    finally:
        ctx.release()
    return rows


POSE_RATES = (125, 1000)  # a USB mouse's report rate, a gaming mouse's


def bench_pose_age(rate_hz: int = 125) -> tuple[str, list[float], list[float]]:
    """Poses published at `rate_hz` by a real PoseServer; a 60 fps-capped loop draws the
    newest."""
    import asyncio
    import os

    from trackballd.controller.pose import Pose
    from trackballd.stream import PoseClient
    from trackballd.stream.server import PoseServer
    from trackballd.viewer.headless import HeadlessRenderer
    from trackballd.viewer.renderer import FrameState
    from trackballd.viewer.window import FrameClock

    tmp = tempfile.mkdtemp(prefix="tbb", dir="/tmp")
    path = os.path.join(tmp, "pose.sock")
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, daemon=True).start()
    server = PoseServer(unix_path=path)

    async def produce() -> None:
        i = 0
        while True:
            i += 1
            server.publish(Pose(i, time.monotonic_ns(), "bench", 1, _rotating(i)))
            await asyncio.sleep(1 / rate_hz)

    asyncio.run_coroutine_threadsafe(server.start(), loop).result(5)
    task = asyncio.run_coroutine_threadsafe(produce(), loop)
    ages: list[float] = []
    latched: list[float] = []
    client = PoseClient(path, reconnect=False)
    try:
        client.connect(5.0)
        with HeadlessRenderer(None, (1280, 720)) as r:
            clock = FrameClock(60.0)
            t_end = time.monotonic() + SECONDS
            while time.monotonic() < t_end:
                rem = clock.remaining()
                if rem:
                    time.sleep(rem)
                # Late latching, as ViewerWindow.frame does: the newest pose is sampled
                # when the frame is due, right before its draw calls, not earlier.
                latest = client.latest()
                t_latch = time.monotonic_ns()
                pose = latest.get(1)
                if pose is None:
                    clock.tick()
                    continue
                r.draw(FrameState({t: p.rbt for t, p in latest.items()}))
                r.finish()
                ages.append((time.monotonic_ns() - pose.t_ns) / 1e6)
                latched.append((t_latch - pose.t_ns) / 1e6)
                clock.tick()
    finally:
        client.close()
        task.cancel()
        asyncio.run_coroutine_threadsafe(server.close(), loop).result(5)
        loop.call_soon_threadsafe(loop.stop)
    return "PoseServer -> PoseClient over a Unix socket", ages, latched


def _pct_ms(xs: list[float], k: int) -> str:
    return f"{statistics.quantiles(xs, n=100)[k - 1]:.2f} ms"


def run() -> str:
    p = _pct_ms
    rows = bench_fps()
    out = [
        "Mesa llvmpipe through EGL (moderngl standalone context), one object, grid, "
        "arcball ring and HUD drawn every frame.",
        "",
        table(["mesh", "size", "per frame", "fps (median)", "fps (best)", "best frame"], rows),
        "",
    ]
    age_rows = []
    how = ""
    frames = []
    for rate in POSE_RATES:
        how, ages, latched = bench_pose_age(rate)
        if not ages:
            continue
        draw = [a - b for a, b in zip(ages, latched, strict=True)]
        frames.append(f"{len(ages)} at {rate} Hz")
        age_rows += [
            [f"{rate} Hz", "at the latch (sampled for drawing)", p(latched, 50), p(latched, 99)],
            [f"{rate} Hz", "at draw, frame finished (glFinish)", p(ages, 50), p(ages, 99)],
            [f"{rate} Hz", "  of which the draw itself", p(draw, 50), p(draw, 99)],
        ]
    if age_rows:
        out += [
            f"Pose age (1280x720 cube scene, 60 fps cap, {how}; the newest pose sampled "
            "right before the frame's draw calls, as `ViewerWindow.frame` does: late "
            f"latching), frames: {', '.join(frames)}:",
            "",
            table(["poses", "pose age", "p50", "p99"], age_rows),
            "",
            "At the latch a pose is 0 to one pose period old (8 ms at 125 Hz, 1 ms at "
            "1 kHz; frames every 16.7 ms) plus the stream's latency; the rest is llvmpipe "
            "drawing.",
        ]
    return "\n".join(out)
