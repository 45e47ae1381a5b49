"""Does a change leave the offline mapping's results as they were? For speed work (issue 5).

Run: .venv/bin/python bench/same_results.py --against /path/to/other/checkout [--robots g1,talos]
     .venv/bin/python bench/same_results.py --dump OUT.npz   (this checkout's results only)

Converts the modern dance at 120 Hz and every 4th frame (30 Hz), as bench_pipeline.py times it,
with convert_clip (kinematic and dynamic mapping, no Nakaoka, no MuJoCo), once with this
checkout and once with the other (a subprocess with PYTHONPATH there), and compares per
robot: the kinematic and dynamic motions' joint angles (rad), pelvis, sole and CoM positions
and planned ZMP (m), and every figure of the metrics, the DynamicResult and the kinematic
report apart from timings (discrete values equal; floats reported by their largest
difference). Passes when angles and positions are within --tol (1e-6) and no discrete value
differs. Not a bench_*.py: run_all does not run it.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import BAGS, use_package_from  # noqa: E402

MOTION_ARRAYS = ("q_joints", "pelvis_position", "pelvis_quat", "left_foot_position", "right_foot_position", "com")


def dump(out: Path, robots: list[str]) -> None:
    """This checkout's results as OUT (npz of the motions' arrays) and OUT.json (the figures)."""
    from retarget_ros.pipeline import PipelineOptions, convert_clip
    from retarget_ros.ros.clip_source import load_mocap_motion

    base = load_mocap_motion(BAGS / "cmu_05_02_modern_dance")
    options = PipelineOptions(rate_hz=None, compare_nakaoka=False, perform=False)
    arrays, figures = {}, {}
    for robot in robots:
        for clip, motion in {"120hz": base, "30hz": base.every(4)}.items():
            res = convert_clip(motion, robot, options)
            key = f"{robot}_{clip}"
            for stage, m in (("kinematic", res.kinematic.motion), ("dynamic", res.dynamic.motion)):
                for name in MOTION_ARRAYS:
                    if getattr(m, name) is not None:
                        arrays[f"{key}/{stage}/{name}"] = np.asarray(getattr(m, name))
                if m.zmp_planned is not None:
                    arrays[f"{key}/{stage}/zmp_planned"] = np.asarray(m.zmp_planned.xy)
            scalar = (int, float, bool, str)
            figures[key] = {"metrics": res.metrics, "kinematic_report": res.kinematic.report.as_dict(),
                            "dynamic": {k: v for k, v in vars(res.dynamic).items()
                                        if isinstance(v, scalar) or (isinstance(v, list) and all(isinstance(x, scalar) for x in v))}}
    np.savez(out, **arrays)
    Path(f"{out}.json").write_text(json.dumps(figures, default=float, sort_keys=True))


def _figure_differences(a, b, path: str = "") -> tuple[float, list[str]]:
    """(largest float difference, discrete differences) of two figure trees, timings left out."""
    if isinstance(a, dict) and isinstance(b, dict):
        worst, other = 0.0, []
        for k in sorted(set(a) | set(b)):
            if "timing" not in k:
                w, o = _figure_differences(a.get(k), b.get(k), f"{path}/{k}")
                worst, other = max(worst, w), other + o
        return worst, other
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        worst, other = 0.0, []
        for i, (x, y) in enumerate(zip(a, b)):
            w, o = _figure_differences(x, y, f"{path}[{i}]")
            worst, other = max(worst, w), other + o
        return worst, other
    if isinstance(a, float) and isinstance(b, float):
        return (0.0 if a == b or (math.isnan(a) and math.isnan(b)) else abs(a - b)), []
    return 0.0, ([] if a == b else [f"{path}: {a!r} vs {b!r}"])


def compare(mine: Path, other: Path, tol: float) -> bool:
    A, B = np.load(mine), np.load(other)
    fa, fb = json.loads(Path(f"{mine}.json").read_text()), json.loads(Path(f"{other}.json").read_text())
    ok = set(A.files) == set(B.files)
    if not ok:
        print(f"different arrays: {sorted(set(A.files) ^ set(B.files))}")
    for key in sorted(fa):
        worst = {"rad": 0.0, "m": 0.0}
        for name in (n for n in A.files if n.startswith(key + "/") and n in B.files):
            same_nan = np.array_equal(np.isnan(A[name]), np.isnan(B[name]))
            d = float(np.nanmax(np.abs(A[name] - B[name]), initial=0.0)) if same_nan else math.inf
            unit = "rad" if name.endswith(("q_joints", "quat")) else "m"
            worst[unit] = max(worst[unit], d)
        float_diff, discrete = _figure_differences(fa[key], fb.get(key, {}))
        passed = max(worst.values()) <= tol and not discrete
        ok &= passed
        print(f"{key:12s} max |d angle| {worst['rad']:.2e} rad, |d position| {worst['m']:.2e} m, "
              f"figures: floats within {float_diff:.2e}, {len(discrete)} discrete differences: {'same' if passed else 'DIFFERENT'}")
        print("".join(f"    {line}\n" for line in discrete[:20]), end="")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--against", help="another checkout of the project (its results in a subprocess)")
    ap.add_argument("--dump", help="only write this checkout's results to DUMP (npz) and DUMP.json")
    ap.add_argument("--robots", default="g1,talos")
    ap.add_argument("--tol", type=float, default=1e-6, help="rad and m")
    ap.add_argument("--package-from", help=argparse.SUPPRESS)  # --dump with another checkout's retarget_ros
    args = ap.parse_args()
    robots = args.robots.split(",")
    if args.dump:
        use_package_from(args.package_from)
        dump(Path(args.dump), robots)
        return 0
    if not args.against:
        ap.error("--against or --dump")
    with tempfile.TemporaryDirectory() as tmp:
        mine, other = Path(tmp) / "mine.npz", Path(tmp) / "other.npz"
        # this script (the other checkout may not have it) with the other checkout's package
        subprocess.run([sys.executable, __file__, "--dump", str(other), "--robots", args.robots,
                        "--package-from", str(Path(args.against).resolve())], check=True)
        dump(mine, robots)
        return 0 if compare(mine, other, args.tol) else 1


if __name__ == "__main__":
    raise SystemExit(main())
