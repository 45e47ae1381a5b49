"""Offline conversion speed per stage and in total (no ROS graph): a 120 Hz and a 30 Hz clip.

Run: .venv/bin/python bench/bench_pipeline.py [--robot g1] [--quick] [--repeat 2]
The 30 Hz clip is the same dance kept every 4th frame. Frames are mocap frames (the robot
motion is kept at the clip's rate). Target (issue 5/6): kinematic + dynamic >= 1000 frames/s.
A conversion of the first second runs before the timing (imports of scipy.signal, pinocchio, ...
and first calls), so the figures are the steady-state conversion speed; best of --repeat runs.
Then the leg IK of each clip's final targets, sequential (every frame warm-started from the one
before) against batched (bench_kinematic_mapping.leg_ik_side_by_side).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import ROOT, report  # noqa: E402
from bench_kinematic_mapping import leg_ik_side_by_side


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
        leg_ik_side_by_side(RobotModel.load(args.robot), res.kinematic.motion, res.kinematic.lower,
                            f"pipeline_{name}_{args.robot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
