"""The NAVIGATE control message: every action and view round-trips through the real
sans-I/O server connection; bad codes and points are named errors, not exceptions."""

from __future__ import annotations

import math
import struct

import pytest

from trackballd.stream import protocol as P


def opened() -> P.ServerConnection:
    c = P.ServerConnection()
    (ev,) = c.receive_data(P.encode_hello())
    assert isinstance(ev, P.Opened)
    return c


@pytest.mark.parametrize("view", list(P.VIEW_CODES))
def test_snap_views_round_trip(view):
    (ev,) = opened().receive_data(P.encode_navigate(7, "snap", view))
    assert ev == P.Navigate(7, "snap", view=view)


@pytest.mark.parametrize("action", ["clear_pivot", "stop_spin", "undo", "redo"])
def test_plain_actions_round_trip(action):
    (ev,) = opened().receive_data(P.encode_navigate(3, action))
    assert ev == P.Navigate(3, action)


def test_pivot_round_trips_bit_for_bit():
    p = (0.1, -2.5e-7, 1234.5678)
    (ev,) = opened().receive_data(P.encode_navigate(9, "pivot", pivot=p))
    assert ev == P.Navigate(9, "pivot", pivot=p)


def test_encoder_refuses_what_the_server_would():
    with pytest.raises(ValueError, match="snap needs a view"):
        P.encode_navigate(1, "snap", "sideways")
    with pytest.raises(ValueError, match="finite"):
        P.encode_navigate(1, "pivot", pivot=(0.0, math.inf, 0.0))
    with pytest.raises(ValueError, match="action must be"):
        P.encode_navigate(1, "spin")


def _raw(action: int, view: int, xyz=(0.0, 0.0, 0.0)) -> bytes:
    payload = struct.pack("<IBB2x3d", 5, action, view, *xyz)
    return P.HEADER.pack(P.SYNC, P.MsgType.NAVIGATE, len(payload)) + payload


@pytest.mark.parametrize(
    ("frame", "words"),
    [
        (_raw(9, 0), "action must be"),
        (_raw(0, 42), "view must be"),
        (_raw(1, 0, (math.nan, 0.0, 0.0)), "pivot must be finite"),
        (_raw(1, 0, (2e6, 0.0, 0.0)), "pivot must be finite"),
    ],
)
def test_bad_values_are_named_errors(frame, words):
    (ev,) = opened().receive_data(frame)
    assert isinstance(ev, P.ErrorOut) and not ev.fatal
    assert words in ev.message


def test_wrong_size_is_bad_size():
    payload = struct.pack("<IBB2x", 5, 3, 0)
    (ev,) = opened().receive_data(P.HEADER.pack(P.SYNC, P.MsgType.NAVIGATE, len(payload)) + payload)
    assert isinstance(ev, P.ErrorOut) and "NAVIGATE payload is 32 bytes" in ev.message


def test_turntable_mode_on_the_wire():
    (ev,) = opened().receive_data(P.encode_set_mode(2, "turntable"))
    assert ev == P.SetMode(2, "turntable")


# ----- server -> client: STATE and SCENE ---------------------------------------------


def client() -> P.ClientConnection:
    c = P.ClientConnection()
    c.receive_data(P.encode_welcome(P.PROTOCOL_VERSION, 1000, 0))
    return c


def test_state_round_trips():
    for st in (
        P.State(2, 3, "turntable", (0.5, -1.0, 2.25), 3.5, True, 123),
        P.State(0, 1, "arcball", None, 0.0, False, 0),
    ):
        (ev,) = client().receive_data(P.encode_state(st))
        assert ev == st


def test_scene_of_many_targets_is_cut_into_frames_and_comes_back_bit_for_bit():
    import random

    from trackballd.geometry import Quat, RigTForm

    rnd = random.Random(1)
    poses = [
        RigTForm(
            (rnd.uniform(-9, 9), rnd.uniform(-9, 9), rnd.uniform(-9, 9)),
            Quat.from_axis_angle((rnd.random(), rnd.random(), 1.0), rnd.uniform(0, 3)),
        )
        for _ in range(40)
    ]
    frames = P.encode_scene(poses)
    assert len(frames) == 3 and all(len(f) <= 4 + P.MAX_SERVER_PAYLOAD for f in frames)
    c = client()
    got = {}
    for ev in c.receive_data(b"".join(frames)):
        assert isinstance(ev, P.ScenePoses)
        got.update(enumerate(ev.poses, start=ev.first))
    assert [got[i] for i in range(40)] == poses


def test_truncated_scene_is_a_protocol_error():
    from trackballd.errors import ProtocolError
    from trackballd.geometry import RigTForm

    (frame,) = P.encode_scene([RigTForm(), RigTForm()])
    bad = frame[:2] + struct.pack("<H", len(frame) - 4 - 8) + frame[4:-8]
    with pytest.raises(ProtocolError, match="SCENE"):
        client().receive_data(bad)
