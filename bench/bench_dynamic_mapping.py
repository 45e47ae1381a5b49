"""Dynamic-mapping time for a 10 s clip at 100 Hz (frames/s), per stage.

Run: .venv/bin/python bench/bench_dynamic_mapping.py [--robot g1 talos] [--repeat 3] [--real]
Clip: the synthetic double-support sway (dynamic_mapping.sway_motion). Modes: the paper's loop
(zmp_feedback off) and with the multibody-ZMP feedback, each with the legs' batched kinematics
(the default) and with pinocchio frame by frame (batched_kinematics=False, the reference) side by
side, best of --repeat interleaved runs. ``--real``: also the CMU salsa (2242
frames, 120 Hz) through the kinematic mapping (human ZMP from human_model) and the dynamic
mapping: time of each and the combined frames/s (target 1000 frames/s).
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from retarget_ros.config import real_data_dir
from retarget_ros.dynamic_mapping import DynamicOptions, map_dynamic, sway_motion
from retarget_ros.robot_model import RobotModel

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", nargs="+", default=["g1", "talos"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--real", action="store_true")
    args = ap.parse_args()
    for name in args.robot:
        robot = RobotModel.load(name)
        motion = sway_motion(robot, args.duration, args.rate)
        T = motion.frame_count
        for fb in (False, True):
            best = {b: (float("inf"), None) for b in (True, False)}
            for _ in range(args.repeat):
                for batched in best:
                    t0 = time.perf_counter()
                    r = map_dynamic(motion, robot, DynamicOptions(zmp_feedback=fb, batched_kinematics=batched))
                    dt = time.perf_counter() - t0
                    if dt < best[batched][0]:
                        best[batched] = (dt, r)
            (dt_b, res), (dt_p, _) = best[True], best[False]
            stages = ", ".join(f"{k} {v * 1e3:.0f}" for k, v in res.timings_s.items() if k != "total")
            print(f"{name:6s} feedback={'on ' if fb else 'off'} {T} frames: {dt_b:.3f} s = {T / dt_b:7.0f} frames/s "
                  f"(pinocchio frame by frame: {dt_p:.3f} s = {T / dt_p:.0f} frames/s), {res.iterations} iterations "
                  f"({res.status}); stages [ms]: {stages}")
            tag = f"dynamic_mapping_{name}_feedback_{'on' if fb else 'off'}"
            report(f"{tag}_fps", T / dt_b, "frames/s", f"{T} frames sway, {res.iterations} iterations")
            report(f"{tag}_per_frame_pinocchio_fps", T / dt_p, "frames/s", f"{T} frames sway, batched_kinematics=False")
            print(f"        ZMP RMS {res.zmp_rms_error_m * 1e3:.2f} mm, min margin {res.zmp_min_margin_m * 1e3:.1f} mm, "
                  f"inside {res.zmp_in_support_fraction:.1%}, pelvis change/iter [mm] "
                  f"{[round(c * 1e3, 4) for c in res.pelvis_change_m]}")

    if args.real:
        from retarget_ros.human_model import human_zmp
        from retarget_ros.human_skeleton import HumanLandmarks
        from retarget_ros.importers import load_motion
        from retarget_ros.kinematic_mapping import KinematicOptions, map_kinematic

        lm = HumanLandmarks.from_motion(load_motion(real_data_dir() / "dance" / "cmu_60_01_salsa.bvh"))
        t0 = time.perf_counter()
        zmp = human_zmp(lm)
        t_h = time.perf_counter() - t0
        for name in args.robot:
            robot = RobotModel.load(name)
            t0 = time.perf_counter()
            kin = map_kinematic(lm, robot, zmp, KinematicOptions(clip="salsa"))
            t_k = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = map_dynamic(kin.motion, robot, DynamicOptions())
            t_d = time.perf_counter() - t0
            T = kin.motion.frame_count
            print(f"salsa {name}: {T} frames; human ZMP {t_h:.2f} s, kinematic {t_k:.2f} s ({T / t_k:.0f} frames/s), "
                  f"dynamic {t_d:.2f} s ({T / t_d:.0f} frames/s, {res.iterations} it, {res.status}); "
                  f"kinematic + dynamic {T / (t_k + t_d):.0f} frames/s")


if __name__ == "__main__":
    main()
