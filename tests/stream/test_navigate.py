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
