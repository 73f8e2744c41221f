"""`[controller]`: the navigation keys reach the PipelineConfig, bad values are named."""

from __future__ import annotations

import pytest

from trackballd.config import config_from_toml
from trackballd.controller import Pipeline, PipelineConfig
from trackballd.errors import ConfigError


def test_defaults_change_nothing():
    assert config_from_toml("").pipeline_config() == PipelineConfig()


def test_keys_reach_the_pipeline():
    cfg = config_from_toml(
        """
        [controller]
        up_axis = [0, 0, 1]
        pitch_limits_deg = [-80, 60]
        inertia = true
        damping = 1
        pivot = [0, 1, 0]
        zoom_to_cursor = true
        snap_duration_s = 0.25
        history = 5
        tick_hz = 90
        [profiles.default]
        mode = "turntable"
        buttons = { view_top = [4], undo = [5], snap = [6], turntable = [7] }
        """
    )
    pc = cfg.pipeline_config()
    assert (pc.up_axis, pc.pitch_limits_deg, pc.inertia, pc.damping_s) == (
        (0.0, 0.0, 1.0), (-80.0, 60.0), True, 1.0,
    )  # fmt: skip
    assert (pc.pivot, pc.zoom_to_cursor, pc.snap_duration_s, pc.history) == (
        (0.0, 1.0, 0.0), True, 0.25, 5,
    )  # fmt: skip
    assert pc.mapping.mode == "turntable"
    assert (pc.mapping.buttons.view_top, pc.mapping.buttons.undo) == (8, 16)
    assert pc.mapping.buttons.turntable == 64
    assert cfg.controller.tick_hz == 90.0
    Pipeline(pc)  # and the pipeline takes it


@pytest.mark.parametrize(
    ("line", "words"),
    [
        ("up_axis = [0, 0, 0]", "controller.up_axis: must be a non-zero vector"),
        ("pitch_limits_deg = [10, -10]", "low <= high"),
        ("pitch_limits_deg = [-95, 0]", "controller.pitch_limits_deg[0]"),
        ("damping = 0", "controller.damping"),
        ("tick_hz = 0", "controller.tick_hz"),
        ("inertai = true", "unknown key"),
    ],
)
def test_bad_values_are_named(line, words):
    with pytest.raises(ConfigError, match=words.replace("[", r"\[").replace("]", r"\]")):
        config_from_toml("[controller]\n" + line + "\n")
