"""The demo's report, built from the run's output bag (so a bag alone is enough to rebuild it)."""

from __future__ import annotations

import importlib
from collections import defaultdict
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

from ..bagio import read_bag
from ..ros.messages import points_array, robot_motion_from_msg, to_seconds

WANTED = {
    "/mocap/clip", "/mocap/frames", "/human/zmp", "/human/force_plate_zmp", "/kinematic_motion", "/stable_motion",
    "/stable_motion_nakaoka", "/balance/debug", "/robot/joint_states", "/robot/odom", "/robot/status",
}


def _cls(msgtype: str):
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def read_run(bag: Path) -> dict:
    msgs = defaultdict(list)
    classes = {}
    for topic, msgtype, stamp_ns, raw in read_bag(bag):
        if topic not in WANTED:
            continue
        cls = classes.setdefault(msgtype, _cls(msgtype))
        msgs[topic].append(deserialize_message(bytes(raw), cls))
    return msgs


def build_report(bag: Path, out: Path, robot_name: str, stage_metrics: dict, stamps: dict, nakaoka_info: dict,
                 render: bool = True, say=print) -> dict:
    from ..report import (human_footprints, image_strip, plot_force_plate_zmp, plot_performance,
                          plot_zmp_footprints, render_robot_frames)
    from ..plots_dynamic import plot_com_zmp, plot_pelvis_comparison
    from ..robot_model import RobotModel

    run = read_run(bag)
    robot = RobotModel.load(robot_name)
    stable = robot_motion_from_msg(run["/stable_motion"][-1])
    nakaoka = robot_motion_from_msg(run["/stable_motion_nakaoka"][-1]) if run.get("/stable_motion_nakaoka") else None
    info = next(m for m in run["/mocap/clip"] if m.event == 0)
    frames = run["/mocap/frames"]
    human = np.stack([points_array(f.points) for f in frames])
    frame_t = np.array([to_seconds(f.header.stamp) for f in frames])
    clip_t = frame_t - frame_t[0]

    # Human ZMP as the estimator published it, aligned to the frames by stamp.
    zmp_by = {round(to_seconds(m.header.stamp) * 1e6): (m.point.x, m.point.y) for m in run.get("/human/zmp", [])}
    human_zmp = np.array([zmp_by.get(round(t * 1e6), (np.nan, np.nan)) for t in frame_t])

    made = []
    from ..human_skeleton import HumanLandmarks
    from ..motion import MocapMotion

    motion = MocapMotion(list(frames[0].point_names), human, info.frame_rate_hz, frames[0].kind, info.source_file,
                         info.terms)
    try:
        support = human_footprints(HumanLandmarks.from_motion(motion))
    except Exception as exc:  # the figure still shows the ZMP
        say(f"human footprints unavailable for the figure: {exc}")
        support = None
    made.append(plot_zmp_footprints(human_zmp, support, stable, (robot.foot_length, robot.foot_width),
                                    out / "fig5_zmp_footprints.png", title=f"{info.clip_id}: ZMP and footprints"))
    kin_report = stage_metrics.get("kinematic_mapping", {})
    off_feet = kin_report.get("actor_off_feet_windows")
    made.append(plot_com_zmp(stable, out / "fig6_com_zmp.png", title=f"{info.clip_id} on {robot_name}: CoM and ZMP",
                             actor_off_feet=off_feet))
    made.append(plot_pelvis_comparison(stable, nakaoka, path=out / "fig7_pelvis.png",
                                       title=f"{info.clip_id}: pelvis, proposed vs Nakaoka vs scaled actor"))
    if run.get("/human/force_plate_zmp"):
        plate_by = {round(to_seconds(m.header.stamp) * 1e6): (m.point.x, m.point.y) for m in run["/human/force_plate_zmp"]}
        plates = np.array([plate_by.get(round(t * 1e6), (np.nan, np.nan)) for t in frame_t])
        made.append(plot_force_plate_zmp(clip_t, human_zmp, plates, out / "fig2_human_zmp_force_plates.png"))

    debug = run.get("/balance/debug", [])
    if debug:
        t = np.array([to_seconds(d.header.stamp) for d in debug])
        zm = np.array([(d.zmp_measured.x, d.zmp_measured.y) for d in debug])
        zd = np.array([(d.zmp_desired.x, d.zmp_desired.y) for d in debug])
        margin = np.array([d.zmp_margin for d in debug])
        made.append(plot_performance(t, zm, zd, margin, out / "performance.png"))

    if render and run.get("/robot/joint_states") and run.get("/robot/odom"):
        try:
            made.append(_strip(run, robot, human, clip_t, frames, info, out, render_robot_frames, image_strip))
        except RuntimeError as exc:  # no offscreen GL on this machine: the rest of the report stands
            say(f"image strip skipped: {exc}")

    from ..pipeline import assemble_metrics
    from ..plan_windows import outside_windows, plan_figures

    planned = stable.zmp_planned is not None
    windows = outside_windows(stable, robot, actor_off_feet=off_feet) if planned else None
    metrics = assemble_metrics(info.clip_id, robot_name, stable.frame_count, stable.rate_hz,
                               kin_report, stage_metrics.get("dynamic_mapping", {}),
                               nakaoka_info, stage_metrics.get("performance"),
                               _stage_timings(stamps, kin_report, stage_metrics.get("dynamic_mapping", {})), windows,
                               plan_figures(stable, robot, off_feet) if planned else None)
    metrics["figures"] = [p.name for p in made]
    metrics["output_bag"] = "run_bag"
    return metrics


def _stage_timings(stamps: dict, kin: dict, dyn: dict) -> dict:
    """Wall time per stage from the orchestrator's event times, plus each node's own compute time."""
    out = {}
    pairs = [("startup", None, "ready"), ("replay", "replay_start", "replay_end"),
             ("kinematic_mapping_node", "replay_end", "kinematic_mapping"),
             ("dynamic_mapping_service", "kinematic_mapping", "dynamic_mapping"),
             ("performance", "performance_start", "performance_end"), ("total", None, "graph_stopped")]
    for name, a, b in pairs:
        if b in stamps and (a is None or a in stamps):
            out[name] = stamps[b] - (stamps[a] if a else 0.0)
    for k, v in (kin.get("timing_s") or {}).items():
        out[f"compute_{k}"] = v
    if "solve_time_s" in dyn:
        out["compute_dynamic_mapping"] = dyn["solve_time_s"]
    return out


def _strip(run, robot, human, clip_t, frames, info, out, render_robot_frames, image_strip, n: int = 6):
    joints = run["/robot/joint_states"]
    odom = run["/robot/odom"]
    odom_by = {to_seconds(o.header.stamp): o for o in odom}
    js_t = np.array([to_seconds(j.header.stamp) for j in joints])
    # The performance starts 0.5 s (controller settle) before clip time 0.
    t_end = min(js_t.max() - 0.5, clip_t[-1])
    times = np.linspace(0.0, max(t_end, 0.0), n)
    qs, humans = [], []
    index = None
    for tc in times:
        k = int(np.argmin(np.abs(js_t - (tc + 0.5))))
        js = joints[k]
        o = odom_by.get(js_t[k])
        if o is None:
            o = odom[min(range(len(odom)), key=lambda i: abs(to_seconds(odom[i].header.stamp) - js_t[k]))]
        if index is None:
            pos = {n_: i for i, n_ in enumerate(js.name)}
            index = [pos[n_] for n_ in robot.joint_names]
        p, q = o.pose.pose.position, o.pose.pose.orientation
        qs.append(np.concatenate([[p.x, p.y, p.z], [q.x, q.y, q.z, q.w], np.asarray(js.position)[index]]))
        humans.append(human[int(np.argmin(np.abs(clip_t - tc)))])
    bones = list(zip(info.bone_parent, info.bone_child))
    images = render_robot_frames(robot, qs)
    return image_strip(images, humans, bones, times, out / "strip.png", title=f"{info.clip_id}: robot (top) and actor (bottom)")
