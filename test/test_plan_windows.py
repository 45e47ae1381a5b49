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
    windows = outside_windows(dyn.motion, robot, dyn.com_desired)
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
    w = worst_windows(outside_windows(motion, robot, dyn.com_desired), 1)[0]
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
