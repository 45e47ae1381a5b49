"""Report figures of a converted clip (shared by ``convert`` and the graph's ``demo``):

* fig2_human_zmp_force_plates.png: simplified-model ZMP against force plates (paper Fig. 2)
* fig5_zmp_footprints.png: human and robot ZMP with footprints (Fig. 5)
* fig6_com_zmp.png: robot CoM and ZMP over time (Fig. 6)
* fig7_pelvis.png: pelvis of the proposed mapping, Nakaoka's baseline and the scaled actor (Fig. 7)
* performance.png: measured ZMP in simulation against the desired one, support margin
* strip.png: the robot in MuJoCo beside the human skeleton at a few instants
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .figures import pyplot, save
from .footprint import FEET


def _plt():
    return pyplot()


def human_footprints(landmarks):
    """The actor's stances (support detection of the kinematic mapping on the actor's feet)."""
    from .kinematic_mapping import extract_actor
    from .support_phases import detect_support

    lower, _upper, rate = extract_actor(landmarks)
    return detect_support(lower.sole_pos, lower.foot_R, rate, contact_points=lower.contact_points)


def _rect(ax, position, yaw, length, width, **kw):
    c, s = np.cos(yaw), np.sin(yaw)
    corners = np.array([[length / 2, width / 2], [-length / 2, width / 2], [-length / 2, -width / 2], [length / 2, -width / 2],
                        [length / 2, width / 2]])
    R = np.array([[c, -s], [s, c]])
    pts = corners @ R.T + np.asarray(position)[:2]
    ax.plot(pts[:, 0], pts[:, 1], **kw)


def plot_zmp_footprints(human_zmp_xy, human_support, robot_motion, robot_foot_size, path, human_foot_size=(0.24, 0.09),
                        title: str = "") -> Path:
    """Fig. 5: left the actor (ZMP from the simplified model, footprints), right the robot."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    ax = axes[0]
    if human_support is not None:
        for fp in human_support.footprints:
            _rect(ax, fp.position, fp.yaw, *human_foot_size, color="tab:blue" if fp.foot == "left" else "tab:red", lw=1)
    ax.plot(human_zmp_xy[:, 0], human_zmp_xy[:, 1], "k-", lw=0.8, label="human ZMP (simplified model)")
    ax.set_title("actor")
    ax = axes[1]
    for fp in robot_motion.footprints:
        _rect(ax, fp.position, fp.yaw, *robot_foot_size, color="tab:blue" if fp.foot == "left" else "tab:red", lw=1)
    ax.plot(robot_motion.zmp_desired.xy[:, 0], robot_motion.zmp_desired.xy[:, 1], "k-", lw=0.8, label="desired ZMP (Eq. 6)")
    if robot_motion.zmp_planned is not None:
        ax.plot(robot_motion.zmp_planned.xy[:, 0], robot_motion.zmp_planned.xy[:, 1], "g-", lw=0.6, alpha=0.7,
                label="multibody ZMP of the output")
    ax.set_title(f"robot ({robot_motion.robot})")
    _limit_to(axes[0], [fp.position for fp in (human_support.footprints if human_support else [])], human_zmp_xy)
    _limit_to(axes[1], [fp.position for fp in robot_motion.footprints], robot_motion.zmp_desired.xy)
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(title or "ZMP and footprints (left foot blue, right red)")
    return save(fig, path)


def _limit_to(ax, footprint_positions, xy, pad: float = 0.25) -> None:
    """Axes around the footprints and the bulk of the ZMP: a spike must not squash the picture."""
    pts = [np.asarray(p)[:2] for p in footprint_positions]
    xy = np.asarray(xy)[np.isfinite(xy).all(axis=1)]
    if len(xy):
        pts += [np.percentile(xy, 1, axis=0), np.percentile(xy, 99, axis=0)]
    if not pts:
        return
    pts = np.array(pts)
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


def plot_force_plate_zmp(t, model_xy, plate_xy, path, title: str = "", comparable=None) -> Path:
    """Fig. 2: x and y of the model ZMP and the force-plate ZMP, where the plates are loaded.

    ``comparable`` (T,) bool, if known: frames where every foot on the ground is on a plate (only
    there is the plates' COP the whole-body ZMP; human_fit.plate_frames); the RMS in the title is
    taken over those, else over every loaded frame (and says so)."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    loaded = np.isfinite(plate_xy).all(axis=1)
    err = np.linalg.norm(model_xy - plate_xy, axis=1)
    ok = loaded & np.isfinite(err)
    where = "while the plates are loaded, a foot off them included"
    if comparable is not None:
        ok &= np.asarray(comparable, bool)
        where = "where every foot on the ground is on a plate"
    rms = float(np.sqrt(np.mean(err[ok] ** 2))) * 1000 if ok.any() else float("nan")
    for k, ax in enumerate(axes):
        ax.plot(t, np.where(loaded, plate_xy[:, k], np.nan), "k-", label="force plates")
        ax.plot(t, model_xy[:, k], "tab:orange", label="simplified human model")
        ax.set_ylabel("xy"[k] + " (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time (s)")
    fig.suptitle(title or f"human ZMP: model against force plates (RMS {rms:.0f} mm {where})")
    return save(fig, path)


def plot_performance(t, zmp_measured, zmp_desired, margin, path, title: str = "") -> Path:
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for k in range(2):
        axes[k].plot(t, zmp_desired[:, k], "k-", lw=1, label="desired")
        axes[k].plot(t, zmp_measured[:, k], "tab:green", lw=0.8, label="measured (foot F/T, MuJoCo)")
        axes[k].set_ylabel(f"ZMP {'xy'[k]} (m)")
        axes[k].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[2].plot(t, np.asarray(margin) * 1000, "tab:purple", lw=0.8)
    axes[2].axhline(0, color="r", lw=0.8)
    axes[2].set_ylabel("support margin (mm)")
    axes[2].set_xlabel("time (s)")
    axes[2].grid(alpha=0.3)
    fig.suptitle(title or "performance in simulation under the balance controllers")
    return save(fig, path)


def render_robot_frames(robot, q_full_list, width=320, height=320) -> list[np.ndarray]:
    """MuJoCo offscreen images of the robot at the given configurations (EGL by default)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from .sim.mujoco_robot import SimRobot

    sim = SimRobot(robot, 100.0)
    images = []
    try:
        for q in q_full_list:
            sim.reset(q)
            images.append(sim.render(width, height))
    finally:
        sim.close()
    return images


def image_strip(robot_images, human_points, bones, times, path, title: str = "") -> Path:
    """Top row: the robot (MuJoCo); bottom row: the actor's skeleton at the same clip times."""
    plt = _plt()
    n = len(robot_images)
    fig = plt.figure(figsize=(2.6 * n, 5.6))
    for i in range(n):
        ax = fig.add_subplot(2, n, i + 1)
        ax.imshow(robot_images[i])
        ax.set_axis_off()
        ax.set_title(f"t = {times[i]:.1f} s", fontsize=9)
        ax3 = fig.add_subplot(2, n, n + i + 1, projection="3d")
        p = human_points[i]
        for a, b in bones:
            if np.isfinite(p[[a, b]]).all():
                ax3.plot(*p[[a, b]].T, color="tab:blue", lw=1.5)
        c = np.nanmean(p, axis=0)
        for k, lim in enumerate((ax3.set_xlim, ax3.set_ylim)):
            lim(c[k] - 0.9, c[k] + 0.9)
        ax3.set_zlim(0, 1.9)
        ax3.view_init(elev=10, azim=-30)
        ax3.set_axis_off()
    fig.suptitle(title or "robot (top) imitating the actor (bottom)")
    return save(fig, path, dpi=100)


def clip_plots(result, out_dir: Path) -> list[Path]:
    """Every figure of a library-path ClipResult (``retarget-ros convert``)."""
    from .plots_dynamic import plot_com_zmp, plot_pelvis_comparison

    out_dir = Path(out_dir)
    robot_foot = _foot_size(result.robot)
    made = []
    support = getattr(result.kinematic, "support", None)
    made.append(plot_zmp_footprints(result.human_zmp.xy, support, result.dynamic.motion, robot_foot,
                                    out_dir / "fig5_zmp_footprints.png", title=f"{result.clip}: ZMP and footprints"))
    made.append(plot_com_zmp(result.dynamic, out_dir / "fig6_com_zmp.png", title=f"{result.clip}: robot CoM and ZMP",
                             actor_off_feet=result.kinematic.report.actor_off_feet_windows))
    made.append(plot_pelvis_comparison(result.dynamic, result.nakaoka, path=out_dir / "fig7_pelvis.png",
                                       title=f"{result.clip}: pelvis, proposed vs Nakaoka vs scaled actor"))
    if result.motion.has_force_plates:
        from .human_fit import plate_frames

        cop = result.motion.net_cop()[:, :2]
        made.append(plot_force_plate_zmp(result.motion.times, result.human_zmp.xy[: len(cop)], cop,
                                         out_dir / "fig2_human_zmp_force_plates.png",
                                         comparable=plate_frames(result.motion, result.landmarks)))
    perf = result.performance
    if perf is not None and perf.series:
        s = perf.series
        made.append(plot_performance(s["t"], s["zmp_measured"], s["zmp_desired"], s["margin"], out_dir / "performance.png"))
    return made


def _foot_size(robot_name: str):
    from .robot_model import RobotModel

    r = RobotModel.load(robot_name)
    return (r.foot_length, r.foot_width)


__all__ = ["plot_zmp_footprints", "plot_force_plate_zmp", "plot_performance", "image_strip", "render_robot_frames",
           "clip_plots", "human_footprints", "FEET"]
