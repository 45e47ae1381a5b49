"""Landmarks, the simplified human model (paper Sec. II), its ZMP and the Eq. 1 fit.

Real files from RETARGET_DATA_DIR (default ../shared/data beside the checkout); those tests skip with a printed
reason when the data is absent. RMS figures are printed (run with -s to see them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from retarget_ros.config import real_data_dir
from retarget_ros.errors import InputError
from retarget_ros.human_model import (
    PARAM_NAMES, REQUIRED_LANDMARKS, REQUIRED_ROTATIONS, SEGMENTS, HumanModelParams, ModelGeometry, ModelKinematics,
    StreamingZmpEstimator, default_params, dynamics_terms, estimate_zmp, model_com, model_zmp, segment_inertias,
    segment_masses, segment_table,
)
from retarget_ros.human_skeleton import LANDMARK_NAMES, ROTATION_NAMES, HumanLandmarks, from_motion
from retarget_ros.motion import MocapMotion

G = 9.81


def _data_dir() -> Path:
    return real_data_dir() or Path("../shared/data")  # the latter only names what was looked for


def _need(rel: str) -> Path:
    d = _data_dir()
    if not (d / rel).is_file():
        reason = f"real data file {rel} not found in {d} (set RETARGET_DATA_DIR to the data folder)"
        print(f"SKIP: {reason}")
        pytest.skip(reason)
    return d / rel


_CACHE: dict = {}


def _load(rel: str):
    if rel not in _CACHE:
        from retarget_ros.importers import load_motion

        m = load_motion(_need(rel))
        _CACHE[rel] = (m, from_motion(m))
    return _CACHE[rel]


WALK = "forceplates/FunctionalWalk.c3d"
QTM = "forceplates/ezc3d_Qualisys.c3d"
SALSA = "dance/cmu_60_01_salsa.bvh"
MODERN = "dance/cmu_05_02_modern_dance.amc"


# ------------------------------------------------------------------------------------ landmarks
@pytest.mark.parametrize("rel,expected_set", [(WALK, "plug-in-gait"), (QTM, "qualisys"), (SALSA, "cmu-bvh-poser"),
                                              (MODERN, "cmu-asf")])
def test_landmarks_from_real_files(rel, expected_set):
    motion, lm = _load(rel)
    assert lm.marker_set == expected_set
    assert set(LANDMARK_NAMES) <= set(lm.positions) and set(ROTATION_NAMES) <= set(lm.rotations)
    assert lm.frame_count == motion.frame_count
    for name in LANDMARK_NAMES:
        assert np.isfinite(lm.point(name)).all(axis=1).mean() > 0.95, name
    for name in ROTATION_NAMES:
        R = lm.rotation(name)
        ok = np.isfinite(R).all(axis=(1, 2))
        assert ok.mean() > 0.95, name
        RtR = np.einsum("tji,tjk->tik", R[ok], R[ok])
        assert np.allclose(RtR, np.eye(3), atol=1e-6), name
        assert np.allclose(np.linalg.det(R[ok]), 1.0, atol=1e-6), name
    med = lambda a, b: float(np.nanmedian(np.linalg.norm(lm.point(a) - lm.point(b), axis=1)))  # noqa: E731
    H = lm.height_m
    for a, b, lo, hi in [("hip_l", "knee_l", 0.18, 0.30), ("knee_r", "ankle_r", 0.18, 0.30),
                         ("hip_l", "hip_r", 0.06, 0.14), ("pelvis", "thorax", 0.22, 0.40),
                         ("shoulder_l", "elbow_l", 0.11, 0.21), ("heel_l", "toe_l", 0.05, 0.17)]:
        assert lo * H < med(a, b) < hi * H, (a, b, med(a, b), H)
    # pelvis y points right -> left hip, z up; foot x along heel -> toe
    Rp = lm.rotation("pelvis")
    lr = lm.point("hip_l") - lm.point("hip_r")
    lr /= np.linalg.norm(lr, axis=1, keepdims=True)
    assert np.nanmedian(np.sum(Rp[:, :, 1] * lr, axis=1)) > 0.95
    assert np.nanmedian(Rp[:, 2, 2]) > 0.85
    ht = lm.point("toe_l") - lm.point("heel_l")
    # (skeletons: x runs heel -> toe base; the toe tip can bend)
    assert np.nanmedian(np.sum(lm.rotation("foot_l")[:, :, 0] * ht, axis=1) / np.linalg.norm(ht, axis=1)) > 0.95
    # thigh z along knee -> hip
    kh = lm.point("hip_r") - lm.point("knee_r")
    assert np.nanmedian(np.sum(lm.rotation("thigh_r")[:, :, 2] * kh, axis=1) / np.linalg.norm(kh, axis=1)) > 0.999
    print(f"\n{rel}: {lm.marker_set}, height {H:.2f} m ({lm.height_source}), mass {lm.mass_kg:.1f} kg "
          f"({lm.mass_source}), estimated: {', '.join(lm.estimated) or 'none'}")


def test_plug_in_gait_joint_centres_match_vicon_model_outputs():
    """FunctionalWalk carries Plug-in Gait's own joint centres (LFEO knee, LTIO ankle, LFEP hip)."""
    motion, lm = _load(WALK)
    pairs = [("knee_l", "LFEO", 0.02), ("knee_r", "RFEO", 0.02), ("ankle_l", "LTIO", 0.02), ("ankle_r", "RTIO", 0.02),
             ("hip_l", "LFEP", 0.03), ("hip_r", "RFEP", 0.03)]
    if not all(motion.has(p[1]) for p in pairs):
        pytest.skip("the importer dropped the Plug-in Gait model outputs")
    for ours, theirs, tol in pairs:
        d = np.linalg.norm(lm.point(ours) - motion.point(theirs), axis=1)
        print(f"{ours} vs Plug-in Gait {theirs}: median {np.nanmedian(d) * 1000:.1f} mm")
        assert np.nanmedian(d) < tol


def test_missing_upper_body_is_estimated_or_nan():
    motion, lm = _load(WALK)
    assert "head" in lm.estimated and "hip_l" not in lm.estimated
    lm2 = from_motion(motion, fill_missing_upper_body=False)
    assert np.isnan(lm2.point("head")).all() and np.isfinite(lm2.point("knee_l")).all()


def test_unknown_marker_set_names_missing_markers():
    m = MocapMotion(["LASI", "RASI", "FOO"], np.zeros((5, 3, 3)) + np.arange(3)[None, :, None], 100.0, source="x.c3d")
    with pytest.raises(InputError) as err:
        from_motion(m)
    assert "LKNE" in str(err.value) and "x.c3d" in str(err.value)
    j = MocapMotion(["a", "b"], np.zeros((5, 2, 3)), 100.0, kind="joints", source="y.bvh")
    with pytest.raises(InputError, match="skeleton not recognised"):
        from_motion(j)


# ------------------------------------------------------------------------------- synthetic poses
def _standing(T=240, rate=120.0, H=1.75, mass=70.0) -> HumanLandmarks:
    """An upright standing pose (x fwd, y left, z up), every segment frame identity."""
    p = {
        "pelvis": (0, 0, 0.93), "hip_l": (0, 0.09, 0.93), "hip_r": (0, -0.09, 0.93), "knee_l": (0.01, 0.09, 0.50),
        "knee_r": (0.01, -0.09, 0.50), "ankle_l": (0, 0.09, 0.08), "ankle_r": (0, -0.09, 0.08),
        "heel_l": (-0.06, 0.09, 0.03), "heel_r": (-0.06, -0.09, 0.03), "toe_l": (0.14, 0.10, 0.03),
        "toe_r": (0.14, -0.10, 0.03), "lumbar": (0, 0, 1.09), "thorax": (0.01, 0, 1.46), "neck": (0.01, 0, 1.55),
        "head": (0.02, 0, 1.63), "head_top": (0.02, 0, 1.75), "shoulder_l": (0, 0.18, 1.40),
        "shoulder_r": (0, -0.18, 1.40), "elbow_l": (0, 0.20, 1.11), "elbow_r": (0, -0.20, 1.11),
        "wrist_l": (0.02, 0.21, 0.85), "wrist_r": (0.02, -0.21, 0.85), "hand_l": (0.02, 0.21, 0.76),
        "hand_r": (0.02, -0.21, 0.76),
    }
    positions = {k: np.tile(np.array(v, float), (T, 1)) for k, v in p.items()}
    rotations = {k: np.tile(np.eye(3), (T, 1, 1)) for k in ROTATION_NAMES}
    return HumanLandmarks(rate, positions, rotations, "synthetic standing", "synthetic", (), H, mass)


def test_static_pose_zmp_is_com_ground_projection():
    lm = _standing()
    b = default_params(1.75, 70.0)
    z = model_zmp(lm, b, 70.0)
    com = model_com(lm, b, 70.0)
    assert z.method == "human-model" and z.frame_count == lm.frame_count
    assert np.max(np.abs(z.xy - com[:, :2])) < 1e-9
    # and the masses add up to the subject's (density = mass / initial volume)
    tab = segment_table(lm, b, 70.0)
    assert abs(sum(v["mass_kg"] for v in tab.values()) - 70.0) < 1e-9


def test_translating_body_zmp_matches_analytic():
    """Rigid sway x(t) = A sin(w t), y(t) = B sin(2 w t), z(t) = C sin(w t): p = c - z_c c'' / (g + z'').

    The differentiating filter is linear and symmetric: on a sinusoid of frequency f it returns the
    exact value times its gain g0(f) and the exact acceleration times g2(f) (both computed here from
    its coefficients), so the model must match the analytic ZMP of the filtered motion to round-off,
    and the raw analytic ZMP within the filter's passband droop."""
    from scipy.signal import savgol_coeffs

    from retarget_ros.human_model import SG_POLYORDER, sg_half_width

    lm = _standing(T=720)
    t = lm.times
    A, B, C, w = 0.05, 0.03, 0.01, 2 * np.pi * 0.4
    freqs = np.array([w, 2 * w, w])
    amp = np.array([A, B, C])
    shift = amp * np.sin(np.outer(t, freqs))
    acc = -amp * freqs ** 2 * np.sin(np.outer(t, freqs))
    static_com = model_com(lm, None, 70.0)[0]
    for k in lm.positions:
        lm.positions[k] = lm.positions[k] + shift
    b = default_params(1.75, 70.0)
    z = model_zmp(lm, b, 70.0)
    com = model_com(lm, b, 70.0)
    M = sg_half_width(lm.rate_hz, 4.0)
    k = np.arange(-M, M + 1) / lm.rate_hz
    gain = lambda d, om: abs(np.sum(savgol_coeffs(2 * M + 1, SG_POLYORDER, deriv=d, delta=1 / lm.rate_hz,  # noqa: E731
                                                  use="dot") * np.exp(1j * om * k))) / om ** d
    g0 = np.array([gain(0, f) for f in freqs])
    g2 = np.array([gain(2, f) for f in freqs])
    c_f = static_com + g0 * shift
    a_f = g2 * acc
    expected_filtered = c_f[:, :2] - c_f[:, 2:3] * a_f[:, :2] / (G + a_f[:, 2:3])
    expected = com[:, :2] - com[:, 2:3] * acc[:, :2] / (G + acc[:, 2:3])
    inner = slice(2 * M, -2 * M)
    err_f = np.abs(z.xy[inner] - expected_filtered[inner]).max()
    err = np.abs(z.xy[inner] - expected[inner]).max()
    swing = np.abs(expected - com[:, :2])[inner].max()
    print(f"\nanalytic sway: ZMP-CoM swing {swing * 1000:.0f} mm; error vs analytic {err * 1000:.2f} mm "
          f"(filter gain at 0.8 Hz {g2[1]:.4f}); vs filtered analytic {err_f * 1000:.1e} mm")
    assert err_f < 1e-6
    assert err < 0.03 * swing


def test_angular_momentum_rate_matches_analytic():
    """A segment swinging about a tilted axis, theta(t) = a sin(w t): dH/dt = I_e theta''."""
    T, rate = 400, 200.0
    t = np.arange(T) / rate
    a, w = 0.6, 2 * np.pi * 1.0
    th = a * np.sin(w * t)
    thd, thdd = a * w * np.cos(w * t), -a * w ** 2 * np.sin(w * t)
    e = np.array([0.3, 0.8, 0.2])
    e /= np.linalg.norm(e)
    K = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    R = np.eye(3) + np.sin(th)[:, None, None] * K + (1 - np.cos(th))[:, None, None] * (K @ K)
    Rd = thd[:, None, None] * (K @ R)
    Rdd = thdd[:, None, None] * (K @ R) + (thd ** 2)[:, None, None] * (K @ K @ R)
    com = np.zeros((T, 1, 3))
    _, _, _, Gx, Gy = dynamics_terms(com, com, R[:, None], Rd[:, None], Rdd[:, None], 0.0)
    inertia = np.array([0.3, 0.5, 0.1])  # principal moments along the segment's x, y, z
    hdot_x = Gx[:, 0] @ inertia
    hdot_y = Gy[:, 0] @ inertia
    # analytic: H = R I R^T w with w = thd e; dH/dt = d/dt(R I R^T) w + R I R^T w'
    Iw = np.einsum("tij,j,tkj->tik", R, inertia, R)
    Iwd = np.einsum("tij,j,tkj->tik", Rd, inertia, R) + np.einsum("tij,j,tkj->tik", R, inertia, Rd)
    hdot = np.einsum("tij,j->ti", Iwd, e) * thd[:, None] + np.einsum("tij,j->ti", Iw, e) * thdd[:, None]
    assert np.allclose(hdot_x, hdot[:, 0], atol=1e-9) and np.allclose(hdot_y, hdot[:, 1], atol=1e-9)


def test_streaming_equals_offline_inside_the_clip():
    motion, lm = _load(WALK)
    b = default_params(lm.height_m, lm.mass_kg)
    kin = ModelKinematics(lm)
    offline = kin.zmp(b)
    com = model_com(lm, b, lm.mass_kg)
    est = StreamingZmpEstimator(HumanModelParams(b, lm.mass_kg, lm.height_m), rate_hz=lm.rate_hz,
                                geometry=ModelGeometry.from_landmarks(lm))
    M = est.latency_frames
    assert M == kin.half_width and abs(est.latency_s - M / lm.rate_hz) < 1e-12
    got = 0
    for i in range(lm.frame_count):
        zmp, c = est.push(lm.frame(i), i / lm.rate_hz)
        if zmp is None:
            assert i < 2 * M
            continue
        k = i - M
        assert abs(est.output_time - k / lm.rate_hz) < 1e-9
        if 2 * M <= k < lm.frame_count - 2 * M:
            assert np.max(np.abs(zmp - offline[k])) < 1e-9 and np.max(np.abs(c - com[k])) < 1e-9
            got += 1
    assert got > lm.frame_count // 2
    print(f"\nstreaming latency {M} frames = {M / lm.rate_hz * 1000:.0f} ms at {lm.rate_hz:g} Hz")


def test_streaming_covers_every_frame_and_equals_offline_at_the_edges():
    """push_all + flush give one output per frame, in order, equal to the offline estimate on
    every frame: the first output catches up from frame 0 and flush gives the last M, with the
    offline filter's edge rule (savgol mode 'interp')."""
    motion, lm = _load(WALK)
    b = default_params(lm.height_m, lm.mass_kg)
    offline = ModelKinematics(lm).zmp(b)
    com = model_com(lm, b, lm.mass_kg)
    est = StreamingZmpEstimator(HumanModelParams(b, lm.mass_kg, lm.height_m), rate_hz=lm.rate_hz,
                                geometry=ModelGeometry.from_landmarks(lm))
    outs = [o for i in range(lm.frame_count) for o in est.push_all(lm.frame(i), i / lm.rate_hz)] + est.flush()
    times = np.array([t for t, _, _ in outs])
    np.testing.assert_allclose(times, np.arange(lm.frame_count) / lm.rate_hz, atol=1e-9)
    zmp = np.array([z for _, z, _ in outs])
    assert np.max(np.abs(zmp - offline)) < 1e-7
    assert np.max(np.abs(np.array([c for _, _, c in outs]) - com)) < 1e-9
    # self-calibrating (outputs wait for 30 frames), the catch-up still starts at frame 0
    est = StreamingZmpEstimator(HumanModelParams(b, lm.mass_kg, lm.height_m), rate_hz=lm.rate_hz)
    first = []
    for i in range(lm.frame_count):
        first = est.push_all(lm.frame(i), i / lm.rate_hz)
        if first:
            break
    assert i == est.calibration_frames - 1 and len(first) == i + 1 - est.latency_frames
    assert abs(first[0][0]) < 1e-12


def test_streaming_self_calibrates_and_infers_rate():
    _, lm = _load(QTM)
    est = StreamingZmpEstimator(default_params(lm.height_m, lm.mass_kg), lm.mass_kg)
    outs = [est.push(lm.frame(i), 10.0 + i / lm.rate_hz)[0] for i in range(lm.frame_count)]
    assert abs(est.rate_hz - lm.rate_hz) < 1e-6
    assert sum(o is not None for o in outs) > lm.frame_count // 2


def test_skeleton_zmp_with_defaults():
    for rel in (SALSA, MODERN):
        _, lm = _load(rel)
        z = estimate_zmp(lm)
        ok = np.isfinite(z.xy).all(axis=1)
        assert ok.mean() > 0.95
        feet = 0.25 * (lm.point("heel_l") + lm.point("toe_l") + lm.point("heel_r") + lm.point("toe_r"))[:, :2]
        assert np.nanmedian(np.linalg.norm(z.xy - feet, axis=1)) < 0.3


def test_masses_and_inertias_positive():
    _, lm = _load(QTM)
    geom = ModelGeometry.from_landmarks(lm)
    b = default_params(lm.height_m, lm.mass_kg)
    m = segment_masses(b, geom, 1000.0)
    inertia = segment_inertias(b, geom, 1000.0)
    assert (m > 0).all() and (inertia > 0).all() and len(m) == len(SEGMENTS)
    assert set(REQUIRED_LANDMARKS) <= set(LANDMARK_NAMES) and set(REQUIRED_ROTATIONS) <= set(ROTATION_NAMES)


# ------------------------------------------------------------------------------------------ fit
def _halves(motion, lm):
    from retarget_ros.human_fit import plate_frames

    idx = np.flatnonzero(plate_frames(motion, lm))
    first = np.arange(motion.frame_count) < idx[len(idx) // 2]
    return first, ~first


def test_fit_reduces_error_and_yaml_roundtrip(tmp_path):
    from retarget_ros.config import load_ros_params
    from retarget_ros.human_fit import fit_human_model, load_human_params, plot_fit, save_human_yaml

    motion, lm = _load(WALK)
    res = fit_human_model(motion, landmarks=lm)
    print(f"\n{res.summary()}")
    assert res.rms_after_mm < res.rms_before_mm
    assert res.fit_frames.sum() > 100
    y = save_human_yaml(tmp_path / "walk.yaml", res)
    p = load_human_params(y)
    assert np.allclose(p.b, res.b, atol=1e-6) and p.mass_kg == 60.0 and abs(p.height_m - 1.68) < 1e-9
    ros = load_ros_params(y)["human_model"]
    assert [ros[n] for n in PARAM_NAMES] == pytest.approx(list(res.b), abs=1e-6)
    png = plot_fit(res, tmp_path / "fit.png")
    assert png.stat().st_size > 10_000


def test_heldout_split_of_functional_walk():
    from retarget_ros.human_fit import evaluate_params, fit_human_model

    motion, lm = _load(WALK)
    first, second = _halves(motion, lm)
    for name, fit_on, test_on in (("first->second", first, second), ("second->first", second, first)):
        res = fit_human_model(motion, fit_on, landmarks=lm)
        ev = evaluate_params(motion, res.params, test_on, landmarks=lm)
        print(f"\nFunctionalWalk {name} half: fit {res.rms_before_mm:.1f} -> {res.rms_after_mm:.1f} mm; held-out "
              f"({ev['frames']} frames) default {ev['rms_default_mm']:.1f} mm, fitted {ev['rms_fitted_mm']:.1f} mm")
        assert ev["frames"] > 50
        assert ev["rms_fitted_mm"] < ev["rms_default_mm"]


def test_heldout_across_files():
    from retarget_ros.human_fit import evaluate_params, fit_human_model

    walk, lw = _load(WALK)
    qtm, lq = _load(QTM)
    for (ma, la, na), (mb, lb, nb) in (((walk, lw, "FunctionalWalk"), (qtm, lq, "ezc3d_Qualisys")),
                                       ((qtm, lq, "ezc3d_Qualisys"), (walk, lw, "FunctionalWalk"))):
        res = fit_human_model(ma, landmarks=la)
        ev = evaluate_params(mb, res.params, landmarks=lb)
        print(f"\nfit on {na} ({res.rms_before_mm:.1f} -> {res.rms_after_mm:.1f} mm), test on {nb} "
              f"({ev['frames']} frames): default {ev['rms_default_mm']:.1f} mm, fitted {ev['rms_fitted_mm']:.1f} mm")
        assert ev["rms_fitted_mm"] < ev["rms_default_mm"]


def test_fit_refuses_motion_without_plates():
    from retarget_ros.human_fit import fit_human_model

    motion, lm = _load(SALSA)
    with pytest.raises(InputError, match="force plates"):
        fit_human_model(motion, landmarks=lm)


def test_config_files_load():
    from retarget_ros.config import config_dir
    from retarget_ros.human_fit import load_human_params

    d = config_dir() / "humans"
    for name in ("default", "functional_walk"):
        p = load_human_params(d / f"{name}.yaml")
        assert p.b.shape == (len(PARAM_NAMES),)
    assert np.allclose(load_human_params(d / "default.yaml").scale, 1.0, atol=1e-5)


def test_batches_with_calibration_equal_the_whole_clip():
    """A streaming node computes landmarks on short batches: with the first call's calibration
    they are identical to the whole-clip landmarks."""
    for rel in (WALK, SALSA):
        motion, lm = _load(rel)
        cal = lm.extras["calibration"]
        worst = 0.0
        for a in range(0, min(motion.frame_count, 200), 5):
            part = from_motion(motion.slice(a, a + 5), calibration=cal)
            for n in LANDMARK_NAMES:
                worst = max(worst, float(np.nanmax(np.abs(part.point(n) - lm.point(n)[a:a + 5]))))
            assert part.height_m == lm.height_m and part.mass_kg == lm.mass_kg
        assert worst < 1e-9, (rel, worst)
    from_motion(motion.slice(0, 1))  # one frame, no calibration: must not fail
