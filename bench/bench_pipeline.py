"""Offline conversion speed per stage and in total (no ROS graph): a 120 Hz and a 30 Hz clip.

Run: .venv/bin/python bench/bench_pipeline.py [--robot g1] [--quick] [--repeat 2]
The 30 Hz clip is the same dance kept every 4th frame. Frames are mocap frames (the robot
motion is kept at the clip's rate). Target (issue 5/6): kinematic + dynamic >= 1000 frames/s.
A conversion of the first second runs before the timing (imports of scipy.signal, pinocchio, ...
and first calls), so the figures are the steady-state conversion speed; best of --repeat runs.
The conversion uses the second core where safe (retarget_ros/second_core.py: the upper body and
the right leg beside the left leg, the dynamic mapping's second pass beside the first pass's end
and the reach relief rounds); each clip's next line is the
same conversion on one core, with the second core's gain. Then the dynamic mapping of each
clip's kinematic motion side by side with its switches off: the reference (pinocchio frame by
frame, every reach relief trial run to the end, one core), the batched leg kinematics alone
(one core), one core, and the default (all on), with the largest joint difference of each
output to the reference's. Then the leg IK of each clip's final targets, sequential
(every frame warm-started from the one before) against batched
(bench_kinematic_mapping.leg_ik_side_by_side). Last, what a fork of the second core costs.

A/B of two checkouts: ``--against DIR [--rounds 3]`` times the stages only, alternately in
subprocesses with this checkout's and DIR's retarget_ros (a shared, busy machine slows both
alike), and prints each one's best per stage over all its runs (bench/same_results.py checks
that the two give the same results).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import ROOT, report, use_package_from  # noqa: E402


def dynamic_side_by_side(robot, motion, repeat: int, kinematic_s: float, tag: str) -> None:
    """Time map_dynamic on ``motion`` with the speed switches of DynamicOptions off and on."""
    from retarget_ros.dynamic_mapping import DynamicOptions, map_dynamic

    variants = {"reference": DynamicOptions(batched_kinematics=False, reach_relief_check_iterations=0, second_core=False),
                "batched": DynamicOptions(reach_relief_check_iterations=0, second_core=False),
                "one_core": DynamicOptions(second_core=False),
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


def fork_cost(rounds: int = 20) -> None:
    """What the second core's fork costs this (converted, ~200 MB) process: the parent's os.fork()
    alone, and a whole beside() round trip of an empty job (fork, child start, pipe, reap)."""
    import os

    from retarget_ros.second_core import available, beside

    if not available():
        print("second core: not available here (second_core.available)")
        return
    parent, trip = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        pid = os.fork()
        if pid == 0:
            os._exit(0)
        parent.append(time.perf_counter() - t0)
        os.waitpid(pid, 0)
        t0 = time.perf_counter()
        beside(int).result()
        trip.append(time.perf_counter() - t0)
    print(f"second core: a fork costs the parent {1e3 * np.median(parent):.1f} ms (median of {rounds}), "
          f"a beside() round trip of an empty job {1e3 * np.median(trip):.1f} ms")
    report("second_core_fork_parent_ms", 1e3 * float(np.median(parent)), "ms", "os.fork() in the converted process")
    report("second_core_round_trip_ms", 1e3 * float(np.median(trip)), "ms", "beside(int).result()")


def against(args) -> int:
    """--against: the stage figures of both checkouts from alternating subprocess runs."""
    checkouts = {"this": None, "against": str(Path(args.against).resolve())}
    best: dict = {}
    for r in range(max(1, args.rounds)):
        for name, checkout in (list(checkouts.items()) if r % 2 == 0 else list(reversed(checkouts.items()))):
            cmd = [sys.executable, __file__, "--robot", args.robot, "--repeat", str(args.repeat), "--stages-json"]
            cmd += ["--quick"] if args.quick else []
            cmd += ["--package-from", checkout] if checkout else []
            out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
            for clip, (n, kin, dyn) in json.loads(out).items():
                old = best.setdefault((name, clip), (n, kin, dyn, kin + dyn))
                best[name, clip] = (n, min(old[1], kin), min(old[2], dyn), min(old[3], kin + dyn))
    print(f"best of {max(1, args.rounds)} x {1 if args.quick else args.repeat} runs each, {args.robot}; frames/s (seconds)")
    for (name, clip), (n, kin, dyn, both) in best.items():
        cells = " ".join(f"{stage} {n / t:5.0f} ({t:.3f} s)" for stage, t in (("kinematic", kin), ("dynamic", dyn),
                                                                               ("kin+dyn", both)))
        print(f"{name:8s} {clip:6s} {n:5d} frames: {cells}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--quick", action="store_true", help="first 3 s only, one run")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--against", help="another checkout: A/B of the stage figures (module doc)")
    ap.add_argument("--rounds", type=int, default=3, help="with --against: subprocess runs of each checkout")
    ap.add_argument("--stages-json", action="store_true", help=argparse.SUPPRESS)  # --against's runs
    ap.add_argument("--package-from", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.against:
        return against(args)
    use_package_from(args.package_from)
    from bench_kinematic_mapping import leg_ik_side_by_side  # after use_package_from: it imports retarget_ros
    from retarget_ros.dynamic_mapping import DynamicOptions
    from retarget_ros.kinematic_mapping import KinematicOptions
    from retarget_ros.pipeline import PipelineOptions, convert_clip
    from retarget_ros.robot_model import RobotModel
    from retarget_ros.ros.clip_source import load_mocap_motion

    base = load_mocap_motion(ROOT / "bags" / "cmu_05_02_modern_dance")
    options = PipelineOptions(rate_hz=None, compare_nakaoka=False, perform=False)
    one_core = None  # --stages-json times the default only (an --against checkout may predate second_core)
    if not args.stages_json:
        one_core = replace(options, kinematic=KinematicOptions(second_core=False), dynamic=DynamicOptions(second_core=False))
    convert_clip(base.slice(0, int(base.rate_hz)), args.robot, options)  # warm-up, not timed
    if args.quick:
        base = base.slice(0, int(3 * base.rate_hz))
    repeat = 1 if args.quick else max(1, args.repeat)
    clips = {"120hz": base, "30hz": base.every(4)}
    robot = RobotModel.load(args.robot)
    stages = {}
    if not args.stages_json:
        print(f"{'clip':6} {'frames':>6} " + " ".join(f"{s:>18}" for s in ("human_zmp", "kinematic", "dynamic", "kin+dyn", "total")))
    for name, motion in clips.items():
        best = {}
        for _ in range(repeat):  # interleaved: a shared machine slows both alike
            for variant, opt in (("default", options), ("one_core", one_core)):
                if opt is None:
                    continue
                t0 = time.perf_counter()
                res = convert_clip(motion, args.robot, opt)
                dt = time.perf_counter() - t0
                if variant not in best or dt < best[variant][0]:
                    best[variant] = (dt, res)
        total, res = best["default"]
        t = res.metrics["timings_s"]
        n = motion.frame_count
        if args.stages_json:
            stages[name] = (n, t["kinematic_mapping"], t["dynamic_mapping"])
            continue
        kd = t["kinematic_mapping"] + t["dynamic_mapping"]
        cells = [n / t["human_zmp"], n / t["kinematic_mapping"], n / t["dynamic_mapping"], n / kd, n / total]
        print(f"{name:6} {n:6d} " + " ".join(f"{c:12.0f} fr/s" for c in cells))
        for stage, fps in zip(("human_zmp", "kinematic", "dynamic", "kinematic_plus_dynamic", "total"), cells):
            report(f"pipeline_{name}_{stage}_fps", fps, "frames/s", f"{args.robot}, {n} frames of the modern dance")
        t1 = best["one_core"][1].metrics["timings_s"]
        kd1 = t1["kinematic_mapping"] + t1["dynamic_mapping"]
        print(f"{'':29s} one core: kinematic {n / t1['kinematic_mapping']:.0f}, dynamic {n / t1['dynamic_mapping']:.0f}, "
              f"kin+dyn {n / kd1:.0f} fr/s (the second core: kin+dyn x{kd1 / kd:.2f})")
        report(f"pipeline_{name}_kinematic_plus_dynamic_one_core_fps", n / kd1, "frames/s",
               f"{args.robot}, {n} frames of the modern dance, second_core off")
        dynamic_side_by_side(robot, res.kinematic.motion, repeat, t["kinematic_mapping"], f"{name}_{args.robot}")
        leg_ik_side_by_side(robot, res.kinematic.motion, res.kinematic.lower, f"pipeline_{name}_{args.robot}")
    if args.stages_json:
        print(json.dumps(stages))
    else:
        fork_cost()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
