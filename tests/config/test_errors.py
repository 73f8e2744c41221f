"""Every key is validated, and every error names the file, the key path and what is allowed."""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

from trackballd.config import load_config
from trackballd.errors import ConfigError

from .toml_writer import dumps

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "config" / "trackballd.toml"


def dotted(path: tuple[str | int, ...]) -> str:
    """The key path as the docs spell it (an independent re-statement of the rule)."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        elif re.fullmatch(r"[A-Za-z0-9_-]+", p):
            out += ("." if out else "") + p
        else:
            out += ("." if out else "") + '"' + p + '"'
    return out


def load_text(tmp_path: Path, text: str, name: str = "bad.toml"):
    f = tmp_path / name
    f.write_text(text, encoding="utf-8")
    missing = tmp_path / "missing.toml"
    return f, (lambda: load_config(f, system_path=missing, user_path=missing))


def expect_error(tmp_path: Path, text: str, key: str, *fragments: str) -> str:
    f, load = load_text(tmp_path, text)
    with pytest.raises(ConfigError) as ei:
        load()
    msg = str(ei.value)
    assert f"{f}: {key}: " in msg, msg
    for frag in fragments:
        assert frag in msg, (frag, msg)
    return msg


def example_doc() -> dict[str, Any]:
    return tomllib.loads(EXAMPLE.read_text(encoding="utf-8"))


def leaves(doc: Any, path: tuple = ()) -> list[tuple[tuple, Any]]:
    if isinstance(doc, dict):
        out = []
        for k, v in doc.items():
            out += leaves(v, (*path, k))
        return out
    if isinstance(doc, list) and doc and all(isinstance(x, dict) for x in doc):
        out = []
        for i, v in enumerate(doc):
            out += leaves(v, (*path, i))
        return out
    return [(path, doc)]


def tables(doc: Any, path: tuple = ()) -> list[tuple]:
    out = []
    if isinstance(doc, dict):
        out.append(path)
        for k, v in doc.items():
            out += tables(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            if isinstance(v, dict):
                out += tables(v, (*path, i))
    return out


def set_at(doc: Any, path: tuple, value: Any) -> None:
    for p in path[:-1]:
        doc = doc[p]
    doc[path[-1]] = value


def wrong_type(v: Any) -> Any:
    if isinstance(v, bool):
        return "yes"
    if isinstance(v, (int, float)):
        return "5"
    if isinstance(v, str):
        return 5
    if isinstance(v, list):
        return "not an array"
    raise AssertionError(v)


EXAMPLE_LEAVES = leaves(example_doc())
EXAMPLE_TABLES = tables(example_doc())


def test_the_example_covers_every_section() -> None:
    tops = {p[0] for p, _ in EXAMPLE_LEAVES}
    assert tops == {"daemon", "profiles", "scene", "outputs"}  # devices: commented examples
    assert len(EXAMPLE_LEAVES) > 40


@pytest.mark.parametrize("path,value", EXAMPLE_LEAVES, ids=[dotted(p) for p, _ in EXAMPLE_LEAVES])
def test_wrong_type_names_file_and_key(tmp_path: Path, path: tuple, value: Any) -> None:
    doc = example_doc()
    set_at(doc, path, wrong_type(value))
    msg = expect_error(tmp_path, dumps(doc), dotted(path), "got")
    assert "\n" not in msg  # one problem, one line


@pytest.mark.parametrize("path", EXAMPLE_TABLES, ids=[dotted(p) or "top" for p in EXAMPLE_TABLES])
def test_unknown_key_in_every_table(tmp_path: Path, path: tuple) -> None:
    doc = example_doc()
    node: Any = doc
    for p in path:
        node = node[p]
    key = dotted((*path, "bogus_key"))
    if path == ("profiles",):
        # Any name is a profile key here, so the value must be a profile table.
        node["bogus_key"] = 1
        expect_error(tmp_path, dumps(doc), key, "expected a table")
        return
    # [outputs.stream] is empty in the example; its keys are tcp and token.
    sibling = next(iter(node), "tcp")
    node["bogus_key"] = 1
    msg = expect_error(tmp_path, dumps(doc), key, "unknown key", "allowed keys here: ")
    assert sibling in msg.split("allowed keys here:")[1]


# (TOML, key path, fragments the message must contain)
CASES = [
    # enums list their allowed values
    ('[daemon]\nlog_level = "verbose"', "daemon.log_level", "'debug'", "'error'", "'verbose'"),
    (
        '[profiles."046d:c408"]\nmode = "spin"',
        'profiles."046d:c408".mode',
        "'arcball', 'trackball', 'rolling' or 'turntable'",
    ),
    ('[profiles.x]\nconstraint_axis = "w"', "profiles.x.constraint_axis", "'camera_x'", "'body_z'"),
    ('[scene]\nsphere_mapping = "cube"', "scene.sphere_mapping", "'clamp' or 'hyperbolic'"),
    # ranges
    ("[profiles.x]\ngain = 0.0", "profiles.x.gain", "greater than 0"),
    ("[profiles.x]\ncounts_per_inch = -400.0", "profiles.x.counts_per_inch", "greater than 0"),
    ("[profiles.x]\nball_diameter_mm = 0", "profiles.x.ball_diameter_mm", "greater than 0"),
    ("[profiles.x]\ndeadzone = -1.0", "profiles.x.deadzone", "greater than or equal to 0"),
    ("[profiles.x]\nfull_scale = 0.0", "profiles.x.full_scale", "greater than 0"),
    ("[profiles.x]\nrotation_speed = -3.0", "profiles.x.rotation_speed", "equal to 0"),
    ("[profiles.x]\ngain = nan", "profiles.x.gain", "finite"),
    ("[profiles.x]\nwheel_step = inf", "profiles.x.wheel_step", "finite"),
    (
        "[profiles.x]\naxis_map = [0, 1, 2, 3, 4, 6]",
        "profiles.x.axis_map[5]",
        "less than or equal to 5",
    ),
    ("[profiles.x]\naxis_map = [0, 1, 2]", "profiles.x.axis_map", "exactly 6 items, got 3"),
    ("[profiles.x]\ninvert_axes = [true]", "profiles.x.invert_axes", "exactly 6 items"),
    ("[profiles.x]\naxis_scale = [1, 1, 1, 1, 1, 1, 1]", "profiles.x.axis_scale", "exactly 6"),
    (
        "[profiles.x.buttons]\nrotate = [0]",
        "profiles.x.buttons.rotate[0]",
        "greater than or equal to 1",
    ),
    (
        "[profiles.x.buttons]\nreset = [17]",
        "profiles.x.buttons.reset[0]",
        "less than or equal to 16",
    ),
    ('[profiles.x.buttons]\nzoom = "3"', "profiles.x.buttons.zoom", "expected an array"),
    ("[profiles.x]\nbuttons = { spin = [1] }", "profiles.x.buttons.spin", "unknown key", "rotate"),
    ("[daemon]\nstale_after_ms = 0", "daemon.stale_after_ms", "greater than or equal to 1"),
    ("[daemon]\nstale_after_ms = 1.5", "daemon.stale_after_ms", "expected an integer"),
    ('[daemon]\nsocket = ""', "daemon.socket", "non-empty path"),
    ("[daemon]\nrecord = 3", "daemon.record", "path"),
    ('[daemon]\nrecord = "~no_such_user_zz/r.log"', "daemon.record", "cannot expand"),
    ("[scene.viewport]\nwidth = 0", "scene.viewport.width", "greater than or equal to 1"),
    ("[scene.viewport]\nfovy_deg = 180.0", "scene.viewport.fovy_deg", "less than 180"),
    ("[scene.viewport]\nz_near = 0.0", "scene.viewport.z_near", "greater than 0"),
    ("[scene]\nsphere_radius = 1.5", "scene.sphere_radius", "less than or equal to 1"),
    ("[scene]\ntarget = -1", "scene.target", "greater than or equal to 0"),
    ("[scene.eye]\ntranslation = [0, 0]", "scene.eye.translation", "exactly 3 items, got 2"),
    ('[[scene.objects]]\nrotation = [1, 0, 0, "0"]', "scene.objects[0].rotation[3]", "a number"),
    ("[outputs.opentrack]\nport = 0", "outputs.opentrack.port", "greater than or equal to 1"),
    ("[outputs.opentrack]\nport = 70000", "outputs.opentrack.port", "less than or equal to 65535"),
    ('[outputs.opentrack]\nhost = ""', "outputs.opentrack.host", "at least 1"),
    ("[outputs.opentrack]\ncm_per_unit = 0.0", "outputs.opentrack.cm_per_unit", "greater than 0"),
    ("[outputs.opentrack]\nmax_rate_hz = -1.0", "outputs.opentrack.max_rate_hz", "equal to 0"),
    ("[profiles.x]\nconstraint_vector = [0, 0, 0]", "profiles.x.constraint_vector", "non-zero"),
    ("[profiles.x]\nconstraint_vector = [0, 1]", "profiles.x.constraint_vector", "exactly 3"),
    ("[profiles.x]\nmax_dt_s = 0.0", "profiles.x.max_dt_s", "greater than 0"),
    ("[outputs.spnav]\nrate_hz = 0.5", "outputs.spnav.rate_hz", "greater than or equal to 1"),
    ("[outputs.spnav]\nrate_hz = 5000", "outputs.spnav.rate_hz", "less than or equal to 1000"),
    ("[outputs.spnav]\nsensitivity = 0.0", "outputs.spnav.sensitivity", "greater than 0"),
    ("[outputs.spnav]\nenabled = 1", "outputs.spnav.enabled", "true or false"),
    # the stream's TCP address and token
    ('[outputs.stream]\ntcp = "7878"', "outputs.stream.tcp", "HOST:PORT"),
    ('[outputs.stream]\ntcp = "127.0.0.1:http"', "outputs.stream.tcp", "HOST:PORT"),
    ('[outputs.stream]\ntcp = "127.0.0.1:65536"', "outputs.stream.tcp", "0..65535"),
    ('[outputs.stream]\ntcp = "::1:7878"', "outputs.stream.tcp", "brackets"),
    ('[outputs.stream]\ntcp = "[::g]:7878"', "outputs.stream.tcp", "not an IPv6 address"),
    ('[outputs.stream]\ntcp = "a b:7878"', "outputs.stream.tcp", "host name"),
    ('[outputs.stream]\ntoken = "short"', "outputs.stream.token", "at least 16"),
    (
        '[outputs.stream]\ntoken = "has a space in it, long"',
        "outputs.stream.token",
        "without spaces",
    ),
    ('[outputs.stream]\ntcp = "0.0.0.0:7878"', "outputs.stream.tcp", "token is required"),
    ('[outputs.stream]\ntcp = "192.168.1.5:0"', "outputs.stream.tcp", "not a loopback"),
    ('[outputs.stream]\ntcp = "[::]:7878"', "outputs.stream.tcp", "token is required"),
    ('[outputs.stream]\ntcp = "example.org:7878"', "outputs.stream.tcp", "token is required"),
    # devices
    (
        '[[devices]]\nurl = "usb://046d:c408"',
        "devices[0].url",
        "unknown device URL scheme",
        "hid://",
    ),
    (
        '[[devices]]\nurl = "sim://circle"\n[[devices]]\nurl = "tty:/dev/ttyS0"',
        "devices[1].url",
        "serial://",
    ),
    ('[[devices]]\nid = "a"', "devices[0].url", "required key is missing"),
    ("[[devices]]\nurl = 5", "devices[0].url", "expected a string"),
    ('[[devices]]\nurl = "hid://[zz"', "devices[0].url", "malformed device URL"),
    ('[[devices]]\nurl = "sim://circle"\nid = ""', "devices[0].id", "at least 1"),
    ('[[devices]]\nurl = "sim://circle"\nname = "x"', "devices[0].name", "unknown key", "url"),
    (
        '[[devices]]\nurl = "sim://circle"\nprofile = "nope"',
        "devices[0].profile",
        "no profile 'nope'",
        "trackball",
    ),
    (
        '[[devices]]\nurl = "sim://circle?rate=1"\n[[devices]]\nurl = "sim://circle?rate=2"',
        "devices[1].url",
        "already used by devices[0]",
    ),
    (
        '[[devices]]\nurl = "sim://a"\nid = "x"\n[[devices]]\nurl = "sim://b"\nid = "x"',
        "devices[1].id",
        "'x' is already used",
    ),
    ("devices = 3", "devices", "expected an array"),
    # profile keys
    (
        '[profiles."046d:zzzz"]\ngain = 1.0',
        'profiles."046d:zzzz"',
        "not a USB VID:PID",
        "046d:c408",
    ),
    ('[profiles."046d:c408a"]\ngain = 1.0', 'profiles."046d:c408a"', "not a USB VID:PID"),
    ('[profiles."046d:"]\ngain = 1.0', 'profiles."046d:"', "not a USB VID:PID"),
    ('[profiles."my ball"]\ngain = 1.0', 'profiles."my ball"', "profile name"),
    ('[profiles.x]\ninherits = "y"', "profiles.x.inherits", "no profile 'y'"),
    (
        '[profiles.a]\ninherits = "b"\n[profiles.b]\ninherits = "a"',
        "profiles.a.inherits",
        "in a circle: a -> b -> a",
    ),
    ("profiles = 1", "profiles", "expected a table"),
    # scene rules across keys
    (
        "[scene.eye]\nrotation = [1, 0, 0, 0]\naxis = [0, 1, 0]\nangle_deg = 30.0",
        "scene.eye.rotation",
        "not both",
    ),
    ("[scene.eye]\nrotation = [2, 0, 0, 0]", "scene.eye.rotation", "unit quaternion", "norm is 2"),
    ("[scene.eye]\naxis = [0, 1, 0]", "scene.eye.angle_deg", "give both"),
    ("[scene.eye]\nangle_deg = 10.0", "scene.eye.axis", "give both"),
    ("[scene.eye]\naxis = [0, 0, 0]\nangle_deg = 10.0", "scene.eye.axis", "non-zero"),
    (
        "[[scene.objects]]\n[[scene.objects]]\nrotation = [0, 0, 0, 0]",
        "scene.objects[1].rotation",
        "unit",
    ),
    ("[scene]\ntarget = 2", "scene.target", "there is 1 object", "1..1"),
    ("[scene.viewport]\nz_near = 10.0\nz_far = 5.0", "scene.viewport.z_far", "greater than z_near"),
    ("[scene]\nobjects = 3", "scene.objects", "expected an array"),
    ("daemon = []", "daemon", "expected a table"),
    ("[bogus]\nx = 1", "bogus", "unknown key", "daemon", "devices", "profiles", "scene", "outputs"),
]


@pytest.mark.parametrize("text,key,fragments", [(c[0], c[1], c[2:]) for c in CASES])
def test_bad_value_error_names_file_key_and_allowed(
    tmp_path: Path, text: str, key: str, fragments: tuple[str, ...]
) -> None:
    expect_error(tmp_path, text, key, *fragments)


def test_several_problems_are_all_reported(tmp_path: Path) -> None:
    text = '[daemon]\nlog_level = "loud"\nstale_after_ms = "x"\n[outputs.spnav]\nrate_hz = 0'
    f, load = load_text(tmp_path, text)
    with pytest.raises(ConfigError) as ei:
        load()
    msg = str(ei.value)
    assert msg.startswith("3 problems")
    for key in ("daemon.log_level", "daemon.stale_after_ms", "outputs.spnav.rate_hz"):
        assert f"{f}: {key}: " in msg


def test_invalid_toml_names_file_and_line(tmp_path: Path) -> None:
    f, load = load_text(tmp_path, "[daemon]\nlog_level = info\n")
    with pytest.raises(ConfigError, match=re.escape(f"{f}: invalid TOML: ") + ".*line 2"):
        load()


def test_not_utf8_and_directory_and_huge(tmp_path: Path) -> None:
    missing = tmp_path / "missing.toml"
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'[daemon]\nlog_level = "\xe9"\n')
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(bad, system_path=missing, user_path=missing)
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(tmp_path, system_path=missing, user_path=missing)
    huge = tmp_path / "huge.toml"
    huge.write_bytes(b"#" * (2 << 20))
    with pytest.raises(ConfigError, match="larger than"):
        load_config(huge, system_path=missing, user_path=missing)


def test_deep_nesting_is_a_config_error(tmp_path: Path) -> None:
    f, load = load_text(tmp_path, "x = " + "[" * 5000 + "]" * 5000)
    with pytest.raises(ConfigError, match=re.escape(str(f))):
        load()


def test_unreadable_file(tmp_path: Path) -> None:
    import os

    if os.geteuid() == 0:
        pytest.skip("root reads any file; permission errors cannot be provoked")
    f = tmp_path / "secret.toml"
    f.write_text("")
    f.chmod(0)
    missing = tmp_path / "missing.toml"
    with pytest.raises(ConfigError, match="permission denied"):
        load_config(f, system_path=missing, user_path=missing)


def test_a_good_document_after_bad_ones_still_loads(tmp_path: Path) -> None:
    # No state leaks between loads (the builtin layer is re-read each time).
    doc = copy.deepcopy(example_doc())
    _, load = load_text(tmp_path, dumps(doc), "good.toml")
    assert load().daemon.log_level == "info"
