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

``--options JSON`` maps this checkout's runs with option overrides, e.g.
``'{"lower": {"smooth_swing_hz": 4.0}, "dynamic": {"feedback_gain": 0.7}}'`` (keys ``lower``,
``support``: LowerBodyOptions, SupportOptions fields; ``dynamic``: DynamicOptions fields); with
``--against .`` that is an option variant against the defaults of the same checkout.
``--windows`` prints, after each run, the windows where the planned ZMP leaves the support and
the causes found there (plan_windows.outside_windows).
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


def mapping_options(overrides: dict | None) -> dict:
    """PipelineOptions keyword arguments (kinematic, dynamic) from ``--options``' overrides."""
    from retarget_ros.dynamic_mapping import DynamicOptions
    from retarget_ros.kinematic_mapping import KinematicOptions
    from retarget_ros.lower_body import LowerBodyOptions
    from retarget_ros.support_phases import SupportOptions

    overrides = dict(overrides or {})
    unknown = set(overrides) - {"lower", "support", "dynamic"}
    if unknown:
        raise SystemExit(f"--options: unknown key(s) {sorted(unknown)} (known: lower, support, dynamic)")
    built = {}
    for key, cls in (("lower", LowerBodyOptions), ("support", SupportOptions), ("dynamic", DynamicOptions)):
        try:
            built[key] = cls(**overrides.get(key, {}))
        except TypeError as exc:  # an unknown field: name it
            raise SystemExit(f"--options {key}: {exc}") from None
    return {"kinematic": KinematicOptions(lower=built["lower"], support=built["support"]), "dynamic": built["dynamic"]}


def planned_inside(robots: list[str], clips: list[str], rates: list[float], progress=print,
                   overrides: dict | None = None, windows: bool = False) -> dict:
    """{(robot, clip): {rate: planned ZMP inside (%)}} for every robot, clip and rate (``overrides``:
    --options; ``windows``: the windows outside the support printed after each run)."""
    from bench_real_clips import clip_runs
    from retarget_ros.pipeline import PipelineOptions, convert_clip
    from retarget_ros.plan_windows import OutsideWindow

    options = mapping_options(overrides)
    out: dict = {}
    for robot, clip, source in clip_runs(",".join(robots), ",".join(clips)):
        for rate in rates:
            t0 = time.perf_counter()
            res = convert_clip(source, robot, PipelineOptions(rate_hz=rate, compare_nakaoka=False, perform=False, **options))
            inside = 100.0 * res.dynamic.zmp_in_support_fraction
            out.setdefault((robot, clip), {})[rate] = inside
            progress(f"  {robot} {clip} {rate:g} Hz: {inside:.1f} % ({time.perf_counter() - t0:.0f} s)")
            if windows:  # convert_clip's, with their causes (the actor's included)
                for w in res.metrics["planned_zmp_outside_windows"]:
                    progress(f"      {OutsideWindow(**w).describe()}")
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
        cmd += ["--options", args.options] if args.options and name == "this" else []  # the variant: this side only
        cmd += ["--windows"] if args.windows else []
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
    ap.add_argument("--options", help="JSON option overrides for this checkout's runs (module doc)")
    ap.add_argument("--windows", action="store_true", help="print the plan windows outside the support per run")
    ap.add_argument("--table-json", action="store_true", help=argparse.SUPPRESS)  # --against's runs
    ap.add_argument("--package-from", help=argparse.SUPPRESS)
    args = ap.parse_args()
    robots, clips = args.robots.split(","), args.clips.split(",")
    rates = [float(r) for r in args.rates.split(",")]
    if args.quick:
        robots, rates = ["g1"], [90.0, 110.0]
    try:
        overrides = json.loads(args.options) if args.options else None
    except json.JSONDecodeError as exc:
        raise SystemExit(f"--options is not JSON: {exc}") from None
    if overrides is not None and not isinstance(overrides, dict):
        raise SystemExit("--options must be a JSON object, e.g. '{\"lower\": {\"smooth_swing_hz\": 4.0}}'")
    if args.against:
        return against(args, robots, clips, rates)
    use_package_from(args.package_from)
    table = planned_inside(robots, clips, rates, progress=lambda s: print(s, flush=True), overrides=overrides,
                           windows=args.windows)
    if args.table_json:
        print(json.dumps({f"{r}/{c}": {f"{k:g}": v for k, v in vals.items()} for (r, c), vals in table.items()}))
        return 0
    print_table(table, rates)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
