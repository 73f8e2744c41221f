"""`trackballd render` and the headless demo GIF, end to end through the CLI's main()."""

from __future__ import annotations

import json
import math
import os

import pytest
from PIL import Image

from trackballd.cli.main import main
from trackballd.viewer.demo import demo_gif

S = 1_000_000_000


def write_poses(path, n: int, duration_s: float) -> None:
    """`n` poses of object 1 turning about y, evenly over `duration_s`, in the stream's JSON."""
    lines = []
    for i in range(n):
        a = math.pi * i / max(1, n - 1)
        lines.append(
            json.dumps(
                {
                    "seq": i + 1,
                    "t_ns": 5 * S + round(duration_s * S * i / max(1, n - 1)),
                    "device": "sim0",
                    "target": 1,
                    "t": [0.0, 0.0, 0.0],
                    "q": [math.cos(a / 2), 0.0, math.sin(a / 2), 0.0],
                }
            )
        )
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.gl
def test_render_gif_has_one_frame_per_tick(egl_ctx, tmp_path, capsys):
    poses = tmp_path / "poses.jsonl"
    write_poses(poses, n=25, duration_s=1.5)
    out = tmp_path / "out.gif"
    rc = main(["render", str(poses), "--out", str(out), "--size", "160x120", "--fps", "10"])
    assert rc == 0
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.size == (160, 120)
        assert im.n_frames == 16  # 1.5 s at 10 fps: t = 0, 0.1, ..., 1.5
        assert im.info["duration"] == 100
    assert "wrote 16 frames" in capsys.readouterr().out


@pytest.mark.gl
def test_render_png_frames_into_a_directory(egl_ctx, tmp_path):
    poses = tmp_path / "poses.jsonl"
    write_poses(poses, n=5, duration_s=0.5)
    out = tmp_path / "frames"
    rc = main(["render", str(poses), "--out", str(out), "--size", "64x48", "--fps", "8"])
    assert rc == 0
    files = sorted(out.iterdir())
    assert [f.name for f in files] == [f"frame_{i:05d}.png" for i in range(5)]
    first, last = (Image.open(f).convert("RGB") for f in (files[0], files[-1]))
    assert first.size == (64, 48)
    assert first.tobytes() != last.tobytes()  # the cube turned


@pytest.mark.gl
def test_identical_poses_still_give_every_gif_frame(egl_ctx, tmp_path):
    # GIF writers merge identical consecutive frames; the HUD's clock keeps them apart
    poses = tmp_path / "still.jsonl"
    still = {"seq": 1, "device": "d", "target": 1, "t": [0, 0, 0], "q": [1, 0, 0, 0]}
    poses.write_text(
        json.dumps({**still, "t_ns": 0}) + "\n" + json.dumps({**still, "seq": 2, "t_ns": S}) + "\n"
    )
    out = tmp_path / "still.gif"
    assert main(["render", str(poses), "--out", str(out), "--size", "64x48", "--fps", "5"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == 6


def test_bad_pose_file_is_one_line_error_with_line_number(tmp_path, capsys):
    poses = tmp_path / "bad.jsonl"
    write_poses(poses, n=3, duration_s=1.0)
    with poses.open("a") as f:
        f.write('{"seq": 4, "t_ns": "soon"}\n')
    rc = main(["render", str(poses), "--out", str(tmp_path / "x.gif")])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"{poses}:4:" in err
    assert "Traceback" not in err
    assert not (tmp_path / "x.gif").exists()


def test_render_rejects_bad_flags(tmp_path, capsys):
    with pytest.raises(SystemExit) as ei:
        main(["render", "p.jsonl", "--out", "o.gif", "--size", "big"])
    assert ei.value.code == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "p.jsonl"), "--out", "o.gif", "--fps", "0"]) == 2


def test_bad_model_is_one_line_error(tmp_path, capsys):
    poses = tmp_path / "p.jsonl"
    write_poses(poses, n=2, duration_s=0.1)
    rc = main(["render", str(poses), "--out", str(tmp_path / "o.gif"), "--model", "nope.obj"])
    assert rc == 2
    assert "nope.obj: no such file" in capsys.readouterr().err


def test_view_without_display_says_what_to_do(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", "--local"]) == 2
    err = capsys.readouterr().err
    assert "no display" in err and "trackballd render" in err


@pytest.mark.gl
@pytest.mark.parametrize("simulated", [True, False])
def test_demo_gif(egl_ctx, tmp_path, simulated):
    out = demo_gif(tmp_path / "demo.gif", 1.0, size=(96, 72), fps=10, use_simulated=simulated)
    with Image.open(out) as im:
        assert im.n_frames == 10
        im.seek(0)
        a = im.convert("RGB").tobytes()
        im.seek(9)
        b = im.convert("RGB").tobytes()
    assert a != b


def test_render_replays_a_log_of_readings_first(egl_ctx, tmp_path, capsys):
    """`render LOG` on a recording with readings only: replayed offline, then rendered.
    The frame count follows the readings' time span (1.0 s at 10 fps: 11 frames)."""
    from PIL import Image

    from trackballd.devices.formats.logfile import LogWriter
    from trackballd.devices.readings import RelativeMotion

    log = tmp_path / "drag.jsonl"
    with LogWriter(log, compact=False) as w:
        for i in range(101):  # a 1 s drag to the right with the left button held
            w.append(RelativeMotion(2, 0, buttons=1, t_ns=i * 10_000_000, seq=i, device_id="m"))
    out = tmp_path / "drag.gif"
    rc = main(["render", str(log), "--out", str(out), "--size", "80x60", "--fps", "10"])
    assert rc == 0, capsys.readouterr().err
    with Image.open(out) as im:
        assert im.n_frames == 11
        first = im.convert("RGB").tobytes()
        im.seek(im.n_frames - 1)
        last = im.convert("RGB").tobytes()
    assert first != last  # the drag turned the cube


@pytest.mark.gl
def test_gif_frame_delays_carry_the_remainder(egl_ctx, tmp_path):
    """15 fps is 6.67 cs a frame: rounding each to 7 cs would play 5 % slow, truncating
    to 6 cs 10 % fast. Read back, the delays add up to the real duration."""
    poses = tmp_path / "poses.jsonl"
    write_poses(poses, n=31, duration_s=2.0)
    out = tmp_path / "out.gif"
    assert main(["render", str(poses), "--out", str(out), "--size", "64x48", "--fps", "15"]) == 0
    with Image.open(out) as im:
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
    assert len(delays) == 31  # 2 s at 15 fps: t = 0 .. 2.0
    assert set(delays) == {60, 70}
    assert abs(sum(delays) - 31 * 1000 / 15) <= 10  # within one GIF tick of n / fps


def test_out_paths_follow_one_rule(tmp_path, capsys):
    poses = tmp_path / "poses.jsonl"
    write_poses(poses, n=5, duration_s=0.5)
    for out, why in (
        (tmp_path / "x.png", "would become a directory"),
        (tmp_path / "missing" / "x.gif", "does not exist"),
    ):
        assert main(["render", str(poses), "--out", str(out)]) == 2
        assert why in capsys.readouterr().err
        assert not out.exists()
    for args in (["--out", str(tmp_path / "d.png")], ["--out", "/nonexistent/x.gif"]):
        assert main(["demo", "--headless", "--seconds", "1", *args]) == 2
        assert "Traceback" not in capsys.readouterr().err
    assert not (tmp_path / "d.png").exists() and not os.path.exists("/nonexistent")
    assert main(["demo", "--headless", "--seconds", "0"]) == 2
    assert "--seconds 0: must be > 0" in capsys.readouterr().err


def test_render_says_it_wants_poses(tmp_path, capsys):
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    junk = tmp_path / "notes.txt"
    junk.write_text("hello\n")
    for path, what in ((empty, "the file is empty"), (junk, "neither poses nor a recording")):
        assert main(["render", str(path), "--out", str(tmp_path / "o.gif")]) == 2
        assert f"{what}; want pose JSON lines" in capsys.readouterr().err


@pytest.mark.gl
def test_render_samples_beyond_the_context_say_so(egl_ctx, tmp_path, capsys):
    poses = tmp_path / "poses.jsonl"
    write_poses(poses, n=5, duration_s=0.5)
    too_many = egl_ctx.max_samples * 2
    if too_many not in (2, 4, 8):
        pytest.skip(f"this context supports {egl_ctx.max_samples} samples: all choices fit")
    rc = main(["render", str(poses), "--out", str(tmp_path / "o.gif"), "--samples", str(too_many)])
    assert rc == 2
    assert f"supports at most {egl_ctx.max_samples}" in capsys.readouterr().err


@pytest.mark.gl
def test_render_a_recording_with_the_config_it_is_used_with(egl_ctx, tmp_path, capsys):
    """A dedicated trackball's recording has motion but no button: with the recorded
    (default) mapping nothing is dragged and render says to pass --config; with a
    config where the device rotates on any motion (`always_drag`), it renders."""
    from trackballd.devices.formats.logfile import LogWriter
    from trackballd.devices.readings import RelativeMotion

    log = tmp_path / "ball.jsonl"
    with LogWriter(log, compact=False) as w:
        for i in range(51):  # the ball rolled right, no button
            w.append(RelativeMotion(3, 0, t_ns=i * 10_000_000, seq=i, device_id="ball"))
    out = tmp_path / "ball.gif"
    args = ["render", str(log), "--out", str(out), "--size", "64x48", "--fps", "10"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--config FILE" in err and "gives no poses" in err
    assert not out.exists()
    cfg = tmp_path / "ball.toml"
    cfg.write_text("[profiles.default]\nalways_drag = true\n")
    assert main([*args, "--config", str(cfg)]) == 0, capsys.readouterr().err
    with Image.open(out) as im:
        assert im.n_frames == 6


@pytest.mark.gl
def test_render_draws_the_recorded_scene(egl_ctx, tmp_path, capsys):
    """A log records the daemon's scene in its header: render draws from that eye
    (z = 9 here), not the viewer's default (z = 4), so the cube is smaller."""
    cfg_far = tmp_path / "far.toml"
    cfg_far.write_text("[scene.eye]\ntranslation = [0.0, 0.0, 9.0]\n")
    log = tmp_path / "far.jsonl"
    rc = main(
        ["record", "sim://drag?rate=200", "-o", str(log), "--duration", "0.5",
         "--config", str(cfg_far)]
    )  # fmt: skip
    assert rc == 0, capsys.readouterr().err

    n = iter(range(10))

    def first_frame(*extra: str) -> bytes:
        out = tmp_path / f"f{next(n)}.gif"
        args = ["render", str(log), "--out", str(out), "--size", "64x48", "--fps", "5"]
        assert main([*args, *extra]) == 0, capsys.readouterr().err
        with Image.open(out) as im:
            return im.convert("RGB").tobytes()

    recorded = first_frame()
    near = tmp_path / "near.toml"
    near.write_text("[scene.eye]\ntranslation = [0.0, 0.0, 4.0]\n")
    # replaying with the same configuration draws the same frame; a nearer eye does not
    assert recorded == first_frame("--config", str(cfg_far))
    assert recorded != first_frame("--config", str(near))
