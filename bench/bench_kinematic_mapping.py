"""Offline kinematic mapping throughput (frames/s), per stage, per robot.

Run: .venv/bin/python bench/bench_kinematic_mapping.py [--quick] [--repeat 2]

Clips: a real dance at 120 Hz (CMU salsa, first 5 s; data dir from RETARGET_DATA_DIR else
../shared/data) and the same dance downsampled to 30 Hz (KinematicOptions(rate_hz=30)); plus a
synthetic 120 Hz walk (always available; fully reachable, so it shows the solver cost without
the extra work unreachable poses cause). Best of --repeat runs. Frames/s count output frames.
Every stage runs once on a short synthetic walk before the timing (imports of scipy.signal,
pinocchio, ... and first calls), so the figures are the steady-state conversion speed.

Leg IK side by side (per clip and robot, on the clip's final leg targets): the sequential path
(``leg_ik_trajectory(batched=False)``, every frame warm-started from the one before) against the
batched one (default), and the bare solvers on the same targets from the initial pose: a
``_chain_pose_ik`` loop against one ``chain_batch.solve_pose``.
Prints BENCH_RESULT lines for bench/run_all.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "test"))

from _bench import report

from retarget_ros.chain_batch import batch_chain, solve_pose
from retarget_ros.footprint import DOUBLE, FEET, LEFT, RIGHT
from retarget_ros.kinematic_mapping import KinematicOptions, map_kinematic
from retarget_ros.lower_body import (
    ROT_WEIGHT,
    LowerBodyOptions,
    _chain_pose_ik,
    _sole_targets,
    leg_ik_trajectory,
)
from retarget_ros.robot_model import RobotModel
from retarget_ros.zmp_trajectory import ZmpTrajectory


def warm_up(robots) -> None:
    """Every kinematic stage once on a short synthetic walk: the imports (scipy.signal alone takes
    ~0.7 s) and first calls are paid here, not in the timed runs."""
    import importlib

    from synthetic_human import walk

    for name in ("scipy.signal", "scipy.ndimage", "scipy.interpolate", "scipy.linalg"):
        importlib.import_module(name)

    lm, zmp, _ = walk(rate_hz=120.0, steps=2)
    for rn in robots:
        map_kinematic(lm, RobotModel.load(rn), ZmpTrajectory(zmp, 120.0), KinematicOptions())


def leg_ik_side_by_side(robot: RobotModel, motion, lower, tag: str) -> None:
    """Time the leg IK of a mapped clip's final targets (pelvis and feet of ``lower``, stance from
    ``motion.support``) sequentially and batched, and the bare solvers on the same targets."""
    stance = {"left": np.isin(motion.support, (LEFT, DOUBLE)), "right": np.isin(motion.support, (RIGHT, DOUBLE))}
    swing_w = LowerBodyOptions().swing_rot_weight
    t = {"sequential": 0.0, "batched": 0.0, "chain_pose_ik_loop": 0.0, "solve_pose": 0.0}
    for f in FEET:
        args = (robot, lower.pelvis_pos, lower.pelvis_R, lower.foot_pos[f], lower.foot_R[f], f)
        for mode, batched in (("sequential", False), ("batched", True)):
            t0 = time.perf_counter()
            leg_ik_trajectory(*args, restart_mask=stance[f], swing_rot_weight=swing_w, batched=batched)
            t[mode] += time.perf_counter() - t0
        chain = robot.leg_chain(f)
        home = robot.q_joints_initial()[chain.idx]
        p_t, R_t = _sole_targets(*args[1:5])
        lo, hi = chain.q_lower, chain.q_upper
        t0 = time.perf_counter()
        for k in range(len(p_t)):
            _chain_pose_ik(chain, "sole", p_t[k], R_t[k], home, lo, hi, 1e-4, 1e-3, 30, 1e-8)
        t["chain_pose_ik_loop"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        solve_pose(batch_chain(chain), "sole", p_t, R_t, np.tile(home, (len(p_t), 1)), lo, hi, 1e-4, 1e-3, 30, 1e-8,
                   ROT_WEIGHT)
        t["solve_pose"] += time.perf_counter() - t0
    n = len(lower.pelvis_pos)
    print(f"{'':29s} leg IK (both legs): sequential {n / t['sequential']:.0f} f/s, batched {n / t['batched']:.0f} f/s "
          f"(x{t['sequential'] / t['batched']:.2f}); solvers from the initial pose: _chain_pose_ik loop "
          f"{n / t['chain_pose_ik_loop']:.0f} f/s, solve_pose {n / t['solve_pose']:.0f} f/s "
          f"(x{t['chain_pose_ik_loop'] / t['solve_pose']:.2f})")
    for mode, dt in t.items():
        report(f"leg_ik_{mode}_{tag}_fps", n / dt, "frames/s", f"both legs, {n} frames, final targets of the mapping")


def data_dir() -> Path | None:
    import os

    for c in (os.environ.get("RETARGET_DATA_DIR"), HERE.parent.parent / "shared" / "data"):
        if c and Path(c).is_dir():
            return Path(c)
    return None


def clips(quick: bool):
    from synthetic_human import walk

    lm, zmp, _ = walk(rate_hz=120.0, steps=6)
    out = [("synthetic_walk_120Hz", lm, ZmpTrajectory(zmp, 120.0), None)]
    d = data_dir()
    if d is None or not (d / "dance" / "cmu_60_01_salsa.bvh").is_file():
        print("SKIP real dance: data folder not found (set RETARGET_DATA_DIR)")
        return out
    from retarget_ros.human_skeleton import HumanLandmarks
    from retarget_ros.importers import load_motion

    m = load_motion(d / "dance" / "cmu_60_01_salsa.bvh")
    lm = HumanLandmarks.from_motion(m)
    n = int((3.0 if quick else 5.0) * lm.rate_hz)  # the first 5 s (5.5-7.5 s is a deep squat no robot here reaches)
    lm = lm.slice(0, min(n, lm.frame_count))
    zmp = ZmpTrajectory(lm.positions["pelvis"][:, :2], lm.rate_hz, "pelvis-proxy")
    out.append(("salsa_120Hz", lm, zmp, None))
    out.append(("salsa_30Hz", lm, zmp, 30.0))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--robots", default="g1,talos")
    a = ap.parse_args()
    repeat = 1 if a.quick else a.repeat
    warm_up(a.robots.split(","))
    print(f"{'clip':22s} {'robot':6s} {'frames':>6s} {'total f/s':>9s}  per stage (ms/frame)")
    for name, lm, zmp, rate in clips(a.quick):
        for rn in a.robots.split(","):
            robot = RobotModel.load(rn)
            best = None
            for _ in range(repeat):
                t0 = time.perf_counter()
                res = map_kinematic(lm, robot, zmp, KinematicOptions(rate_hz=rate, clip=name))
                dt = time.perf_counter() - t0
                if best is None or dt < best[0]:
                    best = (dt, res)
            dt, res = best
            n = res.motion.frame_count
            stages = "  ".join(f"{k} {1000 * v / n:.3f}" for k, v in res.report.timing_s.items())
            print(f"{name:22s} {rn:6s} {n:6d} {n / dt:9.0f}  {stages}")
            print(f"{'':29s} unreachable {res.report.unreachable_frames}, slide {1000 * res.report.stance_slide_max_m:.2f} mm, "
                  f"vel viol {res.report.velocity_limit_violations}, hand err p95 {res.report.hand_error_p95_mm:.1f} mm")
            report(f"kinematic_mapping_{name}_{rn}_fps", n / dt, "frames/s",
                   "; ".join(f"{k}={1000 * v / n:.3f}ms/f" for k, v in res.report.timing_s.items()))
            leg_ik_side_by_side(robot, res.motion, res.lower, f"{name}_{rn}")
    print(f"numpy {np.__version__}")


if __name__ == "__main__":
    main()
