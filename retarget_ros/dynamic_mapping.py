"""Dynamic mapping (paper Sec. IV, Fig. 4): move the pelvis in x, y so the motion realises the ZMP.

Fixed from the kinematic mapping: upper-body joints, both sole trajectories, pelvis orientation
and pelvis height. Free: pelvis x, y per frame and the 12 leg joints (legs follow the pelvis with
the feet fixed).

Iteration k (Fig. 4):

1. CoM z(t) of the current motion (z'' by second differences);
2. CoM x, y from the desired ZMP by the pendulum BVP (com_solver.solve_com, steady padding);
3. per frame, Choi et al.'s kinematic resolution with embedded motion: with the sole errors
   e_l (6,) and leg Jacobians J_l (6x6), the legs follow a pelvis shift d (2,) as
   dq_l = J_l^-1 (e_l - J_l,b d), so the CoM moves by J_emb d + sum_l J_c,l J_l^-1 e_l with the
   2x2 embedded CoM Jacobian ``J_emb = J_c,b - sum_l J_c,l J_l^-1 J_l,b`` (J_c: pinocchio's CoM
   Jacobian, J_l,b: the sole Jacobian w.r.t. the pelvis x, y translation). One (or
   ``newton_steps``) Newton step(s) d = J_emb^-1 (c_des - c - sum_l J_c,l J_l^-1 e_l), all frames
   batched: pinocchio per frame, the small linear algebra vectorised over frames;
4. pelvis change of iteration k: ``pelvis_change_m[k] = mean_t |d_t|`` (metres, the clip's
   summed pelvis xy change divided by the frame count); converged when below ``epsilon_m``.

ZMP feedback (``zmp_feedback``, not in the paper, ON by default since the real-clip measurements;
False gives the paper's iteration): after each iteration the multibody ZMP of the motion is
computed and the ZMP fed to the pendulum solver is corrected by the multibody error
(p_in += p_des - p_multibody), which removes the pendulum-model error (angular momentum of the
limbs, leg mass) from the result. On the real clips (G1, first 3 s of the salsa) the planned ZMP
inside the support went 60 % -> 89 %; the G1 sole is only 5 cm wide, so the ~2-7 cm pendulum
error alone puts the ZMP outside in single support. Measured and dropped (bench_plan_rates, mean
planned inside over 90-120 Hz, G1 walk / modern / salsa against 96.6 / 91.2 / 69.2 %; measured
with the active-set leg IK of commit 1d35b4f, whose plan those are): feedback at
every iteration once started, not only where the resolution has settled (it would save a third
of the 30 Hz clip's iterations): 93.9 / 90.0 / 66.1 %; ``feedback_gain`` 1.5: 89.5 / 88.7 /
59.1 %, 2.0: 84.3 / 82.9 / 55.3 %, 0.85: 96.4 / 89.8 / 71.3 %, 0.7: 96.5 / 90.1 / 71.1 %.

Second pass (``second_pass_below`` 0.99, not in the paper; None: off): a mapping that leaves the
multibody ZMP outside the support in more than 1 % of the frames is run again with a strong
feedback: per-frame corrections up to ``second_pass_feedback_max_m`` (0.5 m, the first pass caps
them at 2 cm), from an earlier point of the resolution (``second_pass_start_m``), stopped, its
last correction undone, when more frames end outside the support (``feedback_accept='inside'``),
without reach relief rounds and without the smoothing around unreached frames; the better of the
two runs (frames inside, then ZMP RMS) is kept.
Why: a knee reversal at a lift-off (FunctionalWalk) is a one-frame spike of the limbs' angular
momentum, metres of multibody-ZMP error in that frame. A CoM that kinks there (a linear-momentum
impulse) cancels it, which needs a ZMP correction of that size in that one frame, far above the
2 cm cap. Measured (bench_real_clips; the demo clips are above 99 % and unchanged): planned ZMP
inside, first pass -> kept:
G1 walk 91.0 -> 98.1 % (median error 0.9 mm), salsa 55.0 -> 65.9 %, modern 91.5 -> 92.7 %;
Talos walk 97.8 -> 99.7 % (RMS 157 -> 14 mm in the library test), salsa 67.5 -> 87.9 %, modern
94.2 -> 94.6 %. A correction the loop could not judge (the resolution did not settle again
before the last iteration) is judged after it and undone if worse (G1 modern: 89.5 % otherwise).
Variants: from the first pass's output (warm) G1 walk not kept (its first pass never settles,
so few corrections come); with the relief rounds, the smoothing or 40 iterations: salsa
56-61 %, the rest the same. Cost: the dynamic stage of a clip below 99 % takes about twice as long.
MuJoCo fall times move within their noise (G1 walk 0.68 -> 0.72 s, salsa 1.98 -> 1.89 s). With
the walk preset the walk falls earlier (median over 200/250/333 Hz G1 2.57 -> 2.04 s, Talos
3.21 -> 2.72 s): the preset turns the second pass off.
Measured and dropped: a correction only toward the support polygon (not the desired ZMP; median
error 39-73 mm on the walk), no correction within 0.2-0.4 s of unreached frames (worse).

Optional final smoothing (off by default, measured no better): ``smooth_pelvis_hz`` (low-pass of
the whole pelvis correction: wrong in general, the pelvis must cancel fast limb CoM motion;
breaks the arm-swing case), ``smooth_swing_hz`` (low-pass of the swing legs' angles; the
kinematic mapping already does it), ``smooth_accel_above`` (treat pelvis-acceleration outliers
like unreached frames; the leg re-fit adds spikes).

Joint velocity limits: the output is not held to them (the kinematic mapping's motion is); the
re-solved legs can step faster, and ``velocity_limit_violations`` counts it (the summary, and
metrics.json's ``planned_joint_velocity_violations``). On the real clips at 100 Hz: G1 modern
dance 1 (a swing knee flipping 0.30 -> -0.09 rad at 6.91 s, 2.0 x v_max), salsa 17; Talos modern
18, salsa 336 (up to 15 x v_max: stance legs at support changes, where the second pass's strong
feedback moves the pelvis by up to 0.27 m in one frame); the others 0. Measured and dropped: the
swing legs low-passed at 2 Hz (lower_body.smooth_swing_joints) around their steps over the limit,
in up to 4 rounds: G1 modern 1 -> 0, Talos salsa 336 -> 226 (the rest in stance), and the mean
planned inside over 90-120 Hz (bench_plan_rates --against) G1 modern / salsa / walk -0.2 / -0.5 /
-0.5, Talos modern -0.8, salsa -3.9 points.

Feet: by default (``foot_targets='fk'``) the soles the input's joint angles actually give are
kept, so a kinematic leg-IK miss is not "repaired" by dragging the legs; 'motion' tracks the
motion's sole arrays instead.

Infeasible frames (the paper assumes none): the pelvis step is limited so no hip-ankle distance
exceeds ``reach_fraction`` of the stretched leg (the pelvis height is fixed), leg joints are kept
inside their limits by an active set (a joint at a limit that the step pushes outward is locked
and the step re-solved; a step stops where the next joint reaches its limit), and the pelvis step
trades CoM error against sole error (``foot_priority``) where a locked leg cannot follow. In
such frames the pendulum CoM is not met (``com_unreached_frames``, status
'converged_reach_limited'); the pelvis correction is then smoothed around them
(``smooth_constrained_s``) and the legs re-fitted, which removes the kinks (huge accelerations)
the per-frame resolution leaves at constraint boundaries.

Reach relief (``reach_relief_rounds``, not in the paper, on): where the CoM is still unreached
after the iteration, the pelvis is lowered there (smooth window, by the shortfall, at most
``reach_relief_max_m``) and the mapping run again; a round is kept only when it leaves at least
10 % (and 5) fewer frames unreached, or none: the lowering moves the pelvis away from the
actor's in every frame of its window (the 120 Hz modern dance, G1: 20 mm in 268 frames kept for
29 frames unreached instead of 30; without it the dynamic stage there is 14 % faster and its
output the same, the second pass being kept either way; the real clips at 100 Hz unchanged).
Measured when it came (G1, FunctionalWalk): planned multibody ZMP inside the support 54 % ->
75 %, median error 49 -> 0.3 mm; on the dances no round was kept then. With today's kinematic
mapping (100 Hz) a round is kept on the G1 modern dance and the Talos demo clip, none on
FunctionalWalk or the salsa. A trial is given up after
``reach_relief_check_iterations`` (4) iterations when its fewest unreached frames so far exceed
the kept run's in the same iterations by 10 % (and 5 frames): both runs go through the iteration
alike, and on the real clips (modern dance, its first 5 s, salsa, FunctionalWalk; G1 and Talos:
10 trials) every trial that ended worse was that far behind by then (16-150 %), the two that
were kept ahead (-7 %, -87 %). The kept result is the same; a trial costs 4 iterations instead
of up to 20.

Swing legs riding the pelvis (``swing_rides_pelvis``, off): a swing leg keeps its joint angles and
its sole moves with the pelvis shift (faded in/out over ``swing_ride_ramp_s`` at lift-off and
touch-down), so a kicked, straight swing leg cannot hold the pelvis back. Planned ZMP inside on the
full modern dance (G1) 66 % -> 87 %, but in MuJoCo worse (Talos falls at 2.0 s instead of 5.9 s;
G1 walk and salsa plans worse), so it is an option.
``swing_rides_at_limits`` (on): the same only where the swing leg of the input has a joint within
0.02 rad of a limit (widened and faded over ``swing_ride_ramp_s``): held at a limit the leg cannot
follow its sole target anyway, and with a straight knee or an ankle at its stop it held the
pelvis back (CMU modern dance, 7.0-8.3 s: right single support, the left leg extended, CoM 12 cm
from the pendulum target with the stance leg far from its limits). Planned multibody ZMP inside
(bench_real_clips): G1 default clip 98.0 -> 99.0 %, modern 69.9 -> 91.9 %, walk 80.7 -> 85.1 %,
salsa 56.3 -> 55.0 %; Talos default 95.4 -> 99.4 %, modern 81.2 -> 94.8 %, walk 89.8 -> 93.7 %,
salsa 69.8 -> 67.1 %; MuJoCo fall times within 0.05 s; pelvis RMS to the scaled actor grows
(G1 modern 31 -> 58 mm, still below Nakaoka's 67 mm).

Riding targets (``swing_ride_targets``, off): without it a riding leg corrects (1 - riding) of its
error towards its UNMOVED sole target in every iteration, so its sole offset shrinks by a factor
riding per iteration and only frames with riding ~1 keep it: the ramp of ``swing_ride_ramp_s``
becomes a jump of 2-3 frames. With it the error is measured from the target moved by riding x
the pelvis shift, so the sole follows the ramp. That jump is the swing-foot spike at the CMU
modern dance's left lift-off at 4.64 s (demo clip, G1, left leg near its ankle-pitch limit:
sole 0.38 -> 1.07 m/s within 20 ms, planned ZMP 0.37 m out with the support option
``motion_cutoff_hz`` 5, 0.05 m without); with it 0.56 m/s at most and the ZMP inside there.
Measured (bench_real_clips, on vs off, planned multibody ZMP inside): G1 default 99.2 -> 99.8 %
(MuJoCo controllers off 96.6 -> 98.3 %), walk 91.0 -> 93.1 %, but modern 91.5 -> 90.0 % (MuJoCo
controllers off: falls at 1.54 s instead of 5.62 s), salsa 55.0 -> 51.5 %; Talos modern 94.2 ->
95.3 %, salsa 67.5 -> 66.8 %, default and walk unchanged. A 0.2 s ramp with it: G1 salsa 55.5 %
but modern 85.7 %, walk 88.9 %. Hence off.

Moving ends (``pin_moving_ends``, on; not in the paper): an end of the clip where the input CoM
moves faster than ``moving_end_speed`` (a clip trimmed mid-walk or mid-step) is pinned to the
input CoM in the CoM boundary-value problem instead of padded steady (com_solver.solve_com
``start_xy`` / ``end_xy``). Held steady, FunctionalWalk (entered at 1.1 m/s) asked the CoM to start
at rest: the first frames' CoM was unreachable and the pelvis started at 2.9 m/s. Pinned: pelvis
RMS to the scaled actor G1 81 -> 36 mm, Talos 88 -> 44 mm; planned ZMP inside Talos 93.7 -> 97.8 %,
G1 85.1 -> 84.4 %; salsa G1 performed 1.47 -> 1.97 s (bench_real_clips).

Desired ZMP inside the support (``desired_zmp_inside_margin_m`` 5 mm, not in the paper): where
the desired ZMP of either method lies outside the motion's support polygon (grounded sole corners)
or nearer its edge than the margin, it is pulled inside first (support_polygon.pull_inside): no
CoM can realise a ZMP outside the feet, and the pendulum BVP spreads the miss over neighbouring
frames. Both methods put the double-support ZMP on the line between the sole centres, which
leaves the polygon where a sole stands on an edge. Measured (bench_real_clips): planned ZMP
inside Talos salsa 62.5 -> 67.5 %, G1 salsa 54.5 -> 55.0 %, the other clips within 0.2 %; MuJoCo
fall times within 0.07 s. None keeps the desired ZMP as mapped.

Outputs are a RobotMotion with the new pelvis xy and leg joints, ``com`` (T,3) and
``zmp_planned`` (the multibody ZMP of the output), plus metrics (see DynamicResult).

Performance: the mapping moves only the pelvis x, y and the legs, so per iteration the legs are
evaluated for all frames at once (CoM and its Jacobian, sole poses and Jacobians, the centroidal
momentum rate: chain_batch kinematics and a batched Newton-Euler pass over the 6 leg bodies), the
rest of the body through terms taken once from pinocchio (``_Kinematics``; equal to pinocchio
frame by frame to rounding, ``batched_kinematics=False`` runs that instead); everything else is
batched numpy over frames. The active-set re-solve of a step covers only the frames with a locked
joint. G1, CMU modern dance (1123 frames): 1.5 s -> 0.45 s (bench/bench_pipeline.py). The second
pass iterates like the first until its feedback starts (at a 1 cm step, the first's at 2 mm): it
takes the first pass's setup and resumes from its state at the top of the last iteration both run
alike (_SharedStart; the same result to the bit), 3-8 of its 20 iterations on the real clips.
With ``second_core`` it starts there in a forked child (map_dynamic), so on two cores the first
pass's feedback iterations and the reach relief rounds run while it does (30 Hz modern dance: the
dynamic stage 0.168 -> 0.132 s, bench_pipeline --against).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from .chain_batch import batch_chain, cross, log3
from .com_solver import GRAVITY, pendulum_zmp, second_difference, solve_com
from .errors import InputError
from .footprint import FLIGHT, LEFT, RIGHT
from .multibody_zmp import _diff_pad, centroidal_dynamics, finite_difference_velocities, moving_ends_of, zmp_from_wrench
from .robot_model import VELOCITY_TOL
from .robot_motion import MOVING_END_SPEED, RobotMotion, moving_ends
from .rowwise import row_max_abs, row_norm, row_sq_sum
from .second_core import available, beside
from .small_solve import solve_2x2, spd_solve, transposed
from .support_polygon import fraction_inside, pull_inside, signed_margin, signed_margins
from .zmp_trajectory import ZmpTrajectory

MIN_FRAMES = 10
UNREACHED_M = 5e-3  # a frame's CoM this far from the pendulum target counts as unreached
# a reach relief round must leave this much fewer frames unreached than the kept run to be kept,
# and is given up early when this much behind it (map_dynamic)
RELIEF_MARGIN_FRACTION, RELIEF_MARGIN_FRAMES = 0.1, 5
ZMP_METHODS = ("projection", "nakaoka")


def _relief_margin(unreached_frames: int) -> float:
    return max(RELIEF_MARGIN_FRACTION * unreached_frames, RELIEF_MARGIN_FRAMES)


@dataclass
class DynamicOptions:
    zmp_method: str = "projection"  # 'projection' (paper: motion.zmp_desired) | 'nakaoka' (baseline)
    padding_s: float = 3.0  # steady padding at both ends for the CoM BVP
    desired_zmp_inside_margin_m: float | None = 0.005  # desired ZMP outside the motion's support polygon is pulled this far inside (None: as mapped; see desired_zmp)
    pin_moving_ends: bool = True  # an end whose input CoM moves faster than moving_end_speed is pinned to that CoM instead of padded steady (not in the paper; see the module doc)
    moving_end_speed: float = MOVING_END_SPEED  # m/s, mean over the first / last 0.05 s
    epsilon_m: float = 1e-4  # convergence: mean per-frame pelvis xy change in one iteration (m)
    max_iterations: int = 20
    newton_steps: int = 1  # Newton steps of the kinematic resolution per iteration
    zmp_feedback: bool = True  # correct the pendulum input by the multibody ZMP error (not in the paper; was False)
    feedback_gain: float = 1.0
    feedback_start_m: float = 2e-3  # feed back only once 95 % of the frames step the pelvis by less than this (m)
    feedback_tol_m: float = 5e-4  # with feedback: also converged only when the mean ZMP correction is below this
    feedback_max_m: float = 0.02  # per-frame cap on one ZMP correction
    # a mapping that leaves the multibody ZMP outside the support in more than 1 - this of the
    # frames is run again with a strong feedback (per-frame corrections up to the cap below, from
    # an earlier point of the resolution, stopped by the frames outside); the better of the two is
    # kept (None: off; see the module doc)
    second_pass_below: float | None = 0.99
    second_pass_feedback_max_m: float = 0.5
    second_pass_start_m: float = 0.01
    feedback_accept: str = "rms"  # 'rms': stop when the capped error RMS rises | 'inside': when more frames end outside the support (the last correction undone)
    damping: float = 1e-8  # Tikhonov term (squared) on the 6x6 leg solves
    max_step_m: float = 0.05  # per-frame cap on one Newton step of the pelvis
    max_joint_step_rad: float = 0.3  # per-frame cap on one Newton step of any leg joint (scales the whole step)
    # 'fk': keep the soles the input's joint angles actually give (robust when the kinematic leg IK
    # missed its targets) | 'motion': track the motion's sole arrays
    foot_targets: str = "fk"
    foot_priority: float = 1e3  # sole residual vs CoM error weight in the pelvis step (matters only at joint limits)
    smooth_constrained_s: float = 0.03  # Gaussian sigma (s) smoothing the pelvis correction around frames the legs could not follow (0: off)
    reach_fraction: float = 0.99  # keep hip-ankle distance <= this x the stretched-leg length (pelvis xy limited)
    # Swing soles beyond reach_fraction of the stretched leg are solved for the nearest point within
    # it (along the hip-ankle line): at the stretched-leg singularity the per-frame solves jumped
    # between poses. Planned ZMP inside (default/modern/salsa/walk) G1 99.4/92.7/65.9/98.4 ->
    # 99.4/93.1/65.8/99.5 %, Talos 99.6/94.7/87.9/100 -> 99.8/96.7/90.4/100 %. Sensitive: the same
    # rule at 0.985 / 0.995 of the leg gives means of 92.5 / 92.5 % over the 8 (92.3 off, 93.1 here),
    # at 0.97 91.6 %; and the G1 modern dance's swing knee still flips at 6.8-7.0 s. It is the second
    # pass that gains: the first alone goes G1 modern 91.5 -> 78.4 %, Talos modern 94.2 -> 95.9 %,
    # Talos salsa 67.6 -> 68.0 % (so with second_pass_below None, as in the walk preset, measure it).
    swing_within_reach: bool = True
    smooth_accel_above: float | None = None  # m/s^2 (off: measured worse, the leg re-fit adds spikes): frames whose output pelvis xy acceleration exceeds this are smoothed like unreached ones (None: off)
    smooth_pelvis_hz: float | None = None  # final zero-phase low-pass of the whole pelvis xy correction, legs re-fitted (off: the pelvis must cancel fast limb CoM motion)
    smooth_swing_hz: float | None = None  # final low-pass of the swing legs' angles (stance frames kept; None: off)
    smooth_swing_ramp_s: float = 0.2
    clamp_joint_limits: bool = True
    ground_z: float = 0.0
    gravity: float = GRAVITY
    zdd_min_fraction_g: float = 0.8  # CoM z'' is clipped to >= -0.8 g for the pendulum (Eq. 7 singular at -g)
    swing_rides_pelvis: bool = False  # swing legs keep their angles (soles move with the pelvis shift) instead of holding the pelvis back (not in the paper; off: measured worse in MuJoCo, see the module doc)
    swing_ride_ramp_s: float = 0.1  # ... fading in after lift-off and out before touch-down over this time
    swing_rides_at_limits: bool = True  # ... only where the swing leg of the input has a joint at a limit (held at a limit it cannot follow the pelvis anyway)
    swing_ride_targets: bool = False  # a riding leg's sole error is measured from its target moved by riding x the pelvis shift, so the sole follows the ramp (off: measured mixed, see the module doc)
    batched_kinematics: bool = True  # legs evaluated for all frames at once (False: pinocchio frame by frame, the reference)
    reach_relief_rounds: int = 3  # rounds lowering the pelvis where the legs cannot reach the CoM (0: off; see map_dynamic)
    reach_relief_max_m: float = 0.10  # total lowering cap
    reach_relief_sigma_s: float = 0.15  # Gaussian sigma of the lowering window
    # a trial is given up after this many iterations when its unreached frames stay clearly above
    # the kept run's in the same iterations (0: every trial runs to the end)
    reach_relief_check_iterations: int = 4
    # the relief rounds beside the second pass on the second core, where safe (map_dynamic,
    # second_core.py; the same result either way)
    second_core: bool = True


@dataclass
class DynamicResult:
    motion: RobotMotion
    iterations: int
    pelvis_change_m: list[float]
    converged: bool
    status: str  # 'converged' | 'converged_reach_limited' (iteration settled, legs too short in some frames) | 'max_iterations' | 'diverged'
    zmp_min_margin_m: float  # multibody ZMP of the output vs the support polygon (min over supported frames)
    zmp_in_support_fraction: float
    zmp_rms_error_m: float  # multibody ZMP of the output vs the desired ZMP (supported frames, ZMP defined)
    pelvis_rms_to_scaled_actor_m: float  # horizontal (xy) RMS distance to motion.actor_pelvis_scaled
    timings_s: dict[str, float]
    zmp_desired: ZmpTrajectory | None = None
    com_error_max_m: float = float("nan")  # max_t |c_xy(output) - c_xy desired|
    foot_error_max_m: float = float("nan")  # max sole position error of the output vs the foot targets
    foot_rot_error_max_rad: float = float("nan")
    foot_error_frames: int = 0  # frames where a sole is > 5 mm or > 0.05 rad off its target (legs at limits)
    input_foot_error_max_m: float = float("nan")  # input joint angles vs the input's sole arrays (kinematic IK error)
    joints_clamped: int = 0  # leg joint values clamped to limits in the last step
    reach_limited_frames: int = 0  # frames whose pelvis step was limited by the leg reach in the last step
    com_unreached_frames: int = 0  # frames whose output CoM xy is > 5 mm from the pendulum target
    com_unreached_per_iteration: list[int] = field(default_factory=list)  # the same at the start of each iteration
    smoothed_frames: int = 0  # frames whose pelvis correction was smoothed (around unreached frames)
    desired_zmp_min_margin_m: float = float("nan")
    zmp_median_error_m: float = float("nan")  # median of the same error (robust to a jerky input's spikes)
    input_zmp_rms_error_m: float = float("nan")  # multibody ZMP of the INPUT motion vs desired (before the mapping)
    zmp_undefined_frames: int = 0  # supported frames whose output f_z < 5 % m g (ZMP undefined, excluded from RMS)
    pendulum_zmp_rms_error_m: float = float("nan")  # Eq. 7 ZMP of the output CoM vs desired (model consistency)
    velocity_limit_violations: int = 0  # joint values of the output stepping faster than their velocity limits (frame x joint)
    max_velocity_ratio: float = 0.0  # the output's largest joint speed / v_max
    pelvis_lowered_frames: int = 0  # frames whose pelvis the reach relief lowered
    pelvis_lowered_max_m: float = 0.0
    messages: list[str] = field(default_factory=list)

    @property
    def com_desired(self) -> np.ndarray | None:
        """(T, 3) the pendulum CoM target of the last iteration (kept with the motion)."""
        return self.motion.com_desired

    def summary(self) -> str:
        return (f"{self.status} after {self.iterations} iterations (pelvis change "
                f"{', '.join(f'{c * 1e3:.3g}' for c in self.pelvis_change_m)} mm/frame); ZMP RMS to desired "
                f"{self.zmp_rms_error_m * 1e3:.1f} mm, min margin {self.zmp_min_margin_m * 1e3:.1f} mm, "
                f"inside {self.zmp_in_support_fraction * 100:.1f}%, pelvis RMS to scaled actor "
                f"{self.pelvis_rms_to_scaled_actor_m * 1e3:.1f} mm, joint velocity limit exceeded "
                f"{self.velocity_limit_violations} times (max {self.max_velocity_ratio:.2f} x v_max), "
                f"{self.timings_s.get('total', float('nan')):.3f} s")


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------

def _first_bad_frame(arr: np.ndarray) -> int | None:
    a = np.asarray(arr, float)
    bad = ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else None


def validate_motion(motion: RobotMotion, robot) -> None:
    """Raise InputError naming the problem: lengths, too few frames, non-finite values, joints."""
    src = f"robot motion '{motion.clip}'" if motion.clip else "robot motion"
    if not (np.isfinite(motion.rate_hz) and motion.rate_hz > 0):
        raise InputError(f"rate_hz must be a positive number, got {motion.rate_hz}", src)
    n = np.asarray(motion.q_joints).shape[0]
    arrays = {"q_joints": motion.q_joints, "pelvis_position": motion.pelvis_position, "pelvis_quat": motion.pelvis_quat,
              "left_foot_position": motion.left_foot_position, "left_foot_quat": motion.left_foot_quat,
              "right_foot_position": motion.right_foot_position, "right_foot_quat": motion.right_foot_quat,
              "support": motion.support, "zmp_desired": motion.zmp_desired.xy}
    if motion.actor_pelvis_scaled is not None:
        arrays["actor_pelvis_scaled"] = motion.actor_pelvis_scaled
    widths = {"q_joints": len(motion.joint_names), "pelvis_position": 3, "pelvis_quat": 4, "left_foot_position": 3,
              "left_foot_quat": 4, "right_foot_position": 3, "right_foot_quat": 4, "zmp_desired": 2,
              "actor_pelvis_scaled": 3}
    for name, arr in arrays.items():
        a = np.asarray(arr)
        if a.shape[0] != n:
            raise InputError(f"{name} has {a.shape[0]} frames but q_joints has {n}", src)
        if name in widths and (a.ndim != 2 or a.shape[1] != widths[name]):
            raise InputError(f"{name} must be (frames, {widths[name]}), got {a.shape}", src)
    if n < MIN_FRAMES:
        raise InputError(f"too few frames: {n} (the dynamic mapping needs at least {MIN_FRAMES})", src)
    for name, arr in arrays.items():
        if name == "support":
            continue
        f = _first_bad_frame(arr)
        if f is not None:
            raise InputError(f"{name} is not finite (NaN or inf)", src, frame=f)
    for name in ("pelvis_quat", "left_foot_quat", "right_foot_quat"):
        norms = np.linalg.norm(np.asarray(arrays[name], float), axis=1)
        if np.any(norms < 1e-6):
            raise InputError(f"{name} is a zero quaternion", src, frame=int(np.argmax(norms < 1e-6)))
    sup = np.asarray(motion.support)
    if np.any((sup < 0) | (sup > 3)):
        raise InputError("support codes must be 0..3 (flight, left, right, double)", src,
                         frame=int(np.argmax((sup < 0) | (sup > 3))))
    known = set(robot.joint_names)
    unknown = [j for j in motion.joint_names if j not in known]
    if unknown:
        raise InputError(f"joint(s) not in robot '{robot.name}': {', '.join(unknown[:8])}"
                         + (" ..." if len(unknown) > 8 else ""), src)
    if len(set(motion.joint_names)) != len(motion.joint_names):
        raise InputError("duplicate joint names", src)
    missing_legs = [j for s in ("left", "right") for j in robot.leg_joint_names[s] if j not in motion.joint_names]
    if missing_legs:
        raise InputError(f"leg joint(s) missing from the motion: {', '.join(missing_legs)}", src)
    if motion.robot and motion.robot != robot.name:
        raise InputError(f"motion is for robot '{motion.robot}', not '{robot.name}'", src)


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------

def full_configuration(motion: RobotMotion, robot) -> tuple[np.ndarray, np.ndarray]:
    """(T, nq) pinocchio configurations of a motion and the model-joint index of each motion column."""
    T = motion.frame_count
    cols = np.array([robot.joint_index[j] for j in motion.joint_names], dtype=int)
    q = np.tile(robot.q_initial(), (T, 1))
    q[:, 0:3] = motion.pelvis_position
    quat = np.asarray(motion.pelvis_quat, float)
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, 7 + cols] = motion.q_joints
    return q, cols


def desired_zmp(motion: RobotMotion, method: str, robot=None, inside_margin_m: float | None = None) -> ZmpTrajectory:
    """The desired ZMP of ``method``; with ``robot`` and ``inside_margin_m``, points of frames
    where it lies outside (or within that margin of the edge of) the motion's support polygon
    are pulled inside (support_polygon.pull_inside). Both methods put the double-support ZMP on
    the line between the sole centres, which leaves the polygon where a sole is on its toe edge
    (lower_body.heel_rise)."""
    if method == "projection":
        z = motion.zmp_desired
    elif method == "nakaoka":
        from .zmp_mapping import nakaoka_zmp  # owned by the kinematic-mapping helper

        z = nakaoka_zmp(motion.support, motion.footprints, motion.rate_hz)
        z = z if isinstance(z, ZmpTrajectory) else ZmpTrajectory(np.asarray(z, float), motion.rate_hz, "nakaoka")
    else:
        raise InputError(f"unknown zmp_method '{method}' (known: {', '.join(ZMP_METHODS)})")
    if robot is None or inside_margin_m is None:
        return z
    xy, moved = pull_inside(z.xy, motion.left_foot_position, motion.left_foot_quat, motion.right_foot_position,
                            motion.right_foot_quat, motion.support, robot.foot_length, robot.foot_width, inside_margin_m)
    return replace(z, xy=xy) if moved.any() else z


class _Kinematics:
    """What the resolution reads per frame (CoM and its Jacobian, sole poses and Jacobians, hip
    positions) in preallocated arrays, and the centroidal dynamics of a motion.

    One mapping moves only the pelvis x, y and the 12 leg joints, so by default (``batched``) the
    legs are evaluated for all frames at once (chain_batch) and the rest of the body enters
    through terms those coordinates do not change (its mass moment about the pelvis, its momentum
    rate apart from the pelvis acceleration), taken from the last pinocchio pass over a motion
    with the same other coordinates (the centroidal pass before the iteration). Without one, or
    with ``batched=False``: pinocchio frame by frame with one reused Data (the reference; both
    agree to rounding)."""

    def __init__(self, robot, T: int, batched: bool = True):
        self.model = robot.model
        self.data = self.model.createData()
        self.fids = [robot.sole_frame_ids["left"], robot.sole_frame_ids["right"]]
        self.leg_v = [robot.leg_joint_ids[s] + 6 for s in ("left", "right")]
        self.cols = np.concatenate([np.arange(3)] + self.leg_v)  # base linear + 12 leg columns
        self.leg_c = [slice(3, 9), slice(9, 15)]  # the legs' columns in cols
        nc = self.cols.size
        self.com = np.empty((T, 3))
        self.Jc = np.empty((T, 3, nc))
        self.Jf = np.empty((2, T, 6, nc))
        self.foot_pos = np.empty((2, T, 3))
        self.foot_R = np.empty((2, T, 3, 3))
        self.mass = float(robot.mass)
        self.hip_fids = [robot.model.getFrameId(robot.hip_frames[s]) for s in ("left", "right")]
        self.hip_pos = np.empty((2, T, 3))
        # ankle centre (last leg joint) in the sole frame, and the stretched hip-ankle distance
        d0 = self.model.createData()
        pin.framesForwardKinematics(self.model, d0, pin.neutral(self.model))
        self.ankle_in_sole, self.reach = [], []
        for s, hf in zip(("left", "right"), self.hip_fids):
            ank = d0.oMi[self.model.getJointId(robot.leg_joint_names[s][-1])].translation
            sole = d0.oMf[robot.sole_frame_ids[s]]
            self.ankle_in_sole.append(sole.rotation.T @ (ank - sole.translation))
            self.reach.append(float(np.linalg.norm(d0.oMf[hf].translation - ank)))
        self.legs = None
        if batched:
            chains = [robot.leg_chain(s) for s in ("left", "right")]
            self.legs = [batch_chain(c) for c in chains]
            self.leg_q = [c.q_idx for c in chains]
            bodies = [[self.model.inertias[self.model.getJointId(j)] for j in c.joint_names] for c in chains]
            self.body_mass = [np.array([b.mass for b in leg]) for leg in bodies]
            self.body_lever = [np.array([b.lever for b in leg]) for leg in bodies]
            self.body_inertia = [np.array([b.inertia for b in leg]) for leg in bodies]  # about the body CoM, body axes
            self.rest_mass = self.mass - sum(float(m.sum()) for m in self.body_mass)
            # the chains' root frame (the pelvis) in the base frame: the same for both legs
            root = chains[0]._root_inv.inverse()
            self.root_R, self.root_p = root.rotation.copy(), root.translation.copy()
            self.moving_q = np.concatenate([[0, 1]] + self.leg_q)
            self.fixed_q = np.setdiff1d(np.arange(self.model.nq), self.moving_q)
        self._rest = None  # what the batched evaluation takes from the last pinocchio pass (_remember_rest)
        self._frames = None  # (pelvis xy and legs, both legs' world joint frames) of the last batched pass
        self._base_cols_of = None  # the _rest whose base columns Jc and Jf hold (batched passes write only the legs')
        self._bodies = [None, None]  # per leg (joint frames, _body_coms of them)

    def evaluate(self, q_all: np.ndarray) -> None:
        if self._batched_for(q_all):
            self._set_base_columns()
            moment = self._rest.moment + self._leg_pass(q_all, 0) + self._leg_pass(q_all, 1)
            self.com[:] = q_all[:, :3] + moment / self.mass
            return
        self._base_cols_of = None  # pinocchio overwrites every column
        model, data, cols = self.model, self.data, self.cols
        fl, fr = self.fids
        jcj, ufp, jcom, gfj = pin.computeJointJacobians, pin.updateFramePlacement, pin.jacobianCenterOfMass, pin.getFrameJacobian
        LWA = pin.LOCAL_WORLD_ALIGNED
        for t in range(q_all.shape[0]):
            jcj(model, data, q_all[t])
            self.Jc[t] = jcom(model, data, False)[:, cols]
            self.com[t] = data.com[0]
            for k, fid in enumerate((fl, fr)):
                M = ufp(model, data, fid)
                self.foot_pos[k, t] = M.translation
                self.foot_R[k, t] = M.rotation
                self.Jf[k, t] = gfj(model, data, fid, LWA)[:, cols]
                self.hip_pos[k, t] = ufp(model, data, self.hip_fids[k]).translation
        self._remember_rest(q_all, self.com)

    def centroidal(self, q_all: np.ndarray, rate_hz: float, feet: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM, centroidal momentum rate (linear, angular); with ``feet`` also the sole poses
        (into foot_pos / foot_R) from the same forward kinematics."""
        if self._batched_for(q_all) and self._rest.dynamics is not None and self._rest.dynamics.rate_hz == rate_hz:
            return self._centroidal_legs(q_all, rate_hz, feet)
        v, a = finite_difference_velocities(q_all, rate_hz)
        model = self.model

        def read_feet(t, data):
            for k, fid in enumerate(self.fids):
                M = pin.updateFramePlacement(model, data, fid)
                self.foot_pos[k, t] = M.translation
                self.foot_R[k, t] = M.rotation

        out = centroidal_dynamics(model, q_all, v, a, self.data, read_feet if feet else None)
        self._remember_rest(q_all, out[0], (rate_hz, v, a) + out[1:])
        return out

    def rows(self, rows: np.ndarray) -> SimpleNamespace:
        """The per-frame arrays the pelvis step reads, of some frames only."""
        return SimpleNamespace(com=self.com[rows], Jc=self.Jc[rows], Jf=self.Jf[:, rows], hip_pos=self.hip_pos[:, rows],
                               ankle_in_sole=self.ankle_in_sole, reach=self.reach)

    # ---- the batched evaluation ------------------------------------------------------------

    def _batched_for(self, q_all: np.ndarray) -> bool:
        return (self.legs is not None and self._rest is not None
                and np.array_equal(q_all[:, self.fixed_q], self._rest.fixed_q))

    def _leg_frames(self, q_all: np.ndarray) -> list[tuple[list, list, list]]:
        """Both legs' joint frames (chain_batch.joint_frames) in the world; the last ones again
        if the pelvis and legs have not moved since (a centroidal pass, then an evaluation)."""
        moving = q_all[:, self.moving_q]
        if self._frames is not None and np.array_equal(moving, self._frames[0]):
            return self._frames[1]
        rest = self._rest
        base = (rest.root_R, q_all[:, :3] + rest.root_offset)
        frames = [bc.joint_frames(q_all[:, self.leg_q[k]], base=base) for k, bc in enumerate(self.legs)]
        self._frames = (moving.copy(), frames)
        return frames

    def _body_coms(self, k: int, frames: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint origins, body CoMs and joint axes (T,6,3) of leg k in the world (read only: kept
        with ``frames`` for the evaluation and the centroidal pass that share them)."""
        kept = self._bodies[k]
        if kept is not None and kept[0] is frames:
            return kept[1]
        Rs, ps, axes = frames
        T = len(ps[0])
        coms = [p + (R.reshape(-1, 3) @ lever).reshape(T, 3) for R, p, lever in zip(Rs[1:], ps[1:], self.body_lever[k])]
        out = np.stack(ps[1:], axis=1), np.stack(coms, axis=1), np.stack(axes[1:], axis=1)
        self._bodies[k] = (frames, out)
        return out

    def _set_base_columns(self) -> None:
        """The columns of Jc and Jf that the legs do not change, once per _rest: every body moves
        with the base, whose linear velocity is in the base frame; a sole does not move with the
        other leg."""
        if self._base_cols_of is self._rest:
            return
        self.Jc[:, :, :3] = self._rest.base_R
        self.Jf[:] = 0.0
        self.Jf[:, :, :3, :3] = self._rest.base_R
        self._base_cols_of = self._rest

    def _leg_pass(self, q_all: np.ndarray, k: int) -> np.ndarray:
        """Leg k for all frames: its sole pose, sole and CoM Jacobians (into the arrays; the base
        columns are _set_base_columns') and hip position; returns its mass moment about the pelvis
        origin (T,3), world axes."""
        bc, c = self.legs[k], self.leg_c[k]
        frames = self._leg_frames(q_all)[k]
        Rs, ps, _ = frames
        self.foot_pos[k], self.foot_R[k] = bc.frame_pose("sole", Rs, ps)
        self.hip_pos[k] = bc.frame_pose("hip", Rs, ps)[0]
        bc.frame_jacobian("sole", frames, self.foot_pos[k], out=self.Jf[k][:, :, c])
        origins, coms, w = self._body_coms(k, frames)
        m = self.body_mass[k]
        moment_below = np.cumsum((m[:, None] * coms)[:, ::-1], axis=1)[:, ::-1]  # of the bodies from joint j down
        mass_below = np.cumsum(m[::-1])[::-1]
        # joint j moves the bodies from j down: dc/dq_j = sum_i m_i w_j x (c_i - p_j) / M
        Jcom = cross(w, moment_below - mass_below[:, None] * origins) / self.mass
        self.Jc[:, :, c] = np.swapaxes(Jcom, 1, 2)
        return self._leg_moment(k, coms, q_all)

    def _leg_moment(self, k: int, coms: np.ndarray, q_all: np.ndarray) -> np.ndarray:
        """Leg k's mass moment about the pelvis origin (T,3), world axes, from its body CoMs."""
        m = self.body_mass[k]
        return np.einsum("j,tja->ta", m, coms) - m.sum() * q_all[:, :3]

    def _leg_dynamics(self, q_all: np.ndarray, k: int, qd: np.ndarray, qdd: np.ndarray, omega: np.ndarray,
                      alpha: np.ndarray, pdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Leg k's mass moment about the pelvis origin, momentum rate (m c'') and moment rate about
        the pelvis origin (each (T,3), world), from its joint rates ``qd``, ``qdd`` (T,6) and the
        base's angular velocity, angular acceleration and origin acceleration (world)."""
        frames = self._leg_frames(q_all)[k]
        origins, coms, w = self._body_coms(k, frames)
        p = q_all[:, None, :3]
        w_qd = w * qd[:, :, None]
        om = omega[:, None] + np.cumsum(w_qd, axis=1)  # body angular velocities
        om_parent = np.concatenate([omega[:, None], om[:, :-1]], axis=1)
        al = alpha[:, None] + np.cumsum(w * qdd[:, :, None] + cross(om_parent, w_qd), axis=1)
        al_parent = np.concatenate([alpha[:, None], al[:, :-1]], axis=1)
        # joint origins ride on the parent body, CoMs on their own
        link = origins - np.concatenate([p, origins[:, :-1]], axis=1)
        acc_origin = pdd[:, None] + np.cumsum(cross(al_parent, link) + cross(om_parent, cross(om_parent, link)),
                                              axis=1)
        r = coms - origins
        acc = acc_origin + cross(al, r) + cross(om, cross(om, r))
        m = self.body_mass[k]
        R = np.stack(frames[0][1:], axis=1)
        om_b, al_b = np.einsum("tjba,tjb->tja", R, om), np.einsum("tjba,tjb->tja", R, al)
        I = self.body_inertia[k]
        spin = (np.einsum("jab,tjb->tja", I, al_b, optimize=True)  # d/dt(I w), body axes
                + cross(om_b, np.einsum("jab,tjb->tja", I, om_b, optimize=True)))
        torque = np.einsum("j,tja->ta", m, cross(coms - p, acc)) + np.einsum("tjab,tjb->ta", R, spin)
        return self._leg_moment(k, coms, q_all), np.einsum("j,tja->ta", m, acc), torque

    def _base_and_leg_rates(self, q_all: np.ndarray, rate_hz: float) -> tuple[np.ndarray, list, list]:
        """Base origin acceleration (T,3) and the legs' joint rates (T,6) as finite_difference_velocities."""
        dt = 1.0 / rate_hz
        X = _diff_pad(q_all[:, np.concatenate([np.arange(3)] + self.leg_q)], moving_ends_of(q_all, rate_hz))
        xd = (X[2:] - X[:-2]) / (2 * dt)
        xdd = (X[2:] - 2 * X[1:-1] + X[:-2]) / dt**2
        return xdd[:, :3], [xd[:, 3:9], xd[:, 9:15]], [xdd[:, 3:9], xdd[:, 9:15]]

    def _legs_dynamics(self, q_all: np.ndarray, rate_hz: float, omega: np.ndarray, alpha: np.ndarray):
        """Base origin acceleration and both legs' _leg_dynamics summed."""
        pdd, qd, qdd = self._base_and_leg_rates(q_all, rate_hz)
        parts = [self._leg_dynamics(q_all, k, qd[k], qdd[k], omega, alpha, pdd) for k in range(2)]
        return (pdd,) + tuple(a + b for a, b in zip(*parts))

    def _centroidal_legs(self, q_all: np.ndarray, rate_hz: float, feet: bool):
        """centroidal() from the legs' batched dynamics and the rest of the body's terms."""
        rest, dyn = self._rest, self._rest.dynamics
        pdd, moment, force, torque = self._legs_dynamics(q_all, rate_hz, dyn.omega, dyn.alpha)
        # the rest of the body: its CoM rides on the pelvis origin p (moment S), so
        # m_r c_r'' = m_r p'' + K_force and its moment rate about p is S x p'' + K_torque
        com = q_all[:, :3] + (rest.moment + moment) / self.mass
        dl = self.rest_mass * pdd + dyn.force + force
        dk = cross(rest.moment, pdd) + dyn.torque + torque - cross(com - q_all[:, :3], dl)
        if feet:
            for k, bc in enumerate(self.legs):
                Rs, ps, _ = self._leg_frames(q_all)[k]
                self.foot_pos[k], self.foot_R[k] = bc.frame_pose("sole", Rs, ps)
        return com, dl, dk

    def _remember_rest(self, q_all: np.ndarray, com: np.ndarray, dynamics: tuple | None = None) -> None:
        """After a pinocchio pass (CoM ``com``; with ``dynamics`` (rate, v, a, h_dot linear,
        angular) a centroidal one): the terms of all but the legs that the batched evaluation adds."""
        if self.legs is None:
            return
        p = q_all[:, :3]
        if not self._batched_for(q_all):
            base_R = Rotation.from_quat(q_all[:, 3:7]).as_matrix()
            self._rest = SimpleNamespace(fixed_q=q_all[:, self.fixed_q].copy(), base_R=base_R, root_R=base_R @ self.root_R,
                                         root_offset=base_R @ self.root_p, dynamics=None)
            self._frames = None
            legs = sum(self._leg_moment(k, self._body_coms(k, f)[1], q_all) for k, f in enumerate(self._leg_frames(q_all)))
            self._rest.moment = self.mass * (com - p) - legs
        rest = self._rest
        if dynamics is None or (rest.dynamics is not None and rest.dynamics.rate_hz == dynamics[0]):
            return
        rate_hz, v, a, dl, dk = dynamics
        omega = np.einsum("tij,tj->ti", rest.base_R, v[:, 3:6])  # pinocchio's base velocities are local
        alpha = np.einsum("tij,tj->ti", rest.base_R, a[:, 3:6])
        pdd, _, force, torque = self._legs_dynamics(q_all, rate_hz, omega, alpha)
        rest.dynamics = SimpleNamespace(rate_hz=rate_hz, omega=omega, alpha=alpha,
                                        force=dl - self.rest_mass * pdd - force,
                                        torque=dk + cross(com - p, dl) - cross(rest.moment, pdd) - torque)


def _batched_lstsq(J: np.ndarray, B: np.ndarray, damping) -> np.ndarray:
    """Solve J X = B per frame (T,6,6)\\(T,6,k) with a Tikhonov term (damping = lambda^2, scalar or (T,))."""
    Jt = transposed(J)
    H = Jt @ J
    diag = np.einsum("tii->ti", H)  # a writable view: the damping added in place, no (T,n,n) temporaries
    diag += np.asarray(damping, float).reshape(-1, 1)
    return spd_solve(H, Jt @ B)


def _foot_errors(kin: _Kinematics, target_pos, target_R) -> np.ndarray:
    """(2, T, 6) [linear; angular] world-frame errors target - current of both soles."""
    err = np.empty((2,) + target_pos.shape[1:2] + (6,))
    for k in range(2):
        err[k, :, :3] = target_pos[k] - kin.foot_pos[k]
        err[k, :, 3:] = log3(target_R[k] @ np.swapaxes(kin.foot_R[k], 1, 2))  # log(R_target R_current^T)
    return err


ROT_WEIGHT = 0.3  # m/rad: sole orientation error weight vs position in the (locked-joint) leg solves


def _embedded_step(kin, err, com_des, base_xy_to_local, leg_c, free, opt, riding=None):
    """Leg responses A (T,6,2), foot corrections W (T,6) per leg and the pelvis step d (T,2).

    ``free[k]`` (T,6) bool: leg joints allowed to move (False: locked at a limit; None: all free). Weighted,
    damped least squares (position before orientation) so a locked joint costs orientation first.
    ``riding[k]`` (T,) in [0, 1]: the fraction of the pelvis step leg k's sole follows (1: the leg
    keeps its angles; a swing leg mid-swing: its foot must not hold the pelvis back).
    """
    J_emb = kin.Jc[:, :2, :3] @ base_xy_to_local  # (T,2,2): CoM w.r.t. pelvis xy, legs frozen
    rhs = com_des[:, :2] - kin.com[:, :2]
    wt = np.array([1.0, 1.0, 1.0, ROT_WEIGHT, ROT_WEIGHT, ROT_WEIGHT])[None, :, None]
    A, W, Rs, r0s = [], [], [], []
    for k in range(2):
        Jl = kin.Jf[k][:, :, leg_c[k]]  # (T,6,6) sole w.r.t. its free leg joints
        Jl = Jl.copy() if free is None else Jl * free[k][:, None, :]
        Jlb = kin.Jf[k][:, :, :3] @ base_xy_to_local  # (T,6,2) sole w.r.t. pelvis xy
        e2 = row_sq_sum(err[k][:, :3]) + 0.01 * row_sq_sum(err[k][:, 3:])
        X = _batched_lstsq(wt * Jl, wt * np.concatenate([Jlb, err[k][:, :, None]], axis=2),
                           max(opt.damping, 1e-12) + 1e-3 * e2)
        # a riding leg follows (1 - riding) of the step and corrects that much of its sole error
        # (from its riding target with swing_ride_targets); riding 1: it keeps its angles
        keep = 1.0 if riding is None else 1.0 - riding[k]
        A.append(X[:, :, :2] * keep[..., None, None] if riding is not None else X[:, :, :2])
        W.append(X[:, :, 2] * keep[..., None] if riding is not None else X[:, :, 2])
        # sole residual after the step, r0 - R d (zero when the leg can follow: 6 free joints)
        # a riding sole does not hold the pelvis back at all (its leg follows only what it can)
        bound = 1.0 if riding is None else (riding[k] == 0).astype(float)
        Rs.append(wt * (Jl @ A[k] - Jlb) * (bound[..., None, None] if riding is not None else 1.0))
        r0s.append(wt[..., 0] * (np.einsum("tij,tj->ti", Jl, W[k]) - err[k]) * (bound[..., None] if riding is not None else 1.0))
        Jcl = kin.Jc[:, :2, leg_c[k]]  # (T,2,6)
        J_emb -= Jcl @ A[k]  # legs follow the pelvis with the soles fixed
        rhs -= np.einsum("tij,tj->ti", Jcl, W[k])
    # d = argmin |J_emb d - rhs|^2 + mu sum_k |r0_k - R_k d|^2: where a leg is locked at a limit
    # (or singular) the pelvis gives up CoM tracking rather than dragging the sole
    Jt = transposed(J_emb)
    H = Jt @ J_emb + 1e-12 * np.eye(2)
    g = np.einsum("tij,tj->ti", Jt, rhs)
    for R, r0 in zip(Rs, r0s):
        Rt = transposed(R)
        H += opt.foot_priority * (Rt @ R)
        g += opt.foot_priority * np.einsum("tij,tj->ti", Rt, r0)
    d = solve_2x2(H, g)
    nd = row_norm(d)
    d *= np.minimum(1.0, opt.max_step_m / np.maximum(nd, 1e-300))[:, None]
    return A, W, d


def _reach_project(kin, d, target_pos, target_R, opt, riding=None):
    """Limit the pelvis step so |hip_xy + d - ankle_xy| <= r (stretched leg, fixed heights);
    never tighter than the current distance (d = 0 always allowed); legs ``riding`` the pelvis
    do not limit it. Returns (d, limited mask)."""
    d_free = d.copy()
    centres, radii = [], []
    for k in range(2):
        ankle = target_pos[k] + np.einsum("tij,j->ti", target_R[k], kin.ankle_in_sole[k])
        c = ankle[:, :2] - kin.hip_pos[k][:, :2]
        dz = kin.hip_pos[k][:, 2] - ankle[:, 2]
        r = np.sqrt(np.maximum((opt.reach_fraction * kin.reach[k]) ** 2 - dz**2, 0.0))
        centres.append(c)
        r = np.maximum(r, row_norm(c))
        radii.append(r if riding is None else np.where(riding[k] > 0, np.inf, r))
    for _ in range(4):  # alternating projections onto the two discs
        for c, r in zip(centres, radii):
            v = d - c
            nv = row_norm(v)
            d = c + v * np.minimum(1.0, r / np.maximum(nv, 1e-300))[:, None]
    return d, row_norm(d - d_free) > 1e-9


def _swing_riding(support: np.ndarray, rate_hz: float, ramp_s: float) -> list[np.ndarray]:
    """Per leg (T,) in [0, 1]: 0 in stance, rising to 1 (smoothstep over ``ramp_s``) after a
    lift-off and back to 0 before the touch-down, so the sole meets its footprint again."""
    from .lower_body import smoothstep
    from .support_phases import runs

    T = len(support)
    n = max(1.0, ramp_s * rate_hz)
    out = []
    for bit in (LEFT, RIGHT):
        w = np.zeros(T)
        for a, b in runs((support & bit) == 0):
            i = np.arange(a, b + 1)
            from_lift = (i - a + 1) if a > 0 else np.full(len(i), np.inf)
            to_land = (b + 1 - i) if b < T - 1 else np.full(len(i), np.inf)
            w[a:b + 1] = smoothstep(np.minimum(from_lift, to_land) / n)
        out.append(w)
    return out


def _riding_targets(target_pos: np.ndarray, riding, pelvis_xy: np.ndarray, pelvis_in: np.ndarray, opt) -> np.ndarray:
    """With ``opt.swing_ride_targets``: (2,T,3) sole targets with each leg's moved by ``riding[k]``
    (T,) x the pelvis xy shift from the input so far, so a riding sole goes with that fraction of
    the shift (see the module doc); else ``target_pos`` as it is."""
    if riding is None or not opt.swing_ride_targets:
        return target_pos
    out = target_pos.copy()
    shift = pelvis_xy - pelvis_in
    for k in range(2):
        out[k][:, :2] += riding[k][:, None] * shift
    return out


def _reachable_swing_targets(kin, target_pos: np.ndarray, target_R: np.ndarray, support: np.ndarray, opt) -> np.ndarray:
    """With ``opt.swing_within_reach``: (2,T,3) sole targets with each swing sole whose ankle is
    beyond ``opt.reach_fraction`` of the stretched leg from the hip pulled along the hip-ankle line
    to that distance; else the targets as they are. The per-frame leg solves on an unreachable
    swing sole end at the stretched-leg singularity and jump between nearest-reachable poses."""
    if not opt.swing_within_reach:
        return target_pos
    fraction = opt.reach_fraction
    out = target_pos.copy()
    for k, bit in enumerate((LEFT, RIGHT)):
        swing = (np.asarray(support) & bit) == 0
        ankle_offset = np.einsum("tij,j->ti", target_R[k], kin.ankle_in_sole[k])
        v = target_pos[k] + ankle_offset - kin.hip_pos[k]
        n = row_norm(v)
        r = fraction * kin.reach[k]
        far = swing & (n > r)
        out[k][far] = kin.hip_pos[k][far] + v[far] * (r / n[far])[:, None] - ankle_offset[far]
    return out


def _leg_solve_targets(kin, q, setup: "_PassSetup", support, opt) -> np.ndarray:
    """(2,T,3) sole positions the leg solves aim at this iteration: the setup's targets, riding
    soles moved with the pelvis (_riding_targets), unreachable swing soles brought within reach
    (_reachable_swing_targets)."""
    ride = _riding_targets(setup.target_pos, setup.riding, q[:, 0:2], setup.pelvis_in, opt)
    return _reachable_swing_targets(kin, ride, setup.target_R, support, opt)


def _moving_end_pins(com: np.ndarray, rate_hz: float, opt) -> tuple:
    """(start, end) CoM xy pins for solve_com: the input CoM at an end where it moves faster than
    ``opt.moving_end_speed`` (robot_motion.moving_ends), else None (steady padding)."""
    moving = moving_ends(com[:, :2], rate_hz, opt.moving_end_speed)
    return tuple(com[i, :2].copy() if m else None for i, m in zip((0, -1), moving))


def _near_limits(q_leg: np.ndarray, lo: np.ndarray, hi: np.ndarray, rate_hz: float, ramp_s: float,
                 tol: float = 0.02) -> np.ndarray:
    """(T,) in [0, 1]: 1 where a joint of the leg is within ``tol`` rad of a limit, widened and
    faded over ``ramp_s`` (a smooth weight, not a per-frame switch)."""
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d

    at = ((q_leg <= lo + tol) | (q_leg >= hi - tol)).any(axis=1).astype(float)
    n = max(1, int(round(ramp_s * rate_hz)))
    return np.clip(gaussian_filter1d(maximum_filter1d(at, 2 * n + 1), 0.5 * n, mode="nearest"), 0.0, 1.0)


def _resolution_step(kin, q, com_des, target_pos, target_R, base_xy_to_local, leg_q, leg_c, all_leg_q, lo, hi, opt,
                     riding=None):
    """One batched Newton step of the embedded-motion kinematic resolution (module doc, step 3),
    joint-limit aware: leg joints that the step would push past a limit are locked and the step
    re-solved. Updates q in place; returns the pelvis shifts d (T, 2), the number of leg values
    still clamped and the (T,) mask of reach-limited frames."""
    err = _foot_errors(kin, target_pos, target_R)
    free = None
    lo_k = [lo[6 * k:6 * k + 6] for k in range(2)]
    hi_k = [hi[6 * k:6 * k + 6] for k in range(2)]
    tol = 1e-6
    A, W, d = _embedded_step(kin, err, com_des, base_xy_to_local, leg_c, free, opt, riding)
    d, reach_limited = _reach_project(kin, d, target_pos, target_R, opt, riding)
    dq = _leg_joint_steps(A, W, d)
    if opt.clamp_joint_limits:
        # active set: lock the joints that sit at a limit and are pushed further out
        push = [((q[:, leg_q[k]] <= lo_k[k] + tol) & (dq[k] < 0)) | ((q[:, leg_q[k]] >= hi_k[k] - tol) & (dq[k] > 0))
                for k in range(2)]
        rows = np.flatnonzero(push[0].any(axis=1) | push[1].any(axis=1))
        if len(rows):  # re-solve the frames with a locked joint (the others' step stays as it is)
            free = [1.0 - p for p in push]
            pick = (lambda per_leg: None if per_leg is None else [a[rows] for a in per_leg])
            sub = kin.rows(rows)
            A_r, W_r, d_r = _embedded_step(sub, err[:, rows], com_des[rows], base_xy_to_local[rows], leg_c, pick(free), opt,
                                           pick(riding))
            d[rows], reach_limited[rows] = _reach_project(sub, d_r, target_pos[:, rows], target_R[:, rows], opt, pick(riding))
            for k in range(2):
                A[k][rows], W[k][rows] = A_r[k], W_r[k]
            dq = _leg_joint_steps(A, W, d, free)
    big = np.maximum(row_max_abs(dq[0]), row_max_abs(dq[1]))
    sc = np.minimum(1.0, opt.max_joint_step_rad / np.maximum(big, 1e-300))
    if opt.clamp_joint_limits:
        # step until the first free joint reaches its limit (it is locked in the next iteration)
        for k in range(2):
            qk = q[:, leg_q[k]]
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(dq[k] > 0, (hi_k[k] - qk) / dq[k], np.where(dq[k] < 0, (lo_k[k] - qk) / dq[k], np.inf))
            room = np.where(room < 0, 0.0, room)  # already outside: no further move that way
            sc = np.minimum(sc, room.min(axis=1))
    d *= sc[:, None]
    q[:, 0:2] += d
    for k in range(2):
        q[:, leg_q[k]] += sc[:, None] * dq[k]
    clamped = 0
    if opt.clamp_joint_limits:
        legs = q[:, all_leg_q]
        clipped = np.clip(legs, lo, hi)
        clamped = int(np.sum(np.abs(clipped - legs) > 1e-9))
        q[:, all_leg_q] = clipped
    return d, clamped, reach_limited


def _leg_joint_steps(A, W, d, free=None) -> list:
    """Each leg's joint step that goes with the pelvis shifts d (T, 2) of _embedded_step: W - A d,
    zero for locked joints (``free`` 0)."""
    steps = [W[k] - np.einsum("tij,tj->ti", A[k], d) for k in range(2)]
    return steps if free is None else [s * f for s, f in zip(steps, free)]


def _legs_only_step(kin, q, target_pos, target_R, leg_q, leg_c, lo, hi, opt, riding=None) -> None:
    """One damped, limit-aware Newton step of the legs alone (pelvis fixed) towards the soles;
    legs ``riding`` the pelvis take (1 - that fraction) of the step."""
    err = _foot_errors(kin, target_pos, target_R)
    wt = np.array([1.0, 1.0, 1.0, ROT_WEIGHT, ROT_WEIGHT, ROT_WEIGHT])
    for k in range(2):
        lo_k, hi_k = lo[6 * k:6 * k + 6], hi[6 * k:6 * k + 6]
        qk = q[:, leg_q[k]]
        Jl = kin.Jf[k][:, :, leg_c[k]]
        e2 = row_sq_sum(err[k][:, :3]) + 0.01 * row_sq_sum(err[k][:, 3:])
        free = np.ones((q.shape[0], 6))
        for _ in range(2):
            dq = _batched_lstsq(wt[None, :, None] * Jl * free[:, None, :], (wt * err[k])[:, :, None],
                                max(opt.damping, 1e-12) + 1e-3 * e2)[:, :, 0] * free
            push = ((qk <= lo_k + 1e-6) & (dq < 0)) | ((qk >= hi_k - 1e-6) & (dq > 0))
            if not push.any():
                break
            free = free * (1.0 - push)
        if riding is not None:
            dq = dq * (1.0 - riding[k])[:, None]
        big = row_max_abs(dq)
        sc = np.minimum(1.0, opt.max_joint_step_rad / np.maximum(big, 1e-300))
        q[:, leg_q[k]] = np.clip(qk + sc[:, None] * dq, lo_k, hi_k)


# --------------------------------------------------------------------------------------------
# The mapping
# --------------------------------------------------------------------------------------------

def map_dynamic(motion: RobotMotion, robot, options: DynamicOptions | None = None) -> DynamicResult:
    """Fig. 4 iteration; see the module doc. Non-convergence is a status, not an exception.

    Not in the paper (``reach_relief_rounds``; 0: off): where the legs cannot carry the pelvis to
    the pendulum CoM (a stance knee at its straight limit: the pelvis height of the kinematic
    mapping is too high for the shift the ZMP asks), the pelvis is lowered there (a smooth
    window, by the CoM shortfall, at most ``reach_relief_max_m`` in all) and the mapping is run
    again from that motion; a round is kept only if it leaves _relief_margin fewer frames
    unreached (or none). A round clearly behind the kept run after
    ``reach_relief_check_iterations`` iterations is given up there (module doc). Then, below ``second_pass_below`` inside, the strong-feedback second pass
    (module doc); the result says which run it is (its last message).

    The second pass depends on the first only through the shared start (_SharedStart), and the
    relief rounds only on the first pass's result (the second pass maps the input motion, not a
    relieved one). So with ``second_core`` the second pass starts in a forked child on the second
    core where the two passes part, while this process finishes the first pass and runs the relief
    rounds; the child is dropped if the second pass turns out unneeded. Where the passes never
    part (the first pass ended before its feedback), the rounds run in the child beside the second
    pass instead. Either way the result is the same as one after the other (second_core.py)."""
    opt = options or DynamicOptions()
    strong = _second_pass_options(opt)
    # the second pass iterates like the first until its feedback starts: it resumes from there
    shared = _SharedStart(strong.feedback_start_m) if opt.second_pass_below is not None else None
    early = []  # the second pass, forked where the passes part (if a second core is usable)

    def second_pass() -> DynamicResult:
        return _map_dynamic_once(motion, robot, strong, resume=shared if shared.iteration else None)

    def second_pass_needed(res: DynamicResult) -> bool:
        return (opt.second_pass_below is not None and res.status != "diverged"
                and res.zmp_in_support_fraction < opt.second_pass_below)

    if shared is not None and opt.second_core and available():
        shared.on_part = lambda: early.append(beside(second_pass))
    try:
        first = _map_dynamic_once(motion, robot, opt, shared=shared)
    except BaseException:
        for job in early:
            job.cancel()
        raise
    trial = None
    if early and early[0].forked:
        with early[0]:
            res = _reach_relief_rounds(motion, robot, opt, first)  # meanwhile
            if second_pass_needed(res):
                trial = early[0].result()
            else:
                early[0].cancel()
    elif second_pass_needed(first) and _relief_step(first, motion, opt, np.zeros(motion.frame_count)) is not None:
        with beside(_reach_relief_rounds, motion, robot, opt, first, enabled=opt.second_core) as rounds:
            if rounds.forked:
                trial = second_pass()  # meanwhile; dropped below if the relief rounds make it unneeded
            res = rounds.result()
    else:
        res = _reach_relief_rounds(motion, robot, opt, first)
    if second_pass_needed(res):
        if trial is None:  # not computed beside the relief rounds
            trial = second_pass()
        better = (trial.status != "diverged"
                  and (trial.zmp_in_support_fraction, -trial.zmp_rms_error_m) > (res.zmp_in_support_fraction, -res.zmp_rms_error_m))
        note = (f"second pass (ZMP feedback up to {1e3 * opt.second_pass_feedback_max_m:.0f} mm per correction): "
                f"multibody ZMP inside {100 * trial.zmp_in_support_fraction:.1f} % against "
                f"{100 * res.zmp_in_support_fraction:.1f} %: {'kept' if better else 'not kept'}")
        if better:
            trial.messages[:0] = res.messages
            trial.timings_s = {k: trial.timings_s.get(k, 0.0) + res.timings_s.get(k, 0.0) for k in trial.timings_s}
            res = trial
        else:
            res.timings_s = {k: res.timings_s.get(k, 0.0) + trial.timings_s.get(k, 0.0) for k in res.timings_s}
        res.messages.append(note)
    return res


def _second_pass_options(opt: DynamicOptions) -> DynamicOptions:
    """The second pass's options (map_dynamic): from scratch (the first pass may not have settled),
    no reach relief rounds and no smoothing around unreached frames (measured no better with
    either, and the pass costs what the first did)."""
    return replace(opt, feedback_max_m=opt.second_pass_feedback_max_m, feedback_start_m=opt.second_pass_start_m,
                   feedback_accept="inside", second_pass_below=None, smooth_constrained_s=0.0)


def _relief_step(res: DynamicResult, motion: RobotMotion, opt: DynamicOptions, lowered: np.ndarray) -> np.ndarray | None:
    """How much more a reach relief round after ``res`` lowers the pelvis per frame (None: no
    round: nothing unreached, nothing left of reach_relief_max_m, or a diverged run)."""
    if opt.reach_relief_rounds <= 0 or res.com_desired is None or res.status == "diverged":
        return None
    short = np.linalg.norm(res.motion.com[:, :2] - res.com_desired[:, :2], axis=1)
    need = np.where(short > UNREACHED_M, short, 0.0)
    if not need.any():
        return None
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d

    sigma = max(1.0, opt.reach_relief_sigma_s * motion.rate_hz)
    window = maximum_filter1d(need, size=int(4 * sigma) + 1, mode="nearest")
    step = np.maximum(np.minimum(gaussian_filter1d(window, sigma, mode="nearest"), opt.reach_relief_max_m - lowered), 0.0)
    return step if step.max() >= 1e-3 else None


def _reach_relief_rounds(motion: RobotMotion, robot, opt: DynamicOptions, res: DynamicResult) -> DynamicResult:
    """The reach relief rounds (map_dynamic) after the first pass ``res``: the kept run."""
    lowered = np.zeros(motion.frame_count)
    # a lowered pelvis moves the soles of the input's leg angles: from here the soles are targets
    feet = {k: getattr(res.motion, k) for k in ("left_foot_position", "left_foot_quat", "right_foot_position",
                                                 "right_foot_quat")}
    opt_relief = replace(opt, foot_targets="motion")
    for rnd in range(max(0, opt.reach_relief_rounds)):
        step = _relief_step(res, motion, opt, lowered)
        if step is None:
            break
        pelvis = np.asarray(motion.pelvis_position, float).copy()
        pelvis[:, 2] -= lowered + step
        # both runs go through the iteration alike (same schedule, similar start): on the real clips
        # no trial whose unreached frames stayed well above the kept run's early on ended better
        k = opt.reach_relief_check_iterations
        early = res.com_unreached_per_iteration[1:k]
        give_up = None
        if k >= 2 and len(early) == k - 1:
            give_up = (k, min(early) + _relief_margin(min(early)))
        trial = _map_dynamic_once(replace(motion, pelvis_position=pelvis, **feet), robot, opt_relief, give_up)
        if trial is None:
            res.messages.append(f"reach relief round {rnd + 1} (pelvis lowered up to {1e3 * (lowered + step).max():.0f} mm) "
                                f"given up after {k} iterations: more than {give_up[1]:.0f} frames unreached "
                                f"(the kept run: {min(early)} in the same iterations): not kept")
            break
        gain_needed = min(_relief_margin(res.com_unreached_frames), res.com_unreached_frames)  # or all of them
        if trial.com_unreached_frames > res.com_unreached_frames - gain_needed or trial.status == "diverged":
            res.messages.append(f"reach relief round {rnd + 1} (pelvis lowered up to {1e3 * (lowered + step).max():.0f} mm) "
                                f"left {trial.com_unreached_frames} frames unreached (before {res.com_unreached_frames}): not kept")
            break
        lowered += step
        trial.messages.append(f"reach relief round {rnd + 1}: pelvis lowered up to {1e3 * lowered.max():.0f} mm in "
                              f"{int(np.sum(lowered > 1e-3))} frames; CoM unreached in {trial.com_unreached_frames} frames "
                              f"(before {res.com_unreached_frames})")
        trial.messages[:0] = [m for m in res.messages if m.startswith("reach relief")]
        trial.timings_s = {k: trial.timings_s.get(k, 0.0) + res.timings_s.get(k, 0.0) for k in trial.timings_s}
        res = trial
    res.pelvis_lowered_frames = int(np.sum(lowered > 1e-3))
    res.pelvis_lowered_max_m = float(lowered.max()) if lowered.size else 0.0
    return res


def _frames_outside(kin: _Kinematics, zmp_xy: np.ndarray, support, robot) -> int:
    """Frames whose multibody ZMP lies outside the support polygon of the soles ``kin`` holds (its
    last evaluation with the feet), as the output's margins are measured."""
    quats = [Rotation.from_matrix(kin.foot_R[k]).as_quat() for k in range(2)]
    margin = signed_margin(zmp_xy, kin.foot_pos[0], quats[0], kin.foot_pos[1], quats[1], support,
                           robot.foot_length, robot.foot_width)
    return int(np.sum(np.isfinite(margin) & (margin < 0.0)))


@dataclass
class _PassSetup:
    """What a pass over a motion computes before its iteration (_prepare_pass); read only from
    then on, so passes over the same motion with the same setup options share one."""
    zd: ZmpTrajectory
    p_des: np.ndarray  # (T,2) desired ZMP, flight frames interpolated
    messages: list[str]
    q: np.ndarray  # (T,nq) input configurations
    cols: np.ndarray
    pelvis_in: np.ndarray
    kin: _Kinematics  # after the input's centroidal pass (its _rest stays the same for any pass over the motion)
    target_pos: np.ndarray
    target_R: np.ndarray
    input_rms: float
    input_foot_error: float
    base_xy_to_local: np.ndarray
    leg_q: list
    leg_c: list
    lo: np.ndarray
    hi: np.ndarray
    all_leg_q: np.ndarray
    riding: list | None
    pins: tuple
    seconds: float


@dataclass
class _SharedStart:
    """A later pass over the same motion that iterates like this one until its ZMP feedback
    starts (map_dynamic's second pass: only its feedback options differ): the pass it is handed
    to records its setup and its loop state at the top of the last iteration up to which both
    run alike, and the later pass resumes from there instead of repeating them. The iteration is
    deterministic, so the later pass's result is the same as from scratch.

    Alike means: neither pass has fed back (a pass feeds back only once the 95th-percentile
    pelvis step of an iteration is below its ``feedback_start_m``), and the later pass would not
    have fed back at the end of the iterations before."""
    feedback_start_m: float  # the later pass's
    on_part: Callable[[], None] | None = None  # called where the passes part (the later pass can start)
    setup: _PassSetup | None = None
    iteration: int = 0  # resume at the top of this iteration (0: nothing recorded)
    state: tuple = ()  # the loop state there (see _map_dynamic_once)


def _prepare_pass(motion: RobotMotion, robot, opt: DynamicOptions) -> _PassSetup:
    """The setup of _map_dynamic_once: inputs checked, desired ZMP, the input's centroidal pass,
    the sole targets, joint limits, riding weights and moving-end pins."""
    t_start = time.perf_counter()
    validate_motion(motion, robot)
    rate = float(motion.rate_hz)
    T = motion.frame_count
    zd = desired_zmp(motion, opt.zmp_method, robot, opt.desired_zmp_inside_margin_m)
    p_des = np.asarray(zd.xy, float)
    if p_des.shape != (T, 2):
        raise InputError(f"desired ZMP ({opt.zmp_method}) has shape {p_des.shape}, expected ({T}, 2)")
    messages: list[str] = []
    bad = ~np.isfinite(p_des).all(axis=1)
    if bad.any():
        flight = np.asarray(motion.support) == FLIGHT
        if np.any(bad & ~flight) or bad.all():
            raise InputError(f"desired ZMP ({opt.zmp_method}) is not finite in a supported frame",
                             frame=int(np.argmax(bad & ~flight)))
        idx = np.arange(T)
        p_des = p_des.copy()
        for k in range(2):
            p_des[bad, k] = np.interp(idx[bad], idx[~bad], p_des[~bad, k])
        messages.append(f"desired ZMP undefined in {int(bad.sum())} flight frames: interpolated for the pendulum")
    if np.any(np.asarray(motion.support) == FLIGHT):
        messages.append(f"{int(np.sum(np.asarray(motion.support) == FLIGHT))} flight frames: the ZMP is undefined there "
                        "(pendulum target kept, excluded from margins)")

    q, cols = full_configuration(motion, robot)
    pelvis_in = q[:, 0:2].copy()
    kin = _Kinematics(robot, T, opt.batched_kinematics)
    target_pos = np.stack([np.asarray(motion.left_foot_position, float), np.asarray(motion.right_foot_position, float)])
    target_R = np.stack([Rotation.from_quat(motion.left_foot_quat).as_matrix(),
                         Rotation.from_quat(motion.right_foot_quat).as_matrix()])
    c_in, dl_in, dk_in = kin.centroidal(q, rate, feet=True)
    p_in_mb = zmp_from_wrench(c_in, dl_in, dk_in, kin.mass, opt.gravity, opt.ground_z)
    e_in = np.linalg.norm(p_in_mb - p_des, axis=1)
    ok_in = (np.asarray(motion.support) != FLIGHT) & np.isfinite(e_in)
    input_rms = float(np.sqrt(np.mean(e_in[ok_in] ** 2))) if ok_in.any() else float("nan")
    input_ferr = _foot_errors(kin, target_pos, target_R)
    input_foot_error = float(np.max(np.linalg.norm(input_ferr[:, :, :3], axis=2)))
    if opt.foot_targets == "fk":
        target_pos = kin.foot_pos.copy()
        target_R = kin.foot_R.copy()
    elif opt.foot_targets != "motion":
        raise InputError(f"foot_targets must be 'motion' or 'fk', got '{opt.foot_targets}'")
    if input_foot_error > 1e-3:
        messages.append(f"the input's joint angles miss its sole arrays by up to {input_foot_error * 1e3:.1f} mm; "
                        + ("the soles of the joint angles are kept" if opt.foot_targets == "fk"
                           else "the dynamic mapping tracks the sole arrays"))
    R_base = Rotation.from_quat(q[:, 3:7]).as_matrix()
    Exy = np.eye(3)[:, :2]
    base_xy_to_local = np.einsum("tji,jk->tik", R_base, Exy)  # (T,3,2): local base velocity of a world xy shift
    leg_q = [robot.leg_joint_ids[s] + 7 for s in ("left", "right")]
    leg_c = kin.leg_c
    lo = np.concatenate([robot.q_lower[robot.leg_joint_ids[s]] for s in ("left", "right")])
    hi = np.concatenate([robot.q_upper[robot.leg_joint_ids[s]] for s in ("left", "right")])
    all_leg_q = np.concatenate(leg_q)
    riding = None
    if opt.swing_rides_pelvis or opt.swing_rides_at_limits:
        riding = _swing_riding(np.asarray(motion.support), rate, opt.swing_ride_ramp_s)
        if opt.swing_rides_at_limits and not opt.swing_rides_pelvis:
            riding = [w * _near_limits(q[:, leg_q[k]], lo[6 * k:6 * k + 6], hi[6 * k:6 * k + 6], rate,
                                        opt.swing_ride_ramp_s) for k, w in enumerate(riding)]
    pins = _moving_end_pins(c_in, rate, opt) if opt.pin_moving_ends else (None, None)
    for end, pin in zip(("start", "end"), pins):
        if pin is not None:
            messages.append(f"the clip {end}s in motion: the CoM there is pinned to the input's, not padded steady")
    return _PassSetup(zd, p_des, messages, q, cols, pelvis_in, kin, target_pos, target_R, input_rms, input_foot_error,
                      base_xy_to_local, leg_q, leg_c, lo, hi, all_leg_q, riding, pins, time.perf_counter() - t_start)


def _copied(values):
    """``values`` with its arrays and lists copied (also inside tuples), the rest as it is."""
    if isinstance(values, tuple):
        return tuple(_copied(v) for v in values)
    return values.copy() if isinstance(values, (np.ndarray, list)) else values


def _map_dynamic_once(motion: RobotMotion, robot, opt: DynamicOptions, give_up: tuple[int, float] | None = None,
                      shared: _SharedStart | None = None, resume: _SharedStart | None = None) -> DynamicResult | None:
    """The mapping of ``motion`` as it is (map_dynamic adds the reach relief rounds). ``give_up``
    (iteration k, count): None if after iteration k the fewest frames with the CoM unreached at
    the start of iterations 2..k is still above count (a reach relief trial that is clearly worse).
    ``shared``: a later pass this one records its shared start for; ``resume``: the shared start
    an earlier pass over ``motion`` recorded for this one (see _SharedStart)."""
    if opt.zmp_method not in ZMP_METHODS:
        raise InputError(f"unknown zmp_method '{opt.zmp_method}' (known: {', '.join(ZMP_METHODS)})")
    if opt.feedback_accept not in ("rms", "inside"):
        raise InputError(f"unknown feedback_accept '{opt.feedback_accept}' (known: rms, inside)")
    timings: dict[str, float] = {"setup": 0.0, "com_solver": 0.0, "kinematics": 0.0, "resolution": 0.0,
                                 "multibody_zmp": 0.0, "metrics": 0.0}
    t_start = time.perf_counter()
    rate = float(motion.rate_hz)
    T = motion.frame_count
    setup = resume.setup if resume is not None else _prepare_pass(motion, robot, opt)
    if resume is None:
        timings["setup"] = setup.seconds
    zd, p_des, cols, pelvis_in, kin, pins = setup.zd, setup.p_des, setup.cols, setup.pelvis_in, setup.kin, setup.pins
    target_pos, target_R, riding = setup.target_pos, setup.target_R, setup.riding
    leg_q, leg_c, lo, hi, all_leg_q = setup.leg_q, setup.leg_c, setup.lo, setup.hi, setup.all_leg_q
    base_xy_to_local, input_rms, input_foot_error = setup.base_xy_to_local, setup.input_rms, setup.input_foot_error
    q, messages = setup.q.copy(), list(setup.messages)
    p_in = p_des.copy()
    changes: list[float] = []
    status = "max_iterations"
    com_des = None
    clamped = 0
    reach_limited = 0
    reach_mask = np.zeros(T, bool)
    it = 0
    best = (np.inf, q.copy())
    fb_active = opt.zmp_feedback
    fb_rms_prev = np.inf
    fb_kept = None  # (frames outside, q, p_in) at the last accepted feedback (feedback_accept 'inside')
    p_in_prev = p_in.copy()
    unreached: list[int] = []
    if resume is not None:
        it = resume.iteration - 1
        q, com_des, changes, best, unreached, messages, clamped, reach_limited, reach_mask = _copied(resume.state)
    for it in range(it + 1, max(1, opt.max_iterations) + 1):
        step_sum = np.zeros(T)
        step_max = 0.0
        try:
            for s in range(max(1, opt.newton_steps)):
                t0 = time.perf_counter()
                kin.evaluate(q)
                t1 = time.perf_counter()
                timings["kinematics"] += t1 - t0
                if s == 0:
                    zdd = second_difference(kin.com[:, 2], rate)
                    floor = -opt.zdd_min_fraction_g * opt.gravity
                    n_clip = int(np.sum(zdd < floor))
                    if n_clip:
                        zdd = np.maximum(zdd, floor)
                        if it == 1:
                            messages.append(f"CoM z'' below {floor:.1f} m/s^2 in {n_clip} frames (jerky kinematic "
                                            "motion): clipped there for the pendulum")
                    sol = solve_com(p_in, kin.com[:, 2], rate, com_z_ddot=zdd, padding_s=opt.padding_s, g=opt.gravity,
                                    start_xy=pins[0], end_xy=pins[1])
                    com_des = sol.com
                    unreached.append(int(np.sum(row_norm(kin.com[:, :2] - com_des[:, :2]) > UNREACHED_M)))
                    if give_up is not None and it == give_up[0] and min(unreached[1:]) > give_up[1]:
                        return None
                t2 = time.perf_counter()
                timings["com_solver"] += t2 - t1
                ride_pos = _leg_solve_targets(kin, q, setup, motion.support, opt)
                d, clamped, reach_mask = _resolution_step(kin, q, com_des, ride_pos, target_R, base_xy_to_local, leg_q,
                                                          leg_c, all_leg_q, lo, hi, opt, riding)
                nd = row_norm(d)
                reach_limited = int(reach_mask.sum())
                step_sum += nd
                step_max = max(step_max, float(np.percentile(nd, 95)))
                timings["resolution"] += time.perf_counter() - t2
        except InputError as exc:  # e.g. a CoM height trajectory the pendulum cannot follow
            status = "diverged"
            q = best[1]
            messages.append(f"iteration {it}: {exc}; returned the iteration with change {best[0]:.3g} m/frame")
            break
        change = float(np.mean(step_sum))
        changes.append(change)
        if not np.isfinite(change):
            status = "diverged"
            q = best[1]
            messages.append(f"non-finite pelvis update in iteration {it}; returned the iteration with change {best[0]:.3g} m/frame")
            break
        if change <= best[0]:
            best = (change, q.copy())
        if shared is not None and fb_active and step_max < max(opt.feedback_start_m, shared.feedback_start_m):
            if shared.on_part is not None:
                shared.on_part()
            shared = None  # one of the two passes feeds back at the end of this iteration: they part here
        fb_change = 0.0
        if fb_active:
            fb_change = np.inf
            # only once the kinematic resolution has settled: feeding back the ZMP of a half-resolved
            # (per-frame step-capped, non-smooth) motion amplifies its accelerations
            if step_max < opt.feedback_start_m:
                t0 = time.perf_counter()
                c_, dl, dk = kin.centroidal(q, rate, feet=opt.feedback_accept == "inside")
                p_mb = zmp_from_wrench(c_, dl, dk, kin.mass, opt.gravity, opt.ground_z)
                timings["multibody_zmp"] += time.perf_counter() - t0
                # frames where the pendulum CoM is met (not limited by reach): there the remaining
                # error is the pendulum-model error the feedback is meant to remove
                com_ok = row_norm(c_[:, :2] - com_des[:, :2]) < 2e-3
                ok = np.isfinite(p_mb).all(axis=1) & (np.asarray(motion.support) != FLIGHT) & com_ok & ~reach_mask
                e = p_des - p_mb
                ne = np.linalg.norm(e, axis=1, keepdims=True)
                e = e * np.minimum(1.0, opt.feedback_max_m / np.maximum(ne, 1e-300))
                rms = float(np.sqrt(np.mean(np.sum(e[ok] ** 2, axis=1)))) if ok.any() else 0.0
                if opt.feedback_accept == "inside":
                    # judged where the resolution has settled, by what the mapping is for: the
                    # multibody ZMP frames outside the support
                    n_out = _frames_outside(kin, p_mb, motion.support, robot)
                    if fb_kept is not None and n_out > fb_kept[0]:
                        q[:], p_in, com_des = fb_kept[1], fb_kept[2], fb_kept[3]
                        fb_active = False
                        fb_change = 0.0
                        messages.append(f"ZMP feedback stopped at iteration {it}: {n_out} frames outside the support, "
                                        f"{fb_kept[0]} before its last correction (kept)")
                        continue
                    fb_kept = (n_out, q.copy(), p_in.copy(), com_des.copy())
                    rms = 0.0
                if rms > fb_rms_prev:  # the correction made it worse: undo the last one and stop
                    p_in = p_in_prev
                    fb_active = False
                    fb_change = 0.0
                    messages.append(f"ZMP feedback stopped at iteration {it}: multibody RMS rose to {rms * 1e3:.2f} mm "
                                    f"from {fb_rms_prev * 1e3:.2f} mm")
                    continue
                fb_rms_prev = rms
                p_in_prev = p_in.copy()
                delta = np.zeros_like(p_in)
                delta[ok] = opt.feedback_gain * e[ok]
                p_in = p_in + delta
                fb_change = float(np.mean(np.linalg.norm(delta, axis=1)))
        if change < opt.epsilon_m and fb_change < opt.feedback_tol_m:
            status = "converged"
            break
        if it >= 4 and change > 10 * changes[0]:
            status = "diverged"
            q = best[1]
            messages.append(f"pelvis change grew to {change:.3g} m/frame; returned the iteration with {best[0]:.3g}")
            break
        if shared is not None and it < max(1, opt.max_iterations):
            shared.setup, shared.iteration = setup, it + 1
            shared.state = _copied((q, com_des, changes, best, unreached, messages, clamped, reach_limited, reach_mask))

    if fb_active and fb_kept is not None and status != "diverged":
        # the last correction was not judged in the loop (the resolution did not settle again)
        c_, dl, dk = kin.centroidal(q, rate, feet=True)
        n_out = _frames_outside(kin, zmp_from_wrench(c_, dl, dk, kin.mass, opt.gravity, opt.ground_z), motion.support, robot)
        if n_out > fb_kept[0]:
            q[:], p_in, com_des = fb_kept[1], fb_kept[2], fb_kept[3]
            kin.evaluate(q)
            messages.append(f"ZMP feedback: {n_out} frames outside the support after the last correction, "
                            f"{fb_kept[0]} before it: undone")
    if status == "converged" and reach_limited:
        status = "converged_reach_limited"
        messages.append(f"the legs cannot reach the pendulum CoM in {reach_limited} frames with the pelvis height of the "
                        "kinematic mapping: the ZMP is not realised there (lower the pelvis or change the ZMP)")

    # ---- where the legs could not follow (reach, joint limits) the per-frame resolution leaves
    # kinks in the pelvis path; smooth the pelvis correction around those frames and re-fit the legs
    smoothed = 0
    if opt.smooth_constrained_s > 0 and com_des is not None and status != "diverged":
        t0 = time.perf_counter()
        # CoM of the last evaluation (before the last, sub-millimetre step): unreached frames stand out
        bad = np.linalg.norm(kin.com[:, :2] - com_des[:, :2], axis=1) > 2e-3
        if opt.smooth_accel_above:
            # single-frame kinks of the per-frame resolution (step caps, active-set switches): the
            # pelvis xy acceleration of the output far above that of the input
            acc = np.zeros(T)
            acc_in = np.zeros(T)
            acc[1:-1] = np.linalg.norm(np.diff(q[:, 0:2], 2, axis=0), axis=1) * rate * rate
            acc_in[1:-1] = np.linalg.norm(np.diff(pelvis_in, 2, axis=0), axis=1) * rate * rate
            bad |= acc > np.maximum(opt.smooth_accel_above, 2.0 * acc_in)
        if bad.any() and not bad.all():
            from scipy.ndimage import gaussian_filter1d

            sigma = opt.smooth_constrained_s * rate
            w = np.clip(gaussian_filter1d(bad.astype(float), sigma, mode="nearest") * 3.0, 0.0, 1.0)
            delta = q[:, 0:2] - pelvis_in
            delta_s = gaussian_filter1d(delta, sigma, axis=0, mode="nearest")
            q[:, 0:2] = pelvis_in + (1 - w[:, None]) * delta + w[:, None] * delta_s
            smoothed = int(np.sum(w > 1e-3))
            for _ in range(3):
                kin.evaluate(q)
                _legs_only_step(kin, q, _leg_solve_targets(kin, q, setup, motion.support, opt), target_R, leg_q, leg_c,
                                lo, hi, opt, riding)
        timings["resolution"] += time.perf_counter() - t0

    # ---- not in the paper: the per-frame resolution (step caps, reach limits, joint limits) leaves
    # kinks in the pelvis path, and the swing legs re-solved on unreachable swing soles jump between
    # nearest-reachable poses; both become metres of multibody-ZMP spikes. Low-pass the whole pelvis
    # correction, re-fit the legs, then low-pass the swing legs' angles (stance angles untouched).
    if (opt.smooth_pelvis_hz or opt.smooth_swing_hz) and status != "diverged" and T >= 16:
        t0 = time.perf_counter()
        from .lower_body import _lowpass, smooth_swing_joints

        if opt.smooth_pelvis_hz:
            q[:, 0:2] = pelvis_in + _lowpass(q[:, 0:2] - pelvis_in, rate, opt.smooth_pelvis_hz)
            for _ in range(3):
                kin.evaluate(q)
                _legs_only_step(kin, q, _leg_solve_targets(kin, q, setup, motion.support, opt), target_R, leg_q, leg_c,
                                lo, hi, opt, riding)
        if opt.smooth_swing_hz:
            sup_codes = np.asarray(motion.support)
            for k, bit in enumerate((1, 2)):
                stance_k = (sup_codes & bit) > 0
                q[:, leg_q[k]] = smooth_swing_joints(q[:, leg_q[k]], stance_k, rate, opt.smooth_swing_hz,
                                                     opt.smooth_swing_ramp_s, lo[6 * k:6 * k + 6], hi[6 * k:6 * k + 6])
        kin.evaluate(q)
        timings["resolution"] += time.perf_counter() - t0

    # ---- output and metrics
    t0 = time.perf_counter()
    com_out, dl, dk = kin.centroidal(q, rate, feet=True)
    p_mb = zmp_from_wrench(com_out, dl, dk, kin.mass, opt.gravity, opt.ground_z)
    timings["multibody_zmp"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    if riding is not None:
        # the swing soles went with the pelvis by design: measured against where they went (the
        # setup's targets stay as they are: a later pass may share them)
        target_pos, target_R = target_pos.copy(), target_R.copy()
        for k in range(2):
            moved = riding[k] > 0
            target_pos[k][moved] = kin.foot_pos[k][moved]
            target_R[k][moved] = kin.foot_R[k][moved]
    ferr = _foot_errors(kin, target_pos, target_R)
    q_joints = np.asarray(motion.q_joints, float).copy()
    q_joints[:, :] = q[:, 7 + cols]
    zmp_planned = ZmpTrajectory(p_mb, rate, "multibody", opt.ground_z)
    sole_pos = [kin.foot_pos[k].copy() for k in range(2)]  # the output's actual soles
    sole_quat = [Rotation.from_matrix(kin.foot_R[k]).as_quat() for k in range(2)]
    feet = {}
    if opt.foot_targets == "fk":
        feet = {"left_foot_position": sole_pos[0], "left_foot_quat": sole_quat[0],
                "right_foot_position": sole_pos[1], "right_foot_quat": sole_quat[1]}
    out = replace(motion, q_joints=q_joints, pelvis_position=q[:, 0:3].copy(), com=com_out, com_desired=com_des,
                  zmp_planned=zmp_planned,
                  zmp_desired=ZmpTrajectory(p_des.copy(), rate, zd.method or opt.zmp_method, zd.ground_z), **feet)
    margin, margin_des = signed_margins([p_mb, p_des], sole_pos[0], sole_quat[0], sole_pos[1], sole_quat[1],
                                        motion.support, robot.foot_length, robot.foot_width)
    supported = np.asarray(motion.support) != FLIGHT
    e = np.linalg.norm(p_mb - p_des, axis=1)
    ok = supported & np.isfinite(e)
    rms = float(np.sqrt(np.mean(e[ok] ** 2))) if ok.any() else float("nan")
    p_pend = pendulum_zmp(com_out[:, :2], com_out[:, 2], rate, g=opt.gravity)
    ep = np.linalg.norm(p_pend - p_des, axis=1)[1:-1]
    okp = ok[1:-1] & np.isfinite(ep)
    pend_rms = float(np.sqrt(np.mean(ep[okp] ** 2))) if okp.any() else float("nan")
    if motion.actor_pelvis_scaled is not None:
        dp = np.linalg.norm(q[:, :2] - np.asarray(motion.actor_pelvis_scaled, float)[:, :2], axis=1)
        pel_rms = float(np.sqrt(np.mean(dp**2)))
    else:
        pel_rms = float("nan")
    finite_margin = margin[np.isfinite(margin)]
    res = DynamicResult(
        motion=out, iterations=it, pelvis_change_m=changes, converged=status.startswith("converged"), status=status,
        zmp_min_margin_m=float(finite_margin.min()) if finite_margin.size else float("nan"),
        zmp_in_support_fraction=fraction_inside(margin), zmp_rms_error_m=rms,
        pelvis_rms_to_scaled_actor_m=pel_rms, timings_s=timings, com_unreached_per_iteration=unreached, zmp_desired=zd,
        com_error_max_m=(float(np.max(np.linalg.norm(com_out[:, :2] - com_des[:, :2], axis=1)))
                         if com_des is not None else float("nan")),
        foot_error_max_m=float(np.max(np.linalg.norm(ferr[:, :, :3], axis=2))),
        foot_rot_error_max_rad=float(np.max(np.linalg.norm(ferr[:, :, 3:], axis=2))),
        foot_error_frames=int(np.sum((np.linalg.norm(ferr[:, :, :3], axis=2) > 5e-3).any(axis=0)
                                     | (np.linalg.norm(ferr[:, :, 3:], axis=2) > 0.05).any(axis=0))),
        joints_clamped=clamped, reach_limited_frames=reach_limited, smoothed_frames=smoothed, input_foot_error_max_m=input_foot_error,
        com_unreached_frames=(int(np.sum(np.linalg.norm(com_out[:, :2] - com_des[:, :2], axis=1) > UNREACHED_M))
                              if com_des is not None else T),
        pendulum_zmp_rms_error_m=pend_rms, input_zmp_rms_error_m=input_rms,
        zmp_median_error_m=float(np.median(e[ok])) if ok.any() else float("nan"),
        zmp_undefined_frames=int(np.sum(supported & ~np.isfinite(e))),
        desired_zmp_min_margin_m=float(np.nanmin(margin_des)) if np.isfinite(margin_des).any() else float("nan"),
        messages=messages)
    if T > 1:
        ratio = robot.velocity_ratios(q_joints, rate, out.joint_names)
        res.velocity_limit_violations = int(np.count_nonzero(ratio > 1.0 + VELOCITY_TOL))
        res.max_velocity_ratio = float(ratio.max())
    timings["metrics"] += time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    return res


# --------------------------------------------------------------------------------------------
# A synthetic clip (tests, benches, demos)
# --------------------------------------------------------------------------------------------

def sway_motion(robot, duration_s: float = 10.0, rate_hz: float = 100.0, amplitude: float = 0.6,
                frequency_hz: float = 0.4, ramp_s: float = 1.0) -> RobotMotion:
    """Double support on the initial pose's feet, the upper body and pelvis still (kinematic
    input), the desired ZMP swaying along the line between the sole centres: offset from the
    midpoint = ``amplitude`` x half the foot distance x sin(2 pi f t), ramped in and out."""
    from .synthetic_clips import fixed_feet_motion, ramped_sine

    T = round(duration_s * rate_hz)
    q0 = robot.q_initial()
    pl, pr = robot.sole_pose(q0, "left")[0], robot.sole_pose(q0, "right")[0]
    s = ramped_sine(np.arange(T) / rate_hz, amplitude, frequency_hz, ramp_s)
    mid = 0.5 * (pl[:2] + pr[:2])
    zmp = mid + s[:, None] * 0.5 * (pl[:2] - pr[:2])
    pelvis = np.tile(q0[:3], (T, 1))
    actor = pelvis.copy()
    actor[:, :2] += zmp - mid  # a plausible "scaled actor": pelvis over the ZMP
    return fixed_feet_motion(robot, rate_hz, np.tile(q0[7:], (T, 1)), pelvis, zmp, "projection", "synthetic-sway",
                             actor_pelvis_scaled=actor)
