"""Touch gestures as properties: a pure pinch changes only the distance, a pure twist only the
roll about the view axis, a two-finger pan keeps the object under the fingers, one finger is
the arcball (checked with scipy's Rotation as the oracle)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from trackballd.controller.touch import TouchView, gesture, window_point
from trackballd.devices.readings import Contact, Contacts

W, H = 1000, 700
VIEW = TouchView(W, H, center=(500.0, 350.0), radius=300.0, depth=-4.0, fovy_deg=60.0)
PAD = 10000  # the pad's logical range, both axes


def frame(*pts: tuple[float, float], ids: tuple[int, ...] | None = None) -> Contacts:
    ids = ids or tuple(range(10, 10 + len(pts)))
    cs = tuple(
        Contact(i, t, round(u * PAD), round(v * PAD))
        for i, (t, (u, v)) in enumerate(zip(ids, pts, strict=True))
    )
    return Contacts(cs, 0, PAD, 0, PAD)


coord = st.floats(0.15, 0.85)
pt = st.tuples(coord, coord)


def to_pad(x: float, y: float) -> tuple[float, float]:
    """Window pixels back to pad (u, v): the inverse of window_point."""
    return (x / (W - 1), 1.0 - y / (H - 1))


def quantized(u: float, v: float) -> tuple[float, float]:
    return (round(u * PAD) / PAD, round(v * PAD) / PAD)


@given(pt, pt, st.floats(0.5, 2.0))
def test_pure_pinch_changes_only_the_distance(
    a: tuple[float, float], b: tuple[float, float], k: float
) -> None:
    a, b = quantized(*a), quantized(*b)
    pa, pb = window_point(*a, VIEW), window_point(*b, VIEW)
    assume(math.dist(pa, pb) > 50)
    cx, cy = (pa[0] + pb[0]) / 2, (pa[1] + pb[1]) / 2
    qa = to_pad(cx + k * (pa[0] - cx), cy + k * (pa[1] - cy))
    qb = to_pad(cx + k * (pb[0] - cx), cy + k * (pb[1] - cy))
    assume(all(0 <= c <= 1 for c in (*qa, *qb)))
    g = gesture(frame(a, b), frame(qa, qb), VIEW)
    tol = 2.0 / math.dist(pa, pb)  # the pad's quantisation, relative to the distance
    assert g.zoom == pytest.approx(k, rel=2 * tol)
    assert abs(g.roll) < 2 * tol
    assert np.allclose(g.translation, 0.0, atol=2 * VIEW.radius * 1e-4)
    assert g.rotation == (1.0, 0.0, 0.0, 0.0) and g.fingers == 2


@given(pt, pt, st.floats(-2.5, 2.5))
def test_pure_twist_changes_only_the_roll(
    a: tuple[float, float], b: tuple[float, float], theta: float
) -> None:
    a, b = quantized(*a), quantized(*b)
    pa, pb = window_point(*a, VIEW), window_point(*b, VIEW)
    assume(math.dist(pa, pb) > 50)
    cx, cy = (pa[0] + pb[0]) / 2, (pa[1] + pb[1]) / 2
    c, s = math.cos(theta), math.sin(theta)

    def rot(p: tuple[float, float]) -> tuple[float, float]:
        x, y = p[0] - cx, p[1] - cy
        return to_pad(cx + c * x - s * y, cy + s * x + c * y)

    qa, qb = rot(pa), rot(pb)
    assume(all(0 <= v <= 1 for v in (*qa, *qb)))
    g = gesture(frame(a, b), frame(qa, qb), VIEW)
    tol = 2.0 / math.dist(pa, pb)
    assert g.roll == pytest.approx(theta, abs=2 * tol)
    assert g.zoom == pytest.approx(1.0, abs=2 * tol)
    assert np.allclose(g.translation, 0.0, atol=2 * VIEW.radius * 1e-4)
    # the roll is a rotation about the view axis by theta (scipy: x, y, z, w order)
    w, x, y, z = g.roll_quat
    r = Rotation.from_quat([x, y, z, w])
    assert r.as_rotvec() == pytest.approx([0, 0, g.roll], abs=1e-12)


def project(p: np.ndarray, view: TouchView) -> np.ndarray:
    """Pinhole projection of an eye-frame point to window pixels (independent of sphere.py)."""
    f = (view.height / 2) / math.tan(math.radians(view.fovy_deg) / 2)
    return np.array(
        [p[0] / -p[2] * f + (view.width - 1) / 2, p[1] / -p[2] * f + (view.height - 1) / 2]
    )


@given(pt, pt, st.floats(-0.1, 0.1), st.floats(-0.1, 0.1))
def test_two_finger_pan_keeps_the_object_under_the_fingers(
    a: tuple[float, float], b: tuple[float, float], du: float, dv: float
) -> None:
    a, b = quantized(*a), quantized(*b)
    assume(math.dist(window_point(*a, VIEW), window_point(*b, VIEW)) > 50)
    qa, qb = quantized(a[0] + du, a[1] + dv), quantized(b[0] + du, b[1] + dv)
    g = gesture(frame(a, b), frame(qa, qb), VIEW)
    assert g.zoom == pytest.approx(1.0, abs=1e-9) and abs(g.roll) < 1e-9
    # the object's point under the fingers' centroid, at the object's depth
    c0 = np.mean([window_point(*a, VIEW), window_point(*b, VIEW)], axis=0)
    c1 = np.mean([window_point(*qa, VIEW), window_point(*qb, VIEW)], axis=0)
    f = (H / 2) / math.tan(math.radians(VIEW.fovy_deg) / 2)
    z = VIEW.depth
    under = np.array([(c0[0] - (W - 1) / 2) * -z / f, (c0[1] - (H - 1) / 2) * -z / f, z])
    assert project(under, VIEW) == pytest.approx(c0)
    moved = under + np.array(g.translation)
    assert project(moved, VIEW) == pytest.approx(c1, abs=1e-6)


@given(pt, pt)
def test_one_finger_is_the_arcball(a: tuple[float, float], b: tuple[float, float]) -> None:
    g = gesture(frame(a, ids=(7,)), frame(b, ids=(7,)), VIEW)
    assert g.fingers == 1 and g.translation == (0.0, 0.0, 0.0) and g.zoom == 1.0

    def sphere(u: float, v: float) -> np.ndarray:  # the seed's clamp mapping, written again
        x, y = window_point(*quantized(u, v), VIEW)
        ox, oy = (x - 500.0) / 300.0, (y - 350.0) / 300.0
        r2 = ox * ox + oy * oy
        return (
            np.array([ox, oy, math.sqrt(1 - r2)])
            if r2 < 1
            else np.array([ox, oy, 0.0]) / math.sqrt(r2)
        )

    v1, v2 = sphere(*a), sphere(*b)
    w, x, y, z = g.rotation
    r = Rotation.from_quat([x, y, z, w])
    # arcball: twice the angle between the sphere points, about their cross product
    angle = 2 * math.acos(min(1.0, float(v1 @ v2)))
    assert r.magnitude() == pytest.approx(min(angle, 2 * math.pi - angle), abs=1e-7)
    axis = np.cross(v1, v2)
    if np.linalg.norm(axis) > 1e-6 and angle < math.pi:
        assert r.as_rotvec() / max(r.magnitude(), 1e-300) == pytest.approx(
            axis / np.linalg.norm(axis), abs=1e-6
        )


def test_relative_one_finger_drags_from_the_centre() -> None:
    # the same finger motion anywhere on the pad gives the same rotation (a trackball)
    g1 = gesture(frame((0.2, 0.2), ids=(1,)), frame((0.25, 0.2), ids=(1,)), VIEW, relative=True)
    g2 = gesture(frame((0.7, 0.8), ids=(1,)), frame((0.75, 0.8), ids=(1,)), VIEW, relative=True)
    assert g1.rotation == pytest.approx(g2.rotation)
    assert (
        Rotation.from_quat([*g1.rotation[1:], g1.rotation[0]]).as_rotvec()[1] > 0
    )  # +x drag: about +y


def test_grip_changes_do_nothing() -> None:
    one, two = frame((0.3, 0.3), ids=(1,)), frame((0.3, 0.3), (0.6, 0.6), ids=(1, 2))
    three = frame((0.3, 0.3), (0.6, 0.6), (0.5, 0.1), ids=(1, 2, 3))
    other = frame((0.31, 0.3), ids=(9,))  # a different finger
    for p, c in [
        (one, two),
        (two, one),
        (two, three),
        (three, three),
        (one, other),
        (frame(), frame()),
    ]:
        g = gesture(p, c, VIEW)
        assert (g.rotation, g.translation, g.zoom, g.roll) == (
            (1.0, 0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0),
            1.0,
            0.0,
        )
