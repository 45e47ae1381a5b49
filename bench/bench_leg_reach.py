"""Why the 30 Hz conversion is slower per frame: the legs' first IK pass, rate by rate.

    .venv/bin/python bench/bench_leg_reach.py [--robot g1] [--steps 1,2,4]

The bundled modern dance (bags/cmu_05_02_modern_dance, 120 Hz) is kept every STEP-th frame, as
bench_pipeline.py does (1, 2, 4: 120, 60, 30 Hz), and mapped kinematically. Per rate and foot it
prints the frames whose sole target is out of reach in the first leg IK pass (before the pelvis
fix; lower_body.leg_ik_trajectory's ``reachable``), how far (position error p50/p90), how many of
them have each leg joint at a position limit, and the frames still out of reach at the end of the
mapping. Out-of-reach frames are the expensive ones: each is solved warm-started from the frame
before, with a restart from the initial pose (README, offline speed). On this clip at 30 Hz the
support detection keeps the left foot down for 0-4.73 s while the actor travels, and the ankle
pitch saturates.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import ROOT, report  # noqa: E402


def first_pass_per_foot(motion, robot_name: str) -> tuple[dict, object]:
    """foot -> (q, position error, rotation error, reachable) of the first leg IK pass (copies:
    the pelvis fix writes into the arrays it was given), and the kinematic result."""
    import retarget_ros.lower_body as lb
    from retarget_ros.pipeline import PipelineOptions, convert_clip

    first: dict = {}
    solve = lb.leg_ik_trajectory

    def recording(robot, pelvis_pos, pelvis_R, foot_pos, foot_R, foot, *args, **kwargs):
        out = solve(robot, pelvis_pos, pelvis_R, foot_pos, foot_R, foot, *args, **kwargs)
        first.setdefault(foot, tuple(np.array(a) for a in out))
        return out

    lb.leg_ik_trajectory = recording
    try:
        res = convert_clip(motion, robot_name, PipelineOptions(rate_hz=None, compare_nakaoka=False, perform=False))
    finally:
        lb.leg_ik_trajectory = solve
    return first, res.kinematic


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--steps", default="1,2,4")
    args = ap.parse_args()
    os.environ["RETARGET_ROS_SECOND_CORE"] = "0"  # the recording must see the legs in this process
    from retarget_ros.robot_model import RobotModel
    from retarget_ros.ros.clip_source import load_mocap_motion

    robot = RobotModel.load(args.robot)
    base = load_mocap_motion(ROOT / "bags" / "cmu_05_02_modern_dance")
    for step in (int(s) for s in args.steps.split(",")):
        motion = base.every(step)
        rate = round(motion.rate_hz)
        first, kin = first_pass_per_foot(motion, args.robot)
        for foot in ("left", "right"):
            q, ep, _, reachable = first[foot]
            chain = robot.leg_chain(foot)
            out = ~reachable
            at_limit = (np.abs(q - chain.q_lower) < 1e-3) | (np.abs(q - chain.q_upper) < 1e-3)
            limits = ", ".join(f"{robot.joint_names[j]} {int(n)}" for j, n in zip(chain.idx, at_limit[out].sum(axis=0)) if n)
            p50, p90 = (np.percentile(ep[out] * 1e3, [50, 90]) if out.any() else (0.0, 0.0))
            after = int(np.count_nonzero(kin.lower.unreachable[foot]))
            print(f"{rate:4d} Hz {foot:5s}: {int(out.sum()):4d} of {len(out)} frames out of reach before the pelvis fix "
                  f"(position error p50 {p50:.1f}, p90 {p90:.1f} mm; at a limit there: {limits or 'none'}); "
                  f"{after} after the mapping")
            report(f"leg_reach_{args.robot}_{rate}hz_{foot}_first_pass_out_of_reach_fraction", float(out.mean()), "",
                   f"{len(out)} frames, modern dance every {step}th frame")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
