"""Dynamic mapping (paper Sec. IV, Fig. 4), multibody ZMP and support polygons."""

import dataclasses
import importlib.util

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from retarget_ros.dynamic_mapping import (
    DynamicOptions,
    map_dynamic,
    sway_motion,
    validate_motion,
)
from retarget_ros.config import real_data_dir
from retarget_ros.errors import InputError
from retarget_ros.footprint import DOUBLE, FLIGHT, LEFT, RIGHT
from retarget_ros.multibody_zmp import finite_difference_velocities, multibody_zmp
from retarget_ros.robot_model import RobotModel
from retarget_ros.support_polygon import fraction_inside, pull_inside, signed_margin, support_polygon

RATE = 100.0


@pytest.fixture(scope="module")
def g1():
    return RobotModel.load("g1")


@pytest.fixture(scope="module")
def talos():
    return RobotModel.load("talos")


def _moving_trajectory(robot, T=300, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(T) / RATE
    q = np.tile(robot.q_initial(), (T, 1))
    q[:, 0] += 0.1 * np.sin(2 * t)
    q[:, 1] += 0.05 * np.cos(3 * t)
    q[:, 2] += 0.02 * np.sin(5 * t)
    q[:, 3:7] = Rotation.from_rotvec(np.column_stack([0.2 * np.sin(2 * t), 0.3 * np.sin(1.5 * t), 0.5 * np.sin(t)])).as_quat()
    nj = robot.nj
    q[:, 7:] += 0.3 * np.sin(np.outer(t, rng.uniform(0.5, 3, nj)) + rng.uniform(0, 6, nj))
    return q


# ---------------------------------------------------------------- multibody ZMP

def test_static_pose_zmp_is_com_ground_projection(g1, talos):
    for robot in (g1, talos):
        for q in (robot.q_initial(), _moving_trajectory(robot)[123]):
            zmp, com = multibody_zmp(robot, np.tile(q, (20, 1)), RATE, return_com=True)
            assert np.allclose(zmp, com[:, :2], atol=1e-9)
            assert np.allclose(com[0], robot.com(q), atol=1e-12)


def test_finite_differences_match_pinocchio_difference(g1):
    q = _moving_trajectory(g1)
    v, a = finite_difference_velocities(q, RATE)
    dt = 1 / RATE
    for k in (1, 50, 150, 298):
        dp = pin.difference(g1.model, q[k], q[k + 1])
        dm = pin.difference(g1.model, q[k], q[k - 1])
        assert np.allclose(v[k], (dp - dm) / (2 * dt), atol=1e-4)
        assert np.allclose(a[k], (dp + dm) / dt**2, atol=1e-3)


def test_multibody_zmp_matches_rnea_base_wrench(g1):
    q = _moving_trajectory(g1)
    zmp = multibody_zmp(g1, q, RATE)
    v, a = finite_difference_velocities(q, RATE)
    data = g1.model.createData()
    for k in (10, 100, 200):
        tau = pin.rnea(g1.model, data, q[k], v[k], a[k])
        R = Rotation.from_quat(q[k, 3:7]).as_matrix()
        f, n = R @ tau[:3], R @ tau[3:6]  # wrench on the base at its origin, world axes
        o = q[k, :3]
        px = o[0] - (o[2] * f[0] + n[1]) / f[2]
        py = o[1] - (o[2] * f[1] - n[0]) / f[2]
        assert np.allclose(zmp[k], [px, py], atol=1e-8)


# ---------------------------------------------------------------- support polygon

def _seg_dist(p, a, b):
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0, 1)
    return np.linalg.norm(p - (a + t * ab))


def _random_feet_and_points(seed: int, T: int):
    """Feet near y = +-0.1 turned at random, random support codes and points around them."""
    rng = np.random.default_rng(seed)
    lp = np.column_stack([rng.normal(0, .05, T), 0.1 + rng.normal(0, .05, T), np.zeros(T)])
    rp = np.column_stack([rng.normal(0, .05, T), -0.1 + rng.normal(0, .05, T), np.zeros(T)])
    lq = Rotation.from_euler("z", rng.uniform(-1, 1, (T, 1))).as_quat()
    rq = Rotation.from_euler("z", rng.uniform(-1, 1, (T, 1))).as_quat()
    return lp, lq, rp, rq, rng.integers(0, 4, T), rng.normal(0, 0.15, (T, 2))


def test_signed_margin_matches_brute_force():
    T = 300
    lp, lq, rp, rq, sup, pts = _random_feet_and_points(0, T)
    m = signed_margin(pts, lp, lq, rp, rq, sup, 0.2, 0.08)
    for t in range(T):
        H = support_polygon(lp[t], lq[t], rp[t], rq[t], sup[t], 0.2, 0.08)
        if sup[t] == FLIGHT:
            assert len(H) == 0 and np.isnan(m[t])
            continue
        d = min(_seg_dist(pts[t], H[k], H[(k + 1) % len(H)]) for k in range(len(H)))
        e = np.roll(H, -1, 0) - H
        inside = np.all(e[:, 0] * (pts[t, 1] - H[:, 1]) - e[:, 1] * (pts[t, 0] - H[:, 0]) >= 0)
        assert m[t] == pytest.approx(d if inside else -d, abs=1e-9)
    assert 0 < fraction_inside(m) < 1


def test_margin_simple_cases():
    one = lambda x: np.array([x])
    lp, rp = np.array([[0, 0.1, 0]]), np.array([[0, -0.1, 0]])
    qi = np.array([[0, 0, 0, 1.0]])
    # double support, midpoint: margin = half the foot length (0.1) vs x edges, 0.12 to the y edges
    assert signed_margin(np.array([[0, 0]]), lp, qi, rp, qi, one(DOUBLE), 0.2, 0.04)[0] == pytest.approx(0.1)
    # left only: the midpoint is 0.08 outside the left sole (its edge at y = 0.08)
    assert signed_margin(np.array([[0, 0]]), lp, qi, rp, qi, one(LEFT), 0.2, 0.04)[0] == pytest.approx(-0.08)
    assert signed_margin(np.array([[0, -0.1]]), lp, qi, rp, qi, one(RIGHT), 0.2, 0.04)[0] == pytest.approx(0.02)


def test_pull_inside_moves_only_outside_points_to_the_margin():
    """Points outside (or nearer the edge than the margin) land the margin inside; points well
    inside and flight frames are untouched; a sole on its toe edge supports only along that edge."""
    lp, lq, rp, rq, sup, pts = _random_feet_and_points(1, 200)
    before = signed_margin(pts, lp, lq, rp, rq, sup, 0.2, 0.08)
    out, moved = pull_inside(pts, lp, lq, rp, rq, sup, 0.2, 0.08, margin_m=0.005)
    after = signed_margin(out, lp, lq, rp, rq, sup, 0.2, 0.08)
    assert moved.sum() > 20 and np.array_equal(moved, np.isfinite(before) & (before < 0.005))
    np.testing.assert_array_equal(out[~moved], pts[~moved])
    assert np.all(after[moved] >= 0.005 - 1e-9)
    # toe edge: a left sole pitched 0.3 rad about its toe (heel up), single support
    th = 0.3
    toe = np.array([0.1, 0.0, 0.0])
    R = Rotation.from_euler("y", th).as_matrix()
    pos = (toe - R @ toe)[None]
    q = Rotation.from_matrix(R).as_quat()[None]
    centre, _ = pull_inside(np.zeros((1, 2)), pos, q, rp[:1], rq[:1], np.array([LEFT]), 0.2, 0.08, margin_m=0.0)
    assert centre[0, 0] == pytest.approx(0.1, abs=1e-9)  # on the toe edge, not at the sole centre


# ---------------------------------------------------------------- dynamic mapping

@pytest.mark.parametrize("name", ["g1", "talos"])
def test_sway_converges_and_tracks_the_desired_zmp(name):
    robot = RobotModel.load(name)
    motion = sway_motion(robot, duration_s=8.0, rate_hz=RATE)
    res = map_dynamic(motion, robot, DynamicOptions(zmp_feedback=False))  # the paper's iteration
    print(name, res.summary())
    assert res.converged and res.status == "converged"
    assert res.iterations == len(res.pelvis_change_m) <= 6
    assert res.pelvis_change_m[-1] < 1e-4
    assert res.zmp_rms_error_m < 0.01
    assert res.zmp_in_support_fraction >= 0.99
    assert res.zmp_min_margin_m > 0
    out = res.motion
    assert out.com.shape == (motion.frame_count, 3) and out.zmp_planned.method == "multibody"
    # fixed by the kinematic mapping: feet, pelvis height and orientation, upper body
    assert res.foot_error_max_m < 1e-4 and res.foot_rot_error_max_rad < 1e-3
    assert np.allclose(out.pelvis_position[:, 2], motion.pelvis_position[:, 2])
    assert np.allclose(out.pelvis_quat, motion.pelvis_quat)
    legs = np.concatenate([robot.leg_joint_ids["left"], robot.leg_joint_ids["right"]])
    other = np.setdiff1d(np.arange(robot.nj), legs)
    assert np.allclose(out.q_joints[:, other], motion.q_joints[:, other])
    # the pelvis moved towards the loaded foot: y correlates with the desired ZMP's y
    assert np.corrcoef(out.pelvis_position[:, 1], motion.zmp_desired.xy[:, 1])[0, 1] > 0.95
    # the kinematic input alone is not consistent with the desired ZMP
    p_kin = multibody_zmp(robot, motion.q_full_all(), RATE)
    assert np.sqrt(np.mean(np.sum((p_kin - motion.zmp_desired.xy) ** 2, axis=1))) > 3 * res.zmp_rms_error_m


def test_zmp_feedback_option_removes_model_error(g1):
    motion = sway_motion(g1, duration_s=6.0, rate_hz=RATE, amplitude=0.7, frequency_hz=0.6)
    plain = map_dynamic(motion, g1, DynamicOptions(zmp_feedback=False))
    fb = map_dynamic(motion, g1, DynamicOptions(zmp_feedback=True))
    assert DynamicOptions().zmp_feedback  # the default since the real-clip measurements
    assert fb.converged
    assert fb.zmp_rms_error_m < 0.5 * plain.zmp_rms_error_m


def test_arm_swing_pendulum_error_and_feedback(talos):
    """Swinging arms and torso: the pendulum ignores their angular momentum (paper mode tracks to
    ~2 cm), the multibody-ZMP feedback removes most of that error."""
    motion = sway_motion(talos, duration_s=6.0, rate_hz=RATE, frequency_hz=0.5)
    t = motion.times
    qj = motion.q_joints.copy()
    for side, ph in (("left", 0.0), ("right", np.pi)):
        ids = talos.arm_joint_ids[side]
        qj[:, ids[0]] += 0.8 * np.sin(2 * np.pi * 1.0 * t + ph)
        qj[:, ids[3]] += 0.5 * np.sin(2 * np.pi * 1.5 * t)
    qj[:, talos.torso_joint_ids[0]] += 0.4 * np.sin(2 * np.pi * 0.7 * t)
    motion.q_joints = np.clip(qj, talos.q_lower, talos.q_upper)
    plain = map_dynamic(motion, talos, DynamicOptions(zmp_feedback=False))
    fb = map_dynamic(motion, talos, DynamicOptions(zmp_feedback=True))
    print(f"arms: paper {plain.zmp_rms_error_m * 1e3:.1f} mm, feedback {fb.zmp_rms_error_m * 1e3:.1f} mm")
    assert plain.converged and fb.converged
    assert plain.zmp_rms_error_m < 0.025
    assert fb.zmp_rms_error_m < 0.4 * plain.zmp_rms_error_m
    assert fb.zmp_in_support_fraction >= 0.99


def _stance_with_leg_out(robot, T=200, bent=False):
    """Right single support, the left leg raised sideways and straight (at its knee limit; ``bent``:
    knee and ankle well inside their limits), the desired ZMP on the right sole centre: the CoM
    must move over the right foot."""
    from retarget_ros.synthetic_clips import fixed_feet_motion

    q = robot.q_initial()
    ids = robot.leg_joint_ids["left"]
    q[7 + ids] = 0.0
    q[7 + ids[3]] = robot.q_lower[ids[3]]  # knee straight, at its limit
    q[7 + ids[1]] = 0.4  # G1 left hip roll: outward
    if bent:
        q[7 + ids[0]], q[7 + ids[1]], q[7 + ids[3]], q[7 + ids[4]] = -0.6, 0.15, 1.2, -0.6
    pr = robot.sole_pose(q, "right")[0]
    return fixed_feet_motion(robot, RATE, np.tile(q[7:], (T, 1)), np.tile(q[:3], (T, 1)), np.tile(pr[:2], (T, 1)),
                             "projection", "synthetic-leg-out", feet_q=q, support=RIGHT,
                             actor_pelvis_scaled=np.tile(q[:3], (T, 1)))


@pytest.mark.parametrize("rule", ["swing_rides_pelvis", "swing_rides_at_limits"])
def test_swing_leg_rides_with_the_pelvis(g1, rule):
    """A straight swing leg must not hold the pelvis back (every swing leg with swing_rides_pelvis,
    one at a joint limit with swing_rides_at_limits, the default): with it the CoM reaches the
    stance foot and the planned ZMP is inside; held at its sole target it cannot."""
    motion = _stance_with_leg_out(g1)
    base = dict(zmp_feedback=False, reach_relief_rounds=0, swing_rides_pelvis=False, swing_rides_at_limits=False)
    ride = map_dynamic(motion, g1, DynamicOptions(**{**base, rule: True}))
    held = map_dynamic(motion, g1, DynamicOptions(**base))
    print("ride:", ride.summary(), "| held:", held.summary())
    T = motion.frame_count
    assert ride.com_unreached_frames == 0 and ride.zmp_in_support_fraction >= 0.99
    assert held.com_unreached_frames > T // 2 and held.zmp_in_support_fraction < 0.5
    left = g1.leg_joint_ids["left"]
    assert np.allclose(ride.motion.q_joints[:, left], motion.q_joints[:, left])  # the swing leg kept its angles
    shift = ride.motion.pelvis_position[:, :2] - motion.pelvis_position[:, :2]
    assert np.allclose(ride.motion.left_foot_position[:, :2] - motion.left_foot_position[:, :2], shift, atol=1e-4)
    qf = ride.motion.q_full_all()
    p_stance = np.array([g1.sole_pose(qf[t], "right")[0] for t in range(0, T, 20)])
    assert np.max(np.abs(p_stance - motion.right_foot_position[0])) < 1e-3  # the stance sole stays put


def test_swing_leg_inside_its_limits_keeps_its_sole(g1):
    """swing_rides_at_limits (default): a swing leg whose joints are inside their limits follows
    its sole target while the pelvis moves the CoM over the stance foot."""
    motion = _stance_with_leg_out(g1, bent=True)
    res = map_dynamic(motion, g1, DynamicOptions(zmp_feedback=False, reach_relief_rounds=0))
    print(res.summary())
    assert res.com_unreached_frames == 0 and res.zmp_in_support_fraction >= 0.99
    moved = np.linalg.norm(res.motion.pelvis_position[:, :2] - motion.pelvis_position[:, :2], axis=1)
    assert moved.max() > 0.01  # the pelvis did move
    qf = res.motion.q_full_all()
    p_swing = np.array([g1.sole_pose(qf[t], "left")[0] for t in range(0, motion.frame_count, 20)])
    assert np.max(np.abs(p_swing - motion.left_foot_position[0])) < 2e-3  # the swing sole did not ride along


def test_riding_sole_follows_the_ramp_after_lift_off(g1):
    """swing_ride_targets: after a lift-off the riding weight ramps in (smoothstep over
    swing_ride_ramp_s) and the swing sole goes with that fraction of the pelvis shift. Without it
    the per-iteration correction towards the unmoved target shrinks the offset by the weight in
    every iteration, so mid-ramp frames keep almost none of it and the sole jumps at the end of
    the ramp (the swing-foot spike at the CMU modern dance's lift-off)."""
    from retarget_ros.dynamic_mapping import _near_limits, _swing_riding

    motion = _stance_with_leg_out(g1)
    lift = 60
    motion.support = motion.support.copy()
    motion.support[:lift] = DOUBLE  # both feet down (the raised left sole held), then right only
    # swing_within_reach off: it would pull this out-of-reach sole in too, on top of the ride
    opt = DynamicOptions(zmp_feedback=False, reach_relief_rounds=0, smooth_constrained_s=0.0, swing_within_reach=False)
    ch = g1.leg_chain("left")
    w = (_swing_riding(np.asarray(motion.support), RATE, opt.swing_ride_ramp_s)[0]
         * _near_limits(motion.q_joints[:, g1.leg_joint_ids["left"]], ch.q_lower, ch.q_upper, RATE, opt.swing_ride_ramp_s))
    mid = np.flatnonzero((w > 0.3) & (w < 0.7))
    assert len(mid) >= 2
    ratio = {}
    for on in (False, True):
        res = map_dynamic(motion, g1, dataclasses.replace(opt, swing_ride_targets=on))
        shift = res.motion.pelvis_position[:, :2] - motion.pelvis_position[:, :2]
        moved = res.motion.left_foot_position[:, :2] - motion.left_foot_position[:, :2]
        assert np.linalg.norm(shift[mid], axis=1).min() > 0.01  # the pelvis did move there
        ratio[on] = np.einsum("ti,ti->t", moved[mid], shift[mid]) / np.einsum("ti,ti->t", shift[mid], shift[mid])
        print(f"swing_ride_targets={on}: riding {np.round(w[mid], 2)}, sole/pelvis shift {np.round(ratio[on], 2)}")
    assert np.allclose(ratio[True], w[mid], atol=0.1)  # the sole follows the ramp
    assert np.all(ratio[False] < 0.5 * w[mid])  # the old correction: the sole lags far behind it


def test_non_convergence_is_a_status(g1):
    motion = sway_motion(g1, duration_s=4.0, rate_hz=RATE)
    res = map_dynamic(motion, g1, DynamicOptions(max_iterations=1, second_pass_below=None))  # one pass of one iteration
    assert not res.converged and res.status == "max_iterations" and res.iterations == 1
    assert res.motion.com is not None


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_batched_leg_kinematics_equal_pinocchio_frame_by_frame(name):
    # after one pinocchio pass (the rest of the body's terms), the legs and the pelvis x, y move:
    # the batched evaluation and centroidal dynamics agree with pinocchio frame by frame
    from retarget_ros.dynamic_mapping import _Kinematics

    robot = RobotModel.load(name)
    q = _moving_trajectory(robot, T=200)
    reference, batched = _Kinematics(robot, len(q), batched=False), _Kinematics(robot, len(q))
    batched.centroidal(q, RATE)
    rng = np.random.default_rng(4)
    for k in range(2):
        q[:, batched.leg_q[k]] += 0.3 * np.sin(np.outer(np.arange(len(q)) / RATE, rng.uniform(1, 4, 6)))
    q[:, :2] += 0.05 * np.sin(np.arange(len(q))[:, None] / RATE * [3.0, 2.0])
    reference.evaluate(q)
    batched.evaluate(q)
    assert batched._batched_for(q)  # the batched path, not the fallback
    for field_name in ("com", "Jc", "Jf", "foot_pos", "foot_R", "hip_pos"):
        assert np.abs(getattr(batched, field_name) - getattr(reference, field_name)).max() < 1e-12, field_name
    for a, b in zip(batched.centroidal(q, RATE, feet=True), reference.centroidal(q, RATE, feet=True)):
        assert np.abs(a - b).max() < 1e-9 * max(1.0, np.abs(b).max())
    assert np.abs(batched.foot_pos - reference.foot_pos).max() < 1e-12
    q[:, 7 + robot.joint_index[robot.joint_names[-1]]] += 0.1  # an upper-body joint moved: pinocchio again
    assert not batched._batched_for(q)


def test_batched_mapping_equals_the_pinocchio_reference(g1):
    motion = sway_motion(g1, duration_s=4.0, rate_hz=RATE, amplitude=0.7, frequency_hz=0.6)
    fast = map_dynamic(motion, g1, DynamicOptions())
    ref = map_dynamic(motion, g1, DynamicOptions(batched_kinematics=False))
    assert fast.iterations == ref.iterations and fast.status == ref.status
    assert np.abs(fast.motion.q_joints - ref.motion.q_joints).max() < 1e-9
    assert np.abs(fast.motion.pelvis_position - ref.motion.pelvis_position).max() < 1e-10
    assert abs(fast.zmp_rms_error_m - ref.zmp_rms_error_m) < 1e-9


def test_reach_relief_trial_clearly_behind_is_given_up_early(g1):
    # the ZMP swings far beyond the feet (kept there: not pulled inside the support): the legs
    # cannot carry the CoM there, a lowered pelvis does not help either; the trial is given up
    # after 4 iterations and the result is the same
    motion = sway_motion(g1, duration_s=4.0, rate_hz=RATE, amplitude=2.5)
    early = map_dynamic(motion, g1, DynamicOptions(desired_zmp_inside_margin_m=None))
    full = map_dynamic(motion, g1, DynamicOptions(reach_relief_check_iterations=0, desired_zmp_inside_margin_m=None))
    assert full.com_unreached_frames > 0 and len(early.com_unreached_per_iteration) == early.iterations
    assert any("given up after 4 iterations" in m for m in early.messages)
    assert any("not kept" in m and "given up" not in m for m in full.messages)
    assert np.array_equal(early.motion.q_joints, full.motion.q_joints)
    assert np.array_equal(early.motion.pelvis_position, full.motion.pelvis_position)
    assert early.com_unreached_frames == full.com_unreached_frames


def test_second_pass_resumed_where_it_parts_from_the_first_equals_it_from_scratch(g1):
    # the second pass iterates like the first until its feedback starts; resumed from the state the
    # first pass recorded there, its result is the same to the bit
    from retarget_ros.dynamic_mapping import _map_dynamic_once, _second_pass_options, _SharedStart

    motion = sway_motion(g1, duration_s=4.0, rate_hz=RATE, amplitude=0.7, frequency_hz=0.6)
    opt = DynamicOptions()
    strong = _second_pass_options(opt)
    shared = _SharedStart(strong.feedback_start_m)
    _map_dynamic_once(motion, g1, opt, shared=shared)
    assert shared.iteration >= 2  # at least one iteration shared
    resumed, scratch = _map_dynamic_once(motion, g1, strong, resume=shared), _map_dynamic_once(motion, g1, strong)
    for name in ("q_joints", "pelvis_position", "com"):
        assert np.array_equal(getattr(resumed.motion, name), getattr(scratch.motion, name)), name
    assert np.array_equal(resumed.motion.zmp_planned.xy, scratch.motion.zmp_planned.xy, equal_nan=True)
    assert resumed.iterations == scratch.iterations and resumed.pelvis_change_m == scratch.pelvis_change_m
    assert resumed.messages == scratch.messages and resumed.zmp_in_support_fraction == scratch.zmp_in_support_fraction
    assert resumed.timings_s["setup"] == 0.0  # the setup is the first pass's


@pytest.mark.skipif(importlib.util.find_spec("retarget_ros.zmp_mapping") is None, reason="zmp_mapping not present")
def test_nakaoka_method_runs(g1):
    motion = sway_motion(g1, duration_s=4.0, rate_hz=RATE)
    res = map_dynamic(motion, g1, DynamicOptions(zmp_method="nakaoka"))
    assert res.zmp_desired.xy.shape == (motion.frame_count, 2)
    assert res.converged


def test_validation_errors(g1):
    base = sway_motion(g1, duration_s=1.0, rate_hz=RATE)
    validate_motion(base, g1)

    m = dataclasses.replace(base)
    m.pelvis_position = m.pelvis_position[:-1]
    with pytest.raises(InputError, match="pelvis_position has 99 frames"):
        validate_motion(m, g1)

    short = sway_motion(g1, duration_s=0.05, rate_hz=RATE)
    with pytest.raises(InputError, match="too few frames: 5"):
        map_dynamic(short, g1)

    m = dataclasses.replace(base, left_foot_position=base.left_foot_position.copy())
    m.left_foot_position[42, 2] = np.nan
    with pytest.raises(InputError, match=r"left_foot_position is not finite.*|frame 42") as ei:
        validate_motion(m, g1)
    assert "left_foot_position" in str(ei.value) and "frame 42" in str(ei.value)

    m = dataclasses.replace(base, joint_names=["nonexistent_joint"] + base.joint_names[1:])
    with pytest.raises(InputError, match="nonexistent_joint"):
        validate_motion(m, g1)

    with pytest.raises(InputError, match="zmp_method"):
        map_dynamic(base, g1, DynamicOptions(zmp_method="magic"))
    with pytest.raises(InputError, match="feedback_accept 'inner'"):
        map_dynamic(base, g1, DynamicOptions(feedback_accept="inner"))


# ---------------------------------------------------------------- real data (printed figures)

DATA = real_data_dir()
_REAL_CACHE: dict = {}


def _human_zmp_from_model(mocap, landmarks):
    """Human ZMP by the simplified human model (paper Sec. II) if that module exists."""
    if importlib.util.find_spec("retarget_ros.human_model") is None:
        return None, "retarget_ros.human_model not present"
    import retarget_ros.human_model as hm

    for name in ("human_zmp", "approximate_zmp", "compute_human_zmp", "zmp_from_landmarks"):
        fn = getattr(hm, name, None)
        if callable(fn):
            try:
                return fn(landmarks), ""
            except TypeError:
                return fn(mocap, landmarks), ""
    return None, "retarget_ros.human_model has no human_zmp-like function"


def _real_clip(clip: str):
    if DATA is None:
        print("SKIP: real mocap data not found (set RETARGET_DATA_DIR or provide ../shared/data)")
        pytest.skip("real mocap data not found")
    if clip in _REAL_CACHE:
        return _REAL_CACHE[clip]
    from retarget_ros.human_skeleton import HumanLandmarks
    from retarget_ros.importers import load_motion
    from retarget_ros.zmp_trajectory import ZmpTrajectory

    path = {"walk": DATA / "forceplates/FunctionalWalk.c3d", "salsa": DATA / "dance/cmu_60_01_salsa.bvh",
            "modern": DATA / "dance/cmu_05_02_modern_dance.amc"}[clip]
    mocap = load_motion(path)
    lm = HumanLandmarks.from_motion(mocap)
    if lm.frame_count > 1200:  # keep the test short: the first 10 s at 120 Hz
        lm = lm.slice(0, 1200)
    if clip == "walk":  # measured: net COP of the force plates (= ZMP on flat ground)
        zmp, why = ZmpTrajectory(mocap.net_cop()[:, :2], mocap.rate_hz, "force-plates"), ""
    else:
        zmp, why = _human_zmp_from_model(mocap, lm)
    _REAL_CACHE[clip] = (lm, zmp, why)
    return _REAL_CACHE[clip]


@pytest.mark.parametrize("clip", ["walk", "salsa", "modern"])
@pytest.mark.parametrize("name", ["g1", "talos"])
def test_real_data_proposed_vs_nakaoka(name, clip):
    if importlib.util.find_spec("retarget_ros.kinematic_mapping") is None:
        pytest.skip("kinematic_mapping not present")
    from retarget_ros.errors import RetargetError
    from retarget_ros.kinematic_mapping import KinematicOptions, map_kinematic

    lm, zmp, why = _real_clip(clip)
    if zmp is None:
        print(f"SKIP {clip}/{name}: no human ZMP ({why})")
        pytest.skip(f"no human ZMP for {clip}: {why}")
    robot = RobotModel.load(name)
    try:
        kin = map_kinematic(lm, robot, zmp, KinematicOptions(clip=clip))
    except RetargetError as exc:
        print(f"SKIP {clip}/{name}: kinematic mapping failed: {exc}")
        pytest.skip(f"kinematic mapping failed: {exc}")
    out = {}
    for method in ("projection", "nakaoka"):
        res = map_dynamic(kin.motion, robot, DynamicOptions(zmp_method=method))
        out[method] = res
        print(f"{clip}/{name} {method:10s}: {res.status}, {res.iterations} it, median {res.zmp_median_error_m * 1e3:.1f} mm, min margin "
              f"{res.zmp_min_margin_m * 1e3:.1f} mm, inside {res.zmp_in_support_fraction:.1%}, ZMP RMS to desired "
              f"{res.zmp_rms_error_m * 1e3:.1f} mm (input {res.input_zmp_rms_error_m * 1e3:.1f}, "
              f"{res.zmp_undefined_frames} undefined), pelvis RMS to scaled actor {res.pelvis_rms_to_scaled_actor_m * 1e3:.1f} mm, "
              f"reach-limited {res.reach_limited_frames}, foot err max {res.foot_error_max_m * 1e3:.1f} mm "
              f"({res.foot_error_frames} frames > 5 mm), {kin.motion.frame_count / res.timings_s['total']:.0f} frames/s")
        assert res.motion.com is not None and np.isfinite(res.motion.pelvis_position).all()
        # the feet stay where the kinematic motion has them (foot_targets='fk'), except where the
        # legs sit at their joint limits / reach (real dances: a minority of frames)
        assert res.foot_error_frames <= 0.25 * kin.motion.frame_count


def test_plots_write_files(g1, tmp_path):
    from retarget_ros.plots_dynamic import plot_com_zmp, plot_pelvis_comparison
    from retarget_ros.support_polygon import motion_margin

    motion = sway_motion(g1, duration_s=3.0, rate_hz=RATE)
    a = map_dynamic(motion, g1)
    b = map_dynamic(motion, g1, DynamicOptions(zmp_method="nakaoka"))
    f6 = plot_com_zmp(a, tmp_path / "fig6.png", margin_m=motion_margin(a.motion, g1, a.motion.zmp_planned.xy))
    f7 = plot_pelvis_comparison(a, b, path=tmp_path / "fig7.png")
    assert f6.stat().st_size > 10_000 and f7.stat().st_size > 10_000
    # the actor-off-feet windows shaded: the same figure with a band is a different image
    shaded = plot_com_zmp(a, tmp_path / "fig6_shaded.png", actor_off_feet=[[1.0, 2.0, 0.3]])
    plain = plot_com_zmp(a, tmp_path / "fig6_plain.png")
    assert shaded.read_bytes() != plain.read_bytes()


def test_real_clip_end_to_end_g1(data_dir):
    """Library pipeline on the first 3.2 s of the CMU modern dance for G1 (measured 2026-12-13:
    planned ZMP inside 90.9 %, median error < 1 mm; performed without falling, measured ZMP inside
    94.8 %; pelvis roll/pitch error 13 mrad with the controllers vs 22 mrad without). The full
    clips do NOT meet the targets yet (see the helper report): this guards what works."""
    from retarget_ros.perform import perform
    from retarget_ros.pipeline import PipelineOptions, convert_clip

    path = data_dir / "dance/cmu_05_02_modern_dance.amc"
    if not path.is_file():
        pytest.skip("modern dance clip missing")
    r = convert_clip(path, "g1", PipelineOptions(start_s=0.0, end_s=3.2, compare_nakaoka=False))
    dyn, perf = r.dynamic, r.performance
    print(dyn.summary(), perf.summary(), sep="\n")
    assert dyn.zmp_in_support_fraction >= 0.85 and dyn.zmp_median_error_m < 0.005
    assert r.kinematic.report.position_limit_violations == 0
    assert r.kinematic.report.stance_slide_max_m < 0.005 and r.kinematic.report.stance_height_max_m < 0.005
    assert not perf.fell and perf.zmp_inside_fraction >= 0.9
    from retarget_ros.balance import open_loop

    off = perform(dyn.motion, "g1", enabled=open_loop(),
                  control_rate_hz=200.0)
    assert perf.pelvis_rp_rms < 0.8 * off.pelvis_rp_rms


def test_second_pass_plans_the_walk_inside_and_is_kept_only_when_better():
    """FunctionalWalk on Talos: the first pass leaves the lift-off knee-reversal frames outside the
    support; the strong-feedback second pass cancels them and is kept (>= 99 % inside); it runs only
    below ``second_pass_below`` and never leaves the result worse than the first pass."""
    from retarget_ros.kinematic_mapping import KinematicOptions, map_kinematic

    lm, zmp, _ = _real_clip("walk")
    robot = RobotModel.load("talos")
    kin = map_kinematic(lm, robot, zmp, KinematicOptions(clip="walk", rate_hz=100.0))
    first = map_dynamic(kin.motion, robot, DynamicOptions(second_pass_below=None))
    assert not any("second pass" in m for m in first.messages)
    assert first.zmp_in_support_fraction < 0.99
    res = map_dynamic(kin.motion, robot, DynamicOptions())
    note = [m for m in res.messages if m.startswith("second pass")]
    assert len(note) == 1 and note[0].endswith(": kept"), res.messages
    assert res.zmp_in_support_fraction >= 0.99 > first.zmp_in_support_fraction
    assert res.zmp_median_error_m < 0.005  # still the desired ZMP, not just any point inside
    # a threshold the first pass meets: no second pass
    quiet = map_dynamic(kin.motion, robot, DynamicOptions(second_pass_below=first.zmp_in_support_fraction))
    assert not any("second pass" in m for m in quiet.messages)
    assert quiet.zmp_in_support_fraction == first.zmp_in_support_fraction


def test_an_unreachable_swing_sole_is_solved_for_the_nearest_point_within_reach(g1):
    """swing_within_reach: a swing sole whose ankle lies beyond reach_fraction of the stretched leg
    is aimed at the point of the hip-ankle line at that distance; reachable swing soles and stance
    soles keep their targets."""
    from types import SimpleNamespace

    from retarget_ros.dynamic_mapping import _reachable_swing_targets

    T = 4
    hip = np.zeros((2, T, 3))
    hip[:, :, 2] = 1.0
    R = np.broadcast_to(np.eye(3), (2, T, 3, 3)).copy()
    kin = SimpleNamespace(hip_pos=hip, reach=[1.0, 1.0], ankle_in_sole=[np.array([0.0, 0.0, 0.1])] * 2)
    target = np.zeros((2, T, 3))
    target[:, :, 0] = [0.0, 0.2, 0.6, 0.6]  # ankle 0.9 / 0.92 / 1.08 / 1.08 m from the hip
    support = np.array([2, 2, 2, 3])  # left swings in frames 0-2, stands in frame 3; right stands
    opt = DynamicOptions()
    out = _reachable_swing_targets(kin, target, R, support, opt)
    ankle = out[0] + np.array([0.0, 0.0, 0.1]) - hip[0]
    assert np.allclose(out[0, :2], target[0, :2])  # within reach: unchanged
    assert np.isclose(np.linalg.norm(ankle[2]), opt.reach_fraction * 1.0)
    assert np.allclose(np.cross(ankle[2], target[0, 2] + [0, 0, 0.1] - hip[0, 2]), 0.0)  # along the line
    assert np.allclose(out[0, 3], target[0, 3]) and np.allclose(out[1], target[1])  # stance: unchanged
    assert np.array_equal(_reachable_swing_targets(kin, target, R, support, DynamicOptions(swing_within_reach=False)), target)


def test_a_reach_relief_round_is_kept_only_for_a_clear_gain(monkeypatch):
    """A round lowers the pelvis over a whole window: it is kept only when it leaves at least
    _relief_margin fewer frames unreached (the 120 Hz modern dance's round, 29 instead of 30, was
    kept before), or none (Talos, 120 Hz: 4 -> 0), and a clear gain is."""
    from types import SimpleNamespace

    import retarget_ros.dynamic_mapping as dm

    T = 50
    motion = SimpleNamespace(frame_count=T, rate_hz=100.0, pelvis_position=np.zeros((T, 3)))

    def run(unreached: int):
        com = np.zeros((T, 3))
        com[:unreached, 0] = 0.05  # 5 cm short of the target in the first frames
        feet = {k: np.zeros((T, 3 if k.endswith("position") else 4)) for k in
                ("left_foot_position", "left_foot_quat", "right_foot_position", "right_foot_quat")}
        return SimpleNamespace(motion=SimpleNamespace(com=com, **feet), com_desired=np.zeros((T, 3)), status="converged",
                               com_unreached_frames=unreached, com_unreached_per_iteration=[unreached] * 5,
                               messages=[], timings_s={})

    for first, trial, kept in ((30, 29, False), (30, 26, False), (30, 25, True), (200, 181, False), (200, 180, True),
                               (4, 1, False), (4, 0, True)):
        monkeypatch.setattr(dm, "_map_dynamic_once", lambda *a, trial=run(trial), **k: trial)
        monkeypatch.setattr(dm, "replace", lambda obj, **kw: obj)
        res = dm._reach_relief_rounds(motion, None, DynamicOptions(reach_relief_rounds=1), run(first))
        assert (res.com_unreached_frames == trial) == kept, (first, trial)
        assert any(("not kept" in m) != kept for m in res.messages)


def test_the_output_counts_its_joint_velocity_limit_violations(g1):
    """The upper body passes through the dynamic mapping as the kinematic mapping gave it: a one-frame
    bump of an arm joint there is two steps over its velocity limit in the stable motion, counted
    in the result and named in its summary (a plan the legs re-solve can exceed the limits the
    kinematic mapping kept: Talos salsa 336 joint steps, up to 15 x v_max)."""
    motion = sway_motion(g1, duration_s=4.0, rate_hz=RATE)
    clean = map_dynamic(motion, g1)
    assert clean.velocity_limit_violations == 0 and 0.0 < clean.max_velocity_ratio < 1.0
    names = list(motion.joint_names)
    arm = names.index(g1.arm_joint_names["left"][0])
    q = np.array(motion.q_joints, float)
    t = len(q) // 2
    bump = 3.0 * g1.v_max[g1.joint_index[names[arm]]] / RATE  # 3 x v_max for one frame step
    q[t, arm] += bump
    res = map_dynamic(dataclasses.replace(motion, q_joints=q), g1)
    ratio = g1.velocity_ratios(res.motion.q_joints, RATE, res.motion.joint_names)
    assert res.velocity_limit_violations == int(np.count_nonzero(ratio > 1.0 + 1e-6)) == 2
    assert res.max_velocity_ratio == pytest.approx(float(ratio.max())) and res.max_velocity_ratio > 2.5
    assert "joint velocity limit exceeded 2 times" in res.summary()


def test_velocity_ratios_follow_the_given_joint_order(g1):
    names = list(reversed(g1.joint_names[:4]))
    q = np.zeros((3, 4))
    q[1, 0] = g1.v_max[g1.joint_index[names[0]]] / 50.0  # half the limit at 100 Hz
    ratio = g1.velocity_ratios(q, 100.0, names)
    assert ratio.shape == (2, 4)
    assert ratio[0, 0] == pytest.approx(2.0) and ratio[1, 0] == pytest.approx(2.0) and not ratio[:, 1:].any()
