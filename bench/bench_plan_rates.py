"""The planned ZMP's share inside the support against the robot motion's rate: is a plan figure robust?

    .venv/bin/python bench/bench_plan_rates.py [--robots g1,talos] [--clips modern,salsa,walk]
        [--rates 90,100,110,120] [--quick] [--against DIR]

bench_real_clips reports the plan at the pipeline's default rate (PipelineOptions.rate_hz, 100 Hz).
The options of the kinematic and dynamic mappings were measured and chosen there, so that figure
can be better than the method is: the same clip resampled to a neighbouring rate is the same motion,
and its plan should be about as good. Per robot and clip this prints the planned multibody ZMP inside
the support (DynamicResult.zmp_in_support_fraction) at each rate, their mean and their minimum.

A change that moves the 100 Hz figures both ways (a few frames at a limit, an acceleration spike
more or less) is judged better by the mean over the rates than by the 100 Hz row alone.
``--against DIR`` runs the same for another checkout (in a subprocess, with that checkout's
retarget_ros) and prints both tables' rows side by side with the differences of the means.
``--quick``: the G1 only, 90 and 110 Hz.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report, use_package_from  # noqa: E402


def planned_inside(robots: list[str], clips: list[str], rates: list[float], progress=print) -> dict:
    """{(robot, clip): {rate: planned ZMP inside (%)}} for every robot, clip and rate."""
    from bench_real_clips import clip_runs
    from retarget_ros.pipeline import PipelineOptions, convert_clip

    out: dict = {}
    for robot, clip, source in clip_runs(",".join(robots), ",".join(clips)):
        for rate in rates:
            t0 = time.perf_counter()
            res = convert_clip(source, robot, PipelineOptions(rate_hz=rate, compare_nakaoka=False, perform=False))
            inside = 100.0 * res.dynamic.zmp_in_support_fraction
            out.setdefault((robot, clip), {})[rate] = inside
            progress(f"  {robot} {clip} {rate:g} Hz: {inside:.1f} % ({time.perf_counter() - t0:.0f} s)")
    return out


def mean_and_min(values: dict) -> tuple[float, float]:
    vals = list(values.values())
    return sum(vals) / len(vals), min(vals)


def row_cells(values: dict, rates: list[float]) -> list[str]:
    return [f"{values[r]:.1f}" for r in rates] + [f"{v:.1f}" for v in mean_and_min(values)]


def print_table(table: dict, rates: list[float], tag: str = "") -> None:
    head = " | ".join(f"{r:g} Hz" for r in rates)
    print(f"\n| robot | clip | {head} | mean | min |")
    print("|---|---|" + "---|" * (len(rates) + 2))
    for (robot, clip), values in table.items():
        print(f"| {robot} | {clip} | " + " | ".join(row_cells(values, rates)) + " |")
        mean, low = mean_and_min(values)
        note = f"{robot}, {clip}, planned multibody ZMP inside at {', '.join(f'{r:g}' for r in rates)} Hz{tag}"
        report(f"plan_rates_{clip}_{robot}_mean_inside", mean, "%", note)
        report(f"plan_rates_{clip}_{robot}_min_inside", low, "%", note)


def against(args, robots, clips, rates) -> int:
    """--against: both checkouts' tables (each in its own subprocess), side by side."""
    tables = {}
    for name, checkout in (("this", None), ("against", str(Path(args.against).resolve()))):
        print(f"{name}: {checkout or 'this checkout'}", flush=True)
        cmd = [sys.executable, __file__, "--robots", ",".join(robots), "--clips", ",".join(clips),
               "--rates", ",".join(f"{r:g}" for r in rates), "--table-json"]
        cmd += ["--package-from", checkout] if checkout else []
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        last = ""
        for line in proc.stdout:  # the child's progress lines as they come
            if line.startswith("{"):
                last = line
            else:
                print(line, end="", flush=True)
        if proc.wait() != 0 or not last:
            raise SystemExit(f"the {name} run failed (exit {proc.returncode})")
        tables[name] = {tuple(k.split("/")): {float(r): v for r, v in vals.items()} for k, vals in json.loads(last).items()}
    head = " | ".join(f"{r:g} Hz" for r in rates)
    print(f"\n| robot | clip | checkout | {head} | mean | min |")
    print("|---|---|---|" + "---|" * (len(rates) + 2))
    for key in tables["this"]:
        for name in ("this", "against"):
            if key in tables[name]:
                print(f"| {key[0]} | {key[1]} | {name} | " + " | ".join(row_cells(tables[name][key], rates)) + " |")
    print()
    for key, values in tables["this"].items():
        other = tables["against"].get(key)
        if other is None:
            continue
        mean, mean_other = mean_and_min(values)[0], mean_and_min(other)[0]
        print(f"{key[0]} {key[1]}: mean {mean:.1f} % against {mean_other:.1f} % ({mean - mean_other:+.1f})")
        report(f"plan_rates_{key[1]}_{key[0]}_mean_inside_vs_against", mean - mean_other, "%",
               f"{key[0]}, {key[1]}: this checkout's mean minus {args.against}'s")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="g1,talos")
    ap.add_argument("--clips", default="modern,salsa,walk")
    ap.add_argument("--rates", default="90,100,110,120", help="robot motion rates (Hz), comma-separated")
    ap.add_argument("--quick", action="store_true", help="the G1 only, at 90 and 110 Hz")
    ap.add_argument("--against", help="another checkout: both tables side by side (module doc)")
    ap.add_argument("--table-json", action="store_true", help=argparse.SUPPRESS)  # --against's runs
    ap.add_argument("--package-from", help=argparse.SUPPRESS)
    args = ap.parse_args()
    robots, clips = args.robots.split(","), args.clips.split(",")
    rates = [float(r) for r in args.rates.split(",")]
    if args.quick:
        robots, rates = ["g1"], [90.0, 110.0]
    if args.against:
        return against(args, robots, clips, rates)
    use_package_from(args.package_from)
    table = planned_inside(robots, clips, rates, progress=lambda s: print(s, flush=True))
    if args.table_json:
        print(json.dumps({f"{r}/{c}": {f"{k:g}": v for k, v in vals.items()} for (r, c), vals in table.items()}))
        return 0
    print_table(table, rates)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
