"""Pivots on a supporting foot taken out of the actor motion (retarget_ros.pivots)."""

from __future__ import annotations

import numpy as np

from retarget_ros.footprint import DOUBLE, RIGHT
from retarget_ros.lower_body import rot_z_all
from retarget_ros.pivots import PivotOptions, find_pivots, foot_yaw

RATE = 100.0
T = 200


def _rz(yaw: np.ndarray, pitch: float = 0.0) -> np.ndarray:
    cp, sp = np.cos(pitch), np.sin(pitch)
    return rot_z_all(yaw) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])


def _pirouette(turn_rad: float = 3.0, rate_rad_s: float = 6.0):
    """Right foot planted at (0.3, -0.2), the body turning on it from 0.5 s; the left foot swings
    0.25 m beside it, turning with the body."""
    t = np.arange(T) / RATE
    heading = np.clip((t - 0.5) * rate_rad_s, 0.0, turn_rad)
    pivot = np.array([0.3, -0.2, 0.0])
    right = np.tile(pivot, (T, 1))
    side = np.column_stack([-np.sin(heading), np.cos(heading), np.zeros(T)])  # the body's left
    left = pivot + 0.25 * side + np.array([0.0, 0.0, 0.05])
    pelvis_R = _rz(heading)
    sole = {"left": left, "right": right}
    feet = {"left": _rz(heading), "right": _rz(heading)}
    return sole, feet, pelvis_R, np.full(T, RIGHT), heading


def test_a_pirouette_on_the_stance_foot_is_taken_out_and_the_rest_kept():
    sole, feet, pelvis_R, support, heading = _pirouette()
    tf = find_pivots(sole, feet, pelvis_R, support, RATE)
    assert not tf.identity
    assert abs(tf.removed_rad - 3.0) < 0.1  # all of it but the ramp-in below the rate threshold
    right = tf.points(sole["right"])
    assert np.max(np.linalg.norm(right[:, :2] - sole["right"][:, :2], axis=1)) < 1e-9  # the pivot stays put
    yaw_after = foot_yaw(tf.rotations(feet["right"]))
    assert np.ptp(yaw_after) < 0.1  # the stance foot no longer turns
    # the swing foot is where it was relative to the stance foot, in the stance foot's frame
    rel_before = np.einsum("tji,tj->ti", feet["right"], sole["left"] - sole["right"])
    rel_after = np.einsum("tji,tj->ti", tf.rotations(feet["right"]), tf.points(sole["left"]) - right)
    assert np.allclose(rel_before, rel_after, atol=1e-9)
    # heights untouched, and constant once the turn is over
    assert np.array_equal(tf.points(sole["left"])[:, 2], sole["left"][:, 2])
    assert np.ptp(tf.yaw[-30:]) == 0.0


def test_turns_that_are_no_pivot_are_left_alone():
    sole, feet, pelvis_R, support, heading = _pirouette()
    # the foot twists under a steady pelvis
    assert find_pivots(sole, feet, _rz(np.zeros(T)), support, RATE).identity
    # a short turn
    sole, feet, pelvis_R, support, _ = _pirouette(turn_rad=0.5)
    assert find_pivots(sole, feet, pelvis_R, support, RATE).identity
    # a slow turn
    sole, feet, pelvis_R, support, _ = _pirouette(turn_rad=3.0, rate_rad_s=1.5)
    assert find_pivots(sole, feet, pelvis_R, support, RATE).identity
    # a foot on its toes: its heel-toe heading is not its turn
    sole, feet, pelvis_R, support, heading = _pirouette()
    feet = {f: _rz(heading, pitch=0.8) for f in feet}
    assert find_pivots(sole, feet, pelvis_R, support, RATE).identity


def test_in_double_support_a_planted_foot_blocks_the_turn_of_the_other():
    sole, feet, pelvis_R, _, heading = _pirouette()
    sole["left"][:, 2] = 0.0
    double = np.full(T, DOUBLE)
    feet_one_planted = {"left": _rz(np.zeros(T)), "right": feet["right"]}
    assert find_pivots(sole, feet_one_planted, pelvis_R, double, RATE).identity
    # both feet turning together: a two-foot pivot about their midpoint is taken out
    tf = find_pivots(sole, feet, pelvis_R, double, RATE, PivotOptions())
    assert not tf.identity and abs(tf.removed_rad - 3.0) < 0.1
