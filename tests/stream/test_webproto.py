"""webproto, sans-I/O: the client message decoder never raises; the query string rules."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trackballd.stream import protocol as P
from trackballd.stream import webproto as W

from .streamkit import pose

_json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.integers(min_value=10**308, max_value=10**320)  # too big for a float
    | st.floats()
    | st.text(max_size=20),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.text(max_size=300), st.binary(max_size=64)))
def test_any_message_is_an_event_or_an_error_never_an_exception(data) -> None:
    ev = W.parse_client_message(data)
    assert isinstance(
        ev, (W.WebError, P.Reset, P.SelectTarget, P.SetMode, P.SetViewport, P.Subscribe)
    )
    if isinstance(ev, W.WebError):
        assert json.loads(ev.text)["type"] == "error"


@settings(max_examples=400, deadline=None)
@given(
    st.sampled_from(sorted(W.CONTROL_TYPES)),
    st.dictionaries(
        st.sampled_from(
            ["id", "mode", "target", "width", "height", "fovy_deg", "eye", "max_rate_hz", "targets"]
        ),
        _json_values,
        max_size=6,
    ),
)
def test_typed_messages_with_random_fields_never_raise(kind: str, fields: dict) -> None:
    try:
        text = json.dumps({"type": kind, **fields})
    except ValueError:
        return
    ev = W.parse_client_message(text)
    if isinstance(ev, P.SetViewport):  # whatever got through is valid by protocol.py's rules
        assert P.viewport_problem(ev.width, ev.height, ev.fovy_deg, ev.eye) is None


def test_the_pose_message_is_the_json_line_with_a_type() -> None:
    p = pose(5, target=2)
    obj = json.loads(W.pose_json(p))
    assert obj.pop("type") == "pose"
    assert obj == {
        "seq": 5,
        "t_ns": p.t_ns,
        "device": "sim0",
        "target": 2,
        "t": list(p.rbt.t),
        "q": list(p.rbt.r),
    }


@pytest.mark.parametrize(
    ("query", "want"),
    [
        ("", W.ConnectOptions()),
        ("max_rate_hz=60", W.ConnectOptions(max_rate_hz=60)),
        ("format=binary&targets=0,2", W.ConnectOptions(fmt="binary", target_mask=0b101)),
        ("token=abc", W.ConnectOptions(token="abc")),
    ],
)
def test_query_options(query: str, want: W.ConnectOptions) -> None:
    assert W.parse_query(query) == want


@pytest.mark.parametrize(
    ("query", "needle"),
    [
        ("max_rate_hz=-1", "max_rate_hz"),
        ("max_rate_hz=100001", "max_rate_hz"),
        ("max_rate_hz=1&max_rate_hz=2", "given 2 times"),
        ("targets=64", "targets"),
        ("format=cbor", "format"),
        ("zoom=2", "unknown query parameter"),
    ],
)
def test_bad_query_options_say_what_is_wrong(query: str, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        W.parse_query(query)
