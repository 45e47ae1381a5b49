"""The one type for a robot clip: kinematically mapped, and (after dynamic mapping) stable.

Per frame at ``rate_hz``: actuated joint angles in ``joint_names`` order, the floating-base
(pelvis) pose, both sole poses, the support code and the desired ZMP. Quaternions are (x, y, z, w),
world frame z up. ``com``, ``com_desired`` and ``zmp_planned`` are filled by the dynamic mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .footprint import Footprint
from .timebase import SampledAtRate
from .zmp_trajectory import ZmpTrajectory

MOVING_END_SPEED = 0.05  # m/s: above this an end of a clip counts as moving (trimmed mid-step)
MOVING_END_WINDOW_S = 0.05


def moving_ends(path, rate_hz: float, speed: float = MOVING_END_SPEED,
                window_s: float = MOVING_END_WINDOW_S) -> tuple[bool, bool]:
    """Whether a trajectory (T, d) (pelvis, CoM) is moving at its start and at its end: its mean
    speed over the first / last ``window_s`` above ``speed``. Such an end is entered or left
    moving (the CoM pinned, no settle hold) rather than padded or held still."""
    path = np.asarray(path, float)
    if len(path) < 2:
        return False, False
    k = min(max(1, int(round(window_s * rate_hz))), len(path) - 1)
    start = np.linalg.norm(path[k] - path[0]) * rate_hz / k
    end = np.linalg.norm(path[-1] - path[-1 - k]) * rate_hz / k
    return bool(start > speed), bool(end > speed)


@dataclass
class RobotMotion(SampledAtRate):
    robot: str
    rate_hz: float
    joint_names: list[str]
    q_joints: np.ndarray  # (T, nj) rad
    pelvis_position: np.ndarray  # (T, 3)
    pelvis_quat: np.ndarray  # (T, 4) xyzw
    left_foot_position: np.ndarray  # (T, 3) sole centre
    left_foot_quat: np.ndarray  # (T, 4)
    right_foot_position: np.ndarray
    right_foot_quat: np.ndarray
    support: np.ndarray  # (T,) int8 codes from footprint.py
    zmp_desired: ZmpTrajectory
    footprints: list[Footprint] = field(default_factory=list)
    actor_pelvis_scaled: np.ndarray | None = None  # (T, 3) Eqs. 3-5, for the Fig. 7 comparison
    com: np.ndarray | None = None  # (T, 3) after dynamic mapping
    com_desired: np.ndarray | None = None  # (T, 3) the pendulum CoM the dynamic mapping aimed at (Eqs. 7-12)
    zmp_planned: ZmpTrajectory | None = None  # multibody ZMP of the output motion
    clip: str = ""

    def __post_init__(self) -> None:
        self.q_joints = np.asarray(self.q_joints, dtype=float)
        n = self.q_joints.shape[0]
        for name in ("pelvis_position", "pelvis_quat", "left_foot_position", "left_foot_quat",
                     "right_foot_position", "right_foot_quat", "support"):
            value = np.asarray(getattr(self, name))
            setattr(self, name, value)
            if value.shape[0] != n:
                raise ValueError(f"{name} has {value.shape[0]} frames, q_joints has {n}")
        if self.q_joints.shape[1] != len(self.joint_names):
            raise ValueError(f"{len(self.joint_names)} joint names but q_joints has {self.q_joints.shape[1]} columns")
        if self.zmp_desired.frame_count != n:
            raise ValueError(f"zmp_desired has {self.zmp_desired.frame_count} frames, q_joints has {n}")

    @property
    def frame_count(self) -> int:
        return self.q_joints.shape[0]

    def q_full(self, frame: int) -> np.ndarray:
        """Pinocchio free-flyer configuration [pos(3), quat xyzw(4), joints] of one frame."""
        return np.concatenate([self.pelvis_position[frame], self.pelvis_quat[frame], self.q_joints[frame]])

    def q_full_all(self) -> np.ndarray:
        return np.hstack([self.pelvis_position, self.pelvis_quat, self.q_joints])

    def save_npz(self, path) -> None:
        """Open format: one npz with named arrays; joint order in ``joint_names``."""
        fp = self.footprints
        np.savez_compressed(
            path, robot=self.robot, clip=self.clip, rate_hz=self.rate_hz, joint_names=np.array(self.joint_names),
            q_joints=self.q_joints, pelvis_position=self.pelvis_position, pelvis_quat=self.pelvis_quat,
            left_foot_position=self.left_foot_position, left_foot_quat=self.left_foot_quat,
            right_foot_position=self.right_foot_position, right_foot_quat=self.right_foot_quat,
            support=self.support, zmp_desired=self.zmp_desired.xy, zmp_desired_method=self.zmp_desired.method,
            footprint_foot=np.array([f.foot for f in fp]), footprint_frames=np.array([[f.start_frame, f.end_frame] for f in fp]).reshape(-1, 2),
            footprint_position=np.array([f.position for f in fp]).reshape(-1, 3), footprint_yaw=np.array([f.yaw for f in fp]),
            actor_pelvis_scaled=np.full((0, 3), np.nan) if self.actor_pelvis_scaled is None else self.actor_pelvis_scaled,
            com=np.full((0, 3), np.nan) if self.com is None else self.com,
            com_desired=np.full((0, 3), np.nan) if self.com_desired is None else self.com_desired,
            zmp_planned=np.full((0, 2), np.nan) if self.zmp_planned is None else self.zmp_planned.xy,
        )

    @classmethod
    def load_npz(cls, path) -> "RobotMotion":
        d = np.load(path, allow_pickle=False)
        rate = float(d["rate_hz"])
        fps = [Footprint(str(f), int(fr[0]), int(fr[1]), p, float(y)) for f, fr, p, y in
               zip(d["footprint_foot"], d["footprint_frames"], d["footprint_position"], d["footprint_yaw"])]
        optional = lambda k: d[k] if k in d.files and d[k].shape[0] else None  # noqa: E731 (older files lack some)
        zp = optional("zmp_planned")
        return cls(
            robot=str(d["robot"]), rate_hz=rate, joint_names=[str(j) for j in d["joint_names"]], q_joints=d["q_joints"],
            pelvis_position=d["pelvis_position"], pelvis_quat=d["pelvis_quat"],
            left_foot_position=d["left_foot_position"], left_foot_quat=d["left_foot_quat"],
            right_foot_position=d["right_foot_position"], right_foot_quat=d["right_foot_quat"],
            support=d["support"], zmp_desired=ZmpTrajectory(d["zmp_desired"], rate, str(d["zmp_desired_method"])),
            footprints=fps, actor_pelvis_scaled=optional("actor_pelvis_scaled"), com=optional("com"),
            com_desired=optional("com_desired"), zmp_planned=None if zp is None else ZmpTrajectory(zp, rate, "multibody"),
            clip=str(d["clip"]),
        )
