"""The whole conversion as a library call (no ROS graph): mocap file -> human ZMP -> kinematic
mapping -> dynamic mapping (proposed and the Nakaoka baseline) -> performance in MuJoCo under the
balance controllers -> metrics. ``retarget-ros convert`` and the tests use it; the node graph
runs the same stages, one per process.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import InputError
from .motion import MocapMotion
from .robot_model import RobotModel
from .zmp_trajectory import ZmpTrajectory


@dataclass
class PipelineOptions:
    human_params: str | None = None  # fitted human-model YAML; None: anthropometric defaults
    rate_hz: float | None = 100.0  # robot motion rate (the mocap is resampled to it)
    zmp_method: str = "projection"
    compare_nakaoka: bool = True
    perform: bool = True
    control_rate_hz: float = 200.0
    controllers: dict = field(default_factory=lambda: {"pelvis_zmp": True, "orientation": True, "foot_impedance": True})
    start_s: float | None = None
    end_s: float | None = None
    kinematic: object | None = None  # KinematicOptions (its rate_hz/clip are set from here); None: defaults
    dynamic: object | None = None  # DynamicOptions (its zmp_method is set from here); None: defaults
    preset: str | None = None  # config/presets/NAME.yaml (e.g. 'walk'): lower-body options over ``kinematic``, dynamic options over ``dynamic``, balance gains


@dataclass
class ClipResult:
    clip: str
    robot: str
    metrics: dict
    motion: MocapMotion
    landmarks: object
    human_zmp: ZmpTrajectory
    kinematic: object
    dynamic: object
    nakaoka: object | None
    performance: object | None


def load_clip_motion(source, start_s=None, end_s=None) -> MocapMotion:
    if isinstance(source, MocapMotion):
        motion = source
    elif Path(source).suffix.lower() in (".c3d", ".bvh", ".amc"):
        from .importers import load_motion

        motion = load_motion(source)
    else:  # a bag made by 'retarget-ros import' (needs the ROS message libraries)
        from .ros.clip_source import load_mocap_motion

        motion = load_mocap_motion(source)
    if start_s is not None or end_s is not None:
        a = int(round((start_s or 0.0) * motion.rate_hz))
        b = motion.frame_count if end_s is None else int(round(end_s * motion.rate_hz))
        if not 0 <= a < b <= motion.frame_count:
            raise InputError(f"trim {start_s}-{end_s} s is outside the clip (0-{motion.duration_s:.2f} s)", motion.source)
        motion = motion.slice(a, b)
    return motion


def estimate_human_zmp(landmarks, motion: MocapMotion, human_params: str | None = None) -> ZmpTrajectory:
    """Human ZMP from the simplified human model (paper Sec. II), without force plates."""
    from .human_model import human_zmp

    params = None
    if human_params:
        from .human_fit import load_human_params

        params = load_human_params(human_params)
    return human_zmp(landmarks, params)


def convert_clip(source, robot: str | RobotModel = "g1", options: PipelineOptions | None = None,
                 progress=None) -> ClipResult:
    from .dynamic_mapping import DynamicOptions, map_dynamic
    from .human_skeleton import HumanLandmarks
    from .kinematic_mapping import KinematicOptions, map_kinematic
    from .plan_windows import outside_windows, worst_windows

    o = options or PipelineOptions()
    say = progress or (lambda _msg: None)
    robot_model = robot if isinstance(robot, RobotModel) else RobotModel.load(robot)
    timings: dict[str, float] = {}

    t = time.perf_counter()
    motion = load_clip_motion(source, o.start_s, o.end_s)
    clip = Path(str(source)).stem if not isinstance(source, MocapMotion) else (Path(motion.source).stem or "clip")
    timings["import"] = time.perf_counter() - t
    say(f"{clip}: {motion.frame_count} frames at {motion.rate_hz:g} Hz")

    t = time.perf_counter()
    landmarks = HumanLandmarks.from_motion(motion)
    human_zmp = estimate_human_zmp(landmarks, motion, o.human_params)
    timings["human_zmp"] = time.perf_counter() - t
    say(f"{clip}: human ZMP from the simplified human model ({timings['human_zmp']:.2f} s)")

    preset = None
    if o.preset:
        from .presets import load_preset

        preset = load_preset(o.preset)
    t = time.perf_counter()
    kin_opt = replace(o.kinematic or KinematicOptions(), rate_hz=o.rate_hz, clip=clip)
    if preset is not None:
        kin_opt = preset.kinematic_options(kin_opt)
    kin = map_kinematic(landmarks, robot_model, human_zmp, kin_opt)
    kin.motion.clip = clip
    timings["kinematic_mapping"] = time.perf_counter() - t
    say(f"{clip}: kinematic mapping: {kin.report.summary()}")

    t = time.perf_counter()
    dyn_opt = o.dynamic or DynamicOptions()
    if preset is not None:
        dyn_opt = preset.dynamic_options(dyn_opt)
    dyn = map_dynamic(kin.motion, robot_model, replace(dyn_opt, zmp_method=o.zmp_method))
    timings["dynamic_mapping"] = time.perf_counter() - t
    say(f"{clip}: dynamic mapping ({o.zmp_method}): {dyn.summary()}")
    windows = outside_windows(dyn.motion, robot_model, actor_off_feet=kin.report.actor_off_feet_windows)
    if windows:
        say(f"{clip}: planned ZMP outside the support in {len(windows)} windows; the longest:\n"
            + "\n".join(f"  {w.describe()}" for w in worst_windows(windows)))

    nak = None
    if o.compare_nakaoka:
        t = time.perf_counter()
        nak = map_dynamic(kin.motion, robot_model, replace(dyn_opt, zmp_method="nakaoka"))
        timings["dynamic_mapping_nakaoka"] = time.perf_counter() - t
        say(f"{clip}: dynamic mapping (Nakaoka baseline): {nak.summary()}")

    perf = None
    if o.perform:
        from .perform import perform

        t = time.perf_counter()
        perf = perform(dyn.motion, robot_model, gains=None if preset is None else preset.balance,
                       enabled=o.controllers, control_rate_hz=o.control_rate_hz)
        timings["performance"] = time.perf_counter() - t
        say(f"{clip}: performance in MuJoCo: {perf.summary()}")

    metrics = clip_metrics(clip, robot_model, kin, dyn, nak, perf, timings, windows)
    return ClipResult(clip, robot_model.name, metrics, motion, landmarks, human_zmp, kin, dyn, nak, perf)


def dynamic_figures(dyn) -> dict:
    """The dynamic mapping's figures under the names the service response uses."""
    return {"zmp_min_margin_m": dyn.zmp_min_margin_m, "zmp_in_support_fraction": dyn.zmp_in_support_fraction,
            "zmp_rms_error_m": dyn.zmp_rms_error_m, "pelvis_rms_to_scaled_actor_m": dyn.pelvis_rms_to_scaled_actor_m,
            "iterations": dyn.iterations, "converged": dyn.converged}


def performance_figures(perf) -> dict:
    """A PerformResult's figures under the names the balance-controller node publishes."""
    return {"fell": perf.fell, "fall_reason": perf.fall_reason if perf.fell else "",
            "zmp_in_support_fraction": perf.zmp_inside_fraction, "measured_zmp_min_margin_m": perf.min_margin,
            "zmp_rms_error_m": perf.zmp_rms, "joint_tracking_rms_rad": perf.joint_rms}


def assemble_metrics(clip: str, robot: str, frames: int, rate_hz: float, kinematic: dict, dynamic: dict,
                     nakaoka: dict | None, performance: dict | None, timings: dict,
                     outside_windows: list | None = None, plan: dict | None = None) -> dict:
    """The metrics.json of a clip: the one definition, for ``convert`` and for the graph's report.
    ``kinematic`` is KinematicReport.as_dict(); the others as dynamic_figures / performance_figures;
    ``outside_windows``: plan_windows.OutsideWindow list of the stable motion;
    ``plan``: plan_windows.plan_figures of the stable motion."""
    perf = performance or {}
    num = lambda v: None if v is None else float(v)  # noqa: E731
    return {
        "clip": clip,
        "robot": robot,
        "frames": int(frames),
        "rate_hz": float(rate_hz),
        "duration_s": float(frames) / float(rate_hz),
        "fell": None if performance is None else bool(perf["fell"]),
        "fall_reason": perf.get("fall_reason", ""),
        "zmp_in_support_fraction": num(perf.get("zmp_in_support_fraction")),
        "planned_zmp_min_margin_m": num(dynamic.get("zmp_min_margin_m")),
        "planned_zmp_in_support_fraction": num(dynamic.get("zmp_in_support_fraction")),
        "planned_zmp_rms_to_desired_m": num(dynamic.get("zmp_rms_error_m")),
        "planned_zmp_outside_windows": None if outside_windows is None else [w.as_dict() for w in outside_windows],
        "planned_zmp_in_support_fraction_actor_on_feet": num((plan or {}).get("planned_zmp_in_support_fraction_actor_on_feet")),
        "planned_joint_velocity_violations": (plan or {}).get("planned_joint_velocity_violations"),
        "planned_max_velocity_ratio": num((plan or {}).get("planned_max_velocity_ratio")),
        "actor_off_feet_windows": kinematic.get("actor_off_feet_windows"),
        "zmp_rms_error_m": num(perf.get("zmp_rms_error_m")),
        "measured_zmp_min_margin_m": num(perf.get("measured_zmp_min_margin_m")),
        "joint_tracking_rms_rad": num(perf.get("joint_tracking_rms_rad")),
        "pelvis_rms_to_scaled_actor_m": num(dynamic.get("pelvis_rms_to_scaled_actor_m")),
        "pelvis_rms_to_scaled_actor_nakaoka_m": num((nakaoka or {}).get("pelvis_rms_to_scaled_actor_m")),
        "dynamic_mapping_iterations": dynamic.get("iterations"),
        "joint_limit_violations": kinematic.get("position_limit_violations"),
        "joint_velocity_violations": kinematic.get("velocity_limit_violations"),
        "stance_foot_slide_max_m": num(kinematic.get("stance_slide_max_m")),
        "stance_foot_height_max_m": num(kinematic.get("stance_height_max_m")),
        "stance_foot_tilt_max_rad": num(kinematic.get("stance_tilt_max_rad")),
        "swing_foot_below_floor_max_m": num(kinematic.get("swing_below_floor_max_m")),
        "hand_error_mean_mm": num(kinematic.get("hand_error_mean_mm")),
        "hand_error_p95_mm": num(kinematic.get("hand_error_p95_mm")),
        "timings_s": {k: float(v) for k, v in timings.items()},
    }


def clip_metrics(clip: str, robot: RobotModel, kin, dyn, nak, perf, timings: dict,
                 outside_windows: list | None = None) -> dict:
    from .plan_windows import plan_figures

    m = dyn.motion
    plan = None if m.zmp_planned is None else plan_figures(m, robot, kin.report.actor_off_feet_windows)
    return assemble_metrics(clip, robot.name, m.frame_count, m.rate_hz, kin.report.as_dict(), dynamic_figures(dyn),
                            None if nak is None else dynamic_figures(nak),
                            None if perf is None else performance_figures(perf), timings, outside_windows, plan)


def write_clip_outputs(result: ClipResult, out_dir: str | Path) -> Path:
    """DIR/<clip>/: stable_motion.npz (open format), stable_motion.csv, stable_motion.mcap, metrics.json, plots."""
    d = Path(out_dir) / result.clip
    d.mkdir(parents=True, exist_ok=True)
    motion = result.dynamic.motion
    motion.save_npz(d / "stable_motion.npz")
    write_motion_csv(motion, d / "stable_motion.csv")
    try:
        from .ros.bag_export import write_robot_motion_bag

        write_robot_motion_bag(motion, d / "stable_motion_bag")
    except ImportError:  # ROS message libraries missing: the npz and csv still carry everything
        pass
    (d / "metrics.json").write_text(json.dumps(result.metrics, indent=2, default=_json_default))
    try:
        from .report import clip_plots

        clip_plots(result, d)
    except ImportError:
        pass
    return d


def write_motion_csv(motion, path: Path) -> None:
    header = ["time_s", "pelvis_x", "pelvis_y", "pelvis_z", "pelvis_qx", "pelvis_qy", "pelvis_qz", "pelvis_qw",
              "support", "zmp_x", "zmp_y"] + list(motion.joint_names)
    cols = [motion.times[:, None], motion.pelvis_position, motion.pelvis_quat, motion.support[:, None].astype(float),
            motion.zmp_desired.xy, motion.q_joints]
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(header), comments="", fmt="%.6g")


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(type(value))
