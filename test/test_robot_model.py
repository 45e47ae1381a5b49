"""RobotModel from YAML (G1, Talos, a third robot from a YAML only) and the leg IK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from retarget_ros.errors import ConfigError
from retarget_ros.lower_body import leg_ik, leg_ik_trajectory
from retarget_ros.robot_model import RobotModel

ROBOTS = ("g1", "talos")


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> RobotModel:
    return RobotModel.load(request.param)


def test_loads_with_groups_and_geometry(robot):
    assert robot.nq == 7 + robot.nj and robot.nv == 6 + robot.nj
    assert len(robot.joint_names) == robot.nj
    assert robot.joint_names == [robot.model.names[j] for j in range(2, robot.model.njoints)]
    for side in ("left", "right"):
        assert len(robot.leg_joint_ids[side]) == 6
        assert len(robot.arm_joint_ids[side]) == 7
        assert all(robot.joint_names[i] == n for i, n in zip(robot.leg_joint_ids[side], robot.leg_joint_names[side]))
    assert len(robot.torso_joint_ids) >= 2
    assert robot.q_lower.shape == robot.q_upper.shape == robot.v_max.shape == (robot.nj,)
    assert np.all(robot.v_max > 0)
    assert 20 < robot.mass < 120
    assert 0.4 < robot.leg_length < 1.0 and 0.1 < robot.hip_distance < 0.3 and 0.2 < robot.arm_length < 0.7
    assert robot.foot_length > robot.foot_width > 0
    assert robot.urdf_path.is_file()
    print(robot.summary())


def test_initial_pose_soles_flat_on_floor(robot):
    q = robot.q_initial()
    assert q.shape == (robot.nq,)
    assert np.all(robot.joints_within_limits(q[7:]))
    for foot in ("left", "right"):
        p, R = robot.sole_pose(q, foot)
        assert abs(p[2]) < 5e-4, f"{foot} sole {p[2]:.4f} m off the floor"
        assert np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))) < 0.5
    pl, _ = robot.sole_pose(q, "left")
    pr, _ = robot.sole_pose(q, "right")
    assert pl[1] > pr[1] and abs(0.5 * (pl[0] + pr[0])) < 1e-6
    c = robot.com(q)
    assert 0.3 < c[2] < 1.2


def test_com_jacobian_matches_finite_difference(robot):
    q = robot.q_initial()
    J = robot.com_jacobian(q)
    assert J.shape == (3, robot.nv)
    rng = np.random.default_rng(1)
    v = rng.normal(size=robot.nv) * 1e-6
    dc = robot.com(robot.integrate(q, v)) - robot.com(q)
    assert np.allclose(J @ v, dc, atol=1e-9)


def test_frame_pose_and_cache(robot):
    q = robot.q_initial()
    p1, _ = robot.frame_pose(q, robot.base_frame)
    assert np.allclose(p1, q[:3])
    q2 = q.copy()
    q2[2] += 0.1
    p2, _ = robot.frame_pose(q2, robot.base_frame)
    assert np.isclose(p2[2] - p1[2], 0.1)


@pytest.mark.parametrize("foot", ["left", "right"])
def test_leg_ik_round_trip(robot, foot):
    rng = np.random.default_rng(0 if foot == "left" else 1)
    chain = robot.leg_chain(foot)
    q0 = robot.q_initial()
    worst = 0.0
    for _ in range(40):
        q = q0.copy()
        q[chain.q_idx] = np.clip(q0[chain.q_idx] + rng.normal(0, 0.3, chain.n), chain.q_lower + 0.05, chain.q_upper - 0.05)
        pelvis = robot.frame_pose(q, robot.base_frame)
        sole = robot.sole_pose(q, foot)
        sol, info = leg_ik(robot, pelvis, sole, foot, q0[chain.q_idx], return_info=True)
        assert info.reachable
        assert np.all((sol >= chain.q_lower - 1e-9) & (sol <= chain.q_upper + 1e-9))
        q_sol = q.copy()
        q_sol[chain.q_idx] = sol
        p, R = robot.sole_pose(q_sol, foot)
        worst = max(worst, np.linalg.norm(p - sole[0]), np.linalg.norm(pin.log3(R @ sole[1].T)))
    assert worst < 1e-3


def test_leg_ik_unreachable_is_reported_not_clipped(robot):
    q0 = robot.q_initial()
    pelvis = robot.frame_pose(q0, robot.base_frame)
    p, R = robot.sole_pose(q0, "left")
    far = (p - np.array([0, 0, 1.0]), R)  # 1 m below the floor: out of reach
    chain = robot.leg_chain("left")
    sol, info = leg_ik(robot, pelvis, far, "left", return_info=True)
    assert not info.reachable and info.position_error > 0.1
    assert np.all((sol >= chain.q_lower - 1e-9) & (sol <= chain.q_upper + 1e-9))


def test_leg_ik_trajectory_warm_start_is_fast(robot):
    import time

    q0 = robot.q_initial()
    T = 300
    t = np.arange(T) / 100.0
    pel = np.tile(q0[:3], (T, 1))
    pel[:, 2] -= 0.04 * (1 - np.cos(2 * t))
    pel[:, 1] += 0.03 * np.sin(3 * t)
    R = np.tile(np.eye(3), (T, 1, 1))
    fp = np.tile(robot.sole_pose(q0, "left")[0], (T, 1))
    t0 = time.perf_counter()
    _, ep, _, ok = leg_ik_trajectory(robot, pel, R, fp, R, "left")
    dt = time.perf_counter() - t0
    print(f"{robot.name}: leg IK {T / dt:.0f} frames/s")
    assert ok.all() and ep.max() < 1e-3


def test_third_robot_needs_only_a_yaml(tmp_path):
    from retarget_ros.config import config_dir

    text = (config_dir() / "robots" / "g1.yaml").read_text().replace("name: g1", "name: my_g1_variant")
    text = text.replace("velocity_limit_scale: 1.0", "velocity_limit_scale: 0.5")
    path = tmp_path / "my_robot.yaml"
    path.write_text(text)
    r = RobotModel.load(str(path))
    g1 = RobotModel.load("g1")
    assert r.name == "my_g1_variant" and r.nj == g1.nj
    assert np.allclose(r.v_max, 0.5 * g1.v_max)


def test_bad_config_is_a_config_error(tmp_path):
    from retarget_ros.config import config_dir

    text = (config_dir() / "robots" / "g1.yaml").read_text().replace("left_knee_joint, left_ankle", "left_knees_joint, left_ankle")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="left_knees_joint"):
        RobotModel.load(str(path), cached=False)
    with pytest.raises(ConfigError):
        RobotModel.load("no_such_robot")


def test_leg_ik_trajectory_keeps_the_batched_solutions_after_a_restart(robot):
    """A stance frame out of reach is restarted from the initial pose; the reachable frames after
    it are back on the batched pass's solutions (bitwise: those of the same targets with no
    unreachable frame), not warm-started ones. A restart's joint-jump comparison once overwrote the
    branch-jump threshold of the frames after it."""
    q0 = robot.q_initial()
    T = 60
    pel = np.tile(q0[:3], (T, 1))
    R = np.tile(np.eye(3), (T, 1, 1))
    p, _ = robot.sole_pose(q0, "left")
    fp = np.tile(p, (T, 1))
    fp[:, 0] += np.linspace(0.0, 0.05, T)  # every frame another target (no frame repeats a neighbour)
    reference = leg_ik_trajectory(robot, pel, R, fp, R, "left", restart_mask=np.ones(T, bool), rate_hz=100.0)
    assert reference[3].all()
    fp_out = fp.copy()
    fp_out[20, 2] -= 0.3  # out of reach: restarted
    out = leg_ik_trajectory(robot, pel, R, fp_out, R, "left", restart_mask=np.ones(T, bool), rate_hz=100.0)
    assert not out[3][20] and out[3][21:].all()
    assert np.array_equal(out[0][25:], reference[0][25:])
