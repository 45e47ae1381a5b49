"""Online balance controller (paper Sec. V): pelvis-ZMP + pelvis orientation PI + foot impedance.

Per control tick :meth:`BalanceController.update` takes the desired frame of the stable
RobotMotion at time ``t`` (linear interpolation of the clip; quaternions nlerp; support code of
the frame at or before t), the measurement (a :class:`retarget_ros.sim.SimState` or anything with
the same attributes: ``q_joints``, ``imu_quat``, ``feet`` {foot: FootWrench or (force, torque)},
``zmp``), and returns the joint position command (``joint_names`` order) and a debug dict.
``debug['joint_velocity_cmd']`` is the motion's joint velocity at t (feed-forward for the PD:
pass it to ``SimRobot.step``; without it a PD with damping kv lags the clip by about kv/kp).

* pelvis-ZMP (Eq. 13) shifts the pelvis xy target, see :mod:`.pelvis_zmp`;
* orientation PI (Eq. 14) replaces the pelvis roll/pitch target, see :mod:`.orientation_pi`;
* foot impedance shifts each foot target up/down (and optionally rolls/pitches it),
  see :mod:`.foot_impedance`;
* extensions, not in the paper, off by default: the swing-sole height guard (:mod:`.swing_guard`)
  and capture-point foot placement (:mod:`.step_adjust`: the swing foot steps where the robot
  falls, and the plan continues from where the feet landed; the walk preset turns both on);
* the corrected pelvis and foot targets become leg joint angles through
  :func:`retarget_ros.lower_body.leg_ik` (warm-started from the last command, few iterations);
  the upper body (and every non-leg joint) comes from the motion.

Measured pelvis position (for e_q): estimated like a real robot would, from the joint encoders
and the IMU: pelvis = planned sole position of each loaded foot - R_imu * (sole position in the
pelvis frame by forward kinematics), averaged with the normal forces as weights (``pelvis_source:
kinematic``); ``ground_truth`` uses ``measurement.pelvis_position`` instead. ``odometry`` (legged
odometry) replaces the planned sole xy of a loaded foot by where it actually landed: at its
touch-down (contact force rising over the threshold) the sole is placed from the other, still
loaded foot through the encoders and the IMU and then held while loaded, so a drift of the feet
from their footprints is seen (the planned positions cannot show it); z stays the planned sole
height (flat floor, no vertical odometry drift); a touch-down with no foot loaded (first tick,
landing from a flight) from the last estimate moved as planned since (the first tick: the planned
position). Measured (FunctionalWalk, walk preset, median over 200/250/333 Hz): the estimate follows
the true pelvis error (G1 within ~15 mm to 1.7 s; the kinematic one had the wrong sign), but the
controllers do not correct the drift, they fall earlier: G1 2.57 -> 2.35 s, Talos 3.21 -> 2.44 s
(the pelvis term pulls the pelvis to its planned world position, away from the drifted feet), hence
opt-in only.
With every controller disabled the command is the motion's own joint angles (open loop).
"""

from __future__ import annotations

import copy
import functools

import numpy as np

from ..config import merged
from ..footprint import FEET, FLIGHT, FOOT_BIT, other_foot, single_support
from ..lower_body import leg_ik
from ..support_polygon import hull_margin, inward_normals, lowest_corner_z, support_polygon
from .foot_impedance import FootImpedance, desired_normal_forces
from .orientation_pi import (
    OrientationPI,
    matrix_to_rpy,
    quat_xyzw_to_rpy,
    rpy_to_matrix,
)
from .pelvis_zmp import PelvisZmpController
from .step_adjust import StepAdjust, swing_progress
from .swing_clearance import SwingClearance
from .swing_guard import SwingGuard

GRAVITY = 9.81
CONTROLLERS = ("pelvis_zmp", "orientation", "foot_impedance")  # the paper's (default on)
EXTENSIONS = ("swing_guard", "step_adjust", "swing_clearance")


def open_loop() -> dict:
    """The switches with every controller and extension off: the plan's joint angles are commanded
    as they are (the extensions' defaults come from the gains file, so they are named too)."""
    return {c: False for c in CONTROLLERS + EXTENSIONS}  # not in the paper (default off)


def _default_gain_path():
    from ..config import config_dir

    return config_dir() / "controllers" / "default.yaml"


@functools.lru_cache(maxsize=1)
def _default_gain_file() -> dict:
    from ..config import load_ros_params

    return load_ros_params(_default_gain_path()).get("balance", {})


def default_gains() -> dict:
    """The gains of config/controllers/default.yaml: their one home (library, nodes and tests)."""
    return copy.deepcopy(_default_gain_file())


def load_gains(path=None, node_name: str | None = None) -> dict:
    """Gains from a ROS param file (``/**: ros__parameters: balance: {...}``) merged over the
    defaults (config/controllers/default.yaml; ``path`` None: those). Also returns ``enabled``."""
    from pathlib import Path

    if path is None or Path(path).resolve() == _default_gain_path().resolve():
        return default_gains()
    from ..config import load_ros_params

    gains = checked_gains(load_ros_params(path, node_name).get("balance", {}), path)
    return merged(default_gains(), gains)


def checked_gains(gains: dict, path) -> dict:
    """``gains`` (a file's ``balance`` section) if every key, nested ones included, is a default
    gain; else a ConfigError naming the file and the unknown keys' dotted paths."""
    from ..config import unknown_keys
    from ..errors import ConfigError

    unknown = unknown_keys(gains, default_gains())
    if unknown:
        raise ConfigError(f"{path}: unknown balance gains {', '.join(unknown)} (see config/controllers/default.yaml)")
    return gains


def _R(q) -> np.ndarray:
    """xyzw (normalised) -> 3x3."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _nlerp(a, b, s):
    if np.dot(a, b) < 0:
        b = -b
    q = (1 - s) * a + s * b
    return q / np.linalg.norm(q)


class DesiredFrame:
    __slots__ = ("q_joints", "v_joints", "pelvis_position", "pelvis_quat", "pelvis_velocity", "foot_position", "foot_quat",
                 "support", "zmp", "frame")


class BalanceController:
    """``BalanceController(robot, motion, gains=None, enabled=None)``.

    ``gains``: dict like default_gains() (partial dicts merge over the defaults; may contain an
    ``enabled`` map too). ``enabled``: {'pelvis_zmp': bool, 'orientation': bool,
    'foot_impedance': bool} (default all True) and the EXTENSIONS' (default False).
    """

    def __init__(self, robot, motion, gains: dict | None = None, enabled: dict | None = None):
        self.robot = robot
        self.motion = motion
        self.gains = merged(default_gains(), gains)
        en = {c: True for c in CONTROLLERS} | {c: False for c in EXTENSIONS}
        en.update(self.gains.get("enabled", {}) or {})
        en.update(enabled or {})
        self.enabled = {c: bool(en[c]) for c in CONTROLLERS + EXTENSIONS}
        if list(motion.joint_names) != list(robot.joint_names):
            # reorder motion columns to the robot's joint order
            idx = [list(motion.joint_names).index(j) for j in robot.joint_names]
            self._qj = np.asarray(motion.q_joints)[:, idx]
        else:
            self._qj = np.asarray(motion.q_joints, float)
        self.rate = float(motion.rate_hz)
        self.T = motion.frame_count
        self._pel = np.asarray(motion.pelvis_position, float)
        self._pel_v = np.gradient(self._pel, 1.0 / self.rate, axis=0) if self.T > 1 else np.zeros_like(self._pel)
        self._qj_v = np.gradient(self._qj, 1.0 / self.rate, axis=0) if self.T > 1 else np.zeros_like(self._qj)
        self._pq = np.asarray(motion.pelvis_quat, float)
        self._fp = {"left": np.asarray(motion.left_foot_position, float), "right": np.asarray(motion.right_foot_position, float)}
        self._fq = {"left": np.asarray(motion.left_foot_quat, float), "right": np.asarray(motion.right_foot_quat, float)}
        self._zmp = np.asarray(motion.zmp_desired.xy, float)
        self._sup = np.asarray(motion.support)
        self.leg_idx = {f: np.asarray(robot.leg_joint_ids[f], int) for f in FEET}
        self.chains = {f: robot.leg_chain(f) for f in FEET}
        self.weight = float(robot.mass) * GRAVITY
        g = self.gains
        self.pelvis_zmp = PelvisZmpController(**g["pelvis_zmp"])
        com = getattr(motion, "com", None)
        com_height = float(np.mean(com[:, 2])) if com is not None and len(com) == self.T else float(np.mean(self._pel[:, 2]))
        self.omega = float(np.sqrt(GRAVITY / max(com_height, 0.1)))  # LIPM, for the capture point
        self.pelvis_zmp.omega = self.omega
        self.orientation = OrientationPI(**g["orientation"])
        self.foot_impedance = FootImpedance(**g["foot_impedance"])
        self.swing_guard = SwingGuard(**g["swing_guard"])
        self.step_adjust = StepAdjust(**g["step_adjust"])
        self.swing_clearance = SwingClearance(**g["swing_clearance"], ground_z=float(getattr(motion.zmp_desired, "ground_z", 0.0)))
        self._swing_progress = swing_progress(self._sup)
        self.ik_iterations = int(g["ik_iterations"])
        self.pelvis_source = str(g["pelvis_source"])
        self.contact_threshold = max(float(g["contact_threshold_N"]), 0.02 * self.weight)
        self.landing_window = float(g["foot_impedance"].get("landing_window_s", 0.3))
        self.edge_margin = float(g["pelvis_zmp"].get("edge_margin", 0.0))
        self.edge_action = str(g["pelvis_zmp"].get("edge_action", "freeze"))  # freeze | zmp_off
        self.reset()

    def reset(self) -> None:
        self.pelvis_zmp.reset()
        self.orientation.reset()
        self.foot_impedance.reset()
        self.swing_guard.reset()
        self.step_adjust.reset()
        self.swing_clearance.reset()
        self._t_last: float | None = None
        self._q_leg = {f: self._qj[0, self.leg_idx[f]].copy() for f in FEET}
        self._hulls: dict = {}
        self._down_since = {f: None for f in FEET}
        self._t_first: float | None = None  # feet down at the first tick are not 'landing'
        self._odo_anchor = {f: None for f in FEET}  # legged odometry: world sole xy of a loaded foot
        self._odo_last = None  # (last pelvis estimate, planned pelvis then)

    # ------------------------------------------------------------------ desired frame

    def desired(self, t: float) -> DesiredFrame:
        """The motion's frame at time t (s from the clip start), clamped to the clip."""
        x = float(np.clip(t * self.rate, 0.0, self.T - 1))
        i = int(np.floor(x))
        j = min(i + 1, self.T - 1)
        s = x - i
        d = DesiredFrame()
        d.frame = i
        d.q_joints = (1 - s) * self._qj[i] + s * self._qj[j]
        inside = 0.0 <= t * self.rate <= self.T - 1
        d.v_joints = ((1 - s) * self._qj_v[i] + s * self._qj_v[j]) if inside else np.zeros_like(d.q_joints)
        d.pelvis_position = (1 - s) * self._pel[i] + s * self._pel[j]
        d.pelvis_velocity = (1 - s) * self._pel_v[i] + s * self._pel_v[j]
        d.pelvis_quat = _nlerp(self._pq[i], self._pq[j], s)
        d.foot_position = {f: (1 - s) * self._fp[f][i] + s * self._fp[f][j] for f in FEET}
        d.foot_quat = {f: _nlerp(self._fq[f][i], self._fq[f][j], s) for f in FEET}
        d.zmp = (1 - s) * self._zmp[i] + s * self._zmp[j]
        d.support = int(self._sup[i])
        return d

    # ------------------------------------------------------------------ measurement helpers

    @staticmethod
    def _foot_force_torque(meas, foot):
        w = meas.feet[foot]
        if hasattr(w, "force"):
            return np.asarray(w.force, float), np.asarray(w.torque_sole if hasattr(w, "torque_sole") else w.torque, float)
        return np.asarray(w[0], float), np.asarray(w[1], float)

    def measured_soles(self, meas) -> dict:
        """foot -> (position, rotation) of the sole relative to the pelvis in world-aligned axes,
        from the IMU orientation and the leg joint encoders (what a real robot measures)."""
        qi = np.asarray(meas.imu_quat, float)
        R = _R(qi / np.sqrt(qi @ qi))
        qj = np.asarray(meas.q_joints, float)
        out = {}
        for f in FEET:
            ch = self.chains[f]
            ch.fk(qj[self.leg_idx[f]])
            p, Rs = ch.pose("sole")
            out[f] = (R @ p, R @ Rs)
        return out

    def estimate_pelvis(self, meas, des: DesiredFrame, forces: dict, soles: dict | None = None) -> np.ndarray:
        """Pelvis position from the loaded feet (planned sole positions, or with ``pelvis_source:
        odometry`` where they landed), joints and IMU (``soles``: measured_soles(meas), if
        computed already this tick)."""
        if self.pelvis_source == "ground_truth" and getattr(meas, "pelvis_position", None) is not None:
            return np.asarray(meas.pelvis_position, float)
        loaded = {f: forces[f] > self.contact_threshold for f in FEET}
        p_sole = {f: pose[0] for f, pose in (soles or self.measured_soles(meas)).items()}
        foot = {f: des.foot_position[f] for f in FEET}
        if self.pelvis_source == "odometry":
            anchor = self._odo_anchor
            for f in FEET:
                if not loaded[f]:
                    anchor[f] = None
            for f in FEET:
                o = other_foot(f)
                if loaded[f] and anchor[f] is None:
                    if anchor[o] is not None:
                        anchor[f] = anchor[o] + (p_sole[f] - p_sole[o])[:2]
                    elif self._odo_last is not None:
                        # landing after a (brief) flight: from the last estimate moved as planned since
                        est, pd = self._odo_last
                        anchor[f] = (est + des.pelvis_position - pd + p_sole[f])[:2]
                    else:
                        anchor[f] = des.foot_position[f][:2].copy()
            foot = {f: np.r_[anchor[f], des.foot_position[f][2]] if anchor[f] is not None else foot[f] for f in FEET}
        acc = np.zeros(3)
        wsum = 0.0
        for f in FEET:
            w = forces[f]
            if not loaded[f]:
                continue
            acc += w * (foot[f] - p_sole[f])
            wsum += w
        if wsum <= 0.0:
            return des.pelvis_position.copy()  # flight: no estimate, no feedback
        if self.pelvis_source == "odometry":
            self._odo_last = (acc / wsum, des.pelvis_position.copy())
        return acc / wsum

    def zmp_margin(self, frame: int, p) -> float:
        """Inside: distance (m) of ``p`` to the nearest edge of the planned support polygon of
        ``frame``; outside: negative (a lower bound of minus the distance). Hulls are cached by
        support code and (rounded) foot poses."""
        key = (int(self._sup[frame]),) + tuple(np.round(np.concatenate(
            [self._fp["left"][frame], self._fq["left"][frame], self._fp["right"][frame], self._fq["right"][frame]]), 4))
        hull = self._hulls.get(key)
        if hull is None:
            V = support_polygon(self._fp["left"][frame], self._fq["left"][frame], self._fp["right"][frame],
                                self._fq["right"][frame], int(self._sup[frame]), self.robot.foot_length, self.robot.foot_width)
            hull = (V, inward_normals(V) if len(V) >= 3 else None)
            if len(self._hulls) > 4096:
                self._hulls.clear()
            self._hulls[key] = hull
        V, n = hull
        if n is None:
            return -np.inf
        return float(hull_margin(np.asarray(p, float)[:2], V, n))

    def _swing_guard(self, dt: float, soles: dict, des: DesiredFrame, forces: dict, foot_pos: dict, foot_R: dict) -> dict:
        """Swing-sole raise (see :mod:`.swing_guard`): in a planned single support with the stance
        foot loaded, the swing sole's lowest corner measured (IMU + encoders, the stance sole's
        lowest corner on the floor) against the planned one (the commanded target before the guard)."""
        feet = single_support(des.support)
        if feet is None or forces[feet[0]] <= self.contact_threshold:
            return self.swing_guard.update(dt, None)
        stance, swing = feet
        L, W = self.robot.foot_length, self.robot.foot_width
        low = {f: float(lowest_corner_z(*soles[f], L, W)) for f in (stance, swing)}
        h_plan = float(lowest_corner_z(foot_pos[swing], foot_R[swing], L, W))
        return self.swing_guard.update(dt, swing, h_plan, low[swing] - low[stance])

    def _planned_cop_torque(self, foot: str, des: DesiredFrame, force: float, sole_pos, sole_R) -> np.ndarray:
        """(roll, pitch) torque about the sole centre, sole axes, of the planned centre of pressure
        of ``foot`` carrying ``force``: the desired ZMP in single support on this foot (clipped to
        the sole), the sole centre otherwise (same sign as the measured ``torque_sole``)."""
        if force <= 0.0 or des.support != FOOT_BIT[foot] or not np.all(np.isfinite(des.zmp)):
            return np.zeros(2)
        d = np.asarray(sole_R, float).T @ np.array([des.zmp[0] - sole_pos[0], des.zmp[1] - sole_pos[1], 0.0])
        cx = float(np.clip(d[0], -0.5 * self.robot.foot_length, 0.5 * self.robot.foot_length))
        cy = float(np.clip(d[1], -0.5 * self.robot.foot_width, 0.5 * self.robot.foot_width))
        return np.array([cy * force, -cx * force])  # FootWrench.cop: (cx, cy) = (-tau_y, tau_x) / f_z

    # ------------------------------------------------------------------ tick

    def update(self, t: float, meas, dt: float | None = None):
        """One control tick at time ``t`` (s): returns (joint_position_cmd, debug)."""
        if dt is None:
            dt = (t - self._t_last) if self._t_last is not None and t > self._t_last else 1.0 / 500.0
        self._t_last = t
        if self._t_first is None:
            self._t_first = t
        des = self.desired(t)
        if self.enabled["step_adjust"]:
            # the plan continued from where the feet are (see .step_adjust)
            ob = self.step_adjust.body_offset(des.zmp, des.foot_position["left"], des.foot_position["right"])
            for f in FEET:
                des.foot_position[f][:2] += self.step_adjust.offset[f]
            des.pelvis_position[:2] += ob
            des.zmp = des.zmp + ob
        q_cmd = des.q_joints.copy()
        forces = {}
        torques = {}
        for f in FEET:
            F, tau = self._foot_force_torque(meas, f)
            forces[f] = float(F[2])
            torques[f] = tau
        zmp_meas = np.asarray(meas.zmp, float) if getattr(meas, "zmp", None) is not None else np.full(2, np.nan)
        dbg = {"t": t, "frame": des.frame, "support": des.support, "zmp_desired": des.zmp.copy(), "zmp_measured": zmp_meas.copy()}

        any_on = any(self.enabled.values())
        soles = self.measured_soles(meas) if any_on else None  # once per tick: pelvis estimate, swing guard
        pelvis_meas = self.estimate_pelvis(meas, des, forces, soles) if any_on else des.pelvis_position
        dbg["pelvis_desired"] = des.pelvis_position.copy()
        dbg["pelvis_measured"] = np.asarray(pelvis_meas, float).copy()
        dbg["pelvis_error"] = des.pelvis_position - pelvis_meas
        R_des = _R(des.pelvis_quat)
        rpy_d = matrix_to_rpy(R_des)
        if self.enabled["step_adjust"] and des.support != FLIGHT:
            self.step_adjust.update(dt, des.support, {f: self._swing_progress[f][des.frame] for f in FEET},
                                    pelvis_meas[:2], des.pelvis_position[:2], des.pelvis_velocity[:2],
                                    self.omega, float(rpy_d[2]))
            dbg["step_adjust"] = dict(self.step_adjust.last)

        pel_cmd = des.pelvis_position.copy()
        if self.enabled["pelvis_zmp"] and des.support != FLIGHT:
            # near the support boundary the measured ZMP saturates (the robot starts to tip or rock
            # from foot to foot), the linear ZMP model fails and integrating would pump the rocking:
            # the offset is held (edge_action 'freeze') or the ZMP term alone is dropped ('zmp_off')
            zm = zmp_meas
            if self.edge_margin > 0 and np.all(np.isfinite(zmp_meas)):
                marg = self.zmp_margin(des.frame, zmp_meas)
                dbg["zmp_margin"] = marg
                if marg < self.edge_margin:
                    zm = None
                    self.pelvis_zmp.zmp_filtered = None  # restart the filters when back inside
            if zm is None and self.edge_action == "freeze":
                pel_cmd[:2] = des.pelvis_position[:2] + self.pelvis_zmp.offset  # hold the offset while tipping
                dbg["pelvis_zmp"] = dict(self.pelvis_zmp.last, offset=self.pelvis_zmp.offset.copy(), gated=True)
            else:
                pel_cmd[:2] = self.pelvis_zmp.update(dt, des.zmp, np.full(2, np.nan) if zm is None else zm,
                                                     des.pelvis_position[:2], pelvis_meas[:2], des.pelvis_velocity[:2])
                dbg["pelvis_zmp"] = dict(self.pelvis_zmp.last, gated=zm is None)
        elif self.enabled["pelvis_zmp"]:
            pel_cmd[:2] += self.pelvis_zmp.offset
        R_cmd = R_des
        if self.enabled["orientation"]:
            rpy_m = quat_xyzw_to_rpy(meas.imu_quat)
            rp_ref = self.orientation.update(dt, rpy_d[:2], rpy_m[:2])
            R_cmd = rpy_to_matrix([rp_ref[0], rp_ref[1], rpy_d[2]])
            dbg["orientation"] = dict(self.orientation.last, measured=rpy_m[:2].copy(), desired=rpy_d[:2].copy())
        foot_pos = {f: des.foot_position[f].copy() for f in FEET}
        foot_R = {f: _R(des.foot_quat[f]) for f in FEET}
        if self.enabled["swing_clearance"]:
            raised = {f: self.swing_clearance.update(dt, f, not des.support & FOOT_BIT[f], foot_pos[f], foot_R[f],
                                                     self._swing_progress[f][des.frame], self.robot.foot_length,
                                                     self.robot.foot_width) for f in FEET}
            for f in FEET:
                foot_pos[f][2] += raised[f]
            dbg["swing_clearance"] = raised
        if self.enabled["foot_impedance"]:
            fd = desired_normal_forces(self.weight, des.support, des.zmp, foot_pos["left"], foot_pos["right"])
            # landing control only: the force error drives a foot while it is planned in swing and
            # for landing_window_s after its planned touch-down; then the offset is held through
            # the stance (in stance, force-difference feedback tilts the body the wrong way)
            active = {}
            f_in = {}
            swinging = {}
            for i, f in enumerate(FEET):
                planned_down = bool(des.support & FOOT_BIT[f])
                swinging[f] = not planned_down
                if planned_down and self._down_since[f] is None:
                    self._down_since[f] = t
                elif not planned_down:
                    self._down_since[f] = None
                landing = planned_down and t - self._down_since[f] <= self.landing_window and self._down_since[f] > self._t_first
                active[f] = (not planned_down) or landing
                f_in[f] = forces[f] if active[f] else fd[f]
            tau_des = None
            if self.foot_impedance.stance_rotational:
                tau_des = {f: self._planned_cop_torque(f, des, fd[f], foot_pos[f], foot_R[f]) for f in FEET}
            off = self.foot_impedance.update(dt, f_in, fd, torques, hold={f: not active[f] for f in FEET},
                                             torque_desired=tau_des, swinging=swinging)
            for f in FEET:
                dz, dr, dp = off[f]
                foot_pos[f][2] += dz
                if dr or dp:
                    foot_R[f] = foot_R[f] @ rpy_to_matrix([dr, dp, 0.0])
            dbg["foot_impedance"] = {"offsets": off, "force_desired": fd, "force_measured": dict(forces), "active": active}

        if self.enabled["swing_guard"]:
            raised = self._swing_guard(dt, soles, des, forces, foot_pos, foot_R)
            for f in FEET:
                foot_pos[f][2] += raised[f]
            dbg["swing_guard"] = dict(self.swing_guard.last)

        if any_on:
            P = (pel_cmd, R_cmd)
            for f in FEET:
                self._q_leg[f] = leg_ik(self.robot, P, (foot_pos[f], foot_R[f]), f, self._q_leg[f],
                                        max_iter=self.ik_iterations)
                q_cmd[self.leg_idx[f]] = self._q_leg[f]
        dbg["pelvis_command"] = pel_cmd
        dbg["joint_velocity_cmd"] = des.v_joints
        return q_cmd, dbg
