"""Robot models from config: ``RobotModel.load('g1' | 'talos' | path/to/robot.yaml)``.

A robot is described only by its YAML (config/robots/<name>.yaml, ROS parameter-file form, key
``robot``): URDF (+ optional SRDF reference pose), joint groups (legs hip->ankle, arms, torso,
head), sole frames (frame + sole-centre offset, sole length/width), hand / shoulder / elbow /
wrist frames, initial pose, velocity-limit scale. No robot names appear in code: a third robot
needs a new YAML only.

Conventions
-----------
* Pinocchio model with a free-flyer base (the URDF root link, the pelvis). ``q`` is the full
  pinocchio configuration ``[base pos (3), base quat xyzw (4), joints (nq-7)]``; ``v`` has
  ``nv = 6 + nj`` entries. ``joint_names`` are the actuated joints in ``q[7:]`` order (this is the
  order of ``RobotMotion.q_joints``). Every model in the supported URDFs has 1-DoF joints only, so
  ``q[7 + i]`` and ``v[6 + i]`` belong to ``joint_names[i]``.
* World frame z up, x forward, y left. The soles of ``q_initial()`` are flat on z = 0, centred
  around x = y = 0.
* Feet are addressed as ``'left' | 'right'``, arms as ``'left' | 'right'``.
* Added pinocchio frames: ``left_sole_centre`` / ``right_sole_centre`` (the sole centre, axes of
  the foot frame: x heel->toe, z up when flat), ``left_hand_point`` / ``right_hand_point``.

Lengths (documented, used for the paper's scaling constants)
------------------------------------------------------------
* ``leg_length``: vertical distance from the hip centre (``legs.<side>.hip_frame``) to the sole
  centre with all leg joints at zero (stretched leg), mean of both legs. Human counterpart (see
  kinematic_mapping): hip-knee + knee-ankle + ankle height above the sole.
* ``leg_length_initial``: the same vertical distance in the initial pose.
* ``hip_distance``: distance between the two hip centres.
* ``upper_arm_length`` / ``forearm_length`` / ``arm_length``: shoulder->elbow, elbow->wrist and
  their sum (joint-origin distances, pose independent), mean of both arms.

Kinematic chains
----------------
``robot.leg_chain('left')`` / ``robot.arm_chain('left')`` return a :class:`KinematicChain`: a
small fixed-root pinocchio model of just that chain (all other joints locked at zero), used by the
leg IK (lower_body.leg_ik) and the arm IK. Poses are expressed in the chain root frame (pelvis for
legs, the link the shoulder hangs from for arms).

Performance: models are cached per resolved YAML path (``RobotModel.load`` returns the cached
instance; pass ``cached=False`` for a private copy, e.g. per thread). Forward kinematics of the
full model are cached for the last ``q`` passed to ``sole_pose``/``frame_pose``/``com``.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import sysconfig
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path
from typing import ClassVar

import numpy as np
import pinocchio as pin

from .config import load_ros_params, resolve_named
from .errors import ConfigError

FEET = ("left", "right")
SIDES = ("left", "right")
VELOCITY_TOL = 1e-6  # velocity_ratios above 1 + this are over the limit
ROBOTS_SUBDIR = Path("share") / "example-robot-data" / "robots"


# --------------------------------------------------------------------------------------------
# Locating example-robot-data
# --------------------------------------------------------------------------------------------

@lru_cache(maxsize=1)
def robots_dir() -> Path:
    """example-robot-data's ``robots/`` folder (env RETARGET_ROBOTS_DIR overrides).

    Found by path (cmeel.prefix in site-packages), not through the wheel's own Python loader.
    """
    env = os.environ.get("RETARGET_ROBOTS_DIR")
    candidates: list[Path] = [Path(env)] if env else []
    roots = []
    try:
        spec = importlib.util.find_spec("cmeel")
        if spec and spec.origin:
            roots.append(Path(spec.origin).resolve().parent.parent)
    except (ImportError, ValueError):
        pass
    for key in ("purelib", "platlib"):
        roots.append(Path(sysconfig.get_paths()[key]))
    roots.extend(Path(p) for p in sys.path if p.endswith("site-packages"))
    for root in roots:
        candidates.append(root / "cmeel.prefix" / ROBOTS_SUBDIR)
    candidates.append(Path(sys.prefix) / ROBOTS_SUBDIR)
    for c in candidates:
        if c.is_dir():
            return c
    raise ConfigError("example-robot-data robots folder not found (looked in "
                      + ", ".join(map(str, dict.fromkeys(candidates))) + "); set RETARGET_ROBOTS_DIR")


def _resolve_asset(value: str, what: str, yaml_path: Path) -> Path:
    p = Path(os.path.expandvars(os.path.expanduser(value)))
    if not p.is_absolute():
        local = yaml_path.parent / p
        p = local if local.is_file() else robots_dir() / p
    if not p.is_file():
        raise ConfigError(f"{yaml_path}: robot.{what} '{value}' not found (resolved to {p})")
    return p


# --------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------

def as_se3(pose) -> pin.SE3:
    """(pos, R) tuple, pin.SE3 or a 4x4 matrix -> pin.SE3."""
    if isinstance(pose, pin.SE3):
        return pose
    if isinstance(pose, (tuple, list)) and len(pose) == 2:
        return pin.SE3(np.asarray(pose[1], float), np.asarray(pose[0], float).reshape(3))
    m = np.asarray(pose, float)
    if m.shape == (4, 4):
        return pin.SE3(m)
    raise TypeError(f"expected (pos, R), pin.SE3 or 4x4, got {type(pose).__name__}")


def yaw_of(R: np.ndarray) -> float:
    """Heading (rad) of a rotation matrix: angle of its x axis projected on the ground."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _req(cfg: dict, key: str, where: str, src: Path):
    if key not in cfg:
        raise ConfigError(f"{src}: missing key '{where}.{key}'")
    return cfg[key]


def _vec3(value, where: str, src: Path) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (3,):
        raise ConfigError(f"{src}: '{where}' must be 3 numbers, got {value!r}")
    return v


# --------------------------------------------------------------------------------------------
# Kinematic chain (leg / arm) on a small fixed-root model
# --------------------------------------------------------------------------------------------

class KinematicChain:
    """A serial chain (leg or arm) as its own fixed-root pinocchio model.

    ``root_frame``: the frame the chain hangs from (pelvis for legs). Poses and Jacobians are in
    that root frame. ``idx``: positions of the chain joints in ``RobotModel.joint_names``.
    """

    def __init__(self, robot: RobotModel, joint_names: list[str], root_frame: str, frames: dict[str, str]):
        self.joint_names = list(joint_names)
        self.idx = np.array([robot.joint_index[j] for j in joint_names], dtype=int)
        self.q_idx = self.idx + 7
        self.v_idx = self.idx + 6
        self.n = len(joint_names)
        self.q_lower = robot.q_lower[self.idx].copy()
        self.q_upper = robot.q_upper[self.idx].copy()
        self.v_max = robot.v_max[self.idx].copy()
        fixed = robot._fixed_model
        keep = {fixed.getJointId(j) for j in joint_names}
        lock = [jid for jid in range(1, fixed.njoints) if jid not in keep]
        self.model = pin.buildReducedModel(fixed, lock, pin.neutral(fixed))
        self.data = self.model.createData()
        # chain joint order in the reduced model must match joint_names (serial chain: it does)
        names = [self.model.names[j] for j in range(1, self.model.njoints)]
        if names != self.joint_names:
            raise ConfigError(f"{robot.config_path}: chain {joint_names} is not a serial chain in URDF order (got {names})")
        self.root_frame = root_frame
        self.frame_ids = {key: self.model.getFrameId(name) for key, name in frames.items()}
        self.frame_names = dict(frames)
        rid = self.model.getFrameId(root_frame)
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        self._root_inv = self.data.oMf[rid].inverse()  # constant: root is upstream of the chain
        self._R_root_T = self._root_inv.rotation.copy()
        self._root_is_identity = bool(np.allclose(self._root_inv.homogeneous, np.eye(4), atol=1e-12))
        self._q_last: np.ndarray | None = None

    def fk(self, q_chain: np.ndarray) -> None:
        """Forward kinematics (+ joint Jacobians) for chain angles ``q_chain`` (n,)."""
        q_chain = np.asarray(q_chain, float)
        if self._q_last is not None and np.array_equal(q_chain, self._q_last):
            return
        pin.computeJointJacobians(self.model, self.data, q_chain)
        pin.updateFramePlacements(self.model, self.data)
        self._q_last = q_chain.copy()

    def pose(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """(pos, R) of a tracked frame in the root frame, after ``fk``."""
        M = self._root_inv * self.data.oMf[self.frame_ids[key]]
        return M.translation.copy(), M.rotation.copy()

    def position(self, key: str) -> np.ndarray:
        o = self.data.oMf[self.frame_ids[key]].translation
        if self._root_is_identity:
            return o.copy()
        return self._R_root_T @ o + self._root_inv.translation

    @property
    def root_from_universe(self) -> pin.SE3:
        """The constant transform from the chain model's universe to its root frame."""
        return self._root_inv

    def joint_origin(self, i: int) -> np.ndarray:
        """Root-frame position of the origin of chain joint ``i`` (0-based, after ``fk``)."""
        return (self._root_inv * self.data.oMi[i + 1]).translation.copy()

    def jacobian(self, key: str) -> np.ndarray:
        """6 x n Jacobian [linear; angular] of a tracked frame, root-frame axes (after ``fk``)."""
        J = pin.getFrameJacobian(self.model, self.data, self.frame_ids[key], pin.LOCAL_WORLD_ALIGNED)
        if self._root_is_identity:
            return J
        R = self._R_root_T
        out = np.empty_like(J)
        out[:3] = R @ J[:3]
        out[3:] = R @ J[3:]
        return out


# --------------------------------------------------------------------------------------------
# Robot model
# --------------------------------------------------------------------------------------------

class RobotModel:
    """A humanoid from its YAML config: pinocchio model (free-flyer base) + groups + geometry.

    Not for two threads at once: its chains (and their chain_batch.BatchChain) keep the forward
    kinematics of their last evaluation, and ``load`` hands every caller in a process the same
    model. Two mappings run side by side in threads changed each other's results (1e-5 rad; the
    kinematic mapper node therefore maps one at a time); processes (second_core.py) are safe."""

    _cache: ClassVar[dict[str, RobotModel]] = {}

    # ---- construction ---------------------------------------------------------------------

    @classmethod
    def load(cls, name_or_path: str | Path, cached: bool = True) -> RobotModel:
        path = resolve_named("robots", str(name_or_path)).resolve()
        key = str(path)
        if cached and key in cls._cache:
            return cls._cache[key]
        robot = cls(path)
        if cached:
            cls._cache[key] = robot
        return robot

    def __init__(self, config_path: str | Path):
        self.config_path = Path(config_path)
        params = load_ros_params(self.config_path)
        if "robot" not in params or not isinstance(params["robot"], dict):
            raise ConfigError(f"{self.config_path}: no 'robot' map under ros__parameters")
        cfg = params["robot"]
        self.config: dict = cfg
        src = self.config_path
        self.name: str = str(_req(cfg, "name", "robot", src))
        self.urdf_path: Path = _resolve_asset(str(_req(cfg, "urdf", "robot", src)), "urdf", src)
        self.srdf_path: Path | None = _resolve_asset(cfg["srdf"], "srdf", src) if cfg.get("srdf") else None
        self.reference_pose: str | None = cfg.get("reference_pose") or None

        try:
            self.model: pin.Model = pin.buildModelFromUrdf(str(self.urdf_path), pin.JointModelFreeFlyer())
            self._fixed_model: pin.Model = pin.buildModelFromUrdf(str(self.urdf_path))
        except (RuntimeError, ValueError, OSError) as exc:  # what pinocchio's URDF parser raises
            raise ConfigError(f"{src}: cannot load URDF {self.urdf_path}: {exc}") from None
        m = self.model
        for jid in range(2, m.njoints):
            if m.joints[jid].nq != 1 or m.joints[jid].nv != 1:
                raise ConfigError(f"{src}: joint '{m.names[jid]}' has {m.joints[jid].nq} DoF; only 1-DoF joints supported")
        self.base_frame: str = str(cfg.get("base_frame", m.frames[2].name if len(m.frames) > 2 else "root"))
        self.joint_names: list[str] = [m.names[j] for j in range(2, m.njoints)]
        self.nj = len(self.joint_names)
        self.nq, self.nv = m.nq, m.nv
        self.joint_index: dict[str, int] = {n: i for i, n in enumerate(self.joint_names)}
        self.q_index: dict[str, int] = {n: m.joints[m.getJointId(n)].idx_q for n in self.joint_names}
        self.v_index: dict[str, int] = {n: m.joints[m.getJointId(n)].idx_v for n in self.joint_names}

        margin = float(cfg.get("position_limit_margin", 0.0))
        vscale = float(cfg.get("velocity_limit_scale", 1.0))
        self.q_lower = np.array(m.lowerPositionLimit[7:], float) + margin
        self.q_upper = np.array(m.upperPositionLimit[7:], float) - margin
        self.v_max = np.array(m.velocityLimit[6:], float) * vscale
        self.effort_max = np.array(m.effortLimit[6:], float)
        if np.any(self.q_lower > self.q_upper):
            raise ConfigError(f"{src}: position_limit_margin {margin} leaves an empty joint range")

        # ---- groups
        legs = _req(cfg, "legs", "robot", src)
        self.leg_joint_names: dict[str, list[str]] = {}
        hip_frames: dict[str, str] = {}
        for side in SIDES:
            leg = _req(legs, side, "robot.legs", src)
            self.leg_joint_names[side] = self._check_joints(_req(leg, "joints", f"robot.legs.{side}", src), f"legs.{side}.joints")
            hip_frames[side] = str(leg.get("hip_frame", self.leg_joint_names[side][0]))
        self.leg_joint_ids = {s: np.array([self.joint_index[j] for j in v]) for s, v in self.leg_joint_names.items()}

        arms = cfg.get("arms", {}) or {}
        self.arm_joint_names: dict[str, list[str]] = {}
        self.arm_frames: dict[str, dict[str, str]] = {}
        hand_offsets: dict[str, pin.SE3] = {}
        for side in SIDES:
            if side not in arms:
                continue
            arm = arms[side]
            w = f"robot.arms.{side}"
            self.arm_joint_names[side] = self._check_joints(_req(arm, "joints", w, src), f"arms.{side}.joints")
            self.arm_frames[side] = {k: str(_req(arm, f"{k}_frame", w, src)) for k in ("shoulder", "elbow", "wrist", "hand")}
            off = _vec3(arm.get("hand_offset", [0, 0, 0]), f"{w}.hand_offset", src)
            rpy = _vec3(arm.get("hand_rpy", [0, 0, 0]), f"{w}.hand_rpy", src)
            R_cal = self._hand_calibration(arm.get("hand_neutral", {}) or {}, self.arm_frames[side]["hand"],
                                           self.arm_joint_names[side][0], f"{w}.hand_neutral")
            hand_offsets[side] = pin.SE3(np.eye(3), off) * pin.SE3(R_cal @ pin.rpy.rpyToMatrix(*rpy), np.zeros(3))
        self.arm_joint_ids = {s: np.array([self.joint_index[j] for j in v]) for s, v in self.arm_joint_names.items()}

        torso = cfg.get("torso", {}) or {}
        head = cfg.get("head", {}) or {}
        self.torso_joint_names = self._check_joints(torso.get("joints", []), "torso.joints") if torso.get("joints") else []
        self.head_joint_names = self._check_joints(head.get("joints", []), "head.joints") if head.get("joints") else []
        self.torso_joint_ids = np.array([self.joint_index[j] for j in self.torso_joint_names], dtype=int)
        self.head_joint_ids = np.array([self.joint_index[j] for j in self.head_joint_names], dtype=int)
        self.torso_frame: str = str(torso.get("frame", self.base_frame))
        self.head_frame: str | None = str(head["frame"]) if head.get("frame") else None

        # ---- feet
        feet = _req(cfg, "feet", "robot", src)
        self.foot_frames: dict[str, str] = {}
        self.sole_offsets: dict[str, np.ndarray] = {}
        for side in FEET:
            f = _req(feet, side, "robot.feet", src)
            self.foot_frames[side] = str(_req(f, "frame", f"robot.feet.{side}", src))
            self.sole_offsets[side] = _vec3(f.get("sole_offset", [0, 0, 0]), f"robot.feet.{side}.sole_offset", src)
        self.foot_length = float(_req(feet, "length", "robot.feet", src))
        self.foot_width = float(_req(feet, "width", "robot.feet", src))

        # ---- added frames (on both the free-flyer and the fixed-base model)
        self.sole_frame_names = {s: f"{s}_sole_centre" for s in FEET}
        self.hand_point_names = {s: f"{s}_hand_point" for s in self.arm_frames}
        for mdl in (self.model, self._fixed_model):
            for side in FEET:
                self._add_frame(mdl, self.sole_frame_names[side], self.foot_frames[side],
                                pin.SE3(np.eye(3), self.sole_offsets[side]), f"feet.{side}.frame")
            for side, frames in self.arm_frames.items():
                self._add_frame(mdl, self.hand_point_names[side], frames["hand"], hand_offsets[side], f"arms.{side}.hand_frame")
        for name in [self.base_frame, self.torso_frame] + [f for fr in self.arm_frames.values() for f in fr.values()] \
                + list(hip_frames.values()) + ([self.head_frame] if self.head_frame else []):
            self._frame_id(name, "frame")
        self.data: pin.Data = self.model.createData()
        self._fid: dict[str, int] = {}
        self.sole_frame_ids = {s: self._frame_id(n) for s, n in self.sole_frame_names.items()}
        self.hip_frames = hip_frames

        # ---- initial pose and geometry
        self._q_initial = self._build_initial_pose(cfg.get("initial_pose", {}) or {})
        self.mass = float(pin.computeTotalMass(self.model))
        self._compute_lengths()
        self._chains: dict[str, KinematicChain] = {}
        self._yaw_range: dict[str, tuple] = {}
        self._q_fk: np.ndarray | None = None

    def _hand_calibration(self, neutral: dict, hand_frame: str, first_arm_joint: str, where: str) -> np.ndarray:
        """Rotation making the hand point frame parallel to the arm-root (torso) frame in the arm's
        neutral pose (hanging, palm towards the thigh: the actor hand convention's identity)."""
        fm = self._fixed_model
        q = pin.neutral(fm)
        for k, v in neutral.items():
            if not fm.existJointName(k):
                raise ConfigError(f"{self.config_path}: robot.{where}: unknown joint '{k}'")
            q[fm.joints[fm.getJointId(k)].idx_q] = float(v)
        if not fm.existFrame(hand_frame):
            raise ConfigError(f"{self.config_path}: unknown hand frame '{hand_frame}'")
        d = fm.createData()
        pin.framesForwardKinematics(fm, d, q)
        parent_joint = fm.parents[fm.getJointId(first_arm_joint)]
        pj = lambda f: f.parentJoint if hasattr(f, "parentJoint") else f.parent
        root = next(i for i, f in enumerate(fm.frames) if f.type == pin.FrameType.BODY and pj(f) == parent_joint)
        R_rel = d.oMf[root].rotation.T @ d.oMf[fm.getFrameId(hand_frame)].rotation
        return R_rel.T

    def _check_joints(self, names, where: str) -> list[str]:
        if isinstance(names, str) or not isinstance(names, (list, tuple)) or not names:
            raise ConfigError(f"{self.config_path}: robot.{where} must be a non-empty list of joint names")
        bad = [n for n in names if n not in self.joint_index]
        if bad:
            raise ConfigError(f"{self.config_path}: robot.{where}: unknown joint(s) {', '.join(bad)} in {self.urdf_path.name}")
        return [str(n) for n in names]

    def _add_frame(self, mdl: pin.Model, name: str, parent_frame: str, offset: pin.SE3, where: str) -> None:
        if not mdl.existFrame(parent_frame):
            raise ConfigError(f"{self.config_path}: robot.{where}: unknown frame '{parent_frame}' in {self.urdf_path.name}")
        pf = mdl.frames[mdl.getFrameId(parent_frame)]
        if hasattr(pf, "parentJoint"):
            parent_joint = pf.parentJoint
        else:  # older pinocchio
            parent_joint = pf.parent
        mdl.addFrame(pin.Frame(name, parent_joint, mdl.getFrameId(parent_frame), pf.placement * offset, pin.FrameType.OP_FRAME))

    def _frame_id(self, name: str, what: str = "frame") -> int:
        fid = getattr(self, "_fid", {}).get(name)
        if fid is not None:
            return fid
        if not self.model.existFrame(name):
            raise ConfigError(f"{self.config_path}: unknown {what} '{name}' in {self.urdf_path.name}")
        fid = self.model.getFrameId(name)
        if hasattr(self, "_fid"):
            self._fid[name] = fid
        return fid

    def _reference_joint_values(self) -> dict[str, float]:
        """Joint values of the SRDF reference pose (parsed directly: robust across versions)."""
        if not self.srdf_path or not self.reference_pose:
            return {}
        try:
            root = ET.parse(self.srdf_path).getroot()
        except ET.ParseError as exc:
            raise ConfigError(f"{self.srdf_path}: not valid XML: {exc}") from None
        for gs in root.iter("group_state"):
            if gs.get("name") == self.reference_pose:
                out = {}
                for j in gs.iter("joint"):
                    vals = (j.get("value") or "").split()
                    if j.get("name") in self.joint_index and len(vals) == 1:
                        out[j.get("name")] = float(vals[0])
                return out
        raise ConfigError(f"{self.config_path}: reference_pose '{self.reference_pose}' not in {self.srdf_path.name}")

    def _build_initial_pose(self, overrides: dict) -> np.ndarray:
        values = self._reference_joint_values()
        for k, v in overrides.items():
            if k not in self.joint_index:
                raise ConfigError(f"{self.config_path}: robot.initial_pose: unknown joint '{k}'")
            values[k] = float(v)
        qj = np.zeros(self.nj)
        for k, v in values.items():
            qj[self.joint_index[k]] = v
        out = [(n, qj[i]) for i, n in enumerate(self.joint_names) if not (self.q_lower[i] - 1e-9 <= qj[i] <= self.q_upper[i] + 1e-9)]
        if out:
            raise ConfigError(f"{self.config_path}: initial pose outside joint limits: " + ", ".join(f"{n}={v:.3f}" for n, v in out))
        q = pin.neutral(self.model)
        q[7:] = qj
        # Level the soles: base rotation = inverse of the mean sole rotation (in base frame).
        pin.framesForwardKinematics(self.model, self.data, q)
        Rs = [self.data.oMf[self.sole_frame_ids[s]].rotation for s in FEET]
        U, _, Vt = np.linalg.svd(Rs[0] + Rs[1])
        R_mean = U @ Vt
        R_base = R_mean.T
        # keep the heading of the base (yaw 0): a world-z rotation keeps the soles flat
        R_base = rot_z(-yaw_of(R_base)) @ R_base
        q[3:7] = pin.Quaternion(R_base).coeffs()
        pin.framesForwardKinematics(self.model, self.data, q)
        ps = np.array([self.data.oMf[self.sole_frame_ids[s]].translation for s in FEET])
        mid = ps.mean(axis=0)
        q[0:3] -= mid  # soles centred on x = y = 0, mean sole height z = 0
        return q

    def _compute_lengths(self) -> None:
        m, d = self.model, self.model.createData()
        q0 = pin.neutral(m)
        pin.framesForwardKinematics(m, d, q0)
        pos = lambda name: d.oMf[m.getFrameId(name)].translation.copy()
        hips = {s: pos(self.hip_frames[s]) for s in SIDES}
        soles0 = {s: d.oMf[self.sole_frame_ids[s]].translation.copy() for s in FEET}
        self.leg_length = float(np.mean([hips[s][2] - soles0[s][2] for s in SIDES]))
        self.hip_distance = float(np.linalg.norm(hips["left"] - hips["right"]))
        self.hip_offset = {s: hips[s].copy() for s in SIDES}  # hip centres in the base frame at q = neutral
        pin.framesForwardKinematics(m, d, self._q_initial)
        self.leg_length_initial = float(np.mean([d.oMf[m.getFrameId(self.hip_frames[s])].translation[2]
                                                 - d.oMf[self.sole_frame_ids[s]].translation[2] for s in SIDES]))
        self.pelvis_height_initial = float(self._q_initial[2])
        pin.framesForwardKinematics(m, d, q0)
        ua, fa = [], []
        self.shoulder_offset: dict[str, np.ndarray] = {}
        for side, fr in self.arm_frames.items():
            ua.append(np.linalg.norm(pos(fr["elbow"]) - pos(fr["shoulder"])))
            fa.append(np.linalg.norm(pos(fr["wrist"]) - pos(fr["elbow"])))
            self.shoulder_offset[side] = pos(fr["shoulder"])
        self.upper_arm_length = float(np.mean(ua)) if ua else float("nan")
        self.forearm_length = float(np.mean(fa)) if fa else float("nan")
        self.arm_length = self.upper_arm_length + self.forearm_length

    # ---- public API -----------------------------------------------------------------------

    def q_initial(self) -> np.ndarray:
        """Full configuration (nq,) of the initial pose, soles flat on z = 0 around x = y = 0."""
        return self._q_initial.copy()

    def q_joints_initial(self) -> np.ndarray:
        return self._q_initial[7:].copy()

    def q_full(self, base_pos, base_R_or_quat, q_joints) -> np.ndarray:
        """Assemble a full configuration from a base pose (R 3x3 or quat xyzw) and joint angles."""
        b = np.asarray(base_R_or_quat, float)
        quat = pin.Quaternion(b).coeffs() if b.shape == (3, 3) else b
        return np.concatenate([np.asarray(base_pos, float).reshape(3), quat, np.asarray(q_joints, float)])

    def forward(self, q: np.ndarray) -> pin.Data:
        """Forward kinematics + frame placements for q (cached for the last q)."""
        q = np.asarray(q, float)
        if self._q_fk is None or not np.array_equal(q, self._q_fk):
            pin.framesForwardKinematics(self.model, self.data, q)
            self._q_fk = q.copy()
        return self.data

    def frame_pose(self, q: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(pos (3,), R (3,3)) of any pinocchio frame in the world."""
        M = self.forward(q).oMf[self._frame_id(name)]
        return M.translation.copy(), M.rotation.copy()

    def sole_pose(self, q: np.ndarray, foot: str) -> tuple[np.ndarray, np.ndarray]:
        """(pos, R) of the sole centre of ``foot`` ('left'|'right') in the world."""
        M = self.forward(q).oMf[self.sole_frame_ids[foot]]
        return M.translation.copy(), M.rotation.copy()

    def sole_poses(self, q_all: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (T, 2, 3), rotations (T, 2, 3, 3)) of the left and right sole centres for
        configurations ``q_all`` (T, nq): sole_pose's placements, the joints once a frame and only
        the two sole frames, on a private Data (the cached kinematics of ``forward`` stay)."""
        q_all = np.asarray(q_all, float)
        pos = np.empty((len(q_all), 2, 3))
        rot = np.empty((len(q_all), 2, 3, 3))
        data = self.model.createData()
        fids = [self.sole_frame_ids[foot] for foot in FEET]
        for t, q in enumerate(q_all):
            pin.forwardKinematics(self.model, data, q)
            for k, fid in enumerate(fids):
                M = pin.updateFramePlacement(self.model, data, fid)
                pos[t, k], rot[t, k] = M.translation, M.rotation
        return pos, rot

    def hand_pose(self, q: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
        return self.frame_pose(q, self.hand_point_names[side])

    def com(self, q: np.ndarray) -> np.ndarray:
        """Whole-body centre of mass (3,) in the world."""
        return pin.centerOfMass(self.model, self.data, np.asarray(q, float), False).copy()

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """CoM Jacobian (3, nv): d com / d v (base twist in the base frame, then joint rates)."""
        self._q_fk = None  # pinocchio updates data.oMi; our frame cache must be recomputed
        return pin.jacobianCenterOfMass(self.model, self.data, np.asarray(q, float), False).copy()

    def frame_jacobian(self, q: np.ndarray, name: str, reference=pin.LOCAL_WORLD_ALIGNED) -> np.ndarray:
        """6 x nv Jacobian [linear; angular] of a frame (world-aligned axes by default)."""
        self._q_fk = None
        return pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float), self._frame_id(name), reference).copy()

    def integrate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return pin.integrate(self.model, np.asarray(q, float), np.asarray(v, float))

    def chain(self, joint_names: list[str], frames: dict[str, str], key: str | None = None) -> KinematicChain:
        """A serial chain of ``joint_names`` rooted at the body its first joint hangs from,
        tracking ``frames`` (label -> frame name). Cached by ``key`` (default: the joint names)."""
        key = key or "|".join(joint_names)
        if key not in self._chains:
            fm = self._fixed_model
            parent_joint = fm.parents[fm.getJointId(joint_names[0])]
            pj = lambda f: f.parentJoint if hasattr(f, "parentJoint") else f.parent
            bodies = [f.name for f in fm.frames if f.type == pin.FrameType.BODY and pj(f) == parent_joint]
            if not bodies:
                raise ConfigError(f"{self.config_path}: no body frame upstream of '{joint_names[0]}'")
            root = self.base_frame if (parent_joint == 0 and self.base_frame in bodies) else bodies[0]
            self._chains[key] = KinematicChain(self, joint_names, root, frames)
        return self._chains[key]

    def leg_chain(self, foot: str) -> KinematicChain:
        """The leg of ``foot`` as a chain rooted at the base (pelvis); tracks 'sole' and 'hip'."""
        return self.chain(self.leg_joint_names[foot], {"sole": self.sole_frame_names[foot], "hip": self.hip_frames[foot]},
                          key=f"leg:{foot}")

    def arm_chain(self, side: str) -> KinematicChain:
        """The arm as a chain rooted at the link it hangs from (the torso); tracks 'shoulder',
        'elbow', 'wrist' and 'hand' (the hand point)."""
        fr = self.arm_frames[side]
        return self.chain(self.arm_joint_names[side], {"shoulder": fr["shoulder"], "elbow": fr["elbow"],
                                                        "wrist": fr["wrist"], "hand": self.hand_point_names[side]},
                          key=f"arm:{side}")

    def leg_yaw_joint(self, foot: str) -> tuple[int, float]:
        """(index in the leg chain, sign) of the leg's yaw joint: the joint whose axis is vertical
        at the zero pose (sign +1 when a positive angle turns the foot left); sign 0: no such joint."""
        key = f"yaw_joint:{foot}"
        if key not in self._yaw_range:
            ch = self.leg_chain(foot)
            ch.fk(np.zeros(ch.n))
            J = ch.jacobian("sole")[3:]
            j = int(np.argmax(np.abs(J[2])))
            self._yaw_range[key] = (j, float(np.sign(J[2, j])) if abs(J[2, j]) > 0.9 else 0.0)
        return self._yaw_range[key]

    def leg_yaw_range(self, foot: str) -> tuple[float, float]:
        """Range (rad) of the foot's heading relative to the pelvis allowed by the leg's yaw joint,
        from its position limits."""
        key = f"yaw:{foot}"
        if key not in self._yaw_range:
            j, sgn = self.leg_yaw_joint(foot)
            ch = self.leg_chain(foot)
            if sgn == 0.0:
                self._yaw_range[key] = (-np.pi, np.pi)
            else:
                lo, hi = sgn * ch.q_lower[j], sgn * ch.q_upper[j]
                self._yaw_range[key] = (float(min(lo, hi)), float(max(lo, hi)))
        return self._yaw_range[key]

    def leg_yaw_speed(self, foot: str) -> float:
        """Velocity limit (rad/s) of the leg's yaw joint: how fast the foot's heading relative to
        the pelvis can change (inf without a yaw joint)."""
        j, sgn = self.leg_yaw_joint(foot)
        return float(self.leg_chain(foot).v_max[j]) if sgn else float("inf")

    def arm_root_frame(self, side: str) -> str:
        return self.arm_chain(side).root_frame

    def velocity_ratios(self, q_joints: np.ndarray, rate_hz: float, joint_names=None) -> np.ndarray:
        """(T-1, n) joint speed over its velocity limit, |q[t+1] - q[t]| x rate / v_max, of a joint
        trajectory (T, n) in the robot's joint order or in that of ``joint_names``; a ratio above
        1 + VELOCITY_TOL is over the limit."""
        q_joints = np.asarray(q_joints, float)
        v_max = self.v_max if joint_names is None else self.v_max[[self.joint_index[n] for n in joint_names]]
        return np.abs(np.diff(q_joints, axis=0)) * float(rate_hz) / v_max

    def joints_within_limits(self, q_joints: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        """Boolean mask (..., nj) of joints inside their position limits."""
        q_joints = np.asarray(q_joints, float)
        return (q_joints >= self.q_lower - tol) & (q_joints <= self.q_upper + tol)

    def summary(self) -> str:
        return (f"{self.name}: {self.nj} joints, mass {self.mass:.1f} kg, leg {self.leg_length:.3f} m "
                f"(initial {self.leg_length_initial:.3f}), hips {self.hip_distance:.3f} m apart, arm {self.arm_length:.3f} m, "
                f"foot {self.foot_length:.2f} x {self.foot_width:.2f} m, pelvis z0 {self.pelvis_height_initial:.3f} m")

    def __repr__(self) -> str:
        return f"RobotModel({self.summary()})"
