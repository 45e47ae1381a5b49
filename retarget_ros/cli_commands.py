"""Subcommands of ``retarget-ros`` that drive the algorithm pipeline: fit-human, map-kinematic,
convert, perform, demo. Each imports what it needs when it runs."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path


PRESET_HELP = "preset, config/presets/NAME.yaml or a path (walk: gait clips; g1: the G1, every clip)"


def add_parsers(sub) -> None:
    f = sub.add_parser("fit-human", help="fit the simplified human model to force plates (paper Eq. 1)")
    f.add_argument("file", help="C3D with markers and force plates")
    f.add_argument("-o", "--output", required=True, help="config/humans/NAME.yaml")
    f.add_argument("--plot", help="PNG of model ZMP against force-plate ZMP (default: beside the YAML)")
    f.set_defaults(func=cmd_fit_human)

    k = sub.add_parser("map-kinematic", help="kinematic mapping of a clip without ROS (paper Sec. III)")
    k.add_argument("source", help="mocap file or bag")
    k.add_argument("--robot", default="g1")
    k.add_argument("--rate", type=float, default=100.0, help="robot motion rate (Hz)")
    k.add_argument("-o", "--output", required=True, help="output .npz")
    k.add_argument("--preset", help=PRESET_HELP)
    k.set_defaults(func=cmd_map_kinematic)

    c = sub.add_parser("convert", help="the whole conversion without ROS, parallel over files")
    c.add_argument("files", nargs="+")
    c.add_argument("--robot", default="g1")
    c.add_argument("-o", "--output", required=True, help="output folder (one subfolder per clip)")
    c.add_argument("-j", "--jobs", type=int, default=2)
    c.add_argument("--no-perform", action="store_true", help="skip the MuJoCo performance")
    c.add_argument("--human-params", help="fitted human-model YAML")
    c.add_argument("--preset", help=PRESET_HELP)
    c.set_defaults(func=cmd_convert)

    p = sub.add_parser("perform", help="bridge and controller on a stored stable motion")
    p.add_argument("motion", help="stable motion .npz (from convert) or a RobotMotion bag")
    p.add_argument("--robot", default="g1")
    p.add_argument("--open-loop", action="store_true", help="all balance controllers off")
    p.add_argument("--offline", action="store_true", help="in this process, without ROS")
    p.add_argument("--control-rate", type=float, default=200.0)
    p.add_argument("--preset", help=PRESET_HELP)
    p.add_argument("--realtime", action="store_true", help="bridge in real time instead of lockstep")
    p.add_argument("--domain-id", type=int)
    p.add_argument("--timeout", type=float, default=600.0)
    p.set_defaults(func=cmd_perform)

    d = sub.add_parser("demo", help="the main job: all six nodes on a clip, output bag and report")
    d.add_argument("source", nargs="?", help="bag or mocap file (default: bags/cmu_05_02_modern_dance_5s)")
    d.add_argument("--robot", default="g1")
    d.add_argument("--rate", type=float, default=1.0, help="replay rate factor")
    d.add_argument("-o", "--output", default="out/demo", help="report folder")
    d.add_argument("--domain-id", type=int)
    d.add_argument("--timeout", type=float, default=900.0)
    d.add_argument("--no-video", action="store_true", help="skip the rendered image strip")
    d.add_argument("--preset", help=PRESET_HELP)
    d.set_defaults(func=cmd_demo)


def cmd_fit_human(args) -> int:
    from .human_fit import run_fit_human

    plot = args.plot or str(Path(args.output).with_suffix("")) + "_fit.png"
    run_fit_human(args.file, args.output, plot)
    return 0


def _load_source_motion(source: str):
    from .ros.clip_source import load_mocap_motion

    return load_mocap_motion(source)


def cmd_map_kinematic(args) -> int:
    from .human_skeleton import HumanLandmarks
    from .kinematic_mapping import KinematicOptions, map_kinematic
    from .pipeline import estimate_human_zmp
    from .robot_model import RobotModel

    t0 = time.perf_counter()
    motion = _load_source_motion(args.source)
    robot = RobotModel.load(args.robot)
    landmarks = HumanLandmarks.from_motion(motion)
    zmp = estimate_human_zmp(landmarks, motion)
    options = KinematicOptions(rate_hz=args.rate, clip=Path(args.source).stem)
    if args.preset:
        from .presets import load_preset

        options = load_preset(args.preset).kinematic_options(options)
    result = map_kinematic(landmarks, robot, zmp, options)
    result.motion.clip = Path(args.source).stem
    result.motion.save_npz(args.output)
    print(result.report.summary())
    print(f"wrote {args.output} ({time.perf_counter() - t0:.1f} s)")
    return 0


def _convert_one(job):
    path, robot, out, perform, human_params, preset = job
    from .pipeline import PipelineOptions, convert_clip, write_clip_outputs

    t0 = time.perf_counter()
    result = convert_clip(path, robot, PipelineOptions(perform=perform, human_params=human_params, preset=preset),
                          progress=lambda m: print(m, flush=True))
    folder = write_clip_outputs(result, out)
    return str(path), str(folder), result.metrics, time.perf_counter() - t0


def cmd_convert(args) -> int:
    from concurrent.futures import ProcessPoolExecutor

    from .errors import RetargetError

    jobs = [(f, args.robot, args.output, not args.no_perform, args.human_params, args.preset) for f in args.files]
    failures = 0
    # Processes, not threads: each clip is CPU-bound Python; one process per core.
    with ProcessPoolExecutor(max_workers=max(1, min(args.jobs, len(jobs)))) as pool:
        futures = {pool.submit(_convert_one, j): j[0] for j in jobs}
        for fut in futures:
            src = futures[fut]
            try:
                _path, folder, metrics, dt = fut.result()
            except RetargetError as exc:
                failures += 1
                print(f"error: {exc}", file=sys.stderr)
                continue
            print(f"{src} -> {folder} ({dt:.1f} s): {_convert_summary(metrics)}")
    return 1 if failures else 0


def _convert_summary(metrics: dict) -> str:
    """One line of a converted clip's metrics.json: the plan, then the performance if run."""
    inside, on_feet = metrics["planned_zmp_in_support_fraction"], metrics["planned_zmp_in_support_fraction_actor_on_feet"]
    plan = f"planned ZMP inside {100 * inside:.1f} %"
    if metrics.get("actor_off_feet_windows"):
        plan += f" ({100 * on_feet:.1f} % where the actor is on its feet)"
    plan += (f", min margin {1000 * metrics['planned_zmp_min_margin_m']:.1f} mm, joint velocity limit exceeded "
             f"{metrics['planned_joint_velocity_violations']} times")
    if metrics["fell"] is None:
        return plan + "; not performed"
    performed = f"fell ({metrics['fall_reason']})" if metrics["fell"] else "no fall"
    return plan + f"; performed: {performed}, measured ZMP inside {100 * metrics['zmp_in_support_fraction']:.1f} %"


def _load_robot_motion(path: str):
    from .robot_motion import RobotMotion

    if path.endswith(".npz"):
        return RobotMotion.load_npz(path)
    from .ros.bag_export import read_robot_motion_bag

    return read_robot_motion_bag(path)


def cmd_perform(args) -> int:
    motion = _load_robot_motion(args.motion)
    from .balance import open_loop

    # open loop: everything off; else the paper's three on and the extensions as the gains file says
    enabled = open_loop() if args.open_loop else {k: True for k in ("pelvis_zmp", "orientation", "foot_impedance")}
    if args.offline:
        from .perform import perform
        from .presets import load_preset
        from .robot_model import RobotModel

        gains = load_preset(args.preset).balance if args.preset else None  # as convert's performance
        result = perform(motion, RobotModel.load(args.robot), gains=gains, enabled=enabled,
                         control_rate_hz=args.control_rate)
        print(result.summary())
        return 1 if result.fell else 0
    from .tools.performance import perform_in_graph

    metrics = perform_in_graph(motion, args.robot, enabled, args.control_rate, lockstep=not args.realtime,
                               domain_id=args.domain_id, timeout_s=args.timeout, preset=args.preset)
    print(json.dumps(metrics, indent=2))
    return 1 if metrics.get("fell") else 0


def cmd_demo(args) -> int:
    from .tools.demo import run_demo

    return run_demo(args)
