"""Kinematic mapping (paper Sec. III): actor landmarks -> robot motion + desired ZMP.

``map_kinematic(landmarks, robot, human_zmp, options) -> KinematicResult``

Stages (timed in ``report.timing_s``):

1. ``extract``: actor arrays from :class:`HumanLandmarks` (``positions``/``rotations`` dicts):
   sole centres = mid heel-toe, foot rotations 'foot_l/r', pelvis, shoulders/elbows/wrists,
   torso/head/hand rotations; zero-phase low-pass at ``options.filter_hz`` (8 Hz: mocap jitter
   would become huge robot accelerations); optional resampling to ``options.rate_hz``.
2. ``support``: support phases + actor footprints (support_phases.detect_support) from the
   UNFILTERED heel and toe landmarks (the peaks of height and speed matter there). Then (not in
   the paper, ``options.pivots``; None: off) a turn on a supporting foot (a pirouette) is taken
   out of the whole actor motion and the support detected again (pivots.find_pivots): a robot
   sole cannot spin on the floor. Measured on the whole CMU modern dance at 100 Hz: velocity
   violations G1 10 -> 0, Talos 149 -> 50 (with ``heading_rate_fraction`` 0.8 as well: 13),
   planned multibody ZMP inside G1 93.1 -> 93.7 %, Talos 96.7 -> 99.0 %; the salsa, FunctionalWalk
   and the demo clip have no pivot and are unchanged.
3. ``lower``: Eqs. 2-5 and the leg IK (lower_body.map_lower_body).
4. ``upper``: torso/head/arms (upper_body_ik.map_upper_body), then (not in the paper,
   ``upper_filter_hz`` 5 Hz, None: off) a zero-phase low-pass of those joint angles: the
   knot-to-knot IK convergence gives the arms ~1000 rad/s^2 at the clip start and near limits
   (metres of multibody-ZMP error). The hand error is reported before this filter. The arms do
   not depend on the legs: with ``second_core`` (on) this stage runs in a forked child while
   ``lower`` runs, where that is safe (second_core.py; the same result), and ``upper`` times only
   the wait for it. ``lower`` then solves its right leg in another child beside the left one
   (lower_body._both_legs): the left leg's IK is the longer (on the 30 Hz modern dance 228 of 281
   frames out of reach before the pelvis fix, each warm-started from the one before), so the two
   children share the second core while the left leg has the first.
5. ``zmp``: desired ZMP by projection (Eq. 6 + cubic blends, zmp_mapping.project_zmp); the
   Nakaoka baseline is computed too (``result.zmp_nakaoka``).
6. ``verify``: whole-body FK of the result for the report (limits, slide, floor height).

Actor leg length (for ``K = l_robot / l_human``): median hip-knee + median knee-ankle + median
ankle height above that foot's floor level in stance (same "hip to sole" meaning as
``RobotModel.leg_length``). Actor hip distance: median |hip_l - hip_r|.

The report counts, never hides: joint position-limit violations (frame x joint entries), velocity
violations (finite differences vs ``v_max``; the legs are velocity-bounded only with
``LowerBodyOptions.leg_velocity_fraction``, the arms, torso and head are), frames whose legs were so
slowed, unreachable leg-IK frames (either leg off its target by > 1 mm / 0.01 rad, swing
feet included), frames where the pelvis was lowered or moved for reach, spline clips, foot-yaw
clamps, gliding-support frames, stance-foot slide and height above the floor (from whole-body FK),
and the hand (wrist) position error vs the scaled actor target; and the windows where the actor
itself is not standing on its feet alone (support_phases.actor_off_feet, in ``support``): no plan
on the robot's feet can follow those.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .errors import InputError
from .filters import lowpass
from .footprint import FEET, LEFT, RIGHT
from .human_model import model_com
from .human_skeleton import HumanLandmarks
from .lower_body import (
    HumanLowerBody,
    LowerBodyOptions,
    LowerBodyResult,
    map_lower_body,
)
from .nearest_rotation import nearest_rotations
from .pivots import PivotOptions, YawTransform, find_pivots
from .robot_model import VELOCITY_TOL, RobotModel, rot_z
from .robot_motion import RobotMotion
from .second_core import beside
from .support_phases import SupportOptions, SupportResult, actor_off_feet, detect_support
from .support_polygon import lowest_corner_z, matrix_to_quat, quat_to_matrix
from .upper_body_ik import (
    HumanUpperBody,
    UpperBodyOptions,
    UpperBodyResult,
    map_upper_body,
)
from .zmp_mapping import nakaoka_zmp, project_zmp
from .zmp_trajectory import ZmpTrajectory

SIDE_SUFFIX = {"left": "_l", "right": "_r"}
SWING_FLOOR_TOL_M = 0.005  # a swing sole corner deeper than this under the floor is counted


@dataclass
class KinematicOptions:
    support: SupportOptions = field(default_factory=SupportOptions)
    lower: LowerBodyOptions = field(default_factory=LowerBodyOptions)
    upper: UpperBodyOptions = field(default_factory=UpperBodyOptions)
    zmp_blend_s: float = 0.2
    zmp_clamp: bool = True
    rate_hz: float | None = None  # resample the actor motion to this rate first (None: as is)
    filter_hz: float | None = 8.0  # zero-phase low-pass (Butterworth, 2nd order) of the actor landmarks; None: off
    upper_filter_hz: float | None = 5.0  # zero-phase low-pass of the upper-body joint angles after the IK (not in the paper; None: off)
    pivots: PivotOptions | None = field(default_factory=PivotOptions)  # turns on a supporting foot taken out of the actor motion (retarget_ros.pivots; None: off)
    verify: bool = True  # whole-body FK checks for the report
    second_core: bool = True  # the upper body and the right leg beside the left leg on the second core, where safe (second_core.py; the same result)
    clip: str = ""


@dataclass
class KinematicReport:
    frames: int = 0
    rate_hz: float = 0.0
    k_scale: float = 1.0
    arm_ratio: float = 1.0
    position_limit_violations: int = 0
    velocity_limit_violations: int = 0
    velocity_violations_by_joint: dict = field(default_factory=dict)
    max_velocity_ratio: float = 0.0  # max |qdot| / v_max
    unreachable_frames: int = 0
    pelvis_lowered_frames: int = 0
    pelvis_lowered_max_m: float = 0.0
    spline_clipped: int = 0
    spline_velocity_clamped: int = 0
    swing_floor_clipped_frames: int = 0
    foot_yaw_clamped_footprints: int = 0
    foot_yaw_clamped_frames: int = 0
    swing_tilt_capped_frames: int = 0
    glide_frames: int = 0
    pelvis_fixed_frames: int = 0
    pelvis_fix_max_m: float = 0.0
    pelvis_fix_max_rad: float = 0.0
    stance_slide_max_m: float = 0.0
    stance_height_max_m: float = 0.0
    stance_tilt_max_rad: float = 0.0
    swing_below_floor_max_m: float = 0.0  # deepest sole corner of a swing foot below the floor
    swing_below_floor_frames: int = 0  # frames with a swing sole corner more than SWING_FLOOR_TOL_M below it
    pivot_frames: int = 0  # frames whose turn on a supporting foot was taken out of the actor (KinematicOptions.pivots)
    pivot_turn_removed_rad: float = 0.0  # the robot's heading at the end against the actor's
    heading_limited_frames: int = 0  # pelvis heading off the actor's (> lower_body.HEADING_FOLLOWED_RAD): turning faster than the hip yaw joints allow
    heading_lag_max_rad: float = 0.0
    swing_yaw_limited_frames: int = 0  # swing frames whose heading relative to the pelvis was slowed to the hip yaw rate
    refoot_yaw_limited_footprints: int = 0  # footprints turned less than the actor's (swing too short to turn)
    yaw_rate_infeasible_frames: int = 0  # no heading within the yaw rate and the planted feet's yaw ranges
    velocity_limited_frames: int = 0  # frames whose leg joints were held to their velocity limits (the pelvis and swing feet lag the plan)
    not_followed_frames: int = 0  # frames with any of: leg IK off target, heading or swing yaw slowed, a joint over its velocity limit
    hand_error_mean_mm: float = 0.0
    hand_error_p95_mm: float = 0.0
    footprints: int = 0
    double_support_fraction: float = 0.0
    bridged_flight_frames: int = 0
    actor_off_feet_frames: int = 0  # frames where the actor is not standing on its feet alone (support_phases.actor_off_feet)
    actor_off_feet_windows: list = field(default_factory=list)  # [start s, end s, the CoM's largest distance outside the stance feet m]
    notes: list = field(default_factory=list)
    timing_s: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        t = sum(self.timing_s.values())
        return (f"{self.frames} frames @ {self.rate_hz:g} Hz, K={self.k_scale:.3f}, arm ratio {self.arm_ratio:.3f}; "
                f"pos-limit viol {self.position_limit_violations}, vel viol {self.velocity_limit_violations} "
                f"(max {self.max_velocity_ratio:.2f} x v_max), unreachable {self.unreachable_frames}, "
                f"pelvis lowered {self.pelvis_lowered_frames} (max {1000 * self.pelvis_lowered_max_m:.0f} mm), "
                f"moved {self.pelvis_fixed_frames} (max {1000 * self.pelvis_fix_max_m:.0f} mm, {self.pelvis_fix_max_rad:.2f} rad), "
                f"slide {1000 * self.stance_slide_max_m:.2f} mm, floor {1000 * self.stance_height_max_m:.2f} mm, "
                f"tilt {self.stance_tilt_max_rad:.2f} rad, pivots taken out {self.pivot_frames} "
                f"({self.pivot_turn_removed_rad:.2f} rad), heading slowed {self.heading_limited_frames} "
                f"(max {self.heading_lag_max_rad:.2f} rad), swing yaw slowed {self.swing_yaw_limited_frames}, "
                f"legs slowed {self.velocity_limited_frames}, "
                f"not followed {self.not_followed_frames}, swing below floor {1000 * self.swing_below_floor_max_m:.0f} mm "
                f"({self.swing_below_floor_frames} frames > {1000 * SWING_FLOOR_TOL_M:.0f} mm), "
                f"hand err mean {self.hand_error_mean_mm:.1f} / p95 {self.hand_error_p95_mm:.1f} mm, "
                f"{self.footprints} footprints, DS {100 * self.double_support_fraction:.0f}%, "
                f"actor not on its feet alone {self.actor_off_feet_frames} frames, "
                f"{self.frames / t if t > 0 else float('nan'):.0f} frames/s")


@dataclass
class KinematicResult:
    motion: RobotMotion
    report: KinematicReport
    support: SupportResult  # actor support phases and footprints
    lower: LowerBodyResult
    upper: UpperBodyResult
    zmp_nakaoka: ZmpTrajectory
    human_lower: HumanLowerBody
    human_upper: HumanUpperBody
    human_zmp: ZmpTrajectory  # at the motion rate


# --------------------------------------------------------------------------------------------
# Actor arrays
# --------------------------------------------------------------------------------------------

def _fill_nan(x: np.ndarray, name: str, source: str) -> np.ndarray:
    """Linear interpolation over time of NaN frames (edges held)."""
    x = np.asarray(x, float)
    flat = x.reshape(len(x), -1)
    ok = np.all(np.isfinite(flat), axis=1)
    if ok.all():
        return x
    if not ok.any():
        raise InputError(f"landmark '{name}' is missing in every frame", source)
    t = np.arange(len(x))
    out = flat.copy()
    for j in range(flat.shape[1]):
        out[~ok, j] = np.interp(t[~ok], t[ok], flat[ok, j])
    return out.reshape(x.shape)


def extract_actor(landmarks, source: str = "") -> tuple[HumanLowerBody, HumanUpperBody, float]:
    """Actor lower/upper-body arrays from a HumanLandmarks-like object (positions, rotations, rate_hz)."""
    P, Rm = landmarks.positions, landmarks.rotations
    rate = float(landmarks.rate_hz)

    def pos(name):
        if name not in P:
            raise InputError(f"landmark '{name}' not provided by the human model (have: {', '.join(sorted(P))})", source)
        return _fill_nan(P[name], name, source)

    def rot(name, required=True):
        if name not in Rm:
            if required:
                raise InputError(f"rotation '{name}' not provided by the human model (have: {', '.join(sorted(Rm))})", source)
            return None
        return nearest_rotations(_fill_nan(Rm[name], name, source))

    sole, foot_R = {}, {}
    for f in FEET:
        sfx = SIDE_SUFFIX[f]
        sole[f] = 0.5 * (pos("heel" + sfx) + pos("toe" + sfx))
        foot_R[f] = rot("foot" + sfx)
    pelvis = pos("pelvis")
    pelvis_R = rot("pelvis")
    hips = {f: pos("hip" + SIDE_SUFFIX[f]) for f in FEET}
    thigh = np.mean([np.median(np.linalg.norm(pos("knee" + SIDE_SUFFIX[f]) - hips[f], axis=1)) for f in FEET])
    shank = np.mean([np.median(np.linalg.norm(pos("ankle" + SIDE_SUFFIX[f]) - pos("knee" + SIDE_SUFFIX[f]), axis=1)) for f in FEET])
    # ankle height above the floor level of that foot (low percentile of the sole-centre height)
    ankle_h = np.mean([np.median(pos("ankle" + SIDE_SUFFIX[f])[:, 2]) - np.percentile(sole[f][:, 2], 2.0) for f in FEET])
    # ankle height in stance: use frames where the sole is near its floor level
    ah = []
    for f in FEET:
        low = sole[f][:, 2] < np.percentile(sole[f][:, 2], 30.0)
        ah.append(np.median(pos("ankle" + SIDE_SUFFIX[f])[low, 2] - np.percentile(sole[f][:, 2], 2.0)))
    ankle_h = float(np.mean(ah)) if np.all(np.isfinite(ah)) else float(ankle_h)
    leg_len = float(thigh + shank + max(ankle_h, 0.0))
    hip_dist = float(np.median(np.linalg.norm(hips["left"] - hips["right"], axis=1)))
    lower = HumanLowerBody(sole, foot_R, pelvis, pelvis_R, leg_len, hip_dist,
                           {f: [pos("heel" + SIDE_SUFFIX[f]), pos("toe" + SIDE_SUFFIX[f])] for f in FEET})
    upper = HumanUpperBody(
        shoulder={s: pos("shoulder" + SIDE_SUFFIX[s]) for s in FEET},
        elbow={s: pos("elbow" + SIDE_SUFFIX[s]) for s in FEET},
        wrist={s: pos("wrist" + SIDE_SUFFIX[s]) for s in FEET},
        hand_R={s: rot("hand" + SIDE_SUFFIX[s], required=False) for s in FEET},
        pelvis_R=pelvis_R, torso_R=rot("torso"), head_R=rot("head", required=False))
    return lower, upper, rate


def _lowpass(x: np.ndarray | None, rate: float, cutoff: float) -> np.ndarray | None:
    return None if x is None else lowpass(x, rate, cutoff)


def _apply_side_by_side(arrays: list, columns, rotations: bool = False) -> list:
    """``columns`` ((T, N) -> (T', N), column by column) applied once to the arrays (each (T, ...);
    None stays None) laid side by side, the results (T', ...) in their order; ``rotations``: the
    arrays are (T, 3, 3) rotations, re-orthonormalised after. One filter or interpolation call
    for the whole actor instead of one per trajectory (~25 of them: ~60 % of the extract stage)."""
    present = [np.asarray(a, float) for a in arrays if a is not None]
    if not present:
        return list(arrays)
    widths = [a[0].size for a in present]
    block = columns(np.concatenate([a.reshape(len(a), -1) for a in present], axis=1))
    if rotations:
        block = nearest_rotations(block.reshape(len(block), -1, 3, 3)).reshape(len(block), -1)
    parts = iter(np.split(block, np.cumsum(widths)[:-1], axis=1))
    return [None if a is None else next(parts).reshape((len(block),) + np.shape(a)[1:]) for a in arrays]


def _map_actor_columns(lower: HumanLowerBody, upper: HumanUpperBody, columns):
    """The actor with ``columns`` ((T, N) -> (T', N), column by column) applied to every position
    trajectory and, element-wise, to every rotation one (re-orthonormalised after)."""
    return _map_actor(lower, upper, lambda arrays: _apply_side_by_side(arrays, columns),
                      lambda arrays: _apply_side_by_side(arrays, columns, rotations=True))


def _map_actor(lower: HumanLowerBody, upper: HumanUpperBody, positions_fn, rotations_fn):
    """The actor with ``positions_fn`` applied to the list of its position trajectories and
    ``rotations_fn`` to the list of its rotation ones (each list -> list, None kept None)."""
    contacts = lower.contact_points or {}
    hand_R = upper.hand_R or {}
    positions = (list(lower.sole_pos.values()) + [lower.pelvis_pos] + [x for v in contacts.values() for x in v]
                 + list(upper.shoulder.values()) + list(upper.elbow.values()) + list(upper.wrist.values()))
    rotations = list(lower.foot_R.values()) + [lower.pelvis_R] + list(hand_R.values()) + [upper.torso_R, upper.head_R]
    P = iter(positions_fn(positions))
    Rr = iter(rotations_fn(rotations))
    # rebuilt in the order the lists were filled
    sole = {f: next(P) for f in lower.sole_pos}
    pelvis = next(P)
    contact_out = {f: [next(P) for _ in v] for f, v in contacts.items()}
    shoulder, elbow, wrist = ({s: next(P) for s in d} for d in (upper.shoulder, upper.elbow, upper.wrist))
    foot_R = {f: next(Rr) for f in lower.foot_R}
    pelvis_R = next(Rr)
    hand_out = {s: next(Rr) for s in hand_R}
    torso_R, head_R = next(Rr), next(Rr)
    lo = HumanLowerBody(sole, foot_R, pelvis, pelvis_R, lower.leg_length, lower.hip_distance,
                        None if lower.contact_points is None else contact_out)
    up = HumanUpperBody(shoulder, elbow, wrist, None if upper.hand_R is None else hand_out, pelvis_R, torso_R, head_R,
                        upper.arm_length)
    return lo, up


def filter_actor(lower: HumanLowerBody, upper: HumanUpperBody, rate: float, cutoff: float):
    """Zero-phase low-pass of every actor trajectory (positions; rotations element-wise, then
    re-orthonormalised): mocap jitter would otherwise become large accelerations of the robot."""
    return _map_actor_columns(lower, upper, lambda block: lowpass(block, rate, cutoff))


def turn_actor(lower: HumanLowerBody, upper: HumanUpperBody, tf: YawTransform):
    """The actor moved frame by frame by ``tf`` (pivots.find_pivots)."""
    return _map_actor(lower, upper, lambda arrays: [tf.points(a) for a in arrays],
                      lambda arrays: [tf.rotations(a) for a in arrays])


def _resample_pos(x: np.ndarray, t_old: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    flat = x.reshape(len(x), -1)
    out = np.column_stack([np.interp(t_new, t_old, flat[:, j]) for j in range(flat.shape[1])])
    return out.reshape((len(t_new),) + x.shape[1:])


def resample_actor(lower: HumanLowerBody, upper: HumanUpperBody, zmp: np.ndarray, rate: float, new_rate: float):
    """The actor arrays and ``zmp`` (T, k) per-frame values (the ZMP xy, also with the CoM xy)
    resampled from ``rate`` to ``new_rate``."""
    T = len(lower.pelvis_pos)
    t_old = np.arange(T) / rate
    t_new = np.arange(0.0, t_old[-1] + 1e-9, 1.0 / new_rate)
    # element-wise linear interpolation of the rotations, re-orthonormalised: equal to slerp to
    # second order for the small frame-to-frame rotations of mocap (vectorised, fast)
    lo, up = _map_actor_columns(lower, upper, lambda block: _resample_pos(block, t_old, t_new))
    z = np.column_stack([np.interp(t_new, t_old, zmp[:, j]) for j in range(zmp.shape[1])])
    return lo, up, z


# --------------------------------------------------------------------------------------------
# The mapping
# --------------------------------------------------------------------------------------------

def _map_upper(upper_h, robot: RobotModel, rate: float, o: KinematicOptions) -> UpperBodyResult:
    """The upper body's joint angles: map_upper_body, then the upper_filter_hz low-pass."""
    up = map_upper_body(upper_h, robot, rate, o.upper)
    if o.upper_filter_hz:
        # knot-to-knot IK convergence at the clip start and near limits gives the arms accelerations
        # of ~1000 rad/s^2 (metres of multibody-ZMP error); the low-pass keeps the motion, drops those
        for g in up.q:
            ch_lo, ch_hi = robot.q_lower[up.joint_ids[g]], robot.q_upper[up.joint_ids[g]]
            up.q[g] = np.clip(_lowpass(up.q[g], rate, o.upper_filter_hz), ch_lo, ch_hi)
    return up


def _actor_com_xy(landmarks, T: int) -> tuple[np.ndarray, str | None]:
    """(T, 2) the actor's CoM from the simplified human model (its defaults suffice for
    actor_off_feet), or NaN and why where the landmarks cannot make that model (a partial set, or
    a HumanLandmarks-like object of positions and rotations only)."""
    if not isinstance(landmarks, HumanLandmarks):
        return np.full((T, 2), np.nan), f"{type(landmarks).__name__} landmarks, not a HumanLandmarks set"
    try:
        return model_com(landmarks)[:, :2], None
    except InputError as exc:
        return np.full((T, 2), np.nan), str(exc)


def map_kinematic(landmarks, robot: RobotModel, human_zmp: ZmpTrajectory | np.ndarray,
                  options: KinematicOptions | None = None) -> KinematicResult:
    """Map an actor motion onto ``robot`` (paper Sec. III). See the module docstring."""
    o = options or KinematicOptions()
    source = getattr(landmarks, "source", "") or o.clip
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    lower_h, upper_h, rate = extract_actor(landmarks, source)
    lower_raw = lower_h  # contact detection on the unfiltered feet (peaks of height/speed matter)
    if o.filter_hz:
        lower_h, upper_h = filter_actor(lower_h, upper_h, rate, o.filter_hz)
    T = len(lower_h.pelvis_pos)
    zxy = human_zmp.xy if isinstance(human_zmp, ZmpTrajectory) else np.asarray(human_zmp, float)
    if isinstance(human_zmp, ZmpTrajectory) and abs(human_zmp.rate_hz - rate) > 1e-6:
        t_z = np.arange(human_zmp.frame_count) / human_zmp.rate_hz
        t_m = np.arange(T) / rate
        zxy = np.column_stack([np.interp(t_m, t_z, zxy[:, j], left=np.nan, right=np.nan) for j in range(2)])
    if len(zxy) != T:
        raise InputError(f"human ZMP has {len(zxy)} frames, the motion has {T}", source)
    com_xy, no_com = _actor_com_xy(landmarks, T)
    if o.rate_hz and abs(o.rate_hz - rate) > 1e-6:
        lower_raw, _, _ = resample_actor(lower_raw, upper_h, zxy, rate, o.rate_hz)
        lower_h, upper_h, zc = resample_actor(lower_h, upper_h, np.column_stack([zxy, com_xy]), rate, o.rate_hz)
        zxy, com_xy = zc[:, :2], zc[:, 2:]
        rate = float(o.rate_hz)
        T = len(lower_h.pelvis_pos)
    timing["extract"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    sup = detect_support(lower_raw.sole_pos, lower_raw.foot_R, rate, o.support, source, lower_raw.contact_points)
    pivots = None
    if o.pivots is not None:
        pivots = find_pivots(lower_h.sole_pos, lower_h.foot_R, lower_h.pelvis_R, sup.support, rate, o.pivots)
        if not pivots.identity:
            # the robot's soles cannot spin on the floor: the turn is taken out of the actor
            lower_raw, _ = turn_actor(lower_raw, upper_h, pivots)
            lower_h, upper_h = turn_actor(lower_h, upper_h, pivots)
            zxy = pivots.points(zxy)
            com_xy = pivots.points(com_xy)
            sup = detect_support(lower_raw.sole_pos, lower_raw.foot_R, rate, o.support, source,
                                 lower_raw.contact_points)
    off_feet, off_feet_windows = actor_off_feet(com_xy, sup.contact, lower_raw.sole_pos, rate, lower_raw.contact_points)
    timing["support"] = time.perf_counter() - t0

    # the arms do not depend on the legs: on the second core meanwhile, where safe (second_core.py)
    with beside(_map_upper, upper_h, robot, rate, o, enabled=o.second_core) as upper_job:
        t0 = time.perf_counter()
        low = map_lower_body(lower_h, sup.footprints, robot, rate, o.lower, second_core=o.second_core)
        timing["lower"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        up = upper_job.result()
        timing["upper"] = time.perf_counter() - t0  # with the second core: the wait after ``lower``

    t0 = time.perf_counter()
    zmp_d = project_zmp(zxy, sup.support, sup.footprints, low.footprints, rate, o.zmp_blend_s, o.zmp_clamp)
    zmp_n = nakaoka_zmp(sup.support, low.footprints, rate)
    timing["zmp"] = time.perf_counter() - t0

    q = np.tile(robot.q_joints_initial(), (T, 1))
    for f in FEET:
        q[:, robot.leg_joint_ids[f]] = low.leg_q[f]
    for g, ids in up.joint_ids.items():
        q[:, ids] = up.q[g]
    motion = RobotMotion(
        robot=robot.name, rate_hz=rate, joint_names=list(robot.joint_names), q_joints=q,
        pelvis_position=low.pelvis_pos, pelvis_quat=matrix_to_quat(low.pelvis_R),
        left_foot_position=low.foot_pos["left"], left_foot_quat=matrix_to_quat(low.foot_R["left"]),
        right_foot_position=low.foot_pos["right"], right_foot_quat=matrix_to_quat(low.foot_R["right"]),
        support=sup.support, zmp_desired=zmp_d, footprints=low.footprints,
        actor_pelvis_scaled=low.pelvis_scaled, clip=o.clip or source)

    rep = KinematicReport(frames=T, rate_hz=rate, k_scale=float(low.k[0]), arm_ratio=float(up.ratio))
    t0 = time.perf_counter()
    rep.position_limit_violations = int(np.count_nonzero(~robot.joints_within_limits(q)))
    if T > 1:
        ratio = robot.velocity_ratios(q, rate)
        over = ratio > 1.0 + VELOCITY_TOL
        rep.velocity_limit_violations = int(over.sum())
        rep.max_velocity_ratio = float(ratio.max())
        rep.velocity_violations_by_joint = {robot.joint_names[j]: int(c) for j, c in enumerate(over.sum(axis=0)) if c}
    unreach = np.zeros(T, bool)
    for f in FEET:
        unreach |= low.unreachable[f]
    rep.unreachable_frames = int(unreach.sum())
    not_followed = unreach.copy()
    if T > 1:
        not_followed[1:] |= over.any(axis=1)
    if low.heading_limited is not None:
        swing_limited = np.any([low.swing_yaw_limited[f] for f in FEET], axis=0)
        rep.heading_limited_frames = int(low.heading_limited.sum())
        rep.heading_lag_max_rad = low.heading_lag_max
        rep.swing_yaw_limited_frames = int(swing_limited.sum())
        rep.yaw_rate_infeasible_frames = int(low.yaw_rate_infeasible.sum())
        not_followed |= low.heading_limited | swing_limited | low.yaw_rate_infeasible
    if low.velocity_limited is not None:
        rep.velocity_limited_frames = int(low.velocity_limited.sum())
        not_followed |= low.velocity_limited
    rep.refoot_yaw_limited_footprints = low.refoot_yaw_limited_footprints
    rep.not_followed_frames = int(not_followed.sum())
    rep.pelvis_lowered_frames = low.pelvis_lowered_frames
    rep.pelvis_lowered_max_m = low.pelvis_lowered_max
    rep.spline_clipped = up.spline_clipped
    rep.spline_velocity_clamped = up.spline_velocity_clamped
    rep.swing_floor_clipped_frames = low.swing_floor_clipped_frames
    rep.foot_yaw_clamped_footprints = low.foot_yaw_clamped_footprints
    rep.foot_yaw_clamped_frames = low.foot_yaw_clamped_frames
    rep.swing_tilt_capped_frames = low.swing_tilt_capped_frames
    rep.glide_frames = sup.glide_frames
    rep.pelvis_fixed_frames = low.pelvis_fixed_frames
    rep.pelvis_fix_max_m = low.pelvis_fix_max
    rep.pelvis_fix_max_rad = low.pelvis_fix_max_rot
    err = np.concatenate([up.wrist_error[s] for s in up.wrist_error]) if up.wrist_error else np.zeros(1)
    rep.hand_error_mean_mm = float(1000 * err.mean())
    rep.hand_error_p95_mm = float(1000 * np.percentile(err, 95))
    rep.footprints = len(low.footprints)
    rep.double_support_fraction = float(np.mean(sup.support == 3))
    rep.bridged_flight_frames = sup.bridged_frames
    rep.notes = list(sup.notes)
    rep.actor_off_feet_windows = [[a / rate, b / rate, float(np.nanmax(off_feet[a:b + 1]))] for a, b in off_feet_windows]
    rep.actor_off_feet_frames = sum(b - a + 1 for a, b in off_feet_windows)
    if no_com is not None:
        rep.notes.append(f"whether the actor stands on its feet alone was not checked: its CoM is unknown ({no_com})")
    if off_feet_windows:
        rep.notes.append(f"the actor is not standing on its feet alone in {len(off_feet_windows)} window"
                         f"{'s' if len(off_feet_windows) > 1 else ''} "
                         f"({rep.actor_off_feet_frames / rate:.2f} s: "
                         + ", ".join(f"{a:.2f}-{b:.2f} s, CoM up to {1e3 * d:.0f} mm outside its stance feet"
                                     for a, b, d in rep.actor_off_feet_windows)
                         + "); floor work, a sliding foot or a mocap error: a robot on its feet cannot follow it there")
    if pivots is not None and not pivots.identity:
        rep.pivot_frames = int(pivots.pivot_frames.sum())
        rep.pivot_turn_removed_rad = pivots.removed_rad
        rep.notes.append(f"turns on a supporting foot taken out in {rep.pivot_frames} frames (the robot's soles cannot "
                         f"spin on the floor): it ends {pivots.yaw[-1]:+.2f} rad from the actor's heading")
    if low.step_clamped_footprints:
        rep.notes.append(f"{low.step_clamped_footprints} footprints placed closer to the other foot than Eq. 2 gives "
                         "(the actor's stance is wider/longer than the robot's legs allow)")
    if low.squat_limited_frames:
        rep.notes.append(f"pelvis descent limited in {low.squat_limited_frames} frames (up to "
                         f"{1000 * low.squat_limited_max:.0f} mm above the scaled actor): the actor squats deeper than "
                         f"the robot's legs reach with the feet flat")
    if o.verify:
        poses = sole_poses(robot, motion)
        rep.stance_slide_max_m, rep.stance_height_max_m, rep.stance_tilt_max_rad = stance_errors(robot, motion, poses)
        depth = swing_floor_depth(robot, motion, poses=poses)
        rep.swing_below_floor_max_m = float(depth.max()) if depth.size else 0.0
        rep.swing_below_floor_frames = int(np.count_nonzero(depth.max(axis=1) > SWING_FLOOR_TOL_M))
    timing["verify"] = time.perf_counter() - t0
    rep.timing_s = timing
    return KinematicResult(motion, rep, sup, low, up, zmp_n, lower_h, upper_h, ZmpTrajectory(zxy, rate, "human"))


def sole_poses(robot: RobotModel, motion: RobotMotion) -> tuple[np.ndarray, np.ndarray]:
    """(positions (T, 2, 3), rotations (T, 2, 3, 3)) of the left and right sole centres, from
    whole-body forward kinematics of the motion's joint angles and base (one per frame)."""
    return robot.sole_poses(motion.q_full_all())


HEEL_UP_COS = float(np.cos(1e-3))  # a planned stance sole pitched more than 1 mrad has its heel raised


def stance_errors(robot: RobotModel, motion: RobotMotion, poses=None) -> tuple[float, float, float]:
    """(max horizontal slide of a stance sole from its footprint, max height error in stance, max
    tilt of a stance sole from its planned orientation in rad), from whole-body forward kinematics
    of the motion's joint angles and base (``poses``: sole_poses, if computed already).

    Measured where the sole is meant to touch the floor: at its centre while the planned sole is
    flat, at its toe edge's midpoint while it pivots there before a lift-off (the planned heel
    rise, lower_body.heel_rise: the centre rises and moves by design, the toe edge stays)."""
    pos, rot = sole_poses(robot, motion) if poses is None else poses
    planned_R = {"left": quat_to_matrix(motion.left_foot_quat), "right": quat_to_matrix(motion.right_foot_quat)}
    toe = np.array([0.5 * robot.foot_length, 0.0, 0.0])
    slide = height = tilt = 0.0
    for fp in motion.footprints:
        k = FEET.index(fp.foot)
        sl = slice(fp.start_frame, fp.end_frame + 1)
        p, R, Rp = pos[sl, k], rot[sl, k], planned_R[fp.foot][sl]
        if not len(p):
            continue
        heel_up = Rp[:, 2, 2] < HEEL_UP_COS
        c = np.where(heel_up[:, None], toe, 0.0)  # contact point in the sole frame
        at = p + np.einsum("tij,tj->ti", R, c)
        ref = fp.position + c @ rot_z(fp.yaw).T
        slide = max(slide, float(np.max(np.hypot(at[:, 0] - ref[:, 0], at[:, 1] - ref[:, 1]))))
        height = max(height, float(np.max(np.abs(at[:, 2] - ref[:, 2]))))
        cos_rel = np.einsum("tij,tij->t", R, Rp)  # trace(Rp^T R) = 1 + 2 cos(angle)
        tilt = max(tilt, float(np.max(np.arccos(np.clip((cos_rel - 1.0) / 2.0, -1.0, 1.0)))))
    return slide, height, tilt


def swing_floor_depth(robot: RobotModel, motion: RobotMotion, ground_z: float = 0.0, poses=None) -> np.ndarray:
    """(T, 2) how far the lowest sole corner of each swing foot (left, right) is below the floor
    (m; 0 above it or in stance), from whole-body forward kinematics of the motion's joint angles
    and base (``poses``: sole_poses, if computed already). The swing targets stay above the floor;
    the joint-space swing low-pass (lower_body.smooth_swing_hz) and unreachable swing targets can
    sink the sole."""
    pos, rot = sole_poses(robot, motion) if poses is None else poses
    support = np.asarray(motion.support)
    depth = np.zeros((motion.frame_count, 2))
    for k, bit in enumerate((LEFT, RIGHT)):
        lowest = lowest_corner_z(pos[:, k], rot[:, k], robot.foot_length, robot.foot_width)
        swing = (support & bit) == 0
        depth[swing, k] = np.maximum(0.0, ground_z - lowest[swing])
    return depth


def _main(argv=None) -> int:
    """``python -m retarget_ros.kinematic_mapping CLIP [--robot g1] [--start F] [--stop F] [--rate HZ]``:
    map one mocap file and print the report (actor ZMP: force-plate COP where loaded, else the
    pelvis ground projection as a stand-in for the human model)."""
    import argparse
    import json

    from .errors import RetargetError
    from .importers import load_motion

    ap = argparse.ArgumentParser(prog="python -m retarget_ros.kinematic_mapping")
    ap.add_argument("clip")
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--stop", type=int, default=None)
    ap.add_argument("--rate", type=float, default=None)
    ap.add_argument("--json", action="store_true", help="print the whole report as JSON")
    a = ap.parse_args(argv)
    try:
        motion = load_motion(a.clip)
        lm = HumanLandmarks.from_motion(motion)
        stop = lm.frame_count if a.stop is None else min(a.stop, lm.frame_count)
        zmp = lm.positions["pelvis"][:, :2].copy()
        if motion.has_force_plates:
            cop = motion.net_cop()[:, :2]
            ok = np.all(np.isfinite(cop), axis=1)
            zmp[ok] = cop[ok]
        lm = lm.slice(a.start, stop)
        res = map_kinematic(lm, RobotModel.load(a.robot), ZmpTrajectory(zmp[a.start:stop], lm.rate_hz, "proxy"),
                            KinematicOptions(rate_hz=a.rate, clip=a.clip))
    except RetargetError as exc:
        print(f"error: {exc}")
        return 2
    print(res.report.summary())
    if a.json:
        print(json.dumps(res.report.as_dict(), indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
