"""How well a performance tracked its plan: one computation for the library run and the ROS node."""

from __future__ import annotations

import numpy as np


def tracking_figures(zmp_measured: np.ndarray, zmp_desired: np.ndarray, margin: np.ndarray,
                     joint_error: np.ndarray) -> dict:
    """Over the ticks with a measured ZMP (a foot loaded) and a margin: the fraction with the
    measured ZMP inside the support polygon, the smallest margin (m), the measured-vs-desired ZMP
    RMS (m); and the joint tracking RMS (rad) over every tick. Arrays: (N,2), (N,2), (N,), (N,nj)."""
    zm = np.asarray(zmp_measured, float).reshape(-1, 2)
    zd = np.asarray(zmp_desired, float).reshape(-1, 2)
    margin = np.asarray(margin, float)
    ok = np.isfinite(margin) & np.isfinite(zm).all(axis=1)
    err = np.linalg.norm(zm - zd, axis=1)
    q_err = np.asarray(joint_error, float)
    return {
        "zmp_in_support_fraction": float(np.mean(margin[ok] >= 0.0)) if ok.any() else 0.0,
        "zmp_min_margin_m": float(np.min(margin[ok])) if ok.any() else float("nan"),
        "zmp_rms_error_m": float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else float("nan"),
        "joint_tracking_rms_rad": float(np.sqrt(np.nanmean(q_err ** 2))) if q_err.size else float("nan"),
    }
