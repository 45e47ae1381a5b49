"""Mocap importers on the real files in the shared data folder and on small broken files.

Data: $RETARGET_DATA_DIR, else ../shared/data beside the repository (see its README.md for the
measured facts these tests check). Tests needing a missing file are skipped with the reason.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from retarget_ros.errors import InputError
from retarget_ros.importers import load_motion
from retarget_ros.importers.gaps import fill_gaps, runs
from retarget_ros.motion import MocapMotion

REPO = Path(__file__).resolve().parent.parent
G = 9.80665


@pytest.fixture(scope="session")
def data_dir() -> Path:
    env = os.environ.get("RETARGET_DATA_DIR")
    d = Path(env) if env else REPO.parent / "shared" / "data"
    if not d.is_dir():
        reason = f"mocap data folder not found: {d} (set RETARGET_DATA_DIR)"
        print(reason)
        pytest.skip(reason)
    return d


def _need(data_dir: Path, rel: str) -> Path:
    p = data_dir / rel
    if not p.is_file():
        reason = f"data file missing: {p}"
        print(reason)
        pytest.skip(reason)
    return p


_CACHE: dict[str, tuple[MocapMotion, float]] = {}


def _load_timed(path: Path, **kw) -> tuple[MocapMotion, float]:
    key = f"{path}|{sorted(kw.items())}"
    if key not in _CACHE:
        t0 = time.perf_counter()
        m = load_motion(path, **kw)
        _CACHE[key] = (m, time.perf_counter() - t0)
    return _CACHE[key]


@pytest.fixture(scope="session")
def walk(data_dir):
    return _load_timed(_need(data_dir, "forceplates/FunctionalWalk.c3d"), require_force_plates=True)


@pytest.fixture(scope="session")
def qualisys(data_dir):
    return _load_timed(_need(data_dir, "forceplates/ezc3d_Qualisys.c3d"), require_force_plates=True)


@pytest.fixture(scope="session")
def salsa(data_dir):
    return _load_timed(_need(data_dir, "dance/cmu_60_01_salsa.bvh"))


@pytest.fixture(scope="session")
def modern(data_dir):
    _need(data_dir, "dance/cmu_05_modern_dance.asf")
    return _load_timed(_need(data_dir, "dance/cmu_05_02_modern_dance.amc"))


# ------------------------------------------------------------------------------------------------
# helpers
def _c3d_events(path: Path) -> list[tuple[float, str, str]]:
    """(time from the first frame s, side, label) of the C3D EVENT group, sorted."""
    import ezc3d

    c = ezc3d.c3d(str(path))
    ev = c["parameters"]["EVENT"]
    times = np.asarray(ev["TIMES"]["value"], dtype=float)
    times = times.reshape(-1, 2)[:, 1] if times.ndim == 1 else times[1]
    t0 = c["header"]["points"]["first_frame"] / c["header"]["points"]["frame_rate"]
    labels = [str(x) for x in ev["LABELS"]["value"]]
    contexts = [str(x) for x in ev["CONTEXTS"]["value"]] if "CONTEXTS" in ev.keys() else [""] * len(labels)
    out = []
    for t, side, lab in zip(times, contexts, labels):
        if lab.upper() in ("LHS", "RHS", "LTO", "RTO"):  # Qualisys-style
            side = "Left" if lab[0] == "L" else "Right"
            lab = "Foot Strike" if lab[1:] == "HS" else "Foot Off"
        out.append((float(t - t0), side, lab))
    return sorted(out)


def _single_support_windows(events) -> list[tuple[str, float, float]]:
    """(stance side 'L'/'R', start, end): from one foot's Foot Off to the same foot's next Foot Strike."""
    out = []
    for i, (t, side, lab) in enumerate(events):
        if lab != "Foot Off":
            continue
        nxt = [e for e in events[i + 1:] if e[1] == side and e[2] == "Foot Strike"]
        if nxt:
            out.append(("R" if side == "Left" else "L", t, nxt[0][0]))
    return out


def _on_plates(m: MocapMotion, sel: np.ndarray) -> bool:
    """Exactly one plate loaded in every selected frame (the whole body weight is measured)."""
    n_loaded = sum(p.loaded().astype(int) for p in m.force_plates)
    return bool(np.all(n_loaded[sel] == 1))


def _outside_distance(pt: np.ndarray, outline: np.ndarray) -> float:
    """Signed distance of a 2-D point outside a convex outline (negative inside)."""
    hull = ConvexHull(outline)
    return float(np.max(hull.equations[:, :2] @ pt + hull.equations[:, 2]))


def _pig_foot_outline(m: MocapMotion, side: str, i: int) -> np.ndarray:
    """Ground outline of a Plug-in Gait foot (HEE, TOE, ANK): the three markers, the ankle mirrored
    across the heel-toe line (medial side) and the toe marker widened by the ankle's lateral offset
    (forefoot width), in the xy plane. Three markers alone make a sliver narrower than the foot."""
    h, t, a = (m.point(side + n)[i, :2] for n in ("HEE", "TOE", "ANK"))
    axis = (t - h) / np.linalg.norm(t - h)
    normal = np.array([-axis[1], axis[0]])
    lateral = float((a - h) @ normal)
    a_med = a - 2 * lateral * normal
    return np.array([h, t, a, a_med, t + lateral * normal, t - lateral * normal])


def _floor_and_lowest(m: MocapMotion):
    z = m.positions[..., 2]
    return float(np.nanmin(z)), np.array(m.point_names)[np.nanargmin(z, axis=1)]


# ------------------------------------------------------------------------------------------------
# FunctionalWalk.c3d (BTK): markers, force plates, body weight, centre of pressure
def test_walk_loads_markers_plates_and_subject(walk):
    m, seconds = walk
    assert seconds < 3.0, f"import took {seconds:.2f} s"
    assert m.kind == "markers" and m.rate_hz == 120.0 and m.frame_count == 438
    assert m.terms == "BTKData sample (Biomechanical ToolKit), BSD-3"
    assert m.source.endswith("FunctionalWalk.c3d")
    assert m.subject_mass_kg == pytest.approx(60.0)
    assert 1.4 <= m.subject_height_m <= 2.0  # PROCESSING:Height 1680 mm
    assert m.has("LASI", "RASI", "LPSI", "RPSI", "LHEE", "LTOE", "LANK", "RHEE", "RTOE", "RANK")
    # model outputs, unlabelled and never-seen points are dropped and reported
    for gone in ("LHipAngles", "LGroundReactionForce", "LAnklePower", "#", "LFHD", "C7"):
        assert gone not in m.point_names
    text = "\n".join(m.warnings)
    assert "LHipAngles" in text and "#" in text and "LFHD" in text
    assert len(m.force_plates) == 3
    # metres, z up: pelvis ~0.9 m high, heels near the floor, walking along +x
    assert 0.7 < np.nanmedian(m.point("LASI")[:, 2]) < 1.1
    assert np.nanmin(m.point("LHEE")[:, 2]) < 0.1
    assert m.point("LASI")[-1, 0] - m.point("LASI")[0, 0] > 3.0
    for p in m.force_plates:
        assert p.corners.shape == (4, 3) and np.allclose(p.corners[:, 2], 0.0, atol=0.01)
        # ground reaction on the body: vertical force up while loaded
        assert np.nanmax(p.force[:, 2]) > 500.0 and np.nanmin(p.force[:, 2]) > -50.0
        assert np.all(np.isnan(p.cop[~p.loaded()]))


def test_walk_net_cop_spans_the_footfalls(walk):
    m, _ = walk
    cop = m.net_cop()
    ok = np.flatnonzero(np.isfinite(cop[:, 0]))
    # README: net COP continuous from 1.06 to 2.76 s
    assert abs(ok[0] / m.rate_hz - 1.06) < 0.02 and abs(ok[-1] / m.rate_hz - 2.76) < 0.02
    assert len(ok) == ok[-1] - ok[0] + 1


def test_walk_vertical_force_matches_body_weight(walk, data_dir):
    m, _ = walk
    weight = m.subject_mass_kg * G  # PROCESSING:Bodymass of the file
    fz = sum(p.force[:, 2] for p in m.force_plates)
    t = m.times
    windows = _single_support_windows(_c3d_events(data_dir / "forceplates/FunctionalWalk.c3d"))
    used = []
    for side, a, b in windows:
        sel = (t > a + 1.0 / m.rate_hz) & (t < b - 1.0 / m.rate_hz)
        if sel.sum() > 10 and _on_plates(m, sel):
            used.append(sel)
    assert len(used) >= 2, f"single-support windows fully on plates: {len(used)}"
    single = np.concatenate([fz[s] for s in used])
    ratio = single.mean() / weight
    print(f"single support: mean total Fz {single.mean():.1f} N = {ratio:.3f} x body weight {weight:.1f} N")
    assert abs(ratio - 1.0) < 0.05
    # a whole stride on the plates (R strike 1.592 s -> next R strike 2.650 s): impulse = weight
    stride = (t >= 1.592) & (t < 2.650)
    ratio_stride = fz[stride].mean() / weight
    print(f"stride: mean total Fz {fz[stride].mean():.1f} N = {ratio_stride:.3f} x body weight")
    assert abs(ratio_stride - 1.0) < 0.02


def test_walk_cop_inside_stance_foot(walk, data_dir):
    m, _ = walk
    cop = m.net_cop()
    t = m.times
    checked = 0
    for side, a, b in _single_support_windows(_c3d_events(data_dir / "forceplates/FunctionalWalk.c3d")):
        sel = np.flatnonzero((t > a + 1.0 / m.rate_hz) & (t < b - 1.0 / m.rate_hz))
        if len(sel) < 10 or not _on_plates(m, sel):
            continue
        for i in sel:
            d = _outside_distance(cop[i, :2], _pig_foot_outline(m, side, i))
            assert d <= 0.01, f"t={t[i]:.3f} s: COP {100 * d:.1f} cm outside the {side} foot"
            checked += 1
    assert checked > 80  # three single-support windows of ~0.4 s at 120 Hz


def test_qualisys_cop_inside_stance_foot(qualisys, data_dir):
    m, seconds = qualisys
    assert seconds < 3.0
    assert m.rate_hz == 200.0 and m.frame_count == 340 and len(m.force_plates) == 2
    assert m.terms == "pyomeca/ezc3d test file, MIT"
    assert m.has("L_HDF", "R_HDF", "L_FCC", "L_FM1", "L_FM5")
    head = np.nanmedian(m.point("L_HDF")[:, 2])
    assert 1.4 <= head + 0.05 <= 2.0  # subject height from the front-head marker (+ a few cm)
    cop = m.net_cop()
    t = m.times
    checked = 0
    for side, a, b in _single_support_windows(_c3d_events(data_dir / "forceplates/ezc3d_Qualisys.c3d")):
        sel = np.flatnonzero((t > a + 0.01) & (t < b - 0.01))
        if len(sel) < 10 or not _on_plates(m, sel):
            continue
        for i in sel:
            outline = np.array([m.point(f"{side}_{n}")[i, :2] for n in ("FCC", "FM1", "FM5", "FAL", "TAM")])
            d = _outside_distance(cop[i, :2], outline)
            assert d <= 0.01, f"t={t[i]:.3f} s: COP {100 * d:.1f} cm outside the {side} foot"
            checked += 1
    assert checked > 100


def test_walk_read_as_metres_says_wrong_units(data_dir):
    path = _need(data_dir, "forceplates/FunctionalWalk.c3d")
    with pytest.raises(InputError) as err:
        load_motion(path, units="m")
    msg = str(err.value)
    assert "FunctionalWalk.c3d" in msg and "wrong units" in msg and "units='mm'" in msg


# ------------------------------------------------------------------------------------------------
# dances
def test_salsa_bvh(salsa):
    m, seconds = salsa
    assert seconds < 3.0, f"import took {seconds:.2f} s"
    assert m.frame_count == 2242 and m.rate_hz == 120.0 and m.kind == "joints"
    assert m.terms.startswith("CMU Graphics Lab Motion Capture Database")
    assert m.point_names[:5] == ["hip", "abdomen", "chest", "neck", "head"]
    assert m.has("lThigh", "lShin", "lFoot", "lFoot_end", "rFoot_end", "leftEye_end")
    assert ("lShin", "lFoot") in m.bones and ("lFoot", "lFoot_end") in m.bones
    assert np.isfinite(m.positions).all()
    floor, lowest = _floor_and_lowest(m)
    # README: generic skeleton about 0.8x human size (thigh 0.29 m, shank 0.36 m), so the head
    # joint stands about 1.1 m high, not 1.4-1.9 m.
    head = np.median(m.point("head")[:, 2]) - floor
    assert 0.9 <= head <= 1.4, head
    thigh = np.linalg.norm(m.point("lShin") - m.point("lThigh"), axis=1)
    assert np.allclose(thigh, 0.29, atol=0.01)
    feet = [n for n in m.point_names if "Foot" in n]
    assert min(np.min(m.point(n)[:, 2]) for n in feet) - floor < 0.03
    assert np.mean(np.isin(lowest, feet)) > 0.95  # the lowest point is a foot
    # REP-103 at frame 0: left hip at +y of the right one, toes ahead (+x) of the ankles
    assert m.point("lThigh")[0, 1] > m.point("rThigh")[0, 1]
    assert m.point("lFoot_end")[0, 0] > m.point("lFoot")[0, 0]
    assert m.point("rFoot_end")[0, 0] > m.point("rFoot")[0, 0]


def test_modern_dance_asf_amc(modern):
    m, seconds = modern
    assert seconds < 3.0, f"import took {seconds:.2f} s"
    assert m.frame_count == 1123 and m.rate_hz == 120.0 and m.kind == "joints"
    assert m.terms.startswith("CMU Graphics Lab Motion Capture Database")
    for n in ("root", "lfemur", "ltibia", "lfoot", "ltoes", "ltoes_end", "rtoes_end", "head", "head_end"):
        assert m.has(n), n
    assert ("ltibia", "lfoot") in m.bones and ("ltoes", "ltoes_end") in m.bones
    floor, lowest = _floor_and_lowest(m)
    head = np.median(m.point("head_end")[:, 2]) - floor
    assert 1.4 <= head <= 1.9, head
    hips = np.median(m.point("root")[:, 2]) - floor
    assert abs(hips - 0.94) < 0.08, hips  # README: hips 0.94 m
    feet = [n for n in m.point_names if n[1:] in ("foot", "toes", "toes_end")]
    assert min(np.min(m.point(n)[:, 2]) for n in feet) - floor < 0.03
    assert np.mean(np.isin(lowest, feet)) > 0.95
    thigh = np.linalg.norm(m.point("ltibia") - m.point("lfemur"), axis=1)
    assert np.ptp(thigh) < 1e-9 and 0.3 < thigh[0] < 0.45  # 6.577 units x 0.056444 m
    assert m.point("lfemur")[0, 1] > m.point("rfemur")[0, 1]


def test_bvh_units_override_wrong(data_dir):
    path = _need(data_dir, "dance/cmu_60_01_salsa.bvh")
    with pytest.raises(InputError, match="wrong units"):
        load_motion(path, units="mm")


# ------------------------------------------------------------------------------------------------
# synthetic files
_TINY_HIERARCHY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 0.1 0 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT LeftLeg
    {
      OFFSET 0 -0.45 0
      CHANNELS 3 Yrotation Zrotation Xrotation
      End Site
      {
        OFFSET 0 -0.45 0
      }
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -0.1 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT RightLeg
    {
      OFFSET 0 -0.45 0
      CHANNELS 1 Xrotation
      End Site
      {
        OFFSET 0 -0.45 0
      }
    }
  }
  JOINT Head
  {
    OFFSET 0 0.7 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 0.2 0
    }
  }
}
"""
_TINY_CHANNELS = 6 + 3 + 3 + 3 + 1 + 3


def _tiny_bvh(tmp_path: Path, frames: np.ndarray, name="tiny.bvh", header=_TINY_HIERARCHY) -> Path:
    body = "\n".join(" ".join(f"{v:.6f}" if np.isfinite(v) else "nan" for v in row) for row in frames)
    p = tmp_path / name
    p.write_text(header + f"MOTION\nFrames: {len(frames)}\nFrame Time: 0.01\n" + body + "\n")
    return p


def test_bvh_forward_kinematics_any_channel_order(tmp_path):
    rng = np.random.default_rng(1)
    frames = rng.uniform(-60, 60, size=(4, _TINY_CHANNELS))
    frames[:, :3] = rng.uniform(-0.5, 0.5, size=(4, 3)) + [0, 0.95, 0]
    m = load_motion(_tiny_bvh(tmp_path, frames))
    assert m.point_names == ["Hips", "LeftUpLeg", "LeftLeg", "LeftLeg_end", "RightUpLeg", "RightLeg",
                             "RightLeg_end", "Head", "Head_end"]
    # reference: scipy intrinsic Euler angles in the listed channel order, file (Y-up) axes
    def rot(order, angles):
        return Rotation.from_euler(order, angles, degrees=True).as_matrix()

    to_world = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float)  # (x,y,z)file -> (z,x,y)
    for f in range(4):
        v = frames[f]
        r_hips = rot("ZXY", v[3:6])
        r_lul = r_hips @ rot("XYZ", v[6:9])
        r_ll = r_lul @ rot("YZX", v[9:12])
        r_rul = r_hips @ rot("ZYX", v[12:15])
        r_rl = r_rul @ rot("X", v[15:16])
        hips = v[:3]
        ll = hips + r_hips @ [0.1, 0, 0] + r_lul @ [0, -0.45, 0]
        ll_end = ll + r_ll @ [0, -0.45, 0]
        rl = hips + r_hips @ [-0.1, 0, 0] + r_rul @ [0, -0.45, 0]
        rl_end = rl + r_rl @ [0, -0.45, 0]
        want = {"Hips": hips, "LeftLeg": ll, "LeftLeg_end": ll_end, "RightLeg": rl, "RightLeg_end": rl_end}
        # the importer also yaws the whole motion about z (facing +x at frame 0): compare distances
        # and heights, which that yaw keeps
        for a in want:
            assert m.point(a)[f, 2] == pytest.approx((to_world @ want[a])[2], abs=1e-6)
            for b in want:
                d_want = np.linalg.norm(want[a] - want[b])
                d_got = np.linalg.norm(m.point(a)[f] - m.point(b)[f])
                assert d_got == pytest.approx(d_want, abs=1e-6)


def test_bvh_rest_pose_axes(tmp_path):
    frames = np.zeros((2, _TINY_CHANNELS))
    frames[:, 1] = 0.9
    m = load_motion(_tiny_bvh(tmp_path, frames))
    assert m.point("Head_end")[0, 2] == pytest.approx(1.8)
    assert m.point("LeftLeg_end")[0, 2] == pytest.approx(0.0)
    assert m.point("LeftUpLeg")[0, 1] == pytest.approx(0.1)  # left = +y (file +x)
    assert m.subject_mass_kg is None and m.terms == "unknown"
    m2 = load_motion(_tiny_bvh(tmp_path, frames), mass_kg=70, height_m=1.75, terms="mine")
    assert (m2.subject_mass_kg, m2.subject_height_m, m2.terms) == (70, 1.75, "mine")


def test_bvh_with_nan_names_the_frame(tmp_path):
    frames = np.zeros((3, _TINY_CHANNELS))
    frames[:, 1] = 0.9
    frames[1, 7] = np.nan
    with pytest.raises(InputError) as err:
        load_motion(_tiny_bvh(tmp_path, frames))
    assert err.value.frame == 1 and "tiny.bvh" in str(err.value) and "NaN" in str(err.value)


def test_bvh_without_motion(tmp_path):
    p = tmp_path / "skeleton_only.bvh"
    p.write_text(_TINY_HIERARCHY)
    with pytest.raises(InputError, match="no MOTION section"):
        load_motion(p)


def test_bvh_cut_short_and_broken_hierarchy(tmp_path):
    frames = np.zeros((5, _TINY_CHANNELS))
    frames[:, 1] = 0.9
    p = _tiny_bvh(tmp_path, frames)
    text = p.read_text()
    cut = tmp_path / "cut.bvh"
    cut.write_text(text[: len(text) - 25])
    with pytest.raises(InputError) as err:
        load_motion(cut)
    assert err.value.frame == 4
    broken = tmp_path / "broken.bvh"
    broken.write_text(text.replace("}\n", "", 1))
    with pytest.raises(InputError, match="hierarchy"):
        load_motion(broken)


def test_truncated_c3d(tmp_path, data_dir):
    src = _need(data_dir, "forceplates/FunctionalWalk.c3d")
    raw = src.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(InputError) as err:
        load_motion(cut)
    assert "truncated" in str(err.value) and "cut.c3d" in str(err.value)
    assert err.value.frame is not None and 0 < err.value.frame < 438
    head_only = tmp_path / "head_only.c3d"  # parameter section cut (ezc3d alone hangs on this one)
    head_only.write_bytes(raw[:3000])
    with pytest.raises(InputError, match="truncated"):
        load_motion(head_only)


def test_random_bytes_and_empty_files(tmp_path):
    rng = np.random.default_rng(0)
    noise = tmp_path / "noise.c3d"
    noise.write_bytes(rng.bytes(20000))
    with pytest.raises(InputError, match="not a C3D"):
        load_motion(noise)
    fake = bytearray(rng.bytes(20000))
    fake[0], fake[1] = 2, 0x50  # C3D signature, garbage after it
    fake_p = tmp_path / "fake.c3d"
    fake_p.write_bytes(bytes(fake))
    with pytest.raises(InputError, match="corrupt"):
        load_motion(fake_p)
    binary_bvh = tmp_path / "noise.bvh"
    binary_bvh.write_bytes(rng.bytes(5000))
    with pytest.raises(InputError):
        load_motion(binary_bvh)
    for ext in (".c3d", ".bvh", ".amc"):
        empty = tmp_path / f"empty{ext}"
        empty.write_bytes(b"")
        with pytest.raises(InputError, match="empty"):
            load_motion(empty)


def test_unknown_extension_and_missing_file(tmp_path):
    p = tmp_path / "motion.fbx"
    p.write_text("x")
    with pytest.raises(InputError, match="unknown motion file type"):
        load_motion(p)
    with pytest.raises(InputError, match="not found"):
        load_motion(tmp_path / "nope.c3d")


def test_amc_with_unknown_bone(tmp_path, data_dir):
    asf = _need(data_dir, "dance/cmu_05_modern_dance.asf")
    amc = _need(data_dir, "dance/cmu_05_02_modern_dance.amc")
    shutil.copy(asf, tmp_path / "07.asf")
    lines = amc.read_text().splitlines()[: 3 + 2 * 30]
    good = tmp_path / "07_01.amc"
    good.write_text("\n".join(lines) + "\n")
    m = load_motion(good)  # finds 07.asf beside it
    assert m.frame_count == 2
    bad_lines = list(lines)
    k = max(i for i, ln in enumerate(bad_lines) if ln.startswith("rtibia "))
    bad_lines[k] = bad_lines[k].replace("rtibia", "rknee")
    bad = tmp_path / "07_02.amc"
    bad.write_text("\n".join(bad_lines) + "\n")
    with pytest.raises(InputError) as err:
        load_motion(bad)
    assert "rknee" in str(err.value) and "07_02.amc" in str(err.value) and err.value.frame == 1
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    shutil.copy(good, lonely / "x.amc")
    with pytest.raises(InputError, match="asf"):
        load_motion(lonely / "x.amc")


def _write_c3d(path: Path, labels, points_mm: np.ndarray, rate=100.0, units="mm"):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    pts = np.ones((4, len(labels), points_mm.shape[0]))
    pts[:3] = np.transpose(points_mm, (2, 1, 0))
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", [units])
    c.write(str(path))


def test_c3d_markers_gaps_units_and_no_plates(tmp_path):
    frames = 60
    t = np.arange(frames) / 100.0
    pts = np.zeros((frames, 4, 3))
    for j in range(4):
        pts[:, j, 0] = 1000 * t + 100 * j
        pts[:, j, 1] = 200 + 10 * j
        pts[:, j, 2] = 50 + 1600 * j / 3 + 20 * np.sin(6 * t)
    truth = pts.copy()
    pts[10:13, 0] = np.nan  # 3 frames: filled
    pts[20:40, 1] = 0.0  # 20 frames of exact zeros: unseen, too long to fill
    p = tmp_path / "synthetic.c3d"
    _write_c3d(p, ["A", "B", "*3", ""], pts)
    m = load_motion(p)
    assert m.point_names == ["A", "B"]
    assert any("*3" in w for w in m.warnings)
    np.testing.assert_allclose(m.point("A")[10:13], truth[10:13, 0] / 1000, atol=2e-4)
    assert m.gaps == {"B": [(20, 39)]}
    assert np.isnan(m.point("B")[20:40]).all()
    assert m.subject_mass_kg is None and m.terms == "unknown"
    m2 = load_motion(p, max_gap_fill_s=0.0)
    assert m2.gaps["A"] == [(10, 12)]
    with pytest.raises(InputError, match="no force plates"):
        load_motion(p, require_force_plates=True)
    with pytest.raises(InputError, match="wrong units"):
        load_motion(p, units="m")
    assert load_motion(p, units="m", check_units=False).point("A")[0, 2] == pytest.approx(50.0)
    metres = tmp_path / "metres.c3d"
    _write_c3d(metres, ["A", "B", "C", "D"], truth / 1000.0, units="m")
    m3 = load_motion(metres)
    np.testing.assert_allclose(m3.positions, truth / 1000.0, atol=1e-6)
    m4 = load_motion(metres, up_axis="y")  # the file's y is up: (x, y, z) -> (z, x, y)
    np.testing.assert_allclose(m4.positions[..., 2], truth[..., 1] / 1000.0, atol=1e-6)


def test_c3d_all_unlabelled(tmp_path):
    pts = np.zeros((10, 2, 3))
    pts[:, 1, 2] = 1500.0
    pts[:, :, 0] = 100.0
    p = tmp_path / "unlabelled.c3d"
    _write_c3d(p, ["*1", "*2"], pts)
    with pytest.raises(InputError, match="no usable labelled markers"):
        load_motion(p)


def test_fill_gaps_unit():
    frames = 100
    t = np.arange(frames, dtype=float)
    pos = np.stack([np.stack([np.sin(t / 10), np.cos(t / 10), t / 100], axis=1)] * 2, axis=1)
    truth = pos.copy()
    pos[0:3, 0] = np.nan  # leading: never filled
    pos[40:45, 0] = np.nan  # 5 frames at 100 Hz with 0.05 s limit: filled
    pos[60:70, 1] = np.nan  # 10 frames: left
    out, gaps, n = fill_gaps(pos, ["a", "b"], rate_hz=100.0, max_gap_fill_s=0.05)
    assert n == 1
    assert gaps == {"a": [(0, 2)], "b": [(60, 69)]}
    np.testing.assert_allclose(out[40:45, 0], truth[40:45, 0], atol=1e-3)
    assert runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 2), (4, 4)]
