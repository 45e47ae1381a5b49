"""Push recovery on the demo dance clip: a grid of trunk pushes, controllers on against off.

    .venv/bin/python bench/bench_push_grid.py [--robots g1,talos] [--force 20] [--duration 0.2]

Per robot: the stable motion of the default clip (first 5 s of the CMU modern dance), performed
in MuJoCo (200 Hz control) with one push on the trunk per run: +x, -x, +y, -y (forward, back,
left, right; world axes) at t = 0.5, 1.0, ..., 4.0 s, ``--force`` N for ``--duration`` s. Prints
the survival grid ('.' survived, 'F' fell) and the counts, controllers on and off side by side,
plus the mean measured ZMP-inside fraction. One push is one test case of the issue's "a push on
the trunk during a dance"; the grid shows where in the dance and which direction it holds.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import BAGS, report  # noqa: E402

from retarget_ros.balance import CONTROLLERS, open_loop  # noqa: E402

ON = {c: True for c in CONTROLLERS}
OFF = open_loop()
DIRECTIONS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}
TIMES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)


def grid(motion, robot: str, enabled: dict, force: float, duration: float) -> tuple[str, int, float]:
    from retarget_ros.perform import perform

    cells, survived, inside = [], 0, []
    for ux, uy in DIRECTIONS.values():
        row = ""
        for t in TIMES:
            dist = {"push_force": [force * ux, force * uy, 0.0], "push_duration": duration, "push_time": t}
            r = perform(motion, robot, None, enabled, 200.0, disturbances=dist)
            row += "F" if r.fell else "."
            survived += not r.fell
            inside.append(r.zmp_inside_fraction)
        cells.append(row)
    return " ".join(cells), survived, float(np.mean(inside))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", default="g1")
    ap.add_argument("--force", type=float, default=20.0)
    ap.add_argument("--duration", type=float, default=0.2)
    a = ap.parse_args()
    from retarget_ros.pipeline import PipelineOptions, convert_clip

    n = len(DIRECTIONS) * len(TIMES)
    print(f"pushes of {a.force:g} N for {a.duration:g} s; rows {' '.join(DIRECTIONS)}, columns t = "
          f"{', '.join(f'{t:g}' for t in TIMES)} s")
    for robot in a.robots.split(","):
        t0 = time.perf_counter()
        motion = convert_clip(BAGS / "cmu_05_02_modern_dance_5s", robot,
                              PipelineOptions(compare_nakaoka=False, perform=False)).dynamic.motion
        for tag, enabled in (("on", ON), ("off", OFF)):
            cells, survived, inside = grid(motion, robot, enabled, a.force, a.duration)
            print(f"{robot:6s} controllers {tag:3s}: survived {survived:2d}/{n}  [{cells}]  mean ZMP inside "
                  f"{100 * inside:.1f} %", flush=True)
            note = f"{robot}, demo clip, {a.force:g} N x {a.duration:g} s pushes, 4 directions x {len(TIMES)} times"
            report(f"push_grid_{robot}_{tag}_survived", survived, f"of {n}", note)
            report(f"push_grid_{robot}_{tag}_zmp_inside", 100 * inside, "%", note)
        print(f"{robot}: {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
