"""The built-in web page in a real browser: Debian's chromium, headless, driven by Playwright.

A real `trackballd run --web` on the simulated device serves the page; the test
reads the page's canvas pixels and compares them with the moderngl renderer
drawing the very same poses (headless EGL). Playwright never downloads a
browser here: it is pointed at /usr/bin/chromium (scripts/bootstrap-system.sh
installs it); without it these tests skip and say so.
"""

from __future__ import annotations

import base64
import http.server
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from trackballd.controller.config import Viewport
from trackballd.geometry import Quat, RigTForm
from trackballd.viewer.headless import HeadlessRenderer
from trackballd.viewer.renderer import FrameState
from trackballd.viewer.scene import default_scene
from trackballd.viewer.viewmath import arcball_sphere

pytestmark = pytest.mark.gl

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",  # we run as root
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    # WebGL2 on the CPU (SwiftShader) with the GPU process disabled
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
SIZE = (640, 480)

# The tolerance the page's pixels must meet against the moderngl render of the same pose:
# both rasterise the same triangles with the same shaders, but on different software
# renderers (SwiftShader, llvmpipe), so edge pixels, line pixels and the last bit of
# each channel may differ. A pixel "matches" when every channel is within 12/255; at
# least 99 % of the pixels must match, and over the cube (the pixels where either
# render shows a face) the colours must agree to 3/255 on average. (Measured: 99.7 %
# and 0.0-0.3/255; the same page against a render of a pose 20 readings older: 94 %
# and ~100/255.)
CHANNEL_TOL = 12
MATCH_FRACTION = 0.99
FACE_MEAN_TOL = 3.0


@dataclass
class WebDaemon:
    proc: subprocess.Popen[str]
    port: int = 0
    log: list[str] = field(default_factory=list)
    cv: threading.Condition = field(default_factory=threading.Condition)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    def wait_log(self, needle: str, timeout: float = 15.0) -> str:
        with self.cv:
            self.cv.wait_for(
                lambda: any(needle in ln for ln in self.log) or self.proc.poll() is not None,
                timeout,
            )
            hit = [ln for ln in self.log if needle in ln]
        if not hit:
            raise AssertionError(f"daemon never logged {needle!r}:\n" + "".join(self.log))
        return hit[-1]


def _pump(d: WebDaemon) -> None:
    assert d.proc.stderr is not None
    for line in d.proc.stderr:
        with d.cv:
            d.log.append(line)
            d.cv.notify_all()
    with d.cv:
        d.cv.notify_all()


@pytest.fixture
def web_daemon(tmp_path: Path) -> Iterator[Any]:
    started: list[WebDaemon] = []

    def start(device: str, *extra: str, config: str = "") -> WebDaemon:
        cfg = tmp_path / f"config{len(started)}.toml"
        cfg.write_text(config)
        sock = tempfile.mktemp(prefix="tbw", suffix=".sock", dir="/tmp")
        env = dict(os.environ, HOME=str(tmp_path), XDG_CONFIG_HOME=str(tmp_path / "xdg"))
        cmd = [sys.executable, "-m", "trackballd", "run", "--config", str(cfg), "--socket", sock]
        web = [] if "--web" in extra else ["--web", "127.0.0.1:0"]
        cmd += ["--device", device, *web, *extra]
        proc = subprocess.Popen(
            cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env
        )
        d = WebDaemon(proc)
        started.append(d)
        threading.Thread(target=_pump, args=(d,), daemon=True).start()
        line = d.wait_log("web output on")
        m = re.search(r"page http://127\.0\.0\.1:(\d+)/", line)
        assert m, line
        d.port = int(m.group(1))
        d.wait_log("running:")
        return d

    yield start
    for d in started:
        if d.proc.poll() is None:
            d.proc.send_signal(signal.SIGTERM)
            try:
                d.proc.wait(10)
            except subprocess.TimeoutExpired:
                d.proc.kill()
                d.proc.wait(10)


@pytest.fixture(scope="module")
def browser_context() -> Iterator[Any]:
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(f"{CHROMIUM} not installed (scripts/bootstrap-system.sh installs chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright not installed")
    profile = tempfile.mkdtemp(prefix="tb-chromium-")
    with sync_api.sync_playwright() as p:
        # A fresh --user-data-dir (Playwright's persistent-context form of it).
        ctx = p.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": SIZE[0], "height": SIZE[1]},
            device_scale_factor=1,
            # Playwright's wait_for_function evaluates strings, which the page's CSP forbids
            bypass_csp=True,
        )
        try:
            yield ctx
        finally:
            ctx.close()
            shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture
def page(browser_context: Any) -> Iterator[Any]:
    pg = browser_context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.errors = errors
    yield pg
    pg.close()


def open_page(page: Any, url: str) -> None:
    page.goto(url)
    page.wait_for_function(
        "window.trackballdView && window.trackballdView.connected", timeout=15000
    )
    assert page.errors == []


def snapshot(page: Any) -> tuple[np.ndarray, dict[str, Any]]:
    snap = page.evaluate("window.trackballdView.snapshot()")
    w, h = snap["width"], snap["height"]
    rgba = np.frombuffer(base64.b64decode(snap["rgba"]), dtype=np.uint8).reshape(h, w, 4)
    return rgba[::-1, :, :3].copy(), snap  # GL rows run bottom-up; images top-down


def _rbt(o: dict[str, Any]) -> RigTForm:
    t, q = o["t"], o["q"]
    return RigTForm((t[0], t[1], t[2]), Quat(q[0], q[1], q[2], q[3]))


def moderngl_render(egl_ctx: Any, frame: dict[str, Any], target: int) -> np.ndarray:
    """The moderngl viewer's drawing of the poses the page drew, with the ring placed by
    the viewer's own `arcball_sphere` (not the page's)."""
    eye = _rbt(frame["eye"])
    objects = {t: _rbt(o) for t, o in zip(frame["targets"], frame["objects"], strict=True)}
    poses = {0: eye, **objects}
    vp = Viewport(SIZE[0], SIZE[1], frame["fovy"], frame["near"], frame["far"])
    centre = RigTForm() if target == 0 else objects[target]
    sphere = arcball_sphere(eye, centre, vp, 0.25)
    with HeadlessRenderer(default_scene(), SIZE, fovy_deg=frame["fovy"], ctx=egl_ctx) as r:
        return r.render_array(FrameState(poses=poses, sphere=sphere))


def compare(page_px: np.ndarray, gl_px: np.ndarray) -> tuple[float, float]:
    """(fraction of matching pixels, mean colour difference over the pixels either shows a
    face in)."""
    diff = np.abs(page_px.astype(np.int16) - gl_px.astype(np.int16))
    match = float((diff.max(axis=2) <= CHANNEL_TOL).mean())
    bg = np.array([26, 28, 36], dtype=np.int16)  # BACKGROUND * 255

    def face(px: np.ndarray) -> np.ndarray:
        # saturated pixels: the cube's faces (background, grid and ring are grey)
        p = px.astype(np.int16)
        return (p.max(axis=2) - p.min(axis=2) > 40) & (np.abs(p - bg).max(axis=2) > 20)

    # over the union: a face drawn in one place by one and elsewhere by the other counts
    either = face(page_px) | face(gl_px)
    mean = float(diff[either].mean()) if either.any() else float("inf")
    return match, mean


def test_the_page_draws_the_live_pose_as_the_moderngl_viewer_does(
    page: Any, web_daemon: Any, egl_ctx: Any
) -> None:
    d = web_daemon("sim://spin?rate=250")
    open_page(page, d.url)
    page.wait_for_function("document.getElementById('hud').dataset.status === 'connected'")
    hud = page.inner_text("#hud")
    assert "(connected)" in hud and "mode arcball" in hud and "target object 1" in hud

    first, snap1 = snapshot(page)
    assert snap1["width"] == SIZE[0] and snap1["height"] == SIZE[1]
    page.wait_for_function(f"window.trackballdView.snapshot().seq > {snap1['seq']} + 20")
    second, snap2 = snapshot(page)
    # the canvas follows the poses
    changed = float((np.abs(first.astype(int) - second.astype(int)).max(axis=2) > 30).mean())
    assert changed > 0.002, f"only {changed:.4%} of the pixels changed as the cube spun"

    target = page.evaluate("window.trackballdView.connection.state.target")
    for px, snap in ((first, snap1), (second, snap2)):
        gl = moderngl_render(egl_ctx, snap["frame"], target)
        match, mean = compare(px, gl)
        print(f"page vs moderngl: {match:.4%} of pixels within {CHANNEL_TOL}/255, faces {mean:.2f}")
        assert match >= MATCH_FRACTION, f"only {match:.2%} of pixels match the moderngl render"
        assert mean <= FACE_MEAN_TOL, f"face colours differ by {mean:.2f}/255 on average"
    # ... and the comparison does tell poses apart: the other frame's render does not match
    other = moderngl_render(egl_ctx, snap1["frame"], target)
    match_other, mean_other = compare(second, other)
    print(f"against the other pose: {match_other:.4%}, faces {mean_other:.2f}")
    assert match_other < MATCH_FRACTION or mean_other > FACE_MEAN_TOL


def test_the_hud_shows_lost_then_connected_across_an_unplug(page: Any, web_daemon: Any) -> None:
    d = web_daemon("sim://circle?rate=250&unplug_every_ms=1500&unplug_ms=400")
    open_page(page, d.url)
    page.evaluate(
        """() => {
          const hud = document.getElementById('hud');
          window.statuses = [hud.dataset.status];
          new MutationObserver(() => {
            const s = hud.dataset.status;
            if (window.statuses[window.statuses.length - 1] !== s) window.statuses.push(s);
          }).observe(hud, {attributes: true});
        }"""
    )
    page.wait_for_function(
        """() => { const s = window.statuses; const i = s.indexOf('lost');
                   return i >= 0 && s.indexOf('connected', i) > i; }""",
        timeout=20000,
    )
    seen = page.evaluate("window.statuses")
    i = seen.index("lost")
    assert "connected" in seen[i:], seen


class _OtherSite(http.server.BaseHTTPRequestHandler):
    """A page on another origin that imports trackballd.js and tries to read the poses."""

    daemon_port = 0

    def do_GET(self) -> None:
        p = self.daemon_port
        body = f"""<!doctype html><title>other site</title><script type="module">
          import {{ connect }} from "http://127.0.0.1:{p}/trackballd.js";
          window.result = {{opened: false, poses: 0, closes: 0, imported: true}};
          connect("ws://127.0.0.1:{p}/ws", {{
            onConnection: (s) => {{ if (s === "open") window.result.opened = true;
                                    else window.result.closes++; }},
            onPose: () => {{ window.result.poses++; }},
          }});
          const ws = new WebSocket("ws://127.0.0.1:{p}/ws");
          ws.onclose = (e) => {{ window.result.rawClosed = true; window.result.code = e.code; }};
          ws.onmessage = () => {{ window.result.poses++; }};
        </script>""".encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: object) -> None:
        pass


def _serve_other_site(daemon_port: int) -> tuple[http.server.HTTPServer, int]:
    handler = type("H", (_OtherSite,), {"daemon_port": daemon_port})
    # Threads, and none waited for: chromium opens spare (preconnect) sockets that send
    # nothing, and a one-thread server blocked on one made shutdown() wait minutes.
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    srv.daemon_threads = True
    srv.block_on_close = False
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv, srv.server_address[1]


def test_a_page_from_another_origin_is_refused(page: Any, web_daemon: Any) -> None:
    d = web_daemon("sim://circle?rate=250")
    srv, other_port = _serve_other_site(d.port)
    try:
        page.goto(f"http://127.0.0.1:{other_port}/")
        page.wait_for_function("window.result && window.result.rawClosed", timeout=15000)
        line = d.wait_log("may not use this stream")
        assert f"http://127.0.0.1:{other_port}" in line
        result = page.evaluate("window.result")
        assert result["imported"] and not result["opened"] and result["poses"] == 0
        assert result["code"] == 1006  # the handshake failed: nothing was ever open
    finally:
        srv.shutdown()
        srv.server_close()


def test_an_origin_in_the_allow_list_may_connect(page: Any, web_daemon: Any) -> None:
    """The control for the refusal above: the same page works once its origin is allowed."""
    srv, other_port = _serve_other_site(0)
    try:
        d = web_daemon(
            "sim://circle?rate=250",
            config=f'[outputs.websocket]\norigins = ["http://127.0.0.1:{other_port}"]\n',
        )
        srv.RequestHandlerClass.daemon_port = d.port  # type: ignore[attr-defined]
        page.goto(f"http://127.0.0.1:{other_port}/")
        page.wait_for_function("window.result && window.result.opened && window.result.poses > 0")
    finally:
        srv.shutdown()
        srv.server_close()


def test_the_module_reorders_quaternions_for_three_js_and_reads_binary_poses(
    page: Any, web_daemon: Any
) -> None:
    from trackballd.stream import protocol as P

    d = web_daemon("sim://circle?rate=250")
    open_page(page, d.url)
    frame = P.encode_pose(7, 123456789, 1, 2, (1.5, -2.0, 0.25), (0.5, 0.5, -0.5, 0.5))
    got = page.evaluate(
        """async (bytes) => {
          const m = await import('/trackballd.js');
          const calls = {};
          const obj = {position: {set: (...a) => { calls.position = a; }},
                       quaternion: {set: (...a) => { calls.quaternion = a; }}};
          const pose = m.decodeBinaryPose(new Uint8Array(bytes).buffer, ['sim0', 'mouse1']);
          m.applyPose(pose, obj);
          const c = m.connect(location.origin + '/');  // the page's address works too
          const url = c.url;
          c.close();
          return {pose, calls, url, matrix: Array.from(m.poseMatrix(pose))};
        }""",
        list(frame),
    )
    assert got["pose"] == {
        "seq": 7,
        "t_ns": 123456789,
        "device": "mouse1",
        "target": 2,
        "t": [1.5, -2.0, 0.25],
        "q": [0.5, 0.5, -0.5, 0.5],
    }
    assert got["url"] == f"ws://127.0.0.1:{d.port}/ws"
    assert got["calls"]["position"] == [1.5, -2.0, 0.25]
    assert got["calls"]["quaternion"] == [0.5, -0.5, 0.5, 0.5]  # three.js: x, y, z, w
    from trackballd.geometry import rigtform_to_matrix

    want = rigtform_to_matrix(RigTForm((1.5, -2.0, 0.25), Quat(0.5, 0.5, -0.5, 0.5)))
    np.testing.assert_allclose(np.array(got["matrix"]).reshape(4, 4).T, want, atol=1e-6)


def test_the_page_reconnects_when_the_daemon_comes_back(page: Any, web_daemon: Any) -> None:
    d = web_daemon("sim://circle?rate=250")
    port = d.port
    open_page(page, d.url)
    status = "document.getElementById('hud').dataset.status"
    page.wait_for_function(f"{status} === 'connected'")
    d.proc.send_signal(signal.SIGTERM)
    d.proc.wait(15)
    page.wait_for_function(f"{status} === 'no daemon'", timeout=10000)
    d2 = web_daemon("sim://circle?rate=250", "--web", f"127.0.0.1:{port}")
    assert d2.port == port
    page.wait_for_function(f"{status} === 'connected'", timeout=10000)
    seq = page.evaluate("window.trackballdView.snapshot().seq")
    page.wait_for_function(f"window.trackballdView.snapshot().seq > {seq}")


def test_with_a_token_the_page_needs_it_in_its_fragment(page: Any, web_daemon: Any) -> None:
    token = "browser-test-token-0123"
    d = web_daemon("sim://circle?rate=250", config=f'[outputs.websocket]\ntoken = "{token}"\n')
    page.goto(d.url)  # no token: the handshake is refused, the page keeps trying
    d.wait_log("missing or wrong token")
    assert not page.evaluate("window.trackballdView.connected")
    assert page.inner_text("#hud").count("no daemon") == 1
    page.goto(f"{d.url}#token={token}")
    page.reload()
    page.wait_for_function("window.trackballdView.connected", timeout=10000)


def test_the_page_keys_steer_the_daemon(page: Any, web_daemon: Any) -> None:
    """m, o and r go to the daemon as control messages; the HUD shows the daemon's answer."""
    d = web_daemon("sim://circle?rate=250")
    open_page(page, d.url)
    page.wait_for_function("document.getElementById('hud').textContent.includes('mode arcball')")
    page.keyboard.press("m")
    page.wait_for_function("document.getElementById('hud').textContent.includes('mode trackball')")
    page.keyboard.press("o")  # one object: object 1 -> the eye
    page.wait_for_function("document.getElementById('hud').textContent.includes('target eye')")
    page.keyboard.press("r")
    d.wait_log("control: reset")
    assert d.proc.poll() is None
