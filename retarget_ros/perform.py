"""Offline performance of a RobotMotion in MuJoCo with the online balance controller (no ROS).

:func:`perform` runs SimRobot + BalanceController tick by tick (the same per-tick calls the ROS
bridge/controller nodes make: ``cmd, dbg = controller.update(t, sim.state()); sim.step(cmd)``)
through the whole clip, with ``settle_before_s`` holding the first frame and ``settle_after_s``
holding the last, and returns a :class:`PerformResult` with the metrics and time series.

A clip that starts in motion (pelvis faster than 0.05 m/s over its first frame:
robot_motion.moving_ends; e.g. FunctionalWalk, the salsa) is entered moving by default
(``moving_start='auto'``, not in the paper): the simulation starts at frame 0 with the motion's
velocity and no settle hold ('never' restores the hold); one
that ends in motion (a trimmed clip) gets no settle hold after its last frame (``moving_end``).

Metrics (over the ticks with at least one foot loaded, clip + settles):

* ``fell``/``fall_time``/``fall_reason`` (SimRobot's fall detection: base height or a non-foot
  body on the floor); the run stops at a fall.
* ``zmp_inside_fraction``/``min_margin``: measured ZMP vs the *measured* support polygon (the
  sole rectangles of the feet in contact, at their simulated poses); margin > 0 inside (m).
* ``zmp_rms``: measured vs desired ZMP (m). ``joint_rms``: measured vs motion joint angles (rad,
  all joints). ``pelvis_rms``: ground-truth vs desired pelvis position (m). ``pelvis_rp_rms``:
  ground-truth vs desired pelvis roll/pitch (rad). ``peak_normal_force``: per foot (N).

Disturbances (``disturbances`` dict or :class:`Disturbances`): a push on the trunk (``push_force``
world N (3,) or a number = lateral +y, ``push_duration`` s, ``push_time`` s in clip time, body =
``push_body`` or the robot's torso frame) and a trunk mass error (``mass_factor``, body
``mass_body`` or the torso frame), applied to the simulation only (the controller keeps the
nominal model).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from .balance import BalanceController
from .balance.metrics import tracking_figures
from .balance.orientation_pi import quat_xyzw_to_rpy
from .footprint import DOUBLE, LEFT, RIGHT
from .robot_motion import RobotMotion, moving_ends
from .sim import SimRobot
from .support_polygon import matrix_to_quat, quat_to_matrix, signed_margin
from .zmp_trajectory import ZmpTrajectory

GRAVITY = 9.81


@dataclass
class Disturbances:
    push_force: np.ndarray | float | None = None
    push_duration: float = 0.1
    push_time: float = 1.0
    push_body: str | None = None
    mass_factor: float = 1.0
    mass_body: str | None = None

    @classmethod
    def of(cls, d) -> "Disturbances":
        if d is None:
            return cls()
        if isinstance(d, cls):
            return d
        return cls(**d)


@dataclass
class PerformResult:
    fell: bool
    fall_time: float | None
    fall_reason: str
    zmp_inside_fraction: float
    min_margin: float
    zmp_rms: float
    joint_rms: float
    pelvis_rms: float
    pelvis_rp_rms: float
    peak_normal_force: dict  # foot -> max measured normal force (N) over the run (landing impacts)
    control_rate_hz: float
    wall_time_s: float
    sim_time_s: float
    series: dict = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def summary(self) -> str:
        f = f"FELL at {self.fall_time:.2f} s ({self.fall_reason})" if self.fell else "no fall"
        return (f"{f}; ZMP inside {100 * self.zmp_inside_fraction:.1f} %, min margin {1000 * self.min_margin:.1f} mm, "
                f"ZMP rms {1000 * self.zmp_rms:.1f} mm, joint rms {self.joint_rms:.4f} rad, pelvis rms "
                f"{1000 * self.pelvis_rms:.1f} mm, pelvis roll/pitch rms {1000 * self.pelvis_rp_rms:.1f} mrad, "
                f"RTF {self.real_time_factor:.1f}")

    def metrics(self) -> dict:
        return {k: getattr(self, k) for k in ("fell", "fall_time", "fall_reason", "zmp_inside_fraction", "min_margin",
                                             "zmp_rms", "joint_rms", "pelvis_rms", "pelvis_rp_rms", "peak_normal_force", "control_rate_hz", "wall_time_s",
                                             "sim_time_s")} | {"real_time_factor": self.real_time_factor}


def perform(motion: RobotMotion, robot, gains: dict | None = None, enabled: dict | None = None,
            control_rate_hz: float = 500.0, disturbances=None, settle_before_s: float = 0.5,
            settle_after_s: float = 0.5, sim: SimRobot | None = None, sim_params: dict | None = None,
            velocity_feedforward: bool = True, moving_start: str = "auto", moving_end: str = "auto") -> PerformResult:
    """Run ``motion`` on ``robot`` in MuJoCo with the balance controller (see module doc).

    ``moving_start`` (not in the paper): 'auto' (default) -- a clip that starts in motion (pelvis
    faster than 0.05 m/s over the first frame, e.g. mid-walk) is entered moving: the simulation starts from
    frame 0 WITH the motion's velocity and no settle hold (holding a moving frame still and then
    releasing it at full speed is an impact that topples the robot); 'never': always hold frame 0
    for ``settle_before_s`` from rest (the old behaviour); 'always': always enter moving.
    ``moving_end`` likewise for the end: 'auto' drops ``settle_after_s`` when the last frame still
    moves (a trimmed clip: holding it is a sudden stop, not part of the clip); 'never' keeps it."""
    dist = Disturbances.of(disturbances)
    if isinstance(robot, str):
        from .robot_model import RobotModel

        robot = RobotModel.load(robot)
    if sim is None:
        sim = SimRobot(robot, control_rate_hz, params=sim_params)
    elif abs(sim.control_rate_hz - control_rate_hz) > 1e-9:
        raise ValueError(f"sim runs at {sim.control_rate_hz} Hz, asked for {control_rate_hz} Hz")
    torso = getattr(robot, "torso_frame", None) or sim.base_body_name
    if dist.mass_factor != 1.0:
        sim.scale_body_mass(dist.mass_body or torso, dist.mass_factor)
    ctrl = BalanceController(robot, motion, gains, enabled)
    dt = 1.0 / control_rate_hz
    v0, hold_before, hold_after = entry(motion, robot, moving_start, moving_end)
    moving = v0 is not None
    if not hold_before:
        settle_before_s = 0.0
    if not hold_after:
        settle_after_s = 0.0
    n_before = int(round(settle_before_s * control_rate_hz))
    n_clip = int(round(motion.duration_s * control_rate_hz))
    n_after = int(round(settle_after_s * control_rate_hz))
    N = n_before + n_clip + n_after
    t_clip = (np.arange(N) - n_before) * dt  # clip time of each tick (negative: settle before)

    st = sim.reset(motion.q_full(0), v0 if moving else None)
    push_tick = None
    if dist.push_force is not None:
        f = dist.push_force
        force = np.array([0.0, float(f), 0.0]) if np.isscalar(f) else np.asarray(f, float)
        push_tick = n_before + int(round(dist.push_time * control_rate_hz))

    nj = len(robot.joint_names)
    zmp_m = np.full((N, 2), np.nan)
    zmp_d = np.full((N, 2), np.nan)
    pel_m = np.full((N, 3), np.nan)
    pel_d = np.full((N, 3), np.nan)
    rp_err = np.full((N, 2), np.nan)
    q_err = np.full((N, nj), np.nan)
    foot_pos = {f: np.full((N, 3), np.nan) for f in ("left", "right")}
    foot_quat = {f: np.full((N, 4), np.nan) for f in ("left", "right")}
    support = np.zeros(N, np.int8)
    offset = np.zeros((N, 2))
    orient_corr = np.zeros((N, 2))
    fz = np.zeros((N, 2))
    fell_at = None
    reason = ""
    wall0 = _time.perf_counter()
    k_done = 0
    for k in range(N):
        if push_tick is not None and k == push_tick:
            sim.apply_push(dist.push_body or torso, force, dist.push_duration)
        cmd, dbg = ctrl.update(t_clip[k], st, dt)
        sim.step(cmd, dbg["joint_velocity_cmd"] if velocity_feedforward else None)
        st = sim.state()
        k_done = k + 1
        zmp_m[k] = st.zmp
        zmp_d[k] = dbg["zmp_desired"]
        pel_m[k] = st.pelvis_position
        pel_d[k] = dbg["pelvis_desired"]
        des = ctrl.desired(t_clip[k])
        rp_err[k] = (quat_xyzw_to_rpy(st.pelvis_quat) - quat_xyzw_to_rpy(des.pelvis_quat))[:2]
        q_err[k] = st.q_joints - des.q_joints
        for i, f in enumerate(("left", "right")):
            w = st.feet[f]
            foot_pos[f][k] = w.point
            foot_quat[f][k] = matrix_to_quat(w.rotation)
            fz[k, i] = w.force[2]
        support[k] = (LEFT if st.contact["left"] else 0) | (RIGHT if st.contact["right"] else 0)
        if "pelvis_zmp" in dbg:
            offset[k] = dbg["pelvis_zmp"]["offset"]
        if "orientation" in dbg:
            orient_corr[k] = dbg["orientation"]["correction"]
        if st.fallen:
            fell_at = float(t_clip[k])
            reason = st.fall_reason
            break
    wall = _time.perf_counter() - wall0
    sl = slice(0, k_done)
    margin = signed_margin(zmp_m[sl], foot_pos["left"][sl], foot_quat["left"][sl], foot_pos["right"][sl],
                           foot_quat["right"][sl], support[sl], robot.foot_length, robot.foot_width)
    fig = tracking_figures(zmp_m[sl], zmp_d[sl], margin, q_err[sl])
    inside, min_margin = fig["zmp_in_support_fraction"], fig["zmp_min_margin_m"]
    zmp_rms, joint_rms = fig["zmp_rms_error_m"], fig["joint_tracking_rms_rad"]
    pelvis_rms = float(np.sqrt(np.nanmean(np.sum((pel_m[sl] - pel_d[sl]) ** 2, axis=1))))
    pelvis_rp_rms = float(np.sqrt(np.nanmean(np.sum(rp_err[sl] ** 2, axis=1))))
    series = {"t": t_clip[sl], "zmp_measured": zmp_m[sl], "zmp_desired": zmp_d[sl], "pelvis_measured": pel_m[sl],
              "pelvis_desired": pel_d[sl], "pelvis_rp_error": rp_err[sl], "margin": margin, "support_measured": support[sl], "pelvis_offset": offset[sl],
              "orientation_correction": orient_corr[sl], "normal_force": fz[sl]}
    return PerformResult(fell=fell_at is not None, fall_time=fell_at, fall_reason=reason, zmp_inside_fraction=inside,
                         min_margin=min_margin, zmp_rms=zmp_rms, joint_rms=joint_rms, pelvis_rms=pelvis_rms, pelvis_rp_rms=pelvis_rp_rms,
                         peak_normal_force={"left": float(np.max(fz[sl, 0])), "right": float(np.max(fz[sl, 1]))},
                         control_rate_hz=control_rate_hz, wall_time_s=wall, sim_time_s=k_done * dt, series=series)


def entry(motion: RobotMotion, robot, moving_start: str = "auto", moving_end: str = "auto"):
    """How a performance of ``motion`` starts and ends (perform's ``moving_start`` /
    ``moving_end``; the bridge and controller nodes use the same): (frame-0 velocity to enter the
    simulation with, or None to start at rest; hold frame 0 still before the clip; hold the last
    frame after it). A clip that starts in motion (a trimmed walk) is entered moving, not held."""
    v0 = _initial_velocity(motion, robot) if motion.frame_count >= 2 else None
    # over one frame: the simulation is entered with exactly that frame-0 velocity
    starts_moving, ends_moving = moving_ends(motion.pelvis_position, motion.rate_hz, window_s=0.0)
    moving = v0 is not None and (moving_start == "always" or (moving_start == "auto" and starts_moving))
    return (v0 if moving else None), not moving, not (moving_end == "auto" and ends_moving)


def _initial_velocity(motion: RobotMotion, robot) -> np.ndarray:
    """Velocity at frame 0 in the simulator's free-joint convention (world linear, body angular,
    joints), by forward differences over the first frame."""
    q0, q1 = motion.q_full(0), motion.q_full(1)
    rate = motion.rate_hz
    v = np.empty(6 + len(q0) - 7)
    v[:3] = (q1[:3] - q0[:3]) * rate
    R0, R1 = quat_to_matrix(q0[3:7]), quat_to_matrix(q1[3:7])
    dR = R0.T @ R1
    ang = np.arccos(np.clip(0.5 * (np.trace(dR) - 1.0), -1.0, 1.0))
    w = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
    v[3:6] = (w * (0.5 * ang / np.sin(ang)) if ang > 1e-9 else 0.5 * w) * rate
    v[6:] = (q1[7:] - q0[7:]) * rate
    return v


def synthetic_sway_motion(robot, duration_s: float = 4.0, rate_hz: float = 100.0, amplitude: float = 0.03,
                          frequency_hz: float = 0.5, axis: int = 1, ramp_s: float = 0.5) -> RobotMotion:
    """A dynamically consistent test clip: double support on the initial feet, the pelvis swaying
    along ``axis`` (1 = lateral) by ``amplitude`` m at ``frequency_hz`` (ramped in/out), legs by
    leg IK, upper body still; ``com`` from the model and ``zmp_desired`` from the cart-table
    relation p = c - z_c / g * c'' of that CoM."""
    from .lower_body import leg_ik
    from .synthetic_clips import fixed_feet_motion, ramped_sine

    T = int(round(duration_s * rate_hz))
    q0 = robot.q_initial()
    s = ramped_sine(np.arange(T) / rate_hz, amplitude, frequency_hz, ramp_s)
    pl, Rl = robot.sole_pose(q0, "left")
    pr, Rr = robot.sole_pose(q0, "right")
    pelvis = np.tile(q0[:3], (T, 1))
    pelvis[:, axis] += s
    Rp = quat_to_matrix(q0[3:7])
    qj = np.tile(q0[7:], (T, 1))
    seeds = {f: q0[7:][robot.leg_joint_ids[f]] for f in ("left", "right")}
    for k in range(T):
        for f, (p, R) in (("left", (pl, Rl)), ("right", (pr, Rr))):
            seeds[f] = leg_ik(robot, (pelvis[k], Rp), (p, R), f, seeds[f])
            qj[k, robot.leg_joint_ids[f]] = seeds[f]
    com = np.array([robot.com(np.concatenate([pelvis[k], q0[3:7], qj[k]])) for k in range(T)])
    dd = np.gradient(np.gradient(com[:, :2], 1 / rate_hz, axis=0), 1 / rate_hz, axis=0)
    zmp = com[:, :2] - com[:, 2:3] / GRAVITY * dd
    return fixed_feet_motion(robot, rate_hz, qj, pelvis, zmp, "multibody", "synthetic-sway", com=com)


def synthetic_step_motion(robot, swing_foot: str = "right", lift: float = 0.03, landing_error: float = 0.0,
                          rate_hz: float = 100.0, shift_s: float = 1.5, swing_s: float = 1.0, hold_s: float = 0.3) -> RobotMotion:
    """A quasi-static test clip with one swing phase: the pelvis shifts the CoM over the stance
    foot (smoothstep, ``shift_s``), the swing foot lifts by ``lift`` (smoothstep, 40 % of
    ``swing_s``) and comes down (smoothstep, 60 %) to ``-landing_error``: with 0 it touches down
    at zero speed; with ``landing_error`` > 0 the floor is met that much earlier than planned and
    while still moving down (a ground-height error at landing), then the pelvis shifts
    back. Support: stance-only while the swing foot is planned above its final height, else
    double. Legs by leg IK; ``com`` from the model; ``zmp_desired`` by the cart-table relation."""
    from .footprint import Footprint
    from .lower_body import leg_ik

    stance = "left" if swing_foot == "right" else "right"
    q0 = robot.q_initial()
    Rp = quat_to_matrix(q0[3:7])
    soles = {f: robot.sole_pose(q0, f) for f in ("left", "right")}
    seeds0 = {f: q0[7:][robot.leg_joint_ids[f]] for f in ("left", "right")}

    def full_q(pelvis, feet, seeds):
        qj = q0[7:].copy()
        for f in ("left", "right"):
            seeds[f] = leg_ik(robot, (pelvis, Rp), feet[f], f, seeds[f])
            qj[robot.leg_joint_ids[f]] = seeds[f]
        return qj

    # pelvis shift that puts the CoM over the stance sole centre (feet down; a few fixed-point steps)
    shift = np.zeros(2)
    for _ in range(5):
        pel = q0[:3].copy()
        pel[:2] += shift
        qj = full_q(pel, soles, dict(seeds0))
        com = robot.com(np.concatenate([pel, q0[3:7], qj]))
        shift[1] += soles[stance][0][1] - com[1]
    n = lambda s: int(round(s * rate_hz))  # noqa: E731
    phases = [hold_s, shift_s, hold_s, swing_s, hold_s + 0.2, shift_s, hold_s]
    T = sum(n(p) for p in phases)
    t = np.arange(T) / rate_hz
    b = np.cumsum([0] + [n(p) / rate_hz for p in phases])

    def smooth(x):
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3 - 2 * x)

    s_shift = smooth((t - b[1]) / shift_s) - smooth((t - b[5]) / shift_s)
    pelvis = np.tile(q0[:3], (T, 1))
    pelvis[:, 1] += s_shift * shift[1]
    sw_z = np.zeros(T)
    u = (t - b[3]) / swing_s
    up = u < 0.4
    sw_z = np.where((u >= 0) & up, lift * smooth(u / 0.4), sw_z)
    down = (u >= 0.4) & (u <= 1.0)
    sw_z = np.where(down, lift - (lift + landing_error) * smooth((u - 0.4) / 0.6), sw_z)
    sw_z = np.where(u > 1.0, -landing_error, sw_z)
    sw_z = np.where(t >= b[5], 0.0 * sw_z - landing_error, sw_z)
    support = np.full(T, DOUBLE, np.int8)
    support[(u >= 0) & (u < 1.0)] = LEFT if stance == "left" else RIGHT
    feet_pos = {f: np.tile(soles[f][0], (T, 1)) for f in ("left", "right")}
    feet_pos[swing_foot][:, 2] += sw_z
    qj = np.empty((T, len(robot.joint_names)))
    seeds = dict(seeds0)
    for k in range(T):
        qj[k] = full_q(pelvis[k], {f: (feet_pos[f][k], soles[f][1]) for f in ("left", "right")}, seeds)
    com = np.array([robot.com(np.concatenate([pelvis[k], q0[3:7], qj[k]])) for k in range(T)])
    dd = np.gradient(np.gradient(com[:, :2], 1 / rate_hz, axis=0), 1 / rate_hz, axis=0)
    zmp = com[:, :2] - com[:, 2:3] / GRAVITY * dd
    quats = {f: matrix_to_quat(soles[f][1]) for f in ("left", "right")}
    return RobotMotion(
        robot=robot.name, rate_hz=rate_hz, joint_names=list(robot.joint_names), q_joints=qj,
        pelvis_position=pelvis, pelvis_quat=np.tile(q0[3:7], (T, 1)),
        left_foot_position=feet_pos["left"], left_foot_quat=np.tile(quats["left"], (T, 1)),
        right_foot_position=feet_pos["right"], right_foot_quat=np.tile(quats["right"], (T, 1)),
        support=support, zmp_desired=ZmpTrajectory(zmp, rate_hz, "multibody"),
        footprints=[Footprint(stance, 0, T - 1, soles[stance][0], 0.0)], com=com, clip="synthetic-step")
