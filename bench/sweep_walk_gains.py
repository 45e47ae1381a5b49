"""Small balance-gain sweeps of one clip over several control rates (the walk preset's tuning).

    .venv/bin/python bench/sweep_walk_gains.py [--clip walk] [--preset walk] [--robots g1,talos]
        [--control-rates 200,225,250,285,333] [--consistent-measurements on|off]
        [--variant 'NAME={"pelvis_zmp": {"kp": [1.5, 1.5]}}' ...] [--cache DIR]

Each variant's balance overrides (JSON, nested maps merged key by key) go over the preset's balance
section (the base); the clip is converted once per robot (pipeline, no performance) and cached in
``--cache`` (pickled motion) so that a sweep costs only the performances. Per variant and robot:
fall time (or "-": no fall) and measured ZMP inside at each rate, and the count of rates without a fall.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_real_clips import clip_sources  # noqa: E402

from retarget_ros.config import merged  # noqa: E402


def motion_of(clip: str, robot: str, preset: str | None, cache: Path | None):
    from retarget_ros.pipeline import PipelineOptions, convert_clip

    f = None if cache is None else cache / f"{clip}_{robot}_{Path(preset).stem if preset else 'none'}.pkl"
    if f is not None and f.is_file():
        return pickle.loads(f.read_bytes())
    res = convert_clip(clip_sources()[clip], robot, PipelineOptions(compare_nakaoka=False, perform=False, preset=preset))
    if f is not None:
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(pickle.dumps(res.dynamic.motion))
    return res.dynamic.motion


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clip", default="walk")
    ap.add_argument("--preset", default="walk")
    ap.add_argument("--robots", default="g1,talos")
    ap.add_argument("--control-rates", default="200,225,250,285,333")
    ap.add_argument("--consistent-measurements", choices=("on", "off"), default=None)
    ap.add_argument("--variant", action="append", default=[], help='NAME=JSON balance overrides ("base={}" = the preset)')
    ap.add_argument("--cache", default="/tmp/retarget_sweep_cache")
    args = ap.parse_args()
    from retarget_ros.perform import perform
    from retarget_ros.presets import load_preset

    base = load_preset(args.preset).balance if args.preset else {}
    variants = [v.split("=", 1) for v in (args.variant or ["base={}"])]
    rates = [float(r) for r in args.control_rates.split(",")]
    sim_params = None if args.consistent_measurements is None else {
        "consistent_measurements": args.consistent_measurements == "on"}
    cache = Path(args.cache) if args.cache else None
    for robot in args.robots.split(","):
        motion = motion_of(args.clip, robot, args.preset, cache)
        for name, js in variants:
            gains = merged(base, json.loads(js))
            t0 = time.perf_counter()
            cells, nofall, falls = [], 0, []
            for r in rates:
                p = perform(motion, robot, gains=gains, control_rate_hz=r, sim_params=sim_params)
                nofall += not p.fell
                falls.append(motion.duration_s if not p.fell else p.fall_time)
                cells.append(f"{'-' if not p.fell else f'{p.fall_time:.2f}'}/{100 * p.zmp_inside_fraction:.1f}%")
            print(f"{robot:6s} {name:24s} nofall {nofall}/{len(rates)} median {np.median(falls):.2f} s | "
                  + "  ".join(f"{int(r)}:{c}" for r, c in zip(rates, cells)) + f"  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
