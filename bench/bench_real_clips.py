"""The real-clip table: plan quality and performance in MuJoCo, controllers on and off, per robot.

    .venv/bin/python bench/bench_real_clips.py [--robots g1,talos] [--clips default,modern,salsa,walk]
        [--support-motion-cutoff-hz 5] [--support-motion-window-s 0.08]   (support_phases.SupportOptions)
        [--heading-rate-fraction 0.8] [--leg-velocity-fraction 1.0]   (lower_body.LowerBodyOptions)
        [--preset walk] [--control-rates 200,250,333] [--consistent-measurements on|off]
        [--options '{"lower": {"heel_rise_s": 0.15}, "dynamic": {...}}']   (as bench_plan_rates --options)

Per clip and robot (library path, no ROS graph): the planned multibody ZMP inside the support
(the dynamic mapping's output, issue 6; in brackets over the frames where the actor stands on its
feet alone, where it differs: support_phases.actor_off_feet) and its median error to the desired ZMP, the pelvis RMS distance to the
scaled actor for the proposed ZMP (Eq. 6) and Nakaoka's baseline (Fig. 7), and the MuJoCo
performance with the controllers on and off (fall time, measured ZMP inside, measured-vs-desired
ZMP RMS; issue 7). Clips: ``default`` is the demo clip (first 5 s of the CMU modern dance), the
others are the whole recordings from ../shared/data (or RETARGET_DATA_DIR).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import BAGS, ROOT, report  # noqa: E402

from retarget_ros.config import real_data_dir  # noqa: E402

from retarget_ros.balance import open_loop  # noqa: E402

OFF = open_loop()


def clip_sources() -> dict:
    data = real_data_dir()
    out = {"default": BAGS / "cmu_05_02_modern_dance_5s"}
    if data is not None:
        out.update(modern=data / "dance" / "cmu_05_02_modern_dance.amc", salsa=data / "dance" / "cmu_60_01_salsa.bvh",
                   walk=data / "forceplates" / "FunctionalWalk.c3d")
    return out


def clip_runs(robots: str, clips: str):
    """(robot, clip, source) for each robot and clip of the comma-separated lists; clips without
    data are reported and skipped."""
    sources = clip_sources()
    for robot in robots.split(","):
        for clip in clips.split(","):
            if clip not in sources:
                print(f"{clip}: no data (../shared/data not found), skipped")
                continue
            yield robot, clip, sources[clip]


def performed(p) -> str:
    state = f"falls at {p.fall_time:.2f} s" if p.fell else "no fall"
    return f"{state}, {100 * p.zmp_inside_fraction:.1f} %, {1e3 * p.zmp_rms:.0f} mm"


def add_support_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--support-motion-cutoff-hz", type=float, default=None,
                    help="support_phases.SupportOptions.motion_cutoff_hz (default: the option's)")
    ap.add_argument("--support-motion-window-s", type=float, default=None,
                    help="support_phases.SupportOptions.motion_window_s (default: the option's)")
    ap.add_argument("--heading-rate-fraction", type=float, default=None,
                    help="lower_body.LowerBodyOptions.heading_rate_fraction (0: off; default: the option's, 0.8)")
    ap.add_argument("--leg-velocity-fraction", type=float, default=None,
                    help="lower_body.LowerBodyOptions.leg_velocity_fraction (0: off; default: the option's, 1.0)")
    ap.add_argument("--pivot-rate-min", type=float, default=None,
                    help="pivots.PivotOptions.rate_min (rad/s; 0: pivots kept in the actor motion; default: the option's)")


def kinematic_options(args, base=None):
    """KinematicOptions (``base``, default the defaults) with the support and lower-body options
    given on the command line."""
    from retarget_ros.kinematic_mapping import KinematicOptions
    from dataclasses import replace

    from retarget_ros.pivots import PivotOptions

    base = base or KinematicOptions()
    support = replace(base.support)  # copies: the flags below set their fields
    if args.support_motion_cutoff_hz is not None:
        support.motion_cutoff_hz = args.support_motion_cutoff_hz
    if args.support_motion_window_s is not None:
        support.motion_window_s = args.support_motion_window_s
    lower = replace(base.lower)
    if args.heading_rate_fraction is not None:
        lower.heading_rate_fraction = args.heading_rate_fraction
    if args.leg_velocity_fraction is not None:
        lower.leg_velocity_fraction = args.leg_velocity_fraction
    options = replace(base, support=support, lower=lower)
    if args.pivot_rate_min is not None:
        options.pivots = replace(options.pivots or PivotOptions(), rate_min=args.pivot_rate_min) if args.pivot_rate_min > 0 else None
    return options


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", default="g1,talos")
    ap.add_argument("--clips", default="default,modern,salsa,walk")
    ap.add_argument("--preset", help="config/presets/NAME.yaml for every clip (e.g. walk)")
    ap.add_argument("--control-rates", default="200",
                    help="comma-separated control rates (Hz); with several, a column gives the fall time at each "
                         "and its median (a falling performance is chaotic: single runs move by +-0.5 s)")
    ap.add_argument("--consistent-measurements", choices=("on", "off"), default=None,
                    help="sim param consistent_measurements (mujoco_robot.SIM_DEFAULTS; default: its default)")
    ap.add_argument("--options", help="mapping option overrides as JSON, keys lower, support, dynamic "
                                       "(bench_plan_rates.mapping_options); the flags above apply on top")
    add_support_args(ap)
    args = ap.parse_args()
    from bench_plan_rates import mapping_options
    from retarget_ros.perform import perform
    from retarget_ros.pipeline import PipelineOptions, convert_clip
    from retarget_ros.plan_windows import OutsideWindow, worst_windows
    from retarget_ros.presets import load_preset

    rates = [float(r) for r in args.control_rates.split(",")]
    mapping = mapping_options(json.loads(args.options) if args.options else None)
    gains = load_preset(args.preset).balance if args.preset else None
    sim_params = None if args.consistent_measurements is None else {
        "consistent_measurements": args.consistent_measurements == "on"}
    spread = {}
    rows = []
    for robot, clip, source in clip_runs(args.robots, args.clips):
        t0 = time.perf_counter()
        res = convert_clip(source, robot, PipelineOptions(compare_nakaoka=True, perform=False, preset=args.preset,
                                                          kinematic=kinematic_options(args, mapping["kinematic"]),
                                                          dynamic=mapping["dynamic"], control_rate_hz=rates[0]))
        # the pipeline's performance (perform=True) is this one with the simulator's default params
        on = perform(res.dynamic.motion, robot, gains=gains, control_rate_hz=rates[0], sim_params=sim_params)
        off = perform(res.dynamic.motion, robot, enabled=OFF, control_rate_hz=rates[0], sim_params=sim_params)
        d, n = res.dynamic, res.nakaoka
        on_feet = res.metrics["planned_zmp_in_support_fraction_actor_on_feet"]
        rows.append((clip, robot, d.zmp_in_support_fraction, on_feet, d.zmp_median_error_m,
                     d.pelvis_rms_to_scaled_actor_m, n.pelvis_rms_to_scaled_actor_m, performed(on), performed(off)))
        note = f"{robot}, {clip}"
        report(f"clip_{clip}_{robot}_planned_zmp_inside", 100 * d.zmp_in_support_fraction, "%", note)
        report(f"clip_{clip}_{robot}_planned_velocity_violations", d.velocity_limit_violations, "joint steps",
               note + ", over their velocity limits in the stable motion")
        report(f"clip_{clip}_{robot}_planned_zmp_inside_actor_on_feet", 100 * on_feet, "%",
               note + ", the frames where the actor stands on its feet alone (plan_windows.actor_on_feet)")
        report(f"clip_{clip}_{robot}_pelvis_rms_proposed", 1e3 * d.pelvis_rms_to_scaled_actor_m, "mm", note)
        report(f"clip_{clip}_{robot}_pelvis_rms_nakaoka", 1e3 * n.pelvis_rms_to_scaled_actor_m, "mm", note)
        for tag, p in (("on", on), ("off", off)):
            report(f"clip_{clip}_{robot}_{tag}_fall_time", p.fall_time if p.fell else None, "s", note + " (none: no fall)")
            report(f"clip_{clip}_{robot}_{tag}_zmp_inside", 100 * p.zmp_inside_fraction, "%", note)
            report(f"clip_{clip}_{robot}_{tag}_zmp_rms", 1e3 * p.zmp_rms, "mm", note)
        if len(rates) > 1:
            falls = [on.fall_time if on.fell else None] + [
                (lambda p: p.fall_time if p.fell else None)(perform(res.dynamic.motion, robot, gains=gains,
                                                                      control_rate_hz=r, sim_params=sim_params))
                for r in rates[1:]]
            whole = res.dynamic.motion.duration_s
            median = float(np.median([whole if f is None else f for f in falls]))
            spread[(clip, robot)] = "/".join("-" if f is None else f"{f:.2f}" for f in falls) + f" (median {median:.2f} s)"
            report(f"clip_{clip}_{robot}_on_fall_time_median", median, "s", note + f" over {args.control_rates} Hz "
                   "(no fall counts as the clip's length)")
        windows = [OutsideWindow(**w) for w in res.metrics["planned_zmp_outside_windows"]]  # convert_clip's
        print(f"{clip} {robot}: {time.perf_counter() - t0:.0f} s; plan over a joint velocity limit "
              f"{d.velocity_limit_violations} times (max {d.max_velocity_ratio:.1f} x v_max); planned ZMP outside in "
              f"{len(windows)} windows"
              + "".join(f"\n    {w.describe()}" for w in worst_windows(windows, 3)), flush=True)
    print()
    extra = f" | fall time at {args.control_rates} Hz, controllers on" if spread else ""
    print("| clip | robot | planned ZMP inside (where the actor is on its feet) | planned median error "
          f"| pelvis RMS proposed / Nakaoka | performed, controllers on | controllers off{extra} |")
    print("|---|---|---|---|---|---|---|" + ("---|" if spread else ""))
    for clip, robot, inside, on_feet, med, pel, pel_n, on, off in rows:
        cell = f" | {spread[(clip, robot)]}" if spread else ""
        feet = "" if abs(on_feet - inside) < 5e-4 else f" ({100 * on_feet:.1f} %)"
        print(f"| {clip} | {robot} | {100 * inside:.1f} %{feet} | {1e3 * med:.1f} mm "
              f"| {1e3 * pel:.0f} / {1e3 * pel_n:.0f} mm | {on} | {off}{cell} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
