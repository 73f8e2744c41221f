"""STATE and SCENE: a client learns the daemon's scene (every target, moved or not),
target, mode and pivot on connect and on change, and the viewer's StreamSource draws
those, not its own defaults (issue 16's "tried as a new user")."""

from __future__ import annotations

from trackballd.stream.client import PoseClient
from trackballd.viewer.sources import StreamSource

CONFIG = """
[[devices]]
url = "sim://circle?rate=500"
id = "sim"

[scene]
target = 2

[scene.eye]
translation = [0.0, 0.0, 9.0]

[[scene.objects]]
translation = [-1.0, 0.0, 0.0]

[[scene.objects]]
translation = [1.5, 0.0, 0.0]
"""


def test_connect_gets_scene_and_state_and_changes_follow(daemon_factory) -> None:
    d = daemon_factory(CONFIG)
    with PoseClient(d.socket, reconnect=False) as c:
        c.connect(timeout=5)
        assert c.recv(timeout=10) is not None  # STATE and SCENE come before any pose
        scene = c.scene
        assert sorted(scene) == [0, 1, 2]
        assert scene[0].t == (0.0, 0.0, 9.0)  # the configured eye, never moved
        assert scene[1].t == (-1.0, 0.0, 0.0)
        st = c.state
        assert st is not None
        assert (st.target, st.n_targets, st.mode, st.pivot) == (2, 3, "arcball", None)

        src = StreamSource(c, name="daemon")  # a viewer with its own defaults (target 1)
        snap = src.poll()
        assert snap.target == 2 and snap.mode == "arcball"
        assert snap.poses[0].t == (0.0, 0.0, 9.0)
        assert snap.poses[1].t == (-1.0, 0.0, 0.0)

        c.set_mode("turntable", wait=True)
        c.navigate("pivot", pivot=(0.0, 0.5, 0.0), wait=True)
        c.select_target(0, wait=True)
        st = c.state
        assert (st.target, st.mode, st.pivot) == (0, "turntable", (0.0, 0.5, 0.0))
        snap = src.poll()
        assert snap.target == 0 and snap.mode == "turntable"
        c.navigate("clear_pivot", wait=True)
        assert c.state.pivot is None
        snap = src.poll()
        # the eye as the target, no pivot: the ring at the window centre (docs/controller.md)
        vp = src.viewport
        r = 0.25 * min(vp.width, vp.height)
        assert snap.sphere == ((vp.width - 1) / 2, (vp.height - 1) / 2, r)
