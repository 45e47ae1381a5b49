"""Lower-body mapping (paper Sec. III-B, Eqs. 2-5) and the leg inverse kinematics.

Scaling (``K = diag(kx, ky, kz)``, default ``kx = ky = kz = l_robot / l_human``, leg lengths as
documented in robot_model / kinematic_mapping):

* Eq. 2, feet: the swing foot position relative to the support foot (expressed in the support
  foot's heading frame) is scaled by K, ``s_robot = K s_human``, with the hip-distance difference
  accounted for laterally: ``s_y,robot = k_y (s_y,human - sgn w_human) + sgn w_robot`` (``sgn`` = +1
  when the swing foot is the left one, ``w`` = hip distance). Robot footprints are chained the
  same way (each new footprint from the other foot's footprint it was placed next to). The stance
  foot is fixed at its footprint (no slip); in double support both feet are fixed. A swing goes
  from footprint to footprint along a smoothstep base path plus the actor's (Eq. 2-scaled) deviation
  from his own straight swing path, faded in/out over ``swing_fade`` of the swing: the robot foot
  leaves and lands with zero velocity (feet continuous in position and velocity).
* Eqs. 3-5, pelvis: ``r_x = k_x r_x,h``, ``r_y = k_y (r_y,h + sgn w_h/2) - sgn w_r/2`` (``sgn`` = +1
  for the left support foot) in the support foot's heading frame, and
  ``r_z = k_z (r_z,h - r_init,h) + r_init,r`` with ``r_init,h`` the (robust) maximum of the actor's
  pelvis height and ``r_init,r`` the robot's initial pelvis height. In double support the mapped
  pelvis relative to the previous and the next support foot are blended (smoothstep) over the phase;
  the blend weight is then smoothed over ``switch_blend_s`` so quick support alternations do not
  jerk the pelvis (both mappings agree up to the small scaling inconsistency, a few cm).
* Orientations of the pelvis and the swing foot are kept as they are (stance feet are flat with
  the footprint heading), except that a foot's heading relative to the pelvis is limited to what
  the robot's hip yaw joint allows (and ``max_foot_yaw``); limited footprints / swing frames are
  counted (``foot_yaw_clamped_*``).

Reach: where a leg would need more than ``max_reach_fraction`` of its stretched length the pelvis
is lowered (smoothly) and the frames are counted (``pelvis_lowered_frames``). Where a STANCE foot
is still not reachable (hip roll / ankle limits, wide or deep poses), the pelvis is moved in a
smooth window by the offset (translation and, with ``pelvis_fix_rotation``, a small rotation) a
joint pelvis+legs least-squares solve finds (``pelvis_fix``; frames and the largest offsets
counted): the feet have priority over the pelvis, which the dynamic mapping
re-plans anyway. Poses the IK still cannot reach are counted as unreachable, never silently clipped.

Leg IK (:func:`leg_ik`, :func:`leg_ik_trajectory`): Levenberg-Marquardt on the 6-joint leg chain
(its own small pinocchio model rooted at the pelvis), warm-started, joint limits enforced by
projection, steps that do not reduce the error rejected (unreachable targets stop at the nearest
reachable pose instead of wandering); 1-3 iterations per frame when warm-started. Numerical rather
than analytic: it serves both hip orders (G1 pitch-roll-yaw, Talos yaw-roll-pitch) and the G1's
offset axes. A stance frame still off target is re-solved from the initial pose (escapes a knee
trapped at its limit); the far-away solution is only taken when clearly better (``CONTINUITY``).
Over a trajectory all frames are first solved at once (chain_batch, vectorised over frames); only
the frames that pass leaves off target take the warm-started frame-by-frame path, whose result
depends on the frame before (see :func:`leg_ik_trajectory`). The pelvis fix's joint solve is
batched over its frames too.

Deviations from the paper for the real clips (each with its option; None/False/0 turns it off):

* ``max_foot_yaw`` 0.6 rad (was 1.2): the dancers' turned-out feet put the G1 ankle roll at its
  limit in double support, which locks the pelvis (the dynamic mapping cannot move the CoM).
* ``max_step_lateral`` / ``max_step_forward``: a footprint's offset from the other foot's is
  limited to hip distance + 0.5 leg length laterally, 0.9 leg length forward (splits, very wide
  squats); counted in ``step_clamped_footprints`` and the report notes.
* ``min_pelvis_height_fraction`` 0.8: the pelvis descent (Eq. 5) is limited by a smooth floor at
  0.8 x the initial pelvis height (the salsa squat at 5.5-7.5 s goes to 40 %); counted
  (``squat_limited_frames``, notes). The reach lowering below still wins where a leg needs it.
* ``pre_smooth_pelvis_hz`` 4 Hz: zero-phase low-pass of the mapped pelvis (position, rotation)
  before the IK (the lowering never undone); ``pelvis_fix_smooth_s`` 0.1 s (was 0.05 s: the fix
  windows gave pelvis angular accelerations of ~140 rad/s^2), with a second round of the
  narrow 0.05 s windows for stance frames the wide ones leave unreachable (feet first).
* ``smooth_swing_hz`` 2 Hz: the swing legs' joint angles are low-passed (stance frames unchanged,
  matched at lift-off/touch-down over ``smooth_swing_ramp_s``; :func:`smooth_swing_joints`): on
  unreachable swing targets (leg kicked beyond the hip limits) the IK jumps between nearest
  reachable poses (thousands of rad/s^2). The swing sole then differs from the Eq. 2 path
  (it was unreachable there anyway); ``smooth_swing_only_unreachable`` limits it to those frames.
  The low-pass flattens the knee's swing excursion, so the sole can sink under the floor;
  ``swing_lift_sunk_soles`` (off: it costs planned ZMP) raises such soles back in Cartesian
  space (:func:`_lift_sunk_swing_soles`).
* ``swing_rot_weight`` 0.05 m/rad: a SWING frame whose sole the leg cannot reach and that the IK
  (orientation weight ROT_WEIGHT 0.3 m/rad) leaves more than 5 mm below its target is re-solved
  with this orientation weight, kept if the sole sinks less (:func:`leg_ik_trajectory`; all such
  frames in one batch after the warm-started pass, whose later frames start from the plain
  solution). On the CMU modern dance (4.8-5.0 s, a turned-out gliding foot) the plain IK put the
  swing sole 4.5 cm into the floor; the simulated G1 stood on it and fell at 5.35 s; with it:
  5.79 s (controllers off 5.66 s), planned ZMP RMS 330 -> 213 mm. Cost: FunctionalWalk's planned
  ZMP inside the support 66.6 -> 54.2 %, median error 9.6 -> 49 mm (RMS 1020 -> 832 mm; its fall
  time unchanged, 0.72 -> 0.71 s); the salsa unchanged (1.96 s). ``swing_rot_weight=None``: off.
* ``stance_plant_rot_weight`` 0.05 m/rad: a stance step whose sole the legs miss by more than
  1 mm is re-solved position first (:func:`plant_stance_feet`, after everything else), so the
  sole tilts on its footprint instead of sliding off it. The salsa's wide, deep stances put the G1
  ankle roll at its limit: stance slide 77 -> 1.5 mm, floor 51 -> 3.4 mm, largest stance tilt
  0.49 -> 0.54 rad (Talos 91 -> 29 mm); the other clips' stances are reachable and unchanged.
  Planned multibody ZMP inside, salsa: G1 57.0 -> 56.3 %, Talos 64.9 -> 69.8 %.
* ``swing_lowers_pelvis`` False (was True): the reach lowering serves the stance legs only; a
  swing foot out of reach gives way instead of pulling the pelvis down (the salsa's kicks lowered
  it 14 cm). G1 planned multibody ZMP inside: modern dance 66.3 -> 69.7 %, FunctionalWalk
  74.6 -> 84.3 %, salsa 56.6 -> 57.2 %; Talos within 2 % either way.
* ``heading_rate_fraction`` (0.8; None: off): the hip yaw joints turn only so fast
  (Talos 3.87 rad/s; the CMU pirouette turns the actor's pelvis at 8 rad/s over a planted foot),
  so the pelvis heading follows the actor's at most this fraction of the slower yaw joint's
  v_max (filters.rate_limited_path), footprints are placed relative to that heading, a re-footing
  turns the foot only as far as the yaw joint gets in its 1-3 frame swing, and a swing foot's
  heading relative to the pelvis is rate-limited between its footprints
  (:func:`_heading_and_footprint_yaws`, :func:`_rate_limited_swing_heading`); the slowed frames
  are reported (``heading_limited``, ``swing_yaw_limited``). Measured with 0.8 at 100 Hz (velocity
  violations G1 modern / salsa / walk 10 / 10 / 0 -> 0 / 7 / 0, Talos 149 / 494 / 5 -> 72 / 317 / 5;
  Talos salsa stance slide 10.1 -> 5.4 mm, floor 9.8 -> 2.9 mm), but planned multibody ZMP inside
  on the modern dance G1 91.5 -> 86.1 %, Talos 94.2 -> 83.9 % (fall times G1 5.71 -> 5.70 s, Talos
  6.12 -> 6.36 s), and on the 120 Hz modern-dance slice of the tests (Talos) the stance slide
  0.8 -> 40 mm (the pelvis fix then moves nothing). Those costs came from the pirouette itself:
  since it is taken out of the actor (kinematic_mapping.KinematicOptions.pivots) the option is on.
  Pivots out, without -> with it (bench_kinematic_limits, bench_real_clips): velocity violations
  G1 modern / salsa 0 / 10 -> 0 / 7, Talos 50 / 494 -> 13 / 315; stance slide Talos salsa
  10.1 -> 5.2 mm, G1 salsa 1.5 -> 4.0 mm; planned multibody ZMP inside G1 modern 93.7 -> 94.2 %,
  salsa 65.8 -> 66.7 %, Talos modern 99.0 -> 99.7 %, salsa 90.4 -> 90.8 %; the test slice's
  Talos slide 0.7 -> 0.1 mm; FunctionalWalk and the demo clip unchanged.
  ``heading_stance_band`` (rule 3 there, off): the planted feet's yaw ranges bound the heading at
  every stance frame; Talos modern 72 -> 42 violations, but salsa stance slide 5.4 -> 103 mm.
* ``short_stance_move_s`` (off by default, 0.1 s measured): a stance this short whose sole the
  legs still miss (after plant_stance_feet) is moved to where they put it
  (:func:`move_short_missed_stances`). The Talos salsa's 6-frame stance at 6.90 s (the glide rule
  adds it after the min-stance cleaning; out of the right leg's reach in the deep squat): stance
  slide 10.1 -> 8.2 mm, floor 9.8 -> 7.9 mm (the sole still drifts over the six frames, and the
  left foot's long stance after it slides 6.6 mm too), but planned multibody ZMP inside Talos
  salsa 67.5 -> 65.7 % (all other clips and robots unchanged); hence off. (Measured with
  ``heading_rate_fraction`` off; with it that stance is within reach: slide 1.0 mm.)
* ``leg_velocity_fraction`` (1.0; None: off): the leg joints are held to this
  fraction of their velocity limits frame after frame (:func:`limit_leg_velocities`): the pelvis
  is re-solved with the planted legs so the stance soles stay (it lags the plan and catches up),
  a swing leg takes its planned angles as far as the speeds allow, and a swing that cannot land
  on its footprint without a pelvis jump moves that footprint to where it lands; the slowed
  frames are reported (``velocity_limited``; the kinematic report's ``velocity_limited_frames``,
  counted as not followed). Measured at 100 Hz (bench_kinematic_limits / bench_real_clips
  ``--leg-velocity-fraction 1.0``): velocity violations G1 modern / salsa / walk 10 / 10 / 0 ->
  0 / 0 / 0, stance slide 0.4 / 1.5 / 0.1 -> 0.4 / 4.5 / 0.1 mm, floor 0.3 / 3.4 / 0.1 -> 0.3 /
  3.4 / 0.1 mm, planned multibody ZMP inside 91.5 / 55.0 / 91.0 -> 89.4 / 55.9 / 91.0 %; Talos
  149 / 494 / 5 -> 0 / 0 / 0, but slide 0.9 / 10.1 / 0.1 -> 43 / 16 / 0.1 mm, floor 0.2 / 9.8 /
  0.1 -> 35 / 8.6 / 0.1 mm and planned ZMP inside 94.2 / 67.5 / 97.8 -> 68.1 / 60.3 / 97.8 %:
  the pirouette turns the pelvis at twice the hip yaw speed for 0.5 s, the pelvis falls up to
  ~1 rad behind and the swings land far from their footprints (moved up to 20 cm). With
  ``heading_rate_fraction`` 0.8 as well (the heading planned within the yaw speed): Talos modern
  0 violations, slide / floor 1.6 / 1.6 mm, planned ZMP inside 84.8 %; salsa 0 violations,
  10.3 / 30.5 mm, 64.2 %. Hence it was off. Those costs came from the pirouette and the
  one-frame re-footings: with the pivots taken out of the actor (kinematic_mapping.KinematicOptions
  .pivots) and short swings lengthened (support_phases.SupportOptions.lengthen_short_swings) only
  the Talos salsa and walk still had violations (209 / 5), and the option takes them to 0 / 0
  (stance slide 1.4 -> 4.4 / 0.1 mm, floor 0.9 -> 1.0 / 0.1 mm, planned multibody ZMP inside
  91.4 -> 93.7 % / 100 -> 99.7 %; fall times within 0.03 s; every other run unchanged: no joint
  there was over its limit), so it is on. It costs ~5-25 s over the six runs (the exact box solve
  of each slowed frame, _box_ls_exact), only on clips with slowed frames.
  Where the violations come from (defaults, 100 Hz; Talos v_max hip yaw 3.87, hip roll / pitch
  5.8, knee 7.0, ankle pitch 5.8, ankle roll 4.8 rad/s): Talos modern, 145 of 149 are the hip
  yaw joints in the pirouette (5.26-5.80 s; reachable IK, no branch flip): the actor's pelvis
  turns at up to 8 rad/s over planted feet, so the stance hip yaws follow at up to 2 x v_max for
  0.5 s, 10-12 x at the one-frame re-footings (5.50, 5.56, 5.62 s: a foot lifted for a frame and
  set down 0.4 rad turned). Talos salsa (494): all six leg joints, in swing kicks (4.45, 8.75,
  9.3-10.3, 11.7-12.9, 14.7 s; up to 4.6 x), in the deep squat's stances at 6.2-6.9 s whose
  targets are out of reach (knee, hip pitch, ankle up to 5.6 x) and at its one-frame swings
  6.77-6.96 s (up to 6.9 x). Talos walk (5): the knee in the double support before a lift-off
  (1.02-1.17 x). G1 modern (10): hip yaw / roll at the same three re-footings (1.1-1.3 x); G1
  salsa (10): the one-frame swings at 6.77 / 6.89 s (hip roll, knee, ankle pitch up to 1.9 x)
  and three single frames with out-of-reach swing targets (11.0-11.8 s).
* Off by default (measured no better): ``smooth_pelvis_hz`` (a low-pass of the final pelvis),
  ``pelvis_fix_max_up_m`` (no raising in the fix).
* Off by default, but better together (the walk and g1 presets', config/presets/): ``heel_rise_s``
  (the trailing sole pivots on its toe edge before a lift-off, :func:`heel_rise`),
  ``swing_lift_sunk_soles``, ``swing_clearance_m`` (a smooth mid-swing lift) and
  ``max_step_forward`` 0.5. Measured at commit 9d68883 with a 0.04 m clearance: mean planned
  inside over 90-120 Hz G1 modern 89.8 -> 92.1 %, salsa 69.7 -> 74.1 %, walk 96.3 -> 99.7 %,
  Talos within -0.4..+0.7; every median fall later (G1 walk 0.74 -> 2.38 s). Not adopted: on the
  whole salsa's deep squat (6.83-6.94 s, a one-frame re-footing) a stance sole then slides 20 mm
  (G1) / 14 mm (Talos), over issue 5's 5 mm bound, and the option values that keep it under are
  scattered (README, "What still fails"); and together they take the G1 conversion at 120 Hz
  from 1232 to 736 frames/s (the g1 preset's header).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import pinocchio as pin

from .chain_batch import (
    batch_chain,
    box_ls,
    exp3,
    log3,
    skew,
    solve_pose,
    solve_pose_one,
)
from .filters import lowpass, rate_limited_path
from .footprint import FEET, Footprint
from .nearest_rotation import nearest_rotations
from .robot_model import RobotModel, as_se3, rot_z
from .rowwise import row_max_abs
from .second_core import beside
from .support_polygon import lowest_corner_z

# --------------------------------------------------------------------------------------------
# Leg inverse kinematics
# --------------------------------------------------------------------------------------------


REACHED_POS_M, REACHED_ROT_RAD = 1e-3, 1e-2  # a stance sole this close to its target counts as met
SWING_LOW_TOL = 0.005  # m: a swing sole this far below its target gets the swing_rot_weight re-solve
LIFT_MAX_IK_MISS_M = 0.02  # m: swing frames whose IK missed the target by more are not lifted
ROT_WEIGHT = 0.3  # m per rad in the leg IK: unreachable poses give up orientation before position
CONTINUITY = 0.02  # m per rad: how much better a restarted (far-away) leg solution must be
BRANCH_JUMP = 0.1  # rad at 100 Hz: a batched leg solution this far from the previous frame's is re-solved warm-started


def branch_jump(rate_hz: float | None) -> float:
    """BRANCH_JUMP for a frame rate: a joint moves further between frames at lower rates (at
    30 Hz the dance's legs move 0.1 rad per frame without changing IK branch)."""
    return BRANCH_JUMP * max(1.0, 100.0 / rate_hz) if rate_hz else BRANCH_JUMP
# per m and per rad: the pull of a slowed pelvis back to the plan (limit_leg_velocities); weak, so
# a lag of 1 rad weighs as much as 2 mm of stance-sole error (0.05, the pelvis fix's, let the
# Talos pirouette's stance soles slide 50 mm for a pelvis 1 rad behind)
SLOWED_PELVIS_WEIGHT = 0.002
LANDING_JUMP = (0.005, 0.02)  # m, rad: the most a landing may move a slowed pelvis in one frame
# ... and of a slowed swing sole to its target, weaker still: the pelvis keeps to the plan and the
# swing lags (at 0.05 the one-frame re-footings of the CMU pirouette moved the G1 pelvis 5 cm and
# 0.19 rad for a frame, towards the swing target: planned ZMP inside 91.5 -> 82.3 %)
SLOWED_SWING_WEIGHT = 0.0005
HEADING_FOLLOWED_RAD = 0.02  # a pelvis heading this close to the actor's counts as followed
BATCH_ITER = 10  # LM iterations of the batched first pass (reachable targets take 3-7 from the initial pose)
SMALL_BATCH = 24  # frames: fewer are solved one by one (a batch's fixed cost per iteration is ~25 frames' work)


@dataclass
class IKInfo:
    position_error: float  # m
    rotation_error: float  # rad
    iterations: int
    reachable: bool


def _chain_pose_ik(chain, key: str, p_t: np.ndarray, R_t: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   tol_pos: float, tol_rot: float, max_iter: int, damping: float, rot_weight: float | None = None):
    """chain_batch.solve_pose_one (Levenberg-Marquardt for the 6D pose of one frame, root-frame
    target) on the chain's BatchChain, orientation weight ROT_WEIGHT unless given; returns
    ``(q, position error, rotation error, iterations)``. The chain's own cached forward
    kinematics are left alone (its users call ``chain.fk``)."""
    return solve_pose_one(batch_chain(chain), key, p_t, R_t, q, lo, hi, tol_pos, tol_rot, max_iter, damping,
                          ROT_WEIGHT if rot_weight is None else float(rot_weight))


def leg_ik(robot: RobotModel, pelvis_pose, foot_pose, foot: str, q_seed=None, *, tol_pos: float = 1e-4,
           tol_rot: float = 1e-3, max_iter: int = 30, damping: float = 1e-8, return_info: bool = False):
    """Leg joint angles (6,) in hip->ankle order putting the SOLE CENTRE of ``foot`` at ``foot_pose``
    with the pelvis (base) at ``pelvis_pose``. Poses: (pos, R) tuples, pin.SE3 or 4x4 matrices.

    ``q_seed``: leg angles to start from (warm start; default the initial pose). The result is
    always inside the joint limits; ``return_info=True`` returns ``(q, IKInfo)`` whose ``reachable``
    is False when the pose could not be met within tol (the caller counts these).
    """
    chain = robot.leg_chain(foot)
    P = as_se3(pelvis_pose)
    F = as_se3(foot_pose)
    T = P.actInv(F)
    home = robot.q_joints_initial()[chain.idx]
    seed = home if q_seed is None else np.asarray(q_seed, float)
    q, ep, er, it = _chain_pose_ik(chain, "sole", T.translation, T.rotation, seed, chain.q_lower, chain.q_upper,
                                   tol_pos, tol_rot, max_iter, damping)
    if (ep > 10 * tol_pos or er > 10 * tol_rot) and q_seed is not None:  # trapped: restart from home
        q2, ep2, er2, it2 = _chain_pose_ik(chain, "sole", T.translation, T.rotation, home, chain.q_lower,
                                           chain.q_upper, tol_pos, tol_rot, max_iter, damping)
        if ep2 + ROT_WEIGHT * er2 < ep + ROT_WEIGHT * er:
            q, ep, er, it = q2, ep2, er2, it + it2
    if return_info:
        return q, IKInfo(ep, er, it, bool(ep < 10 * tol_pos and er < 10 * tol_rot))
    return q


def _sole_targets(pelvis_pos, pelvis_R, foot_pos, foot_R) -> tuple[np.ndarray, np.ndarray]:
    """Sole targets in the pelvis frame, (T,3) and (T,3,3)."""
    RpT = np.swapaxes(np.asarray(pelvis_R, float), 1, 2)
    return np.einsum("tij,tj->ti", RpT, np.asarray(foot_pos, float) - pelvis_pos), RpT @ foot_R


def leg_ik_trajectory(robot: RobotModel, pelvis_pos: np.ndarray, pelvis_R: np.ndarray, foot_pos: np.ndarray,
                      foot_R: np.ndarray, foot: str, q_seed=None, *, tol_pos: float = 1e-4, tol_rot: float = 1e-3,
                      max_iter: int = 30, warm_iter: int = 8, restart_pos: float = 0.005,
                      restart_mask: np.ndarray | None = None, swing_rot_weight: float | None = None,
                      q_init: np.ndarray | None = None, batched: bool = True, rate_hz: float | None = None):
    """Leg IK over a trajectory (T frames), warm-started frame to frame.

    Returns ``(q (T,6), position_error (T,), rotation_error (T,), reachable (T,) bool)``. A frame
    whose position error stays above ``restart_pos`` is re-solved from the initial pose and from
    the previous frame's angles (the best kept): this escapes traps such as a knee at its limit.
    ``restart_mask`` (T,) limits restarts to some frames (the mapping: stance frames, where the
    foot must be met; a swing foot prefers continuity). ``swing_rot_weight`` (m/rad; None: off):
    a frame outside ``restart_mask`` (swing) whose sole ends more than SWING_LOW_TOL below its
    target (unreachable) is re-solved with this orientation weight, kept if the sole sinks less
    (an unreachable swing foot gives up its orientation before its height above the floor); these
    re-solves run together after the warm-started pass, so the next frames are warm-started from
    the plain solution (a frame-by-frame re-solve cost ~0.3 s on the modern dance).

    ``batched`` (default): first all frames at once (chain_batch.solve_pose, BATCH_ITER
    iterations), each from its row of ``q_init`` (T, 6) (e.g. a previous pass's solution; default
    the initial pose, frame 0 from ``q_seed``). A reachable target's solution does not depend on
    the seed, so a frame that pass puts on target keeps it, unless its angles jump by more than
    branch_jump(rate_hz) from the frame before (another IK branch). Only the other frames take the
    sequential path above, warm-started from the frame before: where the target is out of reach
    the result depends on the warm start (the nearest reachable pose near it), which no batch can
    give. ``batched=False``: every frame sequentially (the reference the benches compare with).
    """
    chain = robot.leg_chain(foot)
    Tn = len(pelvis_pos)
    q_home = robot.q_joints_initial()[chain.idx]
    q_seed = q_home if q_seed is None else np.asarray(q_seed, float)
    targets = _sole_targets(pelvis_pos, pelvis_R, foot_pos, foot_R)
    first = restart = None
    if batched and Tn:
        seeds = np.tile(q_home, (Tn, 1)) if q_init is None else np.array(q_init, float)
        if q_init is None:
            seeds[0] = q_seed
        q, ep, er = _pose_ik_frames(chain, *targets, seeds, tol_pos, tol_rot, min(BATCH_ITER, max_iter), ROT_WEIGHT)
        on_target = (ep < 10 * tol_pos) & (er < 10 * tol_rot)
        first = (q, ep, er, on_target)
        # the restarts from the initial pose the sequential path may need, solved together (a few:
        # left to the sequential path, which solves only those it needs)
        may = np.flatnonzero(~on_target if restart_mask is None else ~on_target & restart_mask)
        restart = {}
        if len(may) >= SMALL_BATCH:
            q2, ep2, er2 = _pose_ik_frames(chain, targets[0][may], targets[1][may], np.tile(q_home, (len(may), 1)),
                                           tol_pos, tol_rot, max_iter, ROT_WEIGHT)
            restart = {t: (q2[i], ep2[i], er2[i]) for i, t in enumerate(may)}
    out, ep, er = _leg_ik_sequential(chain, q_home, q_seed, targets, pelvis_R, tol_pos=tol_pos, tol_rot=tol_rot,
                                     max_iter=max_iter, warm_iter=warm_iter, restart_pos=restart_pos,
                                     restart_mask=restart_mask, swing_rot_weight=swing_rot_weight, first=first,
                                     restart=restart, jump=branch_jump(rate_hz))
    reachable = (ep < 10 * tol_pos) & (er < 10 * tol_rot)
    return out, ep, er, reachable


def _pose_ik_frames(chain, p_t: np.ndarray, R_t: np.ndarray, q0: np.ndarray, tol_pos: float, tol_rot: float,
                    max_iter: int, rot_weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, position error, rotation error) of the sole pose IK of frames (root-frame targets) from
    seeds ``q0``: chain_batch.solve_pose, or for fewer than SMALL_BATCH frames _chain_pose_ik frame
    by frame (the same iteration, without a batch's fixed cost per iteration)."""
    lo, hi = chain.q_lower, chain.q_upper
    if len(p_t) >= SMALL_BATCH:
        q, ep, er, _ = solve_pose(batch_chain(chain), "sole", p_t, R_t, q0, lo, hi, tol_pos, tol_rot, max_iter, 1e-8,
                                  rot_weight)
        return q, ep, er
    q, ep, er = np.empty((len(p_t), chain.n)), np.empty(len(p_t)), np.empty(len(p_t))
    for i in range(len(p_t)):
        q[i], ep[i], er[i], _ = _chain_pose_ik(chain, "sole", p_t[i], R_t[i], q0[i], lo, hi, tol_pos, tol_rot, max_iter,
                                              1e-8, rot_weight)
    return q, ep, er


def _leg_ik_sequential(chain, q_home, q, targets, pelvis_R, *, tol_pos, tol_rot, max_iter, warm_iter, restart_pos,
                       restart_mask, swing_rot_weight, first=None, restart=None, jump=BRANCH_JUMP):
    """leg_ik_trajectory's frame-after-frame path, each frame warm-started from the one before.
    ``first``: a batched pass's (q, ep, er, on_target), kept where on target and on the branch
    of the frame before; ``restart``: frame -> (q, ep, er) from the initial pose, solved already."""
    Tn = len(pelvis_R)
    out = np.empty((Tn, chain.n))
    ep = np.empty(Tn)
    er = np.empty(Tn)
    lo, hi = chain.q_lower, chain.q_upper
    sinking = {}  # swing frame -> how far its sole ends below the target (re-solved after the loop)
    kept = []  # frames that keep the batched pass's solution (written after the loop)
    if first is not None:
        on_target = first[3].tolist()
        # the branch check of a frame after a kept one, for all frames at once (most frames are kept)
        jump_from_kept = [np.inf] + row_max_abs(np.diff(first[0], axis=0)).tolist()
    for t in range(Tn):
        if first is not None and on_target[t]:
            after_kept = bool(kept) and kept[-1] == t - 1
            if (jump_from_kept[t] if after_kept else np.abs(first[0][t] - q).max()) <= jump:
                q = first[0][t]
                kept.append(t)
                continue
        Rp = pelvis_R[t]
        p_t, R_t = targets[0][t], targets[1][t]
        q_prev = q
        n_it = max_iter if t == 0 else warm_iter
        q, ep[t], er[t], it = _chain_pose_ik(chain, "sole", p_t, R_t, q, lo, hi, tol_pos, tol_rot, n_it, 1e-8)
        if ep[t] > 10 * tol_pos or er[t] > 10 * tol_rot:  # warm start not enough
            if it >= n_it - 1:  # ran out of iterations (not stalled): full effort
                q, ep[t], er[t], _ = _chain_pose_ik(chain, "sole", p_t, R_t, q, lo, hi, tol_pos, tol_rot, max_iter, 1e-8)
            if (swing_rot_weight is not None and restart_mask is not None and not restart_mask[t]
                    and ep[t] > SWING_LOW_TOL):
                chain.fk(q)
                sink = -float((Rp @ (chain.position("sole") - p_t))[2])
                if sink > SWING_LOW_TOL:
                    sinking[t] = sink
            if ep[t] > restart_pos and (restart_mask is None or restart_mask[t]):  # trapped (e.g. knee at a limit): restart
                if restart is not None and t in restart:
                    q2, ep2, er2 = restart[t]
                else:
                    q2, ep2, er2, _ = _chain_pose_ik(chain, "sole", p_t, R_t, q_home, lo, hi, tol_pos, tol_rot, max_iter,
                                                     1e-8)
                # a far-away solution must be clearly better: CONTINUITY m per rad of joint jump
                farther = float(np.max(np.abs(q2 - q_prev))) - float(np.max(np.abs(q - q_prev)))
                if ep2 + ROT_WEIGHT * er2 + CONTINUITY * farther < ep[t] + ROT_WEIGHT * er[t]:
                    q, ep[t], er[t] = q2, ep2, er2
                # never worse than holding the previous frame's angles
                _, ep3, er3, _ = _chain_pose_ik(chain, "sole", p_t, R_t, q_prev, lo, hi, tol_pos, tol_rot, 0, 1e-8)
                if ep3 + ROT_WEIGHT * er3 < ep[t] + ROT_WEIGHT * er[t]:
                    q, ep[t], er[t] = q_prev.copy(), ep3, er3
            if first is not None and first[3][t] and (ep[t] > 10 * tol_pos or er[t] > 10 * tol_rot):
                # the warm start missed a target the batched pass met (on another branch): a
                # reachable target is not given up for continuity (a swing frame is never
                # restarted, so it would stay trapped for the whole swing)
                q, ep[t], er[t] = first[0][t], first[1][t], first[2][t]
                sinking.pop(t, None)
        out[t] = q
    if kept:
        out[kept], ep[kept], er[kept] = first[0][kept], first[1][kept], first[2][kept]
    if sinking:
        _resolve_sinking_swing(chain, out, ep, er, targets, pelvis_R, sinking, tol_pos, tol_rot, max_iter,
                               swing_rot_weight)
    return out, ep, er


def _resolve_sinking_swing(chain, out, ep, er, targets, pelvis_R, sinking: dict, tol_pos, tol_rot, max_iter,
                           swing_rot_weight) -> None:
    """Unreachable swing soles that end BELOW their targets (into the floor): re-solved (in place)
    with the orientation weight ``swing_rot_weight``, so the leg gives up orientation first; a
    frame keeps the new pose if its sole then sinks less. All such frames in one batch, after the
    warm-started pass (whose chain of warm starts does not see the new poses)."""
    ts = np.fromiter(sinking, int, len(sinking))
    sink = np.fromiter(sinking.values(), float, len(sinking))
    p_t, R_t = targets[0][ts], targets[1][ts]
    q, ep_new, er_new = _pose_ik_frames(chain, p_t, R_t, out[ts], tol_pos, tol_rot, max_iter, swing_rot_weight)
    sink_new = -np.einsum("tj,tj->t", pelvis_R[ts][:, 2], batch_chain(chain).pose(q, "sole")[0] - p_t)
    better = sink_new < sink - 1e-3
    keep = ts[better]
    out[keep], ep[keep], er[keep] = q[better], ep_new[better], er_new[better]


def heel_rise(foot_pos: np.ndarray, foot_R: np.ndarray, own_idx: np.ndarray, other_idx: np.ndarray,
              human_R: np.ndarray, rate_hz: float, foot_length: float, window_s: float, max_angle: float,
              max_rate: float = np.inf) -> np.ndarray:
    """In place, one foot's stance frames: in the double support before each lift-off (the other
    foot down), over at most its last ``window_s``, the sole pivots about its toe edge up to the
    actor's heel-rise angle at the lift-off (pitch of the actor's foot below level, at most
    ``max_angle``, and at most what a smoothstep reaches in that double support with a peak pivot
    rate of ``max_rate``, rad/s), eased in by a smoothstep. Returns (T,) the pivot angle (rad, 0
    where flat).

    Not in the paper (its stance feet stay flat). With the foot flat, the trailing leg of a long
    stride straightens towards its full reach until the lift-off, its knee extending faster and
    faster, then reverses at once (FunctionalWalk, G1: 12 rad/s within 10 ms, a planned-ZMP spike
    of metres, and in MuJoCo a kick of the trailing leg that throws the robot forward). Only in
    double support: a single stance foot on its toe edge leaves no support area.

    Off by default (``heel_rise_s`` 0): measured (0.15 s, bench_real_clips) the walk's knee
    reversal goes and its plan's CoM stays with the simulated one through the first double
    support, but G1 FunctionalWalk falls at 0.80 s instead of 0.68 s only, the G1 modern dance
    at 2.27 s instead of 5.71 s, and the planned ZMP inside moves within -2..+5 % (salsa up,
    modern down)."""
    from .support_phases import runs

    T = len(own_idx)
    angle = np.zeros(T)
    n_max = int(round(window_s * rate_hz))
    toe = np.array([0.5 * foot_length, 0.0, 0.0])
    for a, b in runs(own_idx >= 0):
        if b >= T - 1 or n_max < 2:
            continue  # the clip ends in this stance: no lift-off
        start = b
        while start > a and b - start + 1 < n_max and other_idx[start - 1] >= 0:
            start -= 1
        if other_idx[start] < 0:
            continue  # no double support before this lift-off
        n = b - start + 1
        if n < 2:
            continue
        frames = np.arange(start, b + 1)
        # a smoothstep over n frames peaks at 1.5 x its mean rate
        target = float(np.clip(np.arcsin(np.clip(-human_R[b + 1, 2, 0], -1.0, 1.0)), 0.0,
                               min(max_angle, max_rate * n / rate_hz / 1.5)))
        theta = smoothstep((np.arange(n) + 1.0) / n) * target
        for t, th in zip(frames, theta):
            if th < 1e-4:
                continue
            c, s_ = np.cos(th), np.sin(th)
            R = foot_R[t] @ np.array([[c, 0.0, s_], [0.0, 1.0, 0.0], [-s_, 0.0, c]])
            toe_w = foot_pos[t] + foot_R[t] @ toe
            foot_pos[t] = toe_w - R @ toe
            foot_R[t] = R
            angle[t] = th
    return angle


def leg_max_reach(robot: RobotModel, foot: str) -> float:
    """Hip-centre to sole-centre distance with the leg stretched (all leg joints zero)."""
    chain = robot.leg_chain(foot)
    chain.fk(np.zeros(chain.n))
    return float(np.linalg.norm(chain.position("sole") - chain.position("hip")))


# --------------------------------------------------------------------------------------------
# Eqs. 2-5
# --------------------------------------------------------------------------------------------


def smoothstep(s: np.ndarray) -> np.ndarray:
    """Third-order blend 3s^2 - 2s^3 on [0, 1] (zero slope at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass
class LowerBodyOptions:
    k: tuple[float, float, float] | None = None  # (kx, ky, kz); None: l_robot / l_human for all
    hip_correction: bool = True  # account for the hip-distance difference laterally
    pelvis_max_percentile: float = 99.0  # r_init^human = this percentile of the pelvis height
    max_reach_fraction: float = 0.93  # of the stretched hip->sole distance; pelvis lowered beyond
    lowering_smooth_s: float = 0.3  # window for smoothing the pelvis lowering
    swing_min_height: float = 0.0  # swing soles are kept at least this high (m above the floor)
    heel_rise_s: float = 0.0  # in the double support before a lift-off, at most this long, the sole pivots about its toe edge as the actor's heel rises (0: off; see heel_rise)
    heel_rise_max_rad: float = 0.5
    heel_rise_max_rate: float = 4.0  # rad/s: peak pivot rate (a short double support gets a smaller heel rise)
    swing_corners_above_floor: bool = True  # a tilted swing sole is raised until its lowest corner is at swing_min_height
    swing_clearance_m: float | None = None  # (measured: no fewer falls, so off) mid-swing clearance of the sole's lowest point, added as a smooth bump (None/0: off)
    swing_fade: float = 0.25  # fraction of the swing over which the actor's path shape fades in/out
    swing_max_tilt: float | None = None  # rad: cap on the swing foot's tilt from horizontal (None: as the actor's)
    switch_blend_s: float = 0.2  # the support-foot weight of the pelvis mapping is smoothed over ~this time
    max_foot_yaw: float = 0.6  # |foot heading - pelvis heading| cap (rad), also capped by the leg's yaw joint (was 1.2: turned-out dance stances put the G1 ankle roll at its limit)
    foot_yaw_margin: float = 0.1  # rad kept from the yaw joint's limits
    swing_lowers_pelvis: bool = False  # the reach lowering serves swing feet too (was True; see the module doc)
    plan_pelvis_height: bool = False  # pelvis z planned inside the band the legs allow (pelvis_height); False: the max_reach_fraction lowering
    knee_margin: float = 0.25  # rad kept from the knee's straight and flexed limits by the planned height
    ankle_margin: float = 0.08  # rad kept from the ankle pitch/roll limits (stance feet) by the planned height
    pelvis_height_tol_m: float = 0.01  # planned height: deviation from Eqs. 3-5 weighted 1/this ...
    pelvis_height_accel_tol: float = 1.5  # ... its vertical acceleration 1/this (m/s^2)
    pelvis_fix: bool = True  # move the pelvis where a stance foot cannot be reached (counted)
    pelvis_fix_passes: int = 3
    pelvis_fix_weight: float = 0.05  # regularisation of the pelvis offset vs foot errors
    pelvis_fix_overshoot: float = 1.1  # applied offset / solved offset (margin for the smoothing)
    swing_weight_in_fix: float = 0.05
    pelvis_fix_max_m: float = 0.25  # largest pelvis offset one pass may apply
    pelvis_fix_rotation: bool = True  # the fix may also tilt/turn the pelvis
    pelvis_fix_rot_weight: float = 0.05  # regularisation of the pelvis rotation offset (per rad)
    pelvis_fix_max_rad: float = 0.35
    max_step_lateral: float | None = 0.5  # footprint offset from the other foot's: |lateral| <= hip distance + this x leg length (None: off)
    max_step_forward: float | None = 0.9  # ... |forward| <= this x leg length (None: off)
    min_pelvis_height_fraction: float | None = 0.8  # pelvis kept above this x the robot's initial pelvis height (smooth floor; None: off)
    min_pelvis_height_smooth_m: float = 0.02  # width of the smooth floor
    pelvis_fix_max_up_m: float | None = None  # cap on RAISING the pelvis in the fix (None: no cap); raising straightens the other knee
    stance_plant_rot_weight: float | None = 0.05  # m/rad: stance steps the legs cannot meet are re-solved with this orientation weight (the sole tilts instead of sliding); None: off
    swing_rot_weight: float | None = 0.05  # m/rad: sole-orientation weight of the SWING leg IK (stance: ROT_WEIGHT 0.3; None: the same); see the module doc
    pelvis_fix_pad_s: float = 0.15  # the offset ramps in and out over this time around the frames that need it
    # ---- post-IK smoothing (not in the paper; see the module docstring). None/0: off
    smooth_pelvis_hz: float | None = None  # zero-phase low-pass of the final pelvis (after the fix), legs re-solved (off: the fix window smoothing below does it)
    pre_smooth_pelvis_hz: float | None = 4.0  # zero-phase low-pass of the mapped pelvis (Eqs. 3-5 + lowering) before the leg IK
    pelvis_fix_smooth_s: float = 0.1  # Gaussian sigma of the pelvis-fix offsets (was 0.05 s: kinks of tens of rad/s^2)
    smooth_swing_hz: float | None = 2.0  # zero-phase low-pass of the swing legs' joint angles (stance frames untouched)
    smooth_swing_only_unreachable: bool = False  # True: only around swing frames whose target the leg cannot reach (a low-pass of every swing flattens short steps' foot clearance)
    smooth_swing_ramp_s: float = 0.2  # the swing angles are matched to the stance angles at lift-off / touch-down over this time
    swing_lift_sunk_soles: bool = False  # low-passed swing soles below the floor are raised back above it in Cartesian space (off: it costs planned ZMP; see _lift_sunk_swing_soles)
    swing_lift_sigma_s: float = 0.04  # Gaussian sigma (s) of the lift bump
    heading_rate_fraction: float | None = 0.8  # the pelvis heading, and a swing foot's relative to it, turn at most this x the hip yaw joint's velocity limit (None: off; see the module doc)
    short_stance_move_s: float | None = None  # e.g. 0.1: a stance this short the legs cannot meet is moved to where they put the sole (move_short_missed_stances; None: off, it costs planned ZMP)
    leg_velocity_fraction: float | None = 1.0  # leg joints held to this x their velocity limit, frame after frame, the pelvis re-solved so stance soles stay (limit_leg_velocities; None: off; see the module doc)
    heading_stance_band: bool = False  # ... and a planted foot's yaw joint range bounds the heading at every stance frame (off: measured worse on the salsa, see the module doc)


@dataclass
class HumanLowerBody:
    """Human lower-body inputs (world frame of the capture, z up)."""

    sole_pos: dict[str, np.ndarray]  # foot -> (T,3) sole centre
    foot_R: dict[str, np.ndarray]  # foot -> (T,3,3) x heel->toe, z up
    pelvis_pos: np.ndarray  # (T,3)
    pelvis_R: np.ndarray  # (T,3,3) x fwd, y left, z up
    leg_length: float  # m (hip->sole, same definition as RobotModel.leg_length)
    hip_distance: float  # m
    contact_points: dict[str, list[np.ndarray]] | None = None  # foot -> [(T,3) heel, (T,3) toe] for support detection


@dataclass
class LowerBodyResult:
    pelvis_pos: np.ndarray  # (T,3) after the reach fix (the base of the robot motion)
    pelvis_R: np.ndarray  # (T,3,3)
    pelvis_scaled: np.ndarray  # (T,3) Eqs. 3-5 as they are (actor_pelvis_scaled)
    foot_pos: dict[str, np.ndarray]  # sole centres (T,3)
    foot_R: dict[str, np.ndarray]
    footprints: list[Footprint]  # robot footprints (same frames as the human's)
    k: np.ndarray  # (3,)
    leg_q: dict[str, np.ndarray] = field(default_factory=dict)  # foot -> (T, 6)
    leg_position_error: dict[str, np.ndarray] = field(default_factory=dict)
    leg_rotation_error: dict[str, np.ndarray] = field(default_factory=dict)
    unreachable: dict[str, np.ndarray] = field(default_factory=dict)  # foot -> (T,) bool
    pelvis_lowered_frames: int = 0
    pelvis_lowered_max: float = 0.0  # m
    pelvis_band_empty_frames: int = 0  # frames where no pelvis height satisfies both legs' bounds
    swing_floor_clipped_frames: int = 0
    foot_yaw_clamped_footprints: int = 0  # footprints whose heading was limited w.r.t. the pelvis
    foot_yaw_clamped_frames: int = 0  # swing frames likewise
    swing_tilt_capped_frames: int = 0  # swing frames whose foot tilt was limited (swing_max_tilt)
    pelvis_fixed_frames: int = 0  # frames whose pelvis was moved so a stance foot is reachable
    pelvis_fix_max: float = 0.0  # m
    pelvis_fix_max_rot: float = 0.0  # rad
    pelvis_correction: np.ndarray | None = None  # (T,6) total offset (translation, rotation vector) of the pelvis fix
    step_clamped_footprints: int = 0  # footprints moved closer to the other foot (max_step_lateral / max_step_forward)
    squat_limited_frames: int = 0  # frames whose pelvis was kept above min_pelvis_height_fraction (actor squats deeper)
    squat_limited_max: float = 0.0  # m: the largest such raise
    swing_lifted_frames: int = 0  # swing frames whose low-passed sole was lifted back above the floor
    heel_rise_frames: int = 0  # stance frames whose sole pivots on its toe edge before a lift-off (heel_rise_s)
    stance_replanted_frames: int = 0  # stance frames re-solved position first (plant_stance_feet): the sole tilts there
    # where the hip yaw joints could not follow the actor's turning (heading_rate_fraction); (T,) bool masks
    heading_limited: np.ndarray | None = None  # the pelvis heading is off the actor's by more than HEADING_FOLLOWED_RAD
    heading_lag_max: float = 0.0  # rad: the largest such difference
    swing_yaw_limited: dict[str, np.ndarray] = field(default_factory=dict)  # foot -> swing heading slowed
    yaw_rate_infeasible: np.ndarray | None = None  # no heading within the rate and the planted feet's yaw ranges
    refoot_yaw_limited_footprints: int = 0  # footprints turned less than the actor's (too short a swing to turn)
    velocity_limited: np.ndarray | None = None  # (T,) bool: leg joints held to their speed, the pelvis re-solved (limit_leg_velocities)
    short_stances_moved: int = 0  # short footprints moved to where the legs put the sole (move_short_missed_stances)
    velocity_moved_footprints: int = 0  # footprints moved to where a slowed swing landed (limit_leg_velocities)


def rot_z_all(yaw: np.ndarray) -> np.ndarray:
    """(T,3,3) rotations about z by the angles (T,)."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((len(yaw), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def headings(R: np.ndarray) -> np.ndarray:
    """(T,) heading of the x axes of rotations (T,3,3) projected on the ground."""
    return np.arctan2(R[:, 1, 0], R[:, 0, 0])


def _rate_limited_swing_heading(Rs: np.ndarray, heading: np.ndarray, a: int, R0, R1, lim: tuple[float, float],
                                step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The swing foot rotations ``Rs`` (n,3,3) of frames a..a+n-1 turned about the vertical so that
    their heading relative to the pelvis ``heading`` (T,) changes by at most ``step`` per frame,
    from the lift-off footprint's (``R0``, frame a-1; None: free) to the landing one's (``R1``,
    frame a+n), inside ``lim`` (widened to those two). Returns (rotations, frames slowed (n,),
    frames where even that cannot meet the landing (n,))."""
    n = len(Rs)
    rel = _wrap(headings(Rs) - heading[a:a + n])
    ends = [None if R is None else float(_wrap(headings(R[None])[0] - heading[t])) for R, t in ((R0, a - 1), (R1, a + n))]
    known = [r for r in ends if r is not None]
    lo, hi = min([lim[0]] + known), max([lim[1]] + known)
    want = np.concatenate([[rel[0] if ends[0] is None else ends[0]], rel, [rel[-1] if ends[1] is None else ends[1]]])
    lower, upper = np.full(n + 2, lo), np.full(n + 2, hi)
    for k, r in ((0, ends[0]), (n + 1, ends[1])):
        if r is not None:
            lower[k] = upper[k] = r
    path, bad = rate_limited_path(want, lower, upper, step)
    turn = path[1:-1] - rel
    slowed = np.abs(path[1:-1] - np.clip(rel, lo, hi)) > 1e-6
    return np.einsum("tij,tjk->tik", rot_z_all(turn), Rs), slowed, bad[1:-1] | bad[0] | bad[-1]


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _local(yaw: float, v: np.ndarray) -> np.ndarray:
    return rot_z(yaw).T @ v


def map_footprints(human_fps: list[Footprint], k: np.ndarray, w_h: float, w_r: float, hip_correction: bool = True,
                   origin: np.ndarray | None = None, max_lateral: float | None = None,
                   max_forward: float | None = None, clamped: list | None = None) -> list[Footprint]:
    """Robot footprints from the human's (Eq. 2 applied to footprints, chained).

    ``max_lateral`` / ``max_forward`` (not in the paper; None: off): the offset of a footprint
    from its reference footprint of the other foot, in that footprint's heading frame, is limited
    to these (|lateral|, |forward|, m): the actors' splits and very wide squats are wider than a
    robot leg's roll range allows. Indices of limited footprints are appended to ``clamped``."""
    fps = sorted(human_fps, key=lambda f: (f.start_frame, f.foot))
    out: list[Footprint | None] = [None] * len(fps)
    for i, fp in enumerate(fps):
        # reference: the latest-started already-mapped footprint of the other foot that is down at
        # (or before) this one's start; else any previously mapped footprint
        ref = None
        for j in range(i - 1, -1, -1):
            if fps[j].foot != fp.foot and fps[j].start_frame <= fp.start_frame:
                ref = j
                break
        if ref is None:
            for j in range(i - 1, -1, -1):
                ref = j
                break
        if ref is None:
            pos = fp.position.copy() if origin is None else np.asarray(origin, float).copy()
            pos[2] = 0.0
            out[i] = Footprint(fp.foot, fp.start_frame, fp.end_frame, pos, fp.yaw)
            continue
        h_ref, r_ref = fps[ref], out[ref]
        d = _local(h_ref.yaw, fp.position - h_ref.position)
        d[2] = 0.0
        s = k * d
        if hip_correction and fp.foot != h_ref.foot:
            sgn = 1.0 if fp.foot == "left" else -1.0
            s[1] = k[1] * (d[1] - sgn * w_h) + sgn * w_r
        if fp.foot != h_ref.foot and (max_lateral is not None or max_forward is not None):
            s0 = s.copy()
            if max_lateral is not None:
                s[1] = float(np.clip(s[1], -max_lateral, max_lateral))
            if max_forward is not None:
                s[0] = float(np.clip(s[0], -max_forward, max_forward))
            if clamped is not None and np.any(np.abs(s - s0) > 1e-9):
                clamped.append(i)
        pos = r_ref.position + rot_z(r_ref.yaw) @ s
        pos[2] = 0.0
        out[i] = Footprint(fp.foot, fp.start_frame, fp.end_frame, pos, r_ref.yaw + (fp.yaw - h_ref.yaw))
    return [f for f in out if f is not None]


def _cap_tilt(R: np.ndarray, max_tilt: float) -> int:
    """In place: limit the angle between each foot's z axis and the vertical to ``max_tilt``,
    keeping the heading (the rotation is shortened about its tilt axis). Returns frames changed."""
    n = 0
    for j in range(len(R)):
        z = R[j][:, 2]
        tilt = float(np.arccos(np.clip(z[2], -1.0, 1.0)))
        if tilt > max_tilt:
            axis = np.cross(z, [0.0, 0.0, 1.0])
            na = np.linalg.norm(axis)
            if na > 1e-9:
                R[j] = pin.exp3(axis / na * (tilt - max_tilt)) @ R[j]
                n += 1
    return n


def _support_segments(fp_idx: dict[str, np.ndarray]) -> np.ndarray:
    """(T,) code: 1 left only, 2 right only, 3 both, 0 none."""
    return ((fp_idx["left"] >= 0) * 1 + (fp_idx["right"] >= 0) * 2).astype(int)


def _heading_and_footprint_yaws(human_fps: list[Footprint], actor_heading: np.ndarray, yaw_lim: dict,
                                yaw_joint_lim: dict, yaw_step: float, stance_band: bool = False):
    """Footprint headings and the robot's pelvis heading (T,), planned together (footprints in
    time order). A footprint turns relative to the mean pelvis heading of its stance as the actor's
    foot does, within ``yaw_lim``; with a finite ``yaw_step`` (rad per frame; not in the paper),
    three more rules, all because a hip yaw joint turns only so fast and so far: (1) the heading
    follows the actor's at most ``yaw_step`` per frame; (2) a re-footing (the CMU pirouette lifts
    a foot for 1-3 frames and sets it down turned) turns the foot relative to the pelvis only as
    far as the yaw joint gets in that swing; (3, with ``stance_band``) the foot's heading relative to the pelvis stays
    inside its yaw joint's range ``yaw_joint_lim`` at every frame of the stance (over the longest
    first part of it where that is possible), and a planted foot bounds the heading in turn. The
    heading is re-planned after each footprint, so the next one is placed relative to it.
    Returns (footprints, heading, frames whose bounds the rate cannot meet (T,) bool, footprints
    limited by ``yaw_lim``, footprints limited by rule 2)."""
    T = len(actor_heading)
    n_clamped = n_refoot = 0
    limited = np.isfinite(yaw_step)
    lo_band, hi_band = np.full(T, -np.inf), np.full(T, np.inf)
    heading = rate_limited_path(actor_heading, lo_band, hi_band, yaw_step)[0] if limited else actor_heading
    out, last_of = [], {}
    for fp in sorted(human_fps, key=lambda f: (f.start_frame, f.foot)):
        a, b = fp.start_frame, fp.end_frame
        # the circular mean heading of the stance, in the unwrapped heading's turn
        py = float(np.arctan2(np.mean(np.sin(heading[a:b + 1])), np.mean(np.cos(heading[a:b + 1]))))
        py = float(heading[a] + _wrap(py - heading[a]))
        rel = _wrap(fp.yaw - py)
        rel_c = float(np.clip(rel, *yaw_lim[fp.foot]))
        n_clamped += abs(rel_c - rel) > 1e-9
        yaw = py + rel_c
        prev = last_of.get(fp.foot)
        if limited and prev is not None:
            turn = heading[a] - heading[prev.end_frame]
            d = _wrap(yaw - prev.yaw - turn)
            reach = yaw_step * (a - prev.end_frame)
            if abs(d) > reach:
                yaw = prev.yaw + turn + float(np.clip(d, -reach, reach))
                n_refoot += 1
        if limited and stance_band:
            lo_j, hi_j = yaw_joint_lim[fp.foot]
            hmax, hmin = np.maximum.accumulate(heading[a:b + 1]), np.minimum.accumulate(heading[a:b + 1])
            n_ok = int(np.count_nonzero(hmax + lo_j <= hmin + hi_j))  # the longest feasible first part
            yaw = float(np.clip(py + _wrap(yaw - py), hmax[n_ok - 1] + lo_j, hmin[n_ok - 1] + hi_j))
            lo_band[a:b + 1] = np.maximum(lo_band[a:b + 1], yaw - hi_j)
            hi_band[a:b + 1] = np.minimum(hi_band[a:b + 1], yaw - lo_j)
            heading = rate_limited_path(actor_heading, lo_band, hi_band, yaw_step)[0]
        out.append(Footprint(fp.foot, a, b, fp.position.copy(), yaw))
        last_of[fp.foot] = out[-1]
    infeasible = rate_limited_path(actor_heading, lo_band, hi_band, yaw_step)[1] if limited else np.zeros(T, bool)
    return out, heading, infeasible, n_clamped, n_refoot


def _both_legs(solve, second_core: bool) -> dict:
    """foot -> ``solve(foot)`` for both feet. The legs' IK do not depend on each other, so with
    ``second_core`` the right leg is solved in a forked child meanwhile, where safe
    (second_core.py; the same result)."""
    with beside(solve, "right", enabled=second_core) as right:
        left = solve("left")
        return {"left": left, "right": right.result()}


def map_lower_body(human: HumanLowerBody, human_fps: list[Footprint], robot: RobotModel, rate_hz: float,
                   options: LowerBodyOptions | None = None, solve_ik: bool = True,
                   second_core: bool = False) -> LowerBodyResult:
    """Robot pelvis and sole trajectories (Eqs. 2-5) and, if ``solve_ik``, the leg joint angles
    (``second_core``: the two legs side by side, _both_legs)."""
    o = options or LowerBodyOptions()
    T = len(human.pelvis_pos)
    k_default = robot.leg_length / human.leg_length
    k = np.array(o.k if o.k is not None else (k_default,) * 3, float)
    w_h, w_r = human.hip_distance, robot.hip_distance
    # foot headings relative to the pelvis within what the robot's hip yaw allows
    pel_yaw_actor = np.unwrap(np.arctan2(human.pelvis_R[:, 1, 0], human.pelvis_R[:, 0, 0]))
    yaw_lim, yaw_joint_lim = {}, {}
    for f in FEET:
        lo, hi = robot.leg_yaw_range(f)
        yaw_lim[f] = (max(lo + o.foot_yaw_margin, -o.max_foot_yaw), min(hi - o.foot_yaw_margin, o.max_foot_yaw))
        yaw_joint_lim[f] = (lo + o.foot_yaw_margin, hi - o.foot_yaw_margin)
    yaw_step = np.inf  # rad per frame the heading of the pelvis, and of a swing foot relative to it, may change
    if o.heading_rate_fraction:
        yaw_step = o.heading_rate_fraction * min(robot.leg_yaw_speed(f) for f in FEET) / rate_hz
    h_fps, pel_yaw, heading_infeasible, n_fp_clamped, n_refoot_limited = _heading_and_footprint_yaws(
        human_fps, pel_yaw_actor, yaw_lim, yaw_joint_lim, yaw_step, o.heading_stance_band)
    human_fps = h_fps
    fp_clamped: list = []
    r_fps = map_footprints(human_fps, k, w_h, w_r, o.hip_correction,
                           max_lateral=None if o.max_step_lateral is None else w_r + o.max_step_lateral * robot.leg_length,
                           max_forward=None if o.max_step_forward is None else o.max_step_forward * robot.leg_length,
                           clamped=fp_clamped)
    fp_idx = {f: np.full(T, -1, int) for f in FEET}
    for i, fp in enumerate(h_fps):
        fp_idx[fp.foot][fp.start_frame:fp.end_frame + 1] = i
    seg = _support_segments(fp_idx)
    if np.any(seg == 0):
        bad = np.flatnonzero(seg == 0)
        from .errors import InputError
        raise InputError(f"{len(bad)} frames without a support foot (flight) reached the lower-body mapping", None, int(bad[0]))

    # ---- pelvis relative to each active footprint (Eqs. 3-5)
    floor_h = {f: np.median([fp.position[2] for fp in h_fps if fp.foot == f]) if any(fp.foot == f for fp in h_fps)
               else 0.0 for f in FEET}
    floor_all = float(np.mean(list(floor_h.values())))
    rz_h = human.pelvis_pos[:, 2] - floor_all
    r_init_h = float(np.percentile(rz_h, o.pelvis_max_percentile))
    r_init_r = robot.pelvis_height_initial
    pel_z = k[2] * (rz_h - r_init_h) + r_init_r
    squat_limited, squat_max = 0, 0.0
    if o.min_pelvis_height_fraction:
        # not in the paper: the actor's deep squats (salsa 5.5-7.5 s: pelvis at 40 % of standing)
        # are beyond the robot's knee/ankle ranges with the feet flat; the pelvis descent is limited
        # to this fraction of the initial height by a smooth (C-infinity) floor, counted in the notes
        z_floor = o.min_pelvis_height_fraction * r_init_r
        wdt = max(o.min_pelvis_height_smooth_m, 1e-6)
        z_new = z_floor + wdt * np.logaddexp(0.0, (pel_z - z_floor) / wdt)
        z_new = np.maximum(z_new, pel_z)
        squat_limited = int(np.count_nonzero(z_new - pel_z > 1e-3))
        squat_max = float(np.max(z_new - pel_z)) if T else 0.0
        pel_z = z_new

    def pelvis_via(foot: str) -> np.ndarray:
        """Pelvis xy mapped relative to this foot's footprint: the active one in stance; in swing
        a smoothstep blend from the footprint it left to the one it lands on (continuous)."""
        out = np.full((T, 2), np.nan)
        idx = fp_idx[foot]
        sgn = 1.0 if foot == "left" else -1.0

        def mapped(i, frames):
            hf, rf = h_fps[i], r_fps[i]
            c, s_ = np.cos(hf.yaw), np.sin(hf.yaw)
            d = human.pelvis_pos[frames, :2] - hf.position[:2]
            lx, ly = c * d[:, 0] + s_ * d[:, 1], -s_ * d[:, 0] + c * d[:, 1]
            rx = k[0] * lx
            ry = k[1] * (ly + sgn * w_h / 2) - sgn * w_r / 2 if o.hip_correction else k[1] * ly
            cr, sr = np.cos(rf.yaw), np.sin(rf.yaw)
            return np.column_stack([rf.position[0] + cr * rx - sr * ry, rf.position[1] + sr * rx + cr * ry])

        if not np.any(idx >= 0):
            return out
        for i in np.unique(idx[idx >= 0]):
            frames = np.flatnonzero(idx == i)
            out[frames] = mapped(i, frames)
        from .support_phases import runs as _runs
        for a, b in _runs(idx < 0):
            frames = np.arange(a, b + 1)
            ip = idx[a - 1] if a > 0 else -1
            inx = idx[b + 1] if b < T - 1 else -1
            if ip >= 0 and inx >= 0:
                s_ = smoothstep((np.arange(len(frames)) + 1.0) / (len(frames) + 1.0))[:, None]
                out[frames] = (1 - s_) * mapped(ip, frames) + s_ * mapped(inx, frames)
            else:
                out[frames] = mapped(ip if ip >= 0 else inx, frames)
        return out

    via = {f: pelvis_via(f) for f in FEET}
    # weight of the left-foot mapping: 1 in left single support, 0 in right, smoothstep from the
    # previous to the next support foot in double support; then smoothed in time so that quick
    # alternations (short double supports, single -> single switches) do not jerk the pelvis
    from .support_phases import runs
    wl = np.where(seg == 1, 1.0, 0.0)
    for a, b in runs(seg == 3):
        prev = {1: "left", 2: "right"}.get(int(seg[a - 1])) if a > 0 else None
        nxt = {1: "left", 2: "right"}.get(int(seg[b + 1])) if b < T - 1 else None
        n = b - a + 1
        s = smoothstep((np.arange(n) + 0.5) / n)
        w_left_start = 0.5 if prev is None else (1.0 if prev == "left" else 0.0)
        w_left_end = 0.5 if nxt is None else (1.0 if nxt == "left" else 0.0)
        wl[a:b + 1] = (1 - s) * w_left_start + s * w_left_end
    if o.switch_blend_s > 0:
        from scipy.ndimage import gaussian_filter1d
        wl = np.clip(gaussian_filter1d(wl, sigma=max(0.5, 0.5 * o.switch_blend_s * rate_hz / 2.0), mode="nearest"), 0.0, 1.0)
    if np.any(np.isnan(via["left"])):
        wl = np.where(np.isnan(via["left"][:, 0]), 0.0, wl)
    if np.any(np.isnan(via["right"])):
        wl = np.where(np.isnan(via["right"][:, 0]), 1.0, wl)
    pel_xy = wl[:, None] * np.nan_to_num(via["left"]) + (1 - wl[:, None]) * np.nan_to_num(via["right"])
    pelvis_scaled = np.column_stack([pel_xy, pel_z])

    # ---- feet (Eq. 2 for the swing foot, fixed footprints in stance)
    foot_pos = {f: np.empty((T, 3)) for f in FEET}
    foot_R = {f: np.empty((T, 3, 3)) for f in FEET}
    clipped = 0
    yaw_clamped = 0
    tilt_capped = 0
    heel_rise_frames = 0
    swing_yaw_limited = {f: np.zeros(T, bool) for f in FEET}
    for f in FEET:
        other = "right" if f == "left" else "left"
        idx = fp_idx[f]
        for i in np.unique(idx[idx >= 0]):
            frames = np.flatnonzero(idx == i)
            foot_pos[f][frames] = r_fps[i].position
            foot_R[f][frames] = rot_z(r_fps[i].yaw)
        if o.heel_rise_s > 0:
            angle = heel_rise(foot_pos[f], foot_R[f], idx, fp_idx[other], human.foot_R[f], rate_hz,
                              robot.foot_length, o.heel_rise_s, o.heel_rise_max_rad, o.heel_rise_max_rate)
            heel_rise_frames += int(np.count_nonzero(angle))
        sgn = 1.0 if f == "left" else -1.0
        for a, b in runs(idx < 0):
            frames = np.arange(a, b + 1)
            oi = fp_idx[other][frames]
            raw = np.empty((len(frames), 3))
            for u in np.unique(oi):
                sel = oi == u
                hf, rf = h_fps[u], r_fps[u]
                d = (human.sole_pos[f][frames[sel]] - hf.position) @ rot_z(hf.yaw)  # rows: local coords
                sc = d * k
                if o.hip_correction:
                    sc[:, 1] = k[1] * (d[:, 1] - sgn * w_h) + sgn * w_r
                raw[sel] = rf.position + sc @ rot_z(rf.yaw).T
            raw[:, 2] = k[2] * (human.sole_pos[f][frames, 2] - floor_h[f])
            Rh = human.foot_R[f][frames].copy()
            fy = np.arctan2(Rh[:, 1, 0], Rh[:, 0, 0])
            rel = _wrap(fy - pel_yaw[frames])
            rel_c = np.clip(rel, *yaw_lim[f])
            fix = np.abs(rel_c - rel) > 1e-9
            if fix.any():
                yaw_clamped += int(fix.sum())
                for j in np.flatnonzero(fix):
                    Rh[j] = rot_z(rel_c[j] - rel[j]) @ Rh[j]
            # from footprint to footprint: the base path goes from the previous footprint to the
            # next one (smoothstep, zero end velocity); the actor's deviation from ITS straight
            # path between its own swing ends is added, faded in and out at both ends, so the
            # robot foot leaves and lands with zero velocity (the actor's is not zero where the
            # contact hysteresis releases it). A min-jerk base path (zero end acceleration too) was
            # measured and dropped (with the active-set leg IK of commit 1d35b4f): mean planned
            # inside over 90-120 Hz G1 walk 96.6 -> 93.2 %, modern 91.2 -> 92.1 %, salsa
            # 69.2 -> 69.4 %; the salsa still falls at 1.98 s
            n = len(frames)
            tau = (np.arange(n) + 1.0) / (n + 1.0)
            s = smoothstep(tau)
            fade = smoothstep(np.minimum(tau, 1.0 - tau) / max(o.swing_fade, 1e-6))
            has0, has1 = a > 0, b < T - 1
            P0 = foot_pos[f][a - 1] if has0 else None
            P1 = foot_pos[f][b + 1] if has1 else None
            R0 = foot_R[f][a - 1] if has0 else None
            R1 = foot_R[f][b + 1] if has1 else None
            if not has0 and not has1:  # whole clip in swing for this foot: raw mapping
                pos, Rs = raw, Rh
            elif not has0:  # clip starts in swing: the raw path, shifted rigidly onto the landing
                pos = raw + (P1 - raw[-1])
                Rs = np.einsum("ij,tjk->tik", R1 @ Rh[-1].T, Rh)
            elif not has1:  # clip ends in swing: shifted rigidly from the last footprint
                pos = raw + (P0 - raw[0])
                Rs = np.einsum("ij,tjk->tik", R0 @ Rh[0].T, Rh)
            else:
                line_h = (1 - s)[:, None] * raw[0] + s[:, None] * raw[-1]
                pos = (1 - s)[:, None] * P0 + s[:, None] * P1 + fade[:, None] * (raw - line_h)
                Rs = np.empty_like(Rh)
                dR = pin.log3(R1 @ R0.T)
                dRh = pin.log3(Rh[-1] @ Rh[0].T)
                for j in range(n):
                    base = pin.exp3(s[j] * dR) @ R0
                    line = pin.exp3(s[j] * dRh) @ Rh[0]
                    Rs[j] = pin.exp3(fade[j] * pin.log3(Rh[j] @ line.T)) @ base
            if o.swing_max_tilt is not None:
                Rs = np.array(Rs, float)
                tilted = _cap_tilt(Rs, o.swing_max_tilt)
                tilt_capped += tilted
            if np.isfinite(yaw_step) and has0 and has1:
                Rs, swing_yaw_limited[f][frames], bad = _rate_limited_swing_heading(Rs, pel_yaw, a, R0, R1, yaw_lim[f],
                                                                                   yaw_step)
                heading_infeasible[frames] |= bad
            pos = np.array(pos, float)
            if o.swing_clearance_m and has0 and has1:
                # not in the paper: a smooth lift (zero height and velocity at both contacts) so the
                # swing sole clears the floor even where the actor barely lifts it (scraping
                # swing feet trip the simulated robot); the sole's lowest point (tilted foot) counts
                bump = 0.5 * (1.0 - np.cos(2.0 * np.pi * tau))
                lowest = lowest_corner_z(pos, Rs, robot.foot_length, robot.foot_width)
                pos[:, 2] += bump * np.maximum(o.swing_clearance_m - np.maximum(lowest, 0.0), 0.0)
            if o.swing_corners_above_floor:
                # not in the paper: the actor's foot pitch near a contact (toe-off, heel strike) put
                # a sole corner of the robot's flat-soled foot under the floor while its centre
                # stayed above (FunctionalWalk, G1: 305 of 438 frames more than 5 mm under)
                pos[:, 2] += np.maximum(o.swing_min_height - lowest_corner_z(pos, Rs, robot.foot_length, robot.foot_width), 0.0)
            low = pos[:, 2] < o.swing_min_height
            clipped += int(low.sum())
            pos[low, 2] = o.swing_min_height
            foot_pos[f][frames] = pos
            foot_R[f][frames] = Rs

    # the actor's pelvis orientation turned about the vertical onto the robot's heading
    pelvis_R = np.einsum("tij,tjk->tik", rot_z_all(pel_yaw - pel_yaw_actor), np.asarray(human.pelvis_R, float))
    stance = {f: fp_idx[f] >= 0 for f in FEET}
    if o.plan_pelvis_height:
        pel, pelvis_R, need, band_empty = _planned_pelvis(robot, pelvis_scaled, pelvis_R, foot_pos, foot_R, stance,
                                                          rate_hz, o)
    else:
        pel, pelvis_R, need = _reach_lowered_pelvis(robot, pelvis_scaled, pelvis_R, foot_pos, rate_hz, o,
                                                    None if o.swing_lowers_pelvis else stance)
        band_empty = 0
    lowered = int(np.count_nonzero(need > 1e-3))
    res = LowerBodyResult(pel, pelvis_R, pelvis_scaled, foot_pos, foot_R, r_fps, k,
                          pelvis_lowered_frames=lowered, pelvis_lowered_max=float(max(need.max(), 0.0)) if T else 0.0,
                          pelvis_band_empty_frames=band_empty,
                          swing_floor_clipped_frames=clipped, foot_yaw_clamped_footprints=n_fp_clamped,
                          foot_yaw_clamped_frames=yaw_clamped, swing_tilt_capped_frames=tilt_capped,
                          squat_limited_frames=squat_limited, squat_limited_max=squat_max,
                          step_clamped_footprints=len(fp_clamped),
                          heading_limited=np.abs(pel_yaw - pel_yaw_actor) > HEADING_FOLLOWED_RAD,
                          heading_lag_max=float(np.max(np.abs(pel_yaw - pel_yaw_actor), initial=0.0)),
                          swing_yaw_limited=swing_yaw_limited, yaw_rate_infeasible=heading_infeasible,
                          refoot_yaw_limited_footprints=n_refoot_limited, heel_rise_frames=heel_rise_frames)
    if solve_ik:
        def first_pass(f: str):
            return leg_ik_trajectory(robot, pel, pelvis_R, foot_pos[f], foot_R[f], f, restart_mask=stance[f],
                                     rate_hz=rate_hz, swing_rot_weight=o.swing_rot_weight)

        legs = _both_legs(first_pass, second_core)
        for f in FEET:
            q, ep, er, ok = legs[f]
            res.leg_q[f] = q
            res.leg_position_error[f] = ep
            res.leg_rotation_error[f] = er
            res.unreachable[f] = ~ok
        if o.pelvis_fix:
            for _ in range(o.pelvis_fix_passes):
                if not _pelvis_fix_pass(robot, res, stance, rate_hz, o, second_core):
                    break
            if o.pelvis_fix_smooth_s > 0.05 and _stance_bad(res, stance).any():
                # what the wide windows left: the original narrow (0.05 s) windows, stance feet first
                from dataclasses import replace as _replace
                o_narrow = _replace(o, pelvis_fix_smooth_s=0.05)
                for _ in range(o.pelvis_fix_passes):
                    if not _pelvis_fix_pass(robot, res, stance, rate_hz, o_narrow, second_core):
                        break
        if o.smooth_pelvis_hz or o.smooth_swing_hz:
            smooth_legs(robot, res, stance, rate_hz, o)
        if o.stance_plant_rot_weight is not None:
            res.stance_replanted_frames = plant_stance_feet(robot, res, fp_idx, o.stance_plant_rot_weight)
        if o.short_stance_move_s:
            res.short_stances_moved = move_short_missed_stances(robot, res, fp_idx, round(o.short_stance_move_s * rate_hz),
                                                                o.stance_plant_rot_weight or ROT_WEIGHT)
        if o.leg_velocity_fraction:
            res.velocity_limited, res.velocity_moved_footprints = limit_leg_velocities(
                robot, res, stance, fp_idx, rate_hz, o.leg_velocity_fraction, o)
    return res


def move_short_missed_stances(robot: RobotModel, res: LowerBodyResult, fp_idx: dict[str, np.ndarray], max_frames: int,
                              rot_weight: float, tol_pos: float = REACHED_POS_M) -> int:
    """In place: a footprint of at most ``max_frames`` whose sole the leg still misses by more than
    ``tol_pos`` is moved to where the leg puts the sole (mean sole position and heading over its
    frames, on its floor height) and its frames re-solved (orientation weight ``rot_weight``);
    kept where its largest slide and height from the footprint go down. Returns footprints moved."""
    moved = 0
    for f in FEET:
        chain = robot.leg_chain(f)
        bc = batch_chain(chain)
        idx = fp_idx[f]
        for i in np.unique(idx[(idx >= 0) & (res.leg_position_error[f] > tol_pos)]):
            ts = np.flatnonzero(idx == i)
            if len(ts) > max_frames:
                continue
            fp = res.footprints[i]

            def sole_errors(q, pos):
                p, R = bc.pose(q, "sole")
                pw = res.pelvis_pos[ts] + np.einsum("tij,tj->ti", res.pelvis_R[ts], p)
                return max(float(np.max(np.hypot(*(pw[:, :2] - pos[:2]).T))), float(np.max(np.abs(pw[:, 2] - pos[2])))), pw, res.pelvis_R[ts] @ R

            before, pw, Rw = sole_errors(res.leg_q[f][ts], fp.position)
            yaw = float(np.arctan2(np.mean(np.sin(headings(Rw))), np.mean(np.cos(headings(Rw)))))
            pos = np.array([pw[:, 0].mean(), pw[:, 1].mean(), fp.position[2]])
            p_t, R_t = _sole_targets(res.pelvis_pos[ts], res.pelvis_R[ts], np.tile(pos, (len(ts), 1)),
                                     np.tile(rot_z(yaw), (len(ts), 1, 1)))
            q, ep, er = _pose_ik_frames(chain, p_t, R_t, res.leg_q[f][ts], 1e-4, 1e-3, 30, rot_weight)
            after = sole_errors(q, pos)[0]
            if after < before - 1e-4:
                res.footprints[i] = Footprint(f, fp.start_frame, fp.end_frame, pos, yaw)
                res.foot_pos[f][ts], res.foot_R[f][ts] = pos, rot_z(yaw)
                res.leg_q[f][ts], res.leg_position_error[f][ts], res.leg_rotation_error[f][ts] = q, ep, er
                res.unreachable[f][ts] = ~((ep < REACHED_POS_M) & (er < REACHED_ROT_RAD))
                moved += 1
    return moved


def plant_stance_feet(robot: RobotModel, res: LowerBodyResult, fp_idx: dict[str, np.ndarray], rot_weight: float,
                      tol_pos: float = REACHED_POS_M) -> int:
    """In place: every stance step (footprint) with a frame whose sole the leg misses by more than
    ``tol_pos`` is re-solved with orientation weight ``rot_weight`` (m/rad), seeded from its angles;
    a frame keeps the new angles where its sole position error drops. Wide, deep salsa stances put
    the G1 ankle roll at its limit (+-0.26 rad): with the default weight the foot slid 77 mm, with
    this it stays on its footprint and tilts instead. The whole step is re-solved, not only its
    missed frames, so its angles stay continuous (a reachable frame's solution does not depend on
    the weight). Returns the number of frames changed."""
    changed = 0
    for f in FEET:
        idx = fp_idx[f]
        missed = (idx >= 0) & (res.leg_position_error[f] > tol_pos)
        steps = np.unique(idx[missed])
        if not len(steps):
            continue
        ts = np.flatnonzero(np.isin(idx, steps))
        chain = robot.leg_chain(f)
        p_t, R_t = _sole_targets(res.pelvis_pos[ts], res.pelvis_R[ts], res.foot_pos[f][ts], res.foot_R[f][ts])
        q, ep, er = _pose_ik_frames(chain, p_t, R_t, res.leg_q[f][ts], 1e-4, 1e-3, 30, rot_weight)
        better = ep < res.leg_position_error[f][ts] - 1e-5
        keep = ts[better]
        res.leg_q[f][keep] = q[better]
        res.leg_position_error[f][keep], res.leg_rotation_error[f][keep] = ep[better], er[better]
        res.unreachable[f][keep] = ~((ep[better] < REACHED_POS_M) & (er[better] < REACHED_ROT_RAD))
        changed += len(keep)
    return changed


def limit_leg_velocities(robot: RobotModel, res: LowerBodyResult, stance: dict[str, np.ndarray],
                         fp_idx: dict[str, np.ndarray], rate_hz: float, fraction: float,
                         o: LowerBodyOptions) -> tuple[np.ndarray, int]:
    """In place, frame after frame: where a leg joint would turn faster than ``fraction`` x its
    velocity limit, every leg joint is kept inside that speed's box around the frame before; the
    pelvis pose (an offset from the planned one, pulled back to it by SLOWED_PELVIS_WEIGHT) is
    solved with the planted legs (_joint_pelvis_solve, exact box solve) so that their soles stay
    where the planned angles put them; a swing leg takes its planned angles clipped to its box
    (it lags and catches up at the joints' speed). A landing sole the legs cannot put on its
    footprint without moving the pelvis more than LANDING_JUMP is solved as a swing one and its
    footprint moved to where it lands (flat, on its floor height, the sole's heading;
    ``res.footprints`` and the stance targets changed), so it does not slide onto it. Returns
    ((T,) bool: the frames slowed, footprints moved)."""
    chains = {f: robot.leg_chain(f) for f in FEET}
    batch = {f: batch_chain(chains[f]) for f in FEET}
    step = {f: fraction * chains[f].v_max / rate_hz for f in FEET}
    T = len(res.pelvis_pos)
    slowed = np.zeros(T, bool)
    moved_fp = {f: np.zeros(T, bool) for f in FEET}  # frames of moved footprints: their targets are not the plan's
    n_moved = 0
    x = np.zeros(6)

    def world_soles(pel_pos: np.ndarray, pel_R: np.ndarray, q: dict) -> dict:
        out = {}
        for f in FEET:
            p, R = batch[f].pose(q[f], "sole")
            out[f] = (pel_pos + np.einsum("tij,tj->ti", pel_R, p), pel_R @ R)
        return out

    def shifted(base: tuple, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pelvis pose ``base`` (pos, R) moved by the offset x (translation, rotation vector)."""
        return base[0] + x[:3], exp3(x[3:][None])[0] @ base[1]

    def soles_at(base: tuple, x: np.ndarray, q: dict) -> dict:
        p, R = shifted(base, x)
        return world_soles(p[None], R[None], q)

    # the soles where the planned angles put them (not the targets: where the plan misses a target,
    # the planned pose is what is kept wherever the speeds allow)
    planned = world_soles(res.pelvis_pos, res.pelvis_R, res.leg_q)

    def solve(t: int, base: tuple, x0: np.ndarray, seed: dict, box: dict, soft: tuple = ()):
        # a swing leg (and a landing one in ``soft``) takes its planned angles as far as its box
        # lets it (a joint-space rate limit: the swing keeps its shape and lags); the pelvis is
        # left to the stance soles and its pull to the plan
        planted = {f: stance[f][t] and f not in soft for f in FEET}
        box = {f: box[f] if planted[f] else (np.clip(res.leg_q[f][t:t + 1], *box[f]),) * 2 for f in FEET}
        seed = {f: np.clip(seed[f], *box[f]) for f in FEET}
        weights = {f: np.array([1.0 if planted[f] else 0.0]) for f in FEET}
        xs, qs = _joint_pelvis_solve(robot, base[0][None], base[1][None],
                                     {f: (planned[f][0][t:t + 1], planned[f][1][t:t + 1]) for f in FEET}, seed,
                                     weights, SLOWED_PELVIS_WEIGHT, SLOWED_PELVIS_WEIGHT, iters=60, x0=x0[None], q_bounds=box)
        return xs[0], qs

    for t in range(1, T):
        prev = {f: res.leg_q[f][t - 1] for f in FEET}
        if (not slowed[t - 1] and not any(moved_fp[f][t] for f in FEET)
                and all(np.all(np.abs(res.leg_q[f][t] - prev[f]) <= step[f]) for f in FEET)):
            continue
        box = {}
        for f in FEET:
            lo = np.maximum(chains[f].q_lower, prev[f] - step[f])
            box[f] = (np.minimum(lo, chains[f].q_upper)[None], np.minimum(chains[f].q_upper, prev[f] + step[f])[None])
        # a landing sole that the legs cannot put on its footprint without a jump of the pelvis
        # (LANDING_JUMP) is solved as a swing one: the footprint moves where it lands (a stance
        # target pulled the G1 pelvis 5 cm for a frame at the pirouette's one-frame re-footings)
        landing = tuple(f for f in FEET if stance[f][t] and fp_idx[f][t] != fp_idx[f][t - 1])
        seed = {f: np.clip(res.leg_q[f][t:t + 1], *box[f]) for f in FEET}
        base = (res.pelvis_pos[t].copy(), res.pelvis_R[t].copy())  # the planned pelvis of this frame
        x_try, qs = solve(t, base, x, seed, box)
        if landing:
            soles = soles_at(base, x_try, qs)
            met = all(np.linalg.norm(soles[f][0][0] - planned[f][0][t]) <= REACHED_POS_M for f in landing)
            if met and np.max(np.abs(x_try[:3] - x[:3])) < LANDING_JUMP[0] and np.max(np.abs(x_try[3:] - x[3:])) < LANDING_JUMP[1]:
                landing = ()
        if landing:
            x, qs = solve(t, base, x, seed, box, landing)
        else:
            x = x_try
        soles = soles_at(base, x, qs)
        landed_off = [f for f in landing if np.linalg.norm(soles[f][0][0] - planned[f][0][t]) > REACHED_POS_M]
        for f in landed_off:
            i = int(fp_idx[f][t])
            fp = res.footprints[i]
            frames = np.flatnonzero(fp_idx[f] == i)
            yaw = float(headings(soles[f][1])[0])
            pos = np.array([soles[f][0][0, 0], soles[f][0][0, 1], fp.position[2]])
            res.footprints[i] = Footprint(f, fp.start_frame, fp.end_frame, pos, yaw)
            res.foot_pos[f][frames] = pos
            res.foot_R[f][frames] = rot_z(yaw)
            planned[f][0][frames] = pos
            planned[f][1][frames] = rot_z(yaw)
            moved_fp[f][frames] = True
            n_moved += 1
        if landing:  # again, the landing soles onto their (moved) footprints (flat, on the floor)
            x, qs = solve(t, base, x, qs, box)
        moved = max(float(np.max(np.abs(qs[f][0] - res.leg_q[f][t]))) for f in FEET)
        slowed[t] = moved > 1e-5 or float(np.max(np.abs(x))) > 1e-5
        if not slowed[t]:
            x = np.zeros(6)
            continue
        res.pelvis_pos[t], res.pelvis_R[t] = shifted(base, x)
        for f in FEET:
            p_t, R_t = _sole_targets(res.pelvis_pos[t:t + 1], res.pelvis_R[t:t + 1], res.foot_pos[f][t:t + 1],
                                     res.foot_R[f][t:t + 1])
            p, R = batch[f].pose(qs[f], "sole")
            ep = float(np.linalg.norm(p_t - p))
            er = float(np.linalg.norm(log3(R_t @ np.swapaxes(R, 1, 2))))
            res.leg_q[f][t] = qs[f][0]
            res.leg_position_error[f][t], res.leg_rotation_error[f][t] = ep, er
            res.unreachable[f][t] = not (ep < REACHED_POS_M and er < REACHED_ROT_RAD)
    return slowed, n_moved


def _reach_lowered_pelvis(robot: RobotModel, pelvis_scaled: np.ndarray, pelvis_R: np.ndarray, foot_pos: dict,
                          rate_hz: float, o: LowerBodyOptions, only: dict | None = None):
    """The session-1 reach rule (``plan_pelvis_height=False``): lower the pelvis by a smoothed
    running maximum of what the hip->sole distance needs beyond ``max_reach_fraction``; with
    ``only`` (foot -> (T,) bool) only those frames of each leg count (the stance legs).
    Returns (pelvis (T,3), pelvis_R, lowering (T,))."""
    T = len(pelvis_scaled)
    pel = pelvis_scaled.copy()
    need = np.zeros(T)
    for f in FEET:
        dmax = o.max_reach_fraction * leg_max_reach(robot, f)
        chain = robot.leg_chain(f)
        chain.fk(np.zeros(chain.n))
        hip_local = chain.position("hip")
        hip = pel + np.einsum("tij,j->ti", pelvis_R, hip_local)
        v = foot_pos[f] - hip
        horiz2 = v[:, 0] ** 2 + v[:, 1] ** 2
        dist = np.sqrt(horiz2 + v[:, 2] ** 2)
        over = dist > dmax
        # lower so that |v + dz e_z| = dmax (v_z < 0): dz = -v_z - sqrt(dmax^2 - horiz2)
        vert_ok = np.sqrt(np.maximum(dmax ** 2 - horiz2, 0.0))
        if only is not None:
            over &= only[f]
        need = np.maximum(need, np.where(over, np.maximum(-v[:, 2] - vert_ok, 0.0), 0.0))
    if np.any(need > 1e-6):
        w = max(1, round(o.lowering_smooth_s * rate_hz))
        # running max then moving average: smooth and never less than needed
        from scipy.ndimage import gaussian_filter1d, maximum_filter1d
        need_s = gaussian_filter1d(maximum_filter1d(need, size=2 * w + 1, mode="nearest"), sigma=w / 3.0, mode="nearest")
        need_s = np.maximum(need_s, need)
        pel[:, 2] -= need_s
    if o.pre_smooth_pelvis_hz:
        pel = _lowpass(pel, rate_hz, o.pre_smooth_pelvis_hz)
        if np.any(need > 1e-6):  # the low-pass must not undo the lowering the reach needs
            pel[:, 2] = np.minimum(pel[:, 2], pelvis_scaled[:, 2] - need)
        pelvis_R = nearest_rotations(_lowpass(pelvis_R, rate_hz, o.pre_smooth_pelvis_hz))
    return pel, pelvis_R, need


def _planned_pelvis(robot: RobotModel, pelvis_scaled: np.ndarray, pelvis_R: np.ndarray, foot_pos: dict,
                    foot_R: dict, stance: dict, rate_hz: float, o: LowerBodyOptions):
    """Pelvis xy and orientation low-passed (``pre_smooth_pelvis_hz``), its height planned inside
    the band the legs allow (pelvis_height). Returns (pelvis, pelvis_R, lowering (T,) = desired -
    planned height (negative where raised), frames with an empty band)."""
    from .pelvis_height import height_band, plan_pelvis_height

    pel = pelvis_scaled.copy()
    if o.pre_smooth_pelvis_hz:
        pel = _lowpass(pel, rate_hz, o.pre_smooth_pelvis_hz)
        pelvis_R = nearest_rotations(_lowpass(pelvis_R, rate_hz, o.pre_smooth_pelvis_hz))
    z0 = robot.pelvis_height_initial
    band = height_band(robot, pel[:, :2], pelvis_R, foot_pos, foot_R, stance, (0.3 * z0, 1.15 * z0),
                       knee_margin=o.knee_margin, ankle_margin=o.ankle_margin)
    z, empty = plan_pelvis_height(pel[:, 2], band, rate_hz, position_tol_m=o.pelvis_height_tol_m,
                                  accel_tol=o.pelvis_height_accel_tol)
    need = pel[:, 2] - z
    pel[:, 2] = z
    return pel, pelvis_R, need, empty


def _lowpass(x: np.ndarray, rate: float, cutoff: float) -> np.ndarray:
    """The mappings' low-pass with an end extension of one cut-off period (filters.lowpass)."""
    return lowpass(x, rate, cutoff, padlen=int(rate / cutoff))


def smooth_legs(robot: RobotModel, res: LowerBodyResult, stance: dict[str, np.ndarray], rate_hz: float,
                o: LowerBodyOptions) -> None:
    """In place: (1) zero-phase low-pass of the pelvis position and orientation (the reach fix and
    the support-switch blends leave kinks that become pelvis accelerations of tens of rad/s^2)
    and the legs re-solved on the fixed footprints; a frame whose stance foot the smoothed pelvis
    no longer reaches keeps the unsmoothed pelvis and legs (blended in over a short window);
    (2) the swing legs' joint angles low-passed in joint space, faded in after lift-off and out
    before touch-down, so unreachable swing targets (leg kicked beyond the hip limits) do not
    make the joints jump between nearest-reachable solutions. Stance frames are not changed by (2)."""
    from scipy.ndimage import gaussian_filter1d


    T = len(res.pelvis_pos)
    if T < 16:
        return
    if o.smooth_pelvis_hz:
        pel = _lowpass(res.pelvis_pos, rate_hz, o.smooth_pelvis_hz)
        Rp = nearest_rotations(_lowpass(res.pelvis_R, rate_hz, o.smooth_pelvis_hz))
        new = {f: leg_ik_trajectory(robot, pel, Rp, res.foot_pos[f], res.foot_R[f], f, res.leg_q[f][0],
                                    restart_mask=stance[f], swing_rot_weight=o.swing_rot_weight, rate_hz=rate_hz)
               for f in FEET}
        worse = np.zeros(T, bool)
        for f in FEET:
            _, ep, er, _ = new[f]
            old = res.leg_position_error[f] + ROT_WEIGHT * res.leg_rotation_error[f]
            worse |= stance[f] & (ep + ROT_WEIGHT * er > np.maximum(2e-3, old + 1e-3))
        if worse.any():  # keep the unsmoothed pelvis there (blended), re-solve
            w = np.clip(gaussian_filter1d(worse.astype(float), 0.05 * rate_hz, mode="nearest") * 3.0, 0.0, 1.0)
            w = np.maximum(w, worse)
            pel = (1 - w[:, None]) * pel + w[:, None] * res.pelvis_pos
            Rp = nearest_rotations((1 - w[:, None, None]) * Rp + w[:, None, None] * res.pelvis_R)
            new = {f: leg_ik_trajectory(robot, pel, Rp, res.foot_pos[f], res.foot_R[f], f, res.leg_q[f][0],
                                        restart_mask=stance[f], swing_rot_weight=o.swing_rot_weight, rate_hz=rate_hz)
                   for f in FEET}
        res.pelvis_pos = pel
        res.pelvis_R = Rp
        for f in FEET:
            q, ep, er, ok = new[f]
            res.leg_q[f], res.leg_position_error[f], res.leg_rotation_error[f], res.unreachable[f] = q, ep, er, ~ok
    if o.smooth_swing_hz:
        for f in FEET:
            ch = robot.leg_chain(f)
            where = None
            if o.smooth_swing_only_unreachable:
                where = res.unreachable[f] & ~stance[f]
                if not where.any():
                    continue
            q_smooth = smooth_swing_joints(res.leg_q[f], stance[f], rate_hz, o.smooth_swing_hz,
                                           o.smooth_swing_ramp_s, ch.q_lower, ch.q_upper, where)
            if o.swing_lift_sunk_soles:
                q_smooth, lifted = _lift_sunk_swing_soles(robot, f, q_smooth, res, stance[f], rate_hz, o)
                res.swing_lifted_frames += lifted
            res.leg_q[f] = q_smooth


def _lift_sunk_swing_soles(robot: RobotModel, foot: str, q_smooth: np.ndarray, res: LowerBodyResult,
                           stance: np.ndarray, rate_hz: float, o: LowerBodyOptions, rounds: int = 3) -> tuple[np.ndarray, int]:
    """The low-passed swing angles with the sole raised back above the floor in Cartesian space:
    where the lowest corner of a swing sole (forward kinematics of ``q_smooth``) is below
    ``swing_min_height``, the sole pose of the low-passed motion is lifted by a smooth bump (the
    deficit, widened by a running maximum and a Gaussian of ``swing_lift_sigma_s``, so the lift
    has no kinks) and the leg re-solved from the low-passed angles, so the low-passed timing
    stays. A joint-space low-pass flattens the knee and hip excursions of a swing: the soles sank
    below the floor (FunctionalWalk, G1: 252 of 438 frames more than 5 mm, down to 6.7 cm),
    which in MuJoCo is a swing foot striking the floor. Blending back to the IK's angles
    instead (tried) brought back the knee reversal at every lift-off that the low-pass removes
    (planned ZMP inside, G1: walk 84 -> 39 %, modern 92 -> 86 %).

    The lift grows from zero at the contacts and where the IK missed the swing target by more
    than LIFT_MAX_IK_MISS_M, and is blended back where it would add a joint-velocity violation.

    Off by default: measured (bench_real_clips, on vs off) it takes FunctionalWalk's G1 swing
    frames more than 5 mm under the floor from ~215 to 22 (100 Hz; the rest are the last swing,
    out of reach) with no velocity violation added, but the planned multibody ZMP inside drops
    (G1: walk 91.0 -> 71.3 %, modern 91.7 -> 87.0 %, salsa 55.0 -> 51.9 %; Talos: modern 94.2 ->
    91.8 %, salsa 67.5 -> 59.3 %; the lifted swing's accelerations), while MuJoCo falls move
    within -0.2..+0.3 s (Talos walk 0.72 -> 0.91 s, G1 modern 5.73 -> 5.96 s, Talos modern
    6.12 -> 5.93 s). Measured again (with the active-set leg IK of commit 1d35b4f), the mean
    planned inside over 90-120 Hz of G1 FunctionalWalk drops 96.6 -> 81.2 %. Returns (angles,
    frames lifted)."""
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d

    from .support_phases import runs

    chain = robot.leg_chain(foot)
    bc = batch_chain(chain)
    pel = np.asarray(res.pelvis_pos, float)
    Rp = np.asarray(res.pelvis_R, float)
    RpT = np.swapaxes(Rp, 1, 2)
    swing = ~np.asarray(stance, bool)
    sigma = max(1.0, o.swing_lift_sigma_s * rate_hz)
    width = 2 * int(np.ceil(2 * sigma)) + 1
    q = np.array(q_smooth, float)
    lifted = np.zeros(len(q), bool)
    # not where the leg IK missed the swing target by far: that nearest pose is the low-pass's to
    # smooth (lifting it sent the IK to another branch: FunctionalWalk's last swing, 14 cm out of
    # reach, knee 2.4 -> -0.1 rad in one frame)
    liftable = swing & (np.asarray(res.leg_position_error[foot], float) < LIFT_MAX_IK_MISS_M)
    # the lift grows from 0 at a contact over swing_lift_sigma_s: a lift that starts at once at the
    # first swing frame is a step in the sole height (knee 3-4 x v_max at every lift-off)
    ease = np.zeros(len(q))
    for a, b in runs(liftable):
        k = np.arange(a, b + 1)
        dist = np.minimum(k - a + 1 if a > 0 else np.inf, b + 1 - k if b < len(q) - 1 else np.inf)
        ease[a:b + 1] = smoothstep(np.minimum(dist / sigma, 1.0))
    for _ in range(rounds):
        p_loc, R_loc = bc.pose(q, "sole")
        p_w = pel + np.einsum("tij,tj->ti", Rp, p_loc)
        R_w = Rp @ R_loc
        deficit = np.where(liftable, np.maximum(o.swing_min_height - lowest_corner_z(p_w, R_w, robot.foot_length, robot.foot_width), 0.0), 0.0)
        if deficit.max() < 1e-4:
            break
        bump = gaussian_filter1d(maximum_filter1d(deficit, width, mode="nearest"), sigma, mode="nearest")
        bump = ease * np.maximum(bump, deficit)
        rows = np.flatnonzero(bump > 1e-5)
        target = p_w[rows].copy()
        target[:, 2] += bump[rows]
        p_t = np.einsum("tij,tj->ti", RpT[rows], target - pel[rows])
        q[rows] = _pose_ik_frames(chain, p_t, R_loc[rows], q[rows], 1e-4, 1e-3, 30, o.swing_rot_weight or ROT_WEIGHT)[0]
        lifted[rows] = True
    return _within_velocity_limits(q, q_smooth, chain.v_max * (1.0 / rate_hz), sigma), int(lifted.sum())


def _within_velocity_limits(q: np.ndarray, q_base: np.ndarray, step_max: np.ndarray, sigma: float,
                            rounds: int = 6) -> np.ndarray:
    """``q`` blended back towards ``q_base`` (smooth windows) where its per-frame joint steps
    exceed ``step_max`` and those of ``q_base`` do not: a correction of ``q_base`` may slow, but
    never add, a velocity-limit violation."""
    from scipy.ndimage import gaussian_filter1d

    base_over = np.zeros(len(q), bool)
    base_over[1:] = np.any(np.abs(np.diff(q_base, axis=0)) > step_max, axis=1)
    weight = np.ones(len(q))
    out = q
    for _ in range(rounds):
        over = np.zeros(len(q), bool)
        over[1:] = np.any(np.abs(np.diff(out, axis=0)) > step_max, axis=1)
        over &= ~base_over
        if not over.any():
            break
        over[:-1] |= over[1:]  # both frames of a step
        dip = np.clip(gaussian_filter1d(over.astype(float), sigma, mode="nearest") * 3.0, 0.0, 1.0)
        weight = weight * (1.0 - 0.5 * np.maximum(dip, over))
        out = q_base + weight[:, None] * (q - q_base)
    return out


def smooth_swing_joints(q: np.ndarray, stance: np.ndarray, rate_hz: float, cutoff_hz: float, ramp_s: float,
                        lo: np.ndarray | None = None, hi: np.ndarray | None = None,
                        where: np.ndarray | None = None) -> np.ndarray:
    """Leg angles (T, n) with the SWING frames (``~stance``) replaced by a zero-phase low-pass of
    the whole trajectory, offset so that they meet the unchanged stance angles at lift-off and
    touch-down (the offsets fade out into the swing over ``ramp_s``, zero slope at the contact).
    Stance frames are returned unchanged; the result is clipped to [lo, hi]. ``where`` (T,) bool:
    apply the smoothing only around these frames (blended in over ``ramp_s``), elsewhere keep ``q``.

    The offsets match the stance angles, not their velocities. Measured and dropped: offsets that
    also match the stance's joint velocity (a linear term under the same fade), so a landing foot
    moves with the stance leg (mean planned inside over 90-120 Hz, G1 walk / modern / salsa,
    against 96.6 / 91.2 / 69.2 %, with the active-set leg IK of commit 1d35b4f): at both contacts
    64.4 / 92.0 / 67.5 % (the walk's lift-off knee extension carried into the swing), at
    touch-down only 96.3 / 89.5 / 68.9 %; the salsa still falls (2.00 s), its swing soles as far
    under the floor."""
    from .support_phases import runs

    q = np.asarray(q, float)
    T = len(q)
    stance = np.asarray(stance, bool)
    if T < 16 or stance.all() or not cutoff_hz:
        return q.copy()
    ramp = max(2.0, ramp_s * rate_hz)
    q_lp = _lowpass(q, rate_hz, cutoff_hz)
    out = q.copy()
    for a, b in runs(~stance):
        k = np.arange(a, b + 1)
        L = min(ramp, b - a + 2.0)
        seg = q_lp[a:b + 1].copy()
        if a > 0:
            seg += (q[a - 1] - q_lp[a - 1]) * (1.0 - smoothstep((k - (a - 1)) / L))[:, None]
        if b < T - 1:
            seg += (q[b + 1] - q_lp[b + 1]) * (1.0 - smoothstep(((b + 1) - k) / L))[:, None]
        out[a:b + 1] = seg
    if where is not None:
        from scipy.ndimage import gaussian_filter1d, maximum_filter1d

        wm = maximum_filter1d(np.asarray(where, bool).astype(float), size=int(2 * ramp + 1), mode="nearest")
        w = np.clip(gaussian_filter1d(wm, 0.25 * ramp, mode="nearest") * 2.0, 0.0, 1.0)
        w[stance] = 0.0
        out = q + w[:, None] * (out - q)
    if lo is not None and hi is not None:
        out = np.clip(out, lo, hi)
    return out


def _stance_bad(res: LowerBodyResult, stance: dict[str, np.ndarray], tol_pos: float = REACHED_POS_M,
                tol_rot: float = REACHED_ROT_RAD) -> np.ndarray:
    bad = np.zeros(len(res.pelvis_pos), bool)
    for f in FEET:
        bad |= stance[f] & ((res.leg_position_error[f] > tol_pos) | (res.leg_rotation_error[f] > tol_rot))
    return bad


def _box_ls_exact(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """chain_batch.box_ls solved exactly, row by row (bounded least squares on the Cholesky factor
    of H, scipy's BVLS): box_ls never frees a bound it fixed, which with the tight velocity boxes
    of limit_leg_velocities left both stance soles of a double support off by centimetres."""
    from scipy.linalg import cho_factor, solve_triangular
    from scipy.optimize import lsq_linear

    out = np.empty_like(g)
    for i in range(len(g)):
        free = hi[i] - lo[i] > 1e-12  # equal bounds pin a variable (BVLS wants lower < upper)
        out[i] = lo[i]
        if not free.any():
            continue
        Hf = H[i][np.ix_(free, free)]
        gf = g[i][free] - H[i][np.ix_(free, ~free)] @ lo[i][~free]
        L = np.tril(cho_factor(Hf, lower=True)[0])
        b = solve_triangular(L, gf, lower=True)
        out[i, free] = lsq_linear(L.T, b, bounds=(lo[i][free], hi[i][free]), method="bvls").x
    return out


def _joint_pelvis_solve(robot: RobotModel, p_pel: np.ndarray, R_pel: np.ndarray, targets: dict, q0: dict,
                        weights: dict, w_pelvis: float, w_rot: float, iters: int = 15, max_up: float = np.inf,
                        x0: np.ndarray | None = None, q_bounds: dict | None = None):
    """Pelvis offsets (translation dp, world rotation vector dth: R' = exp(dth) R) + both legs,
    box-bounded Gauss-Newton: feet on their targets (weighted: stance 1, swing small), the offsets
    regularised by ``w_pelvis`` (per m) and ``w_rot`` (per rad). For M frames at once, each on its
    own: ``p_pel`` (M,3), ``R_pel`` (M,3,3), ``targets`` foot -> ((M,3), (M,3,3)), ``q0`` foot ->
    (M,6), ``weights`` foot -> (M,); a frame stops once its step is below 1e-6. ``x0`` (M,6): the
    offsets to start from (default 0); ``q_bounds`` foot -> ((M,6) lower, (M,6) upper): per-frame
    joint bounds instead of the joint limits (a velocity box). Returns ``(x (M,6), q foot -> (M,6))``."""
    chains = {f: robot.leg_chain(f) for f in FEET}
    batch = {f: batch_chain(chains[f]) for f in FEET}
    M = len(p_pel)
    n = 6 + sum(c.n for c in chains.values())
    x_start = np.zeros((M, 6)) if x0 is None else np.asarray(x0, float)
    cur = np.concatenate([x_start] + [np.asarray(q0[f], float) for f in FEET], axis=1)
    sl = {"left": slice(6, 6 + chains["left"].n), "right": slice(6 + chains["left"].n, n)}
    bounds = q_bounds or {f: (chains[f].q_lower, chains[f].q_upper) for f in FEET}
    lo = np.concatenate([np.full((M, 6), -np.inf)] + [np.broadcast_to(bounds[f][0], (M, chains[f].n)) for f in FEET], axis=1)
    hi = np.concatenate([np.full((M, 6), np.inf)] + [np.broadcast_to(bounds[f][1], (M, chains[f].n)) for f in FEET], axis=1)
    hi[:, 2] = max_up  # how far the pelvis may be raised
    reg = np.zeros((6, n))  # the offsets' regularisation rows
    reg[:3, :3] = w_pelvis * np.eye(3)
    reg[3:, 3:6] = w_rot * np.eye(3)
    active = np.arange(M)
    for _ in range(iters):
        if not len(active):
            break
        x = cur[active, :6]
        R = exp3(x[:, 3:]) @ R_pel[active]
        RT = np.swapaxes(R, 1, 2)
        p0 = p_pel[active] + x[:, :3]
        H = np.broadcast_to(reg.T @ reg + 1e-6 * np.eye(n), (len(active), n, n)).copy()
        rhs = np.zeros((len(active), n))
        rhs[:, :3] = -w_pelvis ** 2 * x[:, :3]
        rhs[:, 3:6] = -w_rot ** 2 * x[:, 3:]
        for f in FEET:
            frames = batch[f].joint_frames(cur[active, sl[f]])
            p, Rq = batch[f].frame_pose("sole", frames[0], frames[1])
            J = batch[f].frame_jacobian("sole", frames, p)
            v = targets[f][0][active] - p0
            pt = np.einsum("tij,tj->ti", RT, v)
            Rt = RT @ targets[f][1][active]
            A = np.zeros((len(active), 6, n))
            A[:, :3, :3] = RT
            A[:, :3, 3:6] = -RT @ skew(v)
            A[:, 3:, 3:6] = RT
            A[:, :, sl[f]] = J
            A[:, 3:] *= ROT_WEIGHT
            e = np.concatenate([pt - p, ROT_WEIGHT * log3(Rt @ np.swapaxes(Rq, 1, 2))], axis=1)
            wf = np.asarray(weights[f], float)[active]
            At = np.swapaxes(A, 1, 2)
            H += (wf ** 2)[:, None, None] * (At @ A)
            rhs += (wf ** 2)[:, None] * np.einsum("tij,tj->ti", At, e)
        c = cur[active]
        dx = (_box_ls_exact if q_bounds is not None else box_ls)(H, rhs, lo[active] - c, hi[active] - c)
        step = row_max_abs(dx[:, 3:6])
        dx *= np.where(step > 0.3, 0.3 / np.maximum(step, 1e-300), 1.0)[:, None]
        cur[active] = c + dx
        active = active[row_max_abs(dx) >= 1e-6]
    return cur[:, :6], {f: cur[:, sl[f]] for f in FEET}


def _pelvis_fix_pass(robot: RobotModel, res: LowerBodyResult, stance: dict, rate_hz: float, o: LowerBodyOptions,
                     second_core: bool = False) -> bool:
    """Where a STANCE foot cannot be reached, move the pelvis (smoothly, in windows) so that it
    can; re-solve the legs there (``second_core``: the two legs side by side, _both_legs).
    Returns False when nothing was to fix."""
    from scipy.ndimage import gaussian_filter1d
    T = len(res.pelvis_pos)
    bad = _stance_bad(res, stance)
    if not bad.any():
        return False
    delta = np.full((T, 6), np.nan)
    ts = np.flatnonzero(bad)
    w = {f: np.where(stance[f][ts], 1.0, o.swing_weight_in_fix) for f in FEET}
    d, _ = _joint_pelvis_solve(robot, res.pelvis_pos[ts], res.pelvis_R[ts],
                               {f: (res.foot_pos[f][ts], res.foot_R[f][ts]) for f in FEET},
                               {f: res.leg_q[f][ts] for f in FEET}, w, o.pelvis_fix_weight,
                               o.pelvis_fix_rot_weight if o.pelvis_fix_rotation else 1e6,
                               max_up=np.inf if o.pelvis_fix_max_up_m is None else o.pelvis_fix_max_up_m)
    d = d * o.pelvis_fix_overshoot
    for cs, cap in ((slice(0, 3), o.pelvis_fix_max_m), (slice(3, 6), o.pelvis_fix_max_rad)):
        nrm = np.linalg.norm(d[:, cs], axis=1)
        d[:, cs] *= np.where(nrm > cap, cap / np.maximum(nrm, 1e-300), 1.0)[:, None]
    delta[ts] = d
    pad = max(1, round(o.pelvis_fix_pad_s * rate_hz))
    from .support_phases import runs
    window = np.zeros(T, bool)
    for a, b in runs(bad):
        window[max(0, a - pad):min(T, b + pad + 1)] = True
    corr = np.zeros((T, 6))
    for a, b in runs(window):
        ks = np.flatnonzero(bad[a:b + 1]) + a
        kt = np.concatenate([[a - 1], ks, [b + 1]]).astype(float)
        for j in range(6):
            kv = np.concatenate([[0.0], delta[ks, j], [0.0]])
            corr[a:b + 1, j] = np.interp(np.arange(a, b + 1), kt, kv)
    sm = max(1, round(o.pelvis_fix_smooth_s * rate_hz))
    corr = gaussian_filter1d(corr, sigma=float(sm), axis=0, mode="constant")
    # the smoothing spreads the offset a little beyond the windows: widen them accordingly
    window = window | (np.max(np.abs(corr), axis=1) > 1e-7)
    corr[~window] = 0.0
    for a, b in runs(window):  # the smoothing must not undo the needed offsets
        ks = np.flatnonzero(bad[a:b + 1]) + a
        for cs in (slice(0, 3), slice(3, 6)):
            need = np.linalg.norm(delta[ks, cs], axis=1)
            have = np.einsum("ij,ij->i", corr[ks, cs], delta[ks, cs]) / np.maximum(need, 1e-12)
            ok = (need > 1e-9) & (have > 0.2 * need)
            if ok.any():
                corr[a:b + 1, cs] *= float(np.clip(np.max(need[ok] / have[ok]), 1.0, 3.0))
    if res.pelvis_correction is None:
        res.pelvis_correction = np.zeros((T, 6))
    improved = False
    windows = [slice(a, b + 1) for a, b in runs(window)]
    moved = []  # per window: the moved pelvis (positions, rotations)
    for sl in windows:
        Rw = res.pelvis_R[sl].copy()
        for j in np.flatnonzero(np.linalg.norm(corr[sl, 3:], axis=1) > 1e-9):
            Rw[j] = pin.exp3(corr[sl.start + j, 3:]) @ Rw[j]
        moved.append((res.pelvis_pos[sl] + corr[sl, :3], Rw))

    def resolved(f: str) -> list:
        """The leg ``f`` re-solved in every window (from the frame before each: windows are apart,
        so none of these is changed by applying another window)."""
        return [leg_ik_trajectory(robot, pel, Rw, res.foot_pos[f][sl], res.foot_R[f][sl], f,
                                  res.leg_q[f][sl.start - 1] if sl.start > 0 else None,
                                  restart_mask=stance[f][sl], swing_rot_weight=o.swing_rot_weight,
                                  q_init=res.leg_q[f][sl], rate_hz=rate_hz)
                for sl, (pel, Rw) in zip(windows, moved)]

    legs = _both_legs(resolved, second_core)
    # apply window by window; keep a window's change only if its worst stance error went down
    for i, (sl, (pel, Rw)) in enumerate(zip(windows, moved)):
        new = {f: legs[f][i] for f in FEET}

        def worst(errs, sl=sl):
            return max(float(np.max((ep + ROT_WEIGHT * er)[stance[f][sl]], initial=0.0)) for f, (ep, er) in errs.items())

        before = worst({f: (res.leg_position_error[f][sl], res.leg_rotation_error[f][sl]) for f in FEET})
        after = worst({f: (new[f][1], new[f][2]) for f in FEET})
        if after < before - 1e-6:
            improved = True
            res.pelvis_pos[sl] = pel
            res.pelvis_R[sl] = Rw
            res.pelvis_correction[sl] += corr[sl]
            for f in FEET:
                q, ep, er, ok = new[f]
                res.leg_q[f][sl], res.leg_position_error[f][sl], res.leg_rotation_error[f][sl] = q, ep, er
                res.unreachable[f][sl] = ~ok
    nrm = np.linalg.norm(res.pelvis_correction[:, :3], axis=1)
    nrr = np.linalg.norm(res.pelvis_correction[:, 3:], axis=1)
    res.pelvis_fixed_frames = int(np.count_nonzero((nrm > 1e-6) | (nrr > 1e-6)))
    res.pelvis_fix_max = float(nrm.max())
    res.pelvis_fix_max_rot = float(nrr.max())
    return improved
