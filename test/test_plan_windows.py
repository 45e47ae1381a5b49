"""plan_windows: where a plan's multibody ZMP leaves the support, and the causes named there."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from retarget_ros.plan_windows import outside_windows, worst_windows
from retarget_ros.robot_model import RobotModel
from retarget_ros.support_polygon import fraction_inside, motion_margin


@pytest.fixture(scope="module")
def planned(bags_dir):
    from retarget_ros.pipeline import PipelineOptions, convert_clip

    return convert_clip(bags_dir / "cmu_05_02_modern_dance_5s", "g1", PipelineOptions(compare_nakaoka=False, perform=False))


def test_windows_cover_exactly_the_frames_outside(planned):
    dyn = planned.dynamic
    robot = RobotModel.load("g1")
    windows = outside_windows(dyn.motion, robot)
    margin = motion_margin(dyn.motion, robot, dyn.motion.zmp_planned.xy)
    outside = int(np.sum(np.isfinite(margin) & (margin < 0)))
    assert windows, "the demo clip's plan has a few frames outside (99.4 % inside, measured)"
    assert sum(w.frames for w in windows) == outside
    assert fraction_inside(margin) == pytest.approx(dyn.zmp_in_support_fraction)
    starts = [w.start_s for w in windows]
    assert starts == sorted(starts)
    for w in windows:
        assert w.min_margin_m < 0 and w.end_s >= w.start_s and w.max_error_m > 0
    assert planned.metrics["planned_zmp_outside_windows"] == [w.as_dict() for w in windows]
    json.dumps(planned.metrics["planned_zmp_outside_windows"])  # plain types: metrics.json takes them as they are
    assert len(worst_windows(windows, 2)) == min(2, len(windows))


def test_causes_name_a_joint_spike_and_a_joint_at_its_limit(planned):
    dyn = planned.dynamic
    robot = RobotModel.load("g1")
    motion = dyn.motion
    w = worst_windows(outside_windows(motion, robot), 1)[0]
    t = int(round(w.start_s * motion.rate_hz))
    names = list(motion.joint_names)
    q = np.array(motion.q_joints, float)
    knee = names.index(robot.leg_joint_names["right"][3])
    q[t, knee] += 0.05  # a one-frame bump: 0.05 rad x rate^2 of acceleration
    causes = [x for x in outside_windows(replace(motion, q_joints=q), robot) if x.start_s == w.start_s][0].causes
    assert any(c.startswith(f"{names[knee]} acceleration") for c in causes), causes
    hip = names.index(robot.leg_joint_names["left"][0])
    q = np.array(motion.q_joints, float)
    q[t, hip] = robot.q_lower[robot.joint_index[names[hip]]]
    at = [x for x in outside_windows(replace(motion, q_joints=q), robot) if x.start_s == w.start_s][0]
    assert any(c.startswith("at a position limit") and names[hip] in c for c in at.causes), at.causes


def test_a_plan_without_planned_zmp_is_refused(planned):
    with pytest.raises(ValueError, match="no planned ZMP"):
        outside_windows(planned.kinematic.motion, RobotModel.load("g1"))


def test_the_pendulum_target_travels_with_the_motion_and_names_the_com_cause(planned, tmp_path):
    """The graph's report reads the stable motion from /stable_motion: it carries the pendulum
    CoM target (msg and npz alike), so the report names the CoM cause as convert does."""
    from retarget_ros.robot_motion import RobotMotion
    from retarget_ros.ros.messages import robot_motion_from_msg, robot_motion_msg

    robot = RobotModel.load("g1")
    motion = planned.dynamic.motion
    assert motion.com_desired is not None and motion.com_desired.shape == motion.com.shape
    w = worst_windows(outside_windows(motion, robot), 1)[0]
    t = int(round(w.start_s * motion.rate_hz))
    target = np.array(motion.com_desired, float)
    target[t, 0] += 0.04  # the legs 40 mm short of the pendulum CoM there
    missed = replace(motion, com_desired=target)
    motion.save_npz(tmp_path / "m.npz")
    missed.save_npz(tmp_path / "missed.npz")
    for read in (robot_motion_from_msg(robot_motion_msg(missed)), RobotMotion.load_npz(tmp_path / "missed.npz")):
        assert np.allclose(read.com_desired, target)
        causes = [x for x in outside_windows(read, robot) if x.start_s == w.start_s][0].causes
        assert any(c.startswith("CoM ") and "pendulum target" in c for c in causes), causes
    assert np.array_equal(RobotMotion.load_npz(tmp_path / "m.npz").com_desired, motion.com_desired)


def test_a_motion_stored_before_the_pendulum_target_still_loads(planned, tmp_path):
    from retarget_ros.robot_motion import RobotMotion

    path = tmp_path / "old.npz"
    planned.dynamic.motion.save_npz(path)
    with np.load(path) as d:
        old = {k: d[k] for k in d.files if k != "com_desired"}
    np.savez(path, **old)
    assert RobotMotion.load_npz(path).com_desired is None


def test_an_actor_off_its_feet_is_named_and_left_out_of_the_on_feet_figure(planned):
    from retarget_ros.plan_windows import actor_on_feet, inside_where_actor_on_feet

    robot = RobotModel.load("g1")
    motion = planned.dynamic.motion
    assert planned.kinematic.report.actor_off_feet_windows == []  # the demo clip's actor stands on its feet
    assert planned.metrics["planned_zmp_in_support_fraction_actor_on_feet"] == pytest.approx(
        planned.dynamic.zmp_in_support_fraction)
    w = worst_windows(outside_windows(motion, robot), 1)[0]
    off = [[w.start_s - 0.1, w.end_s + 0.1, 0.4]]  # as the kinematic report gives it
    causes = [x for x in outside_windows(motion, robot, actor_off_feet=off) if x.start_s == w.start_s][0].causes
    assert any(c.startswith("the actor is not on its feet alone") and "400 mm" in c for c in causes), causes
    on = actor_on_feet(motion.frame_count, motion.rate_hz, off)
    assert np.count_nonzero(~on) == int(round(off[0][1] * motion.rate_hz)) - int(round(off[0][0] * motion.rate_hz)) + 1
    margin = motion_margin(motion, robot, motion.zmp_planned.xy)
    assert inside_where_actor_on_feet(motion, robot, off) == pytest.approx(fraction_inside(margin[on]))
    assert inside_where_actor_on_feet(motion, robot, off) > planned.dynamic.zmp_in_support_fraction
    assert inside_where_actor_on_feet(motion, robot, None) == pytest.approx(planned.dynamic.zmp_in_support_fraction)


def test_metrics_carry_the_plans_joint_velocity_figures(planned):
    m, dyn = planned.metrics, planned.dynamic
    assert m["planned_joint_velocity_violations"] == dyn.velocity_limit_violations
    assert m["planned_max_velocity_ratio"] == pytest.approx(dyn.max_velocity_ratio) and dyn.max_velocity_ratio > 0
