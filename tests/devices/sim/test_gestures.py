"""The gesture script format: parsing, validation errors, and the geometry of each step."""

from __future__ import annotations

import bisect
import math
from pathlib import Path

import pytest

from trackballd.devices.sim.gestures import (
    BUILTIN_TOML,
    BUILTINS,
    STEP_TYPES,
    builtin,
    load_script,
    parse_script,
)
from trackballd.errors import ConfigError

NS = 1_000_000_000


def test_every_builtin_parses_and_is_closed_where_it_should_be() -> None:
    for name in BUILTINS:
        s = builtin(name, seed=7)
        assert s.total_ns > 0 and s.steps
    for name in ("circle", "figure8", "spin", "drag"):
        s = builtin(name)
        end = s.frame(s.total_ns - 1)
        assert (round(end.x, 6), round(end.y, 6)) == (0.0, 0.0), name  # the hand returns home


def test_circle_step_stays_on_its_circle_with_the_button_held() -> None:
    s = parse_script('[[step]]\ntype = "circle"\nradius = 50\nduration = 1.0\nstart_angle = 90')
    # Starting at the top of the circle (90 deg, y up on screen = -y), the centre is below.
    cx, cy = 0.0, 50.0
    for i in range(101):
        f = s.frame(i * NS // 100 if i < 100 else NS - 1)
        assert math.isclose(math.hypot(f.x - cx, f.y - cy), 50.0, abs_tol=1e-6)
        assert f.buttons == 1 and f.drag
    quarter = s.frame(NS // 4)  # counter-clockwise on screen from the top goes left
    assert quarter.x == pytest.approx(-50.0) and quarter.y == pytest.approx(50.0)


def test_figure8_is_gerono_lemniscate() -> None:
    s = parse_script('[[step]]\ntype = "figure8"\nsize = 80\nduration = 2.0\nbutton = "right"')
    for i in range(1, 200):
        f = s.frame(i * 2 * NS // 200)
        # Gerono: x^4 = a^2 (x^2 - y^2) for x = a sin t, y = a sin t cos t
        assert f.x**4 == pytest.approx(80**2 * (f.x**2 - f.y**2), abs=1e-3)
        assert f.buttons == 2


def test_drag_presses_moves_and_releases_in_order() -> None:
    s = parse_script(
        '[[step]]\ntype = "pause"\nduration = 0.1\n'
        '[[step]]\ntype = "drag"\ndx = 30\ndy = -40\nduration = 1.0\n'
        '[[step]]\ntype = "pause"\nduration = 0.1\n'
    )
    assert s.frame(0).buttons == 0
    assert s.frame(NS // 10).buttons == 1  # pressed at the drag's start
    end = s.frame(NS + NS // 10 - 1)
    assert (round(end.x, 3), round(end.y, 3)) == (30.0, -40.0) and end.buttons == 1
    assert s.frame(NS + NS // 10).buttons == 0
    assert s.next_edge(0) == NS // 10
    assert s.next_edge(NS // 10) == NS + NS // 10


def test_click_wheel_push_and_fault_steps() -> None:
    s = parse_script(
        '[[step]]\ntype = "click"\nbutton = "middle"\ncount = 2\nhold = 0.05\ninterval = 0.2\n'
        '[[step]]\ntype = "wheel"\nclicks = -3\nduration = 0.3\n'
        '[[step]]\ntype = "push"\nrz = 300\nduration = 1.0\nramp = 0.2\n'
        '[[step]]\ntype = "unplug"\nms = 250\n'
    )
    assert [s.frame(t).buttons for t in (0, NS // 40, NS // 10, NS // 5, NS // 5 + NS // 40)] == [
        4, 4, 0, 4, 4,
    ]  # fmt: skip
    assert s.frame(round(0.7 * NS) - 1).wheel == pytest.approx(-3.0)
    assert s.frame(round(1.2 * NS)).axes[5] == pytest.approx(300.0)
    assert s.frame(round(0.75 * NS)).axes[5] < 300.0  # ramping up
    assert s.frame(round(1.8 * NS)).mode == "unplug"
    assert s.total_ns == round(1.95 * NS)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('[[step]]\ntype = "circel"', "use one of"),
        (
            '[[step]]\ntype = "circle"\nradus = 3',
            r"step 1 \(circle\): unknown key\(s\) radus; known: .*radius",
        ),
        ('[[step]]\ntype = "circle"\nradius = "big"', "radius = 'big' must be a number"),
        ('[[step]]\ntype = "circle"\nradius = -1', "radius must be > 0"),
        ('[[step]]\ntype = "drag"\nbutton = "thumb"', "use one of none, left"),
        ('[[step]]\ntype = "pause"\nduration = 0', r"duration = 0.0 must be in \(0, 3600\]"),
        ('[[step]]\ntype = "pause"\nduration = 1\nms = 3', "not both"),
        ('[[step]]\ntype = "click"\nhold = 0.5\ninterval = 0.2', "hold must be shorter"),
        ('[[step]]\ntype = "spin"\nstrokes = 1.5', "whole number"),
        ('kind = "joystick"\n[[step]]\ntype = "pause"', "kind = 'joystick'"),
        ('rate = 9000\n[[step]]\ntype = "pause"', "1..8000"),
        ('colour = 1\n[[step]]\ntype = "pause"', "unknown key"),
        ('[faults]\ngarbage = 2\n[[step]]\ntype = "pause"', "probability"),
        ('name = "x"', "no steps"),
        ("[[step]\n", "not valid TOML"),
    ],
)
def test_script_errors_name_the_file_step_and_key(text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_script(text, "my.toml")


def test_load_script_from_a_file(tmp_path: Path) -> None:
    p = tmp_path / "g.toml"
    p.write_text('name = "mine"\nkind = "absolute"\nloop = false\n[[step]]\ntype = "circle"\n')
    s = load_script(p)
    assert (s.name, s.kind, s.loop) == ("mine", "absolute", False)
    with pytest.raises(ConfigError, match="not found"):
        load_script(tmp_path / "missing.toml")


def test_looping_accumulates_motion_and_repeats_edges() -> None:
    s = parse_script('[[step]]\ntype = "drag"\ndx = 10\nduration = 1.0')
    assert s.frame(2 * NS + NS // 2).x == pytest.approx(25.0)
    assert s.frame(2 * NS + NS // 2, accumulate=False).x == pytest.approx(5.0)
    once = parse_script('loop = false\n[[step]]\ntype = "drag"\ndx = 10\nduration = 1.0')
    assert once.frame(5 * NS).x == pytest.approx(10.0) and once.frame(5 * NS).buttons == 0


def test_documented_step_types_match_the_builtin_examples() -> None:
    assert set(STEP_TYPES) >= {
        "drag",
        "circle",
        "spin",
        "figure8",
        "click",
        "wheel",
        "push",
        "pause",
    }
    assert set(BUILTIN_TOML) == {"circle", "figure8", "spin", "drag", "sixdof", "tablet", "demo"}


@pytest.mark.parametrize("name", BUILTINS)
def test_buttons_and_mode_change_only_at_edges(name: str) -> None:
    """The device reports a button change at its edge, so there must be one wherever the
    buttons change: steps placed at float seconds (the demo's spin, 6.8 s in) put the
    change a nanosecond off their nominal edge."""
    s = builtin(name)
    edges = s._edges
    for t in range(0, s.total_ns, 997_000):  # ~1 ms, off every step's own grid
        i = bisect.bisect_right(edges, t) - 1
        at_edge, now = s.frame(edges[i] if i >= 0 else 0), s.frame(t)
        assert (now.buttons, now.mode) == (at_edge.buttons, at_edge.mode), t
