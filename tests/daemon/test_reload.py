"""SIGHUP as a user meets it: all or nothing, and every changed key applied or reported."""

from __future__ import annotations

import signal
import socket

from trackballd.stream.client import PoseClient

SIM = '[[devices]]\nurl = "sim://circle?rate=500"\nid = "sim"\n'


def _poses_arrive(d, n: int = 20) -> None:
    with PoseClient(d.socket, reconnect=False) as c:
        c.connect(timeout=5)
        for _ in range(n):
            p = c.recv(timeout=10)
            assert p is not None and p.device_id == "sim"


def test_a_bad_device_url_keeps_the_running_devices(daemon_factory) -> None:
    d = daemon_factory(SIM)
    d.wait_log("sim: opened")
    # Valid TOML and a known scheme, but no such gesture: refused at start-up too.
    d.config.write_text('[[devices]]\nurl = "sim://nosuch"\nid = "sim"\n')
    d.signal(signal.SIGHUP)
    line = d.wait_log("configuration not reloaded")
    assert "devices[0].url = 'sim://nosuch'" in line
    assert not any("SIGHUP: closing" in x or "SIGHUP: reloaded" in x for x in d.log_lines)
    _poses_arrive(d)


def test_outputs_start_live_and_the_rest_is_reported_per_key(daemon_factory, tmp_path) -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(10)
    port = rx.getsockname()[1]
    d = daemon_factory(SIM)
    d.wait_log("sim: opened")
    d.config.write_text(
        SIM
        + f'[daemon]\nlog_level = "debug"\nsocket = "{tmp_path}/other.sock"\n'
        + f"[outputs.opentrack]\nenabled = true\nport = {port}\n"
        + '[outputs.stream]\ntcp = "127.0.0.1:0"\n'
    )
    d.signal(signal.SIGHUP)
    d.wait_log("SIGHUP: outputs.opentrack: started")
    assert len(rx.recv(1024)) == 48  # opentrack is fed without a restart
    d.wait_log("SIGHUP: daemon.log_level: now debug")
    # --socket on the command line wins over the file: unchanged, so not reported.
    assert not any("daemon.socket" in x for x in d.log_lines)
    assert "takes effect at the next restart" in d.wait_log("outputs.stream.tcp: changed")
    _poses_arrive(d)
    # And off again.
    d.config.write_text(SIM)
    d.signal(signal.SIGHUP)
    d.wait_log("SIGHUP: outputs.opentrack: stopped")
    rx.close()


def test_spnav_output_starts_and_stops_on_reload(daemon_factory, tmp_path) -> None:
    d = daemon_factory(SIM)
    d.wait_log("sim: opened")
    sock = tmp_path / "spnav.sock"
    d.config.write_text(SIM + f'[outputs.spnav]\nenabled = true\nsocket = "{sock}"\n')
    d.signal(signal.SIGHUP)
    d.wait_log("SIGHUP: outputs.spnav: started")
    c = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    c.connect(str(sock))  # serving
    c.close()
    # A second output on a socket another process holds: refused whole, the first kept.
    held = tmp_path / "held.sock"
    holder = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    holder.bind(str(held))
    holder.listen()
    d.config.write_text(SIM + f'[outputs.spnav]\nenabled = true\nsocket = "{held}"\nrate_hz = 50\n')
    d.signal(signal.SIGHUP)
    assert "cannot start an output" in d.wait_log("configuration not reloaded")
    c = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    c.connect(str(sock))  # the running one still serves
    c.close()
    holder.close()
    d.config.write_text(SIM)
    d.signal(signal.SIGHUP)
    d.wait_log("SIGHUP: outputs.spnav: stopped")
    assert not sock.exists()
    _poses_arrive(d)


def test_a_reload_that_changes_the_scene_sends_it_again(daemon_factory) -> None:
    """Clients hear the new scene (every target's pose, SCENE) after a reload that
    changes it, not only on connect: a viewer then draws two objects, not its old one."""
    d = daemon_factory(SIM)
    d.wait_log("sim: opened")
    with PoseClient(d.socket) as c:
        c.connect(timeout=5)
        for _ in range(100):
            c.recv(timeout=0.05)
            if c.scene:
                break
        assert sorted(c.scene) == [0, 1]
        d.config.write_text(
            SIM + "[[scene.objects]]\ntranslation = [-1.0, 0.0, 0.0]\n"
            "[[scene.objects]]\ntranslation = [1.0, 0.0, 0.0]\n"
        )
        d.signal(signal.SIGHUP)
        d.wait_log("SIGHUP: reloaded")
        for _ in range(200):
            c.recv(timeout=0.05)
            if sorted(c.scene) == [0, 1, 2]:
                break
        assert sorted(c.scene) == [0, 1, 2], c.scene
        assert c.scene[2].t == (1.0, 0.0, 0.0)
