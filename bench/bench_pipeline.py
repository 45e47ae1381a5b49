"""Offline conversion speed per stage and in total (no ROS graph): a 120 Hz and a 30 Hz clip.

Run: .venv/bin/python bench/bench_pipeline.py [--robot g1] [--quick] [--repeat 2]
The 30 Hz clip is the same dance kept every 4th frame. Frames are mocap frames (the robot
motion is kept at the clip's rate). Target (issue 5/6): kinematic + dynamic >= 1000 frames/s.
A conversion of the first second runs before the timing (imports of scipy.signal, pinocchio, ...
and first calls), so the figures are the steady-state conversion speed; best of --repeat runs.
Then the dynamic mapping of each clip's kinematic motion side by side with its switches off:
the reference (pinocchio frame by frame, every reach relief trial run to the end), the batched
leg kinematics alone, and the default (both on), with the largest joint difference of the
default's output to the reference's. Then the leg IK of each clip's final targets, sequential
(every frame warm-started from the one before) against batched
(bench_kinematic_mapping.leg_ik_side_by_side).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import ROOT, report  # noqa: E402
from bench_kinematic_mapping import leg_ik_side_by_side


def dynamic_side_by_side(robot, motion, repeat: int, kinematic_s: float, tag: str) -> None:
    """Time map_dynamic on ``motion`` with the speed switches of DynamicOptions off and on."""
    from retarget_ros.dynamic_mapping import DynamicOptions, map_dynamic

    variants = {"reference": DynamicOptions(batched_kinematics=False, reach_relief_check_iterations=0),
                "batched": DynamicOptions(reach_relief_check_iterations=0),
                "default": DynamicOptions()}
    best = {k: (np.inf, None) for k in variants}
    for _ in range(repeat):  # interleaved: a shared machine slows them alike
        for name, opt in variants.items():
            t0 = time.perf_counter()
            res = map_dynamic(motion, robot, opt)
            dt = time.perf_counter() - t0
            if dt < best[name][0]:
                best[name] = (dt, res)
    n = motion.frame_count
    ref = best["reference"][1].motion
    cells = []
    for name, (dt, res) in best.items():
        dq = float(np.max(np.abs(res.motion.q_joints - ref.q_joints)))
        cells.append(f"{name} {dt:.3f} s = {n / dt:.0f} fr/s (kin+dyn {n / (kinematic_s + dt):.0f}, max |dq| {dq:.1e})")
        report(f"pipeline_{tag}_dynamic_{name}_fps", n / dt, "frames/s", f"{robot.name}, {n} frames, map_dynamic alone")
        report(f"pipeline_{tag}_kinematic_plus_dynamic_{name}_fps", n / (kinematic_s + dt), "frames/s",
               f"{robot.name}, {n} frames, with the kinematic stage of the timed conversion")
    print(f"{'':29s} dynamic side by side: " + "; ".join(cells))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--quick", action="store_true", help="first 3 s only, one run")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    from retarget_ros.pipeline import PipelineOptions, convert_clip
    from retarget_ros.robot_model import RobotModel
    from retarget_ros.ros.clip_source import load_mocap_motion

    base = load_mocap_motion(ROOT / "bags" / "cmu_05_02_modern_dance")
    options = PipelineOptions(rate_hz=None, compare_nakaoka=False, perform=False)
    convert_clip(base.slice(0, int(base.rate_hz)), args.robot, options)  # warm-up, not timed
    if args.quick:
        base = base.slice(0, int(3 * base.rate_hz))
    repeat = 1 if args.quick else max(1, args.repeat)
    clips = {"120hz": base, "30hz": base.every(4)}
    robot = RobotModel.load(args.robot)
    print(f"{'clip':6} {'frames':>6} " + " ".join(f"{s:>18}" for s in ("human_zmp", "kinematic", "dynamic", "kin+dyn", "total")))
    for name, motion in clips.items():
        runs = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = convert_clip(motion, args.robot, options)
            runs.append((time.perf_counter() - t0, res))
        total, res = min(runs, key=lambda r: r[0])
        t = res.metrics["timings_s"]
        n = motion.frame_count
        kd = t["kinematic_mapping"] + t["dynamic_mapping"]
        cells = [n / t["human_zmp"], n / t["kinematic_mapping"], n / t["dynamic_mapping"], n / kd, n / total]
        print(f"{name:6} {n:6d} " + " ".join(f"{c:12.0f} fr/s" for c in cells))
        for stage, fps in zip(("human_zmp", "kinematic", "dynamic", "kinematic_plus_dynamic", "total"), cells):
            report(f"pipeline_{name}_{stage}_fps", fps, "frames/s", f"{args.robot}, {n} frames of the modern dance")
        dynamic_side_by_side(robot, res.kinematic.motion, repeat, t["kinematic_mapping"], f"{name}_{args.robot}")
        leg_ik_side_by_side(robot, res.kinematic.motion, res.kinematic.lower, f"pipeline_{name}_{args.robot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
