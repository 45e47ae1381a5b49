"""MuJoCo model of a :class:`~retarget_ros.robot_model.RobotModel`, stepped at a control rate.

Built from the same URDF and YAML as the RobotModel, through ``mujoco.MjSpec``:

* the URDF (``package://example-robot-data/robots/...`` mesh paths made absolute), static links
  kept as bodies (``fusestatic`` off) so that frames keep their URDF names;
* a free joint on the URDF root link (the pelvis / base), a floor plane at z = 0;
* one **position actuator** (implicit PD: ``kp``, ``kv``) per actuated joint, force-limited by the
  URDF effort; a velocity command enters as a ctrl offset (``ctrl = q_cmd + kv/kp * v_cmd`` gives
  ``tau = kp (q_cmd - q) + kv (v_cmd - qdot)``), a feed-forward torque through ``qfrc_applied``;
* per foot a massless **sole body** welded to the foot frame body (``feet.<side>.frame``) at the sole
  centre (``sole_offset``), carrying the foot's only collision geom: a box ``foot_length x
  foot_width`` whose bottom face is the sole plane (the simulated support polygon is exactly the
  model's sole rectangle). The foot's URDF collision geoms are switched off;
* a site ``imu`` at the base-body origin with ``framequat``, ``gyro`` and ``accelerometer``;
* per foot a site ``<side>_sole`` (sole centre, foot axes) with ``force`` and ``torque`` sensors.

Robot geoms collide with the floor only (no self-collision). Defaults (``SIM_DEFAULTS``, override
per robot in a ``sim:`` map of the robot YAML or with ``params``): a stiff position-controlled
humanoid (kp = 30 x URDF effort Nm/rad, kv = 0.05 kp, armature 0.01) and stiff foot contacts
(solref 4 ms: MuJoCo's default 20 ms lets a 5 cm wide G1 sole roll under load and the robot
tips in single support); physics step <= 2 ms (500 Hz: 1 substep, 200 Hz: 3 substeps). With the
sim param ``consistent_measurements`` (off by default) every measurement is taken at the instant
of the joint state (each control period ends with ``mj_forward``); off, the sensors, site/body
poses and contacts are one physics step older than ``qpos``/``qvel`` (see ``SIM_DEFAULTS``).

Sensor conventions (what :meth:`SimRobot.state` returns)
-------------------------------------------------------
* joints: positions/velocities in ``RobotModel.joint_names`` order (rad, rad/s).
* IMU (site at the base origin, base axes): ``imu_quat`` world orientation as **xyzw**;
  ``imu_gyro`` angular velocity in the **IMU (base) frame**, rad/s; ``imu_acc`` specific force in
  the IMU frame, m/s^2 (standing still it reads about +9.81 on the base z axis).
* foot wrench: the **ground reaction wrench acting on the foot** (force the floor exerts on the
  foot, standing: +z), **world axes**, torque **about the sole centre** (the ``<side>_sole`` site,
  on the sole plane). Derived from MuJoCo's force/torque sensors on the sole site: those give
  the wrench the parent (the foot) exerts on the sole body, in the site frame; the sole body is
  massless and touches only the floor, so the ground reaction is that wrench rotated to world.
  (``SimRobot.contact_wrenches()`` gives the same from ``mj_contactForce`` as a cross-check.)
  ``FootWrench.force_sole/torque_sole`` hold the same wrench in sole axes (what a real ankle F/T
  sensor would report, sign: acting on the foot).
* ``zmp``: measured ZMP on the floor (world xy) from both foot wrenches
  (:func:`zmp_from_foot_wrenches`); NaN when the total normal force is below the threshold.
* ``pelvis_position``/``pelvis_quat`` (xyzw): ground truth of the base body.
* ``contact``: per foot, normal force above ``contact_threshold_N``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ..config import merged
from ..support_polygon import matrix_to_quat, signed_margin

GRAVITY = 9.81
FEET = ("left", "right")

# Defaults of the ``sim:`` section (robot YAML ``robot.sim`` or the ``params`` argument).
SIM_DEFAULTS: dict = {
    "max_physics_dt": 0.002,  # s; substeps per control period = ceil(period / max_physics_dt)
    "kp_per_effort": 30.0,  # position gain kp = kp_per_effort * URDF effort (Nm/rad per Nm)
    "kp_min": 20.0,
    "kd_ratio": 0.05,  # kv = kd_ratio * kp (s)
    "kp": {},  # per-joint overrides {joint: kp}
    "kd": {},
    "armature": 0.01,  # kg m^2 on every actuated joint (motor reflected inertia, also helps stability)
    "joint_damping": 0.0,
    "friction": 1.0,  # sliding friction of the feet and floor
    # foot-floor contact: stiff (MuJoCo's default solref 0.02 s sinks a G1 foot 1 mm per 160 N, a
    # roll stiffness of ~100 Nm/rad on a 5 cm wide sole: less than m g h, it tips in single support)
    "contact_solref": [0.004, 1.0],  # time constant >= 2 physics steps
    "contact_solimp": [0.95, 0.99, 0.001, 0.5, 2.0],
    "sole_thickness": 0.01,  # m, the foot box height (above the sole plane)
    "contact_threshold_N": 5.0,  # a foot is in contact above max(this, 2 % of the weight)
    "fall_height_fraction": 0.6,  # fall when the base is below this fraction of its reset height
    "integrator": "implicitfast",
    # every measurement at the instant of qpos/qvel: mj_step leaves the sensors (foot F/T, IMU),
    # site/body poses and contacts at the last substep's forward pass, i.e. BEFORE its
    # integration (one physics step older than qpos); on, each step ends with mj_forward (the
    # same trajectory for the same commands, one more forward pass per control period). Off by
    # default: the gains were tuned on the stale readings. On, controllers on (G1 unless noted):
    # demo clip measured ZMP inside 99.8 -> 100.0 % (Talos 99.6 -> 99.7 %); the synthetic sway
    # (500 Hz) ZMP RMS 6.6 -> 8.2 mm, pelvis RMS 1.2 -> 2.5 mm; demo clip + 20 N push left at 2 s
    # survived at 200 Hz -> falls (225/250 Hz: falls -> falls/survives); FunctionalWalk with the
    # walk preset worse unless re-tuned for it (the re-tuned set and its command: config/presets/walk.yaml).
    "consistent_measurements": False,
    "offscreen_size": [640, 480],
}


def quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.array([q[1], q[2], q[3], q[0]])


def quat_xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    return np.array([q[3], q[0], q[1], q[2]])


def _quat_to_R_wxyz(q: np.ndarray) -> np.ndarray:
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, float))
    return R.reshape(3, 3)


@dataclass
class FootWrench:
    """Ground reaction wrench on one foot. ``force``/``torque`` world axes, torque about ``point``
    (the sole centre, world); ``*_sole`` the same in the sole frame (x toe, z up)."""

    force: np.ndarray
    torque: np.ndarray
    point: np.ndarray
    rotation: np.ndarray  # sole frame -> world (3x3)
    force_sole: np.ndarray
    torque_sole: np.ndarray

    @property
    def normal_force(self) -> float:
        return float(self.force[2])

    def cop(self) -> np.ndarray:
        """Centre of pressure of this foot on its sole plane (world xyz); NaN if unloaded."""
        fz = self.force_sole[2]
        if fz <= 1e-6:
            return np.full(3, np.nan)
        local = np.array([-self.torque_sole[1] / fz, self.torque_sole[0] / fz, 0.0])
        return self.point + self.rotation @ local


@dataclass
class SimState:
    time: float
    q_joints: np.ndarray
    v_joints: np.ndarray
    imu_quat: np.ndarray  # xyzw, world
    imu_gyro: np.ndarray  # rad/s, IMU frame
    imu_acc: np.ndarray  # m/s^2, IMU frame (specific force)
    feet: dict  # foot -> FootWrench
    contact: dict  # foot -> bool
    zmp: np.ndarray  # (2,) world xy, NaN if no load
    total_normal_force: float
    pelvis_position: np.ndarray  # ground truth
    pelvis_quat: np.ndarray  # xyzw
    pelvis_linear_velocity: np.ndarray  # world
    fallen: bool
    fall_reason: str


def zmp_from_foot_wrenches(wrenches, ground_z: float = 0.0, min_force: float = 1.0):
    """Net ZMP on the plane z = ``ground_z`` from foot wrenches.

    ``wrenches``: iterable of (force (3,), torque (3,) about ``point``, point (3,)) in world axes,
    each the reaction the ground exerts on a foot (FootWrench objects are accepted too).
    Returns ((2,) xy, total normal force); xy is NaN when the total normal force < ``min_force``.

    Moment about the world origin tau_o = sum(tau_i + s_i x f_i); the ZMP p = (px, py, h) is where
    the horizontal moment vanishes: px = (h Fx - tau_oy) / Fz, py = (tau_ox + h Fy) / Fz.
    """
    F = np.zeros(3)
    tau = np.zeros(3)
    for w in wrenches:
        if isinstance(w, FootWrench):
            f, t, s = w.force, w.torque, w.point
        else:
            f, t, s = (np.asarray(x, float) for x in w)
        F += f
        tau[0] += t[0] + s[1] * f[2] - s[2] * f[1]
        tau[1] += t[1] + s[2] * f[0] - s[0] * f[2]
        tau[2] += t[2] + s[0] * f[1] - s[1] * f[0]
    fz = F[2]
    if fz < min_force:
        return np.full(2, np.nan), float(fz)
    h = ground_z
    return np.array([(h * F[0] - tau[1]) / fz, (tau[0] + h * F[1]) / fz]), float(fz)


def _robots_dir_of(urdf: Path) -> Path | None:
    for p in urdf.parents:
        if p.name == "robots" and p.parent.name == "example-robot-data":
            return p
    return None


class SimRobot:
    """MuJoCo simulation of ``robot`` (a RobotModel, or a name/path for ``RobotModel.load``).

    ``control_rate_hz``: rate of :meth:`step` (each call advances 1/control_rate_hz s in
    ``n_substeps`` physics steps). ``params``: overrides of the ``sim`` section (see
    ``SIM_DEFAULTS``; also read from ``robot.config['sim']`` if the robot YAML has one).
    """

    def __init__(self, robot, control_rate_hz: float = 500.0, params: dict | None = None):
        if isinstance(robot, (str, Path)):
            from ..robot_model import RobotModel

            robot = RobotModel.load(robot)
        self.robot = robot
        cfg = getattr(robot, "config", {}) or {}
        self.params = merged(merged(SIM_DEFAULTS, cfg.get("sim", {}) or {}), params or {})
        self.control_rate_hz = float(control_rate_hz)
        self.control_dt = 1.0 / self.control_rate_hz
        self.n_substeps = max(1, int(math.ceil(self.control_dt / float(self.params["max_physics_dt"]) - 1e-9)))
        self.physics_dt = self.control_dt / self.n_substeps
        self._consistent = bool(self.params["consistent_measurements"])
        self.joint_names = list(robot.joint_names)
        self.nj = len(self.joint_names)
        self.spec = self._build_spec()
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        self._index_model()
        self._push_body = -1
        self._push_steps_left = 0
        self._renderers: dict = {}
        self._base_height0 = None
        self._fall_reason = ""
        self.reset(robot.q_initial())

    # ------------------------------------------------------------------ model building

    def _build_spec(self) -> mujoco.MjSpec:
        r = self.robot
        p = self.params
        urdf = Path(r.urdf_path)
        text = urdf.read_text()
        rd = _robots_dir_of(urdf)
        if rd is not None:
            text = text.replace("package://example-robot-data/robots/", str(rd) + "/")
        text = text.replace("package://", str(urdf.parent) + "/")  # other package URIs: best effort
        spec = mujoco.MjSpec.from_string(text)
        spec.meshdir = str(urdf.parent)
        spec.compiler.fusestatic = False
        spec.option.timestep = self.physics_dt
        spec.option.integrator = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
                                  "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                                  "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                                  "rk4": mujoco.mjtIntegrator.mjINT_RK4}[str(p["integrator"])]
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.visual.global_.offwidth = int(p["offscreen_size"][0])
        spec.visual.global_.offheight = int(p["offscreen_size"][1])

        # base (URDF root link) gets the free joint
        root = spec.worldbody.first_body()
        self.base_body_name = root.name
        root.add_freejoint(name="floating_base")

        # no self-collision: robot geoms contype 2 / conaffinity 1, floor 1/1
        for g in spec.geoms:
            if g.contype or g.conaffinity:
                g.contype, g.conaffinity = 2, 1

        spec.add_texture(name="sim_floor_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                         rgb1=[0.25, 0.3, 0.35], rgb2=[0.35, 0.4, 0.45], width=256, height=256)
        mat = spec.add_material(name="sim_floor_mat", texrepeat=[4, 4], texuniform=True, reflectance=0.05)
        roles = list(mat.textures)
        roles[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "sim_floor_tex"
        mat.textures = roles
        floor = spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], material="sim_floor_mat",
                                        contype=1, conaffinity=1, friction=[float(p["friction"]), 0.005, 0.0001])
        floor.solref = list(map(float, p["contact_solref"]))
        floor.solimp = list(map(float, p["contact_solimp"]))
        spec.worldbody.add_light(name="sun", pos=[0, 0, 4], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.7, 0.7, 0.7])

        # actuated joints: armature, damping, position actuators
        effort = np.asarray(getattr(r, "effort_max", np.full(self.nj, 100.0)), float)
        self.kp = np.zeros(self.nj)
        self.kv = np.zeros(self.nj)
        jspec = {j.name: j for j in spec.joints}
        for i, name in enumerate(self.joint_names):
            if name not in jspec:
                raise ValueError(f"{urdf}: joint '{name}' not in the MuJoCo model")
            j = jspec[name]
            j.armature = float(p["armature"])
            j.damping = [float(p["joint_damping"])] * 3 if np.ndim(j.damping) else float(p["joint_damping"])
            e = float(effort[i]) if effort[i] > 0 else 100.0
            kp = float(p["kp"].get(name, max(float(p["kp_min"]), float(p["kp_per_effort"]) * e)))
            kv = float(p["kd"].get(name, float(p["kd_ratio"]) * kp))
            self.kp[i], self.kv[i] = kp, kv
            a = spec.add_actuator(name=f"{name}_pd", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_position(kp=kp, kv=kv)
            a.forcelimited = True
            a.forcerange = [-e, e]
        # hinge/slide joints the RobotModel does not actuate (e.g. mimic fingers): held by a PD at 0
        self._extra_joints = [j.name for j in spec.joints if j.name not in self.joint_names and j.name != "floating_base"]
        for name in self._extra_joints:
            a = spec.add_actuator(name=f"{name}_hold", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_position(kp=20.0, kv=1.0)

        # IMU site on the base
        root.add_site(name="imu", pos=[0, 0, 0], size=[0.01, 0.01, 0.01])
        spec.add_sensor(name="imu_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")
        spec.add_sensor(name="imu_gyro", type=mujoco.mjtSensor.mjSENS_GYRO, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")
        spec.add_sensor(name="imu_acc", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")

        # feet: sole body (massless) + box collision + F/T sensors
        self.foot_body_names = {}
        L, W = float(r.foot_length), float(r.foot_width)
        th = float(p["sole_thickness"])
        bodies = {b.name: b for b in spec.bodies}
        for foot in FEET:
            fname = r.foot_frames[foot]
            if fname not in bodies:
                raise ValueError(f"foot frame '{fname}' of {foot} is not a URDF link (MuJoCo body)")
            fb = bodies[fname]
            self.foot_body_names[foot] = fname
            # the rigid foot = this body and its joint-less ancestors up to the ankle's child body:
            # their URDF collision geoms are replaced by the sole box
            b = fb
            while True:
                for g in b.geoms:
                    g.contype, g.conaffinity = 0, 0
                if len(b.joints) or b.parent is None or b.parent.name == "world":
                    break
                b = b.parent
            sole = fb.add_body(name=f"{foot}_sole_body", pos=list(map(float, r.sole_offsets[foot])))
            sole.explicitinertial = True
            sole.mass = 1e-6
            sole.inertia = [1e-9, 1e-9, 1e-9]
            sg = sole.add_geom(name=f"{foot}_sole_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[L / 2, W / 2, th / 2],
                               pos=[0, 0, th / 2], contype=2, conaffinity=1, condim=3,
                               friction=[float(p["friction"]), 0.005, 0.0001], rgba=[0.8, 0.3, 0.2, 1], group=2)
            sg.solref = list(map(float, p["contact_solref"]))
            sg.solimp = list(map(float, p["contact_solimp"]))
            sole.add_site(name=f"{foot}_sole", pos=[0, 0, 0], size=[0.01, 0.01, 0.01])
            spec.add_sensor(name=f"{foot}_force", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{foot}_sole")
            spec.add_sensor(name=f"{foot}_torque", type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{foot}_sole")
        return spec

    def _index_model(self) -> None:
        m = self.model
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jid])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jid])
        self._act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{n}_pd") for n in self.joint_names])
        self._extra_act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{n}_hold") for n in self._extra_joints], dtype=int)
        self._effort = np.array([m.actuator_forcerange[a, 1] for a in self._act])
        self._kv_over_kp = self.kv / self.kp
        self.base_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.base_body_name)
        self._free_q = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "floating_base")]
        self._free_v = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "floating_base")]

        def sens(name):
            s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
            return slice(m.sensor_adr[s], m.sensor_adr[s] + m.sensor_dim[s])

        self._s_quat, self._s_gyro, self._s_acc = sens("imu_quat"), sens("imu_gyro"), sens("imu_acc")
        self._s_force = {f: sens(f"{f}_force") for f in FEET}
        self._s_torque = {f: sens(f"{f}_torque") for f in FEET}
        self._sole_site = {f: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{f}_sole") for f in FEET}
        self._sole_geom = {f: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{f}_sole_geom") for f in FEET}
        self.floor_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.mass = float(np.sum(m.body_mass[1:]))
        self.weight = self.mass * GRAVITY
        self.contact_threshold = max(float(self.params["contact_threshold_N"]), 0.02 * self.weight)
        self._body_mass0 = m.body_mass.copy()
        self._body_inertia0 = m.body_inertia.copy()

    # ------------------------------------------------------------------ control

    def reset(self, q_full: np.ndarray | None = None, v_full: np.ndarray | None = None) -> SimState:
        """Set the pinocchio configuration ``q_full`` [pos, quat xyzw, joints] (default: the
        robot's q_initial), zero velocities, hold the pose (ctrl = joint angles)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = np.asarray(self.robot.q_initial() if q_full is None else q_full, float)
        d.qpos[self._free_q:self._free_q + 3] = q[:3]
        d.qpos[self._free_q + 3:self._free_q + 7] = quat_xyzw_to_wxyz(q[3:7])
        d.qpos[self._qadr] = q[7:]
        if v_full is not None:
            v = np.asarray(v_full, float)
            d.qvel[self._free_v:self._free_v + 3] = v[:3]
            d.qvel[self._free_v + 3:self._free_v + 6] = v[3:6]
            d.qvel[self._dadr] = v[6:]
        d.ctrl[self._act] = q[7:]
        self._push_steps_left = 0
        d.xfrc_applied[:] = 0.0
        mujoco.mj_forward(m, d)
        self._base_height0 = float(q[2])
        self._fall_reason = ""
        self._q_cmd_last = q[7:].copy()
        return self.state()

    def step(self, joint_position_cmd, joint_velocity_cmd=None, feedforward_torque=None) -> None:
        """Advance one control period with the PD targets (joint_names order). With the sim param
        ``consistent_measurements`` (default off) the period ends with ``mj_forward``, so that
        :meth:`state` reads the sensors, poses and contacts at the new joint state."""
        m, d = self.model, self.data
        qc = np.asarray(joint_position_cmd, float)
        if joint_velocity_cmd is not None:
            qc = qc + self._kv_over_kp * np.asarray(joint_velocity_cmd, float)
        d.ctrl[self._act] = qc
        if feedforward_torque is not None:
            d.qfrc_applied[self._dadr] = np.clip(np.asarray(feedforward_torque, float), -self._effort, self._effort)
        else:
            d.qfrc_applied[self._dadr] = 0.0
        if self._push_steps_left > 0:
            self._push_steps_left -= 1
        elif self._push_body >= 0:
            d.xfrc_applied[self._push_body] = 0.0
            self._push_body = -1
        mujoco.mj_step(m, d, self.n_substeps)
        if self._consistent:
            # sensors, poses and contacts at the new qpos/qvel (the commands of this step held);
            # mj_forward does not touch qacc_warmstart: the next mj_step, and so the trajectory,
            # is the same as without it
            mujoco.mj_forward(m, d)
        if self._push_steps_left == 0 and self._push_body >= 0:
            d.xfrc_applied[self._push_body] = 0.0
            self._push_body = -1

    @property
    def time(self) -> float:
        return float(self.data.time)

    # ------------------------------------------------------------------ measurements

    def foot_wrench(self, foot: str) -> FootWrench:
        d = self.data
        R = d.site_xmat[self._sole_site[foot]].reshape(3, 3)
        # MuJoCo force/torque sensor: wrench of the parent (foot) on the site body, site frame.
        # Massless sole body in contact only with the floor -> equals the ground reaction.
        f_s = np.array(d.sensordata[self._s_force[foot]])
        t_s = np.array(d.sensordata[self._s_torque[foot]])
        # sign: the sensor reports the force the child (sole body) exerts... checked numerically in
        # test_sim (standing: the sum equals +weight along world z), see _FT_SIGN.
        f_s *= self._FT_SIGN
        t_s *= self._FT_SIGN
        return FootWrench(R @ f_s, R @ t_s, d.site_xpos[self._sole_site[foot]].copy(), R.copy(), f_s, t_s)

    _FT_SIGN = -1.0

    def contact_wrenches(self) -> dict:
        """Ground reaction wrench on each foot from the contacts (mj_contactForce), world axes,
        torque about the sole centre; and the force of all non-foot contacts with the floor."""
        m, d = self.model, self.data
        out = {f: [np.zeros(3), np.zeros(3)] for f in FEET}
        other = np.zeros(3)
        c6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = c.geom1, c.geom2
            if self.floor_geom not in (g1, g2):
                continue
            mujoco.mj_contactForce(m, d, i, c6)
            frame = c.frame.reshape(3, 3)  # rows: normal, tangent1, tangent2 (world)
            f = frame.T @ c6[:3]  # force on geom2 from geom1... (contact force acts on geom2 along +normal from geom1)
            robot_geom = g2 if g1 == self.floor_geom else g1
            if robot_geom == g1:
                f = -f
            foot = next((ft for ft in FEET if self._sole_geom[ft] == robot_geom), None)
            if foot is None:
                other += f
                continue
            s = d.site_xpos[self._sole_site[foot]]
            out[foot][0] += f
            out[foot][1] += np.cross(c.pos - s, f)
        return {"left": tuple(out["left"]), "right": tuple(out["right"]), "other_force": other}

    def non_foot_floor_contacts(self) -> list[str]:
        m, d = self.model, self.data
        names = []
        soles = set(self._sole_geom.values())
        for i in range(d.ncon):
            c = d.contact[i]
            if self.floor_geom == c.geom1:
                g = c.geom2
            elif self.floor_geom == c.geom2:
                g = c.geom1
            else:
                continue
            if g not in soles:
                names.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) or f"geom{g}")
        return names

    def fall_check(self) -> tuple[bool, str]:
        """(fallen, reason). Sticky until reset."""
        if self._fall_reason:
            return True, self._fall_reason
        z = float(self.data.xpos[self.base_body][2])
        frac = float(self.params["fall_height_fraction"])
        if z < frac * self._base_height0:
            self._fall_reason = f"base height {z:.3f} m below {frac:.2f} x {self._base_height0:.3f} m (sim time {self.time:.3f} s)"
        else:
            bodies = self.non_foot_floor_contacts()
            if bodies:
                self._fall_reason = f"{', '.join(sorted(set(bodies)))} touched the floor (sim time {self.time:.3f} s)"
        return bool(self._fall_reason), self._fall_reason

    def state(self) -> SimState:
        d = self.data
        feet = {f: self.foot_wrench(f) for f in FEET}
        zmp, fz = zmp_from_foot_wrenches(feet.values(), 0.0, self.contact_threshold)
        fallen, reason = self.fall_check()
        b = self.base_body
        return SimState(
            time=float(d.time),
            q_joints=d.qpos[self._qadr].copy(),
            v_joints=d.qvel[self._dadr].copy(),
            imu_quat=quat_wxyz_to_xyzw(d.sensordata[self._s_quat]),
            imu_gyro=np.array(d.sensordata[self._s_gyro]),
            imu_acc=np.array(d.sensordata[self._s_acc]),
            feet=feet,
            contact={f: feet[f].force[2] > self.contact_threshold for f in FEET},
            zmp=zmp,
            total_normal_force=fz,
            pelvis_position=d.xpos[b].copy(),
            pelvis_quat=quat_wxyz_to_xyzw(d.xquat[b]),
            pelvis_linear_velocity=d.qvel[self._free_v:self._free_v + 3].copy(),
            fallen=fallen,
            fall_reason=reason,
        )

    def zmp_margin(self, state: SimState) -> float:
        """Signed distance (m) of ``state``'s measured ZMP to the polygon of its loaded soles, at the
        simulator's sole poses: the figure perform() reports, for the bridge's status. (With
        ``consistent_measurements`` off, sole poses rebuilt from the joint states and the base would
        mix instants: MuJoCo's positions, sensors included, are then those before the last substep's
        integration, qpos is after; ~1 mm, which decides whether a ZMP riding a sole edge is in or
        out.)"""
        left, right = state.feet["left"], state.feet["right"]
        support = (1 if state.contact["left"] else 0) | (2 if state.contact["right"] else 0)
        return float(signed_margin(state.zmp[None], left.point[None], matrix_to_quat(left.rotation)[None],
                                   right.point[None], matrix_to_quat(right.rotation)[None], np.array([support]),
                                   self.robot.foot_length, self.robot.foot_width)[0])

    def q_full(self) -> np.ndarray:
        """Current pinocchio configuration [base pos, quat xyzw, joints] (ground truth)."""
        d = self.data
        return np.concatenate([d.qpos[self._free_q:self._free_q + 3],
                               quat_wxyz_to_xyzw(d.qpos[self._free_q + 3:self._free_q + 7]), d.qpos[self._qadr]])

    # ------------------------------------------------------------------ disturbances

    def body_id(self, body: str) -> int:
        b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        if b < 0:
            raise ValueError(f"no body '{body}' in the MuJoCo model")
        return b

    def apply_push(self, body: str, force, duration: float, torque=None) -> None:
        """Apply a world-frame ``force`` (3,) N (and ``torque``) at the CoM of ``body`` for
        ``duration`` s (rounded up to whole control periods), starting with the next step."""
        if self._push_body >= 0:
            self.data.xfrc_applied[self._push_body] = 0.0
        b = self.body_id(body)
        self.data.xfrc_applied[b, :3] = np.asarray(force, float)
        self.data.xfrc_applied[b, 3:] = 0.0 if torque is None else np.asarray(torque, float)
        self._push_body = b
        self._push_steps_left = max(1, int(math.ceil(duration / self.control_dt - 1e-9)))

    def scale_body_mass(self, body: str, factor: float) -> None:
        """Scale the mass and inertia of ``body`` by ``factor`` (relative to the built model)."""
        b = self.body_id(body)
        self.model.body_mass[b] = self._body_mass0[b] * factor
        self.model.body_inertia[b] = self._body_inertia0[b] * factor
        mujoco.mj_setConst(self.model, self.data)
        self.mass = float(np.sum(self.model.body_mass[1:]))
        self.weight = self.mass * GRAVITY

    # ------------------------------------------------------------------ rendering

    def render(self, width: int = 640, height: int = 480, camera: str | int | None = None) -> np.ndarray:
        """RGB (height, width, 3) uint8 offscreen image. ``camera``: a camera name/id of the
        model, or None for a free camera tracking the base. Needs an offscreen GL backend: set
        ``MUJOCO_GL=egl`` (or ``osmesa``) in the environment before mujoco is imported;
        raises RuntimeError if none is available."""
        key = (int(width), int(height))
        if key not in self._renderers:
            m = self.model
            m.vis.global_.offwidth = max(m.vis.global_.offwidth, key[0])
            m.vis.global_.offheight = max(m.vis.global_.offheight, key[1])
            try:
                self._renderers[key] = mujoco.Renderer(m, key[1], key[0])
            except Exception as exc:  # no GL backend
                raise RuntimeError(f"offscreen rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}): {exc}") from None
        r = self._renderers[key]
        if camera is None:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = self.data.xpos[self.base_body] * np.array([1, 1, 0.7])
            cam.distance = 2.6 * max(self._base_height0 or 0.8, 0.5)
            cam.azimuth = 150.0
            cam.elevation = -15.0
            r.update_scene(self.data, cam)
        else:
            r.update_scene(self.data, camera)
        return r.render().copy()

    def close(self) -> None:
        for r in self._renderers.values():
            try:
                r.close()
            except Exception:
                pass
        self._renderers.clear()
