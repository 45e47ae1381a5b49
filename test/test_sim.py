"""MuJoCo SimRobot: standing, force/ZMP sensing, fall detection, disturbances, rendering."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from retarget_ros.robot_model import RobotModel
from retarget_ros.sim import SimRobot, zmp_from_foot_wrenches
from retarget_ros.support_polygon import signed_margin


@pytest.fixture(scope="module")
def g1():
    return RobotModel.load("g1")


@pytest.fixture(scope="module")
def standing(g1):
    sim = SimRobot(g1, control_rate_hz=500)
    q0 = g1.q_initial()
    for _ in range(1000):  # 2 s
        sim.step(q0[7:])
    return sim, sim.state()


def test_g1_stands_2s(standing, g1):
    sim, st = standing
    assert not st.fallen, st.fall_reason
    assert abs(st.pelvis_position[2] - g1.q_initial()[2]) < 0.02
    assert np.max(np.abs(st.q_joints - g1.q_initial()[7:])) < 0.05
    assert all(st.contact.values())


def test_foot_wrenches_sum_to_weight(standing):
    sim, st = standing
    total = st.feet["left"].force + st.feet["right"].force
    print(f"standing: Fz sum {total[2]:.1f} N, weight {sim.weight:.1f} N, left {st.feet['left'].force[2]:.1f}, right {st.feet['right'].force[2]:.1f}")
    assert abs(total[2] - sim.weight) < 0.05 * sim.weight
    assert np.linalg.norm(total[:2]) < 0.05 * sim.weight
    # the F/T sensor wrenches equal the contact forces (mj_contactForce)
    cw = sim.contact_wrenches()
    for f in ("left", "right"):
        np.testing.assert_allclose(st.feet[f].force, cw[f][0], atol=0.5)
        np.testing.assert_allclose(st.feet[f].torque, cw[f][1], atol=0.05)
    assert np.allclose(cw["other_force"], 0.0)


def test_measured_zmp_under_feet(standing, g1):
    sim, st = standing
    w = st.feet
    m = signed_margin(st.zmp[None], w["left"].point[None], [[0, 0, 0, 1]], w["right"].point[None], [[0, 0, 0, 1]],
                      np.array([3]), g1.foot_length, g1.foot_width)
    com = g1.com(sim.q_full())
    print(f"standing: ZMP {st.zmp}, CoM xy {com[:2]}, margin {m[0]:.3f} m")
    assert m[0] > 0.01
    assert np.linalg.norm(st.zmp - com[:2]) < 0.01  # static: ZMP = CoM projection


def test_imu_at_rest(standing):
    _, st = standing
    assert abs(st.imu_acc[2] - 9.81) < 0.3  # specific force, IMU frame
    assert np.linalg.norm(st.imu_gyro) < 0.05
    assert abs(st.imu_quat[3]) > 0.999  # xyzw, about identity


def test_zmp_from_wrenches_formula():
    # two feet, 100 N each, at y = +-0.1, one with a pitch torque moving its CoP forward
    w1 = (np.array([0, 0, 100.0]), np.array([0, -2.0, 0]), np.array([0, 0.1, 0]))
    w2 = (np.array([0, 0, 100.0]), np.zeros(3), np.array([0, -0.1, 0]))
    p, fz = zmp_from_foot_wrenches([w1, w2])
    np.testing.assert_allclose(p, [0.01, 0.0], atol=1e-12)
    assert fz == 200.0
    p, _ = zmp_from_foot_wrenches([w1], min_force=150.0)
    assert np.all(np.isnan(p))


def test_fall_detection_on_hard_push(g1):
    sim = SimRobot(g1, control_rate_hz=200)
    q0 = g1.q_initial()
    sim.apply_push(g1.torso_frame, [0.0, 400.0, 0.0], 0.3)
    fell = None
    for k in range(600):
        sim.step(q0[7:])
        st = sim.state()
        if st.fallen:
            fell = st
            break
    assert fell is not None, "a 400 N x 0.3 s lateral push must topple the open-loop G1"
    print("fall:", fell.fall_reason)
    assert fell.fall_reason


def test_fall_detection_when_dropped(g1):
    sim = SimRobot(g1, control_rate_hz=200)
    q = g1.q_initial()
    q[2] += 0.3
    q[3:7] = [np.sin(0.6), 0, 0, np.cos(0.6)]  # rolled 69 degrees: lands on its side
    sim.reset(q)
    for _ in range(400):
        sim.step(q[7:])
        if sim.state().fallen:
            break
    assert sim.state().fallen


def test_push_expires_and_mass_scaling(g1):
    sim = SimRobot(g1, control_rate_hz=100)
    b = sim.body_id(g1.torso_frame)
    sim.apply_push(g1.torso_frame, [10.0, 0, 0], 0.025)  # rounds up to 3 ticks
    for _ in range(3):
        assert sim.data.xfrc_applied[b, 0] == 10.0
        sim.step(g1.q_initial()[7:])
    sim.step(g1.q_initial()[7:])
    assert sim.data.xfrc_applied[b, 0] == 0.0
    m0 = sim.mass
    sim.scale_body_mass(g1.torso_frame, 1.1)
    assert sim.mass > m0
    assert abs(sim.model.body_mass[b] - 1.1 * sim._body_mass0[b]) < 1e-12


def test_render_offscreen(g1):
    sim = SimRobot(g1, control_rate_hz=200)
    try:
        img = sim.render(160, 120)
    except RuntimeError as exc:
        pytest.skip(str(exc))
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 5  # not a blank frame


def test_support_polygon_is_what_touches_the_floor():
    """A sole pivoting on its toe edge (heel 0.3 rad up) supports only along that edge: the ZMP
    under its centre is inside the flat sole's polygon and outside the pivoting one's."""
    from scipy.spatial.transform import Rotation

    from retarget_ros.footprint import LEFT
    from retarget_ros.support_polygon import grounded_corners

    L, W = 0.2, 0.1
    flat_q = np.array([[0.0, 0.0, 0.0, 1.0]])
    R = Rotation.from_euler("y", 0.3)  # +y pitch: toe down, heel up
    toe = np.array([0.5 * L, 0.0, 0.0])
    pivot_pos = (toe - R.apply(toe))[None]  # the toe edge stays on the floor at x = L/2
    pivot_q = R.as_quat()[None]
    centre = np.array([[0.0, 0.0]])
    flat = signed_margin(centre, np.zeros((1, 3)), flat_q, np.zeros((1, 3)), flat_q, np.array([LEFT]), L, W)
    pivot = signed_margin(centre, pivot_pos, pivot_q, pivot_pos, pivot_q, np.array([LEFT]), L, W)
    assert flat[0] == pytest.approx(0.05)  # half the width to the side edges
    assert pivot[0] < -0.09  # the toe edge is 0.1 m ahead
    corners = grounded_corners(pivot_pos, pivot_q, L, W)[0]
    assert np.allclose(np.unique(np.round(corners[:, 0], 6)), [0.5 * L])


def test_consistent_measurements(g1):
    """consistent_measurements (default off): the same trajectory as without it for the same
    commands, and every measurement at the instant of the joint state (equal to a fresh mj_forward
    of that state); off, the foot wrenches/poses lag qpos by the last substep's integration."""
    import mujoco

    q0 = g1.q_initial()
    sims = {c: SimRobot(g1, control_rate_hz=200, params={"consistent_measurements": c}) for c in (True, False)}
    assert SimRobot(g1, control_rate_hz=200).params["consistent_measurements"] is False
    for k in range(60):  # a sway that moves the load between the feet
        cmd = q0[7:] + 0.05 * np.sin(0.1 * k)
        for sim in sims.values():
            sim.step(cmd)
    on, off = sims[True], sims[False]
    assert np.array_equal(on.data.qpos, off.data.qpos) and np.array_equal(on.data.qvel, off.data.qvel)
    fresh = mujoco.MjData(on.model)
    mujoco.mj_copyData(fresh, on.model, on.data)
    mujoco.mj_forward(on.model, fresh)
    assert np.array_equal(fresh.sensordata, on.data.sensordata)
    assert np.array_equal(fresh.site_xpos, on.data.site_xpos)
    assert not np.allclose(fresh.sensordata, off.data.sensordata)
    # the sole site pose agrees with the one rebuilt from qpos only when consistent
    pose_on = on.state().feet["left"].point
    pose_off = off.state().feet["left"].point
    assert np.allclose(pose_on, fresh.site_xpos[on._sole_site["left"]])
    assert not np.allclose(pose_off, pose_on, atol=1e-9, rtol=0)
