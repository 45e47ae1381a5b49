"""Synthetic actor landmarks (HumanLandmarks-like) for the kinematic-mapping tests.

A walk of alternating steps (single support ``ss`` s, double support ``ds`` s, stride ``stride``
m, foot lift ``lift`` m) with arm swing. Landmark names and rotation conventions as
retarget_ros.human_skeleton (pelvis x fwd / y left / z up; feet x heel->toe, z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SyntheticLandmarks:
    positions: dict
    rotations: dict
    rate_hz: float
    source: str = "synthetic"


def _smooth(s):
    s = np.clip(s, 0, 1)
    return s * s * (3 - 2 * s)


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def walk(rate_hz=120.0, steps=4, ss=0.6, ds=0.2, stride=0.5, lift=0.08, hip_w=0.18, pelvis_h=0.93,
         heading=0.0, thigh=0.42, shank=0.42, ankle_h=0.08, start_ds=0.6, end_ds=0.6):
    """Returns (landmarks, zmp_xy (T,2), phases) with phases = list of (name, t0, t1)."""
    # timeline: start DS, then (SS right-swing / DS / SS left-swing / DS)...
    phases = [("double", 0.0, start_ds)]
    t = start_ds
    swing = "left"
    for i in range(steps):
        phases.append((f"swing_{swing}", t, t + ss))
        t += ss
        phases.append(("double", t, t + (ds if i < steps - 1 else end_ds)))
        t += ds if i < steps - 1 else end_ds
        swing = "right" if swing == "left" else "left"
    Ttot = t
    n = round(Ttot * rate_hz)
    tt = np.arange(n) / rate_hz
    foot_x = {"left": np.zeros(n), "right": np.zeros(n)}
    foot_z = {"left": np.zeros(n), "right": np.zeros(n)}
    pitch = {"left": np.zeros(n), "right": np.zeros(n)}
    cur = {"left": 0.0, "right": 0.0}
    first = True
    for name, a, b in phases:
        sel = (tt >= a) & (tt < b)
        if name.startswith("swing"):
            f = name.split("_")[1]
            s = (tt[sel] - a) / (b - a)
            d = stride / 2 if first else stride
            foot_x[f][sel] = cur[f] + d * _smooth(s)
            foot_z[f][sel] = lift * np.sin(np.pi * s) ** 2
            pitch[f][sel] = 0.3 * np.sin(2 * np.pi * s)
            other = "right" if f == "left" else "left"
            foot_x[other][sel] = cur[other]
            cur[f] += d
            first = False
        else:
            for f in ("left", "right"):
                foot_x[f][sel] = cur[f]
    # pelvis: x follows the mean of the feet smoothly; y sways toward the stance foot
    px = 0.5 * (foot_x["left"] + foot_x["right"])
    k = max(1, int(0.2 * rate_hz))
    px = np.convolve(np.pad(px, (k, k), mode="edge"), np.ones(2 * k + 1) / (2 * k + 1), mode="valid")
    sway = np.zeros(n)
    for name, a, b in phases:
        sel = (tt >= a) & (tt < b)
        if name == "swing_left":
            sway[sel] = -0.04 * np.sin(np.pi * (tt[sel] - a) / (b - a))
        elif name == "swing_right":
            sway[sel] = 0.04 * np.sin(np.pi * (tt[sel] - a) / (b - a))
    pz = pelvis_h - 0.02 * np.abs(sway) / 0.04
    Rh = _rot_z(heading)
    P, R = {}, {}

    def world(local):
        return local @ Rh.T

    pel = np.column_stack([px, sway, pz])
    P["pelvis"] = world(pel)
    R["pelvis"] = np.tile(Rh, (n, 1, 1))
    R["torso"] = np.array([Rh @ _rot_y(0.05 * np.sin(2 * np.pi * ti)) for ti in tt])
    R["head"] = R["torso"].copy()
    zmp = np.zeros((n, 2))
    for f, sgn, sfx in (("left", 1, "_l"), ("right", -1, "_r")):
        hip = pel + np.array([0, sgn * hip_w / 2, -0.0])
        ankle = np.column_stack([foot_x[f] - 0.05, np.full(n, sgn * hip_w / 2), foot_z[f] + ankle_h])
        heel = ankle + np.array([-0.05, 0, -ankle_h])
        toe = ankle + np.array([0.15, 0, -ankle_h])
        # pitch the foot around the ankle in swing
        for arr, off in ((heel, np.array([-0.05, 0, -ankle_h])), (toe, np.array([0.15, 0, -ankle_h]))):
            for i in np.flatnonzero(pitch[f] != 0):
                arr[i] = ankle[i] + _rot_y(pitch[f][i]) @ off
        # knee: 2-link planar IK in the x-z plane
        d = ankle - hip
        L = np.linalg.norm(d, axis=1)
        L = np.minimum(L, thigh + shank - 1e-6)
        a = np.arccos(np.clip((thigh ** 2 + L ** 2 - shank ** 2) / (2 * thigh * L), -1, 1))
        ang = np.arctan2(d[:, 0], -d[:, 2])
        knee = hip + np.column_stack([thigh * np.sin(ang + a), np.zeros(n), -thigh * np.cos(ang + a)])
        knee[:, 1] = hip[:, 1]
        P["hip" + sfx], P["knee" + sfx], P["ankle" + sfx] = world(hip), world(knee), world(ankle)
        P["heel" + sfx], P["toe" + sfx] = world(heel), world(toe)
        R["foot" + sfx] = np.array([Rh @ _rot_y(p) for p in pitch[f]])
        shoulder = pel + np.array([0, sgn * 0.18, 0.45])
        swing_a = -sgn * 0.3 * np.sin(2 * np.pi * tt / (2 * (ss + ds)))
        elbow = shoulder + np.column_stack([0.28 * np.sin(swing_a), np.zeros(n), -0.28 * np.cos(swing_a)])
        wrist = elbow + np.column_stack([0.26 * np.sin(swing_a + 0.5), np.zeros(n), -0.26 * np.cos(swing_a + 0.5)])
        P["shoulder" + sfx], P["elbow" + sfx], P["wrist" + sfx] = world(shoulder), world(elbow), world(wrist)
        P["hand" + sfx] = world(wrist + np.array([0, 0, -0.08]))
        R["hand" + sfx] = R["torso"].copy()
    for nme in ("lumbar", "thorax", "neck", "head", "head_top"):
        P[nme] = world(pel + np.array([0, 0, {"lumbar": 0.1, "thorax": 0.3, "neck": 0.5, "head": 0.6, "head_top": 0.7}[nme]]))
    # human ZMP: in single support on the stance foot, in double support sliding between them
    sole = {f: 0.5 * (P["heel" + s] + P["toe" + s])[:, :2] for f, s in (("left", "_l"), ("right", "_r"))}
    for name, a, b in phases:
        sel = (tt >= a) & (tt < b)
        if name == "swing_left":
            zmp[sel] = sole["right"][sel]
        elif name == "swing_right":
            zmp[sel] = sole["left"][sel]
        else:
            s = _smooth((tt[sel] - a) / (b - a))
            zmp[sel] = 0.5 * (sole["left"][sel] + sole["right"][sel]) + 0.01 * (s[:, None] - 0.5)
    return SyntheticLandmarks(P, R, rate_hz), zmp, phases
