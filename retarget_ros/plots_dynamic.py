"""Plots of the dynamic mapping (matplotlib, Agg; files only).

* :func:`plot_com_zmp` - robot CoM and ZMP (desired, multibody of the output) over time, x and y
  (the paper's Fig. 6), optionally with the support-polygon margin.
* :func:`plot_pelvis_comparison` - pelvis x, y over time and the top view for the proposed
  mapping, the Nakaoka baseline and the scaled actor pelvis (the paper's Fig. 7).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import pyplot, save

plt = pyplot()


def _motion(m):
    return getattr(m, "motion", m)  # DynamicResult or RobotMotion


def plot_com_zmp(result, path, title: str | None = None, margin_m: np.ndarray | None = None,
                 first_s: float | None = None, actor_off_feet: list | None = None) -> Path:
    """Fig. 6: CoM x/y, desired ZMP and multibody ZMP vs time. ``result``: DynamicResult or a
    RobotMotion with com and zmp_planned filled. ``actor_off_feet``: the kinematic report's
    windows ([start s, end s, distance m]) where the actor is not on its feet alone, shaded."""
    m = _motion(result)
    if m.com is None:
        raise ValueError("motion has no CoM: run the dynamic mapping first")
    t = m.times
    sel = slice(None) if first_s is None else t <= first_s
    rows = 3 if margin_m is not None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.6 * rows + 0.6), sharex=True)
    for k, (ax, axis) in enumerate(zip(axes, "xy")):
        ax.plot(t[sel], m.zmp_desired.xy[sel, k], color="tab:blue", lw=1.2,
                label=f"desired ZMP ({m.zmp_desired.method or 'desired'})")
        if m.zmp_planned is not None:
            ax.plot(t[sel], m.zmp_planned.xy[sel, k], color="tab:red", lw=0.9, ls="--", label="ZMP (multibody, output)")
        ax.plot(t[sel], m.com[sel, k], color="k", lw=1.5, label="CoM (output)")
        # scale to the desired ZMP and the CoM: multibody spikes (jerky input) must not hide them
        ref = np.concatenate([m.zmp_desired.xy[sel, k], m.com[sel, k]])
        ref = ref[np.isfinite(ref)]
        if ref.size:
            lo, hi = ref.min(), ref.max()
            pad = 0.15 * max(hi - lo, 0.02)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{axis} [m]")
        ax.grid(alpha=0.3)
    for i, (start, end, _) in enumerate(actor_off_feet or ()):
        for ax in axes:
            ax.axvspan(start, end, color="tab:orange", alpha=0.15, lw=0,
                       label="actor not on its feet alone" if i == 0 and ax is axes[0] else None)
    axes[0].legend(loc="upper right", fontsize=8)
    if margin_m is not None:
        ax = axes[2]
        mm = np.asarray(margin_m)[sel] * 1e3
        ax.plot(t[sel], mm, color="tab:green", lw=1)
        fin = mm[np.isfinite(mm)]
        if fin.size:
            ax.set_ylim(max(fin.min(), -3 * max(fin.max(), 10.0)) - 5, fin.max() + 5)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_ylabel("ZMP margin [mm]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or f"CoM and ZMP of the robot motion '{m.clip}' ({m.robot})")
    return save(fig, path)


def plot_pelvis_comparison(proposed, nakaoka=None, actor_scaled: np.ndarray | None = None, path="pelvis.png",
                           title: str | None = None, first_s: float | None = 9.0) -> Path:
    """Fig. 7: pelvis x(t), y(t) and the xy path of the proposed mapping, the Nakaoka baseline and
    the scaled actor (default: ``proposed.actor_pelvis_scaled``), the first ``first_s`` seconds."""
    mp = _motion(proposed)
    mn = _motion(nakaoka) if nakaoka is not None else None
    actor = mp.actor_pelvis_scaled if actor_scaled is None else np.asarray(actor_scaled)
    t = mp.times
    sel = np.ones_like(t, bool) if first_s is None else t <= first_s
    series = [("proposed (projection ZMP)", mp.pelvis_position, "tab:red", "-")]
    if mn is not None:
        series.append(("Nakaoka et al. ZMP", mn.pelvis_position, "tab:blue", "--"))
    if actor is not None:
        series.append(("scaled actor (Eqs. 3-5)", actor, "k", ":"))
    fig = plt.figure(figsize=(12, 5.5))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.6, 1])
    ax_x, ax_y, ax_xy = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[:, 1])
    for label, p, color, ls in series:
        ax_x.plot(t[sel], p[sel, 0], color=color, ls=ls, lw=1.3, label=label)
        ax_y.plot(t[sel], p[sel, 1], color=color, ls=ls, lw=1.3, label=label)
        ax_xy.plot(p[sel, 0], p[sel, 1], color=color, ls=ls, lw=1.3, label=label)
    for ax, lab in ((ax_x, "pelvis x [m]"), (ax_y, "pelvis y [m]")):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    ax_y.set_xlabel("time [s]")
    ax_x.legend(fontsize=8, loc="best")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.grid(alpha=0.3)
    if actor is not None:
        def rms(p):
            return float(np.sqrt(np.mean(np.sum((p[sel, :2] - actor[sel, :2]) ** 2, axis=1))))
        txt = "\n".join(f"{lab.split(' (')[0]}: RMS to actor {rms(p) * 1e3:.1f} mm" for lab, p, _, _ in series[:-1])
        ax_xy.text(0.02, 0.02, txt, transform=ax_xy.transAxes, fontsize=8, va="bottom")
    fig.suptitle(title or f"Pelvis trajectories, '{mp.clip}' ({mp.robot})")
    return save(fig, path)


def main(argv=None) -> int:
    """``python -m retarget_ros.plots_dynamic MOTION.npz ROBOT OUT_DIR``: dynamic mapping of a
    kinematically mapped RobotMotion (npz) with the projection and the Nakaoka ZMP; writes
    fig6_com_zmp.png and fig7_pelvis.png and prints both summaries."""
    import argparse

    from .dynamic_mapping import DynamicOptions, map_dynamic
    from .robot_model import RobotModel
    from .robot_motion import RobotMotion
    from .support_polygon import motion_margin

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("motion")
    ap.add_argument("robot")
    ap.add_argument("out_dir")
    ap.add_argument("--first-s", type=float, default=9.0)
    ap.add_argument("--zmp-feedback", action="store_true")
    a = ap.parse_args(argv)
    robot = RobotModel.load(a.robot)
    motion = RobotMotion.load_npz(a.motion)
    res = {m: map_dynamic(motion, robot, DynamicOptions(zmp_method=m, zmp_feedback=a.zmp_feedback))
           for m in ("projection", "nakaoka")}
    for m, r in res.items():
        print(f"{m}: {r.summary()}")
    out = Path(a.out_dir)
    p = res["projection"]
    plot_com_zmp(p, out / "fig6_com_zmp.png", margin_m=motion_margin(p.motion, robot, p.motion.zmp_planned.xy))
    plot_pelvis_comparison(p, res["nakaoka"], path=out / "fig7_pelvis.png", first_s=a.first_s)
    print(f"wrote {out / 'fig6_com_zmp.png'} and {out / 'fig7_pelvis.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
