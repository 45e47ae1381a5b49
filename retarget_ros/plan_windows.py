"""Where a planned motion's multibody ZMP leaves the support polygon, and what the motion does there.

The dynamic mapping's figures (share of frames inside, minimum margin) say how much of a plan is
infeasible, not where or why. On the real clips the frames outside come in short windows, and
each has a cause a user can act on (measured on the CMU dances and FunctionalWalk):

* a leg or arm joint whose acceleration spikes (a one-frame velocity step): a landing while the
  pelvis keeps turning, a knee reversing at a lift-off; the limbs' angular momentum rate puts the
  multibody ZMP metres away for a frame;
* a leg joint at its position limit, so the legs cannot carry the pelvis where the CoM must go;
* a swing sole below the floor (the leg cannot reach the sole's pose; the simulated robot then
  lands early and rolls onto it);
* the CoM away from its pendulum target (the legs cannot reach it);
* the actor not standing on its feet alone (support_phases.actor_off_feet, the kinematic report's
  ``actor_off_feet_windows``): the CMU salsa's floor move at 5.92-7.86 s, the actor's CoM up to
  0.55 m outside its stance feet. No robot on its feet can follow the actor there.

A window without any of these is the pendulum model's error the ZMP feedback did not remove."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .footprint import FEET, FOOT_BIT
from .robot_model import VELOCITY_TOL
from .support_phases import runs
from .support_polygon import fraction_inside, lowest_corner_z, motion_margin

ACCEL_SPIKE_RAD_S2 = 200.0  # the CMU modern dance's smooth parts (G1, 100 Hz): mostly below 80 rad/s^2
AT_LIMIT_RAD = 0.01
SOLE_BELOW_FLOOR_M = 0.003
COM_UNREACHED_M = 0.005  # as the dynamic mapping counts unreached frames
CONTACT_CHANGE_FRAMES = 2  # a spike this close to a support change happens at a landing / lift-off


@dataclass
class OutsideWindow:
    start_s: float
    end_s: float
    frames: int
    min_margin_m: float  # most negative signed margin of the planned ZMP in the window
    max_error_m: float  # largest |planned - desired ZMP|
    causes: list[str] = field(default_factory=list)

    def describe(self) -> str:
        why = "; ".join(self.causes) if self.causes else "pendulum-model error (no joint, sole or CoM cause found)"
        return (f"{self.start_s:.2f}-{self.end_s:.2f} s ({self.frames} frames, {-1e3 * self.min_margin_m:.0f} mm "
                f"outside, ZMP {1e3 * self.max_error_m:.0f} mm from desired): {why}")

    def as_dict(self) -> dict:
        return asdict(self)


def actor_on_feet(frame_count: int, rate_hz: float, actor_off_feet: list | None) -> np.ndarray:
    """(T,) bool: the frames outside the kinematic report's ``actor_off_feet_windows`` ([start s,
    end s, distance m] each; None or empty: every frame)."""
    on = np.ones(frame_count, bool)
    for start, end, _ in actor_off_feet or ():
        on[int(round(start * rate_hz)):int(round(end * rate_hz)) + 1] = False
    return on


def inside_where_actor_on_feet(motion, robot, actor_off_feet: list | None) -> float:
    """The planned multibody ZMP's share inside the support over the frames where the actor stands
    on its feet (actor_on_feet): what the plan achieves where the actor can be followed."""
    margin = motion_margin(motion, robot, np.asarray(motion.zmp_planned.xy, float))
    return fraction_inside(margin[actor_on_feet(motion.frame_count, motion.rate_hz, actor_off_feet)])


def plan_figures(motion, robot, actor_off_feet: list | None) -> dict:
    """The figures of a planned motion that need its frames, under their metrics.json names (the
    one definition for ``convert`` and the graph's report): the planned share inside where the
    actor is on its feet, and the joint velocity-limit violations (frame x joint) and the largest
    speed / v_max of the plan."""
    ratio = robot.velocity_ratios(motion.q_joints, motion.rate_hz, motion.joint_names)
    return {"planned_zmp_in_support_fraction_actor_on_feet": inside_where_actor_on_feet(motion, robot, actor_off_feet),
            "planned_joint_velocity_violations": int(np.count_nonzero(ratio > 1.0 + VELOCITY_TOL)),
            "planned_max_velocity_ratio": float(ratio.max()) if ratio.size else 0.0}


def outside_windows(motion, robot, sole_poses=None, pad_frames: int = 2,
                    actor_off_feet: list | None = None) -> list[OutsideWindow]:
    """The windows of consecutive supported frames whose planned multibody ZMP (``motion.zmp_planned``)
    lies outside the support polygon, in time order, each with the causes found within
    ``pad_frames`` of it (the CoM cause where the motion carries its pendulum target,
    ``motion.com_desired``; the actor cause with the kinematic report's ``actor_off_feet``
    windows); ``sole_poses``: robot.sole_poses(motion.q_full_all()) if computed already."""
    if motion.zmp_planned is None:
        raise ValueError("the motion has no planned ZMP (not a dynamic-mapping output)")
    p_plan = np.asarray(motion.zmp_planned.xy, float)
    margin = motion_margin(motion, robot, p_plan)
    outside = np.isfinite(margin) & (margin < 0.0)
    if not outside.any():
        return []
    T = motion.frame_count
    rate = float(motion.rate_hz)
    error = np.linalg.norm(p_plan - np.asarray(motion.zmp_desired.xy, float), axis=1)
    q = np.asarray(motion.q_joints, float)
    accel = np.zeros_like(q)
    if T >= 3:
        accel[1:-1] = np.abs(np.diff(q, 2, axis=0)) * rate * rate
    names = list(motion.joint_names)
    cols = [robot.joint_index[n] for n in names]
    lo, hi = robot.q_lower[cols], robot.q_upper[cols]
    leg = np.zeros(len(names), bool)
    for side in FEET:
        for n in robot.leg_joint_names[side]:
            if n in names:
                leg[names.index(n)] = True
    support = np.asarray(motion.support)
    contact_change = np.zeros(T, bool)
    contact_change[1:] = support[1:] != support[:-1]
    pos, rot = robot.sole_poses(motion.q_full_all()) if sole_poses is None else sole_poses
    depth = {f: -lowest_corner_z(pos[:, k], rot[:, k], robot.foot_length, robot.foot_width) for k, f in enumerate(FEET)}
    swing = {f: (support & FOOT_BIT[f]) == 0 for f in FEET}
    com_desired = motion.com_desired
    com_miss = (np.linalg.norm(np.asarray(motion.com, float)[:, :2] - np.asarray(com_desired, float)[:, :2], axis=1)
                if com_desired is not None and motion.com is not None else None)
    windows = []
    for a, b in runs(outside):
        lo_f, hi_f = max(0, a - pad_frames), min(T, b + pad_frames + 1)
        causes = []
        seg = accel[lo_f:hi_f]
        j_frame, j = np.unravel_index(int(np.argmax(seg)), seg.shape)
        if seg[j_frame, j] > ACCEL_SPIKE_RAD_S2:
            t = lo_f + j_frame
            near = contact_change[max(0, t - CONTACT_CHANGE_FRAMES):t + CONTACT_CHANGE_FRAMES + 1].any()
            causes.append(f"{names[j]} acceleration {seg[j_frame, j]:.0f} rad/s^2 at {t / rate:.2f} s"
                          + (" (a landing or lift-off)" if near else ""))
        qs = q[lo_f:hi_f]
        at_limit = leg & (np.any(qs <= lo + AT_LIMIT_RAD, axis=0) | np.any(qs >= hi - AT_LIMIT_RAD, axis=0))
        if at_limit.any():
            causes.append("at a position limit: " + ", ".join(names[i] for i in np.flatnonzero(at_limit)))
        for f in FEET:
            sunk = np.where(swing[f][lo_f:hi_f], depth[f][lo_f:hi_f], 0.0)
            if sunk.max() > SOLE_BELOW_FLOOR_M:
                causes.append(f"{f} swing sole {1e3 * sunk.max():.0f} mm below the floor")
        if com_miss is not None and com_miss[lo_f:hi_f].max() > COM_UNREACHED_M:
            causes.append(f"CoM {1e3 * com_miss[lo_f:hi_f].max():.0f} mm from its pendulum target")
        t_a, t_b = lo_f / rate, (hi_f - 1) / rate
        for start, end, distance in actor_off_feet or ():
            if start <= t_b and end >= t_a:
                causes.append(f"the actor is not on its feet alone ({start:.2f}-{end:.2f} s, its CoM up to "
                              f"{1e3 * distance:.0f} mm outside its stance feet)")
        windows.append(OutsideWindow(float(a / rate), float(b / rate), int(b - a + 1), float(margin[a:b + 1].min()),
                                     float(np.nanmax(error[a:b + 1])), causes))
    return windows


def worst_windows(windows: list[OutsideWindow], count: int = 5) -> list[OutsideWindow]:
    """The ``count`` windows with the most frames outside (then the deepest), in time order."""
    chosen = sorted(windows, key=lambda w: (-w.frames, w.min_margin_m))[:count]
    return sorted(chosen, key=lambda w: w.start_s)


__all__ = ["OutsideWindow", "actor_on_feet", "inside_where_actor_on_feet", "outside_windows", "plan_figures",
           "worst_windows"]
