"""Balance controllers: unit tests on simple models, then closed loop in MuJoCo (G1)."""

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from retarget_ros.balance import (BalanceController, FootImpedance, OrientationPI, PelvisZmpController,
                                  default_gains, desired_normal_forces, load_gains, open_loop)
from retarget_ros.footprint import DOUBLE, LEFT, RIGHT
from retarget_ros.perform import perform, synthetic_step_motion, synthetic_sway_motion
from retarget_ros.robot_model import RobotModel
from retarget_ros.sim import SimRobot
from retarget_ros.support_polygon import quat_to_matrix

ALL_ON = {"pelvis_zmp": True, "orientation": True, "foot_impedance": True}
ALL_OFF = open_loop()


@pytest.fixture(scope="module")
def g1():
    return RobotModel.load("g1")


@pytest.fixture(scope="module")
def sway(g1):
    return synthetic_sway_motion(g1, duration_s=3.0, rate_hz=100.0, amplitude=0.03, frequency_hz=0.5)


# ---------------------------------------------------------------- unit: pelvis-ZMP on a cart-table


def _cart_table(ctrl, d=0.01, omega2=15.0, dt=0.002, T=20.0):
    """Pelvis = CoM follows the command exactly; p = c - c''/omega^2 + d (constant ZMP offset d)."""
    c_prev = c = 0.0
    p = 0.0
    for _ in range(int(T / dt)):
        cmd = ctrl.update(dt, [0.0, 0.0], [p, p], [0.0, 0.0], [c, c])[0]
        acc = (cmd - 2 * c + c_prev) / dt**2
        c_prev, c = c, cmd
        p = c - acc / omega2 + d
    return p, c


def test_pelvis_zmp_sign_and_convergence():
    # stabilising sign (-1): the ZMP error d is cut to d kq / (kp + kq); the pelvis moves against it
    p, c = _cart_table(PelvisZmpController(kp=0.6, kq=0.2, zmp_sign=-1.0, zmp_filter_tau=0.1))
    assert abs(p - 0.01 * 0.2 / 0.8) < 5e-4 and c < 0
    # the paper's sign (+1) with kq > kp: stable but the ZMP error grows to d kq / (kq - kp)
    p_paper, _ = _cart_table(PelvisZmpController(kp=0.3, kq=0.6, zmp_sign=1.0, zmp_filter_tau=0.1))
    assert abs(p_paper - 0.01 * 0.6 / 0.3) < 1e-3
    # offset saturation
    ctrl = PelvisZmpController(kp=5.0, kq=0.0, zmp_sign=-1.0, zmp_filter_tau=0.0, max_offset=0.02)
    for _ in range(2000):
        ctrl.update(0.002, [0.0, 0.0], [0.1, 0.1], [0, 0], [0, 0])
    assert np.allclose(ctrl.offset, -0.02)


def test_orientation_pi_removes_droop_and_antiwindup():
    pi = OrientationPI(kP=0.3, kI=2.0, max_integral=0.1, max_correction=0.15)
    droop = np.array([0.02, -0.03])  # compliance: measured = reference + droop (one tick late)
    ref = np.zeros(2)
    meas = droop.copy()
    for _ in range(3000):
        ref = pi.update(0.002, [0.0, 0.05], meas)
        meas = ref + droop
    np.testing.assert_allclose(meas, [0.0, 0.05], atol=1e-4)
    # saturation: a huge error never winds the integral past its clamp
    pi = OrientationPI(kP=0.3, kI=2.0, max_integral=0.1, max_correction=0.15)
    for _ in range(5000):
        out = pi.update(0.002, [0.0, 0.0], [1.0, -1.0])
    assert np.all(np.abs(pi.integral) <= 0.1 + 1e-12)
    np.testing.assert_allclose(out, [-0.15, 0.15])


def test_foot_impedance_sign_and_static_offset():
    imp = FootImpedance(mass=10.0, damping=1500.0, stiffness=30000.0, max_offset=0.02)
    for _ in range(2000):
        off = imp.update(0.002, {"left": 400.0, "right": 100.0}, {"left": 100.0, "right": 100.0})
    assert off["left"][0] == pytest.approx(300.0 / 30000.0, rel=1e-3)  # overloaded foot yields upwards
    assert off["right"][0] == pytest.approx(0.0, abs=1e-9)
    w = 300.0
    assert desired_normal_forces(w, LEFT, [0, 0], [0, 0.1], [0, -0.1]) == {"left": w, "right": 0.0}
    assert desired_normal_forces(w, RIGHT, [0, 0], [0, 0.1], [0, -0.1]) == {"left": 0.0, "right": w}
    fd = desired_normal_forces(w, DOUBLE, [0, 0.05], [0, 0.1], [0, -0.1])
    assert fd["left"] == pytest.approx(0.75 * w) and fd["right"] == pytest.approx(0.25 * w)


def test_a_foot_planned_in_swing_yields_on_the_softer_swing_spring():
    """A planned swing foot the floor presses (the plan holds it under the floor) yields by
    F / swing_stiffness; from its touch-down the landing's stiffness acts; without swing gains
    the landing's spring acts in swing too."""
    imp = FootImpedance(stiffness=30000.0, damping=1500.0, swing_stiffness=5000.0, swing_damping=600.0, max_offset=0.02)
    pressed, planned = {"left": 50.0, "right": 0.0}, {"left": 0.0, "right": 0.0}
    for _ in range(3000):
        off = imp.update(0.002, pressed, planned, swinging={"left": True, "right": True})
    assert off["left"][0] == pytest.approx(50.0 / 5000.0, rel=1e-3) and off["right"][0] == pytest.approx(0.0, abs=1e-12)
    for _ in range(3000):
        off = imp.update(0.002, pressed, planned, swinging={"left": False, "right": False})
    assert off["left"][0] == pytest.approx(50.0 / 30000.0, rel=1e-3)
    stiff = FootImpedance(stiffness=30000.0, damping=1500.0)
    for _ in range(3000):
        off = stiff.update(0.002, pressed, planned, swinging={"left": True, "right": True})
    assert off["left"][0] == pytest.approx(50.0 / 30000.0, rel=1e-3)
    assert default_gains()["foot_impedance"]["swing_stiffness"] < default_gains()["foot_impedance"]["stiffness"]


def test_gains_file_and_open_loop(g1, sway):
    gains = load_gains()
    assert gains["pelvis_zmp"]["zmp_sign"] == 1.0 and gains["enabled"]["orientation"] is True
    ctrl = BalanceController(g1, sway, gains, ALL_OFF)
    sim = SimRobot(g1, 500)
    st = sim.reset(sway.q_full(0))
    q, dbg = ctrl.update(1.005, st, 0.002)
    np.testing.assert_allclose(q, 0.5 * (sway.q_joints[100] + sway.q_joints[101]), atol=1e-12)
    for key in ("zmp_desired", "zmp_measured", "pelvis_error", "joint_velocity_cmd"):
        assert key in dbg


def test_controllers_on_reproduce_the_plan_at_rest(g1, sway):
    """With no error the closed-loop leg IK reproduces the motion's legs."""
    ctrl = BalanceController(g1, sway, None, ALL_ON)
    sim = SimRobot(g1, 500)
    st = sim.reset(sway.q_full(0))
    q, dbg = ctrl.update(0.0, st, 0.002)
    assert np.max(np.abs(q - sway.q_joints[0])) < 0.02


# ---------------------------------------------------------------- closed loop in MuJoCo


def test_zmp_step_static_sign_behaviour(g1):
    """Desired ZMP 15 mm off the standing one (a static ZMP offset): the slow static form
    (zmp_sign -1) pulls the measured ZMP towards it; the paper's sign (+1, default gains)
    amplifies it by about kq / (kq - kp), as the cart-table analysis predicts."""
    m = synthetic_sway_motion(g1, duration_s=3.0, amplitude=0.0)
    m.zmp_desired.xy[:] += 0.015
    only = {"pelvis_zmp": True, "orientation": False, "foot_impedance": False}
    static = {"pelvis_zmp": {"zmp_sign": -1.0, "kp": [0.3, 0.3], "kq": [0.1, 0.1]}}

    def final_error(gains, enabled):
        s = perform(m, g1, gains, enabled, 500.0, settle_before_s=0.0, settle_after_s=0.0).series
        return np.linalg.norm(np.nanmean(s["zmp_measured"][-250:] - s["zmp_desired"][-250:], axis=0))

    e0 = final_error(None, ALL_OFF)
    e_static = final_error(static, only)
    e_paper = final_error(None, only)
    print(f"ZMP step 15 mm: final error open loop {1000 * e0:.1f} mm, zmp_sign -1 (kp .3 kq .1) {1000 * e_static:.1f} mm, "
          f"paper sign +1 (kp 2 kq 4) {1000 * e_paper:.1f} mm")
    assert e_static < 0.7 * e0
    assert e_paper > e0


def test_sway_on_and_off(g1, sway):
    on = perform(sway, g1, None, ALL_ON, 500.0)
    off = perform(sway, g1, None, ALL_OFF, 500.0)
    print(f"sway 3 cm 0.5 Hz, controllers on : {on.summary()}")
    print(f"sway 3 cm 0.5 Hz, controllers off: {off.summary()}")
    assert not on.fell, on.fall_reason
    assert on.zmp_inside_fraction >= 0.99
    assert on.zmp_rms < off.zmp_rms and on.pelvis_rms < off.pelvis_rms


def test_push_on_trunk_survived(g1, sway):
    dist = {"push_force": [0.0, 60.0, 0.0], "push_duration": 0.2, "push_time": 1.0}
    on = perform(sway, g1, None, ALL_ON, 500.0, disturbances=dist)
    off = perform(sway, g1, None, ALL_OFF, 500.0, disturbances=dist)
    print(f"push 60 N x 0.2 s on the trunk during sway, on : {on.summary()}")
    print(f"push 60 N x 0.2 s on the trunk during sway, off: {off.summary()}")
    assert not on.fell, on.fall_reason
    assert on.zmp_rms < off.zmp_rms


def test_trunk_mass_error_survived(g1, sway):
    on = perform(sway, g1, None, ALL_ON, 500.0, disturbances={"mass_factor": 1.1})
    off = perform(sway, g1, None, ALL_OFF, 500.0, disturbances={"mass_factor": 1.1})
    print(f"trunk mass x1.1 during sway, on : {on.summary()}")
    print(f"trunk mass x1.1 during sway, off: {off.summary()}")
    assert not on.fell, on.fall_reason
    assert on.zmp_inside_fraction >= 0.99
    assert on.zmp_rms < off.zmp_rms


def test_talos_sway_on_and_off():
    talos = RobotModel.load("talos")
    m = synthetic_sway_motion(talos, duration_s=3.0, rate_hz=100.0, amplitude=0.03, frequency_hz=0.5)
    on = perform(m, talos, None, ALL_ON, 500.0)
    off = perform(m, talos, None, ALL_OFF, 500.0)
    print(f"Talos sway 3 cm 0.5 Hz, controllers on : {on.summary()}")
    print(f"Talos sway 3 cm 0.5 Hz, controllers off: {off.summary()}")
    assert not on.fell, on.fall_reason
    assert on.zmp_inside_fraction >= 0.99
    assert on.zmp_rms < off.zmp_rms


def test_orientation_pi_removes_pelvis_droop_in_sim(g1):
    """Trunk 50 % heavier than modelled: the hip joints droop, the pelvis pitches; Eq. 14 from
    the IMU brings the pelvis back to its planned roll/pitch."""
    m = synthetic_sway_motion(g1, duration_s=2.0, amplitude=0.0)
    only = {"pelvis_zmp": False, "orientation": True, "foot_impedance": False}
    dist = {"mass_factor": 1.5}
    off = perform(m, g1, None, ALL_OFF, 500.0, disturbances=dist).series["pelvis_rp_error"]
    on = perform(m, g1, None, only, 500.0, disturbances=dist).series["pelvis_rp_error"]
    e_off = np.abs(np.nanmean(off[-200:], axis=0)).max()
    e_on = np.abs(np.nanmean(on[-200:], axis=0)).max()
    print(f"trunk x1.5 standing: final pelvis roll/pitch error open loop {1000 * e_off:.2f} mrad, orientation PI {1000 * e_on:.2f} mrad")
    assert e_on < 0.25 * e_off


def test_single_step_needs_the_controllers(g1):
    """One step (CoM over the left foot, right foot lifted 3 cm and put back): open loop the
    joint compliance and the touch-down tip G1 over its 5 cm wide sole; closed loop it stays up."""
    m = synthetic_step_motion(g1, shift_s=2.5)
    on = perform(m, g1, None, ALL_ON, 500.0)
    off = perform(m, g1, None, ALL_OFF, 500.0)
    print(f"G1 single step, controllers on : {on.summary()}, peak Fz {on.peak_normal_force}")
    print(f"G1 single step, controllers off: {off.summary()}")
    assert not on.fell, on.fall_reason
    assert on.zmp_inside_fraction >= 0.99
    assert off.fell


def test_landing_on_higher_ground_talos():
    """Talos steps onto ground 5 mm higher than planned (the swing foot meets it while still
    moving down): the foot-landing impedance yields, the impact peak drops, the robot stays up."""
    talos = RobotModel.load("talos")
    m = synthetic_step_motion(talos, shift_s=2.5, landing_error=0.005)
    on = perform(m, talos, None, ALL_ON, 500.0)
    off = perform(m, talos, None, ALL_OFF, 500.0)
    swing = np.flatnonzero(m.support != DOUBLE)
    t0, t1 = swing[0] / m.rate_hz, swing[-1] / m.rate_hz + 0.5  # swing + 0.5 s after touch-down

    def landing_peak(r):
        s = r.series
        w = (s["t"] >= t0) & (s["t"] <= t1)
        return float(np.max(s["normal_force"][w, 1]))

    p_on, p_off = landing_peak(on), landing_peak(off)
    print(f"Talos step, ground +5 mm, controllers on : {on.summary()}, landing peak Fz {p_on:.0f} N")
    print(f"Talos step, ground +5 mm, controllers off: {off.summary()}, landing peak Fz {p_off:.0f} N")
    assert not on.fell, on.fall_reason
    assert off.fell
    assert p_on < 0.5 * p_off


def test_moving_start_enters_the_clip_with_its_velocity(g1):
    """A clip that starts in motion is entered moving (no settle hold) with the motion's velocity."""
    import dataclasses

    from retarget_ros.perform import _initial_velocity

    base = synthetic_sway_motion(g1, duration_s=0.4, rate_hz=100.0, amplitude=0.0)
    T = base.frame_count
    pel = base.pelvis_position.copy()
    pel[:, 0] += 0.2 * np.arange(T) / 100.0  # 0.2 m/s forward from frame 0
    qj = base.q_joints.copy()
    qj[:, 0] += 0.5 * np.arange(T) / 100.0
    m = dataclasses.replace(base, pelvis_position=pel, q_joints=qj)
    v0 = _initial_velocity(m, g1)
    assert np.allclose(v0[:3], [0.2, 0.0, 0.0], atol=1e-9) and np.allclose(v0[3:6], 0.0, atol=1e-9)
    assert np.isclose(v0[6], 0.5) and np.allclose(v0[7:], 0.0)
    moving = perform(m, g1, control_rate_hz=200.0, settle_after_s=0.0)
    held = perform(m, g1, control_rate_hz=200.0, settle_after_s=0.0, moving_start="never")
    assert moving.series["t"][0] == 0.0 and held.series["t"][0] == pytest.approx(-0.5)
    still = perform(base, g1, control_rate_hz=200.0, settle_after_s=0.0)  # at rest: the usual settle
    assert still.series["t"][0] == pytest.approx(-0.5)


# ---------------------------------------------------------------- closed loop on the default dance clip

DEFAULT_CLIP = __import__("pathlib").Path(__file__).resolve().parents[1] / "bags" / "cmu_05_02_modern_dance_5s"


@pytest.fixture(scope="module")
def dance_plans():
    """The stable motion of the default demo clip (first 5 s of the CMU modern dance) per robot."""
    from retarget_ros.pipeline import PipelineOptions, convert_clip

    opts = PipelineOptions(compare_nakaoka=False, perform=False)
    return {name: convert_clip(DEFAULT_CLIP, name, opts).dynamic.motion for name in ("g1", "talos")}


def test_controllers_earn_their_place_on_the_dance(dance_plans):
    """G1: trunk pushes during the dance (20 N for 0.2 s: to the left at 2 s, to the right at
    0.5 s) topple the open-loop robot, not the controlled one; a 10 % trunk mass error is
    performed too. (Forward and backward pushes of 20-30 N both survive and 35 N and more
    topple both: the grid of pushes is bench/bench_push_grid.py.)"""
    motion = dance_plans["g1"]
    pushes = {"left at 2 s": ([0.0, 20.0, 0.0], 2.0), "right at 0.5 s": ([0.0, -20.0, 0.0], 0.5)}
    for name, (force, when) in pushes.items():
        dist = {"push_force": force, "push_duration": 0.2, "push_time": when}
        on = perform(motion, "g1", None, ALL_ON, 200.0, disturbances=dist)
        off = perform(motion, "g1", None, ALL_OFF, 200.0, disturbances=dist)
        print(f"dance, {name} push: on {on.summary()} | off {off.summary()}")
        # pushed, a foot rolls onto its edge and the measured ZMP sits on that edge for a while
        # (77 % inside with the polygon of the grounded sole corners; the grid of pushes is
        # bench/bench_push_grid.py): survival is the claim, the fraction a sanity bound
        assert not on.fell and on.zmp_inside_fraction > 0.7
        assert off.fell
    heavy = perform(motion, "g1", None, ALL_ON, 200.0, disturbances={"mass_factor": 1.1})
    print(f"dance, trunk mass x1.1: {heavy.summary()}")
    assert not heavy.fell and heavy.zmp_inside_fraction > 0.97


def test_talos_performs_the_dance_and_the_controllers_track_it_closer(dance_plans):
    """Talos performs the demo clip with the controllers and tracks it closer than open loop.
    Whether the open-loop Talos falls depends on small plan changes (at 2.0-2.4 s with most plans
    measured; with one it did not, at ZMP RMS 57.1 against 48.6 mm and pelvis roll/pitch RMS 25
    against 9 mrad), so the claim is the tracking. (Pushes of 40 N for 0.2 s did not topple the
    heavy Talos either way.)"""
    motion = dance_plans["talos"]
    on = perform(motion, "talos", None, ALL_ON, 200.0)
    off = perform(motion, "talos", None, ALL_OFF, 200.0)
    print(f"Talos dance: on {on.summary()} | off {off.summary()}")
    assert not on.fell and on.zmp_inside_fraction > 0.95
    assert on.zmp_rms < 0.9 * off.zmp_rms
    assert on.pelvis_rp_rms < 0.5 * off.pelvis_rp_rms


# ---------------------------------------------------------------- swing guard, capture point, presets


def test_swing_guard_raises_a_sunk_swing_sole_and_releases_it():
    from retarget_ros.balance.swing_guard import SwingGuard

    g = SwingGuard(max_raise=0.05, filter_tau=0.02, release_tau=0.1)
    dt = 0.005
    raised = 0.0
    for _ in range(100):  # the measured sole follows the raise; it starts 12 mm under the plan
        raised = g.update(dt, "right", h_plan=0.03, h_meas=0.018 + raised)["right"]
    assert abs(raised - 0.012) < 1e-3
    assert g.update(dt, "right", h_plan=0.03, h_meas=0.05)["right"] < raised  # above the plan: it comes down
    for _ in range(100):
        out = g.update(dt, "right", h_plan=0.0, h_meas=0.04)
    assert out["right"] == 0.0 and out["left"] == 0.0  # never below the plan
    g.update(dt, "right", h_plan=1.0, h_meas=0.0)
    assert g.raise_m["right"] <= 0.05
    for _ in range(200):  # no single support: released
        out = g.update(dt, None)
    assert out["right"] < 1e-3


def test_swing_guard_lifts_the_swing_leg_when_the_robot_rolls_towards_it(g1):
    """A stance-left frame of the step clip, the IMU rolled 0.05 rad towards the right swing foot
    (the robot tipping over its stance sole's edge carries the swing foot down): with the guard
    the right leg's command puts its sole higher under the pelvis than without."""
    from types import SimpleNamespace

    from retarget_ros.balance.orientation_pi import rpy_to_matrix
    from retarget_ros.support_polygon import matrix_to_quat, quat_to_matrix

    m = synthetic_step_motion(g1, swing_foot="right", lift=0.03)
    k = int(np.flatnonzero(m.support == LEFT)[len(np.flatnonzero(m.support == LEFT)) // 2])
    t = k / m.rate_hz
    ctrl0 = BalanceController(g1, m, None, ALL_OFF)
    q = ctrl0.desired(t).q_joints
    R_pelvis = rpy_to_matrix([0.05, 0.0, 0.0]) @ quat_to_matrix(ctrl0.desired(t).pelvis_quat)
    meas = SimpleNamespace(q_joints=q, imu_quat=matrix_to_quat(R_pelvis), zmp=np.full(2, np.nan),
                           feet={"left": (np.array([0, 0, g1.mass * 9.81]), np.zeros(3)), "right": (np.zeros(3), np.zeros(3))})
    chain = g1.leg_chain("right")
    sole_z = {}
    for guard in (False, True):
        ctrl = BalanceController(g1, m, None, {"pelvis_zmp": False, "orientation": False, "foot_impedance": False,
                                               "swing_guard": guard})
        for i in range(60):
            cmd, dbg = ctrl.update(t + i * 1e-5, meas, 0.005)
        chain.fk(cmd[ctrl.leg_idx["right"]])
        sole_z[guard] = float(chain.pose("sole")[0][2])
    print(f"right sole z under the pelvis: guard off {1e3 * sole_z[False]:.1f} mm, on {1e3 * sole_z[True]:.1f} mm,"
          f" shortfall {1e3 * (dbg['swing_guard']['height_planned'] - dbg['swing_guard']['height_measured']):.1f} mm")
    assert sole_z[True] - sole_z[False] > 0.008


def test_swing_clearance_raises_only_a_sole_the_plan_puts_under_the_floor():
    from retarget_ros.balance.orientation_pi import rpy_to_matrix
    from retarget_ros.balance.swing_clearance import SwingClearance
    from retarget_ros.support_polygon import lowest_corner_z

    L, W = 0.2, 0.08
    pitched = rpy_to_matrix([0.0, 0.19, 0.0])  # toe down
    centre = np.array([0.0, 0.0, 0.003])
    low = float(lowest_corner_z(centre[None], pitched[None], L, W)[0])
    assert low < -0.01  # the toe corner under the floor
    sc = SwingClearance(clearance_m=0.01)
    assert abs(sc.raise_for(centre, pitched, 0.5, L, W) - (0.01 - low)) < 1e-12  # mid-swing: clearance above it
    assert abs(sc.raise_for(centre, pitched, 0.0, L, W) + low) < 1e-12  # at lift-off: only back to the floor
    assert sc.raise_for(centre + [0, 0, 0.1], pitched, 0.5, L, W) == 0.0  # held higher by the plan: untouched
    assert sc.raise_for(centre, pitched, float("nan"), L, W) == 0.0  # not in a swing


def test_swing_clearance_keeps_the_commanded_swing_sole_above_the_floor(g1):
    """The step clip with its swing sole planned 1 cm under the floor at mid-swing: with the
    extension the right leg's command puts the sole's lowest corner on the floor, without it under."""
    from types import SimpleNamespace

    from retarget_ros.support_polygon import lowest_corner_z

    m = synthetic_step_motion(g1, swing_foot="right", lift=0.03)
    swing = m.support == LEFT
    m.right_foot_position = m.right_foot_position.copy()
    m.right_foot_position[swing, 2] -= 0.04
    k = int(np.flatnonzero(swing)[np.argmax(m.right_foot_position[swing, 2])])  # the planned peak, now -1 cm
    t = k / m.rate_hz
    chain = g1.leg_chain("right")
    lowest = {}
    for on in (False, True):
        # the guard (its measured sole is above the plan here: no raise) makes the legs follow the targets
        ctrl = BalanceController(g1, m, None, dict(ALL_OFF, swing_guard=True, swing_clearance=on))
        des = ctrl.desired(t)
        meas = SimpleNamespace(q_joints=des.q_joints, imu_quat=des.pelvis_quat, zmp=np.full(2, np.nan),
                               feet={"left": (np.array([0, 0, g1.mass * 9.81]), np.zeros(3)), "right": (np.zeros(3), np.zeros(3))})
        for i in range(60):  # the leg IK is warm-started, a few iterations per tick
            cmd, dbg = ctrl.update(t + i * 1e-5, meas, 0.005)
        chain.fk(cmd[ctrl.leg_idx["right"]])
        p_rel, R_rel = chain.pose("sole")
        R_p = quat_to_matrix(des.pelvis_quat)
        p = des.pelvis_position + R_p @ p_rel
        lowest[on] = float(lowest_corner_z(p[None], (R_p @ R_rel)[None], g1.foot_length, g1.foot_width)[0])
    print(f"commanded swing sole's lowest corner: without {1e3 * lowest[False]:.1f} mm, with {1e3 * lowest[True]:.1f} mm")
    assert lowest[False] < -0.009
    assert abs(lowest[True]) < 1e-3


def test_capture_point_term_brakes_a_pelvis_faster_than_planned():
    """Pelvis on its planned position but 0.2 m/s faster: only the capture-point form reacts,
    pulling the pelvis command back."""
    offsets = {}
    for cp in (False, True):
        c = PelvisZmpController(kp=(2.0, 2.0), kq=(4.0, 4.0), capture_point=cp, velocity_filter_tau=0.0)
        c.omega = 3.3
        dt = 0.005
        for i in range(20):
            qm = np.array([0.2 * i * dt, 0.0])
            c.update(dt, [0.0, 0.0], [0.0, 0.0], qm, qm, [0.0, 0.0])  # desired = measured position, desired velocity 0
        offsets[cp] = c.offset[0]
    assert offsets[False] == 0.0
    assert offsets[True] < -0.004


def test_zmp_ramp_in_limits_the_start_push_and_reaches_full_gain():
    """A transient ZMP error at the first ticks (a clip entered mid-stride) saturates the ZMP term
    without the ramp; with zmp_ramp_s the offset after 0.05 s is a fraction of it, and after the
    ramp the term has its full gain (same offset rate as without the ramp)."""
    dt = 0.005
    off = {}
    rate_late = {}
    for ramp in (0.0, 0.25):
        c = PelvisZmpController(kp=(2.0, 2.0), kq=(4.0, 4.0), zmp_filter_tau=0.0, zmp_ramp_s=ramp)
        for i in range(10):  # 0.05 s of a measured ZMP 150 mm ahead of the desired one, pelvis on plan
            c.update(dt, [0.0, 0.0], [0.15, 0.0], [0.0, 0.0], [0.0, 0.0])
        off[ramp] = c.offset[0]
        c.offset[:] = 0.0
        for i in range(60):  # past the ramp
            c.update(dt, [0.0, 0.0], [0.01, 0.0], [0.0, 0.0], [0.0, 0.0])
        rate_late[ramp] = c.last["zmp_term"][0]
    assert off[0.0] == pytest.approx(0.3 * 0.05)  # saturated at max_speed
    assert 0.0 < off[0.25] < 0.3 * off[0.0]
    assert rate_late[0.25] == pytest.approx(rate_late[0.0]) and rate_late[0.0] == pytest.approx(0.02)


def test_g1_preset_lifts_the_swings_and_switches_on_the_capture_point_steps():
    """config/presets/g1.yaml: the walk preset's lower-body options and gains, the second pass kept;
    a conversion with it maps other swings than one without (its higher swing clearance)."""
    from retarget_ros.dynamic_mapping import DynamicOptions
    from retarget_ros.pipeline import PipelineOptions, convert_clip
    from retarget_ros.presets import load_preset
    from retarget_ros.ros.clip_source import load_mocap_motion

    g1, walk = load_preset("g1"), load_preset("walk")
    assert g1.lower_body == walk.lower_body and g1.balance == walk.balance
    assert g1.dynamic_options().second_pass_below == DynamicOptions().second_pass_below is not None
    assert g1.balance["enabled"]["step_adjust"] is True
    clip = load_mocap_motion(DEFAULT_CLIP).slice(0, 360)  # 3 s, with steps
    quick = dict(compare_nakaoka=False, perform=False)
    with_preset = convert_clip(clip, "g1", PipelineOptions(preset="g1", **quick))
    without = convert_clip(clip, "g1", PipelineOptions(**quick))
    lift = {name: max(float(np.max(getattr(r.kinematic.motion, f"{f}_foot_position")[:, 2])) for f in ("left", "right"))
            for name, r in (("preset", with_preset), ("none", without))}
    assert lift["preset"] > lift["none"] + 0.01, lift
    assert not np.allclose(with_preset.dynamic.motion.q_joints, without.dynamic.motion.q_joints)


def test_a_preset_extends_another_and_a_loop_is_named(tmp_path):
    from retarget_ros.errors import ConfigError
    from retarget_ros.presets import load_preset

    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(f"/**:\n  ros__parameters:\n    extends: {b}\n    lower_body: {{heel_rise_s: 0.1}}\n")
    b.write_text("/**:\n  ros__parameters:\n    extends: walk\n    balance: {pelvis_zmp: {zmp_ramp_s: 0.5}}\n")
    p, walk = load_preset(str(a)), load_preset("walk")
    assert p.lower_body["heel_rise_s"] == 0.1 and p.lower_body["max_step_forward"] == walk.lower_body["max_step_forward"]
    assert p.balance["pelvis_zmp"]["zmp_ramp_s"] == 0.5 and p.balance["enabled"] == walk.balance["enabled"]
    b.write_text(f"/**:\n  ros__parameters:\n    extends: {a}\n")
    with pytest.raises(ConfigError, match="loop"):
        load_preset(str(a))


def test_walk_preset_loads_and_applies():
    from retarget_ros.errors import ConfigError
    from retarget_ros.presets import load_preset

    p = load_preset("walk")
    k = p.kinematic_options()
    assert k.lower.heel_rise_s == 0.15 and k.lower.swing_lift_sunk_soles and k.lower.swing_clearance_m == 0.08
    from retarget_ros.lower_body import LowerBodyOptions
    assert k.lower.max_step_forward == 0.5 < LowerBodyOptions().max_step_forward
    assert p.balance["enabled"]["swing_guard"] is True
    assert p.balance["pelvis_zmp"]["zmp_ramp_s"] > 0 and p.balance["foot_impedance"]["rotational"] is True
    assert default_gains()["pelvis_zmp"]["zmp_ramp_s"] == 0.0  # off outside the preset
    assert p.dynamic_options().second_pass_below is None
    from retarget_ros.dynamic_mapping import DynamicOptions
    assert DynamicOptions().second_pass_below is not None  # on outside the preset
    with pytest.raises(ConfigError):
        load_preset("no_such_preset")


def test_a_preset_with_an_unknown_option_is_refused(tmp_path):
    from retarget_ros.errors import ConfigError
    from retarget_ros.presets import load_preset

    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    dynamic:\n      second_pass_belo: 0.5\n")
    with pytest.raises(ConfigError, match="unknown dynamic options second_pass_belo"):
        load_preset(str(bad))


def test_unknown_balance_gains_are_refused_by_name_in_presets_and_gains_files(tmp_path):
    """A misspelt gain (nested or not) is a ConfigError naming its dotted path, not a silent extra
    key the controller never reads; the shipped preset and gains files pass."""
    from retarget_ros.balance.controller import load_gains
    from retarget_ros.errors import ConfigError
    from retarget_ros.presets import load_preset

    text = "/**:\n  ros__parameters:\n    balance:\n      pelvis_zmp:\n        zmp_ramp: 0.25\n      pelvis_sorce: odometry\n"
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    for load in (load_preset, load_gains):
        with pytest.raises(ConfigError, match="unknown balance gains pelvis_zmp.zmp_ramp, pelvis_sorce"):
            load(str(bad))
    assert load_preset("walk").balance["pelvis_source"] == "odometry"
    for gains_file in (Path(__file__).resolve().parent.parent / "config" / "controllers").glob("*.yaml"):
        load_gains(gains_file)


def test_stance_ankle_compliance_yields_only_to_the_torque_error_against_the_planned_cop():
    """foot_impedance.stance_rotational: a held stance foot keeps its height offset but its sole
    rolls/pitches with the torque error (measured - planned CoP torque): no error, no rotation; a
    toe-edge torque beyond the plan pitches the sole the way the torque pushes it."""
    from retarget_ros.balance.foot_impedance import FootImpedance

    imp = FootImpedance(stance_rotational=True)
    f = {"left": 300.0, "right": 0.0}
    planned = {"left": np.array([0.0, -0.02 * 300.0]), "right": np.zeros(2)}  # CoP 2 cm ahead
    for _ in range(200):
        out = imp.update(0.005, f, f, {"left": np.array([0.0, -6.0, 0.0]), "right": np.zeros(3)},
                         hold={"left": True, "right": True}, torque_desired=planned)
    assert out["left"] == (0.0, 0.0, 0.0)
    for _ in range(200):
        out = imp.update(0.005, f, f, {"left": np.array([0.0, -30.0, 0.0]), "right": np.zeros(3)},
                         hold={"left": True, "right": True}, torque_desired=planned)
    assert out["left"][0] == 0.0 and out["left"][2] < -0.01  # pitched with the (negative) torque
    assert FootImpedance().update(0.005, f, f, {"left": np.array([0.0, -30.0, 0.0]), "right": np.zeros(3)},
                                  hold={"left": True, "right": True})["left"] == (0.0, 0.0, 0.0)  # off: held


def test_planned_cop_torque_matches_the_measured_torque_convention():
    """The controller's planned-CoP torque, read back through FootWrench.cop's convention, gives
    the desired ZMP's position on the single-support sole (clipped to the sole)."""
    from retarget_ros.balance.controller import BalanceController, DesiredFrame
    from retarget_ros.footprint import LEFT
    from retarget_ros.perform import synthetic_sway_motion

    robot = RobotModel.load("g1")
    ctrl = BalanceController(robot, synthetic_sway_motion(robot, duration_s=1.0))
    des = DesiredFrame()
    des.support, des.zmp = LEFT, np.array([0.33, 0.11])
    yaw = 0.3
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1.0]])
    tau = ctrl._planned_cop_torque("left", des, 300.0, np.array([0.3, 0.1, 0.0]), R)
    local = R.T @ np.array([0.03, 0.01, 0.0])
    assert np.allclose([-tau[1] / 300.0, tau[0] / 300.0], local[:2])
    assert np.allclose(ctrl._planned_cop_torque("right", des, 300.0, np.zeros(3), np.eye(3)), 0.0)


def test_entry_enters_a_moving_clip_moving_and_holds_a_clip_that_starts_at_rest():
    """perform.entry (shared by perform() and the bridge / controller nodes): a clip whose pelvis
    moves at frame 0 is entered with that velocity and not held; one at rest is held still."""
    from retarget_ros.perform import entry, synthetic_sway_motion

    robot = RobotModel.load("g1")
    moving = synthetic_sway_motion(robot, duration_s=2.0, amplitude=0.03, ramp_s=0.0)
    at_rest = synthetic_sway_motion(robot, duration_s=2.0, amplitude=0.03, ramp_s=0.5)
    v0, hold_before, _ = entry(moving, robot)
    assert v0 is not None and not hold_before and np.linalg.norm(v0[:2]) > 0.05
    v0, hold_before, hold_after = entry(at_rest, robot)
    assert v0 is None and hold_before and hold_after
    assert entry(moving, robot, moving_start="never")[0] is None


def test_odometry_pelvis_estimate_sees_a_foot_that_landed_off_its_footprint(g1, sway):
    """pelvis_source odometry: a foot re-loaded while the other is down is placed from the other
    foot (encoders + IMU), not at its planned sole position, and then carries the estimate alone;
    the kinematic estimate follows the (moved) plan instead."""
    st = SimRobot(g1, 500).reset(sway.q_full(0))
    true = np.asarray(st.pelvis_position, float)
    est = {}
    for src in ("kinematic", "odometry"):
        ctrl = BalanceController(g1, sway, {"pelvis_source": src}, ALL_ON)
        des = ctrl.desired(0.0)
        both = {"left": 200.0, "right": 200.0}
        e0 = ctrl.estimate_pelvis(st, des, both)
        ctrl.estimate_pelvis(st, des, {"left": 200.0, "right": 0.0})  # right foot lifted
        des.foot_position = dict(des.foot_position, right=des.foot_position["right"] + [0.0, 0.05, 0.0])
        ctrl.estimate_pelvis(st, des, both)  # ... and down again where it was, 50 mm off its new plan
        est[src] = ctrl.estimate_pelvis(st, des, {"left": 0.0, "right": 200.0})  # left lifted
        assert np.allclose(e0[:2], true[:2], atol=0.01)
    assert np.allclose(est["odometry"][:2], true[:2], atol=0.01)
    assert abs(est["kinematic"][1] - true[1] - 0.05) < 0.01


def test_step_adjust_places_the_swing_foot_at_the_capture_error():
    """In a planned single support the swing foot's offset ramps from its lift-off offset to the
    stance foot's offset plus the (lateral, clamped) capture-point error, is held from
    ``freeze_after`` on and kept through its stance; a support change restarts the rate."""
    from retarget_ros.balance.step_adjust import StepAdjust, swing_progress

    support = np.array([DOUBLE] * 5 + [LEFT] * 10 + [DOUBLE] * 5)
    prog = swing_progress(support)
    assert np.all(np.isnan(prog["left"])) and np.isnan(prog["right"][:5]).all()
    assert 0 < prog["right"][5] < prog["right"][14] < 1
    sa = StepAdjust(gain=1.0, max_shift=0.05, lateral_only=True, ramp=0.5, freeze_after=0.8)
    omega, dt = 4.0, 0.01
    seen = []
    for i, code in enumerate(support):
        # the pelvis 30 mm left of (+y) and 20 mm ahead of its plan, at rest relative to it
        sa.update(dt, code, {f: prog[f][i] for f in ("left", "right")}, [0.02, 0.03], [0.0, 0.0], [0.0, 0.0], omega, 0.0)
        seen.append(sa.offset["right"].copy())
    seen = np.array(seen)
    assert np.allclose(seen[:5], 0.0)  # double support: no step to adjust
    assert np.all(np.diff(seen[5:12, 1]) >= -1e-12) and seen[11, 1] > seen[6, 1]  # ramps in
    assert np.allclose(seen[-1], [0.0, 0.03], atol=1e-9)  # lateral only, the capture error's y
    assert np.allclose(seen[-6:], seen[-1])  # held from freeze_after and through the stance
    assert np.allclose(sa.offset["left"], 0.0)  # the stance foot keeps its own
    # clamped to max_shift
    sa2 = StepAdjust(max_shift=0.05, lateral_only=False, ramp=0.01)
    sa2.update(dt, LEFT, {"left": np.nan, "right": 0.5}, [0.3, 0.4], [0.0, 0.0], [0.0, 0.0], omega, 0.0)
    assert np.linalg.norm(sa2.offset["right"]) == pytest.approx(0.05)
    # the support's offset in a double support: blended along the soles by the desired ZMP
    sa2.offset = {"left": np.array([0.0, 0.0]), "right": np.array([0.0, 0.04])}
    mid = sa2.body_offset(np.array([0.5, 0.0]), np.array([0.0, 0.1, 0.0]), np.array([1.0, -0.1, 0.0]))
    assert np.allclose(mid, [0.0, 0.02])


def test_step_adjust_is_an_extension_off_by_default_and_on_in_the_walk_preset():
    from retarget_ros.balance import EXTENSIONS
    from retarget_ros.presets import load_preset

    assert "step_adjust" in EXTENSIONS and default_gains()["enabled"]["step_adjust"] is False
    p = load_preset("walk")
    assert p.balance["enabled"]["step_adjust"] is True and p.balance["pelvis_source"] == "odometry"
