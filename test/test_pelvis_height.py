"""Pelvis height band and plan (retarget_ros.pelvis_height): the leg model against forward
kinematics, the band against the leg IK, the planned path inside the band and smooth."""

import numpy as np
import pytest

from retarget_ros.lower_body import leg_ik
from retarget_ros.pelvis_height import HeightBand, height_band, leg_geometry, plan_pelvis_height
from retarget_ros.robot_model import RobotModel


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_leg_model_matches_forward_kinematics(name):
    """Knee bend from the hip-ankle distance and shank lean from the hip-ankle line, checked on
    random leg poses (hip yaw and roll at zero, as in the stance the band is used for)."""
    robot = RobotModel.load(name)
    for foot in ("left", "right"):
        g = leg_geometry(robot, foot)
        ch = robot.leg_chain(foot)
        rng = np.random.default_rng(1)
        knee_err, lean_err = [], []
        for _ in range(200):
            q = np.zeros(6)
            q[3] = rng.uniform(0.2, 1.8)
            hip_pitch = 0 if name == "g1" else 2
            q[hip_pitch] = rng.uniform(-0.8, 0.3)
            q[4] = rng.uniform(max(ch.q_lower[4], -0.8), min(ch.q_upper[4], 0.5))
            ch.fk(q)
            p, R = ch.pose("sole")
            v = R.T @ (ch.position("hip") - (p + R @ g.ankle_in_sole))
            d = np.linalg.norm(v)
            knee = np.arccos(np.clip((d * d - g.thigh ** 2 - g.shank ** 2) / (2 * g.thigh * g.shank), -1, 1))
            lean = np.arctan2(v[0], np.hypot(v[1], v[2])) + np.arcsin(g.thigh * np.sin(knee) / d)
            knee_err.append(abs(knee - abs(q[3])))
            sign = -1.0 if g.lean_forward_max == pytest.approx(-ch.q_lower[4]) else 1.0
            lean_err.append(abs(lean - sign * q[4]))
        assert np.max(knee_err) < 0.05, name
        assert np.median(lean_err) < 0.01 and np.max(lean_err) < 0.05, name


def _stance(robot, T, spread_x):
    """Feet flat at the initial stance, the left one moved forward by spread_x (T,), pelvis midway."""
    qf = robot.q_initial()
    feet = {f: robot.sole_pose(qf, f) for f in ("left", "right")}
    foot_pos = {f: np.tile(feet[f][0], (T, 1)) for f in feet}
    foot_pos["left"][:, 0] += spread_x
    foot_R = {f: np.tile(feet[f][1], (T, 1, 1)) for f in feet}
    pel_xy = np.column_stack([0.5 * spread_x + qf[0], np.full(T, qf[1])])
    pel_R = np.tile(np.eye(3), (T, 1, 1))
    return pel_xy, pel_R, foot_pos, foot_R


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_band_is_reachable_and_shrinks_with_the_stride(name):
    robot = RobotModel.load(name)
    T = 30
    spread = np.linspace(0.0, 0.6 * robot.leg_length, T)
    pel_xy, pel_R, foot_pos, foot_R = _stance(robot, T, spread)
    stance = {f: np.ones(T, bool) for f in foot_pos}
    z0 = robot.pelvis_height_initial
    band = height_band(robot, pel_xy, pel_R, foot_pos, foot_R, stance, (0.3 * z0, 1.15 * z0), knee_margin=0.25)
    assert not band.empty[0]
    assert band.low[0] < z0 < band.high[0]  # the initial pose is inside its own band
    ok = ~band.empty
    assert np.all(np.diff(band.high[ok]) <= 1e-9)  # longer strides: the pelvis must come down
    # the top of the band is reachable by the exact leg IK with the knee bent (mid-band too)
    for t in np.flatnonzero(ok)[::7]:
        for z in (band.high[t], 0.5 * (band.low[t] + band.high[t])):
            P = (np.array([pel_xy[t, 0], pel_xy[t, 1], z]), pel_R[t])
            for f in foot_pos:
                q, info = leg_ik(robot, P, (foot_pos[f][t], foot_R[f][t]), f, return_info=True)
                assert info.reachable, (name, f, t, z)


def test_plan_stays_in_band_and_is_smooth():
    rate = 100.0
    T = 400
    t = np.arange(T) / rate
    z_des = 0.70 + 0.03 * np.sin(2 * np.pi * 2.0 * t)
    high = np.full(T, np.inf)
    high[150:170] = 0.64  # a short window where the legs need the pelvis 6 cm lower
    band = HeightBand(np.full(T, -np.inf), high, np.zeros(T, bool))
    z, empty = plan_pelvis_height(z_des, band, rate, position_tol_m=0.01, accel_tol=1.5)
    assert empty == 0
    assert np.all(z <= high + 1e-9)
    acc = np.diff(z, 2) * rate * rate
    acc_hard_cut = np.diff(np.minimum(z_des, high), 2) * rate * rate
    assert np.max(np.abs(acc)) < 0.2 * np.max(np.abs(acc_hard_cut))  # no step into the window
    far = np.r_[0:100, 250:400]
    assert np.max(np.abs(z[far] - z_des[far])) < 0.01  # away from the window it follows Eq. 5


def test_empty_band_frames_are_counted_and_bridged():
    rate = 100.0
    T = 100
    low = np.full(T, 0.60)
    high = np.full(T, 0.70)
    empty = np.zeros(T, bool)
    empty[40:45] = True
    low[empty] = high[empty] = np.nan
    z, n_empty = plan_pelvis_height(np.full(T, 0.66), HeightBand(low, high, empty), rate)
    assert n_empty == 5
    assert np.all(np.isfinite(z))
    assert np.all((z >= 0.60 - 1e-6) & (z <= 0.70 + 1e-6))


def test_reach_lowering_serves_stance_legs_only():
    """A swing foot kicked out of reach does not pull the pelvis down (swing_lowers_pelvis=False,
    the default): only the stance legs' reach lowers it."""
    from retarget_ros.lower_body import LowerBodyOptions, _reach_lowered_pelvis

    robot = RobotModel.load("g1")
    T = 50
    qf = robot.q_initial()
    feet = {f: robot.sole_pose(qf, f) for f in ("left", "right")}
    foot_pos = {f: np.tile(feet[f][0], (T, 1)) for f in feet}
    foot_pos["left"][:, 1] += 0.6  # the left foot kicked far out sideways
    foot_pos["left"][:, 2] += 0.1
    pel = np.tile(qf[:3], (T, 1))
    pel[:, 2] -= 0.05  # knees bent well inside the reach fraction
    pel_R = np.tile(np.eye(3), (T, 1, 1))
    stance = {"left": np.zeros(T, bool), "right": np.ones(T, bool)}
    opts = LowerBodyOptions(pre_smooth_pelvis_hz=None)
    assert not opts.swing_lowers_pelvis
    _, _, need_all = _reach_lowered_pelvis(robot, pel, pel_R, foot_pos, 100.0, opts)
    _, _, need_stance = _reach_lowered_pelvis(robot, pel, pel_R, foot_pos, 100.0, opts, stance)
    assert need_all.min() > 0.05  # the kick alone would lower the pelvis by centimetres
    assert np.all(need_stance == 0.0)  # the stance leg reaches its foot at this height
