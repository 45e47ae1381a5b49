"""The actor standing on more than its feet (support_phases.actor_off_feet) and the hull margin it
uses (support_polygon.points_hull_margin)."""

from __future__ import annotations

import numpy as np
import pytest

from retarget_ros.support_phases import ACTOR_OFF_FEET_M, ACTOR_OFF_FEET_S, actor_off_feet
from retarget_ros.support_polygon import points_hull_margin

RATE = 100.0


def test_hull_margin_inside_outside_on_a_segment_and_a_point():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    pts = np.array([[0.5, 0.25], [1.5, 0.5], [2.0, 2.0], [0.5, 0.5]])
    V = np.stack([square, square, square, square[[0, 0, 1, 1]]])  # the last: the segment (0,0)-(1,0)
    m = points_hull_margin(pts, V, np.array([False, False, False, False]))
    assert m[0] == pytest.approx(0.25)
    assert m[1] == pytest.approx(-0.5)
    assert m[2] == pytest.approx(-np.sqrt(2.0))
    assert m[3] == pytest.approx(-0.5)  # a segment has no inside
    one = points_hull_margin(np.array([[3.0, 4.0]]), np.zeros((1, 1, 2)))
    assert one[0] == pytest.approx(-5.0)
    assert np.isnan(points_hull_margin(pts[:1], V[:1], np.array([True]))[0])


def feet(T: int, left_down=None, right_down=None):
    """Feet 0.2 m apart (y +-0.1) with heel and toe points 0.1 m either side of the sole centre."""
    sole = {"left": np.tile([0.0, 0.1, 0.0], (T, 1)), "right": np.tile([0.0, -0.1, 0.0], (T, 1))}
    points = {f: [sole[f] + [-0.1, 0.0, 0.0], sole[f] + [0.1, 0.0, 0.0]] for f in sole}
    contact = {"left": np.ones(T, bool) if left_down is None else left_down,
               "right": np.ones(T, bool) if right_down is None else right_down}
    return sole, points, contact


def test_a_com_long_off_the_feet_makes_a_window_and_a_short_one_does_not():
    T = 300
    sole, points, contact = feet(T)
    com = np.zeros((T, 2))
    com[50:100, 0] = 0.1 + 0.3  # 0.3 m beyond the toes for 0.5 s
    com[200:210, 0] = 0.1 + 0.3  # ... and for 0.1 s, as a step's fall before its heel strike
    distance, windows = actor_off_feet(com, contact, sole, RATE, points)
    assert windows == [(50, 99)]
    assert distance[60] == pytest.approx(0.3) and distance[205] == pytest.approx(0.3)
    assert np.all(distance[:50] == 0.0)  # between the feet: inside
    # the thresholds as documented: just under ACTOR_OFF_FEET_M, or just shorter than ACTOR_OFF_FEET_S, is none
    com[50:100, 0] = 0.1 + ACTOR_OFF_FEET_M - 0.01
    assert actor_off_feet(com, contact, sole, RATE, points)[1] == []
    com[50:100, 0] = 0.4
    com[50 + int(ACTOR_OFF_FEET_S * RATE) - 1:100, 0] = 0.0
    assert actor_off_feet(com, contact, sole, RATE, points)[1] == []


def test_a_swing_foot_leaves_the_hull_and_unknown_or_flight_frames_are_nan():
    T = 100
    right_down = np.ones(T, bool)
    left_down = np.ones(T, bool)
    left_down[20:80] = False  # the left foot swings: only the right foot supports
    sole, points, contact = feet(T, left_down, right_down)
    com = np.tile([0.0, 0.1], (T, 1))  # over the left foot
    distance, windows = actor_off_feet(com, contact, sole, RATE, points)
    assert distance[10] == 0.0 and distance[50] == pytest.approx(0.2)
    assert windows == [(20, 79)]
    # without heel and toe points, the sole centres make the hull
    distance_c, _ = actor_off_feet(com, contact, sole, RATE)
    assert distance_c[50] == pytest.approx(0.2)
    com[40:45] = np.nan
    right_down[60:62] = False  # both feet up for two frames (a bridged flight upstream)
    distance, windows = actor_off_feet(com, {"left": left_down, "right": right_down}, sole, RATE, points)
    assert np.all(np.isnan(distance[40:45])) and np.all(np.isnan(distance[60:62]))
    assert windows == [(20, 79)]  # the unknown frames do not split the window
