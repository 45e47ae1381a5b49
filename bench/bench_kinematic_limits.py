"""The kinematic mapping against the robot's limits, per robot and real clip, one table.

    .venv/bin/python bench/bench_kinematic_limits.py [--robots g1,talos] [--clips modern,salsa,walk]
        [--heading-rate-fraction 0]     (lower_body.LowerBodyOptions.heading_rate_fraction; 0: off; default: the option's, 0.8)
        [--leg-velocity-fraction 0]     (lower_body.LowerBodyOptions.leg_velocity_fraction; 0: off; default: the option's, 1.0)
        [--pivot-rate-min 2.0]          (pivots.PivotOptions.rate_min; 0: pivots kept; default: the option's)
        [--support-motion-cutoff-hz 5]  (support_phases.SupportOptions.motion_cutoff_hz; default: the option's)

Per clip and robot (pipeline.convert_clip at its default 100 Hz, kinematic stage only): joint
velocity-limit violations (frame x joint entries over v_max, and the largest |qdot| / v_max),
position-limit violations, the largest stance-foot slide and height above its footprint, the
hand error mean / p95, and the frames where the target could not be followed (``not followed``:
leg IK off target, pelvis heading or swing-foot heading slowed to the hip yaw rate, leg joints
held to their velocity limits (``legs slowed``), or a joint over its velocity limit), with the
heading, swing-yaw and legs-slowed parts on their own, and the turns on a supporting foot taken out
of the actor motion (``pivots``: frames, and the robot's final heading against the actor's).
Prints BENCH_RESULT lines for bench/run_all.py.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report  # noqa: E402
from bench_real_clips import add_support_args, clip_runs, kinematic_options  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", default="g1,talos")
    ap.add_argument("--clips", default="modern,salsa,walk")
    add_support_args(ap)
    args = ap.parse_args()
    from retarget_ros.pipeline import PipelineOptions, convert_clip

    options = PipelineOptions(compare_nakaoka=False, perform=False, kinematic=kinematic_options(args))

    rows = []
    for robot, clip, source in clip_runs(args.robots, args.clips):
        r = convert_clip(source, robot, options).kinematic.report
        rows.append((clip, robot, r))
        note = f"{robot}, {clip}"
        report(f"kin_{clip}_{robot}_velocity_violations", r.velocity_limit_violations, "entries", note)
        report(f"kin_{clip}_{robot}_position_violations", r.position_limit_violations, "entries", note)
        report(f"kin_{clip}_{robot}_stance_slide", 1e3 * r.stance_slide_max_m, "mm", note)
        report(f"kin_{clip}_{robot}_stance_floor", 1e3 * r.stance_height_max_m, "mm", note)
        report(f"kin_{clip}_{robot}_not_followed", r.not_followed_frames, "frames", note)
    print()
    print("| clip | robot | vel viol (max x v_max) | pos viol | slide | floor | hand mean / p95 | not followed "
          "| pivots (turn) | heading slowed (max lag) | swing yaw slowed | legs slowed | unreachable |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for clip, robot, r in rows:
        print(f"| {clip} | {robot} | {r.velocity_limit_violations} ({r.max_velocity_ratio:.2f}) | "
              f"{r.position_limit_violations} | {1e3 * r.stance_slide_max_m:.1f} mm | {1e3 * r.stance_height_max_m:.1f} mm | "
              f"{r.hand_error_mean_mm:.0f} / {r.hand_error_p95_mm:.0f} mm | {r.not_followed_frames} / {r.frames} | "
              f"{r.pivot_frames} ({r.pivot_turn_removed_rad:.2f} rad) | {r.heading_limited_frames} ({r.heading_lag_max_rad:.2f} rad) | {r.swing_yaw_limited_frames} | "
              f"{r.velocity_limited_frames} | {r.unreachable_frames} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
